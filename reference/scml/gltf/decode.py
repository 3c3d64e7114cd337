"""Read EXT_scml files (.gltf or .glb) into model objects and maps, as the specification says.

This module reads the JSON and images itself (it never calls the encoder):
unknown model types, colour models and map semantics are ignored
(SCML-COMPAT-1, -2); URIs are resolved inside the file's folder only, never
fetched from the network (SCML-ACQ-2).
"""
from __future__ import annotations

import base64
import json
import struct
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bases import linear_to_srgb, srgb_to_linear, unit
from ..errors import ScmlError
from ..imageio import decode_image
from ..models import BilinearModel, HSHModel, LambertianModel, PTMModel, RBFModel, _normalise_field
from .quantize import dequantize

SUPPORTED_MAJOR = 0
GLB_MAGIC = 0x46546C67


@dataclass
class DecodedMap:
    """A decoded map: values after offset and scale (H×W×C float32), before any transfer function."""

    semantic: str
    method: str
    band: int
    values: np.ndarray
    transfer: str = "srgb"
    unit: str | None = None

    def linear(self) -> np.ndarray:
        """Linear values: the sRGB EOTF applied for albedo/ambient maps whose transfer is ``srgb``."""
        if self.semantic in ("albedo", "ambient") and self.transfer == "srgb":
            return srgb_to_linear(self.values).astype(np.float32)
        return self.values


@dataclass
class FallbackModel:
    """The core material's base colour, what a decoder shows when no model is supported (SCML-COMPAT-4, -7).

    ``linear`` is factor × EOTF(texel), H×W×3; the output is its sRGB encoding
    and does not depend on the light.
    """

    linear: np.ndarray
    signal: str = "srgb"

    def relight(self, direction) -> np.ndarray:
        """sRGB-encoded base colour H×W×3 in [0, 1] (the light is not used)."""
        return linear_to_srgb(self.linear).astype(np.float32)


@dataclass
class DecodedView:
    """One view: its size, the models it holds (by id, supported ones only) and its maps."""

    width: int
    height: int
    side: str
    models: dict = field(default_factory=dict)
    maps: list = field(default_factory=list)
    ignored_models: list = field(default_factory=list)
    fallback: FallbackModel | None = None

    def map(self, semantic: str, band: int | None = None, method: str | None = None) -> DecodedMap | None:
        """The first map of ``semantic`` (and band, method when given)."""
        for entry in self.maps:
            if entry.semantic == semantic and (band is None or entry.band == band) and (method is None or entry.method == method):
                return entry
        return None


@dataclass
class DecodedFile:
    """A decoded EXT_scml file."""

    gltf: dict
    root: dict
    views: list
    resources: object = None

    def source_bytes(self, record: dict) -> bytes:
        """The bytes of a kept source file (a light's ``image`` or an entry of ``sourceFiles``), from its
        ``bufferView`` or its URI inside the asset's folder; raises :class:`ScmlError` when it has neither."""
        try:
            if isinstance(record.get("bufferView"), int):
                return self.resources.buffer_view(record["bufferView"])
            if isinstance(record.get("uri"), str):
                return self.resources.uri(record["uri"])
        except (KeyError, IndexError, TypeError) as error:
            raise ScmlError(f"source {record.get('name', '?')!r}: malformed reference ({error})") from None
        raise ScmlError(f"source {record.get('name', '?')!r} is not kept in the file (only its name and hash are recorded)")


class _Resources:
    def __init__(self, gltf: dict, folder: Path, blob: bytes | None, allow_outside: bool):
        self.gltf, self.folder, self.blob, self.allow_outside = gltf, folder.resolve(), blob, allow_outside
        self._buffers: dict[int, bytes] = {}

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buffer = self.gltf["buffers"][index]
            self._buffers[index] = self.blob if "uri" not in buffer and index == 0 and self.blob is not None else self.uri(buffer["uri"])
        return self._buffers[index]

    def uri(self, uri: str) -> bytes:
        if uri.startswith("data:"):
            header, _, payload = uri.partition(",")
            return base64.b64decode(payload) if header.endswith(";base64") else urllib.parse.unquote_to_bytes(payload)
        parsed = urllib.parse.urlparse(uri)
        if parsed.scheme or parsed.netloc:
            raise ScmlError(f"refusing to fetch {uri!r}: remote URIs are never read")
        try:
            target = (self.folder / urllib.parse.unquote(parsed.path)).resolve()
        except (ValueError, OSError) as error:  # a NUL byte, a name the file system cannot hold
            raise ScmlError(f"cannot read {uri[:200]!r} ({error})") from None
        if not self.allow_outside and not target.is_relative_to(self.folder):
            raise ScmlError(f"refusing to read {uri!r}: it resolves outside the asset's folder")
        try:
            return target.read_bytes()
        except (OSError, ValueError) as error:
            raise ScmlError(f"cannot read {uri[:200]!r} ({getattr(error, 'strerror', None) or error})") from None

    def buffer_view(self, index: int) -> bytes:
        view = self.gltf["bufferViews"][index]
        data = self.buffer(view["buffer"])
        start = view.get("byteOffset", 0)
        return data[start:start + view["byteLength"]]

    def image_bytes(self, index: int) -> bytes:
        """The encoded bytes of texture ``index``'s image."""
        image = self.gltf["images"][self.gltf["textures"][index]["source"]]
        return self.buffer_view(image["bufferView"]) if "bufferView" in image else self.uri(image["uri"])

    def texture(self, index: int) -> np.ndarray:
        data = self.image_bytes(index)
        try:
            return decode_image(data)
        except Exception as error:  # noqa: BLE001 - any decoder failure is the file's fault
            raise ScmlError(f"texture {index}: cannot decode image ({error})") from None


