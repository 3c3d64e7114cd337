"""Carry the tiles of a Relight DeepZoom or tarzoom plane into an EXT_scml pyramid image, bytes unchanged.

Relight numbers its levels from 0 (one tile) to n - 1 (full resolution); the
spec numbers them DeepZoom's way, level maxLevel = ceil(log2(max(W, H))) being
the full view (SCML-PYR-1), so Relight level k is spec level
maxLevel - (n - 1) + k, and the levels below, which Relight does not write,
are derived by SCML-PYR-11 from the coarsest carried one and compressed as
JPEG (SCML-PYR-17: from texels, so errors do not accumulate).

A JPEG tile is carried only as SCML-PYR-10 allows: a JPEG plane's rules
(SCML-QUANT-4, -6, -14: 8-bit, 3 components, 4:4:4 or, carried unchanged
from the legacy source, JFIF 4:2:2 or 4:2:0 sampling, no ICC profile) and
exactly the tile size of SCML-PYR-5.  Relight's default output is 4:2:0,
whose texels SCML-QUANT-15 defines exactly (libjpeg's triangle filter), so
those tiles are carried too.  Tiles of other sampling are not; their plane
is then written as a PNG pyramid of its decoded finest level (see
:mod:`scml.legacy.pyramid_import`).  PNG tiles are carried when their texels
are exactly those the spec's derivation gives (:func:`carry_equal_png_tiles`).
"""
from __future__ import annotations

import io
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import ScmlError
from ..imageio import decode_image, encode_jpeg
from ..pyramid.derive import halve_texels
from ..pyramid.geometry import dzi_descriptor, level_size, max_level, tile_count, tile_span

DERIVED_JPEG_QUALITY = 95  # the levels Relight does not write (a few hundred pixels and less), and the base texture


@dataclass
class CarriedImage:
    """What carrying one plane's tiles wrote: the base level's texels, and tiles carried and derived."""

    base: np.ndarray
    carried: int
    derived: int
    files: int
    bytes: int
    note: str | None = None  # why the coarsest Relight levels were derived rather than carried, if they were


# (horizontal, vertical) sampling factors of Y, Cb, Cr: 4:4:4, then what a carried plane may also have (SCML-QUANT-14)
CARRIED_SAMPLING = (((1, 1), (1, 1), (1, 1)), ((2, 1), (1, 1), (1, 1)), ((2, 2), (1, 1), (1, 1)))


def jpeg_refusal(data: bytes) -> str | None:
    """Why JPEG bytes cannot be carried unchanged as a tile of a 3-coefficient plane (SCML-QUANT-4, -6, -14), or
    None when they can."""
    try:
        with Image.open(io.BytesIO(data)) as image:
            if image.format != "JPEG":
                return f"it is {image.format or 'not an image'}, not JPEG"
            layers = getattr(image, "layer", [])
            if image.mode != "RGB" or len(layers) != 3:
                return f"it has mode {image.mode}, not 3-component RGB"
            sampling = tuple(layer[1:3] for layer in layers)
            if sampling not in CARRIED_SAMPLING:
                return (f"its sampling factors {sampling} are not 4:4:4, 4:2:2 or 4:2:0 "
                        "(SCML-QUANT-14)")
            if sampling != CARRIED_SAMPLING[0] and image.info.get("adobe_transform") == 0:
                return "its R, G and B components (Adobe transform 0) are subsampled (SCML-QUANT-14)"
            if "icc_profile" in image.info:
                return "it has an ICC profile (SCML-QUANT-6)"
    except (OSError, ValueError, Image.DecompressionBombError) as error:
        raise ScmlError(f"cannot read a tile's JPEG header ({error})") from None
    return None


def tile_size_of(data: bytes, name: str) -> tuple[int, int]:
    """(width, height) of a tile from its header, without decoding it."""
    try:
        with Image.open(io.BytesIO(data)) as image:
            return image.size
    except (OSError, ValueError, Image.DecompressionBombError) as error:
        raise ScmlError(f"{name}: cannot read the tile ({error})") from None


def spec_level(tiles, width: int, height: int, relight_level: int) -> int:
    """The spec's number of Relight level ``relight_level`` (0 = Relight's coarsest)."""
    return max_level(width, height) - (tiles.levels - 1) + relight_level


def check_levels(tiles, width: int, height: int, name: str) -> None:
    """Refuse a pyramid with more levels than the view has (its finest level would be smaller than the view)."""
    if tiles.levels - 1 > max_level(width, height):
        raise ScmlError(f"{name}: {tiles.levels} levels are more than a {width}×{height} view has "
                        f"({max_level(width, height) + 1})")


def halve_level(texels: np.ndarray) -> np.ndarray:
    """The next coarser level of a whole level (any number of rows) by SCML-PYR-11."""
    even = len(texels) - len(texels) % 2
    parts = [halve_texels(texels[:even])] if even else []
    if len(texels) % 2:
        parts.append(halve_texels(texels[even:]))
    return np.concatenate(parts)


def _assemble_level(fetch_tile, width: int, height: int, tile_size: int, overlap: int, name: str) -> np.ndarray:
    """A level from its tiles' cores (SCML-PYR-15: JPEG pixels from the tile whose core holds them)."""
    out = None
    for row in range(tile_count(height, tile_size)):
        for column in range(tile_count(width, tile_size)):
            texels = decode_image(fetch_tile(column, row))
            x0, y0 = max(0, column * tile_size - overlap), max(0, row * tile_size - overlap)
            cx, cy = column * tile_size, row * tile_size
            cw, ch = min(width, cx + tile_size) - cx, min(height, cy + tile_size) - cy
            if out is None:
                out = np.empty((height, width, texels.shape[2]), texels.dtype)
            part = texels[cy - y0:cy - y0 + ch, cx - x0:cx - x0 + cw]
            if part.shape[:2] != (ch, cw):
                raise ScmlError(f"{name}: tile {column},{row} is too small for its place")
            out[cy:cy + ch, cx:cx + cw] = part
    return out


