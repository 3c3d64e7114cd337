// The EXT_scml viewer page: open a file (?file= or drag and drop), relight it by dragging or with the keyboard,
// zoom and pan, pick view, model, band and style, see annotations, layers and metadata.

import { WebGLRenderer, Scene, Box3, AmbientLight, DirectionalLight, LoadingManager, WebGLRenderTarget,
	UnsignedByteType, FloatType, RGBAFormat, NearestFilter, OrthographicCamera, Vector2 } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { SCMLPlugin } from '../three/SCMLPlugin.js';
import { STYLES } from '../three/glsl.js';
import { readParameters } from './params.js';
import { ViewCamera } from './camera.js';
import { LightWidget, discToLight } from './lightWidget.js';
import { AnnotationOverlay, loadAnnotations } from './annotations.js';
import { buildLayers } from './layers.js';
import { showMetadata } from './metadata.js';
import { previewSize as stagePreviewSize, takeEarlyPreviews, earlyPreviewsIssued, earlyContext } from './earlyStart.js';

// Phases of a load are marked (performance.mark 'scml:…') for the benchmark's breakdown.
performance.mark('scml:modules-loaded');
const $ = (id) => document.getElementById(id);
const stage = $('stage');
const canvas = $('canvas');
// The renderer is created once the early previews are being decoded (its creation blocks the main thread, which
// starts each decode); nothing draws before a file is loaded, and openFile waits for it. The options match
// earlyStart.js's CONTEXT_ATTRIBUTES (the context it may have created already).
let renderer = null;
const rendererReady = earlyPreviewsIssued().then(() => {
	renderer = new WebGLRenderer({ canvas, context: earlyContext() ?? undefined, antialias: false, preserveDrawingBuffer: true });
	performance.mark('scml:renderer-created');
	renderer.setPixelRatio(window.devicePixelRatio || 1);
	renderer.setClearColor(0x3a3a3a, 1);
});
const scene = new Scene();
// Only the fallback (core) materials use lights; the EXT_scml shaders relight themselves.
const fallbackLight = new DirectionalLight(0xffffff, 2.5);
scene.add(new AmbientLight(0xffffff, 0.2), fallbackLight, fallbackLight.target);
const viewCamera = new ViewCamera();
const overlay = new AnnotationOverlay($('annotation-overlay'), $('annotation-list'));
const widget = new LightWidget($('light-widget'), (light) => setLight(light));
// firstFrameMs: the first relit frame on screen (perhaps from previews); exactMs: the exact textures drawn.
// warmUpPrograms / firstFramePrograms: three.js programs after the warm-up draw and after the first frame.
const status = { firstFrameMs: null, exactMs: null, warmUpPrograms: null, firstFramePrograms: null, previewed: false, texturesDecodedMs: null, loading: false, error: null, file: null };
const parameters = (() => {
	try {
		return readParameters(location.search);
	} catch (error) {
		showError(error.message);
		return { styleParameters: {} };
	}
})();

let loaded = null; // {gltf, scml, json, folder, layers}
let shownView = 0; // a view index, or 'all'
let light = parameters.light ?? [0, 0, 1];
let renderPending = false;
let drawnOnce = false;

function showError(message) {
	status.error = message;
	$('error').textContent = message;
	$('error').hidden = false;
	$('progress').hidden = true;
}

// The bar moves in steps of 5 %: every change repaints the page, which SwiftShader rasterises on the same GPU
// thread that the first frame's WebGL work needs (a .glb's download reports hundreds of chunks).
let shownStep = null;
function progress(fraction, text) {
	$('progress').hidden = fraction === null;
	const step = fraction === null ? null : Math.floor(20 * Math.min(1, fraction));
	if (fraction === null || step === shownStep) {
		shownStep = step;
		return;
	}
	shownStep = step;
	$('progress-bar').style.width = `${5 * step}%`;
	$('progress-text').textContent = text;
}

function requestRender() {
	if (renderPending) return;
	renderPending = true;
	requestAnimationFrame(() => {
		renderPending = false;
		renderNow();
	});
}

