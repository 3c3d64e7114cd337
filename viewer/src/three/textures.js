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

/**
 * Resolve a relative URI against a folder URL, refusing schemes, absolute paths and paths that climb out of it.
 *
 * @param {string} uri the relative URI of a resource
 * @param {string} folder the folder (URL ending in '/') of the glTF file
 * @returns {string} the absolute URL
 */
export function resolveInsideFolder(uri, folder) {
	if (/^[a-z][a-z0-9+.-]*:/i.test(uri) || uri.startsWith('/') || uri.startsWith('\\')) {
		throw new Error(`URI ${uri} is not relative to the file's folder; it is not fetched`);
	}
	const base = new URL(folder, globalThis.location?.href ?? 'http://localhost/');
	const resolved = new URL(uri, base);
	const decoded = decodeURIComponent(resolved.pathname);
	if (resolved.origin !== base.origin || !decoded.startsWith(decodeURIComponent(base.pathname)) || decodeURIComponent(uri).split(/[\\/]/).includes('..')) {
		throw new Error(`URI ${uri} resolves outside the file's folder; it is not read`);
	}
	return resolved.href;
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
 * Width and height of a PNG (IHDR) or baseline/progressive JPEG (SOFn), or null when the bytes are neither.
 *
 * @param {Uint8Array} bytes image file bytes
 * @returns {{width:number, height:number}|null} in pixels
 */
export function imageSize(bytes) {
	const header = pngHeader(bytes);
	if (header) return { width: header.width, height: header.height };
	if (bytes[0] !== 0xff || bytes[1] !== 0xd8) return null;
	for (let at = 2; at + 9 < bytes.length;) {
		if (bytes[at] !== 0xff) return null;
		const marker = bytes[at + 1];
		if (marker === 0xff) { at += 1; continue; }
		const length = (bytes[at + 2] << 8) | bytes[at + 3];
		// SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC)
		if (marker >= 0xc0 && marker <= 0xcf && marker !== 0xc4 && marker !== 0xc8 && marker !== 0xcc) {
			return { height: (bytes[at + 5] << 8) | bytes[at + 6], width: (bytes[at + 7] << 8) | bytes[at + 8] };
		}
		at += 2 + length;
	}
	return null;
}

/**
 * A reduced-resolution preview of an image for a first frame: the browser's decoder resizes it (off the main
 * thread) by the power of two that brings its longer side nearest above `longerSide`, so the upload and the first
 * draw cost a fraction of the full image's. Texels are approximate (resampled, 16-bit reduced to 8): the exact
 * texture (decodeTexture) replaces it.
 *
 * @param {Uint8Array} bytes PNG or JPEG file bytes
 * @param {string} mimeType the image's MIME type
 * @param {number} longerSide pixels the preview's longer side needs (the canvas's longer side in device pixels)
 * @returns {Promise<{texture: Texture, width: number, height: number, channels: number, data: null}|null>} null
 *   when the image is not more than twice that size (a preview would save little)
 */
export async function decodePreview(bytes, mimeType, longerSide) {
	const size = imageSize(bytes);
	if (!size || !(longerSide >= 1)) return null;
	let factor = 1;
	while (Math.max(size.width, size.height) / (factor * 2) >= longerSide) factor *= 2;
	if (factor === 1) return null;
	const width = Math.ceil(size.width / factor), height = Math.ceil(size.height / factor);
	const type = mimeType === 'image/jpeg' || mimeType === 'image/png' ? mimeType : (pngHeader(bytes) ? 'image/png' : 'image/jpeg');
	const bitmap = await createImageBitmap(new Blob([bytes], { type }), { colorSpaceConversion: 'none',
		premultiplyAlpha: 'none', resizeWidth: width, resizeHeight: height, resizeQuality: 'medium' });
	const texture = new Texture(bitmap);
	const header = pngHeader(bytes);
	const channels = header ? { 0: 1, 2: 3, 4: 2, 6: 4 }[header.colourType] ?? 3 : 3;
	setTextureState(texture, { magFilter: 9729, minFilter: 9729 });
	return { texture, width, height, channels, data: null, preview: true };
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
