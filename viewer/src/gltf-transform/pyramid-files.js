/**
 * The tile folders of pyramid views (`{uri}_files/` and the DeepZoom descriptor `{uri}.dzi`,
 * SCML-PYR-7, SCML-PYR-9) beside a glTF asset that glTF Transform wrote.
 *
 * glTF Transform reads and writes only the resources glTF itself names (buffers and images), and
 * an extension's `read`/`write` hooks are synchronous and see neither the asset's path nor the
 * file system: the registered EXT_scml extension keeps the JSON and the base level of a pyramid
 * view, but not its tiles. After `io.write(target, document)`, copy them with
 * `copyPyramidFiles(source, target)`.
 *
 * @module gltf-transform/pyramid-files
 */

import { copyFile, lstat, mkdir, readdir, readFile, realpath, rename, rm } from 'node:fs/promises';
import path from 'node:path';
import { classifyUri, parseAsset } from '../core/resources.js';
import { ScmlError } from '../core/errors.js';

const isObject = (value) => value !== null && typeof value === 'object' && !Array.isArray(value);

/**
 * The pyramid image URIs of every EXT_scml material of a glTF JSON, as normalised relative paths
 * (percent-decoded), each once.
 *
 * @param {object} json the glTF JSON
 * @returns {string[]} for example `['tiles/v0-hsh-0', 'tiles/v0-hsh-1']`
 * @throws {ScmlError} for a URI that is not relative or leaves the asset's folder
 */
export function pyramidImagePaths(json) {
  const found = new Set();
  const visit = (value) => {
    if (Array.isArray(value)) value.forEach(visit);
    else if (isObject(value)) {
      if (isObject(value.pyramid) && typeof value.pyramid.uri === 'string') {
        const classified = classifyUri(value.pyramid.uri);
        if (classified.kind !== 'relative') throw new ScmlError(`pyramid uri "${value.pyramid.uri}" is not a relative path`);
        found.add(classified.path);
      }
      Object.values(value).forEach(visit);
    }
  };
  for (const material of Array.isArray(json.materials) ? json.materials : []) visit(material?.extensions?.EXT_scml);
  return [...found];
}

/**
 * Copy the tile folders and DeepZoom descriptors of every pyramid image of `source` beside
 * `target`, the same relative paths. Each file is written under a temporary name and renamed, so
 * no partial tile is left; a path that leaves the source's folder, or a symbolic link, is refused.
 *
 * @param {string} source the `.gltf` or `.glb` the document was read from
 * @param {string} target the `.gltf` or `.glb` it was written to
 * @returns {Promise<number>} the number of files copied (0 for an asset without pyramid views)
 * @throws {ScmlError} when a tile folder is missing, refused or cannot be copied
 */
export async function copyPyramidFiles(source, target) {
  const { json } = parseAsset(new Uint8Array(await readFile(source)));
  const from = await realpath(path.dirname(path.resolve(source)));
  const to = path.dirname(path.resolve(target));
  if (from === (await realpath(to).catch(() => to))) return 0; // written beside its source: the tiles are there
  let copied = 0;
  for (const relative of pyramidImagePaths(json)) {
    const folder = `${relative}_files`;
    const kind = await entryKind(from, folder);
    if (kind !== 'directory') throw new ScmlError(`the tile folder "${folder}" of ${path.basename(source)} is ${kind}`);
    copied += await copyTree(from, to, folder);
    if ((await entryKind(from, `${relative}.dzi`)) === 'file') copied += await copyOne(from, to, `${relative}.dzi`);
  }
  return copied;
}

// 'file', 'directory', or why it is neither; symbolic links are refused (they may leave the folder).
async function entryKind(root, relative) {
  let current = root;
  for (const segment of relative.split('/')) {
    current = path.join(current, segment);
    let info;
    try {
      info = await lstat(current);
    } catch {
      return 'missing';
    }
    if (info.isSymbolicLink()) throw new ScmlError(`refusing "${relative}": ${path.relative(root, current)} is a symbolic link`);
  }
  const info = await lstat(current);
  return info.isDirectory() ? 'directory' : info.isFile() ? 'file' : 'not a file';
}

async function copyTree(from, to, relative) {
  let copied = 0;
  for (const entry of await readdir(path.join(from, relative), { withFileTypes: true })) {
    const child = `${relative}/${entry.name}`;
    if (entry.isSymbolicLink()) throw new ScmlError(`refusing "${child}": it is a symbolic link`);
    if (entry.isDirectory()) copied += await copyTree(from, to, child);
    else if (entry.isFile()) copied += await copyOne(from, to, child);
  }
  return copied;
}

async function copyOne(from, to, relative) {
  const destination = path.join(to, ...relative.split('/'));
  await mkdir(path.dirname(destination), { recursive: true });
  const staging = `${destination}.${process.pid}.partial`;
  try {
    await copyFile(path.join(from, ...relative.split('/')), staging);
    await rename(staging, destination);
  } catch (error) {
    await rm(staging, { force: true });
    throw new ScmlError(`cannot copy "${relative}": ${error.message}`);
  }
  return 1;
}