// Draw the loaded scene once into one pixel (the canvas's bottom-left, redrawn by the first frame) while its textures
// still decode: SwiftShader compiles a program on its first draw, which otherwise delays the first frame by
// hundreds of milliseconds. The page's own scene (lights included) is used, so three.js reuses the program.
function warmUp(root) {
	const box = new Box3().setFromObject(root);
	if (box.isEmpty()) return;
	resize();
	const camera = new OrthographicCamera(box.min.x, box.max.x, box.max.y, box.min.y, 0.01, 1000);
	camera.position.set(0, 0, 100);
	camera.updateMatrixWorld();
	scene.add(root);
	renderer.setScissorTest(true);
	renderer.setScissor(0, 0, 1, 1);
	renderer.render(scene, camera);
	renderer.setScissorTest(false);
	scene.remove(root);
	status.warmUpPrograms = renderer.info.programs.length;
	performance.mark('scml:warm-up-drawn');
}

function renderNow() {
	// Nothing to draw before the first file: a draw of the empty scene would only wait for the GPU.
	if (!renderer || (!loaded && !drawnOnce)) return;
	drawnOnce = true;
	resize();
	status.tiles = loaded?.scml?.updateTiles(viewCamera.camera, renderer.domElement.width) ?? [];
	renderer.render(scene, viewCamera.camera);
	placeOverlay();
}

// A first frame needs no finer texels than the canvas shows at zoom 1; a zoom of the URL asks for more.
function previewSize() {
	return stagePreviewSize(stage, parameters.zoom ?? 1);
}

function resize() {
	const { clientWidth, clientHeight } = stage;
	const size = renderer.getSize(new Vector2());
	if (size.x !== clientWidth || size.y !== clientHeight) {
		renderer.setSize(clientWidth, clientHeight, false);
		viewCamera.setCanvasSize(clientWidth, clientHeight);
	}
}

function placeOverlay() {
	if (!loaded?.scml) return;
	overlay.place((viewIndex) => {
		if (shownView !== 'all' && shownView !== viewIndex) return null;
		const view = loaded.scml.views[viewIndex];
		if (!view) return null;
		const box = loaded.scml.bounds(viewIndex);
		return { toScreen: (x, y) => viewCamera.viewToScreen(x, y, box, view.width, view.height) };
	});
}

// --- state changes -------------------------------------------------------------------------------------------

function setLight(direction) {
	const length = Math.hypot(...direction);
	light = direction.map((v) => v / length);
	widget.set(light);
	fallbackLight.position.set(light[0], light[1], light[2]);
	loaded?.scml?.setLight(light);
	const elevation = (Math.asin(Math.min(1, light[2])) * 180) / Math.PI;
	const azimuth = ((Math.atan2(light[1], light[0]) * 180) / Math.PI + 360) % 360;
	$('light-readout').textContent = `light ${light.map((v) => v.toFixed(3)).join(', ')} (azimuth ${azimuth.toFixed(0)}°, elevation ${elevation.toFixed(0)}°)`;
	requestRender();
}

function frameShownView(zoom = 1, center = [0.5, 0.5]) {
	if (!loaded) return;
	let box, width, height;
	if (loaded.scml && shownView !== 'all') {
		const view = loaded.scml.views[shownView];
		box = loaded.scml.bounds(shownView);
		width = view.width;
		height = view.height;
	} else {
		box = new Box3().setFromObject(loaded.gltf.scene);
		width = 1000;
		height = Math.max(1, Math.round((1000 * (box.max.y - box.min.y)) / Math.max(1e-9, box.max.x - box.min.x)));
	}
	viewCamera.frame(box, width, height);
	viewCamera.set(zoom, center);
	requestRender();
}

async function runChange(change) {
	try {
		await change();
	} catch (error) {
		showError(error.message);
	}
	refreshPickers();
	requestRender();
}

function option(select, value, text, selected) {
	const element = document.createElement('option');
	element.value = value;
	element.textContent = text;
	element.selected = selected;
	select.appendChild(element);
}

