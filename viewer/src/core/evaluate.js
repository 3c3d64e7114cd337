/**
 * CPU evaluation of a view at one light: the model SCML-COMPAT-4 selects (or one the caller
 * names), tiles assembled into the view, in the model's own signal space, clamped to [0, 1]
 * (SCML-MODEL-3). Planes are decoded one at a time and folded into the output, so memory is the
 * output plus one decoded image, whatever the number of coefficients.
 *
 * @module core/evaluate
 */

import { ScmlError } from './errors.js';
import { modelLightWeights, normaliseLight, srgbDecode, srgbEncode } from './basis.js';
import { selectModel } from './describe.js';
import { decodeImage } from './images.js';
import { readRegion, tileExtension, tilePath } from './pyramid.js';

/** Largest view the CPU evaluates in one output (its Float64 output takes 24 bytes a pixel). */
export const MAX_RELIGHT_PIXELS = 2 ** 26;

/**
 * Evaluate a view at a light.
 *
 * @param {object} asset `{description, imageBytes}`: the result of `describeAsset` and an async
 *   function image index → `{bytes}` (see `createResourceReader`)
 * @param {object} options
 * @param {ArrayLike<number>} options.light light direction, normalised here, Z > 0
 * @param {number} [options.view=0] view index
 * @param {string} [options.model] model id; default: the SCML-COMPAT-4 choice
 * @param {number} [options.band] restrict the choice to models of this band
 * @param {(done: number, total: number) => void} [options.onProgress] called after each decoded
 *   image (plane or map) with the count done and the total for the view
 * @param {number} [options.level] for a pyramid view, the level (0..maxLevel; default maxLevel)
 * @param {{x: number, y: number, width: number, height: number}} [options.region] for a pyramid
 *   view, the rectangle of level pixels to evaluate (default the whole level); only the tiles it
 *   meets are read
 * @returns {Promise<{width: number, height: number, channels: number, data: Float64Array,
 *   kind: 'model'|'fallback', id: string|null, type: string|null, signal: string}>}
 *   `data` holds width·height·channels values in [0, 1], row by row from the top; `signal` is
 *   the model's (`srgb` or `linear`), or `srgb` for the fallback's display values
 * @throws {ScmlError} for a bad light, a missing model or an image that cannot be decoded
 */
export async function relightView(asset, options) {
  const light = normaliseLight(options.light);
  const choice = selectModel(asset.description, { view: options.view, model: options.model, band: options.band });
  if (choice.view.pyramid) return relightPyramidLevel(asset, choice, light, options);
  if (options.level !== undefined || options.region !== undefined) {
    throw new ScmlError(`view ${choice.view.index} has no pyramid: --level and --region apply to pyramid views`);
  }
  const { view } = choice;
  if (view.width * view.height > MAX_RELIGHT_PIXELS) {
    throw new ScmlError(`view ${view.index} has ${view.width} × ${view.height} pixels; the CPU relights up to ${MAX_RELIGHT_PIXELS / 2 ** 20} Mpx at once`);
  }
  if (choice.kind === 'fallback') {
    const output = { width: view.width, height: view.height, channels: 3, data: view.tiled ? new Float64Array(view.width * view.height * 3) : null };
    for (let t = 0; t < view.tiles.length; t += 1) {
      const tile = view.tiles[t];
      const values = await evaluateFallback(asset, choice.materials[t], tile);
      placeTile(output, tile, values, 3);
    }
    return { ...output, kind: 'fallback', id: null, type: null, signal: 'srgb' };
  }
  const imagesPerTile = (model) => (model.type === 'lambertian' ? 2 : model.planes.length);
  const total = choice.models.reduce((sum, model) => sum + imagesPerTile(model), 0);
  let done = 0;
  const progress = options.onProgress ? () => options.onProgress(++done, total) : () => {};
  const channels = choice.models[0].channels;
  const output = { width: view.width, height: view.height, channels, data: view.tiled ? new Float64Array(view.width * view.height * channels) : null };
  for (let t = 0; t < view.tiles.length; t += 1) {
    const tile = view.tiles[t];
    const values = await evaluateModel(asset, choice.models[t], tile, light, progress);
    placeTile(output, tile, values, channels);
  }
  for (let i = 0; i < output.data.length; i += 1) {
    const v = output.data[i];
    output.data[i] = v > 0 ? (v < 1 ? v : 1) : 0; // NaN from a hostile plane becomes 0
  }
  const first = choice.models[0];
  return { ...output, kind: 'model', id: first.id, type: first.type, signal: first.signal };
}

