"""Read Relight web-format folders: ``info.json`` with coefficient planes as JPEGs, DeepZoom pyramids or tarzoom blobs.

A Relight plane image ``plane_j`` packs the coefficients 3j, 3j+1 and 3j+2
as R, G and B; coefficient p of a pixel is (texel/255 − bias[p]) · scale[p].
Tiled layouts are reassembled at full resolution from their finest level.
What each type and colour space means is in ``docs`` and in
``../shared/design/legacy-formats.md``; the conversion to EXT_scml is in
:mod:`scml.legacy.importer`.
"""
from __future__ import annotations

import io
import json
import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import ScmlError

TYPES = ("ptm", "hsh", "rbf", "bilinear", "sh", "h")
COLOR_SPACES = ("rgb", "lrgb", "mrgb", "ycc", "mycc")
MAX_SIDE = 1 << 16
MAX_PIXELS = 1 << 28
MAX_INDEX_BYTES = 1 << 22


@dataclass
class TiledPlanes:
    """The tiles of a Relight DeepZoom or tarzoom folder, as stored: levels 0 (one tile) to ``levels`` - 1 (full).

    ``fetch(plane, level, column, row)`` returns a tile's bytes unchanged; ``index`` holds the index fields
    (tarzoom's ``.tzi`` without ``offsets``) that an export writes back.
    """

    layout: str  # "deepzoom", "tarzoom" or "itarzoom"
    tile_size: int
    overlap: int
    levels: int
    suffix: str  # "jpg" or "png"
    fetch: object
    index: dict = field(default_factory=dict)

    def record(self) -> dict:
        """What an import records of the layout, so that an export can write it back."""
        return {"layout": self.layout, "tileSize": self.tile_size, "overlap": self.overlap, "levels": self.levels,
                "format": self.suffix, **({"index": self.index} if self.index else {})}


def inside(folder: Path, path: Path) -> Path:
    """``path`` if it resolves (symbolic links followed) inside ``folder``; a one-line error otherwise."""
    try:
        resolved, root = path.resolve(strict=False), folder.resolve(strict=False)
    except (OSError, RuntimeError) as error:
        raise ScmlError(f"{path}: cannot resolve ({error})") from None
    if resolved != root and root not in resolved.parents:
        raise ScmlError(f"{path}: refusing a file outside the Relight folder {folder} (symbolic link?)")
    return path


@dataclass
class RelightFolder:
    """One Relight web-format output, planes decoded to H×W×3 uint8 (top row first)."""

    folder: Path
    info: dict
    width: int
    height: int
    kind: str
    colorspace: str
    nplanes: int
    layout: str
    planes: list
    jpegs: list = field(default_factory=list)  # the source bytes of each plane when it is a single image, else None
    basis: np.ndarray | None = None  # raw uint8 basis (rbf, bilinear)
    tiles: "TiledPlanes | None" = None  # the DeepZoom or tarzoom pyramid the planes came from

    @property
    def lights(self) -> np.ndarray:
        """N×3 light directions as stored (unit length not guaranteed)."""
        return np.asarray(self.info.get("lights", []), np.float64).reshape(-1, 3)

    @property
    def scale(self) -> np.ndarray:
        return np.asarray(self.info["materials"][0]["scale"], np.float64)

    @property
    def bias(self) -> np.ndarray:
        return np.asarray(self.info["materials"][0]["bias"], np.float64)

    def coefficients(self) -> np.ndarray:
        """H×W×nplanes float32 coefficients by Relight's formula (texel/255 − bias) · scale."""
        texels = np.concatenate(self.planes, axis=-1)[..., :self.nplanes].astype(np.float32)
        return ((texels / 255.0 - self.bias.astype(np.float32)) * self.scale.astype(np.float32)).astype(np.float32)

    def decoded_basis(self) -> np.ndarray:
        """The (nplanes + 1) × D × 3 basis: row 0 the mean (byte/255), row p + 1 (byte − 127)/range[p]."""
        dimensions = self.basis.size // (3 * (self.nplanes + 1))
        raw = self.basis.reshape(self.nplanes + 1, dimensions, 3).astype(np.float64)
        ranges = np.asarray(self.info["materials"][0]["range"], np.float64)
        out = np.empty_like(raw)
        out[0] = raw[0] / 255.0
        out[1:] = (raw[1:] - 127.0) / ranges[:, None, None]
        return out