function refreshPickers() {
	const scml = loaded?.scml;
	const viewPicker = $('view-picker'), modelPicker = $('model-picker'), bandPicker = $('band-picker'), stylePicker = $('style-picker');
	for (const picker of [viewPicker, modelPicker, bandPicker, stylePicker]) picker.replaceChildren();
	if (!scml) return;
	const viewIndex = shownView === 'all' ? 0 : shownView;
	scml.views.forEach((view) => option(viewPicker, view.index, `${view.name} (${view.side}, ${view.width}×${view.height})`, view.index === shownView));
	if (scml.views.length > 1) option(viewPicker, 'all', 'all views (cube net)', shownView === 'all');
	viewPicker.disabled = scml.views.length < 2;
	const models = scml.models(viewIndex);
	const active = scml.views[viewIndex]?.controllers[0]?.activeModel;
	for (const model of models) {
		const detail = model.type === 'hsh' ? `HSH order ${model.order}` : model.colorModel ? `${model.type} ${model.colorModel}` : model.type;
		option(modelPicker, model.id, `${model.name ?? model.id} (${detail})`, model.id === active?.id);
	}
	modelPicker.disabled = models.length < 2;
	const bands = scml.usedBands(viewIndex);
	for (const band of bands) option(bandPicker, band.index, band.name, band.index === (active?.band ?? 0));
	bandPicker.disabled = bands.length < 2;
	const styles = scml.availableStyles(viewIndex);
	const current = scml.views[viewIndex]?.controllers[0]?.state?.style;
	for (const style of styles) option(stylePicker, style, style, style === current);
	const holder = $('style-parameters');
	holder.replaceChildren();
	const defaults = STYLES[current]?.parameters ?? {};
	const values = { ...defaults, ...(scml.state.styleParameters ?? {}) };
	for (const name of Object.keys(defaults)) {
		const label = document.createElement('label');
		label.textContent = `${name} `;
		const input = document.createElement('input');
		input.type = 'range';
		input.dataset.parameter = name;
		const range = { exaggeration: [0.5, 10, 0.1], strength: [0.5, 20, 0.5], diffuse: [0, 1, 0.05], specular: [0, 2, 0.05], exponent: [1, 200, 1] }[name] ?? [0, 10, 0.1];
		[input.min, input.max, input.step] = range;
		input.value = values[name];
		input.addEventListener('input', () => {
			scml.setStyleParameter(name, Number(input.value));
			requestRender();
		});
		label.appendChild(input);
		holder.appendChild(label);
	}
}

// --- loading -------------------------------------------------------------------------------------------------

function disposeLoaded() {
	if (!loaded) return;
	scene.remove(loaded.gltf.scene);
	loaded.scml?.dispose();
	loaded = null;
}

/**
 * Load a file with the plugin and show it.
 *
 * @param {function(GLTFLoader, function): void} start begins loading with the loader and (onLoad, onProgress,
 *   onError) callbacks
 * @param {string} folder URL of the file's folder (for external annotations)
 * @param {string} label what to call the file in messages
 */
