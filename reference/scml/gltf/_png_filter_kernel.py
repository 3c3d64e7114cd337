"""PNG's Paeth row filter (filter type 4), compiled (numba): the filter the encoder's coefficient planes use.

Why compiled: the Paeth predictor picks, per byte, the one of three neighbours
nearest to their linear estimate; numpy needs a dozen full-size temporaries
for that, a compiled loop none (about 1 ns per byte), and it releases the
GIL so that the planes filter on every core as they deflate.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _predict(left, up, corner):
    """Paeth's choice, in selects rather than branches: the compiler then vectorises the row."""
    to_left, to_up, to_corner = abs(up - corner), abs(left - corner), abs(left + up - 2 * corner)
    pick_left = np.int32((to_left <= to_up) & (to_left <= to_corner))
    pick_up = np.int32(to_up <= to_corner)
    return pick_left * left + (1 - pick_left) * (pick_up * up + (1 - pick_up) * corner)


@njit(cache=True, nogil=True)
def paeth_filter(rows, step, out):
    """out[y, 0] = 4 and out[y, 1 + i] = rows[y, i] − Paeth(left, up, upper left) (mod 256), as PNG defines it.

    ``rows`` uint8 H×L scanlines of raw bytes; ``step`` the bytes per pixel
    (the distance to the left neighbour, 1-8); ``out`` uint8 H×(L+1).
    Neighbours outside the image count as 0.
    """
    height, length = rows.shape
    lead = min(step, length)
    for y in range(height):
        out[y, 0] = 4
        if y == 0:  # no row above: the predictor is the left neighbour (Sub)
            for i in range(lead):
                out[0, 1 + i] = rows[0, i]
            for i in range(lead, length):
                out[0, 1 + i] = np.uint8((np.int32(rows[0, i]) - np.int32(rows[0, i - step])) & 0xFF)
            continue
        current, above, target = rows[y], rows[y - 1], out[y]
        for i in range(lead):  # no left neighbour: the predictor is the byte above (Up)
            target[1 + i] = np.uint8((np.int32(current[i]) - np.int32(above[i])) & 0xFF)
        # Slices indexed from 0 rather than rows indexed at i - step: the compiler must otherwise allow for
        # negative indices, and left the loop scalar.
        byte, left, up, corner = current[lead:], current[:length - lead], above[lead:], above[:length - lead]
        filtered = target[1 + lead:]
        for i in range(length - lead):
            predictor = _predict(np.int32(left[i]), np.int32(up[i]), np.int32(corner[i]))
            filtered[i] = np.uint8((np.int32(byte[i]) - predictor) & 0xFF)
