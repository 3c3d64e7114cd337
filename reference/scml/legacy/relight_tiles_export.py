"""Write a pyramid view's planes as Relight's DeepZoom or tarzoom layout, every tile's bytes copied unchanged.

Relight's level k (0 = one tile) is the spec's level maxLevel - (n - 1) + k
(see :mod:`scml.legacy.relight_pyramid`); n and the layout come from the
import's record of its source (``parameters.tiles``), else n is OpenLIME's
count for the tile size, ceil(log2(max side / tile size)) + 1, and the layout
is DeepZoom.  Each Relight plane ``plane_j`` is the pyramid image whose
``coefficients`` are Relight's positions 3j, 3j + 1, 3j + 2.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import ScmlError
from ..gltf.decode import _load, _Resources
from ..gltf.quantize import short_float
from ..pyramid.geometry import dzi_descriptor, level_size, max_level, tile_count
from .deepzoom import level_count

EXTENSIONS = {"image/png": "png", "image/jpeg": "jpg"}


def _imported_tiles(root: dict) -> dict:
    for step in root.get("processing", []):
        if step.get("operation") == "import" and isinstance(step.get("parameters"), dict):
            tiles = step["parameters"].get("tiles")
            if isinstance(tiles, dict):
                return tiles
    return {}


def _extension(resources, pyramid: dict) -> str:
    if pyramid.get("mimeType") in EXTENSIONS:
        return EXTENSIONS[pyramid["mimeType"]]
    for ext in ("png", "jpg"):
        try:
            resources.uri(f"{pyramid['uri']}_files/0/0_0.{ext}")
            return ext
        except ScmlError as error:
            if str(error).startswith("refusing"):
                raise
    raise ScmlError(f"pyramid {pyramid['uri']!r}: no tile 0/0_0.png or 0/0_0.jpg")


def export_relight_tiles(source: Path, decoded, entry: dict, view: dict, mapping: list):
    """(layout, tile format, Relight scale, Relight bias, {relative path: bytes}) of the pyramid planes of ``entry``.

    Refuses, in one line, planes that Relight cannot hold as they are: other groupings than Relight's, bit
    depths other than 8, or tile formats that differ between planes of a tarzoom layout.
    """
    width, height = int(view["width"]), int(view["height"])
    pyramid = view["pyramid"]
    tile_size, overlap = int(pyramid["tileSize"]), int(pyramid["overlap"])
    top = max_level(width, height)
    record = _imported_tiles(decoded.root)
    layout = record.get("layout", "deepzoom")
    if layout not in ("deepzoom", "tarzoom", "itarzoom"):
        layout = "deepzoom"
    levels = record.get("levels") if record.get("tileSize") == tile_size and record.get("overlap") == overlap else None
    if not isinstance(levels, int) or not 1 <= levels <= top + 1:
        levels = min(top + 1, level_count(width, height, tile_size))
    gltf, blob = _load(Path(source))
    resources = _Resources(gltf, Path(source).parent, blob, False)
    by_coefficients = {tuple(p["coefficients"]): p for p in entry.get("planes", [])}
    count = len(mapping)
    groups = [mapping[3 * j:3 * j + 3] for j in range((count + 2) // 3)]
    scale, bias = [0.0] * count, [0.0] * count
    chosen = []
    for j, group in enumerate(groups):
        plane = by_coefficients.get(tuple(group))
        if plane is None or "pyramid" not in plane:
            raise ScmlError(f"{source}: no pyramid plane holds Relight plane {j}'s coefficients {group}; "
                            f"export with --lossless or --jpeg-quality instead")
        if plane.get("bitDepth", 8) != 8:
            raise ScmlError(f"{source}: plane {j} is {plane['bitDepth']}-bit; Relight tiles are 8-bit "
                            f"(export with --lossless or --jpeg-quality to requantise)")
        for channel, index in enumerate(group):
            position = 3 * j + channel
            scale[position] = float(plane["scale"][channel])
            bias[position] = short_float(-plane["offset"][channel] / plane["scale"][channel]) \
                if plane["scale"][channel] else 0.0
        chosen.append((plane["pyramid"]["uri"], _extension(resources, plane["pyramid"])))
    formats = {ext for _, ext in chosen}
    if layout != "deepzoom" and len(formats) > 1:
        raise ScmlError(f"{source}: the planes' tiles mix PNG and JPEG, which one tarzoom index cannot describe")
    first_level = top - (levels - 1)

    def tiles_of(uri: str, ext: str):
        """(Relight level, column, row, bytes) of every tile of Relight's levels, coarsest first, row by row."""
        for relight_level in range(levels):
            level_w, level_h = level_size(width, height, first_level + relight_level)
            for row in range(tile_count(level_h, tile_size)):
                for column in range(tile_count(level_w, tile_size)):
                    name = f"{uri}_files/{first_level + relight_level}/{column}_{row}.{ext}"
                    yield relight_level, column, row, resources.uri(name)

    files: dict[str, bytes] = {}
    index_fields = {"nlevels": levels, "format": next(iter(formats)), "overlap": overlap, "width": width,
                    "height": height, "tilesize": tile_size}
    if layout == "deepzoom":
        for j, (uri, ext) in enumerate(chosen):
            files[f"plane_{j}.dzi"] = dzi_descriptor(width, height, tile_size, overlap, ext)
            for relight_level, column, row, data in tiles_of(uri, ext):
                files[f"plane_{j}_files/{relight_level}/{column}_{row}.{ext}"] = data
    elif layout == "tarzoom":
        for j, (uri, ext) in enumerate(chosen):
            blob_parts, offsets = [], [0]
            for _, _, _, data in tiles_of(uri, ext):
                blob_parts.append(data)
                offsets.append(offsets[-1] + len(data))
            files[f"plane_{j}.tzb"] = b"".join(blob_parts)
            files[f"plane_{j}.tzi"] = json.dumps({**index_fields, "offsets": offsets}).encode()
    else:
        streams = [tiles_of(uri, ext) for uri, ext in chosen]
        blob_parts, offsets = [], [0]
        for tiles in zip(*streams):
            for _, _, _, data in tiles:
                blob_parts.append(data)
                offsets.append(offsets[-1] + len(data))
        files["planes.tzb"] = b"".join(blob_parts)
        files["planes.tzi"] = json.dumps({"mode": "interleaved", **index_fields, "stride": len(chosen),
                                          "offsets": offsets}).encode()
    return layout, next(iter(formats)) if len(formats) == 1 else "jpg", scale, bias, files

