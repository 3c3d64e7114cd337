// Every decoder case of the conformance suite, rendered by the GLSL path in headless Chromium (WebGL 2, float render
// target, read back) and compared with the case's expected 16-bit images within the case's tolerance.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { decode } from 'fast-png';
import { openSession, missingBrowser, floatsFromBase64, REPOSITORY } from './session.mjs';

const CONFORMANCE = path.join(REPOSITORY, 'conformance');
const manifest = JSON.parse(fs.readFileSync(path.join(CONFORMANCE, 'manifest.json'), 'utf8'));
const cases = manifest.cases.filter((entry) => entry.kind === 'decoder');
const skip = missingBrowser() ?? false;
let session;

before(async () => {
	if (skip) return;
	session = await openSession('viewer/test/browser/harness.html');
	session.page.on('console', (message) => {
		if (message.type() === 'error') session.errors.push(message.text());
	});
	await session.page.waitForFunction(() => window.scmlHarnessReady === true);
});

after(async () => session?.close());

/** Largest absolute difference between the rendered RGB floats and a 16-bit expected image, in [0, 1]. */
function worstError(rendered, expected) {
	assert.equal(rendered.width, expected.width, 'rendered width');
	assert.equal(rendered.height, expected.height, 'rendered height');
	const channels = expected.channels;
	let worst = 0;
	for (let p = 0; p < expected.width * expected.height; p++) {
		for (let c = 0; c < 3; c++) {
			const want = expected.data[p * channels + (channels === 1 ? 0 : c)] / 65535;
			worst = Math.max(worst, Math.abs(rendered.data[p * 4 + c] - want));
		}
	}
	return worst;
}

/** A case's output: the whole view, or for a pyramid view the case's region of its level, from that level's tiles. */
function renderCase(entry, level = entry.level, region = entry.region) {
	if (level === undefined) return session.page.evaluate(() => window.scmlHarness.render(0));
	return session.page.evaluate(([l, r]) => window.scmlHarness.renderRegion(0, l, r), [level, region]);
}

test('the suite has decoder cases', () => assert.ok(cases.length >= 10, `only ${cases.length} decoder cases`));

// The fallback case (SCML-COMPAT-7) is rendered too: the plugin draws the core material's unlit base colour.
for (const entry of cases) {
	test(`GLSL: ${entry.id}`, { skip }, async () => {
		const url = session.url + 'conformance/' + entry.path;
		await session.page.evaluate((u) => window.scmlHarness.load(u, { outputSignal: 1, style: 'color' }), url);
		for (const expectation of entry.expected) {
			if (expectation.reject) { // SCML-MODEL-6: a light at or below the horizon is refused, never drawn
				const refused = await session.page.evaluate((light) => {
					try { window.scmlHarness.setLight(light); return false; } catch { return true; }
				}, expectation.light);
				assert.ok(refused, `${entry.id}: the light ${expectation.light} must be refused`);
				continue;
			}
			await session.page.evaluate((light) => window.scmlHarness.setLight(light), expectation.light);
			const result = await renderCase(entry);
			const rendered = { width: result.width, height: result.height, data: floatsFromBase64(result.data) };
			const expected = decode(fs.readFileSync(path.join(CONFORMANCE, expectation.image)));
			const tolerance = (expectation.tolerance ?? entry.tolerance) + 1 / 65535;
			const worst = worstError(rendered, expected);
			assert.ok(worst <= tolerance, `${entry.id} at light ${expectation.light}: max error ${worst.toExponential(3)} > ${tolerance.toExponential(3)}`);
		}
		assert.deepEqual(session.errors, [], 'no page errors');
	});
}

// The comparison is not vacuous: a decoder with one wrong sign in its basis, or with rows in the wrong order, fails.
test('a wrong HSH sign or a flipped image fails the comparison', { skip }, async () => {
	const entry = cases.find((candidate) => candidate.id === 'decoder-hsh-2-16');
	const expectation = entry.expected[0];
	const expected = decode(fs.readFileSync(path.join(CONFORMANCE, expectation.image)));
	const tolerance = entry.tolerance + 1 / 65535;
	await session.page.evaluate((u) => window.scmlHarness.load(u, { outputSignal: 1 }), session.url + 'conformance/' + entry.path);
	await session.page.evaluate((light) => window.scmlHarness.setLight(light), expectation.light);
	const good = await session.page.evaluate(() => window.scmlHarness.render(0));
	const rendered = { width: good.width, height: good.height, data: floatsFromBase64(good.data) };
	assert.ok(worstError(rendered, expected) <= tolerance, 'the unbroken decoder passes');
	const rowBytes = rendered.width * 4;
	const flipped = new Float32Array(rendered.data.length);
	for (let y = 0; y < rendered.height; y++) flipped.set(rendered.data.subarray(y * rowBytes, (y + 1) * rowBytes), (rendered.height - 1 - y) * rowBytes);
	assert.ok(worstError({ ...rendered, data: flipped }, expected) > tolerance, 'an upside-down image fails');
	await session.page.evaluate(() => window.scmlHarness.perturbLightBasis(1, -1));
	const broken = await session.page.evaluate(() => window.scmlHarness.render(0));
	const wrong = worstError({ width: broken.width, height: broken.height, data: floatsFromBase64(broken.data) }, expected);
	assert.ok(wrong > tolerance, `a Condon-Shortley sign on H_1 fails (max error ${wrong})`);
});

