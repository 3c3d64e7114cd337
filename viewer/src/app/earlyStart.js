// Started by the page before main.js (a module of its own, without three.js, so it runs while three.js still loads):
// the previews of the first frame's planes of the ?file= URL, from the inline script's fetch (earlyPreviews.js).

import { readParameters } from './params.js';
import { startEarlyPreviews } from './earlyPreviews.js';

/**
 * The longer side, in device pixels, of the stage at zoom 1 times a zoom: a first frame needs no finer texels.
 *
 * @param {HTMLElement} stage the element the canvas fills
 * @param {number} [zoom] the zoom the first frame opens at (values below 1 count as 1)
 * @returns {number} pixels, at least 1
 */
export function previewSize(stage, zoom = 1) {
	return Math.ceil(Math.max(stage.clientWidth, stage.clientHeight, 1) * (window.devicePixelRatio || 1) * Math.max(1, zoom));
}

// The stage's size is known once the style sheet applies (a module script does not wait for it). When it already
// does, the previews start now, not a microtask later: main.js's module evaluation would come first.
function whenStyled(then) {
	const sheet = document.querySelector('link[rel=stylesheet]');
	if (!sheet || sheet.sheet) return Promise.resolve(then());
	return new Promise((resolve) => {
		sheet.addEventListener('load', resolve, { once: true });
		sheet.addEventListener('error', resolve, { once: true });
	}).then(then);
}

function start(prefetch) {
	let parameters;
	try {
		parameters = readParameters(location.search);
	} catch {
		return null; // main.js reports the bad parameter
	}
	const longerSide = previewSize(document.getElementById('stage'), parameters.zoom ?? 1);
	return { url: prefetch.url, longerSide, previews: startEarlyPreviews(prefetch, { view: parameters.view === 'all' ? 0 : parameters.view,
		model: parameters.model, style: parameters.style, longerSide }) };
}

performance.mark('scml:early-start');
const prefetch = window.scmlPrefetch;
let started = prefetch ? whenStyled(() => start(prefetch)) : Promise.resolve(null);
const issued = started.then((early) => early?.previews.issued);

/**
 * Settles once the early previews (if any) are under way: main.js creates its WebGL renderer after this, since that
 * blocks the main thread for a long time (SwiftShader) and the image requests and decodes should be out first.
 *
 * @returns {Promise<void>}
 */
export function earlyPreviewsIssued() {
	return issued;
}

/**
 * The early previews of a URL, when this page started them for it (once: a second open of the URL starts afresh).
 *
 * @param {string} url the absolute URL being opened
 * @returns {Promise<{longerSide: number, previews: object}|null>}
 */
export async function takeEarlyPreviews(url) {
	const early = await started;
	if (!early || early.url !== url) return null;
	started = null;
	return early;
}
