"""Least-squares photometric stereo on a PCA model's own responses, compiled (numba): the inner loop of
:meth:`scml.models._PCAModel.normals`.

Why compiled: after the matrix product that relights a chunk of pixels at
every sample direction, numpy needed five passes over the chunk's
pixels × directions × 3 values (clamp, table index, look-up, channel mean,
projection); here each value is read once.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def project_responses(responses, means, linearise, table, operator, out):
    """out[p] = unit(Σ_n operator[:, n] · mean_c(lin(responses[p, n, c] + means[n, c]))) for float32 P × N × 3 ``responses``.

    ``means`` (float32 N × 3) is the responses' constant part, added here
    rather than in a pass of its own; ``lin`` clamps to [0, 1] and, when
    ``linearise``, applies the sRGB EOTF by the nearest entry of ``table``
    (float32, 2^14 + 1 entries over [0, 1]), in float32 exactly as
    :func:`scml.bases.srgb_to_linear_table` does; ``operator`` float32 3 × N
    (the pseudo-inverse of the directions); ``out`` float32 P × 3,
    overwritten with unit vectors, (0, 0, 1) where the projection's length is
    at most 1e-12 (float32 arithmetic in the order of
    :func:`scml.models._normalise_field`, which it replaces here).
    """
    pixels, directions, channels = responses.shape
    steps = np.float32(len(table) - 1)
    half = np.float32(0.5)
    tiny = np.float32(1e-12)
    for p in range(pixels):
        gx = np.float32(0.0)
        gy = np.float32(0.0)
        gz = np.float32(0.0)
        for n in range(directions):
            total = np.float32(0.0)
            for c in range(channels):
                value = min(max(responses[p, n, c] + means[n, c], np.float32(0.0)), np.float32(1.0))
                if linearise:
                    value = table[np.int32(value * steps + half)]
                total += value
            mean = total / np.float32(channels)
            gx += operator[0, n] * mean
            gy += operator[1, n] * mean
            gz += operator[2, n] * mean
        length = np.sqrt(gx * gx + gy * gy + gz * gz)
        if length > tiny:
            out[p, 0] = gx / length
            out[p, 1] = gy / length
            out[p, 2] = gz / length
        else:
            out[p, 0] = np.float32(0.0)
            out[p, 1] = np.float32(0.0)
            out[p, 2] = np.float32(1.0)
