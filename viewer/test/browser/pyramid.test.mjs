// A pyramid view in the viewer page: the first frame requests only the tiles on screen at the level that fits the
// screen (none finer, none off screen), zooming in requests the finer tiles of the visible region only, and the
// tiles drawn agree with the CPU decoder at that level. Tile requests are counted by playwright's route interception.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { openSession, missingBrowser, REPOSITORY } from './session.mjs';
import { openAssetFile } from '../../src/core/node-files.js';
import { relightView } from '../../src/core/evaluate.js';
import { srgbEncode } from '../../src/core/basis.js';

const skip = missingBrowser() ?? false;
const PYRAMID = 'spec/EXT_scml/examples/pyramid/pyramid.gltf';
const VIEW = { width: 600, height: 400, tileSize: 254, overlap: 1, baseLevel: 8, maxLevel: 10 };
const PLANES = ['v0-ptm-0', 'v0-ptm-1', 'v0-ptm-2']; // the colour style reads the three PTM planes
const LIGHT = [0.3, -0.2, 0.93];
let session;
let requests = [];

before(async () => {
	if (skip) return;
	session = await openSession('viewer/test/browser/harness.html');
	await session.page.route('**/*_files/**', (route) => {
		requests.push(new URL(route.request().url()).pathname);
		return route.continue();
	});
});

after(async () => session?.close());

// The tiles (level/column_row) a correct viewer needs for what is on screen, computed here from the geometry:
// the visible rectangle of view pixels, the coarsest level whose pixels are no larger than a screen pixel, the
// tiles whose cores meet the rectangle.
async function expectedTiles() {
	const { origin, corner, canvas } = await session.page.evaluate((view) => ({
		origin: window.scmlViewer.viewToScreen(0, 0), corner: window.scmlViewer.viewToScreen(view.width, view.height),
		canvas: [document.getElementById('canvas').width, document.getElementById('canvas').height],
	}), VIEW);
	const perScreenPixel = VIEW.width / (corner[0] - origin[0]);
	const level = Math.min(VIEW.maxLevel, Math.ceil(VIEW.maxLevel - Math.log2(perScreenPixel)));
	const scale = 2 ** (VIEW.maxLevel - level);
	const toLevel = (screen, axis) => Math.min(axis === 0 ? VIEW.width : VIEW.height,
		Math.max(0, (screen - origin[axis]) * perScreenPixel)) / scale;
	const [x0, x1] = [toLevel(0, 0), toLevel(canvas[0], 0)];
	const [y0, y1] = [toLevel(0, 1), toLevel(canvas[1], 1)];
	const tiles = new Set();
	if (level <= VIEW.baseLevel) return { level, tiles };
	const T = VIEW.tileSize;
	for (let row = Math.floor(y0 / T); row <= Math.ceil(y1 / T) - 1; row += 1) {
		for (let column = Math.floor(x0 / T); column <= Math.ceil(x1 / T) - 1; column += 1) tiles.add(`${level}/${column}_${row}`);
	}
	return { level, tiles };
}

function requestedTiles(list) {
	const byTile = new Map();
	for (const pathname of list) {
		const match = /\/(v0-[a-z]+-\d)_files\/(\d+)\/(\d+)_(\d+)\.png$/.exec(pathname);
		assert.ok(match, `unexpected request ${pathname}`);
		const key = `${match[2]}/${match[3]}_${match[4]}`;
		byTile.set(key, [...(byTile.get(key) ?? []), match[1]]);
	}
	return byTile;
}

async function waitForTiles() {
	await session.page.waitForFunction(() => {
		const tiles = window.scmlViewer.scml?.pyramids.get(0);
		return tiles && [...tiles.entries.values()].every((entry) => entry.abort === null);
	}, null, { timeout: 60000 });
	await session.page.evaluate(() => window.scmlViewer.renderNow());
}

