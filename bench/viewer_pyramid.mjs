// Browser half of the pyramid viewer benchmark (bench/viewer_pyramid.py makes or finds the file and calls this).
//
// 5 cold loads of viewer/index.html?file=… (a new page each time; the server sends no-store). Per load: the first
// relit frame (navigation start to the page's firstFrameMs: the base level, the material's own textures) and the
// bytes fetched by then; then the frame with every on-screen tile of the fitting level drawn (all tile requests
// settled), its bytes and tile requests. Bytes are the response bodies of the page's requests of the file's
// folder (resource timing, same origin). The floor, in the same run and a fresh page: fetching the same base
// images and tiles and decoding each with the browser's decoder (createImageBitmap), nothing else.
//
// Two scenes: the whole view on opening, and its centre zoomed 8 times (zoom=8 in the URL).
//
// usage: node bench/viewer_pyramid.mjs FOLDER FILE.gltf > record.json

import { serve } from '../viewer/test/browser/server.mjs';
import { launch } from '../viewer/test/browser/browser.mjs';
import { REPOSITORY } from '../viewer/test/browser/session.mjs';
import { LOADS, median, openViewer, inFloorPage } from './viewer_bench.mjs';

// Runs in the page: bytes of the responses from the file's folder until now, and the URLs.
function fetched() {
	const entries = performance.getEntriesByType('resource').filter((entry) => entry.name.includes('/bench-files/'));
	return { bytes: entries.reduce((sum, entry) => sum + entry.encodedBodySize, 0), urls: entries.map((entry) => entry.name) };
}

// Runs in the page: fetch every URL and decode the images natively; milliseconds from navigation.
async function decodeFloor(urls) {
	await Promise.all(urls.map(async (url) => {
		const blob = await (await fetch(url)).blob();
		if (!/\.(png|jpe?g)$/i.test(url)) return;
		const bitmap = await createImageBitmap(blob, { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
		bitmap.close();
	}));
	return performance.now();
}

async function measure(browser, server, folder, file, query) {
	const runs = [];
	for (let i = 0; i < LOADS; i++) {
		const { page, status: first } = await openViewer(browser.context, server.url, file, query);
		const firstFetched = await page.evaluate(fetched);
		await page.waitForFunction(() => {
			const tiles = window.scmlViewer.scml.pyramids.get(0);
			return tiles && window.scmlViewer.status.tiles?.length && [...tiles.entries.values()].every((entry) => entry.abort === null);
		}, null, { timeout: 300000 });
		const tiles = await page.evaluate(() => {
			window.scmlViewer.renderNow();
			const gl = document.getElementById('canvas').getContext('webgl2');
			gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
			const pyramid = window.scmlViewer.scml.pyramids.get(0);
			return { ms: performance.now(), level: window.scmlViewer.status.tiles[0].level, requests: pyramid.requested.length,
				drawn: [...pyramid.entries.values()].filter((entry) => entry.mesh?.visible).length };
		});
		const tilesFetched = await page.evaluate(fetched);
		const viewSize = await page.evaluate(() => ({ width: window.scmlViewer.scml.views[0].width, height: window.scmlViewer.scml.views[0].height }));
		await page.close();
		const floor = await inFloorPage(browser.context, server.url, decodeFloor, tilesFetched.urls);
		runs.push({ first: first.firstFrameMs, firstBytes: firstFetched.bytes, tiles, tilesBytes: tilesFetched.bytes, floor, viewSize });
		process.stderr.write(`${query || '(fit)'} load ${i + 1}: first frame ${Math.round(first.firstFrameMs)} ms (${firstFetched.bytes} B), level ${tiles.level} `
			+ `${tiles.drawn} tiles ${Math.round(tiles.ms)} ms (${tilesFetched.bytes} B), floor ${Math.round(floor)} ms\n`);
	}
	return {
		query, width: runs[0].viewSize.width, height: runs[0].viewSize.height,
		first_frame_ms: Math.round(median(runs.map((run) => run.first))),
		first_frame_bytes: median(runs.map((run) => run.firstBytes)),
		level: runs[0].tiles.level,
		tiles_drawn: runs[0].tiles.drawn,
		tile_requests: runs[0].tiles.requests,
		tiles_ms: Math.round(median(runs.map((run) => run.tiles.ms))),
		tiles_bytes: median(runs.map((run) => run.tilesBytes)),
		floor_ms: Math.round(median(runs.map((run) => run.floor))),
		first_frame_runs_ms: runs.map((run) => Math.round(run.first)),
		tiles_runs_ms: runs.map((run) => Math.round(run.tiles.ms)),
		floor_runs_ms: runs.map((run) => Math.round(run.floor)),
	};
}

// The whole view (the base level suffices on an 800 x 600 page) and the centre zoomed 8 times (the full level).
const SCENES = ['', '&zoom=8&center=0.5,0.5'];
const [folder, file] = process.argv.slice(2);
const server = await serve({ '/': REPOSITORY, '/bench-files/': folder });
const browser = await launch();
const records = [];
try {
	for (const query of SCENES) records.push(await measure(browser, server, folder, file, query));
} finally {
	await browser.close();
	await server.close();
}
process.stdout.write(JSON.stringify({ file, scenes: records }, null, 2) + '\n');