// A pyramid region is compared, not merely sized: its rows counted from the bottom, or the next finer level, fail;
// and only the tiles whose cores meet the region are read (SCML-PYR-16).
test('a pyramid region from the bottom or from the wrong level fails the comparison', { skip }, async () => {
	const entry = cases.find((candidate) => candidate.id === 'decoder-pyramid-hsh1-region-8');
	const expectation = entry.expected[0];
	const expected = decode(fs.readFileSync(path.join(CONFORMANCE, expectation.image)));
	const tolerance = entry.tolerance + 1 / 65535;
	await session.page.evaluate((u) => window.scmlHarness.load(u, { outputSignal: 1, style: 'color' }), session.url + 'conformance/' + entry.path);
	await session.page.evaluate((light) => window.scmlHarness.setLight(light), expectation.light);
	const asRendered = (result) => ({ width: result.width, height: result.height, data: floatsFromBase64(result.data) });
	assert.ok(worstError(asRendered(await renderCase(entry)), expected) <= tolerance, 'the unbroken decoder passes');
	const requested = await session.page.evaluate(() => window.scmlHarness.requestedTiles(0));
	const [x, y, width, height] = entry.region;
	const gltf = JSON.parse(fs.readFileSync(path.join(CONFORMANCE, entry.path), 'utf8'));
	const view = gltf.extensions.EXT_scml.views[0];
	const T = view.pyramid.tileSize;
	const planes = gltf.materials[0].extensions.EXT_scml.models[0].planes.length;
	const cores = (Math.floor((x + width - 1) / T) - Math.floor(x / T) + 1) * (Math.floor((y + height - 1) / T) - Math.floor(y / T) + 1);
	assert.equal(requested.length, cores * planes, `tiles read: ${requested.join(', ')}`);
	assert.ok(requested.every((url) => url.includes(`_files/${entry.level}/`)), 'every tile of the case\'s level');
	const maxLevel = Math.ceil(Math.log2(Math.max(view.width, view.height)));
	const levelHeight = Math.ceil(view.height / 2 ** (maxLevel - entry.level));
	const flipped = await renderCase(entry, entry.level, [x, levelHeight - y - height, width, height]);
	assert.ok(worstError(asRendered(flipped), expected) > tolerance, 'rows counted from the bottom fail');
	const finer = await renderCase(entry, entry.level + 1, entry.region);
	assert.ok(worstError(asRendered(finer), expected) > tolerance, 'the next finer level fails');
	assert.deepEqual(session.errors, [], 'no page errors');
});

// Every model type with every style it offers compiles and renders (three.js reports shader errors on the console).
const EXAMPLES = ['ptm_rgb', 'ptm_lrgb', 'hsh1_8bit', 'hsh2_16bit', 'hsh3_8bit', 'rbf_rgb', 'rbf_ycc', 'bilinear', 'lambertian', 'multispectral', 'tiles'];
test('every model type renders in every style it offers', { skip }, async () => {
	for (const name of EXAMPLES) {
		const info = await session.page.evaluate((u) => window.scmlHarness.load(u), `${session.url}conformance/files/valid/${name}.gltf`);
		assert.ok(info.styles.includes('color') && info.styles.length >= 7, `${name}: styles ${info.styles}`);
		for (const style of info.styles) {
			await session.page.evaluate((s) => window.scmlHarness.setStyle(s), style);
			const result = await session.page.evaluate(() => window.scmlHarness.render(0));
			const data = floatsFromBase64(result.data);
			assert.ok(data.some((v, i) => i % 4 !== 3 && v > 0.02), `${name} in ${style} is not black`);
		}
	}
	assert.deepEqual(session.errors, [], 'no shader or page errors');
});

test('a three.js app without the plugin sees the fallback material', { skip }, async () => {
	const plain = await session.page.evaluate((u) => window.scmlHarness.loadWithoutPlugin(u), `${session.url}conformance/files/valid/hsh2_16bit.gltf`);
	assert.equal(plain.scml, null);
	assert.deepEqual(plain.materials, [{ type: 'MeshStandardMaterial', map: true, normalMap: true, metalness: 0, roughness: 1 }]);
	const relit = await session.page.evaluate((u) => window.scmlHarness.load(u), `${session.url}conformance/files/valid/hsh2_16bit.gltf`);
	assert.equal(relit.state.modelId, 'hsh2');
});