def carry_jpeg_plane(tiles, texture: int, folder: Path, name: str, width: int, height: int, base_level: int,
                     finest: np.ndarray) -> CarriedImage | str:
    """Copy plane ``texture``'s JPEG tiles into ``folder/{name}_files`` and derive the levels Relight lacks.

    ``finest`` is the plane's finest level as decoded (H x W x 3 uint8).  Returns what was written, or the
    reason (a string) why the tiles cannot be carried, in which case nothing is left in ``folder``.
    """
    top = max_level(width, height)
    tile_size, overlap = tiles.tile_size, tiles.overlap
    files_folder = folder / f"{name}_files"
    carried = written_bytes = 0
    lowest, note = top + 1, None
    for relight_level in range(tiles.levels - 1, -1, -1):
        level = spec_level(tiles, width, height, relight_level)
        level_w, level_h = level_size(width, height, level)
        batch = []
        for row in range(tile_count(level_h, tile_size)):
            for column in range(tile_count(level_w, tile_size)):
                x0, x1 = tile_span(column, level_w, tile_size, overlap)
                y0, y1 = tile_span(row, level_h, tile_size, overlap)
                try:
                    data = tiles.fetch(texture, relight_level, column, row)
                    refusal = jpeg_refusal(data)
                    size = tile_size_of(data, f"{name} tile {relight_level}/{column}_{row}")
                except ScmlError as error:
                    if level == top:  # the finest level is the data: a missing or broken tile is an error
                        raise
                    refusal, size = f"unreadable ({error})", None  # a coarser level is derived instead
                if refusal is None and size != (x1 - x0, y1 - y0):
                    refusal = (f"Relight's level {relight_level} tile {column}_{row} is {size[0]}×{size[1]}, where "
                               f"level {level} of the spec has {x1 - x0}×{y1 - y0}")
                if refusal is not None:
                    if level == top:
                        shutil.rmtree(files_folder, ignore_errors=True)
                        return f"tile {relight_level}/{column}_{row}: {refusal}"
                    note = f"levels {level} and below derived: Relight's tile {relight_level}/{column}_{row}: {refusal}"
                    batch = None
                    break
                batch.append((column, row, data))
            if batch is None:
                break
        if batch is None:
            break  # this level and the coarser ones are derived from the last carried level
        (files_folder / str(level)).mkdir(parents=True, exist_ok=True)
        for column, row, data in batch:
            (files_folder / str(level) / f"{column}_{row}.jpg").write_bytes(data)
            carried += 1
            written_bytes += len(data)
        lowest = level
    if lowest == top:
        texels = finest
    else:
        relight_level = lowest - spec_level(tiles, width, height, 0)
        texels = _assemble_level(lambda c, r: tiles.fetch(texture, relight_level, c, r),
                                 *level_size(width, height, lowest), tile_size, overlap, name)
    base = None
    if base_level == top:
        base = finest
    elif base_level >= lowest:
        base = _assemble_level(lambda c, r: (files_folder / str(base_level) / f"{c}_{r}.jpg").read_bytes(),
                               *level_size(width, height, base_level), tile_size, overlap, name)
    derived = 0
    for level in range(lowest - 1, -1, -1):
        texels = halve_level(texels)
        if level == base_level:
            base = texels
        level_w, level_h = level_size(width, height, level)
        (files_folder / str(level)).mkdir(parents=True, exist_ok=True)
        for row in range(tile_count(level_h, tile_size)):
            for column in range(tile_count(level_w, tile_size)):
                x0, x1 = tile_span(column, level_w, tile_size, overlap)
                y0, y1 = tile_span(row, level_h, tile_size, overlap)
                data = encode_jpeg(np.ascontiguousarray(texels[y0:y1, x0:x1]), DERIVED_JPEG_QUALITY)
                (files_folder / str(level) / f"{column}_{row}.jpg").write_bytes(data)
                derived += 1
                written_bytes += len(data)
    (folder / f"{name}.dzi").write_bytes(dzi_descriptor(width, height, tile_size, overlap, "jpg"))
    return CarriedImage(base, carried, derived, carried + derived + 1, written_bytes, note)


def carry_equal_png_tiles(tiles, texture: int, folder: Path, name: str, width: int, height: int) -> int:
    """Replace each written PNG tile of ``folder/{name}_files`` by Relight's own tile bytes where their texels
    are equal (so the tile is carried unchanged and still what SCML-PYR-11 derives); returns how many."""
    carried = 0
    for relight_level in range(tiles.levels - 1, -1, -1):
        level = spec_level(tiles, width, height, relight_level)
        level_w, level_h = level_size(width, height, level)
        for row in range(tile_count(level_h, tile_size := tiles.tile_size)):
            for column in range(tile_count(level_w, tile_size)):
                path = folder / f"{name}_files" / str(level) / f"{column}_{row}.png"
                try:
                    data = tiles.fetch(texture, relight_level, column, row)
                except ScmlError:
                    continue  # a missing coarser tile: the derived one stays (the finest ones were read already)
                if data[:8] != b"\x89PNG\r\n\x1a\n" or any(chunk in data for chunk in (b"gAMA", b"sRGB", b"iCCP", b"cHRM")):
                    continue
                try:
                    source = decode_image(data)
                except Exception:  # noqa: BLE001 - an undecodable source tile is simply not carried
                    continue
                written = decode_image(path.read_bytes())
                if source.shape == written.shape and source.dtype == written.dtype and np.array_equal(source, written):
                    path.write_bytes(data)
                    carried += 1
    return carried
