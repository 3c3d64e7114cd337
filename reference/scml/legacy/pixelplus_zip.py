"""Import the pixel+ viewer's single-file ``.scml``: a zip archive of one JSON ``.scml`` entry and its plane images.

Facts from pixel+'s ``singleFileScml.js``: the viewer walks the zip's
central directory, takes the first entry whose name ends in ``.scml`` as
the JSON description and finds every image named in it at the first
entry's name (the archive's root folder) followed by the image's name.  It
reads entries as stored bytes.  Two generations of the JSON exist:

- **before version 1.0** (no ``"SCML Version"`` key): ``width``, ``height``,
  ``layout``; ``pld[0]`` with ``pld_wl_nor``, ``pld_wl_alb``, ``pld_wl_amb``;
  ``hsh[0]`` with ``hsh_plane_0``..``hsh_plane_3`` (a scale and a bias each:
  term k = scale · t / 255 + bias, as in the glTF-like JSON), ``hsh_nor``,
  ``hsh_amb``; ``ptm[0]`` with ``ptm_plane_0``, ``ptm_plane_1`` (scale and
  bias as three comma-separated numbers), ``ptm_plane_rgb``, ``ptm_nor``,
  ``ptm_amb`` (the LRGB layout of :func:`scml.legacy.pixelplus.lrgb_ptm_textures`);
  each entry a one-element list of ``{file, scale, bias}``.
- **version 1.0** (``"SCML Version": 1.0``): ``viewersettings``
  (``zrotation``), ``layout`` and ``side_0`` holding ``metadata`` (``width``,
  ``height``), ``pld`` (``wl_nor``, ``wl_alb``, ``wl_amb``; multispectral
  ``ir_nor``, ``r_nor``, ``g_nor``, ``b_nor``, ``uv_nor``, ``rgb_alb``,
  ``iruv_alb``, ``rgb_amb``, ``iruv_amb``), ``hsh`` and ``ptm`` (``plane_0``
  .. ``plane_5``, ``nor``, ``mean``) and ``rbf``; each ``{file, scale[3],
  bias[3]}`` with value = scale_c · (t / 255 − bias_c) per channel.  The HSH
  and PTM planes are laid out as Relight's: plane j holds term j of R, G, B
  (HSH: pixel+ uses planes 0..3, a first-order HSH; PTM: the six terms 1, lu,
  lv, lu², lu·lv, lv²).

Entries are read with bounded sizes; entry names that are absolute or
contain ``..`` and symbolic links make the whole file refused.
"""
from __future__ import annotations

import json
import stat
import warnings
import zipfile
import zlib
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import ScmlError, ScmlWarning
from ..gltf.encode import MapData
from ..models import HSHModel, LambertianModel, PTMModel
from .importer import RELIGHT_PTM_TO_SPEC
from .pixelplus import (MAX_JSON, ZIP_MODEL_PRIORITY, Content, Texture, coefficients_and_planes, colour_map,
                        dublin_core_fields, first, image_texels, lrgb_ptm_textures, number, numbers, viewer_light,
                        write_content)
from .pld_convert import SPECTRAL_BANDS

MAX_ENTRIES = 65535
MAX_SIDE = 16384
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
# General-purpose flag bits of a zip entry (APPNOTE 4.4.4).
ENCRYPTED, PATCHED_DATA, STRONG_ENCRYPTION = 1 << 0, 1 << 5, 1 << 6
SPECTRAL_NORMALS = ("ir_nor", "r_nor", "g_nor", "b_nor", "uv_nor")  # in SPECTRAL_BANDS order
# The packed colour textures of a multispectral side: R, G, B in one, IR and UV in the first two channels of the
# other (as the PLD ALBZ/ALZ2 blocks pack them; pixel+ passes these textures to its shaders without saying so).
SPECTRAL_COLOURS = {"rgb": (1, 2, 3), "iruv": (0, 4)}


def is_pixelplus_zip(path: Path) -> bool:
    """True when ``path`` starts as a zip archive does (pixel+'s single-file ``.scml``)."""
    try:
        with open(path, "rb") as stream:
            return stream.read(4) in ZIP_MAGIC
    except OSError:
        return False


def _unsafe(entry: str) -> bool:
    path = PurePosixPath(entry)
    return (not entry or "\\" in entry or "\x00" in entry or entry.startswith("/") or ":" in path.parts[0]
            or any(part == ".." for part in path.parts))


