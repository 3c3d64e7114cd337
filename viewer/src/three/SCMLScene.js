// The app-facing side of a loaded EXT_scml file: its views, models, bands and maps, and one state (model, style,
// light) applied to every material, so tiles of a view always agree (SCML-TILE-4).

import { Box3, BufferGeometry, Float32BufferAttribute, FloatType, Mesh, NearestFilter, OrthographicCamera, RGBAFormat, Scene,
	WebGLRenderTarget } from 'three';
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
		const wrapper = new Scene();
		const parent = sceneRoot.parent;
		wrapper.add(sceneRoot);
		try {
			return { width: view.width, height: view.height, data: readBack(renderer, wrapper, camera, view.width, view.height) };
		} finally {
			if (parent) parent.add(sceneRoot);
		}
	}

	/**
	 * Render a region of one level of a pyramid view at that level's pixel size (SCML-PYR-14, SCML-PYR-16): one output
	 * pixel per level pixel, each from the tile whose core holds it (SCML-PYR-15), with the view's shader.
	 *
	 * @param {object} renderer a THREE.WebGLRenderer (WebGL 2 with EXT_color_buffer_float)
	 * @param {number} viewIndex a pyramid view
	 * @param {number} level 0..maxLevel (DeepZoom numbering)
	 * @param {{x: number, y: number, width: number, height: number}} region in level pixels, row 0 at the top
	 * @returns {Promise<{width: number, height: number, data: Float32Array}>} RGBA floats, row 0 the region's top row
	 */
	async renderRegion(renderer, viewIndex, level, region) {
		const tiles = this.pyramids.get(viewIndex);
		if (!tiles) throw new Error(`view ${viewIndex} has no pyramid`);
		await this.refined;
		const entries = await tiles.regionTiles(level, region);
		// Level pixels as world units, y up: the camera frames the region exactly, so pixel centres are texel centres.
		const scene = new Scene();
		const T = tiles.geometry.tileSize, size = tiles.geometry.levelSize(level);
		const quads = [];
		for (const { column, row, rect, mesh } of entries) {
			const x0 = Math.max(region.x, column * T), x1 = Math.min(region.x + region.width, (column + 1) * T, size.width);
			const y0 = Math.max(region.y, row * T), y1 = Math.min(region.y + region.height, (row + 1) * T, size.height);
			const positions = [], uvs = [];
			for (const [x, y] of [[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) {
				positions.push(x, -y, 0);
				uvs.push((x - rect.x) / rect.width, (y - rect.y) / rect.height);
			}
			const quad = new BufferGeometry();
			quad.setAttribute('position', new Float32BufferAttribute(positions, 3));
			quad.setAttribute('uv', new Float32BufferAttribute(uvs, 2));
			quad.setIndex([0, 2, 1, 1, 2, 3]);
			quads.push(quad);
			const core = new Mesh(quad, mesh.material); // the tile's textures, the view's shader and light
			core.frustumCulled = false;
			scene.add(core);
		}
		const camera = new OrthographicCamera(region.x, region.x + region.width, -region.y, -(region.y + region.height), 0.01, 100);
		camera.position.set(0, 0, 10);
		camera.updateMatrixWorld();
		camera.updateProjectionMatrix();
		try {
			return { width: region.width, height: region.height, data: readBack(renderer, scene, camera, region.width, region.height) };
		} finally {
			for (const quad of quads) quad.dispose();
		}
	}

	dispose() {
		for (const tiles of this.pyramids.values()) tiles.dispose();
		for (const controller of this.controllers) controller.dispose();
	}
}

// Render a scene into a width × height float target and read it back, rows from the top (GL's start at the bottom).
function readBack(renderer, scene, camera, width, height) {
	const target = new WebGLRenderTarget(width, height, { type: FloatType, format: RGBAFormat,
		minFilter: NearestFilter, magFilter: NearestFilter, depthBuffer: true });
	const previous = renderer.getRenderTarget();
	const rows = new Float32Array(width * height * 4);
	try {
		renderer.setRenderTarget(target);
		renderer.setClearColor(0x000000, 0);
		renderer.clear();
		renderer.render(scene, camera);
		renderer.readRenderTargetPixels(target, 0, 0, width, height, rows);
	} finally {
		renderer.setRenderTarget(previous);
		target.dispose();
	}
	const data = new Float32Array(rows.length);
	const stride = width * 4;
	for (let y = 0; y < height; y++) data.set(rows.subarray((height - 1 - y) * stride, (height - y) * stride), y * stride);
	return data;
}
