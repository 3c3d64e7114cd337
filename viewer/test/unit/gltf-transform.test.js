// glTF Transform round trip: read then write with EXT_scml registered keeps every EXT_scml object
// (compared with indices resolved to what they point at) and relights identically. A pyramid view's
// tile folders are outside glTF's resources: glTF Transform keeps its JSON and base level, and
// copyPyramidFiles carries the tiles beside the output.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createHash } from 'node:crypto';
import { access, cp, mkdir, mkdtemp, readdir, readFile, rm, symlink } from 'node:fs/promises';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { NodeIO } from '@gltf-transform/core';
import { EXTScml } from '../../src/gltf-transform/ext-scml.js';
import { openAssetFile } from '../../src/core/node-files.js';
import { evaluateModel, relightView } from '../../src/core/evaluate.js';
import { copyPyramidFiles, pyramidImagePaths } from '../../src/gltf-transform/pyramid-files.js';

const here = path.dirname(fileURLToPath(import.meta.url));
const CONFORMANCE = path.resolve(here, '../../../conformance');

async function inputs() {
  const valid = (await readdir(path.join(CONFORMANCE, 'files/valid'))).filter((n) => n.endsWith('.gltf'))
    .map((n) => path.join(CONFORMANCE, 'files/valid', n));
  const decoder = (await readdir(path.join(CONFORMANCE, 'decoder'))).map((n) => path.join(CONFORMANCE, 'decoder', n, `${n}.gltf`));
  return [...valid, path.join(CONFORMANCE, 'files/valid/pyramid/pyramid.gltf'), ...decoder];
}

/**
 * The EXT_scml content of a file with every index replaced by what it points at: texture slots by
 * the image's SHA-256, texCoord and sampler; view and tile nodes by their translation and mesh
 * material; materials by their own EXT_scml content.
 */
async function resolvedScml(asset) {
  const { json } = asset;
  const hashes = new Map();
  const imageHash = async (index) => {
    if (!hashes.has(index)) hashes.set(index, createHash('sha256').update((await asset.imageBytes(index)).bytes).digest('hex'));
    return hashes.get(index);
  };
  const resolveTextures = async (value) => {
    if (Array.isArray(value)) return Promise.all(value.map(resolveTextures));
    if (value === null || typeof value !== 'object') return value;
    const out = {};
    for (const [key, item] of Object.entries(value)) {
      if (key === 'texture' && item && Number.isInteger(item.index)) {
        const textureDef = json.textures[item.index];
        const sampler = { magFilter: null, minFilter: null, wrapS: 10497, wrapT: 10497, ...(json.samplers || [])[textureDef.sampler] };
        const { index, texCoord = 0, ...rest } = item;
        out[key] = { image: await imageHash(textureDef.source), texCoord, sampler, ...rest };
      } else {
        out[key] = await resolveTextures(item);
      }
    }
    return out;
  };
  const material = async (index) => resolveTextures(json.materials[index].extensions.EXT_scml);
  const node = (index) => {
    const n = json.nodes[index];
    return { translation: n.translation || [0, 0, 0], material: json.meshes[n.mesh].primitives[0].material };
  };
  const root = JSON.parse(JSON.stringify(json.extensions.EXT_scml));
  for (const view of root.views) {
    for (const holder of [view, ...(view.tiles || [])]) {
      if (Number.isInteger(holder.node)) holder.node = node(holder.node);
      if (holder.node && Number.isInteger(holder.node.material)) holder.node.material = await material(holder.node.material);
      if (Number.isInteger(holder.material)) holder.material = await material(holder.material);
    }
  }
  const materials = [];
  for (let i = 0; i < (json.materials || []).length; i += 1) if (json.materials[i].extensions?.EXT_scml) materials.push(await material(i));
  return { root, materials: materials.sort((a, b) => JSON.stringify(a).localeCompare(JSON.stringify(b))) };
}

/** Every supported model of every view at two lights: for a pyramid view, its full level read from the tiles. */
async function relightAll(asset) {
  const outputs = [];
  for (const view of asset.description.views) {
    const models = asset.description.materials[view.tiles[0].material].models.filter((m) => m.supported);
    for (const model of models) {
      for (const light of [[0.3, 0.2, 0.93], [-0.6, 0.1, 0.79]]) {
        outputs.push(Array.from((await relightView(asset, { view: view.index, model: model.id, light })).data));
      }
    }
  }
  return outputs;
}

/** A pyramid view's base level, evaluated from its material's textures alone (what a generic glTF tool keeps). */
async function relightBaseLevels(asset) {
  const outputs = [];
  for (const view of asset.description.views.filter((candidate) => candidate.pyramid)) {
    const models = asset.description.materials[view.tiles[0].material].models.filter((m) => m.supported);
    for (const model of models) outputs.push(Array.from(await evaluateModel(asset, model, view.tiles[0], [0.3, 0.2, 0.932738])));
  }
  return outputs;
}

const exists = (file) => access(file).then(() => true, () => false);