// A pyramid view at one level and region: the model evaluated on that level's texels, read from the
// tiles the region meets (the base texture is level baseLevel assembled, so tiles serve every level).
async function relightPyramidLevel(asset, choice, light, options) {
  const geometry = choice.view.pyramid;
  const level = options.level === undefined ? geometry.maxLevel : options.level;
  const size = geometry.levelSize(level);
  const region = options.region ?? { x: 0, y: 0, width: size.width, height: size.height };
  if (region.width * region.height > MAX_RELIGHT_PIXELS) {
    throw new ScmlError(`region ${region.width} × ${region.height} is larger than the ${MAX_RELIGHT_PIXELS / 2 ** 20} Mpx the CPU relights at once`);
  }
  if (choice.kind === 'fallback') throw new ScmlError(`view ${choice.view.index} shows its fallback, which has no pyramid`);
  const model = choice.models[0];
  const extensions = new Map();
  const source = async (image, what) => {
    if (!image.pyramid) throw new ScmlError(`${what} of pyramid view ${choice.view.index} has no pyramid image`);
    const { uri } = image.pyramid;
    if (!extensions.has(uri)) {
      extensions.set(uri, tileExtension(image.pyramid, asset.json.images?.[image.image],
        async () => (await asset.imageBytes(image.image)).bytes));
    }
    const extension = await extensions.get(uri);
    return readRegion(geometry, level, region, async (column, row, rect) => {
      const bytes = await asset.relativeBytes(tilePath(uri, level, column, row, extension));
      return decodeImage(bytes, { width: rect.width, height: rect.height, what: `${what}, tile ${level}/${column}_${row}` });
    });
  };
  const area = { width: region.width, height: region.height };
  const total = model.type === 'lambertian' ? 2 : model.planes.length;
  let done = 0;
  const progress = options.onProgress ? () => options.onProgress(++done, total) : () => {};
  const data = await evaluateModel(asset, model, area, light, progress, source);
  for (let i = 0; i < data.length; i += 1) {
    const v = data[i];
    data[i] = v > 0 ? (v < 1 ? v : 1) : 0;
  }
  return { width: region.width, height: region.height, channels: model.channels, data,
    kind: 'model', id: model.id, type: model.type, signal: model.signal, level, region };
}

function placeTile(output, tile, values, channels) {
  if (tile.width === output.width && tile.height === output.height) {
    output.data = values; // an untiled view: the tile is the view
    return;
  }
  const rowLength = tile.width * channels;
  for (let y = 0; y < tile.height; y += 1) {
    const target = ((tile.y + y) * output.width + tile.x) * channels;
    output.data.set(values.subarray(y * rowLength, (y + 1) * rowLength), target);
  }
}

async function decodeFor(asset, imageIndex, tile, what) {
  const { bytes } = await asset.imageBytes(imageIndex);
  return decodeImage(bytes, { width: tile.width, height: tile.height, what });
}

/**
 * Evaluate one tile of a model at a unit light (unclamped), planes folded one by one.
 *
 * @param {object} asset as for `relightView`
 * @param {object} model a supported model of `describeAsset`
 * @param {{width: number, height: number}} tile the tile (or untiled view) size
 * @param {[number, number, number]} light unit light direction
 * @param {() => void} [progress] called after each decoded image
 * @param {(image: object, what: string) => Promise<object>} [source] decodes a plane or map (its
 *   texels at the tile's size); default: its glTF texture
 * @returns {Promise<Float64Array>} width·height·channels values
 */
