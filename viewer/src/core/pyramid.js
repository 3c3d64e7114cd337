/**
 * Pyramid views (multiresolution, DeepZoom layout): level sizes, tile rectangles and tile paths,
 * and reading the texels of one level's region of a plane or map from its tiles.
 *
 * Level numbering is DeepZoom's: maxLevel = ceil(log2(max(W, H))), level 0 is 1 × 1, level l is
 * ceil(W / 2^(maxLevel − l)) × ceil(H / 2^(maxLevel − l)). The tile in column c, row r of a level
 * holds the level pixels [max(0, c·T − O), min(w, (c + 1)·T + O)) and likewise in y. A pixel is
 * read from the tile whose core [c·T, (c + 1)·T) contains it: that is the rule for JPEG tiles, and
 * for PNG tiles any tile holding the pixel has the same texel.
 *
 * @module core/pyramid
 */

import { ScmlError } from './errors.js';

/** Most levels a pyramid may have: 2^40 pixels a side is far beyond any capture. */
const MAX_LEVELS = 41;

/**
 * The level geometry of a pyramid view.
 *
 * @param {number} width view width in pixels (≥ 1)
 * @param {number} height view height in pixels (≥ 1)
 * @param {{tileSize: number, overlap: number, baseLevel: number}} pyramid the view's `pyramid`
 * @returns {{maxLevel: number, tileSize: number, overlap: number, baseLevel: number,
 *   levelSize: (level: number) => {width: number, height: number},
 *   tileGrid: (level: number) => {columns: number, rows: number},
 *   tileRect: (level: number, column: number, row: number) => {x: number, y: number, width: number, height: number}}}
 *   tileRect is the rectangle of level pixels the tile's image holds (overlap included)
 */
export function pyramidGeometry(width, height, pyramid) {
  const longer = Math.max(width, height);
  const maxLevel = longer > 1 ? Math.ceil(Math.log2(longer)) : 0;
  if (maxLevel >= MAX_LEVELS) throw new ScmlError(`a pyramid of a ${width} × ${height} view has too many levels`);
  const { tileSize, overlap, baseLevel } = pyramid;
  const levelSize = (level) => {
    checkLevel(level, maxLevel);
    const factor = 2 ** (maxLevel - level);
    return { width: Math.ceil(width / factor), height: Math.ceil(height / factor) };
  };
  const tileGrid = (level) => {
    const size = levelSize(level);
    return { columns: Math.ceil(size.width / tileSize), rows: Math.ceil(size.height / tileSize) };
  };
  const tileRect = (level, column, row) => {
    const size = levelSize(level);
    const x = Math.max(0, column * tileSize - overlap);
    const y = Math.max(0, row * tileSize - overlap);
    return { x, y, width: Math.min(size.width, (column + 1) * tileSize + overlap) - x,
      height: Math.min(size.height, (row + 1) * tileSize + overlap) - y };
  };
  return { maxLevel, tileSize, overlap, baseLevel, levelSize, tileGrid, tileRect };
}

function checkLevel(level, maxLevel) {
  if (!Number.isInteger(level) || level < 0 || level > maxLevel) {
    throw new ScmlError(`level ${level} does not exist: the pyramid has levels 0 to ${maxLevel}`);
  }
}

/**
 * The tile file extension of a pyramid image: its `mimeType`, else the container of its plane's or
 * map's own texture, which every tile shares (SCML-PYR-10): the glTF image's `mimeType`, the
 * extension of its URI, or its first bytes. (The `.dzi` descriptor is never read: the JSON alone
 * describes the pyramid, SCML-PYR-9.)
 *
 * @param {{uri: string, mimeType: string|null}} image a plane's or map's `pyramid`
 * @param {object|undefined} gltfImage the glTF image of the plane's or map's texture
 * @param {() => Promise<Uint8Array>} baseBytes reads that image's bytes (only when nothing else tells)
 * @returns {Promise<'png'|'jpg'>}
 */