class ZipImages:
    """The entries of a pixel+ ``.scml`` zip, checked before anything is read; ``read`` gives one entry's bytes."""

    def __init__(self, source: Path, name: str):
        self.name = name
        try:
            self.archive = zipfile.ZipFile(source)
            infos = self.archive.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, NotImplementedError) as error:
            raise ScmlError(f"{name}: not a readable zip archive ({str(error)[:80]})") from None
        except OSError as error:
            raise ScmlError(f"{name}: cannot read ({error.strerror or error})") from None
        if len(infos) > MAX_ENTRIES:
            raise ScmlError(f"{name}: {len(infos)} zip entries, more than the {MAX_ENTRIES} a .scml may hold")
        self.entries: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            if _unsafe(info.filename):
                raise ScmlError(f"{name}: zip entry {info.filename[:80]!r} leads outside the archive; nothing was read")
            if stat.S_ISLNK(info.external_attr >> 16):
                raise ScmlError(f"{name}: zip entry {info.filename[:80]!r} is a symbolic link; nothing was read")
            if info.filename in self.entries:
                raise ScmlError(f"{name}: two zip entries are named {info.filename[:80]!r}")
            self.entries[info.filename] = info
        if not infos:
            raise ScmlError(f"{name}: the zip archive is empty")
        # pixel+ prefixes every image name with the first entry's name: the archive's root folder.
        self.root = infos[0].filename if infos[0].is_dir() else ""
        self.description = next((info for info in infos if info.filename.lower().endswith(".scml")
                                 and not info.is_dir()), None)

    def close(self) -> None:
        self.archive.close()

    def read_entry(self, info: zipfile.ZipInfo, what: str, limit: int) -> bytes:
        """The bytes of one entry, at most ``limit`` of them; sizes that lie or a damaged stream give one line."""
        label = f"{what} {info.filename[:80]!r}"
        # Refused here, in one line: zipfile cannot read these entries and would fail only once one is opened.
        if info.flag_bits & PATCHED_DATA:
            raise ScmlError(f"{self.name}: {label} is patched data (zip flag bit 5), which is not read")
        if info.flag_bits & STRONG_ENCRYPTION:
            raise ScmlError(f"{self.name}: {label} uses strong encryption (zip flag bit 6), which is not read")
        if info.flag_bits & ENCRYPTED:
            raise ScmlError(f"{self.name}: {label} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ScmlError(f"{self.name}: {label} uses zip compression method {info.compress_type} "
                            f"(stored and deflate are read)")
        if info.file_size > limit:
            raise ScmlError(f"{self.name}: {label} declares {info.file_size} bytes, more than the {limit} it may hold")
        try:
            with self.archive.open(info) as stream:
                data = stream.read(limit + 1)
        except (zipfile.BadZipFile, EOFError, zlib.error, ValueError, RuntimeError) as error:
            raise ScmlError(f"{self.name}: {label} is damaged ({str(error)[:80]})") from None
        except OSError as error:
            raise ScmlError(f"{self.name}: cannot read {label} ({error.strerror or error})") from None
        if len(data) != info.file_size:
            raise ScmlError(f"{self.name}: {label} holds {len(data)} bytes, not the {info.file_size} it declares")
        return data

    def read(self, relative: str, what: str, limit: int) -> bytes:
        """The bytes of the image pixel+ finds for ``relative`` (the root folder's name, then ``relative``)."""
        if _unsafe(relative):
            raise ScmlError(f"{self.name}: {what} {relative[:80]!r} leads outside the archive; it is not read")
        folder = str(PurePosixPath(self.description.filename).parent)
        for candidate in (self.root + relative, relative, f"{folder}/{relative}"):
            info = self.entries.get(candidate)
            if info is not None and not info.is_dir():
                return self.read_entry(info, what, limit)
        raise ScmlError(f"{self.name}: {what} {relative[:80]!r} is not in the archive")


def _entry(owner: dict, key: str, name: str, listed: bool) -> dict | None:
    """A plane description: ``[{file, scale, bias}]`` before version 1.0, ``{file, scale, bias}`` from 1.0."""
    value = first(owner, key, name) if listed else owner.get(key)
    if value is not None and not isinstance(value, dict):
        raise ScmlError(f"{name}: '{key}' must be an object with file, scale and bias")
    return value


