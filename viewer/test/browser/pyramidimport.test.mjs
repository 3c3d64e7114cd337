// The first frame of a pyramid import (`scml import --pyramid always`) whose base level is more than twice the
// canvas: the early start previews the base level's planes (three image requests, no tile), the exact base level
// follows, and a zoomed first frame requests only the on-screen tiles of the level that fits the screen. The PTM is
// written here: 2400 x 300 pixels, so that the view (maxLevel 12) has its base at level 11 (1200 x 150, SCML-PYR-3),
// more than twice the longer side of the page's canvas (about 520 x 560).

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { openSession, missingBrowserOrScml, SCML } from './session.mjs';

const WIDTH = 2400, HEIGHT = 300, TILE = 254, MAX_LEVEL = 12, BASE_LEVEL = 11;

function reason() {
	const missing = missingBrowserOrScml();
	if (missing) return missing;
	return false;
}

const skip = reason();
let session, folder;
let requests = [];

// An LRGB PTM of a smooth relief and a patterned albedo (PTM rows are stored bottom-up).
function writePtm(file) {
	const header = `PTM_1.2\nPTM_FORMAT_LRGB\n${WIDTH}\n${HEIGHT}\n2.0 2.0 2.0 2.0 2.0 2.0\n160 160 160 127 127 0\n`;
	const luminance = Buffer.alloc(WIDTH * HEIGHT * 6);
	const colour = Buffer.alloc(WIDTH * HEIGHT * 3);
	for (let y = 0; y < HEIGHT; y += 1) {
		for (let x = 0; x < WIDTH; x += 1) {
			const at = (HEIGHT - 1 - y) * WIDTH + x;
			const nx = 0.4 * Math.sin(x / 37), ny = 0.4 * Math.cos(y / 23);
			const values = [100, 100, 160 + 20 * Math.sin(x / 11), 127 + 100 * nx, 127 + 100 * ny, 200];
			values.forEach((value, i) => { luminance[at * 6 + i] = Math.round(value); });
			colour[at * 3] = 120 + Math.round(100 * Math.sin(x / 300));
			colour[at * 3 + 1] = 128 + Math.round(60 * Math.cos(y / 50));
			colour[at * 3 + 2] = 90;
		}
	}
	fs.writeFileSync(file, Buffer.concat([Buffer.from(header, 'latin1'), luminance, colour]));
}

before(async () => {
	if (skip) return;
	folder = fs.mkdtempSync(path.join(os.tmpdir(), 'scml-pyramid-import-'));
	writePtm(path.join(folder, 'strip.ptm'));
	fs.mkdirSync(path.join(folder, 'out'));
	execFileSync(SCML, ['import', path.join(folder, 'strip.ptm'), '--pyramid', 'always', '--tile-size', String(TILE),
		'--no-maps', '-o', path.join(folder, 'out', 'strip.gltf')], { stdio: 'pipe' });
	session = await openSession('viewer/test/browser/harness.html', { '/pyramid-import/': path.join(folder, 'out') });
	await session.page.route('**/pyramid-import/**', (route) => {
		requests.push(new URL(route.request().url()).pathname);
		return route.continue();
	});
});

after(async () => {
	await session?.close();
	if (folder) fs.rmSync(folder, { recursive: true, force: true });
});

