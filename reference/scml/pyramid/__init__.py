"""Multiresolution (DeepZoom) pyramid views: geometry, derivation of coarser levels, the streaming encoder."""
from .geometry import PyramidOptions, base_level, level_size, max_level

__all__ = ["PyramidOptions", "base_level", "level_size", "max_level"]
