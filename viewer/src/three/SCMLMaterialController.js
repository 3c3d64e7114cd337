// One EXT_scml material (a view or a tile): its ShaderMaterial, the textures it has loaded, and its current state.

import { ShaderMaterial, Vector3, Vector2, DoubleSide, DataTexture, RGBAFormat, UnsignedByteType, LinearFilter } from 'three';
import { fragmentShader, VERTEX_SHADER, FALLBACK_FRAGMENT_SHADER, STYLES } from './glsl.js';
import { shaderLayout } from './models.js';
import { lightBasis } from './lightWeights.js';
import { imageBytes, decodeTexture, decodePreview, previewTexture } from './textures.js';

const MAP_SEMANTICS = ['normal', 'albedo', 'ambient', 'depth'];

// What a texture uniform holds while its texture decodes, when the shader is set early (8-bit RGBA, linearly
// filtered, as the previews are: SwiftShader specialises its sampling code by texture format).
let placeholder = null;
function placeholderTexture() {
	if (!placeholder) {
		placeholder = new DataTexture(new Uint8Array([128, 128, 128, 255]), 1, 1, RGBAFormat, UnsignedByteType);
		placeholder.magFilter = placeholder.minFilter = LinearFilter;
		placeholder.generateMipmaps = false;
		placeholder.flipY = false;
		placeholder.needsUpdate = true;
	}
	return placeholder;
}

export class SCMLMaterialController {
	/**
	 * @param {object} parser the GLTFLoader parser
	 * @param {object} described the material as core/describe.js describes it (models, maps, annotation layers)
	 * @param {function} [onTexture] called after each texture this material decodes
	 * @param {object} [options] `previewSize` (pixels, > 0): the first state is drawn from reduced-resolution
	 *   previews of images more than twice that size, then the exact textures replace them and `onRefined()` is
	 *   called; `renderer`: a WebGLRenderer that uploads each exact texture as soon as it is decoded;
	 *   `fallback`: the view shows its core material's unlit base colour (SCML-COMPAT-7), no model;
	 *   `earlyPreviews`: {get(imageIndex) → Promise of a preview or null} started before the file was parsed;
	 *   `shaderEarly`: the first apply sets its shader (texture uniforms holding a 1×1 placeholder) before its
	 *   textures have decoded and resolves `shaderReady`, so that an app can compile the program while they decode
	 */
	constructor(parser, described, onTexture, options = {}) {
		this.parser = parser;
		const materialIndex = described.index;
		this.materialIndex = materialIndex;
		this.described = described;
		this.viewIndex = described.view;
		this.tileIndex = described.tile;
		this.maps = described.maps.filter((map) => map.texture !== null);
		// On the fallback path (SCML-COMPAT-4: no model the whole view supports) no model is shown.
		this.isFallback = Boolean(options.fallback);
		this.models = this.isFallback ? [] : described.models.filter((model) => model.supported);
		this.onTexture = onTexture;
		this.textures = new Map(); // texture index -> Promise of a decoded texture
		this.images = new Map(); // image index -> Promise of its bytes, kept while a preview awaits its exact texture
		this.previewSize = options.previewSize ?? 0;
		this.renderer = options.renderer ?? null;
		this.onRefined = options.onRefined ?? null;
		this.earlyPreviews = options.earlyPreviews ?? null;
		this.generation = 0;
		this.shaderEarly = Boolean(options.shaderEarly);
		/** Resolves once the material has the shader of its first state (with `shaderEarly`, before its textures). */
		this.shaderReady = new Promise((resolve) => { this.resolveShaderReady = resolve; });
		/** Settles when the textures of the latest state are the exact ones (at once when no preview was drawn). */
		this.refined = Promise.resolve();
		this.state = null;
		this.material = new ShaderMaterial({
			vertexShader: VERTEX_SHADER,
			fragmentShader: 'void main() { gl_FragColor = vec4(0.5, 0.5, 0.5, 1.0); }',
			uniforms: {},
			side: DoubleSide,
		});
		this.material.name = parser.json.materials[materialIndex].name ?? `EXT_scml material ${materialIndex}`;
		// Not enumerable: Material.copy serialises userData, and a controller refers back to the loader.
		Object.defineProperty(this.material.userData, 'scml', { value: this, enumerable: false });
	}

