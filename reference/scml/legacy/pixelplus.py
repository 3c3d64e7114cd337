"""Import the pixel+ viewer's glTF-like JSON (KU Leuven): PLD maps, first-order HSH, LRGB PTM, its viewer settings.

The file is plain JSON without glTF structure (pixel+'s ``loadFileGLTF``):
``width``, ``height``, ``Metadata[0]`` (``Original Filename``,
``Publication``, ``Description``, ``Notes``), ``pld[0]`` (``normalTex``,
``albTex``, ``depthTex``), ``hsh[0]`` (``hshCoef0``..``hshCoef3``, each
``[{path, scale, bias}]``, and ``normalTex``), ``ptm[0]`` (``ptmCoef0``,
``ptmCoef1``, ``ptmCoefRGB``, each ``[{path, scale, bias}]`` with three
comma-separated numbers, and ``normalTex``) and ``shaderConfig[0]``
(``lightDirection0`` as "x y z", ``shader``, ``param0``, ``param1``).
Facts from pixel+'s shaders: HSH term k of every colour channel is
``scale_k · t / 255 + bias_k`` of texture k; the PTM luminance terms are
``scale · (t − bias)`` in byte units, read from the B, G, R channels of
``ptmCoef0`` (lu², lv², lu·lv) and ``ptmCoef1`` (lu, lv, 1), the colour is
``ptmCoefRGB / 255``; normals are ``2 (t / 255 − 0.5)``.  Image paths
resolve inside the JSON's folder only.  The single-file ``.scml`` zip of
pixel+ is read by :mod:`scml.legacy.pixelplus_zip` with the pieces here.
"""
from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from .. import __version__
from ..dublin_core import dublin_core_packet
from ..errors import ScmlError, ScmlWarning
from ..gltf.encode import MapData, StoredPlane, ViewContent, write_file
from ..imageio import decode_image, encode_png
from ..models import HSHModel, LambertianModel, PTMModel

MAX_JSON = 1 << 24
MAX_IMAGE = 1 << 30
# The single-file .scml opens in pixel+'s default program for pld, else ptm, else hsh; the glTF-like JSON names a
# program number instead, whose meaning is not stated, so there the richest model is shown first.
ZIP_MODEL_PRIORITY = ("ps", "ptm", "hsh1")
JSON_MODEL_PRIORITY = ("hsh1", "ptm", "ps")


def is_pixelplus(path: Path) -> bool:
    """True for a pixel+ glTF-like JSON: an object with ``pld``, ``hsh`` or ``ptm`` and no glTF ``asset``."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(MAX_JSON + 1)
        data = json.loads(head) if len(head) <= MAX_JSON else None
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "asset" not in data and any(k in data for k in ("pld", "hsh", "ptm"))


def first(data: dict, key: str, name: str):
    """``data[key][0]`` for pixel+'s one-element lists (None when absent); a one-line error for another shape."""
    value = data.get(key)
    if value is None:
        return None
    if not isinstance(value, list) or not value or not isinstance(value[0], dict):
        raise ScmlError(f"{name}: '{key}' must be a list holding one object")
    return value[0]


def folder_reader(folder: Path, name: str):
    """A reader of image bytes named relative to ``folder``; a name leading outside it (symlinks too) is refused."""
    root = folder.resolve()

    def read(relative: str, what: str, limit: int) -> bytes:
        path = (folder / relative).resolve()  # resolves symlinks too
        if root not in path.parents:
            raise ScmlError(f"{name}: {what} {relative!r} lies outside the file's folder; it is not read")
        try:
            if path.stat().st_size > limit:
                raise ScmlError(f"{name}: {what} {relative!r} is larger than {limit} bytes")
            return path.read_bytes()
        except OSError as error:
            raise ScmlError(f"{name}: cannot read {what} {relative!r} ({error.strerror})") from None
    return read


def image_limit(width: int, height: int) -> int:
    """Largest plausible encoded size in bytes of one width × height image (16-bit RGBA PNG stored raw, plus slack)."""
    return min(MAX_IMAGE, 8 * width * height + height + (1 << 20))


