"""Write one image's DeepZoom pyramid from its full-resolution rows, given top to bottom, with bounded memory.

Each level keeps only the rows of its current row of tiles (tile size plus
twice the overlap), and keeps them in an unlinked temporary file rather than
in the process's memory: the kernel's page cache holds them, so the
process's resident memory does not grow with the image's width.  The file is
laid out by tile column (each column's pixels, overlap included, contiguous
per row), so that a finished tile is read back by one ``pread``.  Every pair
of rows of a level, as it arrives, becomes one row of the next coarser level
by the 2 x 2 derivation rules of the pyramid (see :mod:`.derive`).
"""
from __future__ import annotations

import os
import tempfile
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

import numpy as np

from ..imageio import encode_png
from .geometry import dzi_descriptor, level_size, max_level, tile_count, tile_span

# libdeflate level of the tiles: on PTM and normal tiles level 1 compressed 108 MB/s against 34 MB/s at level 6
# (the flat planes' level) for 7 % more bytes; a 16k pyramid has 8 GB of tile texels to compress.
TILE_PNG_LEVEL = 1


IN_FLIGHT_TILES = 8  # tiles queued for compression at most: their texels are held meanwhile


class TileSink:
    """Encodes and writes tiles on a few threads, with a bounded number in flight (their texels are held meanwhile).

    The PNG compressor releases the GIL, so tiles compress while the next band is fitted.  The first
    failure is re-raised by :meth:`submit` or :meth:`close`.
    """

    def __init__(self, workers: int = 2, in_flight: int = IN_FLIGHT_TILES):
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers))
        self._slots = threading.BoundedSemaphore(max(1, in_flight))
        self._error: BaseException | None = None
        self.files = 0
        self.bytes = 0
        self._lock = threading.Lock()

    def submit(self, path: Path, texels: np.ndarray, srgb: bool) -> None:
        """Queue ``texels`` (H x W x C uint8/uint16) to be written to ``path`` as PNG."""
        if self._error is not None:
            raise self._error
        self._slots.acquire()
        future = self._pool.submit(self._write, path, texels, srgb)
        future.add_done_callback(self._done)

    def _write(self, path: Path, texels: np.ndarray, srgb: bool) -> None:
        data = encode_png(texels, srgb=srgb, level=TILE_PNG_LEVEL)
        with open(path, "wb") as stream:
            stream.write(data)
        with self._lock:
            self.files += 1
            self.bytes += len(data)

    def _done(self, future: Future) -> None:
        self._slots.release()
        if future.exception() is not None and self._error is None:
            self._error = future.exception()

    def close(self) -> None:
        """Wait for every queued tile; re-raise the first failure."""
        self._pool.shutdown(wait=True)
        if self._error is not None:
            raise self._error


