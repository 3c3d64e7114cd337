"""Least-squares photometric stereo on a PCA model's own responses, compiled (numba): the inner loop of
:meth:`scml.models._PCAModel.normals`.

Why compiled: after the matrix product that relights a chunk of pixels at
every sample direction, numpy needed five passes over the chunk's
pixels × directions × 3 values (clamp, table index, look-up, channel mean,
projection); here each value is read once.  The responses come direction by
direction (one row of the chunk's pixels per direction and channel), so the
loops run along pixels and the compiler vectorises them: 6.2 against 9.5 CPU
s for the normals of an 8-megapixel PCA-RBF model whose responses came pixel
by pixel.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def project_responses(responses, means, linearise, table, operator, out):
    """out[p] = unit(Σ_n operator[:, n] · mean_c(lin(responses[n·C + c, p] + means[n, c]))) for float32
    (N·C) × P ``responses``.

    ``means`` (float32 N × C) is the responses' constant part, added here
    rather than in a pass of its own; ``lin`` clamps to [0, 1] and, when
    ``linearise``, applies the sRGB EOTF by the nearest entry of ``table``
    (float32, 2^14 + 1 entries over [0, 1]), in float32 exactly as
    :func:`scml.bases.srgb_to_linear_table` does; ``operator`` float32 3 × N
    (the pseudo-inverse of the directions); ``out`` float32 P × 3,
    overwritten with unit vectors, (0, 0, 1) where the projection's length is
    at most 1e-12 (float32 arithmetic in the order of
    :func:`scml.models._normalise_field`, which it replaces here).  Each
    pixel's sums run over the directions and channels in order.
    """
    values, pixels = responses.shape
    channels = means.shape[1]
    directions = values // channels
    steps = np.float32(len(table) - 1)
    half, zero, one = np.float32(0.5), np.float32(0.0), np.float32(1.0)
    tiny = np.float32(1e-12)
    gx, gy, gz = np.zeros(pixels, np.float32), np.zeros(pixels, np.float32), np.zeros(pixels, np.float32)
    total = np.empty(pixels, np.float32)
    for n in range(directions):
        total[:] = zero
        for c in range(channels):
            row, mean = responses[n * channels + c], means[n, c]
            if linearise:
                for p in range(pixels):
                    total[p] += table[np.int32(min(max(row[p] + mean, zero), one) * steps + half)]
            else:
                for p in range(pixels):
                    total[p] += min(max(row[p] + mean, zero), one)
        o0, o1, o2 = operator[0, n], operator[1, n], operator[2, n]
        for p in range(pixels):
            value = total[p] / np.float32(channels)
            gx[p] += o0 * value
            gy[p] += o1 * value
            gz[p] += o2 * value
    for p in range(pixels):
        length = np.sqrt(gx[p] * gx[p] + gy[p] * gy[p] + gz[p] * gz[p])
        if length > tiny:
            out[p, 0] = gx[p] / length
            out[p, 1] = gy[p] / length
            out[p, 2] = gz[p] / length
        else:
            out[p, 0] = zero
            out[p, 1] = zero
            out[p, 2] = one
