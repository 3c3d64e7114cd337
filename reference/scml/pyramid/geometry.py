"""DeepZoom level and tile geometry of a pyramid view, and the encoder's choices of when and how to build one."""
from __future__ import annotations

import math
from dataclasses import dataclass

AUTO_THRESHOLD = 8192  # larger side in pixels above which --pyramid auto builds a pyramid (SCML-VIEW-2's tile limit)
BASE_TARGET = 2048  # the base level is the largest level whose larger side is at most this (SCML-PYR: SHOULD)
BASE_LIMIT = 8192  # ... and never larger than this (MUST)
DEFAULT_TILE_SIZE = 510
DEFAULT_OVERLAP = 1
DEFAULT_BUDGET_MIB = 1024


@dataclass(frozen=True)
class PyramidOptions:
    """How an encode builds pyramids.

    ``mode`` is ``auto`` (a pyramid when the view's larger side exceeds
    ``threshold`` pixels), ``always`` or ``never``; ``tile_size`` (pixels,
    >= 1) and ``overlap`` (pixels, 0 <= overlap < tile_size) are DeepZoom's;
    ``budget_mib`` bounds the encoder's working memory in MiB; the base level
    is the largest level whose larger side is at most ``base_target`` pixels.
    """

    mode: str = "auto"
    tile_size: int = DEFAULT_TILE_SIZE
    overlap: int = DEFAULT_OVERLAP
    budget_mib: int = DEFAULT_BUDGET_MIB
    threshold: int = AUTO_THRESHOLD
    base_target: int = BASE_TARGET  # larger side of the base level, at most (<= BASE_LIMIT)

    def applies(self, width: int, height: int) -> bool:
        """Whether a view of ``width`` x ``height`` pixels is encoded as a pyramid."""
        if self.mode == "always":
            return True
        if self.mode == "never":
            return False
        return max(width, height) > self.threshold


def max_level(width: int, height: int) -> int:
    """DeepZoom's finest level number, ceil(log2(max(W, H))); 0 for a 1 x 1 view."""
    side = max(width, height)
    return math.ceil(math.log2(side)) if side > 1 else 0


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """(width, height) in pixels of ``level`` of a ``width`` x ``height`` view: each side ceil(side / 2^(max - level))."""
    shift = max_level(width, height) - level
    return -(-width // (1 << shift)), -(-height // (1 << shift))


def base_level(width: int, height: int, target: int = BASE_TARGET) -> int:
    """The largest level whose larger side is at most ``target`` pixels (the view's material textures hold it)."""
    top = max_level(width, height)
    for level in range(top, -1, -1):
        if max(level_size(width, height, level)) <= target:
            return level
    return 0


def tile_span(index: int, extent: int, tile_size: int, overlap: int) -> tuple[int, int]:
    """[start, end) in level pixels that tile ``index`` covers along a side of ``extent`` pixels, overlap included."""
    return max(0, index * tile_size - overlap), min(extent, (index + 1) * tile_size + overlap)


def tile_count(extent: int, tile_size: int) -> int:
    """Tiles along a side of ``extent`` pixels."""
    return -(-extent // tile_size)


def dzi_descriptor(width: int, height: int, tile_size: int, overlap: int, extension: str) -> bytes:
    """The DeepZoom ``.dzi`` XML of one pyramid image of ``width`` x ``height`` pixels with ``extension`` tiles."""
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<Image xmlns="http://schemas.microsoft.com/deepzoom/2008" Format="{extension}" Overlap="{overlap}" '
            f'TileSize="{tile_size}">\n  <Size Width="{width}" Height="{height}"/>\n</Image>\n').encode()