	/** The model of this material with that id, or undefined. */
	model(id) {
		return this.models.find((model) => model.id === id);
	}

	/** Maps of a semantic; with a band, of that band only. */
	mapsOf(semantic, band) {
		return this.maps.filter((map) => map.semantic === semantic && (band === undefined || map.band === band));
	}

	/**
	 * The map a style reads for a semantic: the viewer settings' source (band and method) when this material has it,
	 * else the first map of the band, else the first map of that semantic.
	 */
	chooseMap(semantic, band, source) {
		const candidates = this.mapsOf(semantic);
		if (source) {
			const exact = candidates.find((map) => map.band === (source.band ?? 0) && (source.method === undefined || map.method === source.method));
			if (exact) return exact;
		}
		return this.mapsOf(semantic, band)[0] ?? candidates[0];
	}

	/** Which styles this material can render with a model (or none); on the fallback path `color` is the base colour. */
	availableStyles(model) {
		const band = model?.band ?? 0;
		return Object.keys(STYLES).filter((style) => STYLES[style].needs.every((need) => {
			if (need === 'model') return Boolean(model) || (this.isFallback && style === 'color');
			return Boolean(this.chooseMap(need, band));
		}));
	}

	definition(index) {
		const definition = this.parser.json.textures?.[index];
		if (!definition) throw new Error(`texture ${index} does not exist`);
		return definition;
	}

	// One fetch per image while both a preview and the exact texture need its bytes.
	bytes(imageIndex) {
		if (!this.images.has(imageIndex)) this.images.set(imageIndex, this.earlyPreviews?.bytes(imageIndex) ?? imageBytes(this.parser, imageIndex));
		return this.images.get(imageIndex);
	}

	/** The bytes of a glTF texture's image (fetched again if its decode has released them). */
	bytesOfTexture(index) {
		return imageBytes(this.parser, this.definition(index).source);
	}

	// One decode per glTF texture, shared by every plane and map of this material that names it.
	texture(index) {
		if (!this.textures.has(index)) {
			const definition = this.definition(index);
			const sampler = this.parser.json.samplers?.[definition.sampler] ?? {};
			const promise = this.bytes(definition.source)
				.then(({ bytes, mimeType }) => decodeTexture(bytes, mimeType, sampler))
				.then((decoded) => {
					this.images.delete(definition.source);
					if (this.renderer) this.renderer.initTexture(decoded.texture);
					this.onTexture?.();
					return decoded;
				});
			this.textures.set(index, promise);
		}
		return this.textures.get(index);
	}

	// A reduced-resolution preview of a texture (null when its image is small enough to load exactly at once).
	preview(index, longerSide) {
		if (this.textures.has(index)) return Promise.resolve(null);
		const definition = this.definition(index);
		const decode = () => this.bytes(definition.source).then(({ bytes, mimeType }) => decodePreview(bytes, mimeType, longerSide));
		if (!this.earlyPreviews) return decode();
		return this.earlyPreviews.get(definition.source).then((early) => (early ? previewTexture(early) : decode()));
	}