test('first frame: the base level, then only the on-screen tiles of the fitting level; zooming: finer visible tiles only', { skip }, async () => {
	const { page } = session;
	requests = [];
	// Zoomed out and panned right: the fitting level is 9 (two tiles), and its right tile is off screen.
	await page.goto(`${session.url}viewer/index.html?file=/${PYRAMID}&zoom=0.55&center=-0.3,0.5`);
	await page.waitForFunction(() => window.scmlViewer?.status.firstFrameMs != null || window.scmlViewer?.status.error, null, { timeout: 60000 });
	assert.equal(await page.evaluate(() => window.scmlViewer.status.error), null);
	await waitForTiles();
	let expected = await expectedTiles();
	assert.ok(expected.level > VIEW.baseLevel && expected.tiles.size > 0, `the test needs tiles on screen (level ${expected.level})`);
	let requested = requestedTiles(requests);
	assert.deepEqual([...requested.keys()].sort(), [...expected.tiles].sort(), `first frame at level ${expected.level}`);
	for (const [key, planes] of requested) assert.deepEqual(planes.sort(), PLANES, `tile ${key}: one request per plane`);
	assert.equal(expected.level, VIEW.maxLevel - 1);
	assert.deepEqual([...expected.tiles], ['9/0_0'], 'the right tile of level 9 is off screen and not requested');

	// Zoom in about the canvas centre in one step (one wheel event): the finer level's visible tiles, nothing else.
	requests = [];
	const box = await page.locator('#canvas').boundingBox();
	await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
	await page.mouse.wheel(0, -600);
	await waitForTiles();
	expected = await expectedTiles();
	assert.equal(expected.level, VIEW.maxLevel);
	requested = requestedTiles(requests);
	assert.ok(requested.size > 0, 'zooming in requests finer tiles');
	for (const key of requested.keys()) assert.ok(expected.tiles.has(key), `tile ${key} is on screen at the fitting level`);
	assert.deepEqual([...requested.keys()].sort(), [...expected.tiles].sort());
	assert.ok(expected.tiles.size < 6, `only ${expected.tiles.size} of the 6 tiles of level 10 are on screen`);
});

test('tiles are drawn over the base level with the level\'s values (no seam at the overlap, not flipped)', { skip }, async () => {
	const { page } = session;
	await page.goto(`${session.url}viewer/index.html?file=/${PYRAMID}&zoom=1&style=color&light=0.3,-0.2,0.93`);
	await page.waitForFunction(() => window.scmlViewer?.status.firstFrameMs != null, null, { timeout: 60000 });
	await waitForTiles();
	const drawn = await page.evaluate(() => window.scmlViewer.status.tiles);
	assert.equal(drawn[0].level, VIEW.maxLevel, 'the whole 600-pixel view on a canvas about as wide fits level 10');
	const meshes = await page.evaluate(() => {
		const tiles = window.scmlViewer.scml.pyramids.get(0);
		return [...tiles.entries.values()].filter((entry) => entry.mesh?.visible).length;
	});
	assert.equal(meshes, 6, 'every tile of level 10 is on screen and drawn');
	// Rendered at the view's pixel size, the tiles give level 10 as the CPU decoder evaluates it from the same tiles.
	const asset = await openAssetFile(path.join(REPOSITORY, PYRAMID));
	const cpu = await relightView(asset, { light: LIGHT, level: VIEW.maxLevel });
	const worst = async () => {
		const shot = await page.evaluate(() => {
			const { width, height, data } = window.scmlViewer.snapshot(0, true);
			return { width, height, data: Array.from(data) };
		});
		assert.deepEqual([shot.width, shot.height], [VIEW.width, VIEW.height]);
		let error = 0;
		for (let p = 0; p < VIEW.width * VIEW.height; p += 1) {
			for (let c = 0; c < 3; c += 1) error = Math.max(error, Math.abs(shot.data[p * 4 + c] - srgbEncode(cpu.data[p * 3 + c])));
		}
		return error;
	};
	const withTiles = await worst();
	assert.ok(withTiles <= 2 / 255, `tiles drawn as level 10 (max error ${withTiles})`);
	await page.evaluate(() => { for (const entry of window.scmlViewer.scml.pyramids.get(0).entries.values()) entry.mesh.visible = false; });
	const baseOnly = await worst();
	assert.ok(baseOnly > 4 * withTiles && baseOnly > 4 / 255, `the base level alone is not level 10 (max error ${baseOnly})`);
});
