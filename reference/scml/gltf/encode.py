"""Encode models and maps into an EXT_scml glTF 2.0 file (.gltf with external files, or .glb).

Follows the specification's scene structure (one quad per view with
POSITION/NORMAL/TANGENT/TEXCOORD_0, an orthographic camera, the cube-net
placement), the fallback material and the plane layouts of each model.
Output is deterministic, and written to temporary files that are renamed
into place only when everything succeeded.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import struct
import tempfile
import urllib.parse
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pygltflib as g

from .. import __version__
from ..atomic_write import check_output_path, current_umask  # noqa: F401 - also used from here
from ..bases import linear_to_srgb
from ..errors import ScmlError
from ..imageio import encode_jpeg, encode_png
from ..models import BilinearModel, HSHModel, LambertianModel, PTMModel, RBFModel, term_major_planes
from .quantize import quantize, quantize_channels, short_float

NEAREST, LINEAR, LINEAR_MIPMAP_LINEAR, CLAMP = 9728, 9729, 9987, 33071
SOURCES_FOLDER = "sources"
CUBE_NET = {"front": (0, 0), "top": (0, 1), "bottom": (0, -1), "left": (-1, 0), "right": (1, 0), "back": (2, 0)}
GENERATOR = f"scml {__version__} (EXT_scml reference encoder)"
# How the encoder deflates the PNGs of fitted models' coefficient planes, chosen from bench/png_sweep.py (see the
# Performance page; docs/evidence/png_sweep.json): the Paeth filter with zlib-ng's Huffman-only strategy wrote
# fewer bytes than the Up filter with its run-length strategy (the earlier choice) on all nine files measured,
# 8-megapixel encodes of the benchmark stack and encodes of three RealRTI captures (1.6-14 % fewer; 2.8 % on the
# stack's hsh2 planes, 14 % on item1 upscaled 6x), in 9-35 % less deflate CPU time on the large ones.  The
# compiled Paeth filter takes 0.02 s per 8-megapixel plane.  Maps, which legacy imports derive too, keep
# encode_png's defaults, so that imports stay byte-for-byte.
PNG_OPTIONS = {"strategy": "huffman", "row_filter": "paeth"}


@dataclass
class MapData:
    """A per-pixel map to store: ``semantic`` normal/albedo/ambient/depth, values H×W×C float.

    Normals are unit vectors; albedo is linear; ambient is in display (sRGB)
    values; depth is in ``unit``.  A map given as ``texels`` (H×W×C uint8 or
    uint16, offset 0 and scale 1, or −1 and 2 for normals) is stored as it is,
    with ``transfer`` for albedo and ambient: legacy imports keep their
    quantised values exactly that way.
    """

    semantic: str
    method: str
    values: np.ndarray | None
    band: int = 0
    unit: str | None = None
    processing: int | None = None
    texels: np.ndarray | None = None
    transfer: str = "srgb"

    @property
    def is_plain(self) -> bool:
        """8-bit texels with the default offset and scale, in sRGB for colour maps: usable as a core glTF texture."""
        eight_bit = self.texels is None or self.texels.dtype == np.uint8
        return eight_bit and (self.semantic == "normal" or self.transfer == "srgb")


@dataclass
class StoredPlane:
    """A coefficient plane written as given: encoded image bytes, the coefficients its channels hold, offsets, scales.

    Legacy imports use it to keep a source's own JPEG or PNG bytes, so that
    coefficients transfer without re-encoding.
    """

    data: bytes
    mime: str
    coefficients: list
    offset: list
    scale: list
    bit_depth: int = 8


@dataclass
class ViewContent:
    """Everything one view holds."""

    width: int
    height: int
    models: dict = field(default_factory=dict)
    maps: list = field(default_factory=list)
    side: str | None = None
    name: str | None = None
    pixel_size: float | None = None
    acquisition: int | None = None
    processing: dict = field(default_factory=dict)
    exact: dict = field(default_factory=dict)  # model id -> (uint8 texels H×W×K, offsets [K], scales [K])
    stored: dict = field(default_factory=dict)  # model id -> [StoredPlane]
    pending: dict = field(default_factory=dict)  # model id -> planes already being encoded (see start_planes)
    model_bands: dict = field(default_factory=dict)  # model id -> band index (default 0)


class _Writer:
    """Accumulates glTF objects; images go to files (.gltf) or into the binary buffer (.glb)."""

    def __init__(self, stem: str, binary: bool):
        self.stem, self.binary = stem, binary
        self.doc = g.GLTF2(asset=g.Asset(version="2.0", generator=GENERATOR), scene=0, scenes=[g.Scene(nodes=[])],
                           samplers=[g.Sampler(magFilter=NEAREST, minFilter=NEAREST, wrapS=CLAMP, wrapT=CLAMP)])
        # The binary buffer as the pieces appended (images are megabytes: they are written out, never joined)
        self.pieces: list = []
        self.blob_length = 0
        self.files: dict[str, bytes] = {}
        self.copies: dict[str, Path] = {}  # relative output name -> source file copied unchanged
        self._fallback_sampler: int | None = None

    def _append(self, data: bytes, target: int | None = None) -> int:
        padding = -self.blob_length % 4
        if padding:
            self.pieces.append(bytes(padding))
            self.blob_length += padding
        view = g.BufferView(buffer=0, byteOffset=self.blob_length, byteLength=len(data), target=target)
        self.pieces.append(data)
        self.blob_length += len(data)
        self.doc.bufferViews.append(view)
        return len(self.doc.bufferViews) - 1

    def texture(self, data: bytes, mime: str) -> int:
        index = len(self.doc.images)
        if self.binary:
            self.doc.images.append(g.Image(bufferView=self._append(data), mimeType=mime))
        else:
            name = f"{self.stem}_{index}.{'png' if mime == 'image/png' else 'jpg'}"
            self.files[name] = data
            self.doc.images.append(g.Image(uri=name))
        self.doc.textures.append(g.Texture(source=index, sampler=0))
        return len(self.doc.textures) - 1

    def fallback_texture(self, texture: int) -> int:
        """A texture showing the same image as ``texture`` through a trilinear, mipmapped sampler.

        Coefficient planes and maps keep their NEAREST/LINEAR sampler (SCML-QUANT-7); only the core
        material's textures, which generic viewers display minified, get mipmaps.
        """
        if self._fallback_sampler is None:
            self.doc.samplers.append(g.Sampler(magFilter=LINEAR, minFilter=LINEAR_MIPMAP_LINEAR, wrapS=CLAMP, wrapT=CLAMP))
            self._fallback_sampler = len(self.doc.samplers) - 1
        self.doc.textures.append(g.Texture(source=self.doc.textures[texture].source, sampler=self._fallback_sampler))
        return len(self.doc.textures) - 1

    def keep_source(self, reference: dict, path: Path) -> None:
        """Store a source file unchanged in the asset: in the binary buffer of a .glb, in ``sources/`` beside a .gltf."""
        if self.binary:
            try:
                data = Path(path).read_bytes()
            except OSError as error:
                raise ScmlError(f"{path}: cannot read the source file to keep it ({error.strerror})") from None
            reference["bufferView"] = self._append(data)
            reference.setdefault("mimeType", "application/octet-stream")
        else:
            name = f"{SOURCES_FOLDER}/{reference['name']}"
            self.copies[name] = Path(path)
            reference["uri"] = urllib.parse.quote(name)

    def accessor(self, array: np.ndarray, kind: str, component: int, target: int, bounds: bool = False) -> int:
        accessor = g.Accessor(bufferView=self._append(array.tobytes(), target), componentType=component,
                              count=int(array.shape[0]), type=kind)
        if bounds:
            accessor.min = [float(v) for v in array.min(axis=0)]
            accessor.max = [float(v) for v in array.max(axis=0)]
        self.doc.accessors.append(accessor)
        return len(self.doc.accessors) - 1

    def quad(self, width: float, height: float, material: int, translation) -> int:
        w, h = width / 2, height / 2
        positions = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]], np.float32)
        attributes = g.Attributes(
            POSITION=self.accessor(positions, "VEC3", g.FLOAT, g.ARRAY_BUFFER, bounds=True),
            NORMAL=self.accessor(np.tile(np.float32([0, 0, 1]), (4, 1)), "VEC3", g.FLOAT, g.ARRAY_BUFFER),
            TANGENT=self.accessor(np.tile(np.float32([1, 0, 0, 1]), (4, 1)), "VEC4", g.FLOAT, g.ARRAY_BUFFER),
            TEXCOORD_0=self.accessor(np.float32([[0, 1], [1, 1], [1, 0], [0, 0]]), "VEC2", g.FLOAT, g.ARRAY_BUFFER))
        indices = self.accessor(np.uint16([0, 1, 2, 0, 2, 3]), "SCALAR", g.UNSIGNED_SHORT, g.ELEMENT_ARRAY_BUFFER)
        self.doc.meshes.append(g.Mesh(primitives=[g.Primitive(attributes=attributes, indices=indices, mode=4,
                                                               material=material)]))
        node = g.Node(mesh=len(self.doc.meshes) - 1)
        if any(translation):
            node.translation = [float(v) for v in translation]
        self.doc.nodes.append(node)
        self.doc.scenes[0].nodes.append(len(self.doc.nodes) - 1)
        return len(self.doc.nodes) - 1


def channel_groups(count: int, terms_per_channel: int | None) -> list[list[int]]:
    """Which coefficients share a texture.

    With ``terms_per_channel`` n (PTM rgb, HSH over 3 channels) each texture
    holds one basis term for R, G and B, [k, n + k, 2n + k]: the three are
    strongly correlated, so PNG filters and JPEG's colour transform compress
    them far better than three terms of one channel.  Otherwise coefficients
    go 3 at a time in order, a remainder as grey textures.
    """
    if terms_per_channel and count == 3 * terms_per_channel:
        n = terms_per_channel
        return [[k, n + k, 2 * n + k] for k in range(n)]
    return [list(range(i, i + 3)) for i in range(0, count - count % 3, 3)] + \
           [[i] for i in range(count - count % 3, count)]


def _plane_image(values: np.ndarray, bits: int, jpeg_quality: int | None) -> tuple[bytes, str, list, list, float]:
    """(encoded bytes, MIME type, offsets, scales, clipped fraction) of one quantised plane of H×W×k ``values``."""
    texels, offset, scale, fraction = quantize(values, 8 if jpeg_quality else bits)
    if jpeg_quality:
        return encode_jpeg(texels, jpeg_quality), "image/jpeg", offset, scale, fraction
    return encode_png(texels, **PNG_OPTIONS), "image/png", offset, scale, fraction


def _submit_planes(pool, model, bits: int, jpeg_quality: int | None) -> list:
    """Start quantising and encoding a model's planes (grouped by :func:`channel_groups`).

    Coefficients kept term-major, as the shared pass leaves them (see
    :func:`term_planes`), have each plane's values side by side already:
    each plane is quantised and compressed by one task of the pool, without
    a copy of the coefficients.  Otherwise each group is a strided view of
    the H×W×K coefficient vector (no copy); quantisation works on it a band
    at a time and the compressors release the GIL, so the planes of every
    model and the maps encode on all cores at once.
    """
    planes = term_planes(model)
    if planes is not None:
        terms = len(planes)
        return [([k, terms + k, 2 * terms + k], pool.submit(_quantized_plane, planes[k], bits, jpeg_quality))
                for k in range(terms)]
    _, coefficients = model_vector(model)
    groups = channel_groups(coefficients.shape[-1], terms_per_channel(model))
    if coefficients.dtype == np.float32 and coefficients.ndim == 3 and coefficients.flags.c_contiguous:
        # All planes quantised in one pass over the coefficients (on every core, before this returns), then
        # each compressed on the pool: the same texels, offsets and scales as plane by plane.
        texels, offsets, scales = quantize_channels(coefficients, 8 if jpeg_quality else bits)
        return [(group, pool.submit(_compress_plane, _channels(texels, group), [offsets[i] for i in group],
                                    [scales[i] for i in group], jpeg_quality)) for group in groups]
    return [(group, pool.submit(_plane_image, _channels(coefficients, group), bits, jpeg_quality)) for group in groups]


def term_planes(model) -> np.ndarray | None:
    """The :func:`~scml.models.term_major_planes` of a PTM ``rgb`` or HSH model's coefficients, or None."""
    terms = terms_per_channel(model)
    planes = None if terms is None else term_major_planes(model.coefficients)
    return planes if planes is not None and len(planes) == terms else None


