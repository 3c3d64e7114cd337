/**
 * Containers and resources of a glTF asset: `.glb` and `.gltf` parsing, URI classification with
 * the specification's rules (data: URIs read in place; relative URIs only inside the asset's
 * folder; no network, no absolute paths: SCML-ACQ-2, SCML-ANNO-5), and the bytes of images and
 * buffers. Pure: reading a relative file is delegated to a function the caller gives (Node's
 * file system in core/node-files.js, `fetch` in a browser).
 *
 * @module core/resources
 */

import { ScmlError } from './errors.js';

const GLB_MAGIC = 0x46546c67; // 'glTF'
const CHUNK_JSON = 0x4e4f534a; // 'JSON'
const CHUNK_BIN = 0x004e4942; // 'BIN\0'

/**
 * Whether bytes start like a binary glTF (`glTF` magic).
 *
 * @param {Uint8Array} bytes file contents
 * @returns {boolean}
 */
export function isGlb(bytes) {
  return bytes.length >= 4 && bytes[0] === 0x67 && bytes[1] === 0x6c && bytes[2] === 0x54 && bytes[3] === 0x46;
}

/**
 * Parse a `.glb` or `.gltf` file's bytes into its JSON and, for a GLB, its binary chunk.
 *
 * @param {Uint8Array} bytes whole file contents
 * @returns {{json: object, bin: Uint8Array|null, container: 'glb'|'gltf'}}
 * @throws {ScmlError} for a truncated or malformed container or JSON
 */
export function parseAsset(bytes) {
  if (isGlb(bytes)) return parseGlb(bytes);
  return { json: parseJsonText(bytes, 'the glTF file'), bin: null, container: 'gltf' };
}

function parseJsonText(bytes, what) {
  let text;
  try {
    text = new TextDecoder('utf-8', { fatal: true }).decode(bytes);
  } catch {
    throw new ScmlError(`${what} is not UTF-8 text (nor a binary .glb)`);
  }
  if (text.charCodeAt(0) === 0xfeff) text = text.slice(1);
  let json;
  try {
    json = JSON.parse(text);
  } catch (error) {
    throw new ScmlError(`${what} is not valid JSON: ${error.message}`);
  }
  if (json === null || typeof json !== 'object' || Array.isArray(json)) throw new ScmlError(`${what} is not a JSON object`);
  return json;
}

function parseGlb(bytes) {
  if (bytes.length < 20) throw new ScmlError('the .glb file is shorter than its header');
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (view.getUint32(0, true) !== GLB_MAGIC) throw new ScmlError('the .glb file has no glTF magic');
  const version = view.getUint32(4, true);
  if (version !== 2) throw new ScmlError(`the .glb file is container version ${version}, not 2`);
  const length = view.getUint32(8, true);
  if (length > bytes.length) throw new ScmlError(`the .glb file is truncated: header says ${length} bytes, file has ${bytes.length}`);
  let offset = 12;
  let json = null;
  let bin = null;
  while (offset + 8 <= length) {
    const chunkLength = view.getUint32(offset, true);
    const chunkType = view.getUint32(offset + 4, true);
    const start = offset + 8;
    if (start + chunkLength > length) throw new ScmlError('a .glb chunk runs past the end of the file');
    const chunk = bytes.subarray(start, start + chunkLength);
    if (json === null) {
      if (chunkType !== CHUNK_JSON) throw new ScmlError('the first .glb chunk is not JSON');
      json = parseJsonText(chunk, 'the .glb JSON chunk');
    } else if (chunkType === CHUNK_BIN && bin === null) {
      bin = chunk;
    }
    offset = start + chunkLength + ((4 - (chunkLength % 4)) % 4);
  }
  if (json === null) throw new ScmlError('the .glb file has no JSON chunk');
  return { json, bin, container: 'glb' };
}

