// One browser, one localhost server and one harness page per test module.

import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { serve } from './server.mjs';
import { launch, browserAvailable, CHROMIUM } from './browser.mjs';

export const REPOSITORY = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');
export const SCML = path.join(REPOSITORY, '.venv', 'bin', 'scml');

/**
 * Why the browser tests cannot run here, or null when they can. Under CI=true a missing browser is a failure, so
 * callers throw instead of skipping.
 */
export function missingBrowser() {
	if (browserAvailable()) return null;
	const message = `${CHROMIUM} is not installed (make setup installs Debian's chromium)`;
	if (process.env.CI === 'true') throw new Error(message);
	return message;
}

/** Why the browser tests that run the reference CLI cannot: no browser or no `.venv/bin/scml` (an error under CI). */
export function missingBrowserOrScml() {
	const browser = missingBrowser();
	if (browser) return browser;
	if (!fs.existsSync(SCML)) {
		if (process.env.CI === 'true') throw new Error(`${SCML} is missing (make setup creates it)`);
		return `${SCML} is missing (run make setup)`;
	}
	return null;
}

/**
 * Start the server (the repository at '/', extra mounts as given) and the browser, and open a page.
 *
 * @param {string} pagePath page to open, relative to the repository
 * @param {object} [mounts] more URL prefixes to folders
 * @returns {Promise<{page: object, url: string, context: object, close: function(): Promise<void>}>}
 */
export async function openSession(pagePath, mounts = {}) {
	const server = await serve({ '/': REPOSITORY, ...mounts });
	const browser = await launch();
	const page = await browser.context.newPage();
	const errors = [];
	page.on('pageerror', (error) => errors.push(error.message));
	await page.goto(server.url + pagePath);
	return {
		page, url: server.url, context: browser.context, errors,
		close: async () => {
			await browser.close();
			await server.close();
		},
	};
}

/** A base64 string of float32 values as a Float32Array. */
export function floatsFromBase64(text) {
	const bytes = Buffer.from(text, 'base64');
	const copy = new Uint8Array(bytes.length);
	copy.set(bytes);
	return new Float32Array(copy.buffer);
}