def _quantized_plane(values: np.ndarray, bits: int, jpeg_quality: int | None) -> tuple:
    """:func:`_plane_image` of one C-contiguous float32 H×W×3 plane, quantised on this thread alone."""
    texels, offsets, scales = quantize_channels(values, 8 if jpeg_quality else bits, workers=1)
    return _compress_plane(texels, offsets, scales, jpeg_quality)


def _compress_plane(texels: np.ndarray, offset: list, scale: list, jpeg_quality: int | None) -> tuple:
    """The :func:`_plane_image` result of already quantised H×W×k ``texels`` (nothing clipped)."""
    if jpeg_quality:
        return encode_jpeg(np.ascontiguousarray(texels), jpeg_quality), "image/jpeg", offset, scale, 0.0
    return encode_png(texels, **PNG_OPTIONS), "image/png", offset, scale, 0.0


def start_planes(pool, model, bits: int = 8, jpeg_quality: int | None = None) -> list | None:
    """Start quantising and encoding ``model``'s coefficient planes on ``pool``; None for a model without planes.

    An encoder may call it as soon as a model is fitted, so that its planes
    compress while it still scores the fit and derives the maps; pass the
    result in :attr:`ViewContent.pending` with the same ``bits`` and
    ``jpeg_quality``, and :func:`build` adds the planes as if it had encoded
    them itself (the same bytes, in the same order).
    """
    _check_plane_options(bits, jpeg_quality)
    if isinstance(model, LambertianModel):
        return None
    return _submit_planes(pool, model, bits, jpeg_quality)


