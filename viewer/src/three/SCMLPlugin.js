// The three.js GLTFLoader plugin for EXT_scml.
//
//     import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
//     import { SCMLPlugin } from './src/three/SCMLPlugin.js';
//     const loader = new GLTFLoader();
//     loader.register((parser) => new SCMLPlugin(parser));
//     const gltf = await loader.loadAsync('object.glb');
//     gltf.userData.scml.setLight([0.5, 0.3, 0.81]);   // relight every view
//
// A material with a model this plugin supports becomes a ShaderMaterial that relights in GLSL; a material with no
// supported model, and every app that does not register the plugin, gets the core glTF material (the fallback).

import { SCMLMaterialController } from './SCMLMaterialController.js';
import { SCMLScene } from './SCMLScene.js';
import { describeAsset, selectModel } from '../core/describe.js';

export const EXTENSION_NAME = 'EXT_scml';

export class SCMLPlugin {
	/**
	 * @param {object} parser the GLTFLoader parser
	 * @param {object} [options] initial state that overrides the file's viewer settings (SCML-VIEWER-1):
	 *   `model` (id), `style`, `styleParameters`, `light` ([x, y, z], z > 0), `band`, `outputSignal`
	 *   (0 display values, 1 the model's own signal space) and `onProgress(loaded, total)` for decoded textures;
	 *   for a faster first frame: `previewSize` (the longer side in device pixels the first frame is drawn at:
	 *   larger images are first shown from browser-resized previews, then exactly; `onRefined()` is called when
	 *   the exact textures are bound), `earlyPreviews` (app/earlyPreviews.js: previews decoded while a .glb
	 *   downloads), `renderer` (the WebGLRenderer: exact textures upload as they decode) and `warmUp(scene)`
	 *   (called once the loaded scene's materials have their shaders, before their textures have decoded: an app
	 *   draws it once, e.g. into one pixel, so the GPU compiles the programs while the textures decode; the load
	 *   still resolves only when every texture is bound)
	 */
	constructor(parser, options = {}) {
		this.name = EXTENSION_NAME;
		this.parser = parser;
		this.options = options;
		this.controllers = new Map();
		this.loadedTextures = 0;
		this.requestedTextures = 0;
		this.applied = []; // the first apply of every material, awaited in afterRoot when materials resolve early
	}

	get root() {
		return this.parser.json.extensions?.[EXTENSION_NAME];
	}

	beforeRoot() {
		if (!this.root) return null;
		performance.mark('scml:json-parsed');
		// Rejects another MAJOR version (SCML-COMPAT-5) and files whose views cannot be laid out.
		this.description = describeAsset(this.parser.json);
		this.selections = this.description.views.map((view) => this.chooseModel(view.index));
		return null;
	}

	// SCML-COMPAT-4 for one view: the model asked for (when the view has it), then the viewer's, then the first.
	chooseModel(viewIndex) {
		const wanted = this.options.model;
		if (wanted !== undefined) {
			try {
				return selectModel(this.description, { view: viewIndex, model: wanted });
			} catch {
				// this view has no such model: choose as if none was asked for
			}
		}
		return selectModel(this.description, { view: viewIndex });
	}

	/** The initial state from the options, then the file's viewer settings, then the defaults. */
	initialState() {
		const viewer = this.root?.viewer ?? {};
		const options = this.options;
		return {
			modelId: options.model ?? viewer.model,
			style: options.style ?? viewer.style ?? 'color',
			styleParameters: { ...(viewer.styleParameters ?? {}), ...(options.styleParameters ?? {}) },
			light: options.light ?? viewer.lights?.[0] ?? [0, 0, 1],
			band: options.band,
			normalSource: viewer.normalSource,
			albedoSource: viewer.albedoSource,
			outputSignal: options.outputSignal ?? 0,
		};
	}

	loadMaterial(materialIndex) {
		const described = this.description?.materials[materialIndex];
		if (!described || described.view === null) return null;
		const selection = this.selections[described.view];
		// On the fallback path (SCML-COMPAT-7) the material shows its unlit base colour (and any maps it has), as
		// a decoder must; an app without this plugin gets the lit core material instead.
		const { previewSize, renderer, onRefined, earlyPreviews, warmUp } = this.options;
		const controller = new SCMLMaterialController(this.parser, described, () => this.textureDecoded(),
			{ previewSize, renderer, onRefined, earlyPreviews, fallback: selection.kind !== 'model', shaderEarly: Boolean(warmUp) });
		this.controllers.set(materialIndex, controller);
		// GLTFLoader records this only for its own materials; clones of ours inherit it (see afterRoot).
		this.parser.associations.set(controller.material, { materials: materialIndex });
		const modelId = selection.kind === 'model' ? selection.id : null;
		const applied = controller.apply({ ...this.initialState(), modelId });
		if (!warmUp) return applied.then(() => controller.material);
		// The material is handed to the loader with its shader; afterRoot waits for its textures.
		this.applied.push(applied);
		applied.catch(() => {}); // reported through the race below or afterRoot
		return Promise.race([controller.shaderReady, applied]).then(() => controller.material);
	}

	textureDecoded() {
		this.loadedTextures += 1;
		this.options.onProgress?.(this.loadedTextures, this.parser.json.textures?.length ?? this.loadedTextures);
	}

	async afterRoot(result) {
		if (!this.root) return;
		// GLTFLoader gives a mesh without normals a flat-shaded clone of its material; a clone would not follow the
		// controller's light and textures, so the controller's own material is put back.
		const byIndex = new Map([...this.controllers].map(([index, controller]) => [index, controller.material]));
		result.scene.traverse((object) => {
			if (!object.isMesh) return;
			const index = this.parser.associations.get(object.material)?.materials;
			const material = byIndex.get(index);
			if (material && object.material !== material) {
				object.material.dispose();
				object.material = material;
			}
		});
		if (this.options.warmUp && this.applied.length) {
			this.options.warmUp(result.scene);
			await Promise.all(this.applied);
		}
		const nodes = await this.parser.getDependencies('node');
		const scene = new SCMLScene(this.description, [...this.controllers.values()], nodes);
		result.userData.scml = scene;
		result.scene.userData.scml = scene;
	}
}
