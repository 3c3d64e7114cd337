// Coefficient planes and maps as three.js textures, with texels exactly as stored (SCML-QUANT-5, SCML-QUANT-10).
//
// PNGs are decoded by png.js in a few workers (the browser inflates, the worker unfilters) and uploaded as typed
// arrays (texels.js: 8-bit as 8-bit textures, 16-bit as 32-bit float, SCML-QUANT-11 full precision): an ImageBitmap
// upload of 5 megapixels costs about 250 ms in SwiftShader, a typed array a fraction of it. JPEGs (and palette PNGs)
// are decoded by the browser, off the main thread, with colour-space conversion and premultiplication turned off.

import { Texture, DataTexture, FloatType, UnsignedByteType, RGBFormat, RGBAFormat, RGFormat, RedFormat, NoColorSpace, ClampToEdgeWrapping,
	NearestFilter, LinearFilter } from 'three';
import { isDecodable, pngHeader } from './png.js';
import { decodePngTexels } from './texels.js';
import { previewBitmap } from './previewBitmaps.js';
import { resolveInsideFolder } from './folderUrls.js';

export { imageSize } from './previewBitmaps.js';
export { resolveInsideFolder };

/**
 * The bytes of a glTF image, from its buffer view or its URI.
 *
 * A relative URI is resolved against the glTF file's folder and refused when it leaves that folder; absolute and
 * remote URIs are refused (no network unless asked); `data:` URIs are read in place.
 *
 * @param {object} parser the GLTFLoader parser
 * @param {number} imageIndex index into json.images
 * @returns {Promise<{bytes: Uint8Array, mimeType: string}>}
 */
export async function imageBytes(parser, imageIndex) {
	const image = parser.json.images?.[imageIndex];
	if (!image) throw new Error(`image ${imageIndex} does not exist`);
	if (image.bufferView !== undefined) {
		const buffer = await parser.getDependency('bufferView', image.bufferView);
		return { bytes: new Uint8Array(buffer), mimeType: image.mimeType || sniffMimeType(new Uint8Array(buffer)) };
	}
	const uri = image.uri;
	if (typeof uri !== 'string') throw new Error(`image ${imageIndex} has neither a bufferView nor a uri`);
	let url;
	if (uri.startsWith('data:')) {
		url = uri;
	} else {
		url = resolveInsideFolder(uri, parser.options.path || './');
		// An app's LoadingManager may map URLs (the viewer maps dropped files to blob: URLs this way).
		if (parser.options.manager) url = parser.options.manager.resolveURL(url);
	}
	const response = await fetch(url);
	if (!response.ok) throw new Error(`image ${imageIndex} (${uri}): HTTP ${response.status}`);
	const bytes = new Uint8Array(await response.arrayBuffer());
	return { bytes, mimeType: image.mimeType || sniffMimeType(bytes) };
}

function sniffMimeType(bytes) {
	if (bytes[0] === 0x89 && bytes[1] === 0x50) return 'image/png';
	if (bytes[0] === 0xff && bytes[1] === 0xd8) return 'image/jpeg';
	return 'application/octet-stream';
}

const WORKER_COUNT = Math.min(4, Math.max(1, globalThis.navigator?.hardwareConcurrency ?? 2));
let workers = null;
let nextWorker = 0;
let nextJob = 0;
const jobs = new Map();

// Decode a PNG in one of a few workers (the main thread stays free to upload textures and draw); in the main thread
// where workers do not exist.
function decodeOffMainThread(bytes) {
	if (typeof Worker === 'undefined') return decodePngTexels(bytes);
	if (!workers) {
		workers = Array.from({ length: WORKER_COUNT }, () => {
			const worker = new Worker(new URL('./pngWorker.js', import.meta.url), { type: 'module' });
			worker.onmessage = ({ data }) => {
				const job = jobs.get(data.id);
				jobs.delete(data.id);
				if (data.error) job.reject(new Error(data.error));
				else job.resolve(data.texels);
			};
			return worker;
		});
	}
	const id = nextJob++;
	const copy = bytes.slice(); // transferred: the loader may still hold the original buffer
	return new Promise((resolve, reject) => {
		jobs.set(id, { resolve, reject });
		workers[nextWorker++ % workers.length].postMessage({ id, bytes: copy }, [copy.buffer]);
	});
}