def _load(path: Path) -> tuple[dict, bytes | None]:
    data = path.read_bytes()
    if len(data) >= 12 and struct.unpack_from("<I", data)[0] == GLB_MAGIC:
        _, _, length = struct.unpack_from("<III", data)
        json_length, json_type = struct.unpack_from("<II", data, 12)
        if json_type != 0x4E4F534A:
            raise ScmlError(f"{path}: GLB without a JSON chunk")
        gltf = json.loads(data[20:20 + json_length])
        blob = None
        offset = 20 + json_length
        if offset + 8 <= min(length, len(data)):
            blob_length, _ = struct.unpack_from("<II", data, offset)
            blob = data[offset + 8:offset + 8 + blob_length]
        return gltf, blob
    return json.loads(data.decode("utf-8")), None


def read_file(path: Path, allow_outside: bool = False) -> DecodedFile:
    """Decode ``path`` (.gltf or .glb); raises :class:`ScmlError` with a one-line reason when it cannot."""
    decoded = open_document(path, allow_outside)
    try:
        from .pyramid import as_base_level
        decoded.views = [_view(decoded.gltf, decoded.root, as_base_level(view), decoded.resources)
                         for view in decoded.root.get("views", [])]
    except (KeyError, IndexError, TypeError, ValueError) as error:
        raise ScmlError(f"{path}: malformed EXT_scml data ({type(error).__name__}: {error})") from None
    return decoded


def open_document(path: Path, allow_outside: bool = False) -> DecodedFile:
    """The JSON and resources of ``path`` without decoding any texture (``views`` is empty)."""
    path = Path(path)
    try:
        gltf, blob = _load(path)
    except FileNotFoundError:
        raise ScmlError(f"{path}: no such file") from None
    except (OSError, ValueError, UnicodeDecodeError, struct.error) as error:
        raise ScmlError(f"{path}: not a glTF file ({error})") from None
    root = gltf.get("extensions", {}).get("EXT_scml")
    if not isinstance(root, dict):
        raise ScmlError(f"{path}: the file has no EXT_scml extension")
    version = str(root.get("version", ""))
    if not version.split(".")[0].isdigit() or int(version.split(".")[0]) != SUPPORTED_MAJOR:
        raise ScmlError(f"{path}: EXT_scml version {version!r} is not supported (this decoder reads 0.x)")
    return DecodedFile(gltf, root, [], _Resources(gltf, path.parent, blob, allow_outside))


def _view(gltf: dict, root: dict, view: dict, resources: _Resources) -> DecodedView:
    width, height = int(view["width"]), int(view["height"])
    tiles = view.get("tiles") or [{"x": 0, "y": 0, "width": width, "height": height, "material": view["material"]}]
    decoded = DecodedView(width, height, view.get("side", "front"))
    raw_models: dict[str, tuple[dict, np.ndarray | None]] = {}
    map_arrays: dict[int, tuple[dict, np.ndarray]] = {}
    base_colour = np.zeros((height, width, 3), np.float32)
    for tile in tiles:
        material = gltf["materials"][tile["material"]]
        extension = material.get("extensions", {}).get("EXT_scml", {})
        y0, x0, th, tw = tile["y"], tile["x"], tile["height"], tile["width"]
        base_colour[y0:y0 + th, x0:x0 + tw] = _base_colour(material, resources, th, tw)
        for index, entry in enumerate(extension.get("maps", [])):
            values = _map_values(entry, resources)
            if values is None:
                continue
            stored = map_arrays.setdefault(index, (entry, np.zeros((height, width, values.shape[-1]), np.float32)))
            stored[1][y0:y0 + th, x0:x0 + tw] = values
        for entry in extension.get("models", []):
            if not _supported(entry):
                if entry.get("id") not in decoded.ignored_models:
                    decoded.ignored_models.append(entry.get("id"))
                continue
            if "planes" not in entry:
                raw_models.setdefault(entry["id"], (entry, None))
                continue
            vector = _coefficients(entry, resources)
            stored = raw_models.setdefault(entry["id"], (entry, np.zeros((height, width, vector.shape[-1]), np.float32)))
            stored[1][y0:y0 + th, x0:x0 + tw] = vector
    ordered_maps = [map_arrays[i] for i in sorted(map_arrays)]
    for entry, values in ordered_maps:
        decoded.maps.append(DecodedMap(entry["semantic"], entry.get("method", ""), entry.get("band", 0), values,
                                       entry.get("transfer", "srgb"), entry.get("unit")))
    channels = _band_channels(root)
    for model_id, (entry, vector) in raw_models.items():
        model = _model(entry, vector, channels, view, root, ordered_maps, decoded)
        if model is None:
            decoded.ignored_models.append(model_id)
        else:
            decoded.models[model_id] = model
    decoded.fallback = FallbackModel(base_colour)
    return decoded


