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
/** The canvas's WebGL 2 context attributes: what three.js's WebGLRenderer asks for with main.js's options. */
export const CONTEXT_ATTRIBUTES = Object.freeze({ alpha: true, depth: true, stencil: false, antialias: false,
	premultipliedAlpha: true, preserveDrawingBuffer: true, powerPreference: 'default', failIfMajorPerformanceCaveat: false });
// The extensions three.js enables when its renderer starts and on its first draws: each first request is a
// synchronous round trip to the GPU process (tens of milliseconds each on a busy machine), made here instead.
const RENDERER_EXTENSIONS = ['EXT_color_buffer_float', 'WEBGL_clip_cull_distance', 'OES_texture_float_linear',
	'EXT_color_buffer_half_float', 'WEBGL_multisampled_render_to_texture', 'WEBGL_render_shared_exponent',
	'EXT_texture_filter_anisotropic', 'KHR_parallel_shader_compile', 'WEBGL_multi_draw', 'EXT_clip_control'];

// Create the canvas's context while three.js still loads (the main thread is otherwise idle then), once the early
// previews are being decoded (creating it blocks the main thread, which starts each decode): main.js's renderer
// takes this context.
let context = null;
function prepareContext() {
	const canvas = document.getElementById('canvas');
	context = canvas?.getContext('webgl2', CONTEXT_ATTRIBUTES) ?? null;
	if (!context) return;
	for (const name of RENDERER_EXTENSIONS) context.getExtension(name);
	context.flush();
	performance.mark('scml:context-created');
}

const prefetch = window.scmlPrefetch;
let started = prefetch ? whenStyled(() => start(prefetch)) : Promise.resolve(null);
const issued = started.then((early) => early?.previews.issued).then(() => {
	if (prefetch) prepareContext();
});

/** The canvas's WebGL 2 context if this module created it (with CONTEXT_ATTRIBUTES), else null. */
export function earlyContext() {
	return context;
}

/**
 * Settles once the early previews (if any) are being decoded and the context is made: main.js creates its WebGL
 * renderer after this, since that blocks the main thread (SwiftShader) and the decodes should be under way first.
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
