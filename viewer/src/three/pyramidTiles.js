// Streaming the tiles of a pyramid view (DeepZoom layout): the view's own quad shows the base level (the
// material's textures); over it, the tiles of the level that fits the screen, only those on screen, each a quad
// with its own textures and the view's shader. Tiles are cached up to a bound; requests for tiles that leave the
// screen (or the level) are aborted.

import { BufferGeometry, Float32BufferAttribute, Mesh, ShaderMaterial, DoubleSide, Vector3 } from 'three';
import { tileExtension, tilePath, tilesMeetingRegion } from '../core/pyramid.js';
import { decodeTexture, resolveInsideFolder } from './textures.js';

/** Tiles kept (decoded, on the GPU) at most, visible ones included. */
export const TILE_CACHE_SIZE = 64;

export class PyramidTiles {
	/**
	 * @param {object} controller the SCMLMaterialController of the view's material
	 * @param {object} geometry the view's pyramid (core/pyramid.js pyramidGeometry)
	 * @param {object} view the view as core/describe.js describes it (width, height)
	 * @param {object} node the view's three.js mesh (its uv attribute maps the view onto it)
	 * @param {function} onChange called when a tile is ready to be drawn
	 */
	constructor(controller, geometry, view, node, onChange) {
		this.controller = controller;
		this.geometry = geometry;
		this.view = view;
		this.node = node;
		this.onChange = onChange;
		this.entries = new Map(); // `${level}/${column}_${row}` -> {level, column, row, abort, mesh, textures, used}
		this.extensions = new Map(); // pyramid uri -> Promise of 'png' | 'jpg'
		this.requested = []; // tile URLs fetched, in order (for tests and benchmarks)
		this.clock = 0;
		this.onScreen = new Set(); // keys of the tiles the last update wanted
		this.uvToLocal = uvMapping(node.geometry);
		controller.onApplied = () => this.clear(); // another style or model binds other textures
	}

	/**
	 * Show the tiles a camera needs and request the missing ones.
	 *
	 * @param {object} camera the OrthographicCamera drawing the scene
	 * @param {number} drawingWidth the drawing buffer's width in pixels
	 * @returns {{level: number|null, wanted: string[]}} the level drawn over the base (null: the base suffices)
	 */
	update(camera, drawingWidth) {
		const bindings = this.controller.pyramidBindings;
		const wanted = new Set();
		const { level, columns, rows } = bindings ? this.visibleTiles(camera, drawingWidth) : { level: null };
		if (level !== null) {
			for (let row = rows[0]; row <= rows[1]; row += 1) {
				for (let column = columns[0]; column <= columns[1]; column += 1) wanted.add(`${level}/${column}_${row}`);
			}
		}
		this.clock += 1;
		for (const [key, entry] of this.entries) {
			const keep = wanted.has(key);
			if (entry.mesh) entry.mesh.visible = keep;
			if (keep) entry.used = this.clock;
			else if (entry.abort) this.drop(key); // still loading and no longer on screen: cancel it
		}
		this.onScreen = wanted;
		for (const key of wanted) if (!this.entries.has(key)) this.load(key, bindings);
		this.evict(wanted);
		return { level, wanted: [...wanted] };
	}

	/**
	 * Load the tiles of one level whose cores meet a region (SCML-PYR-16), through the same cache as `update`,
	 * for a read-back of that region at the level's pixel size (SCMLScene.renderRegion).
	 *
	 * @param {number} level 0..maxLevel, the levels at or below baseLevel included (every level has tiles)
	 * @param {{x: number, y: number, width: number, height: number}} region in level pixels, inside the level
	 * @returns {Promise<object[]>} the tiles' entries: {level, column, row, rect, mesh}
	 * @throws {Error} when the region is not inside the level or a tile cannot be read
	 */
	async regionTiles(level, region) {
		const bindings = this.controller.pyramidBindings;
		if (!bindings) throw new Error('this state binds a texture without pyramid (the fallback?): no tiles to read');
		const { columns, rows } = tilesMeetingRegion(this.geometry, level, region);
		const keys = [];
		for (let row = rows[0]; row <= rows[1]; row += 1) {
			for (let column = columns[0]; column <= columns[1]; column += 1) keys.push(`${level}/${column}_${row}`);
		}
		this.clock += 1;
		for (const key of keys) {
			if (!this.entries.has(key) || this.entries.get(key).error) {
				this.drop(key);
				this.load(key, bindings);
			}
			this.entries.get(key).used = this.clock;
		}
		const entries = await Promise.all(keys.map((key) => this.entries.get(key).ready));
		const failed = entries.find((entry) => !entry.mesh);
		if (failed) throw new Error(`pyramid tile ${failed.level}/${failed.column}_${failed.row}: ${failed.error?.message ?? 'dropped while loading'}`);
		this.evict(new Set(keys));
		return entries.map((entry) => ({ ...entry, rect: this.geometry.tileRect(entry.level, entry.column, entry.row) }));
	}