def _check_plane_options(bits: int, jpeg_quality: int | None) -> None:
    if bits not in (8, 16):
        raise ScmlError(f"--bits must be 8 or 16, not {bits}")
    if jpeg_quality is not None and not 1 <= jpeg_quality <= 100:
        raise ScmlError(f"JPEG quality must be 1-100, not {jpeg_quality}")


def _channels(array: np.ndarray, group: list) -> np.ndarray:
    """``array[..., group]``, as a strided view (no copy) when the channels are evenly spaced."""
    step = group[1] - group[0] if len(group) > 1 else 1
    if step > 0 and group == list(range(group[0], group[-1] + 1, step)):
        return array[..., group[0]:group[-1] + 1:step]
    return array[..., group]


def _add_planes(writer: _Writer, submitted: list, bits: int, jpeg_quality: int | None) -> tuple[list, float]:
    """Plane entries of :func:`_submit_planes`' work, textures added in group order."""
    planes, clipped = [], 0.0
    for group, future in submitted:
        data, mime, offset, scale, fraction = future.result()
        clipped = max(clipped, fraction)
        plane = {"texture": {"index": writer.texture(data, mime)}, "coefficients": group, "offset": offset, "scale": scale}
        if bits == 16 and not jpeg_quality:
            plane["bitDepth"] = 16
        planes.append(plane)
    return planes, clipped


