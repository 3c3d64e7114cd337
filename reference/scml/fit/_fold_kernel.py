"""The least-squares folds of one block of photos, compiled (numba): the inner loop of the shared pass.

Why compiled: folding a block of ten 8-megapixel photos into a PTM fit and
the ambient map through BLAS took 1.1 s on the 2-core VM: OpenBLAS's
product with 6 rows and 10 inner terms ran at 2.5 GFLOP/s, and the
one-term ambient product another 0.3 s.  Here a short tile of every photo's
texels is converted once (it stays in the core's cache), multiplied by every
fold's weights four photos at a time, and the sums are added to each fold's
coefficients, which are read and written once per block: 0.5 s for the same
block, and 0.30 s once its loops index slices from 0 (0.58 s before, on
another VM of the same type; a one-term fold 0.09 against 0.36 s).

Why term-major coefficients (one row of all values per term): a tile's sums
are then added along contiguous rows, in vector instructions.  Added to
pixel-major coefficients (a pixel's terms side by side), each sum was a
scalar load and store: HSH2's nine terms and the ambient map's one took
0.53 s per block of ten 8-megapixel photos that way (0.31 s of it adding),
0.21 s term-major, against 0.37 s through BLAS, on the 2-core VM.
"""
from __future__ import annotations

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

# Values per tile: a multiple of 1, 2, 3 and 4 channels, small enough that the tile's floats of a block of
# photos and their sums stay in the core's L1 cache (ten photos and 16 terms: 40 KB).  Blocks of ten 8 MP photos
# folded into PTM and the ambient map in 0.16 s with 384 values, 0.17-0.25 s with 768, 0.21 s with 1536.
TILE_VALUES = 384


def fold_arrays(images: list, table: np.ndarray, channel_scale: np.ndarray, weights: np.ndarray, results: list,
                start: int = 0, stop: int | None = None) -> None:
    """results[g][m, v] += Σ_j weights[T_g + m, j] · x_j[v] for every fold g (T_g: its first row), in place,
    for the values v in [start, stop) (default all; ``start`` a multiple of :data:`TILE_VALUES`).

    ``images`` are b 1-D C-contiguous integer texel arrays of one length P
    and dtype (C channels interleaved); x_j[v] = images[j][v] as a float, or
    ``table[images[j][v]]`` when ``table`` (float32, one entry per texel
    value) is not empty, times ``channel_scale[j, v % C]`` (float32 b × C).
    ``weights`` are float32 T × b, every fold's terms one after another;
    ``results`` the folds' C-contiguous float32 M_g × P arrays (term-major:
    one row of P values per term).  The arrays are handed to the compiled
    loop by address (a list of arrays would be a numba container, whose
    methods compile anew in every process: 1.4 s), so they must stay alive
    and unchanged in shape until this returns, as they do.
    """
    values = images[0].shape[0]
    stop = values if stop is None else stop
    if start % TILE_VALUES or not 0 <= start <= stop <= values:
        raise ValueError(f"values [{start}, {stop}) are not a run of whole tiles of the images")
    if any(result.ndim != 2 or result.shape[1] != values or not result.flags.c_contiguous for result in results):
        raise ValueError(f"the results must be C-contiguous term-major arrays of {values} values a term")
    # A run's tiles start where the whole array's do, so each value's sums are the same bytes.
    addresses = np.array([image.ctypes.data + start * image.itemsize for image in images], np.int64)
    result_addresses = np.array([result.ctypes.data + start * result.itemsize for result in results], np.int64)
    first_terms = np.cumsum([0] + [result.shape[0] for result in results]).astype(np.int64)
    fold_block(addresses, stop - start, values, images[0][:0], table, np.ascontiguousarray(channel_scale, np.float32),
               np.ascontiguousarray(weights, np.float32), result_addresses, first_terms)


@intrinsic
def _pointer(typingctx, address, witness):
    """The int64 ``address`` as a pointer to elements of the array ``witness``'s dtype (for numba.carray)."""
    signature = types.CPointer(witness.dtype)(address, witness)

    def codegen(context, builder, signature, arguments):
        return builder.inttoptr(arguments[0], context.get_value_type(signature.return_type))
    return signature, codegen


