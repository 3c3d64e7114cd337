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