async function openFile(start, folder, label) {
	disposeLoaded();
	$('error').hidden = true;
	$('drop-hint').hidden = true;
	status.loading = true;
	status.firstFrameMs = status.exactMs = status.warmUpPrograms = status.firstFramePrograms = null;
	status.file = label;
	status.error = null;
	progress(0, `loading ${label}`);
	await rendererReady;
	let textureFraction = 0, byteFraction = 0, shown = false;
	const show = () => !shown && progress(0.5 * byteFraction + 0.5 * textureFraction, `loading ${label}: ${Math.round(100 * (0.5 * byteFraction + 0.5 * textureFraction))} %`);
	try {
		const gltf = await new Promise((resolve, reject) => {
			const loader = new GLTFLoader(start.manager);
			loader.register((parser) => new SCMLPlugin(parser, {
				model: parameters.model, style: parameters.style, light: parameters.light,
				styleParameters: parameters.styleParameters, band: parameters.band,
				previewSize: previewSize(), renderer, onRefined: requestRender, earlyPreviews: start.earlyPreviews, warmUp,
				onProgress: (done, total) => { textureFraction = done / Math.max(1, total); show(); },
			}));
			start(loader, resolve, (event) => {
				if (event.lengthComputable) byteFraction = event.loaded / event.total;
				show();
			}, reject);
		});
		status.texturesDecodedMs = performance.now();
		performance.mark('scml:gltf-loaded');
		const scml = gltf.userData.scml ?? null;
		const json = gltf.parser.json;
		loaded = { gltf, scml, json, folder, layers: [] };
		if (scml) scml.onTileReady = requestRender;
		scene.add(gltf.scene);
		const viewer = json.extensions?.EXT_scml?.viewer ?? {};
		const viewCount = scml?.views.length ?? 0;
		shownView = parameters.view ?? viewer.view ?? 0;
		if (shownView !== 'all' && !(shownView >= 0 && shownView < viewCount)) shownView = 0;
		if (!scml) shownView = 'all';
		light = scml?.state.light ?? light;
		setLight(light);
		frameShownView(parameters.zoom ?? viewer.zoom ?? 1, parameters.center ?? viewer.center ?? [0.5, 0.5]);
		refreshPickers();
		renderNow();
		// The first relit frame is on screen once the GPU has finished it.
		renderer.getContext().readPixels(0, 0, 1, 1, renderer.getContext().RGBA, renderer.getContext().UNSIGNED_BYTE, new Uint8Array(4));
		status.firstFrameMs = performance.now();
		status.firstFramePrograms = renderer.info.programs.length;
		status.previewed = scml?.controllers.some((controller) => controller.showsPreviews) ?? false;
		performance.mark('scml:first-frame');
		scml?.refined.then(() => {
			if (loaded?.scml !== scml) return;
			renderNow();
			status.exactMs = performance.now();
		});
		if (!scml) status.exactMs = status.firstFrameMs;
		shown = true;
		progress(null);
		showMetadata($('metadata'), json);
		if (!scml) showError(`${label}: no EXT_scml model this viewer supports; showing the core glTF material (the fallback)`);
		if (scml) {
			const { annotations, warning } = await loadAnnotations(scml.root, folder, (url) => start.manager?.resolveURL(url) ?? url);
			overlay.set(annotations, scml.views);
			if (warning) showError(warning);
			loaded.layers = await buildLayers(scml);
			showLayers();
			overlay.onHighlight = (id) => {
				for (const layer of loaded.layers) layer.setHighlight(layer.annotation === id);
				requestRender();
			};
		}
		requestRender();
	} catch (error) {
		disposeLoaded();
		showError(`${label}: ${error?.message ?? error}`);
	} finally {
		status.loading = false;
	}
}

function showLayers() {
	const list = $('layer-list');
	list.replaceChildren();
	for (const layer of loaded.layers) {
		const item = document.createElement('li');
		const box = document.createElement('input');
		box.type = 'checkbox';
		box.checked = layer.visible;
		box.addEventListener('change', () => {
			layer.setVisible(box.checked);
			requestRender();
		});
		item.append(box, ` ${layer.name}`);
		if (layer.annotation) item.addEventListener('mouseenter', () => overlay.highlight(layer.annotation));
		list.appendChild(item);
	}
	if (!loaded.layers.length) list.innerHTML = '<li class="empty">none</li>';
}

async function openUrl(url) {
	const absolute = new URL(url, location.href);
	const folder = new URL('./', absolute).href;
	const prefetch = window.scmlPrefetch;
	let start = (loader, onLoad, onProgress, onError) => loader.load(absolute.href, onLoad, onProgress, onError);
	if (prefetch?.url === absolute.href) {
		window.scmlPrefetch = null; // taken once: opening the same URL again fetches it again
		const early = await takeEarlyPreviews(absolute.href);
		start = (loader, onLoad, onProgress, onError) => {
			prefetch.onprogress = (loaded, total) => onProgress({ lengthComputable: total > 0, loaded, total });
			// GLTFLoader.parse throws (rather than calling onError) on some malformed input, such as a 2-byte file.
			prefetch.bytes.then((bytes) => {
				try {
					loader.parse(bytes, folder, onLoad, onError);
				} catch (error) {
					onError(error);
				}
			}, onError);
		};
		start.earlyPreviews = early?.previews;
	}
	return openFile(start, folder, absolute.pathname.split('/').pop());
}

