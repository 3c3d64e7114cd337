"""One-pass least squares shared by every fitter whose design matrix is the same for all pixels."""
from __future__ import annotations

import warnings

import numpy as np
from scipy.linalg.blas import sgemm
from threadpoolctl import threadpool_limits

from ..acquisition import linear_lookup_table
from ..bases import srgb_to_linear
from ..errors import FitError, ScmlWarning
from ..memory import populated_zeros

CONDITION_WARNING = 1e3
DEFAULT_BLOCK_BYTES = 512 * 1024 * 1024


def solve_operator(design: np.ndarray, what: str, ridge: float | None = None) -> tuple[np.ndarray, float]:
    """Return (M×N operator mapping N samples to M coefficients, condition number of ``design``).

    More terms than lights is refused.  Above a condition number of 1e3 the
    fit is regularised (Tikhonov, λ = 1e-3 · largest eigenvalue of DᵀD unless
    ``ridge`` is given) and a :class:`ScmlWarning` says so.
    """
    lights, terms = design.shape
    if terms > lights:
        raise FitError(f"{what} needs at least {terms} lights, the acquisition has {lights}")
    singular = np.linalg.svd(design, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    gram = design.T @ design
    if ridge is None and condition > CONDITION_WARNING:
        ridge = 1e-3 * float(singular[0] ** 2)
        warnings.warn(f"{what}: the light layout is ill-conditioned (condition number {condition:.3g}); "
                      f"fitting with Tikhonov regularisation λ={ridge:.3g}", ScmlWarning, stacklevel=3)
    if ridge:
        gram = gram + ridge * np.eye(terms)
    return np.linalg.solve(gram, design.T), condition


def block_images(block_bytes: int, image_bytes: int, lights: int) -> int:
    """Images per folded block: the decoder holds a block being folded and decodes the next one meanwhile,
    2 · block + 1 images in all, within ``block_bytes`` (at least one image per block)."""
    return max(1, min(lights, (block_bytes // max(image_bytes, 1) - 1) // 2))


def accumulate(acquisition, operator: np.ndarray, linear: bool = False, progress=None,
               block_bytes: int = DEFAULT_BLOCK_BYTES) -> np.ndarray:
    """See :func:`_accumulate`; BLAS runs single-threaded meanwhile.

    The decoder thread already keeps one core busy, and a multi-threaded BLAS
    on the other core only contends with it: on 2 cores the first fold (which
    also faults in the coefficient memory) took 1.46 s with two BLAS threads
    and 0.30 s with one.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _accumulate(acquisition, operator, linear, progress, block_bytes)


def _accumulate(acquisition, operator: np.ndarray, linear: bool, progress, block_bytes: int) -> np.ndarray:
    """Σ_i operator[:, i] ⊗ image_i in one pass over the images: float32 H×W×C×M coefficients.

    Each image is decoded once and its texels are kept, as integers, in a
    block; the block and the next one, decoded meanwhile, take at most
    ``block_bytes`` (and at least three images, see :func:`block_images`).  A full block is folded into the
    coefficients tile by tile: a tile of texels is turned into floats (cast,
    or for ``linear`` on sRGB inputs looked up in the sRGB table) and added
    by one in-place BLAS product, so the coefficients are read and written
    once per block rather than once per image.  Texel normalisation and
    per-light intensities are folded into the operator.  Memory holds the M
    coefficient planes plus one block, whatever the number of lights.
    """
    result = block = None
    filled, columns = 0, []
    convert_linear = linear and acquisition.signal == "srgb"
    shape = None
    # The decoder works ahead while a block is folded in; the block's images stay in the decoder's memory.
    image_bytes = acquisition.image_bytes()
    hold = block_images(block_bytes, image_bytes, operator.shape[1])
    images = acquisition.iter_pixels(prefetch=hold, hold=hold)
    for index, pixels in enumerate(images):
        if block is None:
            shape = pixels.shape
            values = int(np.prod(shape))
            result = populated_zeros((values, operator.shape[0]), np.float32)
            capacity = hold
            block, dtype = [], pixels.dtype
            channel_scale = np.ones((capacity, shape[-1]), np.float32)
        if pixels.dtype != dtype or pixels.shape != shape:
            raise FitError("all images of an acquisition must have the same size and bit depth")
        block.append(pixels.reshape(-1))  # the decoded array itself: no copy
        factor = 1.0 if pixels.dtype == np.float32 or convert_linear else 1.0 / np.iinfo(pixels.dtype).max
        channel_scale[filled] = 1.0
        if acquisition.intensities is not None:
            intensity = np.atleast_1d(np.asarray(acquisition.intensities[index], np.float32))
            if intensity.size == shape[-1]:
                channel_scale[filled] = 1.0 / intensity
            else:
                factor /= float(intensity.mean())
        columns.append(operator[:, index] * factor)
        filled += 1
        if filled == capacity:
            _fold(result, block, columns, channel_scale[:filled], convert_linear)
            filled, columns, block = 0, [], []
        if progress is not None:
            progress.update(1)
    if result is None:
        raise FitError("the acquisition has no images")
    if filled:
        _fold(result, block, columns, channel_scale[:filled], convert_linear)
    return result.reshape(shape + (operator.shape[0],))


TILE_VALUES = 64 * 1024



def _fold(result: np.ndarray, block: list, columns: list, channel_scale: np.ndarray, linear: bool) -> None:
    """result (P×M, C order) += float(block)ᵀ (P×b) @ weights (b×M), in place, one tile of P at a time."""
    weights = np.asfortranarray(np.stack(columns, axis=1).astype(np.float32))  # M×b
    channels = channel_scale.shape[1]
    scaled = not np.all(channel_scale == 1.0)
    dtype = block[0].dtype
    table = linear_lookup_table(dtype) if linear and dtype != np.float32 else None
    tile = TILE_VALUES - TILE_VALUES % channels
    floats = np.empty((len(block), tile), np.float32)
    for start in range(0, len(block[0]), tile):
        width = min(tile, len(block[0]) - start)
        out = floats[:, :width]
        for row, image in zip(out, block):
            part = image[start:start + width]
            if table is not None:
                np.take(table, part, out=row)
            elif linear:
                row[:] = srgb_to_linear(part)
            else:
                np.copyto(row, part, casting="unsafe")
        if scaled:
            out.reshape(len(block), -1, channels)[:] *= channel_scale[:, None, :]
        sgemm(1.0, weights, out.T, beta=1.0, c=result[start:start + width].T, trans_b=1, overwrite_c=1)


def accumulate_mixed(acquisition, weights: np.ndarray, linear: bool = False, progress=None,
                     block_bytes: int = DEFAULT_BLOCK_BYTES) -> np.ndarray:
    """Σ_i image_i (P×C) @ weights[i] (C×K) in one pass over the images: float32 P×K.

    Unlike :func:`accumulate` the channels mix (PCA coefficients of a pixel's
    RGB responses).  Images are gathered in blocks of up to ``block_bytes``
    of decoded texels; each block is folded tile by tile with one BLAS
    product of (tile × b·C) by (b·C × K).  Texel normalisation is applied
    here; per-light factors belong in ``weights``.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        image_bytes = acquisition.image_bytes()
        lights = weights.shape[0]
        hold = block_images(block_bytes, image_bytes, lights)
        result, block, first = None, [], 0
        for index, pixels in enumerate(acquisition.iter_pixels(prefetch=hold, hold=hold)):
            flat = pixels.reshape(-1, pixels.shape[-1])
            if result is None:
                result = populated_zeros((len(flat), weights.shape[2]), np.float32)
                shape = pixels.shape
            elif pixels.shape != shape:
                raise FitError("all images of an acquisition must have the same size and bit depth")
            block.append(flat)
            if len(block) == hold or index == lights - 1:
                _fold_mixed(result, block, weights[first:first + len(block)], linear)
                first += len(block)
                block = []
            if progress is not None:
                progress.update(1)
        if result is None:
            raise FitError("the acquisition has no images")
        return result


MIXED_TILE_PIXELS = 1 << 14


def _fold_mixed(result: np.ndarray, block: list, weights: np.ndarray, linear: bool) -> None:
    """result (P×K) += [float(image_j) for j in block] (P×b·C) @ weights (b·C×K), in place, a tile at a time."""
    b, channels, k = weights.shape
    dtype = block[0].dtype
    factor = 1.0 if dtype == np.float32 or linear else 1.0 / np.iinfo(dtype).max
    stacked = np.asfortranarray((weights * np.float32(factor)).reshape(b * channels, k))
    table = linear_lookup_table(dtype) if linear and dtype != np.float32 else None
    floats = np.empty((MIXED_TILE_PIXELS, b, channels), np.float32)
    texels = np.empty((MIXED_TILE_PIXELS, b, channels), dtype)
    for start in range(0, len(block[0]), MIXED_TILE_PIXELS):
        width = min(MIXED_TILE_PIXELS, len(block[0]) - start)
        out = floats[:width]
        # Gather the tile of every image pixel-major in one call, then convert it in one call.
        np.stack([image[start:start + width] for image in block], axis=1, out=texels[:width])
        if table is not None:
            np.take(table, texels[:width], out=out)
        elif linear:
            out[:] = srgb_to_linear(texels[:width])
        else:
            np.copyto(out, texels[:width], casting="unsafe")
        # result rows (C order) are the columns of a Fortran K×tile matrix: Cᵀ += Wᵀ Xᵀ updates them in place.
        sgemm(1.0, stacked, out.reshape(width, b * channels).T, beta=1.0, c=result[start:start + width].T,
              trans_a=1, overwrite_c=1)