/**
 * Classify a URI of a glTF asset (image, buffer, annotation file or source photograph).
 *
 * - `data:` URIs give their bytes (base64 or percent-encoded) and media type;
 * - a relative reference gives its normalised path inside the asset's folder (segments joined by
 *   `/`, percent-decoding applied, query and fragment dropped);
 * - anything else (a scheme such as `http:` or `file:`, `//host`, an absolute or drive path, a
 *   backslash, or `..` leaving the folder) is refused.
 *
 * @param {string} uri the URI as written in the glTF JSON
 * @returns {{kind: 'data', mimeType: string, bytes: Uint8Array} | {kind: 'relative', path: string}}
 * @throws {ScmlError} for a refused or malformed URI
 */
export function classifyUri(uri) {
  if (typeof uri !== 'string' || uri.length === 0) throw new ScmlError('a URI is empty or not a string');
  if (/^data:/i.test(uri)) return decodeDataUri(uri);
  if (/^[a-z][a-z0-9+.-]*:/i.test(uri) || uri.startsWith('//')) {
    throw new ScmlError(`refusing URI "${shorten(uri)}": only relative URIs inside the asset's folder and data: URIs are read (no network)`);
  }
  if (uri.includes('\\')) throw new ScmlError(`refusing URI "${shorten(uri)}": backslashes are not URI separators`);
  const reference = uri.replace(/[?#].*$/s, '');
  if (reference.startsWith('/')) throw new ScmlError(`refusing URI "${shorten(uri)}": absolute paths are outside the asset's folder`);
  const segments = [];
  for (const raw of reference.split('/')) {
    let segment;
    try {
      segment = decodeURIComponent(raw);
    } catch {
      throw new ScmlError(`URI "${shorten(uri)}" has a malformed percent-escape`);
    }
    if (segment.includes('/') || segment.includes('\\') || segment.includes('\0')) {
      throw new ScmlError(`refusing URI "${shorten(uri)}": an escaped separator or NUL in a path segment`);
    }
    if (segment === '' || segment === '.') continue;
    if (segment === '..') {
      if (segments.length === 0) throw new ScmlError(`refusing URI "${shorten(uri)}": it resolves outside the asset's folder`);
      segments.pop();
    } else {
      segments.push(segment);
    }
  }
  if (segments.length === 0) throw new ScmlError(`URI "${shorten(uri)}" names no file`);
  return { kind: 'relative', path: segments.join('/') };
}

function shorten(text) {
  return text.length > 80 ? `${text.slice(0, 77)}...` : text;
}

function decodeDataUri(uri) {
  const comma = uri.indexOf(',');
  if (comma < 0) throw new ScmlError('a data: URI has no comma');
  const header = uri.slice(5, comma);
  const payload = uri.slice(comma + 1);
  const parts = header.split(';');
  const mimeType = (parts[0] || 'text/plain').toLowerCase();
  const base64 = parts.slice(1).some((part) => part.toLowerCase() === 'base64');
  if (base64) {
    const clean = payload.replace(/\s+/g, '');
    if (!/^[A-Za-z0-9+/]*={0,2}$/.test(clean) || clean.length % 4 === 1) throw new ScmlError('a data: URI has malformed base64');
    return { kind: 'data', mimeType, bytes: base64ToBytes(clean) };
  }
  let text;
  try {
    text = decodeURIComponent(payload);
  } catch {
    throw new ScmlError('a data: URI has a malformed percent-escape');
  }
  return { kind: 'data', mimeType, bytes: new TextEncoder().encode(text) };
}

function base64ToBytes(text) {
  if (typeof Buffer !== 'undefined') {
    const buffer = Buffer.from(text, 'base64');
    return new Uint8Array(buffer.buffer, buffer.byteOffset, buffer.byteLength);
  }
  const binary = atob(text);
  const bytes = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; i += 1) bytes[i] = binary.charCodeAt(i);
  return bytes;
}

/**
 * Guess an image's media type from its first bytes.
 *
 * @param {Uint8Array} bytes image file contents
 * @returns {'image/png'|'image/jpeg'|null}
 */
export function sniffImageType(bytes) {
  if (bytes.length >= 8 && bytes[0] === 0x89 && bytes[1] === 0x50 && bytes[2] === 0x4e && bytes[3] === 0x47) return 'image/png';
  if (bytes.length >= 3 && bytes[0] === 0xff && bytes[1] === 0xd8 && bytes[2] === 0xff) return 'image/jpeg';
  return null;
}

/**
 * A reader of an asset's images and buffers.
 *
 * @param {object} parsed result of `parseAsset`
 * @param {(path: string) => Promise<Uint8Array>} readRelative reads a normalised relative path
 *   (from `classifyUri`) inside the asset's folder; it must refuse paths (and symlinks) that
 *   leave the folder. Pass a function that throws for assets that must be self-contained.
 * @returns {{imageBytes: (index: number) => Promise<{bytes: Uint8Array, mimeType: string}>,
 *            bufferBytes: (index: number) => Promise<Uint8Array>,
 *            relativeBytes: (uri: string) => Promise<Uint8Array>}}
 */
export function createResourceReader(parsed, readRelative) {
  const { json, bin } = parsed;
  const buffers = new Map();
  const readUri = async (uri) => {
    const target = classifyUri(uri);
    if (target.kind === 'data') return target;
    return { kind: 'relative', mimeType: null, bytes: await readRelative(target.path) };
  };
  const bufferBytes = async (index) => {
    if (buffers.has(index)) return buffers.get(index);
    const buffer = Array.isArray(json.buffers) ? json.buffers[index] : undefined;
    if (buffer === null || typeof buffer !== 'object') throw new ScmlError(`buffer ${index} does not exist`);
    let bytes;
    if (buffer.uri === undefined) {
      if (index !== 0 || !bin) throw new ScmlError(`buffer ${index} has no uri and is not the .glb binary chunk`);
      bytes = bin;
    } else {
      bytes = (await readUri(buffer.uri)).bytes;
    }
    if (Number.isInteger(buffer.byteLength) && bytes.length < buffer.byteLength) {
      throw new ScmlError(`buffer ${index} has ${bytes.length} bytes, fewer than its byteLength ${buffer.byteLength}`);
    }
    buffers.set(index, bytes);
    return bytes;
  };
  const imageBytes = async (index) => {
    const image = Array.isArray(json.images) ? json.images[index] : undefined;
    if (image === null || typeof image !== 'object') throw new ScmlError(`image ${index} does not exist`);
    let bytes;
    let mimeType = typeof image.mimeType === 'string' ? image.mimeType : null;
    if (typeof image.uri === 'string') {
      const read = await readUri(image.uri);
      bytes = read.bytes;
      if (!mimeType && read.kind === 'data' && read.mimeType.startsWith('image/')) mimeType = read.mimeType;
    } else if (Number.isInteger(image.bufferView)) {
      const view = Array.isArray(json.bufferViews) ? json.bufferViews[image.bufferView] : undefined;
      if (view === null || typeof view !== 'object' || !Number.isInteger(view.buffer)) {
        throw new ScmlError(`image ${index} names buffer view ${image.bufferView}, which does not exist`);
      }
      const buffer = await bufferBytes(view.buffer);
      const start = Number.isInteger(view.byteOffset) ? view.byteOffset : 0;
      if (!Number.isInteger(view.byteLength) || start < 0 || view.byteLength < 0 || start + view.byteLength > buffer.length) {
        throw new ScmlError(`buffer view ${image.bufferView} of image ${index} lies outside its buffer`);
      }
      bytes = buffer.subarray(start, start + view.byteLength);
    } else {
      throw new ScmlError(`image ${index} has neither a uri nor a bufferView`);
    }
    return { bytes, mimeType: sniffImageType(bytes) || mimeType || 'application/octet-stream' };
  };
  // Pyramid tiles and descriptors: relative URIs only (PYRAMID uri has no scheme), read inside the folder.
  const relativeBytes = async (uri) => {
    const target = classifyUri(uri);
    if (target.kind !== 'relative') throw new ScmlError(`refusing pyramid URI "${shorten(uri)}": it must be a relative URI`);
    return readRelative(target.path);
  };
  return { imageBytes, bufferBytes, relativeBytes };
}
