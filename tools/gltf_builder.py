"""A small, dependency-light writer of EXT_scml glTF files for the spec examples.

It is deliberately independent of the reference encoder in ``reference/``:
the examples and conformance files built with it check that encoder rather
than repeat it.  Geometry follows the "Scene structure" section of the spec.
"""
from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

NEAREST = 9728
CLAMP_TO_EDGE = 33071
CUBE_NET = {"front": (0, 0), "top": (0, 1), "bottom": (0, -1), "left": (-1, 0), "right": (1, 0), "back": (2, 0)}


def png_bytes(pixels: np.ndarray, *, alpha: bool = False) -> bytes:
    """Encode ``pixels`` (H×W, H×W×3 or H×W×4; uint8 or uint16) as PNG without colour chunks."""
    pixels = np.ascontiguousarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    colour_type = {1: 0, 3: 2, 4: 6}[channels]
    if (channels == 4) != alpha:
        raise ValueError("alpha channel only where asked for")
    bit_depth = 16 if pixels.dtype == np.uint16 else 8
    raw = pixels.astype(">u2" if bit_depth == 16 else np.uint8).reshape(height, -1).tobytes()
    stride = width * channels * bit_depth // 8
    filtered = b"".join(b"\x00" + raw[row * stride:(row + 1) * stride] for row in range(height))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(filtered, 9)) + chunk(b"IEND", b""))


def quantize(values: np.ndarray, bits: int) -> tuple[np.ndarray, list[float], list[float]]:
    """Quantise H×W×C float values per channel with min/max offset and scale."""
    levels = (1 << bits) - 1
    flat = values.reshape(-1, values.shape[-1])
    low, high = flat.min(axis=0), flat.max(axis=0)
    scale = np.where(high > low, high - low, 1.0)
    texels = np.rint((values - low) / scale * levels).clip(0, levels)
    dtype = np.uint16 if bits == 16 else np.uint8
    return texels.astype(dtype), [float(v) for v in low], [float(v) for v in scale]


