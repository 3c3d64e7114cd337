"""Reading one level and region of a pyramid view (SCML-PYR-14..16): only the tiles whose cores meet the region.

The decoder's usual view code runs unchanged on a stand-in for the file's resources whose textures are the
region of the level: a plane's or map's texture index answers with that region assembled from tile cores, and a
texture without a pyramid of its own (an annotation layer, a core texture not shared with a map) answers with
its base-level image sampled at the nearest base pixel.
"""
from __future__ import annotations


import numpy as np

from ..errors import ScmlError
from ..imageio import decode_image

EXTENSIONS = {"image/png": "png", "image/jpeg": "jpg"}


def max_level(width: int, height: int) -> int:
    """ceil(log2(max(width, height))): the level number of the full view (DeepZoom numbering, SCML-PYR-1)."""
    return (max(width, height) - 1).bit_length()


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """(width, height) in pixels of ``level`` of a ``width`` x ``height`` view."""
    shift = max_level(width, height) - level
    return -(-width >> shift), -(-height >> shift)


def as_base_level(view: dict) -> dict:
    """The view as its material alone shows it: a pyramid view at its base level's size (SCML-PYR-2)."""
    pyramid = view.get("pyramid")
    if not isinstance(pyramid, dict):
        return view
    width, height = int(view["width"]), int(view["height"])
    level = min(max(int(pyramid["baseLevel"]), 0), max_level(width, height))
    base_width, base_height = level_size(width, height, level)
    return {key: value for key, value in view.items() if key != "pyramid"} | {"width": base_width, "height": base_height}


def parse_region(text: str) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in level pixels (x, y >= 0; w, h >= 1)."""
    try:
        x, y, w, h = (int(part) for part in text.split(","))
    except ValueError:
        raise ValueError("a region is x,y,w,h: four integers") from None
    if x < 0 or y < 0 or w < 1 or h < 1:
        raise ValueError("a region needs x, y >= 0 and w, h >= 1")
    return x, y, w, h


class LevelResources:
    """The resources of a file as seen by one region of one level of a pyramid view."""

    def __init__(self, resources, gltf: dict, view: dict, level: int | None, region: tuple | None):
        self.base, self.gltf = resources, gltf
        width, height = int(view["width"]), int(view["height"])
        pyramid = view["pyramid"]
        self.tile_size, self.overlap = int(pyramid["tileSize"]), int(pyramid["overlap"])
        if self.tile_size < 1 or not 0 <= self.overlap < self.tile_size:
            raise ScmlError(f"pyramid tileSize {self.tile_size} / overlap {self.overlap} are unusable")
        finest = max_level(width, height)
        self.level = finest if level is None else level
        if not 0 <= self.level <= finest:
            raise ScmlError(f"level {self.level} does not exist: the view's levels are 0..{finest}")
        self.level_width, self.level_height = level_size(width, height, self.level)
        self.region = region or (0, 0, self.level_width, self.level_height)
        x, y, w, h = self.region
        if x + w > self.level_width or y + h > self.level_height:
            raise ScmlError(f"region {x},{y},{w},{h} is not inside level {self.level} ({self.level_width}x{self.level_height})")
        self.base_level = int(pyramid["baseLevel"])
        self.base_size = level_size(width, height, min(max(self.base_level, 0), finest))
        self.pyramids: dict[int, dict] = {}
        extension = gltf["materials"][view["material"]].get("extensions", {}).get("EXT_scml", {})
        for entry in [p for m in extension.get("models", []) for p in m.get("planes", [])] + extension.get("maps", []):
            if "pyramid" in entry:
                self.pyramids[entry["texture"]["index"]] = entry["pyramid"]
        self.tiles_read: list[str] = []
        self._assembled: dict[int, np.ndarray] = {}

    def __getattr__(self, name):  # buffers, image bytes and the rest come from the file's own resources
        return getattr(self.base, name)

    def texture(self, index: int) -> np.ndarray:
        if index in self.pyramids:
            if index not in self._assembled:  # a map's texture is often the core baseColorTexture as well
                self._assembled[index] = self._assemble(self.pyramids[index])
            return self._assembled[index]
        texels = self.base.texture(index)
        x, y, w, h = self.region
        rows = np.minimum(((np.arange(y, y + h) + 0.5) * self.base_size[1] / self.level_height).astype(int), texels.shape[0] - 1)
        columns = np.minimum(((np.arange(x, x + w) + 0.5) * self.base_size[0] / self.level_width).astype(int), texels.shape[1] - 1)
        return texels[rows][:, columns]

    def _extension(self, pyramid: dict) -> str:
        mime = pyramid.get("mimeType")
        if mime:
            if mime not in EXTENSIONS:
                raise ScmlError(f"pyramid {pyramid['uri']!r}: mimeType {mime!r} is neither image/png nor image/jpeg")
            return EXTENSIONS[mime]
        for ext in ("png", "jpg"):
            try:
                self.base.uri(f"{pyramid['uri']}_files/0/0_0.{ext}")
                return ext
            except ScmlError as error:
                if str(error).startswith("refusing"):  # remote or outside the asset: never probed further
                    raise
                continue
        raise ScmlError(f"pyramid {pyramid['uri']!r}: no tile 0/0_0.png or 0/0_0.jpg")

    def _assemble(self, pyramid: dict) -> np.ndarray:
        """The region's texels of one pyramid image, each pixel from the tile whose core holds it (SCML-PYR-15)."""
        uri, ext, size = pyramid["uri"], self._extension(pyramid), self.tile_size
        x, y, w, h = self.region
        out = None
        for row in range(y // size, (y + h - 1) // size + 1):
            for column in range(x // size, (x + w - 1) // size + 1):
                name = f"{uri}_files/{self.level}/{column}_{row}.{ext}"
                self.tiles_read.append(name)
                try:
                    tile = decode_image(self.base.uri(name))
                except ScmlError:
                    raise
                except Exception as error:  # noqa: BLE001 - any decoder failure is the file's fault
                    raise ScmlError(f"tile {name}: cannot decode image ({error})") from None
                left, top = max(0, column * size - self.overlap), max(0, row * size - self.overlap)
                x0, x1 = max(x, column * size), min(x + w, (column + 1) * size, self.level_width)
                y0, y1 = max(y, row * size), min(y + h, (row + 1) * size, self.level_height)
                part = tile[y0 - top:y1 - top, x0 - left:x1 - left]
                if part.shape[:2] != (y1 - y0, x1 - x0):
                    raise ScmlError(f"tile {name} is {tile.shape[1]}x{tile.shape[0]}, too small for its place in level {self.level}")
                if out is None:
                    out = np.zeros((h, w, tile.shape[2]), tile.dtype)
                out[y0 - y:y1 - y, x0 - x:x1 - x] = part
        return out