def _submit_exact(pool, texels: np.ndarray, terms: int | None) -> list:
    """Start compressing 8-bit PNG planes of given texels (legacy transfer, SCML-PTM-4); zlib releases the GIL."""
    return [(group, pool.submit(lambda g=group: encode_png(np.ascontiguousarray(texels[..., g] if len(g) == 3 else texels[..., g[0]]))))
            for group in channel_groups(texels.shape[-1], terms)]


def _exact_planes(writer: _Writer, submitted: list, offsets: list, scales: list) -> list:
    """Plane entries of :func:`_submit_exact`'s work, with their exact offsets and scales; textures in group order."""
    planes = []
    for group, future in submitted:
        texture = writer.texture(future.result(), "image/png")
        planes.append({"texture": {"index": texture}, "coefficients": group,
                       "offset": [short_float(offsets[i]) for i in group], "scale": [short_float(scales[i]) for i in group]})
    return planes


def _stored_plane(writer: _Writer, plane: StoredPlane) -> dict:
    entry = {"texture": {"index": writer.texture(plane.data, plane.mime)}, "coefficients": list(plane.coefficients),
             "offset": [short_float(v) for v in plane.offset], "scale": [short_float(v) for v in plane.scale]}
    if plane.bit_depth != 8:
        entry["bitDepth"] = plane.bit_depth
    return entry


def terms_per_channel(model) -> int | None:
    """Basis terms per colour channel for channel-major coefficient vectors (PTM rgb, HSH), else None."""
    if isinstance(model, PTMModel) and model.color_model == "rgb":
        return 6
    if isinstance(model, HSHModel):
        return (model.order + 1) ** 2
    return None