const tileRequests = () => requests.filter((pathname) => /_files\//.test(pathname));

test('a pyramid import opens from previews of its base level, then the exact base level, without a tile', { skip }, async () => {
	const { page } = session;
	const json = JSON.parse(fs.readFileSync(path.join(folder, 'out', 'strip.gltf'), 'utf8'));
	assert.deepEqual(json.extensions.EXT_scml.views[0].pyramid, { tileSize: TILE, overlap: 1, baseLevel: BASE_LEVEL });
	requests = [];
	await page.goto(`${session.url}viewer/index.html?file=/pyramid-import/strip.gltf`);
	await page.waitForFunction(() => window.scmlViewer?.status.exactMs != null || window.scmlViewer?.status.error, null, { timeout: 120000 });
	const status = await page.evaluate(() => ({ ...window.scmlViewer.status }));
	assert.equal(status.error, null);
	assert.equal(status.previewed, true, 'the base level (1200 px) is more than twice the canvas: previewed first');
	assert.ok(status.exactMs >= status.firstFrameMs);
	const planeImages = new Set(json.materials[0].extensions.EXT_scml.models[0].planes
		.map((plane) => json.images[json.textures[plane.texture.index].source].uri));
	const images = requests.filter((pathname) => pathname.endsWith('.png')).map((pathname) => pathname.split('/').pop());
	assert.deepEqual(images.sort(), [...planeImages].sort(), 'only the base level of the three planes, each once');
	assert.deepEqual(tileRequests(), [], 'no tile: the fitting level is coarser than the base level');
	const marks = await page.evaluate(() => performance.getEntriesByType('mark').filter((mark) => mark.name.startsWith('scml:early-preview-')).length);
	assert.equal(marks, 3, 'the previews came from the early start');
});

test('a zoomed first frame of the pyramid import requests only the on-screen tiles of the fitting level', { skip }, async () => {
	const { page } = session;
	requests = [];
	await page.goto(`${session.url}viewer/index.html?file=/pyramid-import/strip.gltf&zoom=4&center=0.5,0.5`);
	await page.waitForFunction(() => window.scmlViewer?.status.exactMs != null || window.scmlViewer?.status.error, null, { timeout: 120000 });
	await page.waitForFunction(() => {
		const tiles = window.scmlViewer.scml?.pyramids.get(0);
		return tiles && tiles.entries.size > 0 && [...tiles.entries.values()].every((entry) => entry.abort === null);
	}, null, { timeout: 120000 });
	// The visible rectangle of level pixels and the fitting level, from the page's own view-to-screen mapping.
	const geometry = await page.evaluate(([width, height]) => ({
		origin: window.scmlViewer.viewToScreen(0, 0), corner: window.scmlViewer.viewToScreen(width, height),
		canvas: [document.getElementById('canvas').width, document.getElementById('canvas').height],
	}), [WIDTH, HEIGHT]);
	const perScreenPixel = WIDTH / (geometry.corner[0] - geometry.origin[0]);
	const level = Math.min(MAX_LEVEL, Math.ceil(MAX_LEVEL - Math.log2(perScreenPixel)));
	assert.ok(level > BASE_LEVEL, `zoom 4 needs a level finer than the base (level ${level})`);
	const scale = 2 ** (MAX_LEVEL - level);
	const levelWidth = Math.ceil(WIDTH / scale), levelHeight = Math.ceil(HEIGHT / scale);
	const toLevel = (screen, axis, size) => Math.min(size, Math.max(0, (screen - geometry.origin[axis]) * perScreenPixel / scale));
	const [x0, x1] = [toLevel(0, 0, levelWidth), toLevel(geometry.canvas[0], 0, levelWidth)];
	const [y0, y1] = [toLevel(0, 1, levelHeight), toLevel(geometry.canvas[1], 1, levelHeight)];
	const expected = new Set();
	for (let row = Math.floor(y0 / TILE); row <= Math.ceil(y1 / TILE) - 1; row += 1) {
		for (let column = Math.floor(x0 / TILE); column <= Math.ceil(x1 / TILE) - 1; column += 1) expected.add(`${level}/${column}_${row}`);
	}
	const requested = new Set(tileRequests().map((pathname) => /_files\/(\d+\/\d+_\d+)\.png$/.exec(pathname)?.[1]));
	assert.ok(expected.size > 0 && expected.size < Math.ceil(levelWidth / TILE) * Math.ceil(levelHeight / TILE),
		`some but not all tiles of level ${level} are on screen (${expected.size})`);
	assert.deepEqual([...requested].sort(), [...expected].sort(), `the tiles of level ${level} on screen, nothing else`);
	assert.equal(tileRequests().length, 3 * expected.size, 'one request per plane and tile');
});