test('read/write with EXT_scml registered keeps every EXT_scml object and relights identically (.glb and .gltf)', async () => {
  const io = new NodeIO().registerExtensions([EXTScml]);
  const folder = await mkdtemp(path.join(os.tmpdir(), 'scml-gltf-transform-'));
  let pyramids = 0;
  for (const file of await inputs()) {
    const before = await openAssetFile(file);
    const expected = await resolvedScml(before);
    const expectedOutputs = await relightAll(before);
    const tileFolders = pyramidImagePaths(before.json).map((uri) => `${uri}_files`);
    const expectedBase = await relightBaseLevels(before);
    if (tileFolders.length) {
      pyramids += 1;
      assert.ok(expectedBase.length > 0, `${path.basename(file)}: no base level relit`);
    }
    for (const extension of ['.glb', '.gltf']) {
      const name = path.basename(file, '.gltf');
      const out = path.join(folder, `${name}-${extension.slice(1)}`, `${name}${extension}`);
      await mkdir(path.dirname(out));
      await io.write(out, await io.read(file));
      const after = await openAssetFile(out);
      const what = `${path.basename(file)} -> ${extension}`;
      assert.deepEqual(after.json.extensionsUsed.includes('EXT_scml'), true);
      assert.equal((after.json.extensionsRequired || []).includes('EXT_scml'), false, 'never required (SCML-SCENE-1)');
      assert.deepEqual(await resolvedScml(after), expected, what);
      // The limit: glTF Transform writes no tile folder, but the JSON and the base level survive.
      for (const tiles of tileFolders) assert.equal(await exists(path.join(path.dirname(out), tiles)), false, `${what}: ${tiles} written`);
      assert.deepEqual(await relightBaseLevels(after), expectedBase, `${what}: base level relights alike`);
      // Copied beside the output, the tiles make it whole again.
      const copied = await copyPyramidFiles(file, out);
      assert.equal(copied > 0, tileFolders.length > 0, `${what}: ${copied} pyramid files copied`);
      assert.deepEqual(await relightAll(await openAssetFile(out)), expectedOutputs, `${what} relights alike`);
    }
  }
  assert.ok(pyramids >= 3, `only ${pyramids} pyramid files in the round trip`);
});

test('copyPyramidFiles refuses a tile folder that is a symbolic link or missing, and copies nothing then', async () => {
  const source = path.join(CONFORMANCE, 'decoder/pyramid-lambertian-16');
  const folder = await mkdtemp(path.join(os.tmpdir(), 'scml-pyramid-files-'));
  const staged = path.join(folder, 'source');
  await cp(source, staged, { recursive: true });
  const name = 'pyramid-lambertian-16.gltf';
  const [first] = pyramidImagePaths(JSON.parse(await readFile(path.join(staged, name), 'utf8')));
  const tiles = path.join(staged, `${first}_files`);
  await rm(tiles, { recursive: true });
  await mkdir(path.join(folder, 'target'));
  await assert.rejects(copyPyramidFiles(path.join(staged, name), path.join(folder, 'target', name)), /is missing/);
  await symlink(path.join(source, `${first}_files`), tiles);
  await assert.rejects(copyPyramidFiles(path.join(staged, name), path.join(folder, 'target', name)), /symbolic link/);
  assert.deepEqual(await readdir(path.join(folder, 'target')), []);
});

test('without the extension registered, glTF Transform drops EXT_scml (what the extension prevents)', async () => {
  const io = new NodeIO();
  const file = path.join(CONFORMANCE, 'decoder/hsh-1-8/hsh-1-8.gltf');
  const json = (await io.writeJSON(await io.read(file))).json;
  assert.equal(json.extensions?.EXT_scml, undefined);
  assert.equal(json.materials[0].extensions?.EXT_scml, undefined);
});

test('references follow edits: replacing the first tile node re-indexes every view and tile node', async () => {
  const io = new NodeIO().registerExtensions([EXTScml]);
  const document = await io.read(path.join(CONFORMANCE, 'decoder/tiles-hsh1-8/tiles-hsh1-8.gltf'));
  const root = document.getRoot().getExtension('EXT_scml');
  const old = root.getNode('/views/0/tiles/0/node');
  const replacement = document.createNode('tile 0').setMesh(old.getMesh()).setTranslation(old.getTranslation());
  document.getRoot().listScenes()[0].addChild(replacement);
  root.setNode('/views/0/tiles/0/node', replacement);
  old.dispose();
  // Written order is now [tile 1, camera, tile 0]: both tile indices change.
  const { json } = await io.writeJSON(document);
  const tiles = json.extensions.EXT_scml.views[0].tiles;
  assert.deepEqual(tiles.map((t) => t.node), [2, 0]);
  for (const tile of tiles) {
    assert.equal(json.meshes[json.nodes[tile.node].mesh].primitives[0].material, tile.material);
    assert.equal(json.materials[tile.material].extensions.EXT_scml.tile, tiles.indexOf(tile));
  }
});