@dataclass
class Builder:
    """Accumulates one glTF document with EXT_scml views."""

    name: str
    gltf: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    blob: bytearray = field(default_factory=bytearray)
    views: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.gltf = {
            "asset": {"version": "2.0", "generator": "EXT_scml spec examples (tools/gltf_builder.py)"},
            "extensionsUsed": ["EXT_scml"],
            "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [], "materials": [],
            "textures": [], "images": [], "samplers": [{"magFilter": NEAREST, "minFilter": NEAREST,
                                                        "wrapS": CLAMP_TO_EDGE, "wrapT": CLAMP_TO_EDGE}],
            "accessors": [], "bufferViews": [], "buffers": [],
            "extensions": {"EXT_scml": {"version": "0.1", "views": self.views}},
        }

    @property
    def root(self) -> dict:
        return self.gltf["extensions"]["EXT_scml"]

    def image(self, pixels: np.ndarray, *, alpha: bool = False) -> int:
        """Add a PNG texture and return its texture index."""
        index = len(self.gltf["images"])
        uri = f"{self.name}_{index}.png"
        self.files[uri] = png_bytes(pixels, alpha=alpha)
        self.gltf["images"].append({"uri": uri})
        self.gltf["textures"].append({"source": index, "sampler": 0})
        return index

    def jpeg_image(self, pixels: np.ndarray, quality: int = 90) -> int:
        """Add a baseline 4:4:4 JPEG texture (SCML-QUANT-9) and return its texture index."""
        from PIL import Image
        index = len(self.gltf["images"])
        uri = f"{self.name}_{index}.jpg"
        buffer = io.BytesIO()
        Image.fromarray(pixels).save(buffer, format="JPEG", quality=quality, subsampling=0)
        self.files[uri] = buffer.getvalue()
        self.gltf["images"].append({"uri": uri})
        self.gltf["textures"].append({"source": index, "sampler": 0})
        return index

    def _accessor(self, array: np.ndarray, kind: str, component: int, target: int, bounds: bool = False) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": array.nbytes, "target": target}
        self.blob.extend(array.tobytes())
        self.gltf["bufferViews"].append(view)
        accessor = {"bufferView": len(self.gltf["bufferViews"]) - 1, "componentType": component,
                    "count": int(array.shape[0]), "type": kind}
        if bounds:
            accessor["min"] = [float(v) for v in array.min(axis=0)]
            accessor["max"] = [float(v) for v in array.max(axis=0)]
        self.gltf["accessors"].append(accessor)
        return len(self.gltf["accessors"]) - 1

    def _quad(self, width: float, height: float, material: int, translation: tuple) -> int:
        w, h = width / 2, height / 2
        positions = np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]], np.float32)
        normals = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
        tangents = np.tile(np.array([1, 0, 0, 1], np.float32), (4, 1))
        uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
        indices = np.array([0, 1, 2, 0, 2, 3], np.uint16)
        attributes = {
            "POSITION": self._accessor(positions, "VEC3", 5126, 34962, bounds=True),
            "NORMAL": self._accessor(normals, "VEC3", 5126, 34962),
            "TANGENT": self._accessor(tangents, "VEC4", 5126, 34962),
            "TEXCOORD_0": self._accessor(uvs, "VEC2", 5126, 34962),
        }
        mesh = {"primitives": [{"attributes": attributes, "mode": 4, "material": material,
                                "indices": self._accessor(indices, "SCALAR", 5123, 34963)}]}
        self.gltf["meshes"].append(mesh)
        node = {"mesh": len(self.gltf["meshes"]) - 1}
        if any(translation):
            node["translation"] = [float(v) for v in translation]
        self.gltf["nodes"].append(node)
        self.gltf["scenes"][0]["nodes"].append(len(self.gltf["nodes"]) - 1)
        return len(self.gltf["nodes"]) - 1

    def material(self, extension: dict, base_color: int | None, normal: int | None) -> int:
        pbr = {"metallicFactor": 0.0, "roughnessFactor": 1.0}
        if base_color is None:
            pbr["baseColorFactor"] = [0.5, 0.5, 0.5, 1.0]
        else:
            pbr["baseColorTexture"] = {"index": base_color}
        material = {"pbrMetallicRoughness": pbr, "extensions": {"EXT_scml": extension}}
        if normal is not None:
            material["normalTexture"] = {"index": normal}
        self.gltf["materials"].append(material)
        return len(self.gltf["materials"]) - 1

    def add_view(self, width: int, height: int, extension: dict, *, base_color=None, normal=None,
                 side: str | None = None, tiles: list | None = None, **view_properties) -> int:
        """Add a view (untiled, or with ``tiles`` of (x, y, w, h, extension, base, normal))."""
        index = len(self.views)
        view = {"width": width, "height": height, **view_properties}
        if side:
            view["side"] = side
        self.views.append(view)
        unit = view.get("pixelSize") or 1.0 / height
        column, row = CUBE_NET[side or "front"]
        self._pending = getattr(self, "_pending", [])
        self._pending.append((index, width * unit, height * unit, column, row, extension, base_color, normal, tiles, unit))
        return index

    def _place_views(self) -> None:
        pending = getattr(self, "_pending", [])
        if not pending:
            return
        big_w = max(p[1] for p in pending)
        big_h = max(p[2] for p in pending)
        gap = 0.05 * max(big_w, big_h)
        for index, w, h, column, row, extension, base, normal, tiles, unit in pending:
            centre = (column * (big_w + gap), row * (big_h + gap), 0.0)
            view = self.views[index]
            if not tiles:
                material = self.material({"view": index, **extension}, base, normal)
                view["node"] = self._quad(w, h, material, centre)
                view["material"] = material
                continue
            view["tiles"] = []
            for tile_index, (x, y, tw, th, tile_ext, tile_base, tile_normal) in enumerate(tiles):
                material = self.material({"view": index, "tile": tile_index, **tile_ext}, tile_base, tile_normal)
                offset = ((x + tw / 2) * unit - w / 2, h / 2 - (y + th / 2) * unit, 0.0)
                node = self._quad(tw * unit, th * unit, material, tuple(c + o for c, o in zip(centre, offset)))
                view["tiles"].append({"x": x, "y": y, "width": tw, "height": th, "node": node, "material": material})
        columns = [p[3] for p in pending]
        rows = [p[4] for p in pending]
        cx = (min(columns) + max(columns)) / 2 * (big_w + gap)
        cy = (min(rows) + max(rows)) / 2 * (big_h + gap)
        half_w = ((max(columns) - min(columns)) * (big_w + gap) + big_w) / 2
        half_h = ((max(rows) - min(rows)) * (big_h + gap) + big_h) / 2
        self.gltf["cameras"] = [{"type": "orthographic", "orthographic": {
            "xmag": half_w * 1.05, "ymag": half_h * 1.05, "znear": 0.01, "zfar": 100.0}}]
        self.gltf["nodes"].append({"camera": 0, "translation": [cx, cy, 10.0]})
        self.gltf["scenes"][0]["nodes"].append(len(self.gltf["nodes"]) - 1)

    def write(self, folder: Path) -> Path:
        """Write ``NAME.gltf`` with its ``.bin`` and PNG files into ``folder``."""
        self._place_views()
        folder.mkdir(parents=True, exist_ok=True)
        bin_name = f"{self.name}.bin"
        self.gltf["buffers"] = [{"uri": bin_name, "byteLength": len(self.blob)}]
        for key in ("textures", "images", "cameras"):
            if not self.gltf.get(key):
                self.gltf.pop(key, None)
        if "textures" not in self.gltf:
            self.gltf.pop("samplers", None)
        (folder / bin_name).write_bytes(bytes(self.blob))
        for uri, data in self.files.items():
            (folder / uri).parent.mkdir(parents=True, exist_ok=True)
            (folder / uri).write_bytes(data)
        path = folder / f"{self.name}.gltf"
        path.write_text(json.dumps(self.gltf, indent=2) + "\n", encoding="utf-8")
        return path
