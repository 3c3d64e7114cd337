"""Per-channel offset/scale quantisation of coefficient planes and maps (spec: "Coefficient planes and quantisation").

value = offset + scale · t / (2^b − 1); rounding to the nearest texel keeps
the error of each value within |scale| / (2 (2^b − 1)).
"""
from __future__ import annotations

import numpy as np


BAND_VALUES = 1 << 17  # values converted per step: the band's temporaries stay in the caches


def quantize(values: np.ndarray, bits: int, clip_fraction: float = 0.0) -> tuple[np.ndarray, list, list, float]:
    """Quantise H×W×K float ``values`` per channel to ``bits`` (8 or 16) bits.

    Returns (texels uint8/uint16 H×W×K, offsets [K], scales [K], clipped
    fraction).  With ``clip_fraction`` > 0 each channel's range is the
    [f/2, 1 − f/2] quantile range and values outside it are clipped.

    ``values`` of any strides (e.g. a few channels of a larger array) are
    converted value by value in float64 by a compiled loop (float32 H×W×K)
    or a band of rows at a time in a small float64 buffer (other shapes),
    with no full-size temporary: float32 arithmetic would be faster still,
    but moves a texel by one level wherever (v − offset) / scale · (2^b − 1)
    lies within float32 rounding of a half level (139 of 24 million texels
    of an 8-megapixel plane), and the texels are kept exactly as before.
    """
    if bits not in (8, 16):
        raise ValueError(f"bit depth must be 8 or 16, not {bits}")
    levels = (1 << bits) - 1
    channels = values.shape[-1]
    if clip_fraction > 0:
        flat = values.reshape(-1, channels).astype(np.float64)
        low = np.quantile(flat, clip_fraction / 2, axis=0)
        high = np.quantile(flat, 1 - clip_fraction / 2, axis=0)
    else:
        low, high = _channel_range(values)
    scale = np.where(high > low, high - low, 1.0)
    # offsets and scales are stored as JSON numbers: round them to float32 first so that
    # encoder and decoder use exactly the same values.
    low32, scale32 = low.astype(np.float32), scale.astype(np.float32)
    dtype = np.uint16 if bits == 16 else np.uint8
    texels = np.empty(values.shape, dtype)
    offset64, scale64 = low32.astype(np.float64), scale32.astype(np.float64)
    if values.dtype == np.float32 and values.ndim == 3:
        from ._quantize_kernel import quantize_texels
        clipped = quantize_texels(values, offset64, scale64, float(levels), texels)
    else:
        clipped = _quantize_bands(values, offset64, scale64, levels, texels, clip_fraction > 0)
    fraction = clipped / max(1, values.size) if clip_fraction > 0 else 0.0
    return texels, [short_float(v) for v in low32], [short_float(v) for v in scale32], fraction


# Below this many channels quantize_channels quantises whole image rows at a time (see band_texels).
ROW_CHANNELS = 16


def quantize_channels(values: np.ndarray, bits: int, workers: int | None = None) -> tuple[np.ndarray, list, list]:
    """:func:`quantize` of every channel of C-contiguous float32 H×W×K ``values`` in two passes over them.

    Returns (texels uint8/uint16 H×W×K, offsets [K], scales [K]): for any
    group of channels, ``texels[..., group]`` and the group's offsets and
    scales are exactly what :func:`quantize` gives for ``values[..., group]``.
    Quantising a model's planes one by one reads the whole coefficient
    array twice per plane (its range, then its texels); here bands of rows
    are reduced and then quantised on ``workers`` threads (default: every
    core), all channels at once.
    """
    if bits not in (8, 16):
        raise ValueError(f"bit depth must be 8 or 16, not {bits}")
    from concurrent.futures import ThreadPoolExecutor
    import os

    from ._quantize_kernel import quantize_rows
    height, width, channels = values.shape
    rows = max(1, BAND_VALUES * 8 // max(1, width * channels))
    tops = range(0, height, rows)

    def band_range(top: int) -> tuple[np.ndarray, np.ndarray]:
        # fmin / fmax skip NaNs, as the per-plane kernel's comparisons do; rows reduce first (long vectors).
        band = values[top:top + rows].reshape(-1, width * channels)
        low = np.fmin.reduce(np.fmin.reduce(band, axis=0).reshape(width, channels), axis=0)
        high = np.fmax.reduce(np.fmax.reduce(band, axis=0).reshape(width, channels), axis=0)
        return low, high

    texels = np.empty(values.shape, np.uint16 if bits == 16 else np.uint8)
    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        ranges = list(pool.map(band_range, tops))
        low = np.fmin.reduce([r[0] for r in ranges], axis=0).astype(np.float64)
        high = np.fmax.reduce([r[1] for r in ranges], axis=0).astype(np.float64)
        scale = np.where(high > low, high - low, 1.0)
        low32, scale32 = low.astype(np.float32), scale.astype(np.float32)
        offset64, scale64 = low32.astype(np.float64), scale32.astype(np.float64)
        levels = float((1 << bits) - 1)

        # A compiled loop over a pixel's few channels stays scalar: an image row's values at once, the offsets
        # and scales repeated for each pixel of the row, go through vector instructions (the same operations per
        # value, the same texels).  One 8-megapixel plane of 3 channels took 0.165 s pixel by pixel, 0.033 s this way.
        span = width if channels < ROW_CHANNELS else 1
        offset_row, scale_row = np.tile(offset64, span), np.tile(scale64, span)

        def band_texels(top: int) -> None:
            quantize_rows(values[top:top + rows].reshape(-1, span * channels), offset_row, scale_row, levels,
                          texels[top:top + rows].reshape(-1, span * channels))
        list(pool.map(band_texels, tops))
    return texels, [short_float(v) for v in low32], [short_float(v) for v in scale32]


def _quantize_bands(values: np.ndarray, offset64: np.ndarray, scale64: np.ndarray, levels: int, texels: np.ndarray,
                    count: bool) -> int:
    """The quantisation of :func:`quantize` in numpy, a band of rows at a time (any shape and float dtype);
    returns the number of values clipped (0 unless ``count``)."""
    clipped = 0
    bands = values if values.ndim >= 2 else values.reshape(1, -1)
    out_bands = texels if values.ndim >= 2 else texels.reshape(1, -1)
    rows = max(1, BAND_VALUES // max(1, int(np.prod(bands.shape[1:]))))
    work = np.empty((min(rows, len(bands)),) + bands.shape[1:], np.float64)
    for top in range(0, len(bands), rows):
        band = bands[top:top + rows]
        out = work[:len(band)]
        np.subtract(band, offset64, out=out)
        np.divide(out, scale64, out=out)
        if count:
            clipped += int(np.count_nonzero((out < 0) | (out > 1)))
        np.clip(out, 0, 1, out=out)
        np.multiply(out, levels, out=out)
        np.rint(out, out=out)
        out_bands[top:top + rows] = out
    return clipped


def _channel_range(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel (min, max) as float64, reducing the leading axis first: whole rows at once are an
    element-wise minimum of long vectors, six times faster than numpy's reduction over all pixel axes."""
    if values.dtype == np.float32 and values.ndim == 3 and values.size:
        from ._quantize_kernel import channel_range
        return channel_range(values)
    low, high = values, values
    while low.ndim > 1:
        low, high = np.min(low, axis=0), np.max(high, axis=0)
    return low.astype(np.float64), high.astype(np.float64)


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
