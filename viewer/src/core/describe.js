/**
 * The model description of an EXT_scml asset: everything a decoder needs from the glTF JSON,
 * normalised (defaults applied, indices resolved, light directions looked up), with each model
 * marked supported or not per SCML-COMPAT-1/2, and the model selection of SCML-COMPAT-4.
 * Pure: it reads the JSON only, never images or buffers, so Node, the browser and the three.js
 * plugin share it.
 *
 * Shape of `describeAsset(json)`:
 *
 *     {
 *       version: '0.1',
 *       bands:  [{index, name, channels, wavelengthRange}],
 *       views:  [{index, name, side, width, height, pixelSize, acquisition, tiled,
 *                 tiles: [{index, x, y, width, height, node, material}]}],
 *       materials: [ {index, view, tile, models: [Model], maps: [Map], annotationLayers: [Layer],
 *                     fallback: {baseColorFactor, baseColorTexture, normalTexture}} | null ],
 *       acquisitions: [{lights: [{direction: [x, y, z]}]}],
 *       viewer: {...} | null,   // root viewer settings as written
 *       root: {...},            // the root EXT_scml object as written
 *     }
 *
 * An untiled view has one entry in `tiles` covering it (index null), so every consumer loops over
 * tiles the same way. A Model is
 *
 *     {id, name, type, band, channels, signal, material, view, tile, supported, unsupportedReason,
 *      colorModel, order, components, resolution, coefficientCount,
 *      planes: [{texture, texCoord, image, coefficients, bitDepth, offset, scale}],
 *      basis, rbf: {sigma, cutoff, lights, centres}, normalMap, albedoMap, raw}
 *
 * where `texture` is a glTF texture index, `image` its source image index, `centres` the unit
 * kernel-centre directions and `normalMap`/`albedoMap` Map objects for `lambertian`. A Map is
 * `{index, semantic, method, band, channels, texture, texCoord, image, bitDepth, offset, scale,
 * transfer, unit}` with the defaults of the map schema filled in.
 *
 * @module core/describe
 */

import { ScmlError } from './errors.js';
import { pyramidGeometry } from './pyramid.js';
import { hshTermCount } from './basis.js';

/** The MAJOR.MINOR this decoder implements. */
export const SUPPORTED_VERSION = '0.1';

const MODEL_TYPES = new Set(['ptm', 'hsh', 'rbf', 'bilinear', 'lambertian']);
const SIGNALS = new Set(['srgb', 'linear']);
const PCA_COLOR_MODELS = new Set(['rgb', 'ycc', 'ycocg']);
const SIDES = ['front', 'back', 'left', 'right', 'top', 'bottom'];
/** Largest side of an untiled view or a tile, in pixels (SCML-VIEW-2 tiles anything larger). */
export const MAX_TEXTURE_SIDE = 16384;
/** Largest side of a tiled view, in pixels: 64 tiles of the largest texture. */
export const MAX_VIEW_SIDE = 64 * MAX_TEXTURE_SIDE;

const isObject = (value) => value !== null && typeof value === 'object' && !Array.isArray(value);
const isIndex = (value) => Number.isInteger(value) && value >= 0;
const isFiniteArray = (value, length) =>
  Array.isArray(value) && (length === undefined || value.length === length) && value.every(Number.isFinite);

/**
 * Describe an EXT_scml asset from its glTF JSON.
 *
 * @param {object} json the parsed glTF JSON (of a `.gltf`, or the JSON chunk of a `.glb`)
 * @returns {object} the description documented at the top of this module
 * @throws {ScmlError} when the asset is not an EXT_scml file this decoder can read: no root
 *   `EXT_scml` object, another MAJOR version (SCML-COMPAT-5), or views it cannot lay out
 */