	// The fitting level (the coarsest whose pixels are no larger than the screen's) and its tiles on screen.
	visibleTiles(camera, drawingWidth) {
		const { geometry, view } = this;
		this.node.updateWorldMatrix(true, false);
		const toLocal = this.node.matrixWorld.clone().invert();
		const a = new Vector3(camera.left, camera.top, 0).add(new Vector3(camera.position.x, camera.position.y, 0)).applyMatrix4(toLocal);
		const b = new Vector3(camera.right, camera.bottom, 0).add(new Vector3(camera.position.x, camera.position.y, 0)).applyMatrix4(toLocal);
		const [u0, v0] = this.uvToLocal.inverse(a), [u1, v1] = this.uvToLocal.inverse(b);
		const viewPixelsPerScreenPixel = (Math.abs(u1 - u0) * view.width) / Math.max(1, drawingWidth);
		const fitting = Math.ceil(geometry.maxLevel - Math.log2(Math.max(viewPixelsPerScreenPixel, 2 ** -30)));
		const level = Math.min(geometry.maxLevel, Math.max(0, fitting));
		if (level <= geometry.baseLevel) return { level: null };
		const size = geometry.levelSize(level);
		const clamp = (value, high) => Math.min(high, Math.max(0, value));
		const x0 = clamp(Math.min(u0, u1), 1) * size.width, x1 = clamp(Math.max(u0, u1), 1) * size.width;
		const y0 = clamp(Math.min(v0, v1), 1) * size.height, y1 = clamp(Math.max(v0, v1), 1) * size.height;
		if (x1 <= x0 || y1 <= y0) return { level: null }; // the view is off screen
		const T = geometry.tileSize;
		const last = geometry.tileGrid(level);
		return { level, columns: [Math.floor(x0 / T), Math.min(last.columns - 1, Math.ceil(x1 / T) - 1)],
			rows: [Math.floor(y0 / T), Math.min(last.rows - 1, Math.ceil(y1 / T) - 1)] };
	}

	// The tiles' container is the base texture's (SCML-PYR-10): the pyramid's mimeType, else the image's.
	extension(image, textureIndex) {
		if (!this.extensions.has(image.uri)) {
			const source = this.controller.parser.json.images?.[this.controller.definition(textureIndex).source];
			this.extensions.set(image.uri, tileExtension(image, source, async () => (await this.controller.bytesOfTexture(textureIndex)).bytes));
		}
		return this.extensions.get(image.uri);
	}

	url(relative, folder) {
		const url = resolveInsideFolder(relative, folder);
		const manager = this.controller.parser.options.manager;
		return manager ? manager.resolveURL(url) : url;
	}

	load(key, bindings) {
		const [level, column, row] = key.split(/[/_]/).map(Number);
		const abort = new AbortController();
		const entry = { level, column, row, abort, mesh: null, textures: [], used: this.clock, error: null, ready: null };
		this.entries.set(key, entry);
		entry.ready = this.fill(key, entry, bindings).then(() => entry);
	}

	// Fetch and decode a tile's images into its entry (which stays empty, with its error, when that fails).
	async fill(key, entry, bindings) {
		const { level, column, row, abort } = entry;
		const folder = this.controller.parser.options.path || './';
		const rect = this.geometry.tileRect(level, column, row);
		try {
			const decoded = await Promise.all(bindings.map(async ([uniform, image, textureIndex]) => {
				const extension = await this.extension(image, textureIndex);
				const url = this.url(tilePath(image.uri, level, column, row, extension), folder);
				this.requested.push(url);
				const response = await fetch(url, { signal: abort.signal });
				if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
				const bytes = new Uint8Array(await response.arrayBuffer());
				const tile = await decodeTexture(bytes, extension === 'png' ? 'image/png' : 'image/jpeg', { magFilter: 9729, minFilter: 9729 });
				if (tile.width !== rect.width || tile.height !== rect.height) {
					tile.texture.dispose();
					throw new Error(`${url} is ${tile.width} × ${tile.height}, not ${rect.width} × ${rect.height}`);
				}
				return [uniform, tile.texture];
			}));
			if (this.entries.get(key) !== entry) {
				for (const [, texture] of decoded) texture.dispose();
				return;
			}
			entry.textures = decoded.map(([, texture]) => texture);
			entry.mesh = this.tileMesh(level, column, row, rect, decoded);
			entry.mesh.visible = this.onScreen.has(key); // a tile read for a region only is not drawn on screen
			entry.abort = null;
			this.node.add(entry.mesh);
			this.onChange();
		} catch (error) {
			if (this.entries.get(key) === entry) {
				entry.abort = null; // failed: stays in the cache as an empty entry, so it is not requested again
				entry.error = error;
				if (error.name !== 'AbortError') console.warn(`pyramid tile ${key}: ${error.message}`);
			}
		}
	}

