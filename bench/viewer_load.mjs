// Browser half of the viewer benchmark (bench/viewer_load.py builds the files and calls this).
//
// For each file: 5 cold loads of viewer/index.html?file=… in headless Chromium (a new page each time, nothing
// cached: the server sends no-store), first_frame_ms = navigation start to the first relit frame on screen (the
// page records performance.now() after a 1-pixel read-back of that frame; when the view is larger than the
// screen that frame is drawn from previews the browser resized); exact_frame_ms = navigation start to the first
// frame drawn from the exact full-resolution textures (for a pyramid: its base level, exact at that level);
// first_frame_bytes = the file's bytes that had arrived by the first frame; relight_ms_per_mp = the median frame
// time after a light change, rendering the view at its pixel size, per megapixel. The floor in the same run: the
// page fetching the file and its images and decoding every image with the browser's decoder, nothing else.
//
// usage: node bench/viewer_load.mjs FOLDER FILE... > results.json   (FILEs relative to FOLDER)

import fs from 'node:fs';
import path from 'node:path';
import { serve } from '../viewer/test/browser/server.mjs';
import { launch } from '../viewer/test/browser/browser.mjs';
import { REPOSITORY } from '../viewer/test/browser/session.mjs';
import { LOADS, median, openViewer, inFloorPage } from './viewer_bench.mjs';

// Runs in the page: fetch the file and its images and decode every image natively; milliseconds from navigation.
async function decodeFloor(url) {
	const response = await fetch(url);
	const bytes = new Uint8Array(await response.arrayBuffer());
	let json, binary = null;
	if (bytes[0] === 0x67 && bytes[1] === 0x6c && bytes[2] === 0x54 && bytes[3] === 0x46) {
		const view = new DataView(bytes.buffer);
		const jsonLength = view.getUint32(12, true);
		json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
		binary = bytes.subarray(20 + jsonLength + 8);
	} else {
		json = JSON.parse(new TextDecoder().decode(bytes));
	}
	const folder = new URL('./', url);
	await Promise.all((json.images ?? []).map(async (image) => {
		let blob;
		if (image.bufferView !== undefined) {
			const viewDef = json.bufferViews[image.bufferView];
			blob = new Blob([binary.subarray(viewDef.byteOffset ?? 0, (viewDef.byteOffset ?? 0) + viewDef.byteLength)], { type: image.mimeType });
		} else {
			blob = await (await fetch(new URL(image.uri, folder))).blob();
		}
		const bitmap = await createImageBitmap(blob, { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
		bitmap.close();
	}));
	return performance.now();
}

async function measure(context, base, file) {
	const firstFrames = [], exactFrames = [], floors = [], firstFrameBytes = [];
	let relight = null;
	for (let i = 0; i < LOADS; i++) {
		const opened = await openViewer(context, base, file);
		const page = opened.page;
		let status = opened.status;
		firstFrames.push(status.firstFrameMs);
		// Bytes of the file's resources that had arrived when the first frame was drawn (a pyramid's base level and
		// the tiles on screen; a flat file's planes) and how many of them were pyramid tiles.
		firstFrameBytes.push(await page.evaluate((firstFrameMs) => {
			const fetched = performance.getEntriesByType('resource')
				.filter((entry) => entry.name.includes('/bench-files/') && entry.responseEnd <= firstFrameMs);
			return { bytes: fetched.reduce((sum, entry) => sum + entry.encodedBodySize, 0),
				tiles: fetched.filter((entry) => /_files\/\d+\//.test(entry.name)).length };
		}, status.firstFrameMs));
		await page.waitForFunction(() => window.scmlViewer.status.exactMs !== null, null, { timeout: 300000 });
		status = await page.evaluate(() => window.scmlViewer.status);
		exactFrames.push(status.exactMs);
		if (i === LOADS - 1) relight = await page.evaluate(() => window.scmlViewer.relightFrameMs(9));
		await page.close();
		floors.push(await inFloorPage(context, base, decodeFloor, `${base}bench-files/${encodeURI(file)}`));
	}
	return { firstFrames, exactFrames, floors, relight, firstFrameBytes };
}

// Bytes of every file under a folder (a .gltf's images, and a pyramid's tile folders).
function folderBytes(folder) {
	return fs.readdirSync(folder, { withFileTypes: true }).reduce((sum, entry) => {
		const full = path.join(folder, entry.name);
		return sum + (entry.isDirectory() ? folderBytes(full) : fs.statSync(full).size);
	}, 0);
}

const [folder, ...files] = process.argv.slice(2);
const server = await serve({ '/': REPOSITORY, '/bench-files/': folder });
const records = [];
try {
	for (const file of files) {
		const browser = await launch();
		try {
			const { firstFrames, exactFrames, floors, relight, firstFrameBytes } = await measure(browser.context, server.url, file);
			const bytes = file.endsWith('.gltf') ? folderBytes(path.join(folder, path.dirname(file))) : fs.statSync(path.join(folder, file)).size;
			records.push({
				file, bytes,
				first_frame_ms: Math.round(median(firstFrames)),
				first_frame_bytes: median(firstFrameBytes.map((entry) => entry.bytes)),
				first_frame_tiles: median(firstFrameBytes.map((entry) => entry.tiles)),
				relight_ms_per_mp: Number((relight.median / relight.megapixels).toFixed(2)),
				exact_frame_ms: Math.round(median(exactFrames)),
				floor_ms: Math.round(median(floors)),
				first_frame_runs_ms: firstFrames.map(Math.round),
				floor_runs_ms: floors.map(Math.round),
				relight_frame_ms: Number(relight.median.toFixed(2)),
				megapixels: Number(relight.megapixels.toFixed(3)),
			});
			process.stderr.write(`${file}: first frame ${records.at(-1).first_frame_ms} ms, exact ${records.at(-1).exact_frame_ms} ms (floor ${records.at(-1).floor_ms} ms), relight ${records.at(-1).relight_ms_per_mp} ms/MP\n`);
		} finally {
			await browser.close();
		}
	}
} finally {
	await server.close();
}
process.stdout.write(JSON.stringify(records, null, 2) + '\n');