def _size(value, name: str, what: str) -> int:
    size = number(value, name, what)
    if size != int(size) or not 0 < size <= MAX_SIDE:
        raise ScmlError(f"{name}: {what} must be a whole number of pixels from 1 to {MAX_SIDE}, not {value!r}")
    return int(size)


class _Reader:
    """Reads the planes and maps of one description into a :class:`Content`."""

    def __init__(self, images: ZipImages, width: int, height: int, name: str):
        self.images, self.name = images, name
        self.content = Content(width, height)

    def texels(self, entry: dict, what: str) -> tuple[bytes, np.ndarray]:
        return image_texels(self.images.read, entry.get("file"), self.content.width, self.content.height, self.name, what)

    def plain_map(self, semantic: str, entry: dict | None, what: str) -> None:
        """A map of pixel+'s fixed reading (normals 2 (t / 255 − 0.5), colours t / 255): the texels are kept."""
        if entry is not None:
            scale, bias = ([2.0] * 3, [0.5] * 3) if semantic == "normal" else ([1.0] * 3, [0.0] * 3)
            self.content.add_map(colour_map(semantic, self.texels(entry, what)[1], scale, bias, self.name, what),
                                 self.name, what)

    def scaled_map(self, semantic: str, entry: dict | None, what: str) -> None:
        """A version-1.0 map: value = scale_c · (t / 255 − bias_c)."""
        if entry is not None:
            scale = numbers(entry.get("scale"), 3, self.name, f"{what} scale")
            bias = numbers(entry.get("bias"), 3, self.name, f"{what} bias")
            self.content.add_map(colour_map(semantic, self.texels(entry, what)[1], scale, bias, self.name, what),
                                 self.name, what)

    def relight_planes(self, owner: dict, what: str, terms: list) -> tuple[np.ndarray, list]:
        """Planes ``plane_j`` for j in ``terms``: channel c of plane j is coefficient ``terms[j] + n · c``."""
        count = len(terms)
        textures = []
        for j, term in enumerate(terms):
            entry = _entry(owner, f"plane_{j}", self.name, listed=False)
            if entry is None:
                raise ScmlError(f"{self.name}: {what} lacks plane_{j}")
            scale = numbers(entry.get("scale"), 3, self.name, f"{what} plane_{j} scale")
            bias = numbers(entry.get("bias"), 3, self.name, f"{what} plane_{j} bias")
            textures.append(Texture(*self.texels(entry, f"{what} plane_{j}"),
                                    [(count * c + term, -scale[c] * bias[c], scale[c]) for c in range(3)]))
        return coefficients_and_planes(textures, self.content.width, self.content.height, 3 * count)


def _before_one(data: dict, images: ZipImages, name: str) -> tuple[Content, dict]:
    width, height = _size(data.get("width"), name, "width"), _size(data.get("height"), name, "height")
    reader = _Reader(images, width, height, name)
    content = reader.content
    pld, hsh, ptm = first(data, "pld", name), first(data, "hsh", name), first(data, "ptm", name)
    if pld:
        reader.plain_map("normal", _entry(pld, "pld_wl_nor", name, True), "pld_wl_nor")
        reader.plain_map("albedo", _entry(pld, "pld_wl_alb", name, True), "pld_wl_alb")
        reader.plain_map("ambient", _entry(pld, "pld_wl_amb", name, True), "pld_wl_amb")
    if hsh:
        textures = []
        for k in range(4):
            key = f"hsh_plane_{k}"
            entry = _entry(hsh, key, name, True)
            if entry is None:
                raise ScmlError(f"{name}: hsh[0] lacks {key}")
            scale, bias = number(entry.get("scale"), name, f"{key} scale"), number(entry.get("bias"), name, f"{key} bias")
            textures.append(Texture(*reader.texels(entry, key), [(4 * c + k, bias, scale) for c in range(3)]))
        vector, content.stored["hsh1"] = coefficients_and_planes(textures, width, height, 12)
        content.models["hsh1"] = HSHModel(vector.reshape(height, width, 3, 4), 1, "srgb")
        reader.plain_map("normal", _entry(hsh, "hsh_nor", name, True), "hsh_nor")
        reader.plain_map("ambient", _entry(hsh, "hsh_amb", name, True), "hsh_amb")
    if ptm:
        planes = []
        for key in ("ptm_plane_0", "ptm_plane_1", "ptm_plane_rgb"):
            entry = _entry(ptm, key, name, True)
            if entry is None:
                raise ScmlError(f"{name}: ptm[0] lacks {key}")
            scaled = key != "ptm_plane_rgb"
            planes.append((*reader.texels(entry, key),
                           numbers(entry.get("scale"), 3, name, f"{key} scale") if scaled else None,
                           numbers(entry.get("bias"), 3, name, f"{key} bias") if scaled else None))
        vector, content.stored["ptm"] = coefficients_and_planes(lrgb_ptm_textures(planes, name), width, height, 9)
        content.models["ptm"] = PTMModel(vector, "lrgb", "srgb")
        reader.plain_map("normal", _entry(ptm, "ptm_nor", name, True), "ptm_nor")
        reader.plain_map("ambient", _entry(ptm, "ptm_amb", name, True), "ptm_amb")
    if data.get("rbf") is not None:
        warnings.warn(f"{name}: the rbf planes are not imported (pixel+ does not read them in this version either)",
                      ScmlWarning, stacklevel=2)
    return content, viewer_light(first(data, "shaderConfig", name), name)