def _base_colour(material: dict, resources: _Resources, height: int, width: int) -> np.ndarray:
    """Linear base colour H×W×3 of a core material: baseColorFactor × EOTF(baseColorTexture), alpha dropped."""
    pbr = material.get("pbrMetallicRoughness", {})
    factor = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])[:3], np.float32)
    if "baseColorTexture" not in pbr:
        return np.broadcast_to(factor, (height, width, 3))
    texels = resources.texture(pbr["baseColorTexture"]["index"])
    if texels.ndim == 2:
        texels = texels[..., None]
    colour = texels[..., :3].astype(np.float32) / np.float32(65535 if texels.dtype == np.uint16 else 255)
    if colour.shape[-1] == 1:
        colour = np.repeat(colour, 3, axis=-1)
    return srgb_to_linear(colour) * factor


def _supported(entry: dict) -> bool:
    kind = entry.get("type")
    if kind == "ptm":
        return entry.get("colorModel") in ("rgb", "lrgb") and entry.get("signal", "srgb") in ("srgb", "linear")
    if kind == "hsh":
        return entry.get("order") in (1, 2, 3) and entry.get("signal", "srgb") in ("srgb", "linear")
    if kind in ("rbf", "bilinear"):
        return entry.get("colorModel", "rgb") in ("rgb", "ycc", "ycocg") and entry.get("signal", "srgb") in ("srgb", "linear")
    if kind == "lambertian":
        return entry.get("signal", "srgb") == "linear"
    return False


def _band_channels(root: dict) -> list[int]:
    bands = root.get("bands") or [{"name": "visible", "channels": 3}]
    return [int(band.get("channels", 3)) for band in bands]


def _coefficients(entry: dict, resources: _Resources) -> np.ndarray:
    """The model's H×W×K coefficient vector from its planes."""
    arrays = []
    size = 0
    for plane in entry["planes"]:
        texels = resources.texture(plane["texture"]["index"])
        bits = int(plane.get("bitDepth", 8))
        values = dequantize(texels[..., :len(plane["coefficients"])], plane["offset"], plane["scale"], bits)
        arrays.append((plane["coefficients"], values))
        size = max(size, max(plane["coefficients"]) + 1)
    height, width = arrays[0][1].shape[:2]
    vector = np.zeros((height, width, size), np.float32)
    for indices, values in arrays:
        vector[..., indices] = values
    return vector


def _map_values(entry: dict, resources: _Resources) -> np.ndarray | None:
    if entry.get("semantic") not in ("normal", "albedo", "ambient", "depth"):
        return None
    texels = resources.texture(entry["texture"]["index"])
    bits = int(entry.get("bitDepth", 8))
    channels = texels.shape[-1] if entry["semantic"] != "depth" else 1
    texels = texels[..., :channels] if channels < texels.shape[-1] else texels
    default_offset, default_scale = (-1.0, 2.0) if entry["semantic"] == "normal" else (0.0, 1.0)
    offset = entry.get("offset", [default_offset] * texels.shape[-1])
    scale = entry.get("scale", [default_scale] * texels.shape[-1])
    values = dequantize(texels, offset, scale, bits)
    if entry["semantic"] == "normal":
        values = _normalise_field(values)
    return values