// Dropped or chosen files: a .glb alone, or a .gltf with the files it names (mapped to blob: URLs by name).
function openFiles(files) {
	const list = [...files];
	const main = list.find((file) => /\.glb$/i.test(file.name)) ?? list.find((file) => /\.gltf$/i.test(file.name));
	if (!main) {
		showError('drop a .glb, or a .gltf together with its files');
		return Promise.resolve();
	}
	const folder = new URL('./dropped-files/', location.href).href;
	const blobs = new Map(list.map((file) => [file.name, URL.createObjectURL(file)]));
	const manager = new LoadingManager();
	manager.setURLModifier((url) => {
		if (!url.startsWith(folder)) return url;
		const name = decodeURIComponent(url.slice(folder.length));
		return blobs.get(name) ?? `data:,missing ${encodeURIComponent(name)}`;
	});
	const start = (loader, onLoad, onProgress, onError) => loader.load(folder + encodeURIComponent(main.name), onLoad, onProgress, onError);
	start.manager = manager;
	return openFile(start, folder, main.name);
}

// --- interaction ---------------------------------------------------------------------------------------------

function lightFromPointer(event) {
	const rect = canvas.getBoundingClientRect();
	const radius = Math.min(rect.width, rect.height) / 2;
	return discToLight((event.clientX - rect.left - rect.width / 2) / radius, -(event.clientY - rect.top - rect.height / 2) / radius);
}

let drag = null;
canvas.addEventListener('contextmenu', (event) => event.preventDefault());
canvas.addEventListener('pointerdown', (event) => {
	stage.focus();
	canvas.setPointerCapture(event.pointerId);
	const panning = event.button === 1 || event.button === 2 || event.shiftKey;
	drag = { panning, x: event.clientX, y: event.clientY };
	if (!panning) setLight(lightFromPointer(event));
});
canvas.addEventListener('pointermove', (event) => {
	if (!drag || !canvas.hasPointerCapture(event.pointerId)) return;
	if (drag.panning) {
		viewCamera.pan(event.clientX - drag.x, event.clientY - drag.y);
		drag.x = event.clientX;
		drag.y = event.clientY;
		requestRender();
	} else {
		setLight(lightFromPointer(event));
	}
});
canvas.addEventListener('pointerup', () => { drag = null; });
canvas.addEventListener('wheel', (event) => {
	event.preventDefault();
	const rect = canvas.getBoundingClientRect();
	viewCamera.zoomAt(Math.exp(-event.deltaY * 0.0015), event.clientX - rect.left, event.clientY - rect.top);
	requestRender();
}, { passive: false });

stage.addEventListener('keydown', (event) => {
	const step = event.altKey ? 0.01 : 0.05;
	const moves = { ArrowLeft: [-step, 0], ArrowRight: [step, 0], ArrowUp: [0, step], ArrowDown: [0, -step] };
	if (moves[event.key]) {
		event.preventDefault();
		if (event.shiftKey) {
			viewCamera.pan(-moves[event.key][0] * 400, moves[event.key][1] * 400);
			requestRender();
		} else {
			setLight(discToLight(light[0] + moves[event.key][0], light[1] + moves[event.key][1]));
		}
	} else if (event.key === '+' || event.key === '=') {
		viewCamera.zoomAt(1.25, stage.clientWidth / 2, stage.clientHeight / 2);
		requestRender();
	} else if (event.key === '-') {
		viewCamera.zoomAt(0.8, stage.clientWidth / 2, stage.clientHeight / 2);
		requestRender();
	} else if (event.key === '0') {
		frameShownView();
	} else if (event.key === 'l') {
		setLight([0, 0, 1]);
	}
});

$('view-picker').addEventListener('change', (event) => {
	shownView = event.target.value === 'all' ? 'all' : Number(event.target.value);
	frameShownView();
	refreshPickers();
});
$('model-picker').addEventListener('change', (event) => runChange(() => loaded.scml.setModel(event.target.value)));
$('band-picker').addEventListener('change', (event) => runChange(() => loaded.scml.setBand(Number(event.target.value), shownView === 'all' ? 0 : shownView)));
$('style-picker').addEventListener('change', (event) => runChange(() => loaded.scml.setStyle(event.target.value)));
$('file-input').addEventListener('change', (event) => openFiles(event.target.files));
stage.addEventListener('dragover', (event) => event.preventDefault());
stage.addEventListener('drop', (event) => {
	event.preventDefault();
	openFiles(event.dataTransfer.files);
});
new ResizeObserver(() => requestRender()).observe(stage);