export function describeAsset(json) {
  if (!isObject(json)) throw new ScmlError('the glTF JSON is not an object');
  const root = isObject(json.extensions) ? json.extensions.EXT_scml : undefined;
  if (!isObject(root)) throw new ScmlError('not an EXT_scml file: the root has no EXT_scml object');
  const version = typeof root.version === 'string' ? root.version : '';
  const match = /^(\d+)\.(\d+)$/.exec(version);
  if (!match) throw new ScmlError(`EXT_scml version "${version}" is not MAJOR.MINOR`);
  if (match[1] !== SUPPORTED_VERSION.split('.')[0]) {
    throw new ScmlError(`EXT_scml version ${version} has another MAJOR version than ${SUPPORTED_VERSION}; this decoder cannot read it`);
  }

  const bands = describeBands(root);
  const acquisitions = describeAcquisitions(root);
  const views = describeViews(root);
  const materials = [];
  const materialList = Array.isArray(json.materials) ? json.materials : [];
  for (let index = 0; index < materialList.length; index += 1) {
    const material = materialList[index];
    const extension = isObject(material) && isObject(material.extensions) ? material.extensions.EXT_scml : undefined;
    materials.push(isObject(extension)
      ? describeMaterial(json, index, material, extension, { bands, views, acquisitions })
      : null);
  }
  for (const view of views) {
    for (const tile of view.tiles) {
      if (!isIndex(tile.material) || !materials[tile.material]) {
        throw new ScmlError(`view ${view.index}${tile.index === null ? '' : ` tile ${tile.index}`} has no material carrying EXT_scml`);
      }
    }
  }
  return {
    version,
    bands,
    views,
    materials,
    acquisitions,
    viewer: isObject(root.viewer) ? root.viewer : null,
    root,
  };
}

function describeBands(root) {
  if (!Array.isArray(root.bands) || root.bands.length === 0) {
    return [{ index: 0, name: 'visible', channels: 3, wavelengthRange: null }];
  }
  return root.bands.map((band, index) => ({
    index,
    name: isObject(band) && typeof band.name === 'string' ? band.name : `band ${index}`,
    channels: isObject(band) && (band.channels === 1 || band.channels === 3) ? band.channels
      : isObject(band) && band.channels !== undefined ? null : 3,
    wavelengthRange: isObject(band) && isFiniteArray(band.wavelengthRange, 2) ? band.wavelengthRange : null,
  }));
}

function describeAcquisitions(root) {
  if (!Array.isArray(root.acquisitions)) return [];
  return root.acquisitions.map((acquisition) => ({
    lights: isObject(acquisition) && Array.isArray(acquisition.lights)
      ? acquisition.lights.map((light) => ({
        direction: isObject(light) && isFiniteArray(light.direction, 3) ? light.direction : null,
      }))
      : [],
  }));
}

function describeViews(root) {
  if (!Array.isArray(root.views) || root.views.length === 0) throw new ScmlError('EXT_scml has no views');
  return root.views.map((view, index) => {
    if (!isObject(view) || !isIndex(view.width) || !isIndex(view.height) || view.width === 0 || view.height === 0) {
      throw new ScmlError(`EXT_scml view ${index} has no positive integer width and height`);
    }
    const pyramid = describePyramid(view.pyramid, index);
    const limit = Array.isArray(view.tiles) || pyramid ? MAX_VIEW_SIDE : MAX_TEXTURE_SIDE;
    if (view.width > limit || view.height > limit) {
      const kind = Array.isArray(view.tiles) ? 'a tiled view' : pyramid ? 'a pyramid view' : 'an untiled view';
      throw new ScmlError(`EXT_scml view ${index} is ${view.width} × ${view.height} pixels; ${kind} has sides up to ${limit}`);
    }
    const side = SIDES.includes(view.side) ? view.side : 'front';
    const base = {
      index,
      name: typeof view.name === 'string' ? view.name : null,
      side,
      width: view.width,
      height: view.height,
      pixelSize: Number.isFinite(view.pixelSize) ? view.pixelSize : null,
      acquisition: isIndex(view.acquisition) ? view.acquisition : null,
      pyramid: pyramid ? pyramidGeometry(view.width, view.height, pyramid) : null,
    };
    if (pyramid && base.pyramid.baseLevel > base.pyramid.maxLevel) {
      throw new ScmlError(`EXT_scml view ${index}: pyramid baseLevel ${pyramid.baseLevel} is above its maxLevel ${base.pyramid.maxLevel}`);
    }
    if (Array.isArray(view.tiles)) {
      const tiles = view.tiles.map((tile, tileIndex) => {
        if (!isObject(tile) || ![tile.x, tile.y, tile.width, tile.height].every(isIndex)
          || tile.width === 0 || tile.height === 0 || tile.width > MAX_TEXTURE_SIDE || tile.height > MAX_TEXTURE_SIDE
          || tile.x + tile.width > view.width || tile.y + tile.height > view.height) {
          throw new ScmlError(`EXT_scml view ${index} tile ${tileIndex} is not a rectangle inside the view`);
        }
        return {
          index: tileIndex, x: tile.x, y: tile.y, width: tile.width, height: tile.height,
          node: isIndex(tile.node) ? tile.node : null, material: isIndex(tile.material) ? tile.material : null,
        };
      });
      return { ...base, tiled: true, tiles };
    }
    // A pyramid view's material textures hold its base level (SCML-VIEW-1 as pyramids amend it).
    const textures = base.pyramid ? base.pyramid.levelSize(base.pyramid.baseLevel) : { width: view.width, height: view.height };
    return {
      ...base,
      tiled: false,
      tiles: [{
        index: null, x: 0, y: 0, width: textures.width, height: textures.height,
        node: isIndex(view.node) ? view.node : null, material: isIndex(view.material) ? view.material : null,
      }],
    };
  });
}

