"""Scratch files for texels that are written once and read back later in the same process.

An encode spools its photos' texels (see :class:`~scml.fit._streaming.ImageSpool`)
and robust photometric stereo keeps a stack of them (see
:func:`~scml.fit._stack.texel_stack`).  Both used to be unlinked files in the
temporary folder; on this project's ext4 VM writing 60 × 24 MB into such a
file cost 1.82 ms per MB (2.6 s per 8-megapixel × 60 encode), against 0.39 ms
per MB into an anonymous in-memory file (``memfd_create``).  An in-memory file
cannot be written back to disk, though (on a machine without swap its pages
stay in RAM until the process ends), so it is chosen only when it fits
comfortably: at most :data:`MEMORY_SHARE` of the memory the kernel reports as
available.  Larger scratch, or a platform without ``memfd_create``, goes to a
file on disk, whose pages the kernel may drop from its cache under pressure.

In-memory scratch does not show in the process's resident set (it counts as
shared memory until it is mapped), so an encode's peak RSS understates its
RAM by the scratch's size; neither kind counts against ``--memory-budget``,
which bounds pyramid encodes, and those keep no such file.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

# The largest fraction of MemAvailable an in-memory scratch file may take when it is made.
MEMORY_SHARE = 0.25


def available_memory_bytes() -> int:
    """MemAvailable of ``/proc/meminfo`` in bytes: 0 where it cannot be read (then no scratch is kept in memory)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def keeps_in_memory(size_bytes: int, memory_share: float = MEMORY_SHARE) -> bool:
    """Whether a scratch file of ``size_bytes`` would be made in memory: ``memfd_create`` exists and the size is
    at most ``memory_share`` (0-1) of the available memory."""
    return hasattr(os, "memfd_create") and size_bytes <= memory_share * available_memory_bytes()


def scratch_file(size_bytes: int, prefix: str, memory_share: float = MEMORY_SHARE):
    """A new binary file object for ``size_bytes`` of scratch that vanishes when closed or when the process ends.

    In memory (``memfd_create``) when :func:`keeps_in_memory`, else an unlinked
    file in the temporary folder.  ``prefix`` names it (in ``/proc/PID/fd``).
    Either supports ``fileno()`` for ``os.pwrite`` / ``os.preadv``, ``write``
    and memory mapping.
    """
    if keeps_in_memory(size_bytes, memory_share):
        descriptor = os.memfd_create(prefix, os.MFD_CLOEXEC)
        return open(descriptor, "w+b")
    return tempfile.TemporaryFile(prefix=prefix)


def in_memory(file) -> bool:
    """Whether ``file`` (from :func:`scratch_file`) lives in memory rather than on disk."""
    try:
        return os.readlink(f"/proc/self/fd/{file.fileno()}").startswith("/memfd:")
    except OSError:
        return False