def image_texels(read, relative, width: int, height: int, name: str, what: str) -> tuple[bytes, np.ndarray]:
    """(file bytes, 8-bit texels H×W×3) of an image named in the file; ``read(relative, what, limit)`` gives its bytes.

    The size in the image header is checked before any pixel is decoded, so
    a small file declaring a huge image costs nothing.
    """
    if not isinstance(relative, str) or not relative or "://" in relative:
        raise ScmlError(f"{name}: {what} must be a relative file path, not {relative!r}")
    data = read(relative, what, image_limit(width, height))
    try:
        with Image.open(io.BytesIO(data)) as image:
            size = image.size
        if size != (width, height):
            raise ScmlError(f"{name}: {what} {relative!r} is {size[0]}x{size[1]}; {width}x{height} was expected")
        texels = decode_image(data)
    except ScmlError:
        raise
    except Exception as error:  # noqa: BLE001 - any decoder failure is the file's problem
        raise ScmlError(f"{name}: {what} {relative!r} is not a readable image ({str(error)[:80]})") from None
    if texels.shape[:2] != (height, width) or texels.dtype != np.uint8:
        raise ScmlError(f"{name}: {what} {relative!r} is {texels.shape[1]}x{texels.shape[0]} "
                        f"({texels.dtype}); {width}x{height} 8-bit was expected")
    return data, texels[..., :3] if texels.shape[2] >= 3 else np.repeat(texels[..., :1], 3, axis=-1)


def number(value, name: str, what: str) -> float:
    """A finite float from a JSON number or numeric string; a one-line error otherwise."""
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise ScmlError(f"{name}: {what} is not a number: {value!r}") from None
    if not np.isfinite(result):
        raise ScmlError(f"{name}: {what} is not finite")
    return result


def numbers(value, count: int, name: str, what: str) -> list:
    """``count`` finite floats from a list or a comma-separated string (pixel+ writes both)."""
    items = value.split(",") if isinstance(value, str) else value
    if not isinstance(items, list) or len(items) < count:
        raise ScmlError(f"{name}: {what} must hold {count} numbers, not {value!r}")
    return [number(item, name, what) for item in items[:count]]


@dataclass
class Texture:
    """One coefficient image: its bytes and texels, and per channel R, G, B the coefficient index, offset and scale
    (value = offset + scale · t / 255, SCML-QUANT-1)."""

    data: bytes
    texels: np.ndarray
    channels: list  # [(index, offset, scale)] for R, G, B


def coefficients_and_planes(textures: list, width: int, height: int, count: int) -> tuple[np.ndarray, list]:
    """The H×W×count float32 coefficient vector and the stored planes that hold it (source JPEG bytes kept when
    usable, otherwise the texels as PNG: both exact)."""
    from .importer import _jpeg_keepable
    vector = np.empty((height, width, count), np.float32)
    planes = []
    for texture in textures:
        for c, (index, offset, scale) in enumerate(texture.channels):
            vector[..., index] = np.float32(offset) + np.float32(scale) * (texture.texels[..., c].astype(np.float32) / 255)
        keep = _jpeg_keepable(texture.data)
        planes.append(StoredPlane(texture.data if keep else encode_png(np.ascontiguousarray(texture.texels)),
                                  "image/jpeg" if keep else "image/png", [ch[0] for ch in texture.channels],
                                  [ch[1] for ch in texture.channels], [ch[2] for ch in texture.channels]))
    return vector, planes


def lrgb_ptm_textures(planes: list, name: str) -> list:
    """pixel+'s LRGB PTM: [(bytes, texels, scale[3], bias[3])] of coefficient textures 0 and 1 and the colour texture.

    pixel+ swaps B and R: channel B, G, R of texture 0 holds a0, a1, a2 (lu²,
    lv², lu·lv) and of texture 1 a3, a4, a5 (lu, lv, 1), each a_k = scale_k ·
    (t − bias_k) in byte units with scale/bias listed in B, G, R order; the
    spec's coefficient is a_k / 255 (as for a PTM file).  The colour texture
    is R, G, B / 255 (pixel+ applies no scale or bias to it).
    """
    textures = []
    for j, (data, texels, scale, bias) in enumerate(planes[:2]):
        channels = [(3 * j + 2 - c, -scale[2 - c] * bias[2 - c] / 255.0, scale[2 - c]) for c in range(3)]
        textures.append(Texture(data, texels, channels))
    data, texels = planes[2][:2]
    textures.append(Texture(data, texels, [(6 + c, 0.0, 1.0) for c in range(3)]))
    return textures