function describePyramid(raw, viewIndex) {
  if (raw === undefined) return null;
  if (!isObject(raw) || !isIndex(raw.tileSize) || raw.tileSize < 1 || !isIndex(raw.overlap)
    || raw.overlap >= raw.tileSize || !isIndex(raw.baseLevel)) {
    throw new ScmlError(`EXT_scml view ${viewIndex} has a pyramid without integer tileSize ≥ 1, overlap < tileSize and baseLevel`);
  }
  return { tileSize: raw.tileSize, overlap: raw.overlap, baseLevel: raw.baseLevel };
}

// A plane's or map's pyramid image: the DeepZoom name its tiles are found under.
function pyramidImage(raw) {
  if (!isObject(raw) || !isObject(raw.pyramid) || typeof raw.pyramid.uri !== 'string') return null;
  const mimeType = raw.pyramid.mimeType === 'image/png' || raw.pyramid.mimeType === 'image/jpeg' ? raw.pyramid.mimeType : null;
  return { uri: raw.pyramid.uri, mimeType };
}

function textureRef(json, textureInfo) {
  if (!isObject(textureInfo) || !isIndex(textureInfo.index)) return null;
  const texture = Array.isArray(json.textures) ? json.textures[textureInfo.index] : undefined;
  if (!isObject(texture)) return null;
  const image = isIndex(texture.source) && Array.isArray(json.images) && json.images[texture.source] !== undefined
    ? texture.source : null;
  return { texture: textureInfo.index, texCoord: isIndex(textureInfo.texCoord) ? textureInfo.texCoord : 0, image };
}

function describeMaterial(json, index, material, extension, context) {
  const view = context.views[extension.view];
  const tile = view && view.tiled && isIndex(extension.tile) ? view.tiles[extension.tile] : null;
  const pbr = isObject(material.pbrMetallicRoughness) ? material.pbrMetallicRoughness : {};
  const fallback = {
    baseColorFactor: isFiniteArray(pbr.baseColorFactor, 4) ? pbr.baseColorFactor : [1, 1, 1, 1],
    baseColorTexture: textureRef(json, pbr.baseColorTexture),
    normalTexture: textureRef(json, material.normalTexture),
  };
  const maps = (Array.isArray(extension.maps) ? extension.maps : [])
    .map((map, mapIndex) => describeMap(json, map, mapIndex, context.bands));
  const described = {
    index,
    view: view ? view.index : null,
    tile: tile ? tile.index : null,
    maps,
    annotationLayers: (Array.isArray(extension.annotationLayers) ? extension.annotationLayers : [])
      .map((layer, layerIndex) => ({
        index: layerIndex,
        name: isObject(layer) && typeof layer.name === 'string' ? layer.name : null,
        annotation: isObject(layer) && typeof layer.annotation === 'string' ? layer.annotation : null,
        visible: !(isObject(layer) && layer.visible === false),
        ...(textureRef(json, isObject(layer) ? layer.texture : null) || { texture: null, texCoord: 0, image: null }),
      })),
    fallback,
  };
  described.models = (Array.isArray(extension.models) ? extension.models : [])
    .map((model) => describeModel(json, model, described, view, context));
  return described;
}

