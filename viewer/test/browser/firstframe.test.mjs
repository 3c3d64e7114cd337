// The fast first frame of the viewer page: a view larger than twice the canvas is first drawn from previews
// (browser-resized planes; for a .glb decoded while the file still downloads), then from the exact textures, which
// must give what the CPU decoder gives. Random texels make a preview left in place fail. The planes are fetched and
// previewed before three.js has loaded, and the shader is compiled (a one-pixel warm-up draw) while they decode.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { openSession, missingBrowser, floatsFromBase64, REPOSITORY } from './session.mjs';
import { makeJson, pngDataUri, random } from '../unit/helpers.js';
import { openAssetFile } from '../../src/core/node-files.js';
import { relightView } from '../../src/core/evaluate.js';

const skip = missingBrowser() ?? false;
const SIDE = 1200; // more than twice the page's canvas (about 520 x 530)
const LIGHT = [0.3, 0.2, 0.93];
const folder = fs.mkdtempSync(path.join(os.tmpdir(), 'scml-first-frame-'));
let session;

before(async () => {
	if (skip) return;
	const next = random(7);
	const plane = () => pngDataUri(SIDE, SIDE, 3, 8, Array.from({ length: SIDE * SIDE * 3 }, () => Math.floor(next() * 256)));
	const planes = [[0, 1, 2], [3, 4, 5], [6, 7, 8]].map((coefficients, index) => ({ texture: { index }, coefficients,
		offset: index === 1 ? [-0.2, -0.2, 0.3] : [-0.1, -0.1, 0], scale: index === 2 ? [1, 1, 1] : [0.2, 0.2, 0.6] }));
	const json = makeJson({ width: SIDE, height: SIDE, images: [plane(), plane(), plane()],
		extension: { models: [{ id: 'ptm', type: 'ptm', colorModel: 'lrgb', signal: 'srgb', planes }] } });
	json.samplers[0] = { magFilter: 9729, minFilter: 9729, wrapS: 33071, wrapT: 33071 };
	// A quad for the view (makeJson names node 0): glTF Transform writes the .glb and a .gltf with PNG files.
	const source = path.join(folder, 'source.gltf');
	fs.writeFileSync(source, JSON.stringify(withQuad(json)));
	for (const name of ['big.glb', 'big.gltf']) {
		const result = spawnSync(process.execPath, [path.join(REPOSITORY, 'viewer/src/gltf-transform/copy.js'), source, path.join(folder, name)], { encoding: 'utf8' });
		assert.equal(result.status, 0, result.stderr);
	}
	fs.writeFileSync(path.join(folder, 'tiny.gltf'), '{}'); // shorter than a .glb header
	session = await openSession('viewer/index.html', { '/first-frame/': folder });
});

after(async () => {
	await session?.close();
	fs.rmSync(folder, { recursive: true, force: true });
});

function withQuad(json) {
	const positions = new Float32Array([-0.5, -0.5, 0, 0.5, -0.5, 0, 0.5, 0.5, 0, -0.5, 0.5, 0]);
	const uvs = new Float32Array([0, 1, 1, 1, 1, 0, 0, 0]);
	const indices = new Uint16Array([0, 1, 2, 0, 2, 3]);
	const bytes = Buffer.concat([Buffer.from(positions.buffer), Buffer.from(uvs.buffer), Buffer.from(indices.buffer)]);
	return { ...json, scene: 0, scenes: [{ nodes: [0] }], nodes: [{ mesh: 0 }],
		meshes: [{ primitives: [{ attributes: { POSITION: 0, TEXCOORD_0: 1 }, indices: 2, material: 0 }] }],
		buffers: [{ uri: `data:application/octet-stream;base64,${bytes.toString('base64')}`, byteLength: bytes.length }],
		bufferViews: [{ buffer: 0, byteOffset: 0, byteLength: 48 }, { buffer: 0, byteOffset: 48, byteLength: 32 },
			{ buffer: 0, byteOffset: 80, byteLength: 12 }],
		accessors: [{ bufferView: 0, componentType: 5126, count: 4, type: 'VEC3', min: [-0.5, -0.5, 0], max: [0.5, 0.5, 0] },
			{ bufferView: 1, componentType: 5126, count: 4, type: 'VEC2' }, { bufferView: 2, componentType: 5123, count: 6, type: 'SCALAR' }] };
}

