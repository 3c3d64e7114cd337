"""Integer texels to floats by table look-up, compiled (numba): the conversion step of the shared pass.

Why compiled: ``np.take`` with uint8 indices first widens every index to a
machine integer, about 4.5 ns per value; gathering a tile of every image of
a block pixel-major (``np.stack``) is another pass.  One loop does both at
about a tenth of the cost.
"""
from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True)
def gather_converted(texels, table, out, image):
    """out[p, image, c] = table[texels[p, c]] for every pixel p and channel c of ``texels`` (P × C integers);
    ``out`` is float32 P × b × C, ``table`` float32 (one entry per texel value)."""
    pixels, channels = texels.shape
    for p in range(pixels):
        for c in range(channels):
            out[p, image, c] = table[texels[p, c]]


@njit(cache=True, nogil=True)
def convert(texels, table, out):
    """out[v] = table[texels[v]] for the 1-D integer ``texels``; ``out`` float32 of the same length."""
    for v in range(texels.shape[0]):
        out[v] = table[texels[v]]


@njit(cache=True, nogil=True)
def convert_rows(texels, table, out):
    """out[r, v] = table[texels[r, v]] for the 2-D integer ``texels`` (any strides); ``out`` float32 of its shape."""
    for r in range(texels.shape[0]):
        for v in range(texels.shape[1]):
            out[r, v] = table[texels[r, v]]