function describeMap(json, map, index, bands) {
  const raw = isObject(map) ? map : {};
  const band = raw.band === undefined ? 0 : raw.band;
  const channels = raw.semantic === 'normal' ? 3 : raw.semantic === 'depth' ? 1
    : bands[band] && bands[band].channels ? bands[band].channels : 3;
  const defaultOffset = raw.semantic === 'normal' ? -1 : 0;
  const defaultScale = raw.semantic === 'normal' ? 2 : 1;
  return {
    index,
    semantic: typeof raw.semantic === 'string' ? raw.semantic : null,
    method: typeof raw.method === 'string' ? raw.method : null,
    band,
    channels,
    ...(textureRef(json, raw.texture) || { texture: null, texCoord: 0, image: null }),
    bitDepth: raw.bitDepth === undefined ? 8 : raw.bitDepth,
    offset: isFiniteArray(raw.offset) ? raw.offset : new Array(channels).fill(defaultOffset),
    scale: isFiniteArray(raw.scale) ? raw.scale : new Array(channels).fill(defaultScale),
    transfer: raw.transfer === 'linear' ? 'linear' : raw.transfer === undefined || raw.transfer === 'srgb' ? 'srgb' : raw.transfer,
    unit: typeof raw.unit === 'string' ? raw.unit : null,
    pyramid: pyramidImage(raw),
  };
}

/** Why a model cannot be evaluated, or null when it can (SCML-COMPAT-1, SCML-COMPAT-2). */
function describeModel(json, raw, material, view, context) {
  const model = {
    id: isObject(raw) && typeof raw.id === 'string' ? raw.id : null,
    name: isObject(raw) && typeof raw.name === 'string' ? raw.name : null,
    type: isObject(raw) && typeof raw.type === 'string' ? raw.type : null,
    band: isObject(raw) && raw.band !== undefined ? raw.band : 0,
    channels: null,
    signal: isObject(raw) && raw.signal !== undefined ? raw.signal : 'srgb',
    material: material.index,
    view: material.view,
    tile: material.tile,
    colorModel: null,
    order: null,
    components: null,
    resolution: null,
    coefficientCount: 0,
    planes: [],
    basis: null,
    rbf: null,
    normalMap: null,
    albedoMap: null,
    supported: false,
    unsupportedReason: null,
    raw,
  };
  model.unsupportedReason = checkModel(json, isObject(raw) ? raw : {}, model, material, view, context);
  model.supported = model.unsupportedReason === null;
  return model;
}

function checkModel(json, raw, model, material, view, context) {
  if (model.id === null) return 'it has no id';
  if (!MODEL_TYPES.has(model.type)) return `type "${model.type}" is not known`;
  if (!SIGNALS.has(model.signal)) return `signal "${model.signal}" is not known`;
  const band = isIndex(model.band) ? context.bands[model.band] : undefined;
  if (!band) return `band ${JSON.stringify(model.band)} does not exist`;
  if (band.channels === null) return `band ${band.index} has a channel count this decoder does not know`;
  model.channels = band.channels;
  const C = band.channels;

  switch (model.type) {
    case 'ptm':
      model.colorModel = raw.colorModel;
      if (raw.colorModel === 'rgb') model.coefficientCount = 6 * C;
      else if (raw.colorModel === 'lrgb') {
        if (C !== 3) return 'an lrgb PTM needs a 3-channel band';
        model.coefficientCount = 9;
      } else return `PTM colour model "${raw.colorModel}" is not known`;
      break;
    case 'hsh':
      if (![1, 2, 3].includes(raw.order)) return `HSH order ${JSON.stringify(raw.order)} is not 1, 2 or 3`;
      model.order = raw.order;
      model.coefficientCount = hshTermCount(raw.order) * C;
      break;
    case 'rbf':
    case 'bilinear': {
      const reason = checkPca(raw, model, C, view, context);
      if (reason) return reason;
      break;
    }
    case 'lambertian': {
      if (model.signal !== 'linear') return 'a lambertian model must have signal "linear"';
      const normalMap = isIndex(raw.normalMap) ? material.maps[raw.normalMap] : undefined;
      const albedoMap = isIndex(raw.albedoMap) ? material.maps[raw.albedoMap] : undefined;
      if (!normalMap || normalMap.semantic !== 'normal') return 'its normalMap is not a normal map of the material';
      if (!albedoMap || albedoMap.semantic !== 'albedo') return 'its albedoMap is not an albedo map of the material';
      for (const map of [normalMap, albedoMap]) {
        const reason = checkImageChannels(map, map.channels, `${map.semantic} map ${map.index}`);
        if (reason) return reason;
      }
      if (albedoMap.transfer !== 'srgb' && albedoMap.transfer !== 'linear') return `albedo transfer "${albedoMap.transfer}" is not known`;
      model.normalMap = normalMap;
      model.albedoMap = albedoMap;
      return null;
    }
    default:
      return `type "${model.type}" is not known`;
  }
  return checkPlanes(json, raw, model);
}

