// A real capture (../shared/data/realrti/item1) encoded by the reference encoder with HSH and with PCA-RBF, relit
// in the viewer page at three lights, matches `scml relight` at the same lights: PSNR ≥ 40 dB on the 8-bit display
// values, and the image is the right way round (it matches the reference far worse when flipped either way).

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { decode } from 'fast-png';
import { openSession, missingBrowserOrScml, REPOSITORY, SCML } from './session.mjs';

const CAPTURE = path.resolve(REPOSITORY, '..', 'shared', 'data', 'realrti', 'item1');
const LIGHTS = [[0.5, 0.3, 0.8124], [-0.6, 0.2, 0.7746], [0.1, -0.7, 0.7071]];
const MODELS = ['hsh2', 'rbf'];

function reason() {
	const missing = missingBrowserOrScml();
	if (missing) return missing;
	if (!fs.existsSync(path.join(CAPTURE, 'dirs.lp'))) return `${CAPTURE} is absent: the real-capture screenshot test needs ../shared/data`;
	return false;
}

const skip = reason();
let session, folder;

before(async () => {
	if (skip) return;
	folder = fs.mkdtempSync(path.join(os.tmpdir(), 'scml-realcapture-'));
	execFileSync(SCML, ['encode', CAPTURE, '-o', path.join(folder, 'item1.glb'), '--models', MODELS.join(',')], { stdio: 'pipe' });
	for (const model of MODELS) {
		LIGHTS.forEach((light, i) => execFileSync(SCML, ['relight', path.join(folder, 'item1.glb'), `--light=${light.join(',')}`,
			'--model', model, '-o', path.join(folder, `${model}_${i}.png`)], { stdio: 'pipe' }));
	}
	session = await openSession('viewer/index.html', { '/capture/': folder });
});

after(async () => {
	await session?.close();
	if (folder) fs.rmSync(folder, { recursive: true, force: true });
});

/** PSNR (dB) between the viewer's RGBA bytes and a reference RGB(A) image, optionally read flipped. */
function psnr(rendered, reference, flip = 'none') {
	let sum = 0;
	const { width, height } = reference;
	const channels = reference.channels;
	for (let y = 0; y < height; y++) {
		for (let x = 0; x < width; x++) {
			const ry = flip === 'vertical' ? height - 1 - y : y;
			const rx = flip === 'horizontal' ? width - 1 - x : x;
			for (let c = 0; c < 3; c++) {
				const difference = rendered.data[(y * width + x) * 4 + c] - reference.data[(ry * width + rx) * channels + c];
				sum += difference * difference;
			}
		}
	}
	const mse = sum / (width * height * 3);
	return mse === 0 ? Infinity : 10 * Math.log10((255 * 255) / mse);
}

for (const model of MODELS) {
	test(`${model}: the viewer matches scml relight at three lights, not flipped`, { skip }, async (t) => {
		const { page } = session;
		await page.goto(`${session.url}viewer/index.html?file=/capture/item1.glb&model=${model}`);
		await page.waitForFunction(() => window.scmlViewer?.status.firstFrameMs != null || window.scmlViewer?.status.error, null, { timeout: 120000 });
		assert.equal(await page.evaluate(() => window.scmlViewer.status.error), null);
		assert.equal(await page.evaluate(() => window.scmlViewer.scml.controllers[0].activeModel.id), model);
		for (let i = 0; i < LIGHTS.length; i++) {
			const rendered = await page.evaluate((light) => {
				window.scmlViewer.setLight(light);
				const { width, height, data } = window.scmlViewer.snapshot(0, false);
				return { width, height, data: Array.from(data) };
			}, LIGHTS[i]);
			const reference = decode(fs.readFileSync(path.join(folder, `${model}_${i}.png`)));
			assert.equal(rendered.width, reference.width);
			assert.equal(rendered.height, reference.height);
			const straight = psnr(rendered, reference);
			assert.ok(straight >= 40, `${model} at light ${LIGHTS[i]}: PSNR ${straight.toFixed(2)} dB < 40 dB`);
			const flips = [];
			for (const flip of ['vertical', 'horizontal']) {
				const flipped = psnr(rendered, reference, flip);
				flips.push(`${flip} ${flipped.toFixed(1)} dB`);
				assert.ok(flipped < straight - 10, `${model}: the ${flip}ly flipped reference matches too well (${flipped.toFixed(2)} dB)`);
			}
			t.diagnostic(`${model} light ${LIGHTS[i]}: PSNR ${straight.toFixed(2)} dB (flipped: ${flips.join(', ')})`);
		}
	});
}
