// The first frame's planes, fetched and decoded while three.js still loads: the page's inline script fetches the
// ?file= URL from navigation start, and this module (no three.js in its imports, so it runs long before main.js)
// decodes browser-resized previews of the planes the first frame shows as soon as their bytes have arrived: for a
// .glb from the file's own bytes while they download, for a .gltf from its image files, fetched as soon as its JSON
// is known. The first frame then waits for module loading or the last plane's decode, whichever ends later.

import { describeAsset, selectModel } from '../core/describe.js';
import { previewBitmap } from '../three/previewBitmaps.js';
import { resolveInsideFolder } from '../three/folderUrls.js';

const GLB_MAGIC = 0x46546c67;
const JSON_CHUNK = 0x4e4f534a;

/**
 * Start the previews of the first frame's planes of a file being fetched.
 *
 * @param {object} prefetch the inline script's fetch: {url, chunks: Uint8Array[], loaded, failed, listeners, bytes}
 * @param {object} choice what the first frame shows: {view (index or undefined: the file's viewer setting, else 0),
 *   model (id or undefined), style, longerSide (device pixels of the preview's longer side)}
 * @returns {{issued: Promise<void>, get: (imageIndex: number) => Promise<object|null>,
 *   bytes: (imageIndex: number) => Promise<object>|null}} `issued` settles once every preview is being decoded
 *   (its bytes have arrived) or has failed; `get`: the preview of an image (previewBitmap's result), or null when none was started (the file is neither
 *   .glb nor .gltf, the first frame needs no planes, or anything is unexpected: the plugin then loads that image as
 *   usual); `bytes`: for an external image of a .gltf that was fetched here, {bytes, mimeType} (taken once, so the
 *   exact decode needs no second fetch), else null
 */
export function startEarlyPreviews(prefetch, choice) {
	const fetchedImages = new Map(); // image index -> Promise of {bytes, mimeType}
	const none = { issued: Promise.resolve(), get: () => Promise.resolve(null), bytes: () => null };
	if (choice.style !== undefined && choice.style !== 'color' && choice.style !== 'specularEnhancement') return none;
	const waiters = [];
	let ended = false; // the whole file has arrived (or failed): no more bytes will come
	const wake = () => {
		for (const waiter of waiters.splice(0)) {
			if (prefetch.loaded >= waiter.end || ended) waiter.resolve();
			else waiters.push(waiter);
		}
	};
	prefetch.listeners.push(wake);
	prefetch.bytes.then(() => {
		ended = true;
		wake();
	}, () => {
		prefetch.failed = ended = true;
		wake();
	});
	const range = async (start, end) => {
		if (prefetch.loaded < end && !ended) await new Promise((resolve) => waiters.push({ end, resolve }));
		if (prefetch.loaded < end) throw new Error('the file ended early');
		const out = new Uint8Array(end - start);
		let at = 0;
		for (const chunk of prefetch.chunks) {
			const from = Math.max(start, at), to = Math.min(end, at + chunk.length);
			if (to > from) out.set(chunk.subarray(from - at, to - at), from - start);
			at += chunk.length;
			if (at >= end) break;
		}
		return out;
	};
	const folder = new URL('./', prefetch.url).href;
	const plan = range(0, 20).then(async (header) => {
		const view = new DataView(header.buffer);
		const glb = view.getUint32(0, true) === GLB_MAGIC;
		let json, binStart = 0;
		if (glb) {
			if (view.getUint32(16, true) !== JSON_CHUNK) return [];
			const jsonLength = view.getUint32(12, true);
			json = JSON.parse(new TextDecoder().decode(await range(20, 20 + jsonLength)));
			binStart = 20 + jsonLength + 8;
		} else {
			json = JSON.parse(new TextDecoder().decode(new Uint8Array(await prefetch.bytes)));
		}
		const viewIndex = choice.view ?? json.extensions?.EXT_scml?.viewer?.view ?? 0;
		const selected = selectModel(describeAsset(json), { view: Number.isInteger(viewIndex) ? viewIndex : 0, model: choice.model });
		if (selected.kind !== 'model') return [];
		const images = new Set(selected.models.flatMap((model) => model.planes.map((plane) => plane.image)));
		return [...images].map((index) => {
			const image = json.images[index];
			let bytes;
			if (glb) {
				const bufferView = json.bufferViews?.[image.bufferView];
				if (!bufferView || bufferView.buffer !== 0 || json.buffers[0].uri !== undefined) return null;
				const start = binStart + (bufferView.byteOffset ?? 0);
				bytes = range(start, start + bufferView.byteLength);
			} else {
				if (typeof image.uri !== 'string' || image.uri.startsWith('data:')) return null;
				const fetched = fetchImage(resolveInsideFolder(image.uri, folder), image.mimeType);
				fetchedImages.set(index, fetched);
				bytes = fetched.then(({ bytes: imageBytes }) => imageBytes);
			}
			const preview = bytes.then((imageBytes) => previewBitmap(imageBytes, image.mimeType, choice.longerSide));
			preview.then(() => performance.mark(`scml:early-preview-${index}`), () => {});
			return [index, preview, bytes];
		}).filter(Boolean);
	});
	// The plugin asks by image index; an image not planned (or a failed plan) falls back to the usual path.
	return {
		// The browser decodes a preview off the main thread once createImageBitmap has been called, which the
		// arrival of its bytes triggers.
		issued: plan.then((entries) => Promise.allSettled(entries.map(([, , bytes]) => bytes))).then(() => undefined, () => undefined),
		get: (index) => plan.then((entries) => entries.find(([image]) => image === index)?.[1] ?? null, () => null)
			.then((preview) => preview, () => null),
		bytes: (index) => {
			const fetched = fetchedImages.get(index) ?? null;
			fetchedImages.delete(index);
			return fetched;
		},
	};
}

async function fetchImage(url, mimeType) {
	const response = await fetch(url);
	if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
	const bytes = new Uint8Array(await response.arrayBuffer());
	return { bytes, mimeType: mimeType || (bytes[0] === 0x89 ? 'image/png' : bytes[0] === 0xff ? 'image/jpeg' : 'application/octet-stream') };
}
