"""Decode an acquisition's images in a child process, into a ring of shared-memory slots.

Decoding on a thread of the fitting process makes the fitter wait for the GIL
at each of its thousands of small numpy calls: on 2 cores a fold of 10
8-megapixel images took 0.22 s alone, 0.44 s beside a decoding thread and
0.26 s beside a decoding process.  The child decodes image k into slot
k mod S and the parent yields a view of that slot, so no pixel is copied
through a pipe.  The slots are anonymous shared mappings made before the
fork; a view keeps its mapping alive, so it can never outlive the memory.
"""
from __future__ import annotations

import mmap
import multiprocessing
import queue
import sys
from pathlib import Path
from typing import Iterator

import numpy as np

from .errors import AcquisitionError
from .imageio import describe_texels


def available() -> bool:
    """True where a child can be forked cheaply (Linux); elsewhere callers decode on a thread."""
    return sys.platform.startswith("linux")


def _keep_large_allocations() -> None:
    """Have glibc serve the decoder's large buffers from its heap and keep them after free.

    By default each decoded image is a fresh mmap whose pages are faulted in
    and returned again; on the 2-core VM this costs 2.3 ms per MB, and 60
    serial JPEG decodes of 8 megapixels took 3.2 s instead of 2.45 s.  The
    setting is made in the child only, so the caller's process is unchanged.
    """
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD
    libc.mallopt(-1, (1 << 31) - 1)  # M_TRIM_THRESHOLD


# Linux 5.14's madvise(MADV_POPULATE_WRITE): map a range's pages in one call (not exposed by Python 3.11's mmap).
MADV_POPULATE_WRITE = getattr(mmap, "MADV_POPULATE_WRITE", 23)


def _populate(slot: mmap.mmap) -> None:
    """Map all of a slot's pages at once (faulting them in singly costs 2.3 ms per MB); older kernels fault."""
    if sys.platform.startswith("linux"):
        try:
            slot.madvise(MADV_POPULATE_WRITE)
        except (OSError, ValueError):
            pass


def _worker(requests, replies, slots: list, slot_bytes: int, decoded=None) -> None:
    """The child's loop: decode each requested image into its slot and reply; ``decoded`` (a shared counter, or
    None) counts the requests answered."""
    from .acquisition import read_pixels
    _keep_large_allocations()
    populated = set()
    while True:
        request = requests.get()
        if request is None:
            return
        index, path, slot, reduce = request
        if slot not in populated:
            _populate(slots[slot])
            populated.add(slot)
        try:
            # 8-bit JPEGs are decoded straight into the slot; other images come as an array, copied in below.
            pixels = read_pixels(Path(path), reduce, into=slots[slot])
        except AcquisitionError as error:
            replies.put((index, str(error), None, None))
            _count(decoded)
            continue
        if pixels.nbytes > slot_bytes:
            replies.put((index, "size", pixels.shape, pixels.dtype.str))
            _count(decoded)
            continue
        target = np.frombuffer(slots[slot], pixels.dtype, pixels.size)
        if not np.shares_memory(target, pixels):
            target.reshape(pixels.shape)[...] = pixels
        replies.put((index, None, pixels.shape, pixels.dtype.str))
        _count(decoded)


def _count(decoded) -> None:
    if decoded is not None:
        decoded.value += 1  # only this process writes it


def iter_decoded(paths: list, slot_bytes: int, prefetch: int, hold: int, reduce: int = 1) -> Iterator[np.ndarray]:
    """Yield the decoded texels of ``paths`` in order, each a view of a shared-memory slot.

    ``prefetch`` images are decoded ahead; a view stays valid while the caller
    holds at most ``hold`` images (there are hold + prefetch + 1 slots), so a
    caller that keeps more must copy them.  An image larger than
    ``slot_bytes`` raises :class:`AcquisitionError` (all images share the first's size).
    """
    return iter(Decoding(paths, slot_bytes, prefetch, hold, reduce))


class Decoding:
    """A decoding child process started at once: the first images decode while the caller still prepares.

    Iterate it once (see :func:`iter_decoded`); :meth:`close` stops the child
    whether or not it was iterated (iteration closes it at its end).
    ``settings`` are the (paths, slot bytes, prefetch, hold, reduce) it was
    started with, for a caller to check that they are the ones it needs.
    """

    def __init__(self, paths: list, slot_bytes: int, prefetch: int, hold: int, reduce: int = 1):
        self.paths = [str(path) for path in paths]
        self.settings = (tuple(self.paths), slot_bytes, prefetch, hold, reduce)
        self.slot_bytes, self.prefetch, self.reduce = slot_bytes, prefetch, reduce
        self.count = hold + prefetch + 1
        # The child maps each slot's pages when it first fills it (see _populate), on its own core: mapping
        # them all here took 0.26 s of this process before the child could start.
        self.slots = [mmap.mmap(-1, max(slot_bytes, 1), flags=mmap.MAP_SHARED | mmap.MAP_ANONYMOUS)
                      for _ in range(self.count)]
        context = multiprocessing.get_context("fork")
        self.requests, self.replies = context.SimpleQueue(), context.Queue()
        self.decoded = context.RawValue("q", 0)
        self.child = context.Process(target=_worker, args=(self.requests, self.replies, self.slots, slot_bytes,
                                                           self.decoded), daemon=True)
        self.child.start()
        self.closed = False
        # Before the caller holds anything, every slot but one can be filled; afterwards image j may be
        # requested once image j − prefetch is being yielded, which keeps the caller's ``hold`` images intact.
        self.requested = min(hold + prefetch, len(self.paths))
        for index in range(self.requested):
            self.requests.put((index, self.paths[index], index % self.count, reduce))

    def __iter__(self) -> Iterator[np.ndarray]:
        paths, count = self.paths, self.count
        try:
            first = None
            for index, path in enumerate(paths):
                while self.requested < min(index + self.prefetch + 1, len(paths)):
                    self.requests.put((self.requested, paths[self.requested], self.requested % count, self.reduce))
                    self.requested += 1
                while True:
                    try:
                        reply = self.replies.get(timeout=1.0)
                        break
                    except queue.Empty:
                        if not self.child.is_alive():
                            raise AcquisitionError(f"{Path(path).name}: the decoding process stopped unexpectedly") from None
                _, error, shape, dtype = reply
                if error == "size":
                    found = describe_texels(shape, dtype)
                    if first is None:
                        raise AcquisitionError(f"{Path(path).name}: decoded as {found}, more than the "
                                               f"{self.slot_bytes} bytes its header announced")
                    raise AcquisitionError(f"{Path(path).name}: {found} differs from the first image's "
                                           f"{describe_texels(*first)}")
                if error:
                    raise AcquisitionError(error)
                dtype = np.dtype(dtype)
                first = first or (shape, dtype)
                yield np.frombuffer(self.slots[index % count], dtype, int(np.prod(shape))).reshape(shape)
        finally:
            self.close()

    def idle(self) -> bool:
        """Whether the child has decoded every image asked of it: it then waits, its core free, until the caller
        takes another image (requests are made only as images are taken)."""
        return self.closed or self.decoded.value >= self.requested

    def close(self) -> None:
        """Stop the child (it finishes the image it is decoding); the slots stay valid for views already given."""
        if self.closed:
            return
        self.closed = True
        self.requests.put(None)
        self.child.join(timeout=5)
        if self.child.is_alive():
            self.child.terminate()