function checkImageChannels(entry, channels, what) {
  if (entry.image === null) return `${what} has no image`;
  if (entry.bitDepth !== 8 && entry.bitDepth !== 16) return `${what} has bit depth ${JSON.stringify(entry.bitDepth)}`;
  if (entry.offset.length !== channels || entry.scale.length !== channels) return `${what} needs ${channels} offsets and scales`;
  return null;
}

function checkPca(raw, model, C, view, context) {
  const colorModel = raw.colorModel === undefined ? 'rgb' : raw.colorModel;
  if (!PCA_COLOR_MODELS.has(colorModel)) return `colour model "${colorModel}" is not known`;
  if (C !== 3) return `an ${model.type} model needs a 3-channel band`;
  const components = raw.components;
  const expected = colorModel === 'rgb' ? 1 : 3;
  if (!Array.isArray(components) || components.length !== expected || !components.every(isIndex)) {
    return `components must be ${expected} non-negative integer(s) for colour model ${colorModel}`;
  }
  model.colorModel = colorModel;
  model.components = components.slice();
  model.coefficientCount = components.reduce((a, b) => a + b, 0);
  let N;
  if (model.type === 'rbf') {
    if (!(Number.isFinite(raw.sigma) && raw.sigma > 0)) return 'sigma must be a positive number';
    const cutoff = raw.cutoff === undefined ? 0.001 : raw.cutoff;
    if (!Number.isFinite(cutoff)) return 'cutoff must be a number';
    const acquisition = view && view.acquisition !== null ? context.acquisitions[view.acquisition] : undefined;
    if (!acquisition) return 'its view has no acquisition, so the kernel centres are unknown';
    const lights = raw.lights === undefined ? acquisition.lights.map((_, i) => i) : raw.lights;
    if (!Array.isArray(lights) || lights.length === 0 || !lights.every(isIndex)) return 'lights must be light indices';
    const centres = [];
    for (const index of lights) {
      const light = acquisition.lights[index];
      if (!light || !light.direction) return `kernel-centre light ${index} does not exist in the acquisition`;
      const [x, y, z] = light.direction;
      const length = Math.hypot(x, y, z);
      if (!(length > 0)) return `kernel-centre light ${index} has zero length`;
      // Stored directions are unit within 10⁻³ (SCML-ACQ-1); the kernel is defined on unit vectors.
      centres.push([x / length, y / length, z / length]);
    }
    model.rbf = { sigma: raw.sigma, cutoff, lights: lights.slice(), centres };
    N = centres.length;
  } else {
    if (!Number.isInteger(raw.resolution) || raw.resolution < 2) return 'resolution must be an integer of at least 2';
    model.resolution = raw.resolution;
    N = raw.resolution * raw.resolution;
  }
  const length = colorModel === 'rgb' ? (components[0] + 1) * N * 3 : components.reduce((sum, k) => sum + (k + 1) * N, 0);
  if (!isFiniteArray(raw.basis, length)) return `basis must have ${length} numbers`;
  model.basis = Float64Array.from(raw.basis);
  return null;
}

function checkPlanes(json, raw, model) {
  if (!Array.isArray(raw.planes) || raw.planes.length === 0) return 'it has no planes';
  const holder = new Array(model.coefficientCount).fill(false);
  for (let p = 0; p < raw.planes.length; p += 1) {
    const plane = raw.planes[p];
    if (!isObject(plane)) return `plane ${p} is not an object`;
    const ref = textureRef(json, plane.texture);
    if (!ref || ref.image === null) return `plane ${p} has no texture with an image`;
    const bitDepth = plane.bitDepth === undefined ? 8 : plane.bitDepth;
    if (bitDepth !== 8 && bitDepth !== 16) return `plane ${p} has bit depth ${JSON.stringify(bitDepth)}`;
    const { coefficients, offset, scale } = plane;
    if (!Array.isArray(coefficients) || (coefficients.length !== 1 && coefficients.length !== 3)) {
      return `plane ${p} must hold 1 or 3 coefficients`;
    }
    if (!isFiniteArray(offset, coefficients.length) || !isFiniteArray(scale, coefficients.length)) {
      return `plane ${p} needs as many offsets and scales as coefficients`;
    }
    for (const index of coefficients) {
      if (!Number.isInteger(index) || index < 0 || index >= model.coefficientCount) {
        return `plane ${p} names coefficient ${JSON.stringify(index)} outside the vector of ${model.coefficientCount}`;
      }
      if (holder[index]) return `coefficient ${index} is held by two plane channels`;
      holder[index] = true;
    }
    model.planes.push({ ...ref, coefficients: coefficients.slice(), bitDepth, offset: offset.slice(), scale: scale.slice(),
      pyramid: pyramidImage(plane) });
  }
  const missing = holder.indexOf(false);
  if (missing >= 0) return `coefficient ${missing} of ${model.coefficientCount} is in no plane`;
  return null;
}

