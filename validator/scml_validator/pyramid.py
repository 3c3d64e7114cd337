"""Multiresolution views (SCML-PYR-*): level geometry, every tile's header and, in deep mode, the PNG levels' texels.

Default mode reads only the header of every tile (PNG IHDR, JPEG SOF) through
the asset's resource cache, so each tile path is resolved inside the asset's
folder, symbolic links are refused and nothing can block. The number of
tiles is computed from the geometry before any file is opened; a pyramid
with more than MAX_TILES tiles is reported as INPUT_TOO_LARGE, never
enumerated. Deep mode decodes PNG tiles a few at a time (a coarse tile and
the 2 x 2 finer tiles under it; two rows of one level for the overlaps), so
memory is bounded by a few tiles, never by a level.
"""
from __future__ import annotations

import io
import urllib.parse
import warnings
from collections import OrderedDict

from .asset import Asset, as_dict
from .images import ImageError, image_header
from .textures import check_subsampled_origin, plane_sampling_refusal
from .resources import ResourceError, resolve_local

MAX_TILES = 1 << 17  # header reads of this many files take seconds; a hostile geometry is refused, not enumerated
MAX_SIDE = 1 << 31
BASE_LIMIT = 8192
DECODED_TILE_BUDGET = 256 << 20  # decoded tiles held at once in deep mode
EXTENSIONS = {"image/png": "png", "image/jpeg": "jpg"}


def max_level(width: int, height: int) -> int:
    """DeepZoom's finest level number, ceil(log2(max(width, height))), for sizes >= 1 (SCML-PYR-1)."""
    return (max(width, height) - 1).bit_length()


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """(width, height) in pixels of ``level`` (0..max_level) of a view of ``width`` x ``height`` (SCML-PYR-1)."""
    shift = max_level(width, height) - level
    return -(-width >> shift), -(-height >> shift)


class BaseLevelSize(tuple):
    """(width, height) of a pyramid view's base level; ``level`` says which, for the report."""

    level: int = 0


def material_size(view: dict) -> tuple[int, int]:
    """The size that the textures of a view's material have: the base level's for a pyramid view (SCML-PYR-2)."""
    width, height = view["width"], view["height"]
    pyramid = view.get("pyramid")
    if isinstance(pyramid, dict) and isinstance(pyramid.get("baseLevel"), int) and max(width, height) < MAX_SIDE:
        level = min(max(pyramid["baseLevel"], 0), max_level(width, height))
        size = BaseLevelSize(level_size(width, height, level))
        size.level = level
        return size
    return width, height