def model_properties(model) -> dict:
    """The spec's JSON properties of a model (besides its planes or maps)."""
    if isinstance(model, PTMModel):
        return {"type": "ptm", "colorModel": model.color_model, "signal": model.signal}
    if isinstance(model, HSHModel):
        return {"type": "hsh", "order": model.order, "signal": model.signal}
    if isinstance(model, RBFModel):
        return {"type": "rbf", "colorModel": model.color_model, "signal": model.signal,
                "components": [int(c) for c in model.components], "sigma": float(model.sigma),
                "cutoff": float(model.cutoff), "basis": [short_float(v) for v in np.asarray(model.basis, np.float32)]}
    if isinstance(model, BilinearModel):
        return {"type": "bilinear", "colorModel": model.color_model, "signal": model.signal,
                "components": [int(c) for c in model.components], "resolution": int(model.resolution),
                "basis": [short_float(v) for v in np.asarray(model.basis, np.float32)]}
    if isinstance(model, LambertianModel):
        return {"type": "lambertian", "signal": "linear"}
    raise ScmlError(f"cannot encode a model of type {type(model).__name__}")


def model_vector(model) -> tuple[dict, np.ndarray | None]:
    """The spec's JSON properties of a model and its H×W×K coefficient vector (None for Lambertian); a copy for
    term-major coefficients (see :func:`term_planes`)."""
    properties = model_properties(model)
    if isinstance(model, (PTMModel, HSHModel)):
        return properties, model.coefficients.reshape(model.coefficients.shape[:2] + (-1,))
    if isinstance(model, (RBFModel, BilinearModel)):
        return properties, model.coefficients
    return properties, None


def _map_image(data: MapData) -> tuple[bytes, dict]:
    """(PNG bytes, the entry's properties besides the texture) of one map; float32 throughout (maps are 8/16-bit)."""
    entry = {"semantic": data.semantic, "method": data.method}
    if data.band:
        entry["band"] = data.band
    if data.processing is not None:
        entry["processing"] = data.processing
    if data.texels is not None:
        texels = np.asarray(data.texels)
        if texels.dtype == np.uint16:
            entry["bitDepth"] = 16
        colour = data.semantic in ("albedo", "ambient")
        if colour and data.transfer != "srgb":
            entry["transfer"] = data.transfer
        return encode_png(texels, srgb=colour and data.transfer == "srgb", strategy="rle"), entry
    if data.semantic == "normal":
        texels = _map_texels(data.values, lambda v: np.rint((np.clip(v, -1, 1) + 1) * np.float32(127.5)))
        return encode_png(texels), entry
    if data.semantic in ("albedo", "ambient"):
        display = (lambda v: v) if data.semantic == "ambient" else linear_to_srgb
        texels = _map_texels(data.values, lambda v: np.rint(np.clip(display(v), 0, 1) * np.float32(255)))
        return encode_png(texels, srgb=True), entry
    if data.semantic == "depth":
        values = np.asarray(data.values, np.float64)
        texels, offset, scale, _ = quantize(values.reshape(values.shape[:2] + (1,)), 16)
        entry.update({"unit": data.unit or "px", "bitDepth": 16, "offset": offset, "scale": scale})
        return encode_png(texels), entry
    raise ScmlError(f"unknown map semantic {data.semantic!r}")


MAP_BAND_VALUES = 1 << 20


