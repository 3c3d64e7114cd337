// What the browser halves of the viewer benchmarks (viewer_load.mjs, viewer_pyramid.mjs) share: the number of cold
// loads, the median, opening the viewer page on a benchmark file until its first frame, and a floor measured in a
// fresh page of the test harness.

export const LOADS = 5;

export function median(values) {
	const sorted = [...values].sort((a, b) => a - b);
	return sorted[Math.floor(sorted.length / 2)];
}

// A new page of viewer/index.html on FILE (served under /bench-files/, QUERY appended), once its first relit frame
// is on screen; throws the viewer's own error message when it reports one. Returns the page and the viewer's status.
export async function openViewer(context, base, file, query = '') {
	const page = await context.newPage();
	await page.goto(`${base}viewer/index.html?file=${encodeURIComponent(`/bench-files/${file}`)}${query}`);
	await page.waitForFunction(() => window.scmlViewer?.status.firstFrameMs != null || window.scmlViewer?.status.error, null, { timeout: 300000 });
	const status = await page.evaluate(() => window.scmlViewer.status);
	if (status.error) throw new Error(`${file}: ${status.error}`);
	return { page, status };
}

// FLOOR(ARGUMENT) evaluated in a fresh page of the test harness (nothing of the viewer loaded), which is then closed.
export async function inFloorPage(context, base, floor, argument) {
	const page = await context.newPage();
	await page.goto(`${base}viewer/test/browser/harness.html`);
	try {
		return await page.evaluate(floor, argument);
	} finally {
		await page.close();
	}
}
