"""Normals of per-channel polynomial models (PTM, HSH), compiled (numba): their per-pixel loops.

Why compiled: in numpy the PTM's closed-form maximum and rim search took
some twenty passes over each chunk's pixels (float64 temporaries, masks, the
rim pixels gathered and scattered), 2.9 CPU s for 8 megapixels against 0.7
here; the HSH three-light normals' channel mean, two small matrix products
and normalisation 2.0 CPU s against 0.9.  Each pixel is read once.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def ptm_normals_rows(coefficients, rim_angles, rim_basis, out):
    """out[p] = the unit normal of pixel p's PTM (SCML-PTM-5) for float32 P × C × 6 (or more) ``coefficients``.

    The luminance polynomial is the mean of the C channels' (float32 sums in
    channel order, as :func:`scml.models.channel_mean`), taken in float64.
    ``rim_angles`` (float64 R) and ``rim_basis`` (float64 5 × R) are the rim
    search's coarse angles and their basis values; ``out`` is float32 P × 3.
    """
    pixels, channels = coefficients.shape[0], coefficients.shape[1]
    coarse = rim_angles.shape[0]
    a = np.empty(6)
    for p in range(pixels):
        for k in range(6):
            total = coefficients[p, 0, k]
            for c in range(1, channels):
                total += coefficients[p, c, k]
            if channels > 1:
                total /= np.float32(channels)
            a[k] = total
        a0, a1, a2, a3, a4 = a[0], a[1], a[2], a[3], a[4]
        det = 4 * a0 * a1 - a2 * a2
        safe = det if abs(det) > 1e-12 else 1.0
        lu0 = (a2 * a4 - 2 * a1 * a3) / safe
        lv0 = (a2 * a3 - 2 * a0 * a4) / safe
        if det > 1e-12 and a0 < 0 and lu0 * lu0 + lv0 * lv0 < 1:
            x, y = lu0, lv0
        else:
            best, theta = -np.inf, rim_angles[0]
            for i in range(coarse):
                value = (a0 * rim_basis[0, i] + a1 * rim_basis[1, i] + a2 * rim_basis[2, i]
                         + a3 * rim_basis[3, i] + a4 * rim_basis[4, i])
                if value > best:
                    best, theta = value, rim_angles[i]
            for _ in range(4):
                c1, s1 = math.cos(theta), math.sin(theta)
                c2, s2 = 2 * c1 * c1 - 1, 2 * s1 * c1
                first = (a1 - a0) * s2 + a2 * c2 - a3 * s1 + a4 * c1
                second = 2 * (a1 - a0) * c2 - 2 * a2 * s2 - a3 * c1 - a4 * s1
                step = first / second if second < -1e-12 else 0.0
                theta = theta - min(max(step, -0.2), 0.2)
            x, y = math.cos(theta), math.sin(theta)
        out[p, 0] = x
        out[p, 1] = y
        out[p, 2] = math.sqrt(min(max(1 - x ** 2 - y ** 2, 0.0), 1.0))


@njit(cache=True, nogil=True)
def hsh_normals_rows(coefficients, basis, inverse, out):
    """out[p] = unit((mean_c coefficients[p, c, :]) · ``basis`` · ``inverse``) for float32 P × C × n ``coefficients``.

    ``basis`` float32 n × 3 (the HSH basis at the three lights of SCML-HSH-4),
    ``inverse`` float32 3 × 3 (the lights' inverse, transposed); float32
    arithmetic throughout, sums in term order.  Where the vector's length is
    at most 1e-12 the normal is (0, 0, 1).  ``out`` is float32 P × 3.
    """
    pixels, channels, terms = coefficients.shape
    luminance = np.empty(terms, np.float32)
    for p in range(pixels):
        for k in range(terms):
            total = coefficients[p, 0, k]
            for c in range(1, channels):
                total += coefficients[p, c, k]
            luminance[k] = total / np.float32(channels)
        s0, s1, s2 = np.float32(0.0), np.float32(0.0), np.float32(0.0)
        for k in range(terms):
            s0 += luminance[k] * basis[k, 0]
            s1 += luminance[k] * basis[k, 1]
            s2 += luminance[k] * basis[k, 2]
        x = s0 * inverse[0, 0] + s1 * inverse[1, 0] + s2 * inverse[2, 0]
        y = s0 * inverse[0, 1] + s1 * inverse[1, 1] + s2 * inverse[2, 1]
        z = s0 * inverse[0, 2] + s1 * inverse[1, 2] + s2 * inverse[2, 2]
        length = np.sqrt(x * x + y * y + z * z)
        if length > np.float32(1e-12):
            out[p, 0], out[p, 1], out[p, 2] = x / length, y / length, z / length
        else:
            out[p, 0], out[p, 1], out[p, 2] = 0.0, 0.0, 1.0


@njit(cache=True, nogil=True)
def hsh_normals_planes(planes, start, stop, basis, inverse, out):
    """:func:`hsh_normals_rows` of the pixels [start, stop) of term-major coefficients, the same floats.

    ``planes`` float32 n × (P·3), C-contiguous: row k holds term k of every
    pixel's R, G and B side by side (the shared pass's layout, see
    :func:`scml.gltf.encode.term_planes`); ``out`` float32 (stop − start) × 3.
    The sums run term by term along the pixels, each pixel's in the same
    order as :func:`hsh_normals_rows`, so the compiler spreads pixels over
    vector lanes (0.17 against 0.31 s on one core for an 8-megapixel HSH2 model).
    """
    terms = planes.shape[0]
    count = stop - start
    three = np.float32(3.0)
    s0, s1, s2 = np.zeros(count, np.float32), np.zeros(count, np.float32), np.zeros(count, np.float32)
    for k in range(terms):
        values = planes[k, 3 * start:3 * stop]  # a slice indexed from 0: the loop vectorises
        b0, b1, b2 = basis[k, 0], basis[k, 1], basis[k, 2]
        for p in range(count):
            total = values[3 * p]
            total += values[3 * p + 1]
            total += values[3 * p + 2]
            luminance = total / three
            s0[p] += luminance * b0
            s1[p] += luminance * b1
            s2[p] += luminance * b2
    i00, i10, i20 = inverse[0, 0], inverse[1, 0], inverse[2, 0]
    i01, i11, i21 = inverse[0, 1], inverse[1, 1], inverse[2, 1]
    i02, i12, i22 = inverse[0, 2], inverse[1, 2], inverse[2, 2]
    for p in range(count):
        x = s0[p] * i00 + s1[p] * i10 + s2[p] * i20
        y = s0[p] * i01 + s1[p] * i11 + s2[p] * i21
        z = s0[p] * i02 + s1[p] * i12 + s2[p] * i22
        length = np.sqrt(x * x + y * y + z * z)
        if length > np.float32(1e-12):
            out[p, 0], out[p, 1], out[p, 2] = x / length, y / length, z / length
        else:
            out[p, 0], out[p, 1], out[p, 2] = 0.0, 0.0, 1.0