def is_relight_folder(path: Path) -> bool:
    """True for a folder (or its ``info.json``) that looks like Relight web output."""
    info = path / "info.json" if path.is_dir() else path
    if info.name != "info.json" or not info.is_file():
        return False
    try:
        data = json.loads(info.read_bytes()[:MAX_INDEX_BYTES])
    except (ValueError, OSError):
        return False
    return isinstance(data, dict) and "type" in data and "materials" in data


def _positive_int(info: dict, key: str, name: str, limit: int = MAX_SIDE) -> int:
    value = info.get(key)
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= limit:
        raise ScmlError(f"{name}: '{key}' must be an integer from 1 to {limit}, not {value!r}")
    return value


def _read_json(path: Path) -> dict:
    try:
        size = path.stat().st_size
        if size > MAX_INDEX_BYTES:
            raise ScmlError(f"{path}: {size} bytes is too large for an index file")
        data = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise ScmlError(f"{path}: file not found") from None
    except OSError as error:
        raise ScmlError(f"{path}: cannot read ({error.strerror})") from None
    except ValueError as error:
        raise ScmlError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise ScmlError(f"{path}: expected a JSON object")
    return data


def _check_info(info: dict, name: str) -> tuple[int, int, str, str, int]:
    width = _positive_int(info, "width", name)
    height = _positive_int(info, "height", name)
    if width * height > MAX_PIXELS:
        raise ScmlError(f"{name}: {width}×{height} pixels is more than this importer accepts ({MAX_PIXELS})")
    kind = info.get("type")
    if kind not in TYPES:
        raise ScmlError(f"{name}: unknown Relight type {kind!r} (known: {', '.join(TYPES)})")
    colorspace = info.get("colorspace", "rgb")
    if colorspace not in COLOR_SPACES:
        raise ScmlError(f"{name}: unknown colorspace {colorspace!r}")
    if colorspace == "mycc":
        ycc = info.get("yccplanes")
        if not (isinstance(ycc, list) and len(ycc) == 3 and all(isinstance(v, int) and v >= 0 for v in ycc)
                and ycc[1] == ycc[2] and ycc[0] >= ycc[1]):
            raise ScmlError(f"{name}: mycc needs 'yccplanes' [nY, nC, nC] with nY ≥ nC ≥ 0, not {ycc!r}")
        nplanes = sum(ycc)
    else:
        nplanes = _positive_int(info, "nplanes", name, 1024)
    materials = info.get("materials")
    if not (isinstance(materials, list) and materials and isinstance(materials[0], dict)):
        raise ScmlError(f"{name}: 'materials' must be a list with one object holding 'scale' and 'bias'")
    for key in ("scale", "bias") + (("range",) if colorspace in ("mrgb", "mycc") else ()):
        values = materials[0].get(key)
        if not (isinstance(values, list) and len(values) == nplanes
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)):
            raise ScmlError(f"{name}: materials[0].{key} must hold {nplanes} finite numbers")
    lights = info.get("lights", [])
    if not (isinstance(lights, list) and len(lights) % 3 == 0
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in lights)):
        raise ScmlError(f"{name}: 'lights' must be a flat list of x y z numbers")
    return width, height, kind, colorspace, nplanes


def _decode(data: bytes, name: str, size: tuple[int, int] | None) -> np.ndarray:
    try:
        with Image.open(io.BytesIO(data)) as image:
            if size is not None and image.size != size:
                raise ScmlError(f"{name}: image is {image.size[0]}×{image.size[1]}, expected {size[0]}×{size[1]}")
            if image.size[0] * image.size[1] > MAX_PIXELS:
                raise ScmlError(f"{name}: image too large")
            pixels = np.asarray(image.convert("RGB"), np.uint8)
    except ScmlError:
        raise
    except (OSError, ValueError, Image.DecompressionBombError) as error:
        raise ScmlError(f"{name}: cannot decode image ({error})") from None
    return pixels


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ScmlError(f"{path}: missing plane file") from None
    except OSError as error:
        raise ScmlError(f"{path}: cannot read ({error.strerror})") from None


