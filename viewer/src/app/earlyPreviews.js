// While a .glb still downloads (the page's inline script fetches it from navigation start), the previews of the
// planes the first frame shows are decoded as soon as their bytes have arrived, instead of after the whole file:
// the first frame then waits for the last plane's decode only.

import { describeAsset, selectModel } from '../core/describe.js';
import { decodePreview } from '../three/textures.js';

const GLB_MAGIC = 0x46546c67;

/**
 * Start the previews of the first frame's planes of a .glb being fetched.
 *
 * @param {object} prefetch the inline script's fetch: {chunks: Uint8Array[], loaded, failed, listeners, bytes}
 * @param {object} choice what the first frame shows: {view (index), model (id or undefined), style, longerSide
 *   (device pixels of the preview's longer side)}
 * @returns {{get: (imageIndex: number) => Promise<object|null>}} the preview of an image (decodePreview's result),
 *   or null when it was not started: the file is no .glb, the first frame needs no planes, or anything is
 *   unexpected (the plugin then loads that image as usual)
 */
export function startEarlyPreviews(prefetch, choice) {
  const none = { get: () => Promise.resolve(null) };
  if (choice.style !== undefined && choice.style !== 'color' && choice.style !== 'specularEnhancement') return none;
  const waiters = [];
  const wake = () => {
    for (const waiter of waiters.splice(0)) {
      if (prefetch.loaded >= waiter.end || prefetch.failed) waiter.resolve();
      else waiters.push(waiter);
    }
  };
  prefetch.listeners.push(wake);
  prefetch.bytes.then(wake, () => {
    prefetch.failed = true;
    wake();
  });
  const range = async (start, end) => {
    if (prefetch.loaded < end && !prefetch.failed) await new Promise((resolve) => waiters.push({ end, resolve }));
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
  const plan = range(0, 20).then(async (header) => {
    const view = new DataView(header.buffer);
    if (view.getUint32(0, true) !== GLB_MAGIC || view.getUint32(16, true) !== 0x4e4f534a) return [];
    const jsonLength = view.getUint32(12, true);
    const json = JSON.parse(new TextDecoder().decode(await range(20, 20 + jsonLength)));
    const binStart = 20 + jsonLength + 8;
    const selected = selectModel(describeAsset(json), { view: choice.view, model: choice.model });
    if (selected.kind !== 'model') return [];
    const images = new Set(selected.models.flatMap((model) => model.planes.map((plane) => plane.image)));
    return [...images].map((index) => {
      const image = json.images[index];
      const bufferView = json.bufferViews?.[image.bufferView];
      if (!bufferView || bufferView.buffer !== 0 || json.buffers[0].uri !== undefined) return null;
      const start = binStart + (bufferView.byteOffset ?? 0);
      return [index, range(start, start + bufferView.byteLength).then((bytes) => decodePreview(bytes, image.mimeType, choice.longerSide))];
    }).filter(Boolean);
  });
  // The plugin asks by image index; an image not planned (or a failed plan) falls back to the usual path.
  return {
    get: (index) => plan.then((entries) => entries.find(([image]) => image === index)?.[1] ?? null, () => null)
      .then((preview) => preview, () => null),
  };
}