def _multispectral(reader: _Reader, pld: dict) -> None:
    """Five one-channel bands IR, R, G, B, UV: one normal map each, albedo and ambient packed in two textures each."""
    content, name = reader.content, reader.name
    for band, key in enumerate(SPECTRAL_NORMALS):
        entry = _entry(pld, key, name, listed=False)
        if entry is None:
            raise ScmlError(f"{name}: the multispectral pld lacks {key}")
        scale = numbers(entry.get("scale"), 3, name, f"{key} scale")
        bias = numbers(entry.get("bias"), 3, name, f"{key} bias")
        built = colour_map("normal", reader.texels(entry, key)[1], scale, bias, name, key)
        built.band = band
        content.maps.append(built)
    for semantic, suffix in (("albedo", "alb"), ("ambient", "amb")):
        for packing, bands in SPECTRAL_COLOURS.items():
            key = f"{packing}_{suffix}"
            entry = _entry(pld, key, name, listed=False)
            if entry is None:
                raise ScmlError(f"{name}: the multispectral pld lacks {key}")
            scale = numbers(entry.get("scale"), 3, name, f"{key} scale")
            bias = numbers(entry.get("bias"), 3, name, f"{key} bias")
            packed = colour_map(semantic, reader.texels(entry, key)[1], scale, bias, name, key)
            for channel, band in enumerate(bands):
                content.maps.append(MapData(semantic, packed.method, None, band=band, processing=0,
                                            texels=np.ascontiguousarray(packed.texels[..., channel:channel + 1])))
    for band, label in enumerate(SPECTRAL_BANDS):
        content.models[f"ps_{label}"] = LambertianModel(None, None)
        content.model_bands[f"ps_{label}"] = band
    if any(pld.get(f"{b}_depth") for b in ("ir", "r", "g", "b", "uv")):
        warnings.warn(f"{name}: the depth maps are not imported: pixel+ states neither their unit nor their scale",
                      ScmlWarning, stacklevel=3)