	/**
	 * Load what a state needs and switch the shader to it.
	 *
	 * @param {object} state {modelId, style, light [x,y,z], styleParameters, normalSource, albedoSource, outputSignal}
	 * @returns {Promise<void>}
	 */
	async apply(state) {
		const model = this.model(state.modelId) ?? null;
		const band = model?.band ?? state.band ?? 0;
		let style = STYLES[state.style] ? state.style : 'color';
		if (!this.availableStyles(model).includes(style)) style = model ? 'color' : this.availableStyles(null)[0];
		if (!style) throw new Error(`material ${this.materialIndex} has no model or map this viewer can show`);
		const needs = new Set(STYLES[style].needs);
		const uniforms = {
			lightDirection: { value: new Vector3(0, 0, 1) },
			outputSignal: { value: state.outputSignal ?? 0 },
		};
		// Uniform objects are set in place: three.js keeps the objects of a compiled material, not the names.
		const set = (name, value) => {
			if (uniforms[name]) uniforms[name].value = value;
			else uniforms[name] = { value };
		};
		const generation = ++this.generation;
		const previewSize = this.previewSize;
		this.previewSize = 0; // only the first frame is worth a preview: later states reuse the exact textures
		const pending = [];
		const refinements = []; // [texture index, bind(decoded)] of the textures bound as previews
		const textureUniforms = []; // names of the texture uniforms, for the placeholders of an early shader
		const bind = (index, use, uniformName) => {
			textureUniforms.push(uniformName);
			if (!(previewSize > 0)) {
				pending.push(this.texture(index).then(use));
				return;
			}
			pending.push(this.preview(index, previewSize).then((preview) => {
				if (!preview) return this.texture(index).then(use);
				use(preview);
				refinements.push([index, use, preview.texture]);
				return undefined;
			}));
		};
		const pyramidBindings = []; // [uniform name, pyramid image, texture index] for the tiles of a pyramid view
		const boundMaps = new Set();
		const useMap = (name, map) => {
			boundMaps.add(name);
			pyramidBindings.push([`${name}Map`, map.pyramid, map.texture]);
			const channels = map.offset.length === 3 ? 3 : 1;
			const expand = (list) => new Vector3(list[0], list[channels === 3 ? 1 : 0], list[channels === 3 ? 2 : 0]);
			set(`${name}Offset`, expand(map.offset));
			set(`${name}Scale`, expand(map.scale));
			set(`${name}Channels`, channels);
			set(`${name}Srgb`, map.transfer === 'srgb' ? 1 : 0);
			if (name === 'depth') set('depthRange', depthRange(map, { data: null }));
			bind(map.texture, (decoded) => {
				set(`${name}Map`, decoded.texture);
				if (name === 'depth') set('depthRange', depthRange(map, decoded));
			}, `${name}Map`);
		};
		let layout = null;
		const fallback = needs.has('model') && !model;
		if (fallback) {
			needs.delete('model');
			const { baseColorFactor, baseColorTexture } = this.described.fallback;
			set('baseColorFactor', new Vector3(...baseColorFactor.slice(0, 3)));
			set('hasBaseColorMap', baseColorTexture ? 1 : 0);
			if (baseColorTexture) bind(baseColorTexture.texture, (decoded) => set('baseColorMap', decoded.texture), 'baseColorMap');
		}
		if (needs.has('model')) {
			layout = shaderLayout(model);
			if (model.type === 'lambertian') {
				useMap('normal', model.normalMap);
				useMap('albedo', model.albedoMap);
			}
			const offsets = [], scales = [];
			model.planes.forEach((plane, i) => {
				const grey = plane.coefficients.length === 1;
				offsets.push(grey ? new Vector3(plane.offset[0], 0, 0) : new Vector3(...plane.offset));
				scales.push(grey ? new Vector3(plane.scale[0], 0, 0) : new Vector3(...plane.scale));
				bind(plane.texture, (decoded) => set(`plane${i}`, decoded.texture), `plane${i}`);
				pyramidBindings.push([`plane${i}`, plane.pyramid, plane.texture]);
			});
			if (offsets.length) {
				uniforms.planeOffset = { value: offsets };
				uniforms.planeScale = { value: scales };
			}
			uniforms.lightBasis = { value: new Float32Array(Math.max(1, layout.lightBasisLength)) };
		}
		for (const semantic of MAP_SEMANTICS) {
			if (!needs.has(semantic) || boundMaps.has(semantic)) continue;
			const source = semantic === 'normal' ? state.normalSource : semantic === 'albedo' ? state.albedoSource : undefined;
			useMap(semantic, this.chooseMap(semantic, band, source));
		}
		const parameters = { ...STYLES[style].parameters, ...(state.styleParameters ?? {}) };
		for (const [name, value] of Object.entries(parameters)) {
			if (typeof value === 'number' && Object.hasOwn(STYLES[style].parameters, name)) uniforms[name] = { value };
		}
		const shader = fallback ? FALLBACK_FRAGMENT_SHADER : fragmentShader(layout, style);
		const setShader = () => {
			this.material.uniforms = uniforms;
			this.material.fragmentShader = shader;
			this.material.needsUpdate = true;
		};
		if (this.shaderEarly) {
			// Texture uniforms are set in place when their textures arrive: the compiled program stays.
			this.shaderEarly = false;
			for (const name of textureUniforms) if (!uniforms[name]) uniforms[name] = { value: placeholderTexture() };
			setShader();
			this.resolveShaderReady();
		}
		await Promise.all(pending);
		this.state = { ...state, modelId: model?.id ?? null, style, band };
		this.activeModel = model;
		if (this.material.uniforms !== uniforms || this.material.fragmentShader !== shader) setShader();
		this.resolveShaderReady();
		// Tiles can stand in for the base textures only when every texture this state binds has a pyramid.
		this.pyramidBindings = !fallback && pyramidBindings.every(([, image]) => image) ? pyramidBindings : null;
		this.onApplied?.();
		this.setLight(state.light ?? [0, 0, 1]);
		this.showsPreviews = refinements.length > 0;
		this.refined = refinements.length ? this.refine(refinements, generation) : Promise.resolve();
	}