// --- the page's API, used by the browser tests and the benchmark ----------------------------------------------

/**
 * Render a view at its pixel size (every pixel of the image evaluated once) and read it back.
 *
 * @param {number} [viewIndex]
 * @param {boolean} [float] float32 values instead of 8-bit display values
 * @returns {{width:number, height:number, data: Float32Array|Uint8Array}} RGBA, row 0 the view's top row
 */
function snapshot(viewIndex = 0, float = false) {
	const scml = loaded.scml;
	const view = scml.views[viewIndex];
	const box = scml.bounds(viewIndex);
	const camera = new OrthographicCamera(box.min.x, box.max.x, box.max.y, box.min.y, 0.01, 1000);
	camera.position.set(0, 0, 100);
	camera.updateMatrixWorld();
	const target = new WebGLRenderTarget(view.width, view.height, { type: float ? FloatType : UnsignedByteType,
		format: RGBAFormat, minFilter: NearestFilter, magFilter: NearestFilter });
	renderer.setRenderTarget(target);
	renderer.render(scene, camera);
	const rows = float ? new Float32Array(view.width * view.height * 4) : new Uint8Array(view.width * view.height * 4);
	renderer.readRenderTargetPixels(target, 0, 0, view.width, view.height, rows);
	renderer.setRenderTarget(null);
	target.dispose();
	const data = new rows.constructor(rows.length);
	const stride = view.width * 4;
	for (let y = 0; y < view.height; y++) data.set(rows.subarray((view.height - 1 - y) * stride, (view.height - y) * stride), y * stride);
	return { width: view.width, height: view.height, data };
}

/** Median time (ms) of `count` frames, each after a light change, rendering a view at its pixel size. */
function relightFrameMs(count = 9, viewIndex = 0) {
	const scml = loaded.scml;
	const view = scml.views[viewIndex];
	const box = scml.bounds(viewIndex);
	const camera = new OrthographicCamera(box.min.x, box.max.x, box.max.y, box.min.y, 0.01, 1000);
	camera.position.set(0, 0, 100);
	camera.updateMatrixWorld();
	const target = new WebGLRenderTarget(view.width, view.height, { type: UnsignedByteType, format: RGBAFormat });
	const gl = renderer.getContext();
	const pixel = new Uint8Array(4);
	const times = [];
	renderer.setRenderTarget(target);
	renderer.render(scene, camera); // compile and upload outside the timing
	gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
	for (let i = 0; i < count; i++) {
		const angle = (2 * Math.PI * i) / count;
		const start = performance.now();
		scml.setLight([0.6 * Math.cos(angle), 0.6 * Math.sin(angle), 0.8]);
		renderer.render(scene, camera);
		gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
		times.push(performance.now() - start);
	}
	renderer.setRenderTarget(null);
	target.dispose();
	scml.setLight(light);
	times.sort((a, b) => a - b);
	return { median: times[Math.floor(times.length / 2)], megapixels: (view.width * view.height) / 1e6 };
}

window.scmlViewer = {
	status,
	get scml() { return loaded?.scml ?? null; },
	get light() { return light; },
	get shownView() { return shownView; },
	open: openUrl,
	setLight,
	setStyle: (style, styleParameters) => runChange(() => loaded.scml.setStyle(style, styleParameters)),
	setModel: (id) => runChange(() => loaded.scml.setModel(id)),
	showView: (index) => { shownView = index; frameShownView(); refreshPickers(); },
	viewToScreen: (x, y, viewIndex = 0) => {
		const view = loaded.scml.views[viewIndex];
		return viewCamera.viewToScreen(x, y, loaded.scml.bounds(viewIndex), view.width, view.height);
	},
	renderNow,
	snapshot,
	relightFrameMs,
};

if (parameters.file) openUrl(parameters.file);
else $('drop-hint').hidden = false;
