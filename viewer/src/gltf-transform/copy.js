#!/usr/bin/env node
/**
 * `node viewer/src/gltf-transform/copy.js IN OUT`: read a glTF asset with glTF Transform and
 * write it again (`.glb` or `.gltf` by OUT's extension) with EXT_scml registered: the
 * `gltf-transform copy` of a pipeline that keeps EXT_scml. Exit 1 with a one-line message on
 * failure; OUT is written to a temporary name first and renamed, so no partial output is left.
 * The tile folders of pyramid views are copied beside OUT (see pyramid-files.js).
 *
 * @module gltf-transform/copy
 */

import { rename, rm, mkdtemp, readdir } from 'node:fs/promises';
import path from 'node:path';
import { NodeIO } from '@gltf-transform/core';
import { EXTScml } from './ext-scml.js';
import { copyPyramidFiles } from './pyramid-files.js';

async function copy(input, output) {
  const io = new NodeIO().registerExtensions([EXTScml]);
  const document = await io.read(input);
  // A .gltf writes its images beside it: stage everything in a temporary folder, then move.
  const target = path.resolve(output);
  const staging = await mkdtemp(path.join(path.dirname(target), '.scml-copy-'));
  try {
    await io.write(path.join(staging, path.basename(target)), document);
    // glTF Transform carries no pyramid tiles (they are not glTF resources): they go beside OUT first.
    await copyPyramidFiles(input, target);
    for (const name of await readdir(staging)) {
      if (name !== path.basename(target)) await rename(path.join(staging, name), path.join(path.dirname(target), name));
    }
    await rename(path.join(staging, path.basename(target)), target);
  } finally {
    await rm(staging, { recursive: true, force: true });
  }
}

const [input, output, ...extra] = process.argv.slice(2);
if (!input || !output || extra.length) {
  process.stderr.write('usage: node copy.js IN.(glb|gltf) OUT.(glb|gltf)\n');
  process.exitCode = 2;
} else {
  try {
    await copy(input, output);
  } catch (error) {
    process.stderr.write(`copy: ${String(error && error.message ? error.message : error).split('\n')[0]}\n`);
    process.exitCode = 1;
  }
}