def _map_texels(values: np.ndarray, to_levels) -> np.ndarray:
    """uint8 texels of a float map, ``to_levels`` (float32 values -> rounded levels) applied a band of rows at a
    time: its full-size float temporaries would add several times the map's size to the encoder's peak memory."""
    values = np.asarray(values)
    texels = np.empty(values.shape, np.uint8)
    rows = max(1, MAP_BAND_VALUES // max(1, int(np.prod(values.shape[1:]))))
    for top in range(0, len(values), rows):
        texels[top:top + rows] = to_levels(np.asarray(values[top:top + rows], np.float32))
    return texels


def _add_maps(writer: _Writer, submitted: list) -> list:
    """Map entries of the submitted :func:`_map_image` work, textures added in order."""
    entries = []
    for future in submitted:
        data, entry = future.result()
        entry["texture"] = {"index": writer.texture(data, "image/png")}
        entries.append(entry)
    return entries


def _submit_view(pool, view: ViewContent, bits: int, jpeg_quality: int | None) -> tuple[list, dict]:
    """Start encoding a view's maps and the planes of its models: (map work, model id -> plane work)."""
    map_work = [pool.submit(_map_image, data) for data in view.maps]
    plane_work = {}
    for model_id, model in view.models.items():
        if model_id in view.stored:
            continue
        if model_id in view.exact:
            plane_work[model_id] = _submit_exact(pool, view.exact[model_id][0], terms_per_channel(model))
        elif not isinstance(model, LambertianModel):
            plane_work[model_id] = view.pending.get(model_id) or _submit_planes(pool, model, bits, jpeg_quality)
    return map_work, plane_work


def _add_view(writer: _Writer, index: int, view: ViewContent, side: str, maps: list, models: list, count: int,
              root_views: list, placed: list) -> None:
    """The material of view ``index`` (its EXT_scml extension and fallback textures) and its root view entry."""
    extension = {"view": index}
    if models:
        extension["models"] = models
    if maps:
        extension["maps"] = maps
    # SCML-FALLBACK-2: the first 8-bit sRGB albedo map, else such an ambient map
    plain = [(m, d) for m, d in zip(maps, view.maps) if d.is_plain]
    base = next((m["texture"]["index"] for m, d in plain if m["semantic"] == "albedo"), None)
    if base is None:
        base = next((m["texture"]["index"] for m, d in plain if m["semantic"] == "ambient"), None)
    normal = next((m["texture"]["index"] for m in maps if m["semantic"] == "normal"), None)
    pbr = g.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=1.0)
    if base is not None:
        pbr.baseColorTexture = g.TextureInfo(index=writer.fallback_texture(base))
    else:
        pbr.baseColorFactor = [0.5, 0.5, 0.5, 1.0]
    material = g.Material(pbrMetallicRoughness=pbr, extensions={"EXT_scml": extension})
    if normal is not None:
        material.normalTexture = g.NormalMaterialTexture(index=writer.fallback_texture(normal))
    writer.doc.materials.append(material)
    root_view = {"width": int(view.width), "height": int(view.height)}
    if view.name:
        root_view["name"] = view.name
    if count > 1 or view.side:
        root_view["side"] = side
    if view.pixel_size:
        root_view["pixelSize"] = float(view.pixel_size)
    if view.acquisition is not None:
        root_view["acquisition"] = view.acquisition
    root_views.append(root_view)
    unit = view.pixel_size or 1.0 / view.height
    placed.append((root_view, view.width * unit, view.height * unit, CUBE_NET.get(side, (0, 0)),
                   len(writer.doc.materials) - 1))


def build(views: list[ViewContent], *, stem: str, binary: bool, bits: int = 8, jpeg_quality: int | None = None,
          acquisitions: list | None = None, processing: list | None = None, bands: list | None = None,
          metadata: dict | None = None, annotations: dict | None = None, viewer: dict | None = None,
          kept_sources: list | None = None):
    """Build the glTF document; returns the writer holding it, its binary buffer and its external files.

    ``kept_sources`` is a list of (source record, file path): each file is stored unchanged in the
    asset and its record (an ``image`` of a light or an entry of ``sourceFiles``) gets its location.
    """
    if bits not in (8, 16):
        raise ScmlError(f"--bits must be 8 or 16, not {bits}")
    if jpeg_quality is not None and not 1 <= jpeg_quality <= 100:
        raise ScmlError(f"JPEG quality must be 1-100, not {jpeg_quality}")
    writer = _Writer(stem, binary)
    explicit_bands = bool(bands) and len(bands) > 1  # SCML-BAND-3
    root_views, sides = [], []
    placed = []
    for index, view in enumerate(views):
        side = view.side or ("front" if len(views) == 1 else list(CUBE_NET)[index])
        if side in sides:
            raise ScmlError(f"two views on side {side!r}")
        sides.append(side)
    # Every map and plane of every view is encoded at once on all cores (a view's last image no longer leaves
    # the other cores idle); textures are still added in a fixed order, view by view.
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        work = [_submit_view(pool, view, bits, jpeg_quality) for view in views]
        for index, view in enumerate(views):
            side, (map_work, plane_work) = sides[index], work[index]
            maps = _add_maps(writer, map_work)
            if explicit_bands:
                for entry in maps:
                    entry.setdefault("band", 0)
            models = []
            for model_id, model in view.models.items():
                properties = model_properties(model)
                band = view.model_bands.get(model_id, 0)
                entry = {"id": model_id, **({"band": band} if band or explicit_bands else {}), **properties}
                if model_id in view.processing:
                    entry["processing"] = view.processing[model_id]
                if model_id in view.stored:
                    entry["planes"] = [_stored_plane(writer, plane) for plane in view.stored[model_id]]
                elif model_id in view.exact:
                    _, offsets, scales = view.exact[model_id]
                    entry["planes"] = _exact_planes(writer, plane_work[model_id], offsets, scales)
                elif not isinstance(model, LambertianModel):
                    entry["planes"], _ = _add_planes(writer, plane_work[model_id], bits, jpeg_quality)
                else:
                    entry["normalMap"] = next(i for i, m in enumerate(maps) if m["semantic"] == "normal" and m.get("band", 0) == band)
                    entry["albedoMap"] = next(i for i, m in enumerate(maps) if m["semantic"] == "albedo" and m.get("band", 0) == band)
                models.append(entry)
            _add_view(writer, index, view, side, maps, models, len(views), root_views, placed)
    _place(writer, placed)
    for reference, source in kept_sources or []:
        writer.keep_source(reference, source)
    root = {"version": "0.1", "views": root_views}
    for key, value in (("bands", bands), ("acquisitions", acquisitions), ("processing", processing),
                       ("annotations", annotations), ("viewer", viewer)):
        if value:
            root[key] = value
    writer.doc.extensionsUsed = ["EXT_scml"]
    writer.doc.extensions = {"EXT_scml": root}
    if metadata:
        writer.doc.extensionsUsed.append("KHR_xmp_json_ld")
        writer.doc.extensions["KHR_xmp_json_ld"] = {"packets": [metadata]}
        writer.doc.asset.extensions = {"KHR_xmp_json_ld": {"packet": 0}}
    return writer