	// After the first frame (a macrotask later, so that the caller draws it first) decode the exact textures and
	// bind them all at once, so no frame mixes previews and exact planes.
	async refine(refinements, generation) {
		await new Promise((resolve) => setTimeout(resolve, 0));
		const exact = await Promise.all(refinements.map(([index]) => this.texture(index)));
		if (generation !== this.generation) return; // a later state has bound its own textures
		refinements.forEach(([, use], i) => use(exact[i]));
		this.showsPreviews = false;
		for (const [, , preview] of refinements) {
			preview.dispose();
			preview.image.close();
		}
		this.onRefined?.();
	}

	/** Set the light direction (normalised here; lz must be > 0) and recompute the per-frame basis uniforms. */
	setLight(light) {
		const length = Math.hypot(light[0], light[1], light[2]);
		if (!(length > 0) || !(light[2] > 0)) throw new Error('a light direction needs a positive Z component');
		const unit = light.map((v) => v / length);
		if (this.material.uniforms.lightDirection) this.material.uniforms.lightDirection.value.set(...unit);
		if (this.state) this.state.light = unit;
		const model = this.activeModel;
		if (model && this.material.uniforms.lightBasis && model.type !== 'lambertian') {
			this.material.uniforms.lightBasis.value = lightBasis(model, unit);
		}
	}

	/** Set a numeric style parameter of the current style. */
	setStyleParameter(name, value) {
		if (this.material.uniforms[name]) this.material.uniforms[name].value = value;
		if (this.state) this.state.styleParameters = { ...(this.state.styleParameters ?? {}), [name]: value };
	}

	dispose() {
		for (const promise of this.textures.values()) promise.then((decoded) => decoded.texture.dispose(), () => {});
		this.material.dispose();
	}
}

// The depth range of the depth style: the decoded values' minimum and maximum when the texels are known, else the
// range the map's offset and scale can express.
function depthRange(map, decoded) {
	const offset = map.offset[0];
	const scale = map.scale[0];
	if (decoded.data) {
		let low = Infinity, high = -Infinity;
		const step = decoded.channels;
		for (let i = 0; i < decoded.data.length; i += step) {
			const t = decoded.data[i];
			if (t < low) low = t;
			if (t > high) high = t;
		}
		const a = offset + scale * low / 65535, b = offset + scale * high / 65535;
		return new Vector2(Math.min(a, b), Math.max(a, b));
	}
	return new Vector2(Math.min(offset, offset + scale), Math.max(offset, offset + scale));
}