	// A quad over the tile's core (the overlap lies outside it, so that linear filtering at the core's edges reads
	// the neighbour's texels and the seams do not show), drawn over the base level.
	tileMesh(level, column, row, rect, textures) {
		const { geometry, view } = this;
		const size = geometry.levelSize(level);
		const scale = 2 ** (geometry.maxLevel - level);
		const T = geometry.tileSize;
		const cx0 = column * T, cy0 = row * T;
		const cx1 = Math.min(size.width, (column + 1) * T), cy1 = Math.min(size.height, (row + 1) * T);
		const corners = [[cx0, cy0], [cx1, cy0], [cx0, cy1], [cx1, cy1]];
		const positions = [], uvs = [];
		for (const [x, y] of corners) {
			positions.push(...this.uvToLocal.forward(Math.min(1, (x * scale) / view.width), Math.min(1, (y * scale) / view.height)));
			uvs.push((x - rect.x) / rect.width, (y - rect.y) / rect.height);
		}
		const quad = new BufferGeometry();
		quad.setAttribute('position', new Float32BufferAttribute(positions, 3));
		quad.setAttribute('uv', new Float32BufferAttribute(uvs, 2));
		quad.setIndex([0, 2, 1, 1, 2, 3]);
		const base = this.controller.material;
		const uniforms = { ...base.uniforms }; // shared uniform objects: the light and parameters follow the view's
		for (const [uniform, texture] of textures) uniforms[uniform] = { value: texture };
		const material = new ShaderMaterial({ vertexShader: base.vertexShader, fragmentShader: base.fragmentShader, uniforms,
			side: DoubleSide, depthTest: false, depthWrite: false });
		const mesh = new Mesh(quad, material);
		mesh.renderOrder = 1 + level / 100; // over the base quad, finer levels over coarser ones
		mesh.name = `pyramid tile ${level}/${column}_${row}`;
		mesh.frustumCulled = false;
		return mesh;
	}

	drop(key) {
		const entry = this.entries.get(key);
		if (!entry) return;
		this.entries.delete(key);
		entry.abort?.abort();
		if (entry.mesh) {
			this.node.remove(entry.mesh);
			entry.mesh.geometry.dispose();
			entry.mesh.material.dispose();
		}
		for (const texture of entry.textures) texture.dispose();
	}

	// Least recently wanted tiles leave first; the ones on screen stay even above the bound.
	evict(wanted) {
		if (this.entries.size <= TILE_CACHE_SIZE) return;
		const candidates = [...this.entries].filter(([key]) => !wanted.has(key)).sort((a, b) => a[1].used - b[1].used);
		for (const [key] of candidates.slice(0, this.entries.size - TILE_CACHE_SIZE)) this.drop(key);
	}

	clear() {
		for (const key of [...this.entries.keys()]) this.drop(key);
		this.onChange();
	}

	dispose() {
		this.clear();
	}
}

// The affine map between the view's texture coordinates (u right, v down) and the node's local positions, from the
// quad's own vertices.
function uvMapping(geometry) {
	const position = geometry.attributes.position, uv = geometry.attributes.uv;
	const point = (i) => new Vector3(position.getX(i), position.getY(i), position.getZ(i));
	const find = (u, v) => {
		for (let i = 0; i < uv.count; i += 1) if (Math.abs(uv.getX(i) - u) < 1e-6 && Math.abs(uv.getY(i) - v) < 1e-6) return i;
		throw new Error('a pyramid view\'s quad has no vertex at texture coordinates (0, 0), (1, 0) or (0, 1)');
	};
	const origin = point(find(0, 0));
	const du = point(find(1, 0)).sub(origin), dv = point(find(0, 1)).sub(origin);
	return {
		forward: (u, v) => origin.clone().addScaledVector(du, u).addScaledVector(dv, v).toArray(),
		// Projection on the quad's axes (they are orthogonal for a view's rectangle).
		inverse: (local) => {
			const d = local.clone().sub(origin);
			return [d.dot(du) / du.lengthSq(), d.dot(dv) / dv.lengthSq()];
		},
	};
}
