// Subsampled JPEG planes (SCML-QUANT-15) as the viewer uploads them: the viewer's own decodeTexture
// (createImageBitmap without colour conversion or premultiplication), three.js's upload, then the texture read back
// from WebGL 2. Each texel is compared with the texels the spec defines, which the pytest side writes with Pillow
// (proven equal to SCML-QUANT-15 by conformance/tests/test_chroma_upsampling.py) into SCML_JPEG_FIXTURES; the
// scml-js decoder is compared too. The measured differences are printed.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { openSession, missingBrowser } from './session.mjs';
import { decodeImage } from '../../src/core/images.js';

const FIXTURES = process.env.SCML_JPEG_FIXTURES;
const skip = missingBrowser() ?? (FIXTURES ? false : 'SCML_JPEG_FIXTURES is not set (run it from viewer/tests/test_browser.py)');
const items = FIXTURES ? JSON.parse(fs.readFileSync(path.join(FIXTURES, 'items.json'), 'utf8')) : [];
let session;

before(async () => {
	if (skip) return;
	session = await openSession('viewer/test/browser/harness.html');
	await session.page.waitForFunction(() => window.scmlHarnessReady === true);
});

after(async () => session?.close());

/** Texels of a JPEG as the viewer's GLSL path has them in its texture: RGBA bytes, row 0 at the top. */
async function browserTexels(bytes) {
	return session.page.evaluate(async (encoded) => {
		const { decodeTexture } = await import('/viewer/src/three/textures.js');
		const { WebGLRenderer } = await import('three');
		const data = Uint8Array.from(atob(encoded), (c) => c.charCodeAt(0));
		const { texture, width, height } = await decodeTexture(data, 'image/jpeg');
		const renderer = new WebGLRenderer();
		renderer.initTexture(texture);
		const gl = renderer.getContext();
		const framebuffer = gl.createFramebuffer();
		gl.bindFramebuffer(gl.FRAMEBUFFER, framebuffer);
		gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D,
			renderer.properties.get(texture).__webglTexture, 0);
		const out = new Uint8Array(width * height * 4);
		gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, out);
		renderer.dispose();
		return { width, height, texels: Array.from(out) };
	}, Buffer.from(bytes).toString('base64'));
}

function differences(got, stride, want, count) {
	let max = 0, sum = 0;
	for (let p = 0; p < count; p++) {
		for (let c = 0; c < 3; c++) {
			const d = Math.abs(got[p * stride + c] - want[p * 3 + c]);
			max = Math.max(max, d);
			sum += d;
		}
	}
	return { max, mean: sum / (3 * count) };
}

for (const item of items) {
	test(`${item.name} (${item.sampling}, ${item.width}×${item.height}): the viewer's texels are SCML-QUANT-15's`, { skip }, async () => {
		const bytes = fs.readFileSync(path.join(FIXTURES, `${item.name}.jpg`));
		const want = fs.readFileSync(path.join(FIXTURES, `${item.name}.rgb`));
		const uploaded = await browserTexels(bytes);
		assert.deepEqual([uploaded.width, uploaded.height], [item.width, item.height]);
		const browser = differences(uploaded.texels, 4, want, item.width * item.height);
		const js = await decodeImage(new Uint8Array(bytes));
		const core = differences(js.data, js.channels, want, item.width * item.height);
		console.log(`# ${item.name} ${item.sampling} ${item.width}x${item.height}: Chromium max ${browser.max} mean `
			+ `${browser.mean.toFixed(4)}; scml-js max ${core.max} mean ${core.mean.toFixed(4)}`);
		assert.equal(browser.max, 0, 'Chromium texels differ from SCML-QUANT-15');
		assert.equal(core.max, 0, 'scml-js texels differ from SCML-QUANT-15');
	});
}