/**
 * The ids of a view's models in the order of its (first tile's) material, each with whether every
 * tile of the view holds a supported model of that id.
 *
 * @param {object} description result of `describeAsset`
 * @param {number} viewIndex index of the view
 * @returns {{id: string, type: string, band: number, supported: boolean, reason: string|null}[]}
 */
export function listViewModels(description, viewIndex) {
  const view = description.views[viewIndex];
  if (!view) throw new ScmlError(`view ${viewIndex} does not exist (the file has ${description.views.length})`);
  const first = description.materials[view.tiles[0].material];
  return first.models.filter((model) => model.id !== null).map((model) => {
    const perTile = view.tiles.map((tile) => description.materials[tile.material].models.find((m) => m.id === model.id));
    const missing = perTile.findIndex((m) => !m);
    const unsupported = perTile.find((m) => m && !m.supported);
    const reason = missing >= 0 ? `tile ${missing} has no model "${model.id}"` : unsupported ? unsupported.unsupportedReason : null;
    return { id: model.id, type: model.type, band: model.band, supported: reason === null, reason };
  });
}

/**
 * Choose what to show in a view (SCML-COMPAT-4): the model the user asks for; otherwise the model
 * named by `viewer.model`, then the view's models in array order, then the core material (the
 * fallback). A model counts only when every tile of the view has a supported model of that id.
 *
 * @param {object} description result of `describeAsset`
 * @param {object} [options]
 * @param {number} [options.view=0] index of the view
 * @param {string} [options.model] a model id the user asked for; an error when it cannot be shown
 * @param {number} [options.band] consider only models of this band
 * @returns {{kind: 'model', id: string, view: object, models: object[]}
 *   | {kind: 'fallback', view: object, materials: object[], reason: string}}
 *   `models` (and `materials`) hold one entry per tile of the view, in tile order
 * @throws {ScmlError} for a view that does not exist or an asked-for model that cannot be shown
 */
export function selectModel(description, options = {}) {
  const viewIndex = options.view === undefined ? 0 : options.view;
  const view = description.views[viewIndex];
  if (!view) throw new ScmlError(`view ${viewIndex} does not exist (the file has ${description.views.length})`);
  const candidates = listViewModels(description, viewIndex)
    .filter((entry) => options.band === undefined || entry.band === options.band);
  const pick = (id) => ({
    kind: 'model',
    id,
    view,
    models: view.tiles.map((tile) => description.materials[tile.material].models.find((m) => m.id === id)),
  });
  if (options.model !== undefined) {
    const wanted = candidates.find((entry) => entry.id === options.model);
    if (!wanted) {
      const known = candidates.map((entry) => entry.id).join(', ') || 'none';
      throw new ScmlError(`view ${viewIndex} has no model "${options.model}" (its models: ${known})`);
    }
    if (!wanted.supported) throw new ScmlError(`model "${options.model}" cannot be evaluated: ${wanted.reason}`);
    return pick(wanted.id);
  }
  const suggested = description.viewer && typeof description.viewer.model === 'string' ? description.viewer.model : null;
  const chosen = candidates.find((entry) => entry.id === suggested && entry.supported)
    || candidates.find((entry) => entry.supported);
  if (chosen) return pick(chosen.id);
  return {
    kind: 'fallback',
    view,
    materials: view.tiles.map((tile) => description.materials[tile.material]),
    reason: candidates.length === 0 ? 'the view has no models' : 'no model of the view is supported',
  };
}
