// Where a cold load of the viewer page goes: one cold load of viewer/index.html?file=… in headless Chromium, with the
// page's performance marks ('scml:…'), the resource timings of the file and its images, and the main thread's
// long tasks; printed as a timeline in milliseconds from navigation start.
//
// usage: node bench/viewer_profile.mjs FOLDER FILE [--trace OUT.json]   (FILE relative to FOLDER)

import fs from 'node:fs';
import { serve } from '../viewer/test/browser/server.mjs';
import { launch } from '../viewer/test/browser/browser.mjs';
import { REPOSITORY } from '../viewer/test/browser/session.mjs';

const [folder, file, ...rest] = process.argv.slice(2);
const traceAt = rest.indexOf('--trace');
const tracePath = traceAt >= 0 ? rest[traceAt + 1] : null;
// SCML_VIEWER_ROOT: serve another checkout's viewer/ (to compare two versions in one run).
const server = await serve({ '/': process.env.SCML_VIEWER_ROOT || REPOSITORY, '/bench-files/': folder });
const browser = await launch();
try {
	const page = await browser.context.newPage();
	let cdp = null;
	const traceEvents = [];
	if (tracePath) {
		cdp = await browser.context.newCDPSession(page);
		cdp.on('Tracing.dataCollected', ({ value }) => traceEvents.push(...value));
		await cdp.send('Tracing.start', { categories: 'blink.user_timing,devtools.timeline,disabled-by-default-devtools.timeline,v8.execute,blink,gpu,disabled-by-default-v8.cpu_profiler', transferMode: 'ReportEvents' });
	}
	await page.addInitScript(() => {
		window.scmlLongTasks = [];
		try {
			new PerformanceObserver((list) => {
				for (const entry of list.getEntries()) window.scmlLongTasks.push([Math.round(entry.startTime), Math.round(entry.duration)]);
			}).observe({ type: 'longtask', buffered: true });
		} catch { /* no long-task timing */ }
	});
	await page.goto(`${server.url}viewer/index.html?file=${encodeURIComponent(`/bench-files/${file}`)}`);
	await page.waitForFunction(() => window.scmlViewer?.status.exactMs != null || window.scmlViewer?.status.error, null, { timeout: 300000 });
	const report = await page.evaluate(() => {
		const status = window.scmlViewer.status;
		const marks = performance.getEntriesByType('mark').map((m) => [m.name, Math.round(m.startTime)]);
		const resources = performance.getEntriesByType('resource').filter((r) => !/node_modules|\/src\//.test(r.name))
			.map((r) => [r.name.split('/').pop(), Math.round(r.startTime), Math.round(r.responseStart), Math.round(r.responseEnd), r.encodedBodySize]);
		const modules = performance.getEntriesByType('resource').filter((r) => /node_modules|\/src\//.test(r.name));
		const moduleEnd = Math.round(Math.max(...modules.filter((r) => !/Worker/.test(r.name)).map((r) => r.responseEnd)));
		const early = modules.filter((r) => /earlyStart|earlyPreviews|describe|three.core/.test(r.name))
			.map((r) => [r.name.split('/').pop(), Math.round(r.startTime), Math.round(r.responseEnd)]);
		return { early, firstFrameMs: Math.round(status.firstFrameMs), exactMs: Math.round(status.exactMs), previewed: status.previewed, error: status.error,
			marks, resources, moduleCount: modules.length, moduleEnd, longTasks: window.scmlLongTasks };
	});
	console.log(JSON.stringify(report, null, 1));
	if (cdp) {
		const done = new Promise((resolve) => cdp.once('Tracing.tracingComplete', resolve));
		await cdp.send('Tracing.end');
		await done;
		fs.writeFileSync(tracePath, JSON.stringify({ traceEvents }));
	}
} finally {
	await browser.close();
	await server.close();
}
