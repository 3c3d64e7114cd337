"""Deep mode for PNG pyramids: coarser levels are the 2 x 2 means of finer ones, overlaps repeat their neighbours,
the base texture is the base level (SCML-PYR-11, -12, -13, -15).

Tiles are decoded through a byte-bounded cache: each coarse tile is compared with the 2 x 2 finer tiles under it
(each finer tile belongs to exactly one such group), and each tile with its right and lower neighbours, row by row.
"""
from __future__ import annotations

import numpy as np

from . import deep
from .asset import Asset
from .pyramid import TileCache, decode_tile, grid, level_size, max_level, tile_rectangle

TOLERANCE = 1  # texels: the spec's rounding is exact, but normal and sRGB maps pass through floating point


def _sums(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    height, width = values.shape[:2]
    shape = (-(-height // 2), -(-width // 2))
    sums = np.zeros(shape + values.shape[2:])
    counts = np.zeros(shape + (1,))
    for dy in (0, 1):
        for dx in (0, 1):
            part = values[dy::2, dx::2]
            sums[:part.shape[0], :part.shape[1]] += part
            counts[:part.shape[0], :part.shape[1]] += 1
    return sums, counts


def _nearest(normalised: np.ndarray, levels: int) -> np.ndarray:
    return np.floor(normalised * levels + 0.5).clip(0, levels)


def _srgb_eotf(v):
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _srgb_oetf(v):
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def expected_coarse(finer: np.ndarray, entry: dict, kind: str, bits: int) -> np.ndarray:
    """The texels that SCML-PYR-11 / -12 derive from a block of finer texels (H x W x C), as float64."""
    levels = (1 << bits) - 1
    semantic = entry.get("semantic") if kind == "map" else None
    channels = finer.shape[-1]
    if semantic == "normal" and channels == 3:
        offset = np.asarray(entry.get("offset", [-1.0] * 3), float)
        scale = np.asarray(entry.get("scale", [2.0] * 3), float)
        normals = offset + scale * finer / levels
        length = np.linalg.norm(normals, axis=-1, keepdims=True)
        normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
        sums, _ = _sums(normals)
        norm = np.linalg.norm(sums, axis=-1, keepdims=True)
        mean = np.where(norm > 0, sums / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 1.0]))
        with np.errstate(divide="ignore", invalid="ignore"):
            return _nearest(np.nan_to_num((mean - offset) / scale), levels)
    if semantic in ("albedo", "ambient") and entry.get("transfer", "srgb") == "srgb":
        offset = np.asarray(entry.get("offset", [0.0] * channels), float)
        scale = np.asarray(entry.get("scale", [1.0] * channels), float)
        sums, counts = _sums(_srgb_eotf(offset + scale * finer / levels))
        with np.errstate(divide="ignore", invalid="ignore"):
            return _nearest(np.nan_to_num((_srgb_oetf(sums / counts) - offset) / scale), levels)
    sums, counts = _sums(finer.astype(np.float64))
    return np.floor((2 * sums + counts) / (2 * counts))


def check_levels(asset: Asset, geometry, at: str, entry: dict, kind: str, headers: dict, base_header: dict) -> None:
    """Deep checks of one PNG pyramid image whose every tile header was read and is well formed."""
    width, height, tile_size, overlap, base = geometry
    uri = entry["pyramid"]["uri"]
    bits = entry.get("bitDepth", 8)
    cache = TileCache()
    finest = max_level(width, height)
    problems = {"PYRAMID_LEVEL_MISMATCH": [0, None], "PYRAMID_OVERLAP_MISMATCH": [0, None]}

    def core(level: int, column: int, row: int) -> np.ndarray:
        level_w, level_h = level_size(width, height, level)
        x0, y0, _, _ = tile_rectangle(level_w, level_h, tile_size, overlap, column, row)
        pixels = cache.get((level, column, row), headers[(level, column, row)])
        cx, cy = column * tile_size, row * tile_size
        return pixels[cy - y0:min(level_h, cy + tile_size) - y0, cx - x0:min(level_w, cx + tile_size) - x0]

    def note(code: str, text: str) -> None:
        problems[code][0] += 1
        problems[code][1] = problems[code][1] or text

    for level in range(finest, -1, -1):
        level_w, level_h = level_size(width, height, level)
        columns, rows = grid(level_w, level_h, tile_size)
        for row in range(rows):
            for column in range(columns):
                _overlaps(cache, headers, geometry, level, column, row, columns, rows, note)
                if level == finest:
                    continue
                finer_columns, finer_rows = grid(*level_size(width, height, level + 1), tile_size)
                block_rows = []
                for fy in (2 * row, 2 * row + 1):
                    if fy < finer_rows:
                        block_rows.append(np.concatenate([core(level + 1, fx, fy) for fx in (2 * column, 2 * column + 1)
                                                          if fx < finer_columns], axis=1))
                expected = expected_coarse(np.concatenate(block_rows, axis=0), entry, kind, bits)
                found = core(level, column, row).astype(np.float64)
                if expected.shape != found.shape:
                    note("PYRAMID_LEVEL_MISMATCH", f"tile {level}/{column}_{row} does not match the finer tiles' shape")
                    continue
                difference = np.abs(found - expected)
                if difference.max(initial=0) > TOLERANCE:
                    note("PYRAMID_LEVEL_MISMATCH", f"tile {level}/{column}_{row} differs from the 2 x 2 mean of level "
                                                   f"{level + 1} by up to {int(difference.max())} texels")
    _base(asset, cache, headers, geometry, base_header, core, note)
    for code, (count, first) in problems.items():
        if count:
            more = f" (and {count - 1} other tile(s))" if count > 1 else ""
            asset.report.add(code, f"{at}/pyramid/uri", where=f"Pyramid {uri}{more}", reason=first)


def _overlaps(cache, headers, geometry, level, column, row, columns, rows, note) -> None:
    """The texels that tile (column, row) shares with its right, lower-left, lower and lower-right neighbours agree."""
    width, height, tile_size, overlap, _ = geometry
    if overlap == 0:
        return
    level_w, level_h = level_size(width, height, level)
    mine = tile_rectangle(level_w, level_h, tile_size, overlap, column, row)
    for dx, dy in ((1, 0), (-1, 1), (0, 1), (1, 1)):
        other_column, other_row = column + dx, row + dy
        if not (0 <= other_column < columns and other_row < rows):
            continue
        theirs = tile_rectangle(level_w, level_h, tile_size, overlap, other_column, other_row)
        x0, y0 = max(mine[0], theirs[0]), max(mine[1], theirs[1])
        x1, y1 = min(mine[2], theirs[2]), min(mine[3], theirs[3])
        if x0 >= x1 or y0 >= y1:
            continue
        a = cache.get((level, column, row), headers[(level, column, row)])
        b = cache.get((level, other_column, other_row), headers[(level, other_column, other_row)])
        if not np.array_equal(a[y0 - mine[1]:y1 - mine[1], x0 - mine[0]:x1 - mine[0]],
                              b[y0 - theirs[1]:y1 - theirs[1], x0 - theirs[0]:x1 - theirs[0]]):
            note("PYRAMID_OVERLAP_MISMATCH", f"tiles {level}/{column}_{row} and {level}/{other_column}_{other_row} "
                                             "hold different texels where they overlap")


def _base(asset, cache, headers, geometry, base_header, core, note) -> None:
    """SCML-PYR-13: the base texture (a PNG) is level baseLevel assembled from its tiles' cores, texel for texel."""
    width, height, tile_size, _, base = geometry
    if base_header.get("mimeType") != "image/png" or deep._decoded_bytes(base_header) > deep.DECODE_BUDGET_BYTES:
        return
    try:
        texture = decode_tile(base_header)
    except Exception:  # noqa: BLE001 - an undecodable base texture is reported by the deep decode of every image
        return
    columns, rows = grid(*level_size(width, height, base), tile_size)
    for row in range(rows):
        for column in range(columns):
            part = core(base, column, row)
            x, y = column * tile_size, row * tile_size
            if not np.array_equal(texture[y:y + part.shape[0], x:x + part.shape[1]], part):
                note("PYRAMID_LEVEL_MISMATCH", f"the base texture differs from level {base} (tile {base}/{column}_{row})")
                return
