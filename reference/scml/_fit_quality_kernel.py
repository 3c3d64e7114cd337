"""Squared errors of relit values against photo texels, compiled (numba): the inner loop of the fit PSNR.

Why compiled: for every scored light the relit values are clamped, maybe
sRGB-encoded, compared with the photo's texels scaled to [0, 1] and squared.
With numpy each of those steps is a pass over a band's values with a
temporary array; here they are one loop whose values stay in registers.
"""
from __future__ import annotations

import numpy as np
from numba import njit

FAST = dict(cache=True, nogil=True)
OETF_STEPS = 1 << 16


def oetf_table() -> np.ndarray:
    """float64 sRGB OETF (IEC 61966-2-1) at OETF_STEPS + 2 evenly spaced values of [0, 1] (one spare entry).

    Interpolated linearly it is within 1e-7 of the formula everywhere (the
    curve is linear below 0.0031308 and its curvature above is small on
    steps of 1/65536), far below what moves a PSNR in its second decimal;
    the power function itself cost 20 ns per value.
    """
    values = np.minimum(np.arange(OETF_STEPS + 2, dtype=np.float64) / OETF_STEPS, 1.0)
    return np.where(values <= 0.0031308, 12.92 * values, 1.055 * values ** (1 / 2.4) - 0.055)


@njit(**FAST)
def _display(value: float, encode: bool, table) -> float:
    """A model output clamped to [0, 1], sRGB-encoded by the interpolated ``table`` when ``encode``."""
    value = min(max(value, 0.0), 1.0)
    if encode:
        position = value * OETF_STEPS
        index = int(position)
        value = table[index] + (position - index) * (table[index + 1] - table[index])
    return value


@njit(**FAST)
def add_squared_errors(relit, texels, slots, scale, encode, table, errors):
    """errors[j] += Σ over the band's pixels and channels of (display(relit) − texel · scale)² for scored light j.

    ``relit``: float32 P × J × C of any strides, pixel p's unclamped model
    output for scored light j and channel c; ``texels``: integer L × P × C,
    the band of every spooled photo; ``slots`` (J,): the spool slot of scored
    light j; ``scale`` float32 J × C: texel to [0, 1] factor (1 / maximum
    texel, divided by the light's intensity); ``encode``: sRGB-encode the
    output first (a linear model against sRGB photos) with ``table`` of
    :func:`oetf_table`; ``errors`` float64
    (J,), accumulated in place.
    """
    pixels, lights, channels = relit.shape
    for j in range(lights):
        slot = slots[j]
        total = 0.0
        for p in range(pixels):
            for c in range(channels):
                difference = _display(relit[p, j, c], encode, table) - texels[slot, p, c] * scale[j, c]
                total += difference * difference
        errors[j] += total