/**
 * A reduced-resolution preview of an image for a first frame (previewBitmaps.js), as a texture: the upload and the
 * first draw cost a fraction of the full image's; the exact texture (decodeTexture) replaces it.
 *
 * @param {Uint8Array} bytes PNG or JPEG file bytes
 * @param {string} mimeType the image's MIME type
 * @param {number} longerSide pixels the preview's longer side needs (the canvas's longer side in device pixels)
 * @returns {Promise<{texture: Texture, width: number, height: number, channels: number, data: null}|null>} null
 *   when the image is not more than twice that size (a preview would save little)
 */
export async function decodePreview(bytes, mimeType, longerSide) {
	return previewTexture(await previewBitmap(bytes, mimeType, longerSide));
}

/**
 * A preview bitmap (previewBitmaps.js) as a linearly filtered texture.
 *
 * @param {{bitmap: ImageBitmap, width: number, height: number, channels: number}|null} preview
 * @returns {{texture: Texture, width: number, height: number, channels: number, data: null, preview: true}|null}
 */
export function previewTexture(preview) {
	if (!preview) return null;
	const texture = new Texture(preview.bitmap);
	setTextureState(texture, { magFilter: 9729, minFilter: 9729 });
	return { texture, width: preview.width, height: preview.height, channels: preview.channels, data: null, preview: true };
}

function setTextureState(texture, sampler) {
	texture.flipY = false; // glTF texture coordinates: row 0 is the image's top row (SCML-FRAME-4)
	texture.colorSpace = NoColorSpace;
	texture.premultiplyAlpha = false;
	texture.generateMipmaps = false;
	texture.wrapS = texture.wrapT = ClampToEdgeWrapping;
	texture.magFilter = filterOf(sampler.magFilter);
	texture.minFilter = filterOf(sampler.minFilter ?? sampler.magFilter);
	texture.needsUpdate = true;
}

function filterOf(code) {
	return code === 9728 ? NearestFilter : LinearFilter;
}

/**
 * Decode an image into a texture holding its texels (normalised to [0, 1], linear, not premultiplied).
 *
 * @param {Uint8Array} bytes PNG or JPEG file bytes
 * @param {string} mimeType the image's MIME type
 * @param {object} [sampler] the glTF sampler (magFilter/minFilter honoured; wrapping is always clamp)
 * @returns {Promise<{texture: Texture, width: number, height: number, channels: number, data: Uint16Array|null}>}
 *   `data` holds the integer texels of 16-bit images (for statistics such as a depth range), else null
 */
export async function decodeTexture(bytes, mimeType, sampler = {}) {
	const header = pngHeader(bytes);
	let texture, width, height, channels, data = null;
	if (header && isDecodable(header)) {
		const texels = await decodeOffMainThread(bytes);
		({ width, height, channels } = texels);
		data = texels.integers;
		const formats = { R8: [RedFormat, UnsignedByteType], RG8: [RGFormat, UnsignedByteType], RGBA8: [RGBAFormat, UnsignedByteType],
			R32F: [RedFormat, FloatType], RGB32F: [RGBFormat, FloatType] };
		const [format, type] = formats[texels.format];
		texture = new DataTexture(texels.data, width, height, format, type);
		texture.internalFormat = texels.format;
		texture.unpackAlignment = texels.format === 'RG8' || texels.format === 'R8' ? 1 : 4;
	} else {
		if (mimeType !== 'image/png' && mimeType !== 'image/jpeg') throw new Error(`image type ${mimeType} is not PNG or JPEG`);
		const bitmap = await createImageBitmap(new Blob([bytes], { type: mimeType }),
			{ colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
		({ width, height } = bitmap);
		channels = header ? { 0: 1, 2: 3, 4: 2, 6: 4 }[header.colourType] ?? 3 : 3; // palette PNG: 3 or 4
		texture = new Texture(bitmap);
	}
	setTextureState(texture, sampler);
	return { texture, width, height, channels, data };
}
