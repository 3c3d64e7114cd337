"""Per-channel offset/scale quantisation of coefficient planes and maps (spec: "Coefficient planes and quantisation").

value = offset + scale · t / (2^b − 1); rounding to the nearest texel keeps
the error of each value within |scale| / (2 (2^b − 1)).
"""
from __future__ import annotations

import numpy as np


def quantize(values: np.ndarray, bits: int, clip_fraction: float = 0.0) -> tuple[np.ndarray, list, list, float]:
    """Quantise H×W×K float ``values`` per channel to ``bits`` (8 or 16) bits.

    Returns (texels uint8/uint16 H×W×K, offsets [K], scales [K], clipped
    fraction).  With ``clip_fraction`` > 0 each channel's range is the
    [f/2, 1 − f/2] quantile range and values outside it are clipped.
    """
    if bits not in (8, 16):
        raise ValueError(f"bit depth must be 8 or 16, not {bits}")
    levels = (1 << bits) - 1
    flat = values.reshape(-1, values.shape[-1]).astype(np.float64)
    if clip_fraction > 0:
        low = np.quantile(flat, clip_fraction / 2, axis=0)
        high = np.quantile(flat, 1 - clip_fraction / 2, axis=0)
    else:
        low, high = flat.min(axis=0), flat.max(axis=0)
    scale = np.where(high > low, high - low, 1.0)
    # offsets and scales are stored as JSON numbers: round them to float32 first so that
    # encoder and decoder use exactly the same values.
    low32, scale32 = low.astype(np.float32).astype(np.float64), scale.astype(np.float32).astype(np.float64)
    normalised = (values - low32) / scale32
    clipped = float(np.mean((normalised < 0) | (normalised > 1))) if clip_fraction > 0 else 0.0
    texels = np.rint(np.clip(normalised, 0, 1) * levels)
    dtype = np.uint16 if bits == 16 else np.uint8
    return texels.astype(dtype), [short_float(v) for v in low32], [short_float(v) for v in scale32], clipped


def short_float(value) -> float:
    """The shortest decimal that reads back as the same float32 (JSON stays compact and exact in float32)."""
    return float(str(np.float32(value)))


def dequantize(texels: np.ndarray, offset, scale, bits: int) -> np.ndarray:
    """float32 values of integer ``texels`` (H×W×K) by the spec's formula."""
    levels = float((1 << bits) - 1)
    return (np.asarray(offset, np.float32) + np.asarray(scale, np.float32) * (texels.astype(np.float32) / levels))


def quantisation_bound(scales, bits: int) -> np.ndarray:
    """Largest error of each dequantised value: |scale| / (2 (2^b − 1))."""
    return np.abs(np.asarray(scales, np.float64)) / (2 * ((1 << bits) - 1))
