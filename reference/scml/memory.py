"""Large zero-filled arrays whose pages the kernel maps in one call.

In this project's 2-core VM a fresh page costs about 2.3 ms per MB when it
is faulted in one page at a time (numpy's zeros, then the first write),
but 0.25 ms per MB when ``mmap`` asks the kernel to populate the mapping up
front: 576 MB of PTM coefficients took 1.34 s the first way and 0.14 s the
second.  Elsewhere, and for small arrays, this is plain ``numpy.zeros``.
"""
from __future__ import annotations

import mmap
import os
from pathlib import Path

import numpy as np

MIN_BYTES = 16 << 20


def populated_zeros(shape, dtype=np.float32, shared: bool = False) -> np.ndarray:
    """A zero-filled array of ``shape``, its pages mapped up front; ``shared`` makes it survive a fork shared.

    The array keeps its mapping alive; the memory is returned when the last view goes.
    """
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    flags = getattr(mmap, "MAP_POPULATE", None)
    if size < MIN_BYTES or flags is None:
        return np.zeros(shape, dtype)
    kind = mmap.MAP_SHARED if shared else mmap.MAP_PRIVATE
    memory = mmap.mmap(-1, size, flags=kind | mmap.MAP_ANONYMOUS | flags)
    return np.frombuffer(memory, dtype).reshape(shape)


DEFAULT_BLOCK_BYTES = 512 * 1024 * 1024


def block_images(block_bytes: int, image_bytes: int, lights: int) -> int:
    """Images per folded block of the shared pass: the decoder holds a block being folded and decodes the next
    one meanwhile, 2 · block + 1 images in all, within ``block_bytes`` (at least one image per block)."""
    return max(1, min(lights, (block_bytes // max(image_bytes, 1) - 1) // 2))


def resident_bytes() -> int:
    """The process's resident set now, in bytes (0 where ``/proc/self/statm`` is not available)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0
