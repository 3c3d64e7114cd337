"""How a coarser pyramid level is derived from the finer one (PYRAMID.md, "Values at a level").

Each coarser pixel comes from the 1, 2 or 4 finer pixels (2x..2x+1, 2y..2y+1)
that exist.  Coefficient planes and linear maps: the mean texel, rounded to
the nearest texel, ties upwards (the mean of the decoded values, since
decoding is affine in the texel).  Normal maps: the mean of the decoded unit
normals, renormalised, re-encoded.  sRGB albedo and ambient maps: the mean of
the linear values.  Every function takes an even number of rows (or a single
last row) of uint8/uint16 texels and returns half as many rows, ceil(W / 2)
wide.
"""
from __future__ import annotations

import numpy as np

from ..bases import linear_to_srgb


def _sums(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of the finer pixels under each coarser pixel (rows already paired or a single row)."""
    rows, width = values.shape[:2]
    out_rows, out_width = -(-rows // 2), -(-width // 2)
    sums = np.zeros((out_rows, out_width) + values.shape[2:], values.dtype)
    counts = np.zeros((out_rows, out_width, 1), np.int64)
    for dy in (0, 1):
        for dx in (0, 1):
            part = values[dy::2, dx::2]
            sums[:part.shape[0], :part.shape[1]] += part
            counts[:part.shape[0], :part.shape[1]] += 1
    return sums, counts


def halve_texels(texels: np.ndarray) -> np.ndarray:
    """Coefficient planes, depth and other linear maps: floor(mean texel + 1/2), exactly, in integers."""
    sums, counts = _sums(texels.astype(np.int64))
    return ((2 * sums + counts) // (2 * counts)).astype(texels.dtype)


def halve_normals(texels: np.ndarray) -> np.ndarray:
    """Normal maps (offset -1, scale 2): the renormalised mean unit normal; a zero mean becomes (0, 0, 1)."""
    levels = float(np.iinfo(texels.dtype).max)
    normals = texels.astype(np.float64) * (2.0 / levels) - 1.0
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-300)
    sums, _ = _sums(normals)
    length = np.linalg.norm(sums, axis=-1, keepdims=True)
    mean = np.where(length > 0, sums / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 1.0]))
    return np.clip(np.floor((mean + 1.0) / 2.0 * levels + 0.5), 0, levels).astype(texels.dtype)


def _srgb_table(dtype) -> np.ndarray:
    levels = np.iinfo(dtype).max
    v = np.arange(levels + 1, dtype=np.float64) / levels
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def halve_srgb(texels: np.ndarray) -> np.ndarray:
    """sRGB albedo and ambient maps (offset 0, scale 1): the mean linear value, sRGB-encoded again."""
    levels = float(np.iinfo(texels.dtype).max)
    sums, counts = _sums(np.take(_srgb_table(texels.dtype), texels))
    display = linear_to_srgb(np.clip(sums / counts, 0.0, 1.0))
    return np.clip(np.floor(np.asarray(display, np.float64) * levels + 0.5), 0, levels).astype(texels.dtype)