def colour_map(semantic: str, texels: np.ndarray, scale: list, bias: list, name: str, what: str) -> MapData:
    """A normal, albedo or ambient map of 8-bit texels read as scale_c · (t / 255 − bias_c).

    The values pixel+ itself assumes (normals 2, 0.5; colours 1, 0) keep the
    texels exactly; any other scale or bias is applied and the map
    re-quantised, with a warning.
    """
    identity = ([2.0] * 3, [0.5] * 3) if semantic == "normal" else ([1.0] * 3, [0.0] * 3)
    if (list(scale), list(bias)) == identity:
        return MapData(semantic, "imported", None, processing=0, texels=np.ascontiguousarray(texels))
    warnings.warn(f"{name}: {what} has scale {scale} and bias {bias}; the map is re-quantised, not kept exactly",
                  ScmlWarning, stacklevel=3)
    values = np.float32(scale) * (texels.astype(np.float32) / 255 - np.float32(bias))
    if semantic == "normal":
        length = np.linalg.norm(values, axis=-1, keepdims=True)
        values = np.where(length > 1e-6, values / np.maximum(length, 1e-6), np.float32([0, 0, 1]))
        return MapData(semantic, "imported", None, processing=0,
                       texels=np.rint((values + 1) * 127.5).clip(0, 255).astype(np.uint8))
    return MapData(semantic, "imported", None, processing=0,
                   texels=np.rint(values * 255).clip(0, 255).astype(np.uint8))


def viewer_light(config: dict | None, name: str) -> dict | None:
    """The initial light of pixel+'s shader configuration (its style numbers have no stated meaning, see the docs)."""
    if not config or not isinstance(config.get("lightDirection0"), str):
        return None
    try:
        light = np.array([float(v) for v in config["lightDirection0"].split()[:3]])
    except ValueError:
        raise ScmlError(f"{name}: shaderConfig lightDirection0 is not three numbers") from None
    if light.shape != (3,) or not np.all(np.isfinite(light)) or light[2] <= 0 or np.linalg.norm(light) < 1e-9:
        warnings.warn(f"{name}: the initial light {config['lightDirection0']!r} is not above the object; not kept",
                      ScmlWarning, stacklevel=2)
        return None
    return {"lights": [[round(float(v), 6) for v in light / np.linalg.norm(light)]]}


def dublin_core_fields(metadata: dict) -> dict:
    """pixel+'s ``Metadata`` fields as Dublin Core terms."""
    fields = {"source": metadata.get("Original Filename"), "relation": metadata.get("Publication"),
              "description": "\n\n".join(str(metadata[k]) for k in ("Description", "Notes") if metadata.get(k))}
    return {k: str(v) for k, v in fields.items() if v}


@dataclass
class Content:
    """What a pixel+ file holds, in the spec's terms, ready to write."""

    width: int
    height: int
    maps: list = field(default_factory=list)
    models: dict = field(default_factory=dict)
    stored: dict = field(default_factory=dict)
    model_bands: dict = field(default_factory=dict)  # model id -> band index, for multispectral content

    def add_map(self, built: MapData, name: str, what: str) -> None:
        """Keep the first map of each semantic (pixel+ shows one normal and one colour source at a time)."""
        if any(m.semantic == built.semantic for m in self.maps):
            warnings.warn(f"{name}: {what} is a second {built.semantic} map; only the first is imported",
                          ScmlWarning, stacklevel=2)
            return
        self.maps.append(built)


def write_content(content: Content, output: Path, name: str, source_format: str, header: dict,
                  fields: dict, viewer: dict | None, priority: tuple, bands: list | None = None) -> list[Path]:
    """Write ``content`` as one view; the viewer shows the first model of ``priority`` the file has."""
    if not content.model_bands and {m.semantic for m in content.maps} >= {"normal", "albedo"}:
        content.models = {"ps": LambertianModel(None, None), **content.models}  # the maps hold the data
    if not content.maps and not content.models:
        raise ScmlError(f"{name}: the file names no pld, hsh or ptm images to import")
    processing = [{"software": "scml", "version": __version__, "operation": "import",
                   "source": f"{name} ({source_format})", "parameters": header}]
    view = ViewContent(content.width, content.height, models=content.models, maps=content.maps,
                       processing={m: 0 for m in content.models}, stored=content.stored, model_bands=content.model_bands)
    if content.models:
        viewer = dict(viewer or {})
        viewer["model"] = next((m for m in priority if m in content.models), next(iter(content.models)))
    return write_file(Path(output), [view], processing=processing, viewer=viewer or None, bands=bands,
                      metadata=dublin_core_packet(fields) if fields else None)


