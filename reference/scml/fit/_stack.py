"""A scratch-file image stack for the fitters that need every light of a pixel at once.

The images' integer texels (uint8 or uint16; float32 for float TIFFs) are
written, each decoded once, to a scratch file (in memory when it fits
comfortably, see :mod:`scml.scratch`), N × H × W × C, and
read back a band of rows at a time into one reusable buffer.  Plain writes
and reads (rather than a memory map) keep the stack out of the process's
resident memory, so that is bounded by the band buffer, never by lights ×
pixels; the operating system's page cache serves the reads.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

import numpy as np

from ..acquisition import Acquisition
from ..errors import FitError
from ..progress import progress_bar
from ..scratch import MEMORY_SHARE, scratch_file

DEFAULT_BUDGET_BYTES = 512 * 1024 * 1024


class TexelStack:
    """Band-wise read access to the N×H×W×C texels of an acquisition stored in ``backing``."""

    def __init__(self, backing, shape: tuple, dtype: np.dtype):
        self.backing = backing
        self.shape = shape
        self.dtype = np.dtype(dtype)

    def read_band(self, top: int, rows: int, buffer: np.ndarray | None = None) -> np.ndarray:
        """Texels N×r×W×C of rows [top, top + rows) (r clipped at the bottom), into ``buffer`` when given.

        ``buffer`` must be a C-contiguous N×R×W×C array of the stack's dtype with R ≥ r.
        """
        n, height, width, channels = self.shape
        rows = max(0, min(rows, height - top))
        if buffer is None:
            buffer = np.empty((n, rows, width, channels), self.dtype)
        band = buffer[:, :rows]
        row_bytes = width * channels * self.dtype.itemsize
        image_bytes = height * row_bytes
        descriptor = self.backing.fileno()
        for light in range(n):
            target = memoryview(band[light]).cast("B") if band[light].flags.c_contiguous else None
            offset = light * image_bytes + top * row_bytes
            if target is not None and hasattr(os, "preadv"):
                got = os.preadv(descriptor, [target], offset)
            else:
                data = os.pread(descriptor, rows * row_bytes, offset)
                got = len(data)
                band[light] = np.frombuffer(data, self.dtype).reshape(band[light].shape)
            if got != rows * row_bytes:
                raise FitError(f"the temporary image stack was cut short (light {light + 1}, rows {top}-{top + rows})")
        return band


@contextmanager
def texel_stack(acquisition: Acquisition, memory_share: float = MEMORY_SHARE):
    """Yield a :class:`TexelStack` of the acquisition, each image decoded once (progress: ``read images``).

    The stack's file is in memory when it takes at most ``memory_share`` (0-1)
    of the available memory, else on disk (see :func:`scml.scratch.scratch_file`).

    An acquisition read back from an encode's spool of every photo (see
    :class:`~scml.fit._streaming.ImageSpool`) is already such a stack: it is
    used in place rather than copied.
    """
    n = len(acquisition)
    spool = getattr(acquisition, "spool", None)
    if spool is not None and spool.backing is not None and len(spool.lights) == n:
        yield TexelStack(spool.backing, (n,) + tuple(spool.shape), spool.dtype)
        return
    backing, first = None, None
    try:
        with progress_bar(n, "read images") as bar:
            for pixels in acquisition.iter_pixels():
                if first is None:
                    first = (pixels.shape, pixels.dtype)
                    backing = scratch_file(n * pixels.nbytes, "scml-stack-", memory_share)
                backing.write(memoryview(np.ascontiguousarray(pixels)).cast("B"))
                bar.update(1)
        if first is None:
            raise FitError("the acquisition has no images")
        backing.flush()
        yield TexelStack(backing, (n,) + tuple(first[0]), first[1])
    finally:
        if backing is not None:
            backing.close()


def band_rows(stack_shape: tuple, itemsize: int, budget_bytes: int = DEFAULT_BUDGET_BYTES) -> int:
    """Rows per band so that the band buffer (N×r×W×C texels) takes at most half of ``budget_bytes``."""
    n, _, width, channels = stack_shape
    per_row = n * width * channels * itemsize
    return max(1, int(budget_bytes // 2 // max(per_row, 1)))