class _Level:
    """One level of one pyramid image: its ring of rows (in a temporary file) and the tiles it has written."""

    def __init__(self, pyramid: "PyramidWriter", level: int):
        self.pyramid = pyramid
        self.level = level
        self.width, self.height = level_size(pyramid.width, pyramid.height, level)
        tile, overlap = pyramid.tile_size, pyramid.overlap
        self.ring = min(self.height, tile + 2 * overlap)
        self.pixel_bytes = pyramid.channels * pyramid.dtype.itemsize
        self.columns = [tile_span(c, self.width, tile, overlap) for c in range(tile_count(self.width, tile))]
        self.column_base, base = [], 0
        for x0, x1 in self.columns:
            self.column_base.append(base)
            base += self.ring * (x1 - x0) * self.pixel_bytes
        self.file = tempfile.TemporaryFile(prefix="scml-pyramid-", dir=pyramid.spool_folder)
        self.filled = 0  # rows received
        self.tile_row = 0  # next row of tiles to write
        self.pending: np.ndarray | None = None  # an unpaired row waiting for its partner
        self.kept = np.empty((self.height, self.width, pyramid.channels), pyramid.dtype) if level == pyramid.base_level else None
        self.folder = pyramid.folder / f"{pyramid.name}_files" / str(level)
        self.folder.mkdir(parents=True, exist_ok=True)

    def add(self, rows: np.ndarray) -> None:
        """Append rows (R x width x C) below those already received."""
        if self.filled + len(rows) > self.height:
            raise RuntimeError(f"level {self.level} has {self.height} rows; {self.filled + len(rows)} were given")
        start = 0
        while start < len(rows):
            _, y1 = tile_span(self.tile_row, self.height, self.pyramid.tile_size, self.pyramid.overlap)
            take = min(len(rows) - start, y1 - self.filled)
            self._store(rows[start:start + take])
            start += take
            if self.filled == y1:
                self._write_tile_row()
        if self.level > 0:
            self._pass_down(rows)

    def _store(self, rows: np.ndarray) -> None:
        if self.kept is not None:
            self.kept[self.filled:self.filled + len(rows)] = rows
        top = self.filled
        while len(rows):
            slot = top % self.ring
            count = min(len(rows), self.ring - slot)
            part = rows[:count]
            for (x0, x1), base in zip(self.columns, self.column_base):
                segment = np.ascontiguousarray(part[:, x0:x1])
                os.pwrite(self.file.fileno(), memoryview(segment.reshape(-1)).cast("B"),
                          base + slot * (x1 - x0) * self.pixel_bytes)
            rows, top = rows[count:], top + count
        self.filled = top

    def _write_tile_row(self) -> None:
        pyramid = self.pyramid
        y0, y1 = tile_span(self.tile_row, self.height, pyramid.tile_size, pyramid.overlap)
        for column, ((x0, x1), base) in enumerate(zip(self.columns, self.column_base)):
            row_bytes = (x1 - x0) * self.pixel_bytes
            tile = np.empty((y1 - y0, x1 - x0, pyramid.channels), pyramid.dtype)
            flat = memoryview(tile.reshape(-1)).cast("B")
            done = 0
            y = y0
            while y < y1:
                slot = y % self.ring
                count = min(y1 - y, self.ring - slot)
                read = os.preadv(self.file.fileno(), [flat[done:done + count * row_bytes]], base + slot * row_bytes)
                if read != count * row_bytes:
                    raise OSError(f"short read from the pyramid spool ({read} of {count * row_bytes} bytes)")
                done += count * row_bytes
                y += count
            pyramid.sink.submit(self.folder / f"{column}_{self.tile_row}.{pyramid.extension}", tile, pyramid.srgb)
        self.tile_row += 1

    def _pass_down(self, rows: np.ndarray) -> None:
        if self.pending is not None:
            rows = np.concatenate([self.pending, rows])
            self.pending = None
        even = len(rows) - len(rows) % 2
        if len(rows) % 2:
            self.pending = rows[even:].copy()
        if even:
            self.pyramid.levels[self.level - 1].add(self.pyramid.halve(rows[:even]))

    def finish(self) -> None:
        """The last row was received: pass an unpaired last row down alone (the bottom edge's 1 x 2 means)."""
        if self.filled != self.height:
            raise RuntimeError(f"level {self.level} received {self.filled} of {self.height} rows")
        if self.level > 0 and self.pending is not None:
            self.pyramid.levels[self.level - 1].add(self.pyramid.halve(self.pending))
            self.pending = None
        self.file.close()


class PyramidWriter:
    """The DeepZoom pyramid of one coefficient plane or map, written into ``folder`` as ``{name}.dzi`` and
    ``{name}_files/{level}/{column}_{row}.png``.

    ``add_rows`` takes the full level's texels (R x W x C, uint8 or uint16) top to bottom; ``halve`` maps
    an even number of rows (or a single last row) of a level to the next coarser level's rows (see
    :mod:`.derive`).  After :meth:`finish`, :attr:`base` holds level ``base_level`` whole.
    """

    def __init__(self, folder: Path, name: str, width: int, height: int, channels: int, dtype, *,
                 tile_size: int, overlap: int, base_level: int, halve: Callable[[np.ndarray], np.ndarray],
                 sink: TileSink, srgb: bool = False, spool_folder: Path | None = None):
        self.folder, self.name = Path(folder), name
        self.width, self.height, self.channels = width, height, channels
        self.dtype = np.dtype(dtype)
        self.tile_size, self.overlap, self.base_level = tile_size, overlap, base_level
        self.halve, self.sink, self.srgb = halve, sink, srgb
        self.extension = "png"
        self.spool_folder = spool_folder
        (self.folder / name).parent.mkdir(parents=True, exist_ok=True)
        (self.folder / f"{name}.dzi").write_bytes(dzi_descriptor(width, height, tile_size, overlap, self.extension))
        self.top = max_level(width, height)
        self.levels = [_Level(self, level) for level in range(self.top + 1)]
        self.base: np.ndarray | None = None

    def add_rows(self, texels: np.ndarray) -> None:
        """Append full-resolution rows (R x W x C) below those given before."""
        if texels.shape[1:] != (self.width, self.channels) or texels.dtype != self.dtype:
            raise ValueError(f"rows of shape {texels.shape} {texels.dtype} do not fit this pyramid")
        self.levels[self.top].add(texels)

    def finish(self) -> None:
        """Flush every level, finest first; close the row spools."""
        for level in range(self.top, -1, -1):
            self.levels[level].finish()
        self.base = self.levels[self.base_level].kept

    def close(self) -> None:
        """Close the row spools (after a failure too)."""
        for level in self.levels:
            level.file.close()
