// The app-facing side of a loaded EXT_scml file: its views, models, bands and maps, and one state (model, style,
// light) applied to every material, so tiles of a view always agree (SCML-TILE-4).

import { Box3, OrthographicCamera, WebGLRenderTarget, FloatType, RGBAFormat, NearestFilter, Scene } from 'three';
import { STYLES } from './glsl.js';
import { PyramidTiles } from './pyramidTiles.js';

export class SCMLScene {
	/**
	 * @param {object} description the file as core/describe.js describes it
	 * @param {SCMLMaterialController[]} controllers one per EXT_scml material this viewer relights
	 * @param {object[]} nodes the three.js objects of json.nodes, by index
	 */
	constructor(description, controllers, nodes) {
		this.description = description;
		this.root = description.root;
		this.controllers = controllers;
		this.nodes = nodes;
		this.views = description.views.map((view) => ({
			index: view.index,
			name: view.name ?? `view ${view.index}`,
			side: view.side,
			width: view.width,
			height: view.height,
			controllers: controllers.filter((controller) => controller.viewIndex === view.index),
			nodeIndices: view.tiles.map((tile) => tile.node),
		}));
		this.bands = description.bands;
		// Pyramid views stream the tiles of the level that fits the screen over their base level.
		this.onTileReady = null;
		this.pyramids = new Map(); // view index -> PyramidTiles
		for (const view of description.views) {
			const controller = this.views[view.index].controllers[0];
			const node = nodes[view.tiles[0].node];
			if (view.pyramid && controller && node?.isMesh) {
				this.pyramids.set(view.index, new PyramidTiles(controller, view.pyramid, view, node, () => this.onTileReady?.()));
			}
		}
		const first = controllers[0]?.state;
		this.state = first ? { ...first } : { style: 'color', light: [0, 0, 1] };
		this.listeners = new Set();
	}

	/**
	 * Before drawing a frame: show the pyramid tiles the camera needs (and request the missing ones).
	 *
	 * @param {object} camera the OrthographicCamera of the frame
	 * @param {number} drawingWidth the drawing buffer's width in pixels
	 * @returns {object[]} per pyramid view, {view, level (null: the base level suffices), wanted: tile keys}
	 */
	updateTiles(camera, drawingWidth) {
		return [...this.pyramids].map(([view, tiles]) => ({ view, ...tiles.update(camera, drawingWidth) }));
	}

	/** Settles when every material shows its exact textures (previews of the first frame replaced). */
	get refined() {
		return Promise.all(this.controllers.map((controller) => controller.refined)).then(() => undefined);
	}

	/** Call `listener(state)` after every change of state (model, style, light, parameters). */
	onChange(listener) {
		this.listeners.add(listener);
		return () => this.listeners.delete(listener);
	}

	changed() {
		for (const listener of this.listeners) listener(this.state);
	}

	/** The supported models of a view: [{id, type, band, signal, name}] in the file's order. */
	models(viewIndex = 0) {
		const controller = this.views[viewIndex]?.controllers[0];
		return (controller?.models ?? []).map((model) => ({ id: model.id, type: model.type, band: model.band,
			signal: model.signal, name: model.name, order: model.order, colorModel: model.colorModel }));
	}

	/** The styles every material of a view can render with its current model. */
	availableStyles(viewIndex = 0) {
		const controllers = this.views[viewIndex]?.controllers ?? [];
		if (!controllers.length) return [];
		return Object.keys(STYLES).filter((style) => controllers.every((controller) =>
			controller.availableStyles(controller.activeModel).includes(style)));
	}

	/** The bands that hold a supported model or a map in a view. */
	usedBands(viewIndex = 0) {
		const used = new Set();
		for (const controller of this.views[viewIndex]?.controllers ?? []) {
			for (const model of controller.models) used.add(model.band);
			for (const map of controller.maps) used.add(map.band);
		}
		return this.bands.filter((band) => used.has(band.index));
	}