@njit(cache=True, nogil=True, fastmath={"contract"})
def fold_block(addresses, values, row_length, texel, table, channel_scale, weights, result_addresses, first_terms):
    """The loop of :func:`fold_arrays`: ``addresses`` of the images' first texels (``values`` texels each, of the
    dtype of the empty array ``texel``), ``result_addresses`` of the folds' first sums (rows of ``row_length``
    values, term after term), ``first_terms`` (G + 1) their rows in ``weights``."""
    count = addresses.shape[0]
    channels = channel_scale.shape[1]
    terms = weights.shape[0]
    looked_up = table.shape[0] > 0
    scaled = False
    for j in range(count):
        for c in range(channels):
            if channel_scale[j, c] != 1.0:
                scaled = True
    floats = np.empty((count, TILE_VALUES), np.float32)
    sums = np.empty((terms, TILE_VALUES), np.float32)
    witness = np.empty(0, np.float32)
    for start in range(0, values, TILE_VALUES):
        width = min(TILE_VALUES, values - start)
        for j in range(count):
            image = carray(_pointer(addresses[j], texel), (values,))
            _convert(image, start, width, table, looked_up, floats[j])
            if scaled:
                _scale(floats[j], width, channel_scale[j])
        for t in range(terms):
            _weighted_sum(floats, weights[t], width, sums[t])
        for g in range(result_addresses.shape[0]):
            first = first_terms[g]
            for m in range(first_terms[g + 1] - first):
                # This run's values of row m of fold g.
                row = carray(_pointer(result_addresses[g] + m * row_length * 4, witness), (values,))
                _add_row(row, sums[first + m], start, width)


@njit(nogil=True, inline="always", fastmath={"contract"})
def _convert(image, start, width, table, looked_up, row):
    # Indexing a slice from 0, rather than the image at start + v, lets the compiler vectorise the loop (it must
    # otherwise allow for negative indices): 8 times faster on its own.
    texels = image[start:start + width]
    if looked_up:
        for v in range(width):
            row[v] = table[texels[v]]
    else:
        for v in range(width):
            row[v] = np.float32(texels[v])


@njit(nogil=True, inline="always", fastmath={"contract"})
def _scale(row, width, scale):
    channels = scale.shape[0]
    for v in range(0, width, channels):
        for c in range(channels):
            row[v + c] *= scale[c]


@njit(nogil=True, inline="always", fastmath={"contract"})
def _weighted_sum(floats, weight, width, total):
    """total[:width] = Σ_j weight[j] · floats[j, :width], four photos per sweep (fewer loads and stores per product)."""
    count = floats.shape[0]
    for v in range(width):
        total[v] = 0.0
    j = 0
    while j + 4 <= count:
        w0, w1, w2, w3 = weight[j], weight[j + 1], weight[j + 2], weight[j + 3]
        f0, f1, f2, f3 = floats[j], floats[j + 1], floats[j + 2], floats[j + 3]
        for v in range(width):
            total[v] += w0 * f0[v] + w1 * f1[v] + w2 * f2[v] + w3 * f3[v]
        j += 4
    while j < count:
        w0, f0 = weight[j], floats[j]
        for v in range(width):
            total[v] += w0 * f0[v]
        j += 1


@njit(nogil=True, inline="always", fastmath={"contract"})
def _add_row(row, total, start, width):
    """row[start + v] += total[v] for v < ``width``: one term's sums of a tile, added along its contiguous row."""
    target = row[start:start + width]  # a slice indexed from 0 (see _convert)
    for v in range(width):
        target[v] += total[v]


def load_compiled() -> None:
    """Run :func:`fold_block` once on a few texels, so that numba and the compiled loop are loaded now.

    Loading takes about 45 MiB of resident memory on the first compiled call
    of a process (numba's compiler state); a memory-bounded encode calls this
    before it measures what the process already holds.
    """
    fold_arrays([np.zeros(3, np.uint8)], np.empty(0, np.float32), np.ones((1, 3), np.float32),
                np.ones((1, 1), np.float32), [np.zeros((1, 3), np.float32)])
