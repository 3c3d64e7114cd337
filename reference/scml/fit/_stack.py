"""A disk-backed image stack for the fitters that need every light of a pixel at once.

The stack keeps the images' integer texels (uint8 or uint16) in a memory-mapped
temporary file, N × H × W × C, so resident memory is bounded by the row band
being processed, never by lights × pixels; bands are converted to floats by
table look-up when they are read.
"""
from __future__ import annotations

import tempfile
from contextlib import contextmanager

import numpy as np

from ..acquisition import Acquisition, to_float
from ..progress import progress_bar

DEFAULT_BUDGET_BYTES = 512 * 1024 * 1024


class DiskStack:
    """Read access to a memory-mapped N×H×W×C texel stack."""

    def __init__(self, texels: np.memmap, signal: str, intensities: np.ndarray | None):
        self.texels = texels
        self.signal = signal
        self.intensities = intensities
        self.shape = texels.shape

    def band(self, top: int, rows: int, linear: bool = False) -> np.ndarray:
        """Float32 values N×r×W×C of rows [top, top + rows), linearised when asked."""
        values = to_float(np.asarray(self.texels[:, top:top + rows]), linear=linear and self.signal == "srgb")
        if self.intensities is not None:
            values = values / self.intensities[:, None, None, :values.shape[-1]].astype(np.float32)
        return values


@contextmanager
def memory_mapped_stack(acquisition: Acquisition):
    """Yield a :class:`DiskStack` of the acquisition (each image decoded once)."""
    n = len(acquisition)
    with tempfile.TemporaryFile(prefix="scml-stack-") as backing, progress_bar(n, "read images") as bar:
        texels = None
        for index, pixels in enumerate(acquisition.iter_pixels()):
            if texels is None:
                texels = np.memmap(backing, dtype=pixels.dtype, mode="w+", shape=(n,) + pixels.shape)
            texels[index] = pixels
            bar.update(1)
        texels.flush()
        intensities = None
        if acquisition.intensities is not None:
            intensities = np.broadcast_to(np.asarray(acquisition.intensities, np.float64).reshape(n, -1), (n, 3))
        yield DiskStack(texels, acquisition.signal, intensities)
        del texels


def band_rows(stack_shape: tuple, budget_bytes: int = DEFAULT_BUDGET_BYTES, copies: int = 4) -> int:
    """Rows per band so that ``copies`` float64 copies of a band of the stack fit in ``budget_bytes``."""
    n, _, width, channels = stack_shape
    per_row = n * width * channels * 8 * copies
    return max(1, int(budget_bytes // max(per_row, 1)))
