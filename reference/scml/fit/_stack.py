"""A disk-backed image stack for the fitters that need every light of a pixel at once.

The stack is a memory map (N × H × W × C float32) in a temporary file, so
resident memory stays bounded by the row band being processed, not by
lights × pixels.
"""
from __future__ import annotations

import tempfile
from contextlib import contextmanager

import numpy as np

from ..acquisition import Acquisition
from ..progress import progress_bar

DEFAULT_BUDGET_BYTES = 512 * 1024 * 1024


@contextmanager
def memory_mapped_stack(acquisition: Acquisition, linear: bool = False):
    """Yield the acquisition's images as a read-only N×H×W×C float32 memory map (each image decoded once)."""
    n = len(acquisition)
    with tempfile.TemporaryFile(prefix="scml-stack-") as backing, progress_bar(n, "read images") as bar:
        stack = None
        for index, image in enumerate(acquisition.iter_images(linear=linear)):
            if stack is None:
                stack = np.memmap(backing, dtype=np.float32, mode="w+", shape=(n,) + image.shape)
            stack[index] = image
            bar.update(1)
        stack.flush()
        yield stack
        del stack


def band_rows(stack_shape: tuple, budget_bytes: int = DEFAULT_BUDGET_BYTES, copies: int = 4) -> int:
    """Rows per band so that ``copies`` float64 copies of a band of the stack fit in ``budget_bytes``."""
    n, _, width, channels = stack_shape
    per_row = n * width * channels * 8 * copies
    return max(1, int(budget_bytes // max(per_row, 1)))
