"""Multiresolution views (SCML-PYR-*): level sizes and the base level that a pyramid view's material holds."""
from __future__ import annotations


def max_level(width: int, height: int) -> int:
    """DeepZoom's finest level number, ceil(log2(max(width, height))), for sizes >= 1 (SCML-PYR-1)."""
    return (max(width, height) - 1).bit_length()


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """(width, height) in pixels of ``level`` (0..max_level) of a view of ``width`` x ``height`` (SCML-PYR-1)."""
    shift = max_level(width, height) - level
    return -(-width >> shift), -(-height >> shift)


def material_size(view: dict) -> tuple[int, int]:
    """The size that the textures of a view's material have: the base level's for a pyramid view (SCML-PYR-2)."""
    width, height = view["width"], view["height"]
    pyramid = view.get("pyramid")
    if isinstance(pyramid, dict) and isinstance(pyramid.get("baseLevel"), int):
        level = min(max(pyramid["baseLevel"], 0), max_level(width, height))
        return level_size(width, height, level)
    return width, height