def _place(writer: _Writer, placed: list) -> None:
    """Cube-net translations (SCML-SCENE-10) and one orthographic camera framing every view."""
    big_w = max(p[1] for p in placed)
    big_h = max(p[2] for p in placed)
    gap = 0.05 * max(big_w, big_h)
    for root_view, w, h, (column, row), material in placed:
        centre = (column * (big_w + gap), row * (big_h + gap), 0.0)
        root_view["node"] = writer.quad(w, h, material, centre)
        root_view["material"] = material
    columns = [p[3][0] for p in placed]
    rows = [p[3][1] for p in placed]
    half_w = ((max(columns) - min(columns)) * (big_w + gap) + big_w) / 2
    half_h = ((max(rows) - min(rows)) * (big_h + gap) + big_h) / 2
    writer.doc.cameras = [g.Camera(type="orthographic", orthographic=g.Orthographic(
        xmag=half_w * 1.05, ymag=half_h * 1.05, znear=0.01, zfar=100.0))]
    centre_x = (min(columns) + max(columns)) / 2 * (big_w + gap)
    centre_y = (min(rows) + max(rows)) / 2 * (big_h + gap)
    writer.doc.nodes.append(g.Node(camera=0, translation=[centre_x, centre_y, 10.0]))
    writer.doc.scenes[0].nodes.append(len(writer.doc.nodes) - 1)


def _json_bytes(writer: _Writer, binary: bool) -> bytes:
    writer.doc.buffers = [g.Buffer(byteLength=writer.blob_length, uri=None if binary else f"{writer.stem}.bin")]
    text = writer.doc.to_json(separators=(",", ":"))
    data = _without_defaults(json.loads(text))
    try:
        return json.dumps(data, indent=None if binary else 1, separators=(",", ":") if binary else (",", ": "),
                          allow_nan=False).encode()
    except ValueError:
        raise ScmlError("internal error: a non-finite number would be written to the glTF JSON") from None


GLTF_DEFAULTS = {"accessors": {"byteOffset": 0, "normalized": False},
                 "bufferViews": {"byteOffset": 0},
                 "materials": {"emissiveFactor": [0.0, 0.0, 0.0], "alphaMode": "OPAQUE", "doubleSided": False}}


def _without_defaults(data: dict) -> dict:
    """Drop properties that pygltflib writes with their glTF default values: smaller, equally valid JSON."""
    for array, defaults in GLTF_DEFAULTS.items():
        for item in data.get(array, []):
            for key, value in defaults.items():
                if item.get(key) == value:
                    del item[key]
    return data


