"""The texel loop of :func:`scml.gltf.quantize.quantize`, compiled (numba).

Why compiled: numpy needs six passes with a float64 buffer per band (subtract,
divide, clip, multiply, round, cast); one compiled loop does the same float64
operations, in the same order, per value, so the texels are bit-identical,
about eight times faster, and the GIL is released for the other planes.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def quantize_texels(values, offset, scale, levels, texels):
    """texels[y, x, k] = rint(clip((values[y, x, k] − offset[k]) / scale[k], 0, 1) · levels); returns how many
    values fell outside [offset, offset + scale] before clipping.

    ``values`` float32 H×W×K of any strides; ``offset``, ``scale`` float64 (K,);
    ``levels`` 2^b − 1; ``texels`` uint8/uint16 H×W×K, written in place.
    """
    height, width, channels = values.shape
    clipped = 0
    for y in range(height):
        for x in range(width):
            for k in range(channels):
                normalised = (np.float64(values[y, x, k]) - offset[k]) / scale[k]
                if normalised < 0.0:
                    clipped += 1
                    normalised = 0.0
                elif normalised > 1.0:
                    clipped += 1
                    normalised = 1.0
                texels[y, x, k] = np.rint(normalised * levels)
    return clipped


@njit(cache=True, nogil=True)
def channel_range(values):
    """(minimum, maximum) float64 (K,) of float32 H×W×K ``values`` of any strides, in one pass."""
    height, width, channels = values.shape
    low = np.full(channels, np.inf)
    high = np.full(channels, -np.inf)
    for y in range(height):
        for x in range(width):
            for k in range(channels):
                value = np.float64(values[y, x, k])
                if value < low[k]:
                    low[k] = value
                if value > high[k]:
                    high[k] = value
    return low, high


ROUNDER = 4503599627370496.0  # 2**52: (x + 2**52) − 2**52 rounds 0 ≤ x < 2**52 half to even, as np.rint


@njit(cache=True, nogil=True, error_model="numpy")
def quantize_rows(values, offset, scale, levels, texels):
    """The texels of :func:`quantize_texels` for every channel of C-contiguous float32 P×K ``values`` at once.

    The same float64 operations per value, in two loops per pixel (the
    normalisation, then clipping and rounding) that compile to vector
    instructions, without counting the clipped values; no fast-math, so
    the division stays a division and the texels are bit-identical.
    ``texels`` uint8/uint16 P×K, written in place.
    """
    pixels, channels = values.shape
    normalised = np.empty(channels)
    for p in range(pixels):
        for k in range(channels):
            normalised[k] = (np.float64(values[p, k]) - offset[k]) / scale[k]
        for k in range(channels):
            clipped = min(max(normalised[k], 0.0), 1.0)
            texels[p, k] = np.int32((clipped * levels + ROUNDER) - ROUNDER)