def _level_sizes(width: int, height: int, levels: int) -> list[tuple[int, int]]:
    """(width, height) of pyramid levels 0 (coarsest) … levels − 1 (full resolution), halving with rounding up."""
    return [(math.ceil(width / 2 ** (levels - 1 - level)), math.ceil(height / 2 ** (levels - 1 - level)))
            for level in range(levels)]


def _assemble(width: int, height: int, tile: int, overlap: int, fetch, name: str) -> np.ndarray:
    """Full-resolution image from tiles ``fetch(column, row)`` of ``tile`` pixels plus ``overlap`` on inner sides."""
    out = np.empty((height, width, 3), np.uint8)
    for row in range(math.ceil(height / tile)):
        for column in range(math.ceil(width / tile)):
            x0, y0 = column * tile, row * tile
            w, h = min(tile, width - x0), min(tile, height - y0)
            left, top = (overlap if column else 0), (overlap if row else 0)
            pixels = fetch(column, row)
            # DeepZoom's tile: the core plus ``overlap`` pixels on every side that has a neighbour
            expected = (min(height, y0 + tile + overlap) - max(0, y0 - overlap),
                        min(width, x0 + tile + overlap) - max(0, x0 - overlap))
            if pixels.shape[:2] != expected:
                raise ScmlError(f"{name}: tile {column},{row} of the finest level is {pixels.shape[1]}×{pixels.shape[0]}, "
                                f"not {expected[1]}×{expected[0]}")
            out[y0:y0 + h, x0:x0 + w] = pixels[top:top + h, left:left + w]
    return out


def _deepzoom(path: Path, size: tuple[int, int]) -> tuple[np.ndarray, TiledPlanes]:
    """(the finest level assembled, the pyramid's tiles) of one DeepZoom plane ``plane_j.dzi``."""
    inside(path.parent, path)
    try:
        if path.stat().st_size > MAX_INDEX_BYTES:
            raise ScmlError(f"{path}: too large for a DeepZoom descriptor")
        root = ElementTree.fromstring(path.read_bytes())
    except OSError as error:
        raise ScmlError(f"{path}: cannot read ({error.strerror})") from None
    except ElementTree.ParseError as error:
        raise ScmlError(f"{path}: not valid DeepZoom XML ({error})") from None
    size_node = next((child for child in root if child.tag.endswith("Size")), None)
    try:
        tile, overlap = int(root.get("TileSize")), int(root.get("Overlap", "0"))
        width, height = int(size_node.get("Width")), int(size_node.get("Height"))
        suffix = root.get("Format", "jpg")
    except (TypeError, ValueError, AttributeError):
        raise ScmlError(f"{path}: DeepZoom descriptor lacks TileSize, Overlap or Size") from None
    if (width, height) != size:
        raise ScmlError(f"{path}: pyramid is {width}×{height}, info.json says {size[0]}×{size[1]}")
    if not 1 <= tile <= 1 << 14 or not 0 <= overlap < tile or not suffix.isalnum():
        raise ScmlError(f"{path}: implausible TileSize {tile}, Overlap {overlap} or Format {suffix!r}")
    # Standard DeepZoom numbers levels up to ceil(log2(max side)); Relight stops at one tile, so the finest level
    # is the highest-numbered folder either way.
    files = inside(path.parent, path.with_name(f"{path.stem}_files"))
    try:
        levels = [int(child.name) for child in files.iterdir() if child.name.isdigit() and child.is_dir()]
    except OSError:
        levels = []
    if not levels:
        raise ScmlError(f"{files}: missing DeepZoom tile folders")
    folder = path.parent

    def fetch(plane: int, level: int, column: int, row: int) -> bytes:
        return _read_bytes(inside(folder, files / str(level) / f"{column}_{row}.{suffix}"))

    tiles = TiledPlanes("deepzoom", tile, overlap, max(levels) + 1, suffix.lower(), fetch)
    return _assemble(width, height, tile, overlap, lambda c, r: _decode(fetch(0, max(levels), c, r),
                                                                       str(files / str(max(levels)) / f"{c}_{r}.{suffix}"),
                                                                       None), str(path)), tiles