export async function evaluateModel(asset, model, tile, light, progress = () => {}, source = null) {
  const read = source ?? ((image, what) => decodeFor(asset, image.image, tile, what));
  const pixels = tile.width * tile.height;
  const C = model.channels;
  const out = new Float64Array(pixels * C);
  const weights = modelLightWeights(model, light);
  if (weights.kind === 'lambertian') {
    await foldLambertian(read, model, tile, weights.light, out, progress);
    return out;
  }
  // lrgb: the luminance and the colour are accumulated apart, multiplied at the end.
  const luminance = weights.kind === 'lrgb' ? new Float64Array(pixels) : null;
  if (weights.kind === 'affine') {
    for (let i = 0; i < pixels; i += 1) for (let c = 0; c < C; c += 1) out[i * C + c] = weights.constant[c];
  }
  for (let p = 0; p < model.planes.length; p += 1) {
    const plane = model.planes[p];
    const image = await read(plane, `plane ${p} of model "${model.id}"`);
    checkPlaneImage(image, plane, `plane ${p} of model "${model.id}"`);
    progress();
    const stride = image.channels;
    const max = plane.bitDepth === 16 ? 65535 : 255;
    if (weights.kind === 'affine') {
      foldAffinePlane(out, image.data, pixels, C, plane, weights.weights, max);
      continue;
    }
    for (let ch = 0; ch < plane.coefficients.length; ch += 1) {
      const j = plane.coefficients[ch];
      const offset = plane.offset[ch];
      const step = plane.scale[ch] / max;
      const data = image.data;
      if (j < 6) {
        const w = weights.luminance[j];
        for (let i = 0; i < pixels; i += 1) luminance[i] += (offset + step * data[i * stride + ch]) * w;
      } else {
        const c = j - 6;
        for (let i = 0; i < pixels; i += 1) out[i * 3 + c] = offset + step * data[i * stride + ch];
      }
    }
  }
  if (luminance) {
    for (let i = 0; i < pixels; i += 1) for (let c = 0; c < 3; c += 1) out[i * 3 + c] *= luminance[i];
  }
  return out;
}

/**
 * Add one plane's share of an affine model to the output in a single pass over the pixels:
 * out_c += Σ_ch (offset_ch + step_ch · t_ch) · w[j_ch, c], written as K_c + Σ_ch t_ch · m[ch, c].
 */
function foldAffinePlane(out, data, pixels, C, plane, weights, max) {
  const n = plane.coefficients.length;
  const m = new Float64Array(n * C);
  const K = new Float64Array(C);
  for (let ch = 0; ch < n; ch += 1) {
    const j = plane.coefficients[ch];
    for (let c = 0; c < C; c += 1) {
      m[ch * C + c] = (plane.scale[ch] / max) * weights[j * C + c];
      K[c] += plane.offset[ch] * weights[j * C + c];
    }
  }
  if (n === 3 && C === 3) {
    const [m0, m1, m2, m3, m4, m5, m6, m7, m8] = m;
    const [k0, k1, k2] = K;
    for (let i = 0, o = 0; i < pixels; i += 1, o += 3) {
      const t0 = data[o];
      const t1 = data[o + 1];
      const t2 = data[o + 2];
      out[o] += k0 + t0 * m0 + t1 * m3 + t2 * m6;
      out[o + 1] += k1 + t0 * m1 + t1 * m4 + t2 * m7;
      out[o + 2] += k2 + t0 * m2 + t1 * m5 + t2 * m8;
    }
    return;
  }
  for (let i = 0; i < pixels; i += 1) {
    for (let c = 0; c < C; c += 1) {
      let sum = K[c];
      for (let ch = 0; ch < n; ch += 1) sum += data[i * n + ch] * m[ch * C + c];
      out[i * C + c] += sum;
    }
  }
}

function checkPlaneImage(image, plane, what) {
  if (image.channels !== plane.coefficients.length) {
    throw new ScmlError(`${what} has ${image.channels} channel(s) but holds ${plane.coefficients.length} coefficient(s)`);
  }
  if (image.bitDepth !== plane.bitDepth) throw new ScmlError(`${what} is ${image.bitDepth}-bit, its bitDepth says ${plane.bitDepth}`);
}