	async update(change) {
		const next = { ...this.state, ...change };
		await Promise.all(this.controllers.map((controller) => {
			const modelId = controller.model(next.modelId) ? next.modelId : controller.activeModel?.id;
			return controller.apply({ ...next, modelId });
		}));
		const reference = this.controllers[0]?.state;
		this.state = { ...next, style: reference?.style ?? next.style, modelId: next.modelId };
		this.changed();
	}

	/** Show the model of that id in every view that has it (its textures load on first use). */
	setModel(modelId) {
		return this.update({ modelId });
	}

	/** Show the first model of a band (and its maps in the map styles). */
	setBand(band, viewIndex = 0) {
		const model = this.models(viewIndex).find((candidate) => candidate.band === band);
		return this.update({ band, modelId: model?.id ?? this.state.modelId });
	}

	/** Switch style (a key of the registry) and optionally its parameters; unknown styles give `color`. */
	setStyle(style, styleParameters) {
		return this.update({ style, styleParameters: styleParameters ?? this.state.styleParameters });
	}

	/** Set one numeric parameter of the current style, without reloading anything. */
	setStyleParameter(name, value) {
		for (const controller of this.controllers) controller.setStyleParameter(name, value);
		this.state.styleParameters = { ...(this.state.styleParameters ?? {}), [name]: value };
		this.changed();
	}

	/** Set the light direction (view frame, z > 0; normalised here) of every material. */
	setLight(light) {
		for (const controller of this.controllers) controller.setLight(light);
		const length = Math.hypot(...light);
		this.state.light = light.map((v) => v / length);
		this.changed();
	}

	/** World-space bounds of a view's quads. */
	bounds(viewIndex = 0) {
		const box = new Box3();
		for (const index of this.views[viewIndex]?.nodeIndices ?? []) {
			const node = this.nodes[index];
			if (node) {
				node.updateWorldMatrix(true, true);
				box.expandByObject(node);
			}
		}
		return box;
	}

	/**
	 * Render one view at its pixel size into a float target and read it back.
	 *
	 * @param {object} renderer a THREE.WebGLRenderer (WebGL 2 with EXT_color_buffer_float)
	 * @param {object} sceneRoot the loaded glTF scene
	 * @param {number} [viewIndex]
	 * @returns {{width:number, height:number, data: Float32Array}} RGBA floats, row 0 the view's top row
	 */
	renderPixels(renderer, sceneRoot, viewIndex = 0) {
		const view = this.views[viewIndex];
		const box = this.bounds(viewIndex);
		const camera = new OrthographicCamera(box.min.x, box.max.x, box.max.y, box.min.y, 0.01, 1000);
		camera.position.set(0, 0, box.max.z + 10);
		camera.updateMatrixWorld();
		camera.updateProjectionMatrix();
		const target = new WebGLRenderTarget(view.width, view.height, { type: FloatType, format: RGBAFormat,
			minFilter: NearestFilter, magFilter: NearestFilter, depthBuffer: true });
		const wrapper = new Scene();
		const parent = sceneRoot.parent;
		wrapper.add(sceneRoot);
		const previous = renderer.getRenderTarget();
		renderer.setRenderTarget(target);
		renderer.setClearColor(0x000000, 0);
		renderer.clear();
		renderer.render(wrapper, camera);
		const rows = new Float32Array(view.width * view.height * 4);
		renderer.readRenderTargetPixels(target, 0, 0, view.width, view.height, rows);
		renderer.setRenderTarget(previous);
		if (parent) parent.add(sceneRoot);
		target.dispose();
		// GL rows start at the bottom; images start at the top.
		const data = new Float32Array(rows.length);
		const stride = view.width * 4;
		for (let y = 0; y < view.height; y++) data.set(rows.subarray((view.height - 1 - y) * stride, (view.height - y) * stride), y * stride);
		return { width: view.width, height: view.height, data };
	}

	dispose() {
		for (const tiles of this.pyramids.values()) tiles.dispose();
		for (const controller of this.controllers) controller.dispose();
	}
}