def _glb(json_bytes: bytes, pieces: list, length: int) -> list:
    """The pieces of a GLB file holding ``json_bytes`` and the binary buffer ``pieces`` of ``length`` bytes."""
    json_bytes += b" " * (-len(json_bytes) % 4)
    padding = bytes(-length % 4)
    total = 12 + 8 + len(json_bytes) + 8 + length + len(padding)
    return [struct.pack("<III", 0x46546C67, 2, total) + struct.pack("<II", len(json_bytes), 0x4E4F534A) + json_bytes
            + struct.pack("<II", length + len(padding), 0x004E4942), *pieces, padding]


def file_sha256(path: Path) -> str:
    """Lowercase hex SHA-256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_kept_sources(output: Path, records: list) -> None:
    """Refuse, before any work, kept sources that cannot be stored beside a .gltf ``output``.

    ``records`` are source records with ``name`` and ``sha256``.  Two sources with one name, or a file
    of that name already in ``sources/`` with other bytes (another asset's source), cannot both be kept.
    """
    if Path(output).suffix.lower() != ".gltf":
        return
    folder = (Path(output).parent if str(Path(output).parent) else Path(".")) / SOURCES_FOLDER
    if folder.exists() and not folder.is_dir():
        raise ScmlError(f"{folder}: exists and is not a folder; the kept sources go there")
    seen = {}
    for record in records:
        name = record["name"]
        if name in seen and seen[name] != record["sha256"]:
            raise ScmlError(f"two source files are both named {name!r}; --keep-sources needs distinct file names")
        seen[name] = record["sha256"]
        existing = folder / name
        if existing.exists() and file_sha256(existing) != record["sha256"]:
            raise ScmlError(f"{existing}: already exists with other bytes (another asset's source?); "
                            f"write the output to another folder")


def write_file(path: Path, views: list[ViewContent], pyramid=None, **options) -> list[Path]:
    """Write ``views`` to ``path`` (.gltf with its .bin and images beside it, or .glb); returns the files written.

    Every file is first written under a temporary name in the target folder
    and renamed into place at the end, so a failure leaves no partial output.
    Kept source files go to ``sources/`` beside a .gltf (unchanged bytes; a
    file already there with the same bytes is left as it is).  ``pyramid``
    (a :class:`~scml.pyramid.stream.StreamedView`) adds view 0's pyramid
    objects, and its tile folder is renamed into place with the files.
    """
    path = check_output_path(path)
    folder = path.parent if str(path.parent) else Path(".")
    binary = path.suffix.lower() == ".glb"
    writer = build(views, stem=path.stem, binary=binary, **options)
    if pyramid is not None:
        from ..pyramid.layout import annotate, move_into_place
        annotate(writer.doc, pyramid)
    # each output as a list of pieces, written one after the other
    outputs = {path.name: _glb(_json_bytes(writer, True), writer.pieces, writer.blob_length)} if binary else {
        path.name: [_json_bytes(writer, False)], f"{path.stem}.bin": writer.pieces,
        **{name: [data] for name, data in writer.files.items()}}
    temporaries, created = [], None
    try:
        if writer.copies and not (folder / SOURCES_FOLDER).is_dir():
            (folder / SOURCES_FOLDER).mkdir()
            created = folder / SOURCES_FOLDER
        for name, source in writer.copies.items():
            final = folder / name
            if final.is_file() and final.stat().st_size == source.stat().st_size and file_sha256(final) == file_sha256(source):
                continue
            handle, temporary = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
            os.close(handle)
            temporaries.append((Path(temporary), final))
            shutil.copyfile(source, temporary)
            os.chmod(temporary, 0o666 & ~current_umask())
        for name, pieces in outputs.items():
            handle, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
            temporaries.append((Path(temporary), folder / name))
            with os.fdopen(handle, "wb") as stream:
                stream.writelines(pieces)
            os.chmod(temporary, 0o666 & ~current_umask())
        if pyramid is not None:
            move_into_place(pyramid, folder)
        for temporary, final in temporaries:
            os.replace(temporary, final)
    except OSError as error:
        for temporary, _ in temporaries:
            temporary.unlink(missing_ok=True)
        if created is not None and not any(created.iterdir()):
            created.rmdir()
        raise ScmlError(f"{path}: cannot write output ({error.strerror or error})") from None
    return [final for _, final in temporaries]
