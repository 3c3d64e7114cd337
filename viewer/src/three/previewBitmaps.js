// Reduced-resolution previews of coefficient planes as ImageBitmaps, decoded and resized by the browser off the main
// thread. No three.js here: the page starts previews (app/earlyPreviews.js) while three.js is still loading, and
// textures.js wraps a bitmap in a texture once it has.

import { pngHeader } from './png.js';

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
 * The power of two by which a preview of an image shrinks it: the largest that keeps its longer side at least
 * `longerSide`; 1 when no preview is worth making (the image is not more than twice that size).
 *
 * @param {{width:number, height:number}} size the image's size in pixels
 * @param {number} longerSide pixels the preview's longer side needs (the canvas's longer side in device pixels)
 * @returns {number} 1, 2, 4, …
 */
export function previewFactor(size, longerSide) {
	if (!(longerSide >= 1)) return 1;
	let factor = 1;
	while (Math.max(size.width, size.height) / (factor * 2) >= longerSide) factor *= 2;
	return factor;
}

/**
 * A preview of an image for a first frame, resized by previewFactor. Texels are approximate (resampled, 16-bit
 * reduced to 8): the exact texture replaces it.
 *
 * @param {Uint8Array} bytes PNG or JPEG file bytes
 * @param {string} mimeType the image's MIME type
 * @param {number} longerSide as for previewFactor
 * @returns {Promise<{bitmap: ImageBitmap, width: number, height: number, channels: number}|null>} null when no
 *   preview is worth making or the bytes are no PNG or JPEG
 */
export async function previewBitmap(bytes, mimeType, longerSide) {
	const size = imageSize(bytes);
	if (!size) return null;
	const factor = previewFactor(size, longerSide);
	if (factor === 1) return null;
	const width = Math.ceil(size.width / factor), height = Math.ceil(size.height / factor);
	const header = pngHeader(bytes);
	const type = mimeType === 'image/jpeg' || mimeType === 'image/png' ? mimeType : (header ? 'image/png' : 'image/jpeg');
	const bitmap = await createImageBitmap(new Blob([bytes], { type }), { colorSpaceConversion: 'none',
		premultiplyAlpha: 'none', resizeWidth: width, resizeHeight: height, resizeQuality: 'medium' });
	const channels = header ? { 0: 1, 2: 3, 4: 2, 6: 4 }[header.colourType] ?? 3 : 3;
	return { bitmap, width, height, channels };
}
