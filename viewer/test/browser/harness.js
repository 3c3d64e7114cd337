// The page the browser tests drive: load a file with the EXT_scml plugin and read back what the shaders render.

import { WebGLRenderer } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { SCMLPlugin } from '../../src/three/SCMLPlugin.js';

const renderer = new WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
document.body.appendChild(renderer.domElement);
let loaded = null;

function toBase64(floats) {
	const bytes = new Uint8Array(floats.buffer, floats.byteOffset, floats.byteLength);
	let text = '';
	for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
	return btoa(text);
}

window.scmlHarness = {
	/** Load a file; options go to the plugin (model, style, light, outputSignal). Returns the view/model summary. */
	async load(url, options = {}) {
		if (loaded) loaded.userData.scml?.dispose();
		const loader = new GLTFLoader();
		loader.register((parser) => new SCMLPlugin(parser, options));
		loaded = await loader.loadAsync(url);
		const scml = loaded.userData.scml;
		return { views: scml.views.map((view) => ({ width: view.width, height: view.height, tiles: view.controllers.length })),
			models: scml.models(0), state: { modelId: scml.state.modelId, style: scml.state.style },
			styles: scml.availableStyles(0) };
	},
	/** Load a file without the plugin, as a generic three.js app does; returns what its materials are. */
	async loadWithoutPlugin(url) {
		const gltf = await new GLTFLoader().loadAsync(url);
		const materials = [];
		gltf.scene.traverse((object) => {
			if (object.isMesh) materials.push({ type: object.material.type, map: Boolean(object.material.map),
				normalMap: Boolean(object.material.normalMap), metalness: object.material.metalness, roughness: object.material.roughness });
		});
		return { materials, scml: gltf.userData.scml ?? null };
	},
	setLight(light) { loaded.userData.scml.setLight(light); },
	setStyle(style, parameters) { return loaded.userData.scml.setStyle(style, parameters); },
	setModel(id) { return loaded.userData.scml.setModel(id); },
	/**
	 * Deliberately break the light-dependent factors (multiply entry `index` of every material's lightBasis by
	 * `factor`), so that the tests can show that their comparison catches a wrong decoder.
	 */
	perturbLightBasis(index, factor) {
		for (const controller of loaded.userData.scml.controllers) {
			const basis = controller.material.uniforms.lightBasis?.value;
			if (basis && index < basis.length) basis[index] *= factor;
		}
	},
	/** Render a view at its pixel size; RGBA float32, top row first, base64. */
	render(viewIndex = 0) {
		const { width, height, data } = loaded.userData.scml.renderPixels(renderer, loaded.scene, viewIndex);
		return { width, height, data: toBase64(data) };
	},
	/** Render the region [x, y, width, height] (level pixels) of a level of a pyramid view, from its tiles; as render. */
	async renderRegion(viewIndex, level, [x, y, width, height]) {
		const result = await loaded.userData.scml.renderRegion(renderer, viewIndex, level, { x, y, width, height });
		return { width: result.width, height: result.height, data: toBase64(result.data) };
	},
	/** The tile URLs the pyramid view has requested so far, in order. */
	requestedTiles(viewIndex = 0) {
		return [...(loaded.userData.scml.pyramids.get(viewIndex)?.requested ?? [])];
	},
};
window.scmlHarnessReady = true;