def _model(entry, vector, channels, view, root, maps, decoded):
    band = entry.get("band", 0)
    c = channels[band] if band < len(channels) else 3
    h, w = decoded.height, decoded.width
    signal = entry.get("signal", "srgb")
    kind = entry["type"]
    if kind == "ptm":
        if entry["colorModel"] == "rgb":
            return PTMModel(vector[..., :6 * c].reshape(h, w, c, 6), "rgb", signal)
        return PTMModel(vector[..., :9], "lrgb", signal)
    if kind == "hsh":
        n = (entry["order"] + 1) ** 2
        return HSHModel(vector[..., :n * c].reshape(h, w, c, n), entry["order"], signal)
    if kind == "rbf":
        lights = root["acquisitions"][view["acquisition"]]["lights"]
        chosen = entry.get("lights", list(range(len(lights))))
        centres = unit(np.array([lights[i]["direction"] for i in chosen], np.float64))
        return RBFModel(vector, np.asarray(entry["basis"], np.float32), list(entry["components"]), centres,
                        float(entry["sigma"]), float(entry.get("cutoff", 0.001)), entry.get("colorModel", "rgb"), signal)
    if kind == "bilinear":
        return BilinearModel(vector, np.asarray(entry["basis"], np.float32), list(entry["components"]),
                             int(entry["resolution"]), entry.get("colorModel", "rgb"), signal)
    if kind == "lambertian":
        normal_entry, normal = maps[entry["normalMap"]]
        albedo_entry, albedo = maps[entry["albedoMap"]]
        albedo_map = DecodedMap("albedo", "", 0, albedo, albedo_entry.get("transfer", "srgb"))
        return LambertianModel(normal, albedo_map.linear(), "linear")
    return None


@dataclass
class PlaneData:
    """One coefficient plane as stored: encoded bytes, decoded texels H×W×C, what its channels hold."""

    data: bytes
    texels: np.ndarray
    coefficients: list
    offset: list
    scale: list
    bit_depth: int

    @property
    def is_jpeg(self) -> bool:
        return self.data[:2] == b"\xff\xd8"


def model_planes(path: Path, kinds: tuple, model_id: str | None = None) -> tuple[DecodedFile, dict, dict, list]:
    """(decoded file, model JSON entry, root view, [PlaneData]) for the first model of one of ``kinds`` in view 0.

    For exporters that want a model's stored bytes rather than its values.
    """
    path = Path(path)
    decoded = read_file(path)
    gltf, blob = _load(path)
    resources = _Resources(gltf, path.parent, blob, False)
    view = decoded.root["views"][0]
    extension = gltf["materials"][view["material"]]["extensions"]["EXT_scml"]
    entries = [m for m in extension.get("models", []) if m.get("type") in kinds and (model_id is None or m.get("id") == model_id)]
    if not entries:
        wanted = f"model {model_id!r}" if model_id else f"{' or '.join(kinds)} model"
        raise ScmlError(f"{path}: no {wanted} to export")
    entry = entries[0]
    if entry["id"] not in decoded.views[0].models:
        raise ScmlError(f"{path}: model {entry['id']!r} cannot be decoded by this version")
    planes = []
    for plane in entry.get("planes", []):
        index = plane["texture"]["index"]
        texels = resources.texture(index)
        if texels.ndim == 2:
            texels = texels[..., None]
        planes.append(PlaneData(resources.image_bytes(index), texels, list(plane["coefficients"]), list(plane["offset"]),
                                list(plane["scale"]), plane.get("bitDepth", 8)))
    return decoded, entry, view, planes


def read_view(path: Path, view_index: int, level: int | None = None, region: tuple | None = None) -> DecodedFile:
    """Decode ``path`` with view ``view_index`` only; a pyramid view at ``level`` (default: the full view) and
    ``region`` (x, y, w, h in level pixels; default: the whole level), read from the tiles the region needs.

    The other entries of ``views`` are None. A view without a pyramid accepts neither ``level`` nor ``region``.
    """
    from .pyramid import LevelResources

    decoded = open_document(path)
    views = decoded.root.get("views", [])
    if not isinstance(views, list) or not 0 <= view_index < len(views):
        raise ScmlError(f"view {view_index} does not exist (the file has {len(views) if isinstance(views, list) else 0})")
    view = views[view_index]
    try:
        if "pyramid" not in view:
            if level is not None or region is not None:
                raise ScmlError(f"view {view_index} has no pyramid: --level and --region need one")
            shown, resources = view, decoded.resources
        else:
            resources = LevelResources(decoded.resources, decoded.gltf, view, level, region)
            _, _, width, height = resources.region
            shown = {key: value for key, value in view.items() if key != "pyramid"} | {"width": width, "height": height}
        decoded.views = [None] * len(views)
        decoded.views[view_index] = _view(decoded.gltf, decoded.root, shown, resources)
        decoded.level_resources = resources
    except (KeyError, IndexError, TypeError, ValueError) as error:
        raise ScmlError(f"{path}: malformed EXT_scml data ({type(error).__name__}: {error})") from None
    return decoded