def _tarzoom(index_path: Path, blob_path: Path, size: tuple[int, int], plane: int = 0,
             stride: int = 1) -> tuple[np.ndarray, TiledPlanes]:
    """(the finest level of ``plane`` assembled, the pyramid's tiles) of a tarzoom ``.tzi``/``.tzb`` pair."""
    folder = index_path.parent
    inside(folder, index_path)
    index = _read_json(index_path)
    name = str(index_path)
    width, height = _positive_int(index, "width", name), _positive_int(index, "height", name)
    if (width, height) != size:
        raise ScmlError(f"{name}: pyramid is {width}×{height}, info.json says {size[0]}×{size[1]}")
    tile = _positive_int(index, "tilesize", name, 1 << 14)
    levels = _positive_int(index, "nlevels", name, 32)
    overlap = index.get("overlap", 0)
    if not isinstance(overlap, int) or not 0 <= overlap < tile:
        raise ScmlError(f"{name}: implausible overlap {overlap!r}")
    suffix = index.get("format", "jpg")
    if suffix not in ("jpg", "png"):
        raise ScmlError(f"{name}: tile format {suffix!r} is neither jpg nor png")
    sizes = _level_sizes(width, height, levels)
    counts = [math.ceil(w / tile) * math.ceil(h / tile) for w, h in sizes]
    offsets = index.get("offsets")
    expected = sum(counts) * stride + 1
    if not (isinstance(offsets, list) and len(offsets) == expected
            and all(isinstance(v, int) and not isinstance(v, bool) for v in offsets)
            and all(a <= b for a, b in zip(offsets, offsets[1:])) and offsets[0] >= 0):
        raise ScmlError(f"{name}: 'offsets' must be {expected} increasing byte offsets for {sum(counts)} tiles")
    inside(folder, blob_path)
    try:
        blob_size = blob_path.stat().st_size
    except FileNotFoundError:
        raise ScmlError(f"{blob_path}: missing tarzoom blob (the .tzi index needs its .tzb)") from None
    if offsets[-1] > blob_size:
        raise ScmlError(f"{blob_path}: {blob_size} bytes, but the index points up to byte {offsets[-1]} (truncated?)")
    firsts = [sum(counts[:level]) for level in range(levels)]

    def fetch(which: int, level: int, column: int, row: int) -> bytes:
        columns = math.ceil(sizes[level][0] / tile)
        position = (firsts[level] + row * columns + column) * stride + which
        with open(blob_path, "rb") as blob:
            blob.seek(offsets[position])
            return blob.read(offsets[position + 1] - offsets[position])

    tiles = TiledPlanes("itarzoom" if stride > 1 or "stride" in index else "tarzoom", tile, overlap, levels, suffix,
                        fetch, {k: v for k, v in index.items() if k != "offsets"})
    with open(blob_path, "rb") as blob:
        def decoded(column: int, row: int) -> np.ndarray:
            position = (firsts[-1] + row * math.ceil(width / tile) + column) * stride + plane
            blob.seek(offsets[position])
            return _decode(blob.read(offsets[position + 1] - offsets[position]), f"{blob_path} tile {column},{row}", None)
        return _assemble(width, height, tile, overlap, decoded, name), tiles