export async function tileExtension(image, gltfImage, baseBytes) {
  const byType = { 'image/png': 'png', 'image/jpeg': 'jpg' };
  if (byType[image.mimeType]) return byType[image.mimeType];
  if (byType[gltfImage?.mimeType]) return byType[gltfImage.mimeType];
  const uri = typeof gltfImage?.uri === 'string' ? gltfImage.uri.replace(/[?#].*$/s, '').toLowerCase() : '';
  if (uri.endsWith('.png')) return 'png';
  if (uri.endsWith('.jpg') || uri.endsWith('.jpeg')) return 'jpg';
  const bytes = await baseBytes();
  if (bytes[0] === 0x89 && bytes[1] === 0x50) return 'png';
  if (bytes[0] === 0xff && bytes[1] === 0xd8) return 'jpg';
  throw new ScmlError(`the tiles of ${image.uri} are neither PNG nor JPEG (its texture is neither)`);
}

/** The relative path of one tile: `{uri}_files/{level}/{column}_{row}.{ext}`. */
export function tilePath(uri, level, column, row, extension) {
  return `${uri}_files/${level}/${column}_${row}.${extension}`;
}

/**
 * The tiles whose cores meet a region of a level (SCML-PYR-16): those a decoder reads, and no other.
 *
 * @param {object} geometry from `pyramidGeometry`
 * @param {number} level 0..maxLevel
 * @param {{x: number, y: number, width: number, height: number}} region in level pixels, inside the level
 * @returns {{columns: [number, number], rows: [number, number]}} first and last column and row, inclusive
 * @throws {ScmlError} for a region that is not integer, empty or not inside the level
 */
export function tilesMeetingRegion(geometry, level, region) {
  const size = geometry.levelSize(level);
  const { x, y, width, height } = region;
  if (![x, y, width, height].every(Number.isInteger) || x < 0 || y < 0 || width < 1 || height < 1
    || x + width > size.width || y + height > size.height) {
    throw new ScmlError(`region ${x},${y},${width},${height} is not inside level ${level} (${size.width} × ${size.height})`);
  }
  const T = geometry.tileSize;
  return { columns: [Math.floor(x / T), Math.floor((x + width - 1) / T)], rows: [Math.floor(y / T), Math.floor((y + height - 1) / T)] };
}

/**
 * The texels of a region of one level of a pyramid image, assembled from the tiles whose cores
 * meet the region (no other tile is read).
 *
 * @param {object} geometry from `pyramidGeometry`
 * @param {number} level 0..maxLevel
 * @param {{x: number, y: number, width: number, height: number}} region in level pixels, inside the level
 * @param {(column: number, row: number, rect: object) => Promise<{channels: number, bitDepth: number,
 *   data: Uint8Array|Uint16Array}>} readTile decodes one tile, which must have rect's size
 * @returns {Promise<{width: number, height: number, channels: number, bitDepth: number,
 *   data: Uint8Array|Uint16Array}>} width·height·channels texels, rows from the top
 */
export async function readRegion(geometry, level, region, readTile) {
  const { x, y, width, height } = region;
  const { columns, rows } = tilesMeetingRegion(geometry, level, region);
  const T = geometry.tileSize;
  let out = null;
  for (let row = rows[0]; row <= rows[1]; row += 1) {
    for (let column = columns[0]; column <= columns[1]; column += 1) {
      const rect = geometry.tileRect(level, column, row);
      const tile = await readTile(column, row, rect);
      if (!out) {
        out = { width, height, channels: tile.channels, bitDepth: tile.bitDepth,
          data: new (tile.bitDepth === 16 ? Uint16Array : Uint8Array)(width * height * tile.channels) };
      } else if (tile.channels !== out.channels || tile.bitDepth !== out.bitDepth) {
        throw new ScmlError(`tile ${column}_${row} of level ${level} has ${tile.channels} channel(s) at ${tile.bitDepth} bits, unlike its neighbours`);
      }
      // The part of this tile's core inside the region.
      const x0 = Math.max(x, column * T), x1 = Math.min(x + width, (column + 1) * T);
      const y0 = Math.max(y, row * T), y1 = Math.min(y + height, (row + 1) * T);
      const C = out.channels;
      for (let py = y0; py < y1; py += 1) {
        const from = ((py - rect.y) * rect.width + (x0 - rect.x)) * C;
        out.data.set(tile.data.subarray(from, from + (x1 - x0) * C), ((py - y) * width + (x0 - x)) * C);
      }
    }
  }
  return out;
}