for (const name of ['big.glb', 'big.gltf']) {
	test(`${name}: first frame from previews, then the exact planes, equal to the CPU decoder`, { skip }, async () => {
		const { page } = session;
		await page.goto(`${session.url}viewer/index.html?file=/first-frame/${name}&light=${LIGHT.join(',')}`);
		await page.waitForFunction(() => window.scmlViewer?.status.exactMs != null || window.scmlViewer?.status.error, null, { timeout: 120000 });
		const status = await page.evaluate(() => ({ ...window.scmlViewer.status }));
		assert.equal(status.error, null);
		assert.equal(status.previewed, true, 'the first frame was drawn from previews');
		assert.ok(status.exactMs >= status.firstFrameMs);
		// The previews came from the early start (earlyPreviews.js, before three.js had loaded), for the .gltf from its
		// image files fetched once each: the exact decode reuses those bytes.
		const early = await page.evaluate(() => ({
			previews: performance.getEntriesByType('mark').filter((mark) => mark.name.startsWith('scml:early-preview-')).length,
			modulesLoaded: performance.getEntriesByName('scml:modules-loaded')[0]?.startTime,
			requests: performance.getEntriesByType('resource').filter((entry) => /\.png$/.test(entry.name))
				.map((entry) => ({ name: entry.name.split('/').pop(), start: entry.startTime })),
		}));
		assert.equal(early.previews, 3, 'three planes previewed by the early start');
		// The program was compiled by the warm-up draw while the planes decoded; the first frame compiled none.
		assert.ok(status.warmUpPrograms >= 1, `programs after the warm-up: ${status.warmUpPrograms}`);
		assert.equal(status.firstFramePrograms, status.warmUpPrograms, 'the first frame reused the warm-up\'s program');
		const marks = await page.evaluate(() => Object.fromEntries(performance.getEntriesByType('mark').map((mark) => [mark.name, mark.startTime])));
		assert.ok(marks['scml:warm-up-drawn'] < marks['scml:gltf-loaded'], 'warm-up drawn before the textures were bound');
		if (name.endsWith('.gltf')) {
			const names = early.requests.map((request) => request.name);
			assert.equal(names.length, 3, `each plane image fetched once: ${names.join(', ')}`);
			assert.equal(new Set(names).size, 3, names.join(', '));
		} else {
			assert.deepEqual(early.requests, []);
		}
		const shot = await page.evaluate(() => {
			const { width, height, data } = window.scmlViewer.snapshot(0, true);
			const rgb = new Float32Array(width * height * 3);
			for (let p = 0; p < width * height; p += 1) rgb.set(data.subarray(4 * p, 4 * p + 3), 3 * p);
			const bytes = new Uint8Array(rgb.buffer);
			let text = '';
			for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
			return { width, height, data: btoa(text) };
		});
		const rendered = floatsFromBase64(shot.data);
		const cpu = await relightView(await openAssetFile(path.join(folder, name)), { light: LIGHT });
		assert.deepEqual([shot.width, shot.height], [SIDE, SIDE]);
		let worst = 0;
		for (let p = 0; p < SIDE * SIDE; p += 1) {
			for (let c = 0; c < 3; c += 1) worst = Math.max(worst, Math.abs(rendered[p * 3 + c] - cpu.data[p * 3 + c]));
		}
		assert.ok(worst <= 1 / 1024 + 1e-4, `exact planes after the preview (max error ${worst})`);
	});
}

test('a file shorter than a .glb header gives its message (the early start does not wait for more bytes)', { skip }, async () => {
	const { page } = session;
	await page.goto(`${session.url}viewer/index.html?file=/first-frame/tiny.gltf`);
	await page.waitForFunction(() => window.scmlViewer?.status.error && !window.scmlViewer.status.loading, null, { timeout: 60000 });
	assert.match(await page.evaluate(() => window.scmlViewer.status.error), /tiny\.gltf: /);
});