/**
 * Decode a map into per-pixel values with its offset and scale (and, for albedo and ambient maps
 * with `transfer` `srgb`, the sRGB EOTF: SCML-MAP-3).
 *
 * @param {object} asset as for `relightView`
 * @param {object} map a Map of `describeAsset`
 * @param {{width: number, height: number}} tile the tile (or untiled view) size
 * @returns {Promise<{channels: number, data: Float64Array}>} values, channel-interleaved
 */
export async function decodeMapValues(asset, map, tile, source = null) {
  const what = `${map.semantic} map ${map.index}`;
  const image = source ? await source(map, what) : await decodeFor(asset, map.image, tile, what);
  if (image.channels !== map.offset.length) {
    throw new ScmlError(`${what} has ${image.channels} channel(s), its offset and scale ${map.offset.length}`);
  }
  if (image.bitDepth !== map.bitDepth) throw new ScmlError(`${what} is ${image.bitDepth}-bit, its bitDepth says ${map.bitDepth}`);
  const max = map.bitDepth === 16 ? 65535 : 255;
  const channels = image.channels;
  const values = new Float64Array(tile.width * tile.height * channels);
  const linearise = (map.semantic === 'albedo' || map.semantic === 'ambient') && map.transfer === 'srgb';
  for (let i = 0; i < values.length; i += 1) {
    const c = i % channels;
    const value = map.offset[c] + (map.scale[c] * image.data[i]) / max;
    values[i] = linearise ? srgbDecode(Math.min(1, Math.max(0, value))) : value; // clamp first: SCML-MAP-10
  }
  return { channels, data: values };
}

async function foldLambertian(read, model, tile, light, out, progress) {
  const pixels = tile.width * tile.height;
  const normals = await decodeMapValues(null, model.normalMap, tile, read);
  progress();
  const shading = new Float64Array(pixels);
  for (let i = 0; i < pixels; i += 1) {
    const nx = normals.data[i * 3];
    const ny = normals.data[i * 3 + 1];
    const nz = normals.data[i * 3 + 2];
    const length = Math.hypot(nx, ny, nz);
    shading[i] = length > 0 ? Math.max(0, (nx * light[0] + ny * light[1] + nz * light[2]) / length) : 0;
  }
  const albedo = await decodeMapValues(null, model.albedoMap, tile, read);
  progress();
  const C = model.channels;
  if (albedo.channels !== C) throw new ScmlError(`albedo map ${model.albedoMap.index} has ${albedo.channels} channel(s), its band ${C}`);
  for (let i = 0; i < pixels; i += 1) for (let c = 0; c < C; c += 1) out[i * C + c] = albedo.data[i * C + c] * shading[i];
}

/**
 * The core material's colour of one tile, as display (sRGB-encoded) values: the
 * `baseColorTexture` decoded with the sRGB EOTF, times `baseColorFactor`, re-encoded; the factor
 * alone when there is no texture.
 */
async function evaluateFallback(asset, material, tile) {
  const pixels = tile.width * tile.height;
  const factor = material.fallback.baseColorFactor;
  const out = new Float64Array(pixels * 3);
  const texture = material.fallback.baseColorTexture;
  if (!texture || texture.image === null) {
    for (let i = 0; i < pixels; i += 1) for (let c = 0; c < 3; c += 1) out[i * 3 + c] = srgbEncode(clamp01(factor[c]));
    return out;
  }
  const image = await decodeFor(asset, texture.image, tile, `base colour texture of material ${material.index}`);
  const max = image.bitDepth === 16 ? 65535 : 255;
  const grey = image.channels < 3;
  for (let i = 0; i < pixels; i += 1) {
    for (let c = 0; c < 3; c += 1) {
      const texel = image.data[i * image.channels + (grey ? 0 : c)] / max;
      out[i * 3 + c] = srgbEncode(clamp01(srgbDecode(texel) * factor[c]));
    }
  }
  return out;
}

function clamp01(v) {
  return v > 0 ? (v < 1 ? v : 1) : 0;
}