def grid(width: int, height: int, tile_size: int) -> tuple[int, int]:
    """(columns, rows) of tiles of a level of ``width`` x ``height`` pixels."""
    return -(-width // tile_size), -(-height // tile_size)


def tile_rectangle(width: int, height: int, tile_size: int, overlap: int, column: int, row: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1), end exclusive, of the level pixels that tile (column, row) holds (SCML-PYR-5)."""
    return (max(0, column * tile_size - overlap), max(0, row * tile_size - overlap),
            min(width, (column + 1) * tile_size + overlap), min(height, (row + 1) * tile_size + overlap))


def tile_count(width: int, height: int, tile_size: int) -> int:
    """Tiles of every level 0..max_level, counted without enumerating them."""
    total = 0
    for level in range(max_level(width, height) + 1):
        columns, rows = grid(*level_size(width, height, level), tile_size)
        total += columns * rows
    return total


def images_of(extension: dict):
    """(pointer suffix, plane or map object, kind) of every coefficient plane and map of a material extension."""
    for m_index, model in enumerate(extension.get("models", []) if isinstance(extension.get("models"), list) else []):
        if isinstance(model, dict) and isinstance(model.get("planes"), list):
            for p_index, plane in enumerate(model["planes"]):
                if isinstance(plane, dict):
                    yield f"/models/{m_index}/planes/{p_index}", plane, "plane"
    for index, entry in enumerate(extension.get("maps", []) if isinstance(extension.get("maps"), list) else []):
        if isinstance(entry, dict):
            yield f"/maps/{index}", entry, "map"


def check_pyramid(asset: Asset, view: dict, view_at: str, material_index: int, extension: dict) -> None:
    """SCML-PYR-2..8, -10, and in deep mode -11..13, -15, for the untiled view ``view`` and its material's extension."""
    report = asset.report
    at = f"/materials/{material_index}/extensions/EXT_scml"
    pyramid = view.get("pyramid")
    if not isinstance(pyramid, dict):
        for suffix, entry, _ in images_of(extension):
            if "pyramid" in entry:
                report.add("PYRAMID_URI", f"{at}{suffix}/pyramid", where="This pyramid image", reason="the view has no pyramid")
        return
    width, height = view["width"], view["height"]
    if max(width, height) >= MAX_SIDE:
        report.add("INPUT_TOO_LARGE", view_at, what=f"the {width}x{height} pyramid view", limit=f"{MAX_SIDE} pixels a side")
        return
    tile_size, overlap, base = pyramid["tileSize"], pyramid["overlap"], pyramid["baseLevel"]
    finest = max_level(width, height)
    geometry_ok = True
    if overlap >= tile_size:
        report.add("PYRAMID_TILE_SIZE", f"{view_at}/pyramid/overlap", where="The pyramid", reason=f"overlap {overlap} is not less than tileSize {tile_size}")
        geometry_ok = False
    if base > finest:
        report.add("PYRAMID_BASE_SIZE", f"{view_at}/pyramid/baseLevel", where="The pyramid", reason=f"baseLevel {base} exceeds maxLevel {finest}")
        geometry_ok = False
    elif max(level_size(width, height, base)) > BASE_LIMIT:
        w, h = level_size(width, height, base)
        report.add("PYRAMID_BASE_SIZE", f"{view_at}/pyramid/baseLevel", where="The pyramid", reason=f"level {base} is {w}x{h}; the base level must be at most {BASE_LIMIT} pixels a side")
    entries = []
    for suffix, entry, kind in images_of(extension):
        if not isinstance(as_dict(entry.get("pyramid")).get("uri"), str):
            report.add("PYRAMID_URI", f"{at}{suffix}", where="This plane or map", reason="a plane or map of a pyramid view must carry pyramid.uri")
            continue
        entries.append((f"{at}{suffix}", entry, kind))
    if not geometry_ok or not entries:
        return
    tiles = tile_count(width, height, tile_size)
    if tiles * len(entries) > MAX_TILES:
        report.add("INPUT_TOO_LARGE", f"{view_at}/pyramid", what=f"the pyramid's {tiles * len(entries)} tiles",
                   limit=f"{MAX_TILES} tiles")
        return
    geometry = (width, height, tile_size, overlap, base)
    for entry_at, entry, kind in entries:
        _check_image_tiles(asset, geometry, entry_at, entry, kind)


def _tile_uri(uri: str, level: int, column: int, row: int, ext: str) -> str:
    return f"{uri}_files/{level}/{column}_{row}.{ext}"


def _usable_uri(asset: Asset, uri: str, at: str) -> bool:
    """PYRAMID_URI when ``uri`` is empty, carries a query or fragment, is remote or escapes the asset (SCML-PYR-7)."""
    reason = None
    parsed = urllib.parse.urlsplit(uri)
    if not uri or uri.startswith("data:"):
        reason = "it must name a relative path"
    elif parsed.query or parsed.fragment or "?" in uri or "#" in uri:
        reason = "it must not carry a query or a fragment"
    else:
        try:
            resolve_local(asset.resources.folder, uri + "_files")
        except ResourceError as error:
            reason = {"URI_REMOTE": "it is remote; nothing was fetched",
                      "URI_OUTSIDE_ASSET": "it resolves outside the asset's folder; nothing was read"}.get(
                error.problem.code, error.problem.values.get("reason", "it is not a usable path"))
    if reason:
        asset.report.add("PYRAMID_URI", at, where=f"The pyramid URI {uri}", reason=reason)
    return reason is None


class _Tally:
    """Problems of one pyramid image, one message per code with a count and the first tile (a bounded report)."""

    def __init__(self):
        self.first: dict[str, tuple[str, dict]] = {}
        self.count: dict[str, int] = {}

    def add(self, code: str, tile: str, **values) -> None:
        self.count[code] = self.count.get(code, 0) + 1
        self.first.setdefault(code, (tile, values))

    def flush(self, asset: Asset, at: str, uri: str) -> None:
        for code, (tile, values) in self.first.items():
            count = self.count[code]
            more = f" (and {count - 1} other tile(s))" if count > 1 else ""
            asset.report.add(code, at, where=f"Tile {tile} of pyramid {uri}{more}", **values)


def _check_image_tiles(asset: Asset, geometry, at: str, entry: dict, kind: str) -> None:
    width, height, tile_size, overlap, base = geometry
    uri = entry["pyramid"]["uri"]
    uri_at = f"{at}/pyramid/uri"
    if not _usable_uri(asset, uri, uri_at):
        return
    expected = asset.texture(as_dict(entry.get("texture")).get("index"), f"{at}/texture/index")
    mime = entry["pyramid"].get("mimeType")
    ext = EXTENSIONS.get(mime) if mime else None
    if mime and ext is None:
        asset.report.add("PYRAMID_TILE_FORMAT", f"{at}/pyramid/mimeType", where=f"Pyramid {uri}",
                         reason=f"mimeType {mime} is neither image/png nor image/jpeg")
        return
    if ext is None:
        ext = next((candidate for candidate in ("png", "jpg") if _exists(asset, _tile_uri(uri, 0, 0, 0, candidate))), "png")
    tally = _Tally()
    headers: dict[tuple[int, int, int], dict] = {}
    subsampled_tile = None
    for level in range(max_level(width, height) + 1):
        level_w, level_h = level_size(width, height, level)
        columns, rows = grid(level_w, level_h, tile_size)
        for row in range(rows):
            for column in range(columns):
                name = _tile_uri(uri, level, column, row, ext)
                header = _header(asset, name, tally)
                if header is None:
                    continue
                x0, y0, x1, y1 = tile_rectangle(level_w, level_h, tile_size, overlap, column, row)
                if (header["width"], header["height"]) != (x1 - x0, y1 - y0):
                    tally.add("PYRAMID_TILE_SIZE", name, reason=f"it is {header['width']}x{header['height']}, "
                                                               f"level {level} needs {x1 - x0}x{y1 - y0} here")
                problem = _format_problem(header, expected, entry, kind, ext)
                if problem:
                    tally.add("PYRAMID_TILE_FORMAT", name, reason=problem)
                elif kind == "plane" and subsampled_tile is None and header.get("sampling") in ("4:2:2", "4:2:0"):
                    subsampled_tile = (name, header)
                elif asset.options.deep and ext == "png":
                    headers[(level, column, row)] = header
    tally.flush(asset, uri_at, uri)
    if subsampled_tile is not None:  # one warning per pyramid image, naming its first subsampled tile
        check_subsampled_origin(asset, subsampled_tile[1], uri_at, f"Tile {subsampled_tile[0]} of pyramid {uri}")
    if asset.options.deep and ext == "png" and not tally.count and expected is not None:
        from . import pyramid_deep
        pyramid_deep.check_levels(asset, geometry, at, entry, kind, headers, expected)


def _exists(asset: Asset, name: str) -> bool:
    try:
        asset.resources.source(name)
        return True
    except ResourceError:
        return False


def _header(asset: Asset, name: str, tally: _Tally) -> dict | None:
    try:
        source = asset.resources.source(name)
    except ResourceError as error:
        if error.problem.code == "INPUT_TOO_LARGE":
            tally.add("PYRAMID_TILE_FORMAT", name, reason="the file is larger than the validator reads")
        else:
            tally.add("PYRAMID_TILE_MISSING", name, reason=error.problem.values.get("reason", "it cannot be read"))
        return None
    try:
        with source.open() as stream:
            header = image_header(stream, source.size)
    except (ImageError, OSError) as error:
        tally.add("PYRAMID_TILE_FORMAT", name, reason=str(error) if isinstance(error, ImageError) else "it cannot be read")
        return None
    if header["problem"]:
        tally.add("PYRAMID_TILE_FORMAT", name, reason=header["problem"])
        return None
    header["bytes"], header["start"], header["length"], header["source"] = source, 0, source.size, name
    return header


def _format_problem(header: dict, expected: dict | None, entry: dict, kind: str, ext: str) -> str | None:
    """Why a tile breaks SCML-PYR-7 or -10 (container, channels, bit depth, colour chunks), or None."""
    mime = header["mimeType"]
    if EXTENSIONS[mime] != ext:
        return f"it is a {mime} file named .{ext}"
    if expected is not None and mime != expected["mimeType"]:
        return f"it is {mime}; the base texture is {expected['mimeType']}"
    bits = entry.get("bitDepth", 8)
    if header["bits"] != bits:
        return f"it is {header['bits']}-bit; bitDepth is {bits}"
    if expected is not None and header["channels"] != expected["channels"]:
        return f"it has {header['channels']} channel(s); the base texture has {expected['channels']}"
    if header.get("colourType") == 3:
        return "it is a palette PNG"
    display = kind == "map" and entry.get("semantic") in ("albedo", "ambient") and entry.get("transfer", "srgb") == "srgb"
    chunks = [chunk for chunk in header["colourChunks"] if not (display and chunk == "sRGB")]
    if chunks or (header.get("icc") and not display):
        return f"it carries {', '.join(chunks) or 'an ICC profile'}; data tiles hold numbers, not colours"
    if mime == "image/jpeg" and header["frame"] not in ("baseline", "progressive"):
        return f"it is a {header['frame']} JPEG"
    if mime == "image/jpeg" and kind == "plane" and header["channels"] == 3:
        return plane_sampling_refusal(header)
    return None


def decode_tile(header: dict):
    """The texels (H x W x C numpy array, uint8 or uint16) of a PNG tile; None when it does not decode."""
    import numpy as np
    from PIL import Image

    with header["bytes"].open() as stream:
        stream.seek(header.get("start", 0))
        data = stream.read(header["length"])
    if header["bits"] == 16 and header["channels"] >= 3:
        import png  # Pillow reads 16-bit RGB PNG as 8-bit; pypng keeps every bit
        width, height, rows, info = png.Reader(bytes=data).read_flat()
        return np.asarray(rows, dtype=np.uint16).reshape(height, width, info["planes"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with Image.open(io.BytesIO(data)) as image:
            image.load()
            pixels = np.asarray(image)
    if header["bits"] == 16:
        pixels = pixels.astype(np.uint16)
    return pixels[:, :, None] if pixels.ndim == 2 else pixels


class TileCache:
    """Decoded tiles, least recently used dropped first, bounded in bytes."""

    def __init__(self, budget: int = DECODED_TILE_BUDGET):
        self.budget, self.held, self.tiles = budget, 0, OrderedDict()

    def get(self, key, header: dict):
        if key in self.tiles:
            self.tiles.move_to_end(key)
            return self.tiles[key]
        pixels = decode_tile(header)
        self.tiles[key] = pixels
        self.held += pixels.nbytes
        while self.held > self.budget and len(self.tiles) > 1:
            _, dropped = self.tiles.popitem(last=False)
            self.held -= dropped.nbytes
        return pixels
