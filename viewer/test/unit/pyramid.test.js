// Pyramid views in the decoder core: DeepZoom level geometry, regions assembled from tile cores
// (overlap skipped), and levels and regions of the spec's example evaluated from its tiles.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { cp, mkdtemp, readFile, writeFile } from 'node:fs/promises';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { pyramidGeometry, readRegion, tilePath } from '../../src/core/pyramid.js';
import { relightView } from '../../src/core/evaluate.js';
import { openAssetFile } from '../../src/core/node-files.js';

const here = path.dirname(fileURLToPath(import.meta.url));
const EXAMPLE = path.resolve(here, '../../../spec/EXT_scml/examples/pyramid');
const LIGHT = [0.3, -0.2, 0.93];

test('DeepZoom level numbering: level 0 is 1 × 1, maxLevel the view, sides rounded up', () => {
  const geometry = pyramidGeometry(600, 400, { tileSize: 254, overlap: 1, baseLevel: 8 });
  assert.equal(geometry.maxLevel, 10);
  assert.deepEqual(geometry.levelSize(10), { width: 600, height: 400 });
  assert.deepEqual(geometry.levelSize(9), { width: 300, height: 200 });
  assert.deepEqual(geometry.levelSize(7), { width: 75, height: 50 });
  assert.deepEqual(geometry.levelSize(1), { width: 2, height: 1 });
  assert.deepEqual(geometry.levelSize(0), { width: 1, height: 1 });
  assert.deepEqual(geometry.tileGrid(10), { columns: 3, rows: 2 });
  assert.deepEqual(geometry.tileRect(10, 0, 0), { x: 0, y: 0, width: 255, height: 255 });
  assert.deepEqual(geometry.tileRect(10, 1, 1), { x: 253, y: 253, width: 256, height: 147 });
  assert.deepEqual(geometry.tileRect(10, 2, 0), { x: 507, y: 0, width: 93, height: 255 });
  assert.throws(() => geometry.levelSize(11), /levels 0 to 10/);
  assert.equal(tilePath('pyramid/v0-ptm-0', 10, 2, 1, 'png'), 'pyramid/v0-ptm-0_files/10/2_1.png');
});

test('a region is read from the cores of the tiles it meets, overlap skipped, no other tile read', async () => {
  const geometry = pyramidGeometry(23, 17, { tileSize: 5, overlap: 2, baseLevel: 0 });
  const level = geometry.maxLevel;
  const code = (x, y) => (x * 7 + y * 31) % 251; // the texel names its level pixel
  const read = [];
  const readTile = async (column, row, rect) => {
    read.push(`${column}_${row}`);
    const data = new Uint8Array(rect.width * rect.height);
    for (let y = 0; y < rect.height; y += 1) for (let x = 0; x < rect.width; x += 1) data[y * rect.width + x] = code(rect.x + x, rect.y + y);
    return { channels: 1, bitDepth: 8, data };
  };
  const region = { x: 3, y: 6, width: 9, height: 4 }; // columns 0..2, row 1 only
  const out = await readRegion(geometry, level, region, readTile);
  assert.deepEqual(read.sort(), ['0_1', '1_1', '2_1']);
  for (let y = 0; y < region.height; y += 1) {
    for (let x = 0; x < region.width; x += 1) assert.equal(out.data[y * region.width + x], code(region.x + x, region.y + y), `pixel ${x},${y}`);
  }
  await assert.rejects(readRegion(geometry, level, { x: 20, y: 0, width: 4, height: 1 }, readTile), /not inside level/);
});

test('the example at its base level, from tiles, equals the material\'s base textures', async () => {
  const asset = await openAssetFile(path.join(EXAMPLE, 'pyramid.gltf'));
  const geometry = asset.description.views[0].pyramid;
  const fromTiles = await relightView(asset, { light: LIGHT, level: geometry.baseLevel });
  // The same file without its pyramid: a view of the base level's size relit from the base textures.
  const folder = await mkdtemp(path.join(os.tmpdir(), 'scml-js-pyramid-'));
  await cp(EXAMPLE, folder, { recursive: true });
  const json = JSON.parse(await readFile(path.join(folder, 'pyramid.gltf'), 'utf8'));
  const view = json.extensions.EXT_scml.views[0];
  Object.assign(view, geometry.levelSize(geometry.baseLevel));
  delete view.pyramid;
  await writeFile(path.join(folder, 'flat.gltf'), JSON.stringify(json));
  const fromBase = await relightView(await openAssetFile(path.join(folder, 'flat.gltf')), { light: LIGHT });
  assert.equal(fromTiles.width, fromBase.width);
  assert.equal(fromTiles.height, fromBase.height);
  assert.deepEqual(Array.from(fromTiles.data), Array.from(fromBase.data));
});

test('a region of a level equals that crop of the whole level (rows and columns in place)', async () => {
  const asset = await openAssetFile(path.join(EXAMPLE, 'pyramid.gltf'));
  const whole = await relightView(asset, { light: LIGHT, level: 10 });
  assert.equal(whole.width, 600);
  assert.equal(whole.height, 400);
  const region = { x: 240, y: 230, width: 31, height: 57 }; // across the tile seams at 254
  const part = await relightView(asset, { light: LIGHT, level: 10, region });
  assert.equal(part.width, 31);
  assert.equal(part.height, 57);
  for (let y = 0; y < region.height; y += 1) {
    for (let x = 0; x < region.width; x += 1) {
      for (let c = 0; c < 3; c += 1) {
        assert.equal(part.data[(y * 31 + x) * 3 + c], whole.data[((region.y + y) * 600 + region.x + x) * 3 + c]);
      }
    }
  }
  // Levels differ: level 9 is the 2 × 2 mean of level 10, not a copy of the base texture.
  const coarse = await relightView(asset, { light: LIGHT, level: 9 });
  assert.deepEqual([coarse.width, coarse.height], [300, 200]);
  let difference = 0;
  for (let y = 0; y < 200; y += 1) {
    for (let x = 0; x < 300; x += 1) {
      const mean = (whole.data[((2 * y) * 600 + 2 * x) * 3] + whole.data[((2 * y) * 600 + 2 * x + 1) * 3]
        + whole.data[((2 * y + 1) * 600 + 2 * x) * 3] + whole.data[((2 * y + 1) * 600 + 2 * x + 1) * 3]) / 4;
      difference = Math.max(difference, Math.abs(coarse.data[(y * 300 + x) * 3] - mean));
    }
  }
  assert.ok(difference < 0.05, `level 9 follows level 10 (max difference from the 2 × 2 mean ${difference})`);
});

test('--level and --region are refused on a view without a pyramid', async () => {
  const asset = await openAssetFile(path.resolve(here, '../../../spec/EXT_scml/examples/ptm_rgb/ptm_rgb.gltf'));
  await assert.rejects(relightView(asset, { light: LIGHT, level: 0 }), /has no pyramid/);
});