def _version_one(data: dict, images: ZipImages, name: str) -> tuple[Content, dict | None]:
    side = data.get("side_0")
    if not isinstance(side, dict) or not isinstance(side.get("metadata"), dict):
        raise ScmlError(f"{name}: an SCML 1.0 description needs side_0 with its metadata (width, height)")
    extra = sorted(k for k in data if k.startswith("side_") and k != "side_0")
    if extra:
        warnings.warn(f"{name}: {', '.join(extra)} are not imported (pixel+ shows side_0 only)", ScmlWarning, stacklevel=2)
    metadata = side["metadata"]
    width, height = _size(metadata.get("width"), name, "width"), _size(metadata.get("height"), name, "height")
    reader = _Reader(images, width, height, name)
    content = reader.content
    pld, hsh, ptm = (side.get(k) for k in ("pld", "hsh", "ptm"))
    for key, value in (("pld", pld), ("hsh", hsh), ("ptm", ptm)):
        if value is not None and not isinstance(value, dict):
            raise ScmlError(f"{name}: side_0.{key} must be an object")
    if pld and pld.get("r_nor") is not None:
        if hsh or ptm:
            raise ScmlError(f"{name}: a multispectral pld beside hsh or ptm planes has no EXT_scml layout here "
                            f"(one-channel bands and a colour model in one view); nothing was written")
        _multispectral(reader, pld)
    elif pld:
        reader.scaled_map("normal", _entry(pld, "wl_nor", name, False), "wl_nor")
        reader.scaled_map("albedo", _entry(pld, "wl_alb", name, False), "wl_alb")
        reader.scaled_map("ambient", _entry(pld, "wl_amb", name, False), "wl_amb")
        if pld.get("wl_depth"):
            warnings.warn(f"{name}: wl_depth is not imported: pixel+ states neither its unit nor its scale",
                          ScmlWarning, stacklevel=2)
    if hsh:
        vector, content.stored["hsh1"] = reader.relight_planes(hsh, "hsh", [0, 1, 2, 3])
        content.models["hsh1"] = HSHModel(vector.reshape(height, width, 3, 4), 1, "srgb")
        unused = [k for k in ("plane_4", "plane_5") if k in hsh]
        if unused:
            warnings.warn(f"{name}: hsh {' and '.join(unused)} are not imported (pixel+ relights with planes 0-3, "
                          f"a first-order HSH)", ScmlWarning, stacklevel=2)
        reader.scaled_map("normal", _entry(hsh, "nor", name, False), "hsh nor")
        reader.scaled_map("ambient", _entry(hsh, "mean", name, False), "hsh mean")
    if ptm:
        vector, content.stored["ptm"] = reader.relight_planes(ptm, "ptm", list(RELIGHT_PTM_TO_SPEC))
        content.models["ptm"] = PTMModel(vector.reshape(height, width, 3, 6), "rgb", "srgb")
        reader.scaled_map("normal", _entry(ptm, "nor", name, False), "ptm nor")
        reader.scaled_map("ambient", _entry(ptm, "mean", name, False), "ptm mean")
    if side.get("rbf") is not None:
        if not (content.maps or content.models):
            raise ScmlError(f"{name}: the file holds only rbf planes, which are not imported yet; nothing was written")
        warnings.warn(f"{name}: the rbf planes are not imported yet", ScmlWarning, stacklevel=2)
    settings = data.get("viewersettings")
    if isinstance(settings, dict) and settings.get("zrotation") not in (None, "", 0, "0"):
        warnings.warn(f"{name}: viewersettings.zrotation {settings['zrotation']!r} is kept in the import step only "
                      f"(EXT_scml viewer settings have no rotation)", ScmlWarning, stacklevel=2)
    return content, None


def import_pixelplus_zip(source: Path, output: Path) -> list[Path]:
    """Convert a pixel+ single-file ``.scml`` zip to ``output`` (.gltf or .glb); returns the files written."""
    source = Path(source)
    name = source.name
    images = ZipImages(source, name)
    try:
        if images.description is None:
            raise ScmlError(f"{name}: the zip holds no .scml description entry")
        raw = images.read_entry(images.description, "description", MAX_JSON)
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as error:
            raise ScmlError(f"{name}: the description {images.description.filename[:80]!r} is not JSON "
                            f"({str(error)[:80]})") from None
        if not isinstance(data, dict):
            raise ScmlError(f"{name}: the description is not a JSON object")
        layout = data.get("layout", "image")
        if layout != "image":
            raise ScmlError(f"{name}: layout {layout!r} is not read (only 'image'; pixel+'s deepzoom tiles inside the "
                            f"zip are not supported yet); nothing was written")
        version = data.get("SCML Version")
        if version is None:
            content, viewer = _before_one(data, images, name)
            kind = "pixel+ single-file .scml, before version 1.0"
        elif number(version, name, "SCML Version") == 1.0:
            content, viewer = _version_one(data, images, name)
            kind = "pixel+ single-file .scml 1.0"
        else:
            raise ScmlError(f"{name}: SCML Version {version!r} is not one pixel+ reads (1.0)")
        header = {"description": images.description.filename, "root": images.root, "entries": len(images.entries),
                  **{k: v for k, v in data.items()}}
        fields = dublin_core_fields(first(data, "Metadata", name) or {})
        bands = [{"name": label, "channels": 1} for label in SPECTRAL_BANDS] if content.model_bands else None
        return write_content(content, output, name, kind, header, fields, viewer, ZIP_MODEL_PRIORITY, bands=bands)
    finally:
        images.close()
