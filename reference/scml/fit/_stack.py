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

import mmap
import os
from contextlib import contextmanager

import numpy as np

from ..acquisition import Acquisition
from ..errors import FitError
from ..progress import progress_bar
from ..scratch import MEMORY_SHARE, in_memory, scratch_file

DEFAULT_BUDGET_BYTES = 512 * 1024 * 1024


class TexelStack:
    """Band-wise read access to the N×H×W×C texels of an acquisition stored in ``backing``."""

    def __init__(self, backing, shape: tuple, dtype: np.dtype):
        self.backing = backing
        self.shape = shape
        self.dtype = np.dtype(dtype)
        self._map = None

    def mapped(self) -> np.ndarray | None:
        """The texels N×(H·W)×C, read-only and in place, when the stack's file is in memory; None when it is on disk.

        An in-memory file's pages are RAM already: mapping them saves the copy
        of :meth:`read_band` (about 0.7 CPU s per 8-megapixel × 60 stack,
        serial between the fit's bands).  The mapped pages count in the
        process's resident set once read; :meth:`release_rows` drops a band's
        from it (the file keeps them).  A stack on disk is read band by band
        instead, so that its pages stay out of the process.
        """
        if not in_memory(self.backing):
            return None
        if self._map is None:
            n, height, width, channels = self.shape
            size = n * height * width * channels * self.dtype.itemsize
            if size == 0:
                return None
            self._map = mmap.mmap(self.backing.fileno(), size, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ)
        n, height, width, channels = self.shape
        return np.frombuffer(self._map, self.dtype).reshape(n, height * width, channels)

    def release_rows(self, top: int, rows: int) -> None:
        """Drop the mapped pages of rows [top, top + rows) of every light from the resident set (see :meth:`mapped`)."""
        if self._map is None:
            return
        n, height, width, channels = self.shape
        row_bytes = width * channels * self.dtype.itemsize
        page = mmap.PAGESIZE
        for light in range(n):
            begin = (light * height + top) * row_bytes
            end = (light * height + min(height, top + rows)) * row_bytes
            # Whole pages only; the pages shared with a neighbouring band are dropped with it (and read again).
            first, last = begin // page * page, -(-end // page) * page
            self._map.madvise(mmap.MADV_DONTNEED, first, min(last, len(self._map)) - first)

    def close(self) -> None:
        """Unmap the texels (views of :meth:`mapped` must be gone); the backing file is its owner's to close."""
        if self._map is not None:
            mapping, self._map = self._map, None
            try:
                mapping.close()
            except BufferError:
                pass  # a view is still alive: the mapping goes with the last one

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
        stack = TexelStack(spool.backing, (n,) + tuple(spool.shape), spool.dtype)
        try:
            yield stack
        finally:
            stack.close()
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
        stack = TexelStack(backing, (n,) + tuple(first[0]), first[1])
        try:
            yield stack
        finally:
            stack.close()
    finally:
        if backing is not None:
            backing.close()


def band_rows(stack_shape: tuple, itemsize: int, budget_bytes: int = DEFAULT_BUDGET_BYTES) -> int:
    """Rows per band so that the band buffer (N×r×W×C texels) takes at most half of ``budget_bytes``."""
    n, _, width, channels = stack_shape
    per_row = n * width * channels * itemsize
    return max(1, int(budget_bytes // 2 // max(per_row, 1)))