def _json_plane(entry: dict | None, key: str, read, width: int, height: int, name: str) -> tuple:
    if entry is None:
        raise ScmlError(f"{name}: {key} is missing")
    data, texels = image_texels(read, entry.get("path"), width, height, name, key)
    return data, texels


def import_pixelplus(source: Path, output: Path) -> list[Path]:
    """Convert a pixel+ glTF-like JSON with its images to ``output`` (.gltf or .glb); returns the files written."""
    source = Path(source)
    name = source.name
    try:
        data = json.loads(source.read_bytes()[:MAX_JSON + 1])
    except (OSError, ValueError) as error:
        raise ScmlError(f"{name}: cannot read the pixel+ JSON ({error})") from None
    if not isinstance(data, dict):
        raise ScmlError(f"{name}: a pixel+ file is a JSON object")
    width, height = data.get("width"), data.get("height")
    try:
        width, height = int(width), int(height)
    except (TypeError, ValueError):
        raise ScmlError(f"{name}: width and height must be integers, not {width!r} x {height!r}") from None
    if not (0 < width <= 16384 and 0 < height <= 16384):
        raise ScmlError(f"{name}: unsupported size {width}x{height}")
    read = folder_reader(source.parent, name)
    pld, hsh, ptm = first(data, "pld", name), first(data, "hsh", name), first(data, "ptm", name)
    content = Content(width, height)
    for owner, key in ((pld, "normalTex"), (hsh, "normalTex"), (ptm, "normalTex")):
        if owner and owner.get(key):
            _, texels = image_texels(read, owner[key], width, height, name, key)
            content.add_map(MapData("normal", "imported", None, processing=0, texels=np.ascontiguousarray(texels)),
                            name, key)
    if pld and pld.get("albTex"):
        _, texels = image_texels(read, pld["albTex"], width, height, name, "albTex")
        content.add_map(MapData("albedo", "imported", None, processing=0, texels=np.ascontiguousarray(texels)),
                        name, "albTex")
    if pld and pld.get("depthTex"):
        warnings.warn(f"{name}: depthTex is not imported: pixel+ states neither its unit nor its scale",
                      ScmlWarning, stacklevel=2)
    if hsh:
        textures = []
        for k in range(4):
            entry = first(hsh, f"hshCoef{k}", name)
            plane = _json_plane(entry, f"hshCoef{k}", read, width, height, name)
            scale = number(entry.get("scale"), name, f"hshCoef{k} scale")
            bias = number(entry.get("bias"), name, f"hshCoef{k} bias")
            textures.append(Texture(*plane, [(4 * c + k, bias, scale) for c in range(3)]))
        vector, content.stored["hsh1"] = coefficients_and_planes(textures, width, height, 12)
        content.models["hsh1"] = HSHModel(vector.reshape(height, width, 3, 4), 1, "srgb")
    if ptm:
        planes = []
        for key in ("ptmCoef0", "ptmCoef1", "ptmCoefRGB"):
            entry = first(ptm, key, name)
            plane = _json_plane(entry, key, read, width, height, name)
            if key == "ptmCoefRGB":
                planes.append((*plane, None, None))
            else:
                planes.append((*plane, numbers(entry.get("scale"), 3, name, f"{key} scale"),
                               numbers(entry.get("bias"), 3, name, f"{key} bias")))
        vector, content.stored["ptm"] = coefficients_and_planes(lrgb_ptm_textures(planes, name), width, height, 9)
        content.models["ptm"] = PTMModel(vector, "lrgb", "srgb")
    header = {key: data[key] for key in ("width", "height", "Metadata", "pld", "hsh", "ptm", "shaderConfig") if key in data}
    return write_content(content, output, name, "pixel+ glTF-like JSON", header,
                         dublin_core_fields(first(data, "Metadata", name) or {}),
                         viewer_light(first(data, "shaderConfig", name), name), JSON_MODEL_PRIORITY)
