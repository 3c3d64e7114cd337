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

from functools import lru_cache

import numpy as np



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


def _pairs(texels: np.ndarray, wide) -> tuple[np.ndarray, int]:
    """Vertical sums of row pairs (or the single last row) in ``wide`` integers, and how many rows each sums."""
    if len(texels) == 1:
        return texels.astype(wide), 1
    return texels[0::2].astype(wide) + texels[1::2], 2


def halve_texels(texels: np.ndarray) -> np.ndarray:
    """Coefficient planes, depth and other linear maps: floor(mean texel + 1/2), exactly, in integers.

    With n of the finer texels summing to s, floor(s / n + 1/2) = (s + n / 2) // n for n = 1, 2, 4.
    """
    wide = np.uint16 if texels.dtype == np.uint8 else np.uint32
    vertical, count = _pairs(texels, wide)
    width = vertical.shape[1]
    out = np.empty((len(vertical), -(-width // 2)) + texels.shape[2:], texels.dtype)
    even = width - width % 2
    total = vertical[:, 0:even:2] + vertical[:, 1:even:2]
    out[:, :even // 2] = (total + count) // (2 * count)
    if width % 2:
        out[:, -1] = (vertical[:, -1] + count // 2) // count
    return out


def halve_normals(texels: np.ndarray) -> np.ndarray:
    """Normal maps (offset -1, scale 2): the renormalised mean unit normal; a zero mean becomes (0, 0, 1)."""
    levels = float(np.iinfo(texels.dtype).max)
    # float64 throughout: in float32 a mean lying within rounding of a half texel can land one texel off
    normals = texels * (2.0 / levels) - 1.0
    normals /= np.maximum(np.sqrt(np.einsum("...k,...k->...", normals, normals))[..., None], 1e-300)
    sums, _ = _sums(normals)
    length = np.sqrt(np.einsum("...k,...k->...", sums, sums))[..., None]
    mean = np.where(length > 0, sums / np.where(length > 0, length, 1.0), np.array([0.0, 0.0, 1.0]))
    return np.clip(np.floor((mean + 1.0) / 2.0 * levels + 0.5), 0, levels).astype(texels.dtype)


# Texels at or below this decode on the sRGB curve's linear segment (t / 255 <= 0.04045): a mean of such texels is
# a mean of display values, and its nearest texel (ties upwards) is exact integer arithmetic, where floating point
# would put the frequent exact ties (sum = 2 mod 4) on either side.
SRGB_LINEAR_TEXELS = {np.dtype(np.uint8): 10, np.dtype(np.uint16): 2650}


@lru_cache(maxsize=4)
def _srgb_tables(dtype) -> tuple[np.ndarray, np.ndarray]:
    """(linear value of each texel, the linear values half-way between neighbouring texels' display values), float64."""
    levels = np.iinfo(dtype).max

    def decode(v):
        return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    texels = np.arange(levels + 1, dtype=np.float64) / levels
    midpoints = (np.arange(1, levels + 1, dtype=np.float64) - 0.5) / levels
    return decode(texels), decode(midpoints)


def halve_srgb(texels: np.ndarray) -> np.ndarray:
    """sRGB albedo and ambient maps (offset 0, scale 1): the mean linear value, sRGB-encoded again.

    The nearest display texel of a linear mean is the number of half-way points at or below it, since
    the sRGB transfer is increasing: a table search instead of a power per value.  Pixels whose finer
    texels all lie on the linear segment take the integer mean texel (:func:`halve_texels`), exactly.
    """
    dtype = np.dtype(texels.dtype)
    values, midpoints = _srgb_tables(dtype)
    sums, counts = _sums(np.take(values, texels))
    out = np.searchsorted(midpoints, sums / counts, side="right").astype(texels.dtype)
    linear = _block_max(texels) <= SRGB_LINEAR_TEXELS[dtype]
    if linear.any():
        out[linear] = halve_texels(texels)[linear]
    return out


def _block_max(texels: np.ndarray) -> np.ndarray:
    """The largest of the finer texels under each coarser pixel (same layout as :func:`_sums`)."""
    rows, width = texels.shape[:2]
    peaks = np.zeros((-(-rows // 2), -(-width // 2)) + texels.shape[2:], texels.dtype)
    for dy in (0, 1):
        for dx in (0, 1):
            part = texels[dy::2, dx::2]
            np.maximum(peaks[:part.shape[0], :part.shape[1]], part, out=peaks[:part.shape[0], :part.shape[1]])
    return peaks