def read_relight(path: Path) -> RelightFolder:
    """Read a Relight web-format folder (or its ``info.json``); every plane decoded at full resolution."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    info_path = folder / "info.json"
    info = _read_json(info_path)
    width, height, kind, colorspace, nplanes = _check_info(info, str(info_path))
    suffix = "png" if info.get("format") == "png" else "jpg"
    count = math.ceil(nplanes / 3)
    size = (width, height)
    planes, jpegs, tiled = [], [], None
    if (folder / f"plane_0.{suffix}").is_file():
        layout = "image"
        for j in range(count):
            data = _read_bytes(inside(folder, folder / f"plane_{j}.{suffix}"))
            planes.append(_decode(data, str(folder / f"plane_{j}.{suffix}"), size))
            jpegs.append(data)
    elif (folder / "plane_0.dzi").is_file():
        layout = "deepzoom"
        read = [_deepzoom(folder / f"plane_{j}.dzi", size) for j in range(count)]
        planes = [texels for texels, _ in read]
        tiled = _per_plane([tiles for _, tiles in read])
    elif (folder / "plane_0.tzi").is_file():
        layout = "tarzoom"
        read = [_tarzoom(folder / f"plane_{j}.tzi", folder / f"plane_{j}.tzb", size) for j in range(count)]
        planes = [texels for texels, _ in read]
        tiled = _per_plane([tiles for _, tiles in read])
    elif (folder / "planes.tzi").is_file():
        layout = "itarzoom"
        index = _read_json(folder / "planes.tzi")
        stride = index.get("stride", count)
        if stride != count:
            raise ScmlError(f"{folder / 'planes.tzi'}: stride {stride!r} does not match {count} planes")
        read = [_tarzoom(folder / "planes.tzi", folder / "planes.tzb", size, j, stride) for j in range(count)]
        planes = [texels for texels, _ in read]
        tiled = read[0][1]
    else:
        raise ScmlError(f"{folder}: no coefficient planes (plane_0.{suffix}, plane_0.dzi, plane_0.tzi or planes.tzi)")
    basis = None
    if colorspace in ("mrgb", "mycc"):
        if isinstance(info.get("basis"), list):
            values = info["basis"]
            if not all(isinstance(v, int) and 0 <= v <= 255 for v in values):
                raise ScmlError(f"{info_path}: 'basis' must hold integers 0-255")
            basis = np.asarray(values, np.uint8)
        elif (folder / "materials.bin").is_file():
            basis = np.frombuffer(_read_bytes(inside(folder, folder / "materials.bin")), np.uint8)
        else:
            raise ScmlError(f"{folder}: {kind} with {colorspace} needs a basis ('basis' in info.json or materials.bin)")
        dimensions = len(info["lights"]) // 3 if kind == "rbf" else _positive_int(info, "resolution", str(info_path), 64) ** 2
        if basis.size != (nplanes + 1) * dimensions * 3:
            raise ScmlError(f"{folder}: basis has {basis.size} values, expected (nplanes + 1) · {dimensions} · 3 = "
                            f"{(nplanes + 1) * dimensions * 3}")
    return RelightFolder(folder, info, width, height, kind, colorspace, nplanes, layout, planes,
                         jpegs or [None] * count, basis, tiled)


def _per_plane(each: list[TiledPlanes]) -> TiledPlanes:
    """One :class:`TiledPlanes` for per-plane pyramids (``plane_j.dzi`` or ``plane_j.tzi``), which must agree."""
    first = each[0]
    for j, tiles in enumerate(each):
        if (tiles.tile_size, tiles.overlap, tiles.levels, tiles.suffix) != \
                (first.tile_size, first.overlap, first.levels, first.suffix):
            raise ScmlError(f"plane {j}'s pyramid ({tiles.tile_size} px tiles, overlap {tiles.overlap}, {tiles.levels} "
                            f"levels, {tiles.suffix}) differs from plane 0's")
    fetchers = [tiles.fetch for tiles in each]
    return TiledPlanes(first.layout, first.tile_size, first.overlap, first.levels, first.suffix,
                       lambda plane, level, column, row: fetchers[plane](0, level, column, row), first.index)


@dataclass
class RelightDEM:
    """A Relight DEM: elevation H×W (float64, Relight's length unit) and the cell size in the same unit."""

    width: int
    height: int
    elevation: np.ndarray
    cell_size: float
    header: dict


def is_dem(path: Path) -> bool:
    """True when the Relight folder (or its info.json) holds a DEM rather than coefficient planes."""
    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    return _read_json(folder / "info.json").get("type") == "dem"


def read_dem(path: Path) -> RelightDEM:
    """Read a DEM folder: elevation.png packs 16 bits as R·256 + G between info's min and max (inferred)."""
    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    info = _read_json(folder / "info.json")
    name = str(folder / "info.json")
    width, height = _positive_int(info, "width", name), _positive_int(info, "height", name)
    low, high, cell = info.get("min"), info.get("max"), info.get("cellsize")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (low, high, cell)) \
            or not cell > 0 or high < low:
        raise ScmlError(f"{name}: a DEM needs finite 'min' ≤ 'max' and a positive 'cellsize'")
    pixels = _decode(_read_bytes(inside(folder, folder / "elevation.png")), str(folder / "elevation.png"), (width, height)).astype(np.float64)
    elevation = low + (high - low) * (pixels[..., 0] * 256 + pixels[..., 1]) / 65535.0
    header = {key: info[key] for key in ("width", "height", "format", "type", "cellsize", "min", "max") if key in info}
    return RelightDEM(width, height, elevation, float(cell), header)
