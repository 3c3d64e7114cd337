"""Build the conformance suite's files and manifest from their definitions.

File cases come from the specification's examples (valid) and from
``conformance/file_cases.json`` (one defect each); decoder cases are small
files with known coefficient patterns, built with ``tools/gltf_builder.py``,
whose expected images are computed by ``scml_conformance.decoder`` from the
specification's formulas.  These are self-contained (data URIs); the cases that need files beside them
(pyramid tiles, a GLB, an external annotation page, a kept source) come from ``tools/folder_cases.py``.

Usage: ``python conformance/tools/build_cases.py``.
"""
from __future__ import annotations

import base64
import copy
import io
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SUITE = HERE.parent
ROOT = SUITE.parent
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
# A case file here is one self-contained .gltf; the pyramid example's tiles are files beside it (and 1 MB), so the
# suite's pyramid cases are smaller ones with folders of their own (tools/folder_cases.py).
EXAMPLES_WITH_TILE_FOLDERS = {"pyramid"}
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(SUITE))
from gltf_builder import Builder, png_bytes  # noqa: E402
from scml_conformance import decoder as suite_decoder  # noqa: E402
import folder_cases  # noqa: E402

SUITE_VERSION = "0.1"
WIDTH, HEIGHT = 8, 4
# the third is beyond the HSH clamp; the last is not unit length (a decoder normalises it, SCML-MODEL-1)
LIGHTS = [[0.3, 0.2, 0.932738], [-0.6, 0.1, 0.793725], [math.sin(1.56), 0.0, math.cos(1.56)], [0.0, -0.5, 0.866025],
          [-0.3, 1.05, 1.8]]
DECODER_TOLERANCE = 1 / 1024  # SCML-CONF-3
CODE_REQUIREMENTS = None


def inline(document: dict, folder: Path) -> dict:
    """Replace every external uri by a data URI so that a case is one file."""
    for image in document.get("images", []):
        if "uri" in image and not image["uri"].startswith("data:"):
            mime = "image/jpeg" if image["uri"].endswith(".jpg") else "image/png"
            image["uri"] = f"data:{mime};base64," + base64.b64encode((folder / image["uri"]).read_bytes()).decode()
    for buffer in document.get("buffers", []):
        if "uri" in buffer and not buffer["uri"].startswith("data:"):
            buffer["uri"] = "data:application/octet-stream;base64," + base64.b64encode((folder / buffer["uri"]).read_bytes()).decode()
    annotations = document.get("extensions", {}).get("EXT_scml", {}).get("annotations")
    if annotations and "uri" in annotations:
        external = json.loads((folder / annotations.pop("uri")).read_text())
        annotations.setdefault("items", []).extend(external)
    return document


def _walk(document, pointer):
    parts = [p.replace("~1", "/").replace("~0", "~") for p in pointer.strip("/").split("/")]
    parent = document
    for part in parts[:-1]:
        parent = parent[int(part)] if isinstance(parent, list) else parent[part]
    return parent, (int(parts[-1]) if isinstance(parent, list) else parts[-1])


def apply(document: dict, case: dict) -> dict:
    for pointer, value in case.get("set", []):
        parent, key = _walk(document, pointer)
        parent[key] = copy.deepcopy(value)
    for pointer in case.get("delete", []):
        parent, key = _walk(document, pointer)
        del parent[key]
    if "truncate" in case:
        parent, key = _walk(document, case["truncate"][0])
        parent[key] = parent[key][:case["truncate"][1]]
    if "append" in case:
        parent, key = _walk(document, case["append"][0])
        parent[key].append(copy.deepcopy(case["append"][1]))
    if "png_chunk" in case:
        image, tag = case["png_chunk"]
        document["images"][image]["uri"] = _with_chunk(document["images"][image]["uri"], tag.encode())
    return document


def _with_chunk(uri: str, tag: bytes) -> str:
    """A PNG data URI with an ancillary chunk (for example gAMA) inserted after IHDR."""
    import struct
    import zlib
    data = base64.b64decode(uri.split(",", 1)[1])
    payload = {b"gAMA": struct.pack(">I", 45455), b"sRGB": b"\x00"}.get(tag, b"")
    chunk = struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload) & 0xFFFFFFFF)
    data = data[:33] + chunk + data[33:]
    return "data:image/png;base64," + base64.b64encode(data).decode()


def example_document(name: str) -> dict:
    folder = EXAMPLES / name
    return inline(json.loads((folder / f"{name}.gltf").read_text()), folder)


def _write(path: Path, document: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1) + "\n")


def _finish(builder: Builder) -> dict:
    """The builder's document with every resource inlined."""
    folder = Path(tempfile.mkdtemp(prefix="scml-case-"))
    builder.write(folder)
    document = inline(json.loads((folder / f"{builder.name}.gltf").read_text()), folder)
    for file in folder.iterdir():
        file.unlink()
    folder.rmdir()
    return document


def term_groups(terms: int, channels: int = 3) -> list:
    """One basis term of every channel per plane, [k, n + k, 2n + k] (SCML-QUANT-13), for per-channel vectors."""
    return [[k + c * terms for c in range(channels)] for k in range(terms)]


def consecutive_groups(count: int) -> list:
    """Coefficients 3 at a time in order, the remainder as grey planes."""
    return [list(range(i, min(i + 3, count))) for i in range(0, count - count % 3, 3)] + \
           [[i] for i in range(count - count % 3, count)]


def adobe_rgb_jpeg(pixels: np.ndarray, quality: int = 92) -> bytes:
    """A 4:4:4 JPEG whose three components are R, G and B as stored, marked by Adobe APP14 with transform 0.

    The components are written unconverted (Pillow's YCbCr input mode), and
    the JFIF APP0 segment is replaced by APP14, which tells a JPEG decoder
    not to apply the YCbCr to RGB conversion.
    """
    from PIL import Image
    buffer = io.BytesIO()
    Image.frombytes("YCbCr", (pixels.shape[1], pixels.shape[0]), np.ascontiguousarray(pixels, np.uint8).tobytes()) \
        .save(buffer, format="JPEG", quality=quality, subsampling=0)
    data = buffer.getvalue()
    assert data[2:4] == b"\xff\xe0", "Pillow wrote no JFIF APP0 segment first"
    app0_length = int.from_bytes(data[4:6], "big")
    app14 = b"Adobe" + bytes([0, 100, 0, 0, 0, 0, 0])  # version 100, flags 0, 0, transform 0 (RGB)
    segment = b"\xff\xee" + (len(app14) + 2).to_bytes(2, "big") + app14
    return data[:2] + segment + data[4 + app0_length:]


def _add_jpeg(builder: Builder, data: bytes) -> int:
    index = len(builder.gltf["images"])
    uri = f"{builder.name}_{index}.jpg"
    builder.files[uri] = data
    builder.gltf["images"].append({"uri": uri})
    builder.gltf["textures"].append({"source": index, "sampler": 0})
    return index


def _planes(builder: Builder, rng, count: int, bits: int, jpeg: str | None = None, tile_width: int = WIDTH,
            groups: list | None = None, ranges: dict | None = None) -> list:
    """Random texels for ``count`` coefficients in ``groups`` (default: 3 per RGB plane, the remainder grey).

    ``jpeg`` is None (PNG), ``jfif`` or ``adobe``; ``ranges`` maps a
    coefficient index to its (offset, scale).
    """
    levels = (1 << bits) - 1
    dtype = np.uint16 if bits == 16 else np.uint8
    planes = []
    for group in groups or consecutive_groups(count):
        texels = rng.integers(0, levels + 1, size=(HEIGHT, tile_width, len(group))).astype(dtype)
        offset = [round(float(rng.uniform(-0.1, 0.2)), 6) for _ in group]
        scale = [round(float(rng.uniform(0.05, 0.35)), 6) for _ in group]
        for position, index in enumerate(group):
            if ranges and index in ranges:
                offset[position], scale[position] = ranges[index]
        if jpeg:
            # smooth texels, as real coefficient planes are: JPEG of noise would say nothing about decoders
            ramp = np.linspace(0, 1, WIDTH)[None, :, None] * np.linspace(0.3, 1, HEIGHT)[:, None, None]
            texels = np.rint(ramp * rng.uniform(100, 255, size=len(group))).astype(np.uint8)
            if len(group) == 3:
                texels[..., 1] = 255 - texels[..., 1]  # chroma far from neutral, so that colour transforms differ
            if jpeg == "adobe" and len(group) == 3:
                image = _add_jpeg(builder, adobe_rgb_jpeg(texels))
            else:
                image = builder.jpeg_image(texels if len(group) == 3 else texels[..., 0])
        else:
            image = builder.image(texels if len(group) == 3 else texels[..., 0])
        plane = {"texture": {"index": image}, "coefficients": group, "offset": offset, "scale": scale}
        if bits == 16:
            plane["bitDepth"] = 16
        planes.append(plane)
    return planes


def _lights_acquisition(directions, length_error: float = 0.0) -> dict:
    """Lights with the given directions; ``length_error`` makes their lengths 1 ± that (alternately, SCML-ACQ-1)."""
    lights = []
    for index, d in enumerate(directions):
        d = np.asarray(d, np.float64) / np.linalg.norm(d) * (1 + (length_error if index % 2 == 0 else -length_error))
        lights.append({"direction": [round(float(v), 6) for v in d]})
    return {"lights": lights}


def _ring_directions() -> np.ndarray:
    return np.array([[math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]
                     for e in (math.radians(30), math.radians(60)) for a in np.linspace(0, 2 * math.pi, 6, endpoint=False)])


def _pca_model(builder, rng, kind: str, color_model: str, bits: int, centres: int, **properties) -> dict:
    components = [3] if color_model == "rgb" else [2, 1, 1]
    size = (components[0] + 1) * centres * 3 if color_model == "rgb" else sum((k + 1) * centres for k in components)
    model = {"id": "m", "type": kind, "colorModel": color_model, "components": components, **properties,
             "basis": [round(float(v), 6) for v in rng.uniform(-0.3, 0.6, size)],
             "planes": _planes(builder, rng, sum(components), bits)}
    return model


def _reorder_materials(document: dict) -> dict:
    """Reverse the order of the materials, so that view 0's material is not materials[0]."""
    count = len(document["materials"])
    document["materials"].reverse()
    remap = {i: count - 1 - i for i in range(count)}
    for view in document["extensions"]["EXT_scml"]["views"]:
        view["material"] = remap[view["material"]]
    for mesh in document["meshes"]:
        for primitive in mesh["primitives"]:
            primitive["material"] = remap[primitive["material"]]
    return document


BASE_REQUIREMENTS = ["SCML-QUANT-1", "SCML-QUANT-5", "SCML-QUANT-10", "SCML-MODEL-1", "SCML-MODEL-3", "SCML-CONF-3",
                     "SCML-COMPAT-4"]


def decoder_case(name: str, seed: int) -> tuple[dict, list]:
    """The document of decoder case ``name`` and the requirements it exercises."""
    rng = np.random.default_rng(seed)
    builder = Builder(name)
    kind, _, rest = name.partition("-")
    bits = 16 if name.endswith("16") else 8
    requirements = list(BASE_REQUIREMENTS)
    directions = _ring_directions()
    builder.root["acquisitions"] = [_lights_acquisition(directions)]
    extension = {}
    if kind == "ptm":
        color_model = "lrgb" if rest.startswith("lrgb") else "rgb"
        if color_model == "rgb":
            planes = _planes(builder, rng, 18, bits, groups=term_groups(6))
        else:
            # a luminance above 1 times colours below 1: the product, not the luminance, is clamped (SCML-MODEL-3)
            planes = _planes(builder, rng, 9, bits, ranges={5: (0.6, 0.8), 6: (0.1, 0.8), 7: (0.1, 0.8), 8: (0.1, 0.8)})
        model = {"id": "m", "type": "ptm", "colorModel": color_model, "planes": planes}
        requirements += ["SCML-PTM-1", "SCML-PTM-2" if color_model == "rgb" else "SCML-PTM-3"]
    elif kind == "tiles":
        tiles = []
        for x in (0, WIDTH // 2):
            model = {"id": "m", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits, tile_width=WIDTH // 2)}
            tiles.append((x, 0, WIDTH // 2, HEIGHT, {"models": [model]}, None, None))
        builder.add_view(WIDTH, HEIGHT, {}, tiles=tiles, acquisition=0)
        return _finish(builder), requirements + ["SCML-HSH-1", "SCML-TILE-2", "SCML-TILE-3", "SCML-TILE-4"]
    elif kind == "compat":
        unsupported = {"id": "future", "type": "ptm", "colorModel": "spectral", "planes": _planes(builder, rng, 3, bits)}
        model = {"id": "m", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits)}
        extension["models"] = [unsupported, model]
        builder.add_view(WIDTH, HEIGHT, extension, acquisition=0)
        return _finish(builder), requirements + ["SCML-COMPAT-1", "SCML-COMPAT-2", "SCML-HSH-1"]
    elif kind == "fallback":
        # no model this suite's decoders support: the core material's base colour is the output (SCML-COMPAT-7)
        future = {"id": "future", "type": "spectralPtm", "planes": _planes(builder, rng, 3, bits)}
        odd = {"id": "odd", "type": "ptm", "colorModel": "spectral", "planes": _planes(builder, rng, 3, bits)}
        base = builder.image(rng.integers(0, 256, size=(HEIGHT, WIDTH, 3)).astype(np.uint8))
        builder.add_view(WIDTH, HEIGHT, {"models": [future, odd]}, base_color=base, acquisition=0)
        document = _finish(builder)
        document["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [0.8, 0.55, 0.95, 1.0]
        return document, requirements + ["SCML-COMPAT-1", "SCML-COMPAT-2", "SCML-COMPAT-7"]
    elif kind == "hsh" and "420" in rest:
        # one 4:2:0 JPEG plane carried from a legacy source (SCML-QUANT-14), colours in blocks of 3 pixels: every
        # chroma edge falls inside a 2 x 2 chroma cell or on its border, where nearest, box and co-sited upsampling
        # differ from SCML-QUANT-15 by tens of levels
        width, height = 24, 12
        blocks = rng.choice([24, 232], size=(-(-height // 3), -(-width // 3), 3))
        texels = blocks.repeat(3, 0).repeat(3, 1)[:height, :width].astype(np.uint8)
        from PIL import Image
        buffer = io.BytesIO()
        Image.fromarray(texels).save(buffer, format="JPEG", quality=95, subsampling=2)
        planes = [{"texture": {"index": _add_jpeg(builder, buffer.getvalue())}, "coefficients": [0, 4, 8],
                   "offset": [0.0, 0.0, 0.0], "scale": [2.4, 2.4, 2.4]}]
        # the other terms small, so that the relit output follows the JPEG plane's texels; the plane's scale of 2.4
        # makes its term nearly all of the output (up to 0.96), so a one-level chroma error stands out against the
        # tolerance's 1/1024: the decoder that rounds both phases alike fails at 157 % of it (116 % at scale 0.9)
        grey = [{"texture": {"index": builder.image(rng.integers(0, 256, size=(height, width)).astype(np.uint8))},
                 "coefficients": [index], "offset": [-0.005], "scale": [0.01]} for index in (1, 2, 3, 5, 6, 7, 9, 10, 11)]
        model = {"id": "m", "type": "hsh", "order": 1, "planes": planes + grey}
        builder.root["processing"] = [{"software": "scml-conformance", "operation": "import",
                                       "source": "plane_0.jpg (Relight 4:2:0 JPEG)",
                                       "parameters": {"sampling": "4:2:0", "quality": 95}}]
        builder.add_view(width, height, {"models": [model]}, acquisition=0)
        return _finish(builder), requirements + ["SCML-HSH-1", "SCML-HSH-3", "SCML-CONF-4", "SCML-CONF-11",
                                                 "SCML-QUANT-12", "SCML-QUANT-14", "SCML-QUANT-15"]
    elif kind == "hsh":
        order = int(rest[0])
        jpeg = "adobe" if "adobe" in rest else "jfif" if "jpeg" in rest else None
        n = (order + 1) ** 2
        groups = [[0, 1, 2]] + [[i] for i in range(3, 3 * n)] if "grey" in rest else \
            term_groups(n) if order == 2 else None
        signal = "linear" if "linear" in rest else None
        model = {"id": "m", "type": "hsh", "order": order, "planes": _planes(builder, rng, 3 * n, bits, jpeg=jpeg, groups=groups)}
        if signal:
            model["signal"] = signal
            requirements += ["SCML-MODEL-2"]
        requirements += ["SCML-HSH-1", "SCML-HSH-2", "SCML-HSH-3"] + (["SCML-CONF-4", "SCML-QUANT-12"] if jpeg else [])
    elif kind == "band":
        # bands [visible (3), NIR (1)] or [NIR (1), visible (3)]; the model is in band 1 (SCML-BAND-5, SCML-CONF-10)
        grey_second = rest.startswith("grey")
        nir = {"name": "NIR", "wavelengthRange": [850, 870], "channels": 1}
        visible = {"name": "visible", "wavelengthRange": [400, 700]}
        builder.root["bands"] = [visible, nir] if grey_second else [nir, visible]
        channels = 1 if grey_second else 3
        model = {"id": "m", "type": "hsh", "order": 1, "band": 1,
                 "planes": _planes(builder, rng, 4 * channels, bits)}
        requirements += ["SCML-HSH-1", "SCML-HSH-3", "SCML-BAND-5"] + (["SCML-CONF-10"] if grey_second else [])
    elif kind == "views":
        # two views, view 0's material last, viewer.model naming a model of view 1 only (SCML-VIEW-3, SCML-COMPAT-8)
        first = {"id": "m", "type": "ptm", "colorModel": "rgb", "planes": _planes(builder, rng, 18, bits)}
        other = {"id": "back", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits)}
        builder.add_view(WIDTH, HEIGHT, {"models": [first]}, side="front", acquisition=0)
        builder.add_view(WIDTH, HEIGHT, {"models": [other]}, side="back", acquisition=0)
        builder.root["viewer"] = {"model": "back"}
        return _reorder_materials(_finish(builder)), requirements + ["SCML-PTM-1", "SCML-PTM-2", "SCML-VIEW-3", "SCML-COMPAT-8"]
    elif kind == "viewer":
        # viewer.model names the second model of view 0 (SCML-COMPAT-4)
        first = {"id": "first", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits)}
        second = {"id": "second", "type": "ptm", "colorModel": "rgb", "planes": _planes(builder, rng, 18, bits)}
        builder.root["viewer"] = {"model": "second"}
        builder.add_view(WIDTH, HEIGHT, {"models": [first, second]}, acquisition=0)
        return _finish(builder), requirements + ["SCML-PTM-1", "SCML-PTM-2"]
    elif kind == "rbf":
        requirements += ["SCML-RBF-1", "SCML-RBF-3", "SCML-RBF-4", "SCML-RBF-5", "SCML-RBF-9"]
        color_model = "ycocg" if "ycocg" in rest else "ycc" if "ycc" in rest else "rgb"
        properties = {"sigma": 0.5, "cutoff": 0.001}
        centres = len(directions)
        if "fallback" in rest:
            directions = hemisphere_directions(1001)
            builder.root["acquisitions"] = [_lights_acquisition(directions)]
            properties["sigma"], centres = 100.0, len(directions)
            requirements += ["SCML-RBF-2"]
        elif "nonunit" in rest:
            # centre lights 1 ± 0.00095 long, as SCML-ACQ-1 allows: a decoder normalises them (SCML-RBF-8)
            builder.root["acquisitions"] = [_lights_acquisition(directions, length_error=0.00095)]
            properties["sigma"] = 0.2
            requirements += ["SCML-RBF-8", "SCML-ACQ-1"]
        elif "subset" in rest:
            properties["lights"] = [7, 2, 9, 0, 4, 11, 5]
            centres = len(properties["lights"])
        elif "tie" in rest:
            # two centres mirrored in x around the light (0, 0.3, ·): every weight ≤ cutoff 0.5, a tie of nearest centres
            tie = [[0.4, 0.3, 0.866025], [-0.4, 0.3, 0.866025], [0.0, -0.7, 0.714143], [0.8, -0.3, 0.519615],
                   [-0.8, -0.3, 0.519615]]
            builder.root["acquisitions"] = [_lights_acquisition(tie)]
            properties.update(sigma=0.6, cutoff=0.5)
            centres = len(tie)
            requirements += ["SCML-RBF-2"]
        model = _pca_model(builder, rng, "rbf", color_model, bits, centres, **properties)
        if "nonunit" in rest:
            # a mean that alternates between neighbouring centres, as the lengths do: the blend shows any reweighting
            for i in range(centres):
                for c in range(3):
                    model["basis"][i * 3 + c] = round(0.5 + (1.5 if i % 2 == 0 else -1.5) * (1 - 0.2 * c), 6)
    elif kind == "bilinear":
        color_model = "ycocg" if "ycocg" in rest else "rgb"
        model = _pca_model(builder, rng, "bilinear", color_model, bits, 25, resolution=5)
        requirements += ["SCML-BLN-1", "SCML-BLN-2", "SCML-RBF-9"]
    elif kind == "lambertian":
        normals = rng.normal(size=(HEIGHT, WIDTH, 3))
        normals[..., 2] = np.abs(normals[..., 2]) + 0.5
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        if bits == 16:
            # 16-bit maps with explicit offsets and scales and a linear albedo (SCML-MAP-9, SCML-MAP-3)
            normal_offset, normal_scale = [-1.1, -1.05, -0.05], [2.2, 2.1, 1.1]
            normal_texels = np.rint((normals - normal_offset) / normal_scale * 65535).astype(np.uint16)
            albedo = rng.integers(0, 65536, size=(HEIGHT, WIDTH, 3)).astype(np.uint16)
            base, normal = None, None
            maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": builder.image(albedo)},
                     "bitDepth": 16, "transfer": "linear", "offset": [0.05, 0.02, 0.0], "scale": [0.9, 1.1, 1.05]},
                    {"semantic": "normal", "method": "photometricStereo", "texture": {"index": builder.image(normal_texels)},
                     "bitDepth": 16, "offset": normal_offset, "scale": normal_scale}]
        elif "range" in rest:
            # sRGB albedo whose offset and scale reach outside [0, 1]: clamped before the EOTF (SCML-MAP-10)
            albedo = rng.integers(0, 256, size=(HEIGHT, WIDTH, 3)).astype(np.uint8)
            base = None
            normal = builder.image(np.rint((normals + 1) / 2 * 255).astype(np.uint8))
            maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": builder.image(albedo)},
                     "offset": [-0.1, -0.1, -0.1], "scale": [1.3, 1.3, 1.3]},
                    {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal}}]
        else:
            albedo = rng.integers(0, 256, size=(HEIGHT, WIDTH, 3)).astype(np.uint8)
            base = builder.image(albedo)
            normal = builder.image(np.rint((normals + 1) / 2 * 255).astype(np.uint8))
            maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": base}},
                    {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal}}]
        model = {"id": "m", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
        requirements += ["SCML-LAMB-1", "SCML-MAP-1", "SCML-MAP-3", "SCML-MAP-9", "SCML-MAP-10", "SCML-CONF-5"]
        builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
        return _finish(builder), requirements
    extension["models"] = [model]
    builder.add_view(WIDTH, HEIGHT, extension, acquisition=0)
    return _finish(builder), requirements


def hemisphere_directions(count: int) -> np.ndarray:
    """``count`` directions spread over the upper hemisphere (a Fibonacci spiral)."""
    i = np.arange(count) + 0.5
    z = 1 - i / count * 0.9
    azimuth = math.pi * (3 - math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(azimuth), r * np.sin(azimuth), z], -1)


DECODER_CASES = ["ptm-rgb-8", "ptm-lrgb-16", "hsh-1-8", "hsh-2-16", "hsh-3-16", "hsh-2-jpeg", "rbf-rgb-16",
                 "rbf-ycc-8", "rbf-fallback-8", "lambertian-8", "tiles-hsh1-8", "compat-unknown-colour-model-8",
                 "rbf-ycocg-8", "bilinear-rgb-16", "bilinear-ycocg-8", "rbf-nonunit-centres-16", "rbf-subset-8",
                 "rbf-tie-8", "lambertian-maps-16", "lambertian-range-8", "band-grey-second-8", "band-rgb-second-8",
                 "hsh-2-linear-16", "views-viewer-elsewhere-8", "viewer-model-8", "hsh-1-jpeg-grey", "hsh-1-jpeg-adobe",
                 "fallback-core-8", "hsh-1-jpeg420"]
# lights at or below the horizon, which a decoder rejects (SCML-MODEL-6), and the case that asks for them
REJECTED_LIGHTS = [[0.6, 0.0, -0.1], [0.8, 0.6, 0.0]]
REJECTING_CASE = "hsh-1-8"
# files that are not JSON at all: (name, base example, characters kept, code, pointer)
RAW_FILE_CASES = [("json-cut-short", "lambertian", 200, "INVALID_JSON", "")]
# cases with lights of their own: the tie light is equidistant from the two nearest centres
CASE_LIGHTS = {"rbf-tie-8": [[0.0, 0.3, 0.953939], [0.0, 0.6, 1.6], [0.45, 0.25, 0.857]] + LIGHTS[:2]}


def jpeg_tolerance(document: dict, light) -> float:
    """SCML-CONF-4: 1/1024 plus one 8-bit level of every coefficient times its basis function."""
    model = document["materials"][0]["extensions"]["EXT_scml"]["models"][0]
    n = (model["order"] + 1) ** 2
    l = np.asarray(light) / np.linalg.norm(light)
    basis = np.abs(suite_decoder.Decoder().hsh_terms(l, n))
    per_channel = [0.0, 0.0, 0.0]
    for plane in model["planes"]:
        for channel, index in enumerate(plane["coefficients"]):
            per_channel[index // n] += abs(plane["scale"][channel]) * basis[index % n] / 255
    return DECODER_TOLERANCE + max(per_channel)


def _requirements_of(codes: list[str]) -> list[str]:
    registry = ROOT / "validator" / "ISSUES.md"
    table = {}
    for line in registry.read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].isupper():
            table[cells[0]] = [r.strip() for r in cells[3].split(",")]
    return sorted({r for code in codes for r in table.get(code, [])})


def build(out: Path = SUITE) -> dict:
    """Write every case file under ``out`` and return the manifest."""
    cases = []
    for path in sorted(EXAMPLES.glob("*/*.gltf")):
        name = path.stem
        if name in EXAMPLES_WITH_TILE_FOLDERS:
            continue
        target = out / "files" / "valid" / f"{name}.gltf"
        _write(target, example_document(name))
        cases.append({"id": f"valid-{name}", "kind": "file", "path": str(target.relative_to(out)), "valid": True,
                      "required": True, "description": f"The specification's {name} example.",
                      "requirements": ["SCML-CONF-1"], "errors": []})
    definitions = json.loads((SUITE / "file_cases.json").read_text())["cases"]
    for case in definitions:
        document = apply(example_document(case["base"]), case)
        target = out / "files" / "invalid" / f"{case['name']}.gltf"
        _write(target, document)
        severity = case.get("severity", 0)
        entry = {"id": case["name"], "kind": "file", "path": str(target.relative_to(out)),
                 "valid": severity != 0 and not case.get("also"),
                 "required": severity == 0, "description": f"{case['base']} example with one defect: {case['name'].replace('-', ' ')}.",
                 "requirements": sorted(set(_requirements_of([case["code"]])) | set(case.get("requirements", []))),
                 "errors": [{"code": case["code"], "pointer": case["pointer"], "severity": severity}],
                 "alsoAllowed": case.get("also", []),
                 "violates": case.get("violates") or _requirements_of([case["code"]])}
        cases.append(entry)
    for name, base, characters, code, pointer in RAW_FILE_CASES:
        target = out / "files" / "invalid" / f"{name}.gltf"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(example_document(base), indent=1)[:characters])
        cases.append({"id": name, "kind": "file", "path": str(target.relative_to(out)), "valid": False, "required": True,
                      "description": f"{base} example cut after {characters} characters: not JSON.",
                      "requirements": _requirements_of([code]), "errors": [{"code": code, "pointer": pointer, "severity": 0}],
                      "alsoAllowed": [], "violates": _requirements_of([code])})
    cases += build_folder_file_cases(out)
    for index, name in enumerate(DECODER_CASES):
        document, requirements = decoder_case(name, seed=100 + index)
        folder = out / "decoder" / name
        if folder.is_dir():
            shutil.rmtree(folder)
        _write(folder / f"{name}.gltf", document)
        expected = []
        lights = CASE_LIGHTS.get(name, LIGHTS)
        for l_index, light in enumerate(lights):
            values = suite_decoder.evaluate(folder / f"{name}.gltf", light)
            image = folder / f"expected_{l_index}.png"
            image.write_bytes(png_bytes(np.rint(values * 65535).astype(np.uint16)))
            entry = {"light": light, "image": str(image.relative_to(out))}
            if "jpeg" in name:
                entry["tolerance"] = round(jpeg_tolerance(document, light), 8)
            expected.append(entry)
        if name == REJECTING_CASE:
            expected += [{"light": light, "reject": True} for light in REJECTED_LIGHTS]
            requirements = requirements + ["SCML-MODEL-6"]
        cases.append({"id": f"decoder-{name}", "kind": "decoder", "path": str((folder / f"{name}.gltf").relative_to(out)),
                      "valid": True, "required": True, "description": f"Decoder case {name}: known coefficient patterns, "
                      f"{len(lights)} lights (one beyond the HSH clamp, one not of unit length).", "requirements": sorted(set(requirements)),
                      "tolerance": DECODER_TOLERANCE, "expected": expected})
    cases += build_pyramid_decoder_cases(out)
    return {"suite": "EXT_scml conformance", "version": SUITE_VERSION, "cases": cases}


def build_folder_file_cases(out: Path) -> list:
    """The file cases of tools/folder_cases.py, each in a folder of its own (or on the file of a valid case)."""
    cases, paths = [], {}
    for kind, definitions in (("valid", folder_cases.VALID_FOLDER_CASES), ("invalid", folder_cases.INVALID_FOLDER_CASES)):
        for case in definitions:
            if case.same_file_as:
                path = paths[case.same_file_as]
            else:
                path = case.make(out / "files" / kind / case.name)
                paths[case.name] = path
            entry = {"id": f"valid-{case.name}" if kind == "valid" else case.name, "kind": "file",
                     "path": str(path.relative_to(out))}
            if kind == "valid":
                entry.update(valid=True, required=True, description=case.description,
                             requirements=sorted({"SCML-CONF-1", *case.requirements}), errors=[])
            else:
                entry.update(valid=case.severity != 0 and not case.also, required=case.severity == 0,
                             description=case.description or f"a case in a folder of its own with one defect: "
                                                             f"{case.name.replace('-', ' ')}.",
                             requirements=sorted(set(_requirements_of([case.code])) | set(case.requirements)),
                             errors=[{"code": case.code, "pointer": case.pointer, "severity": case.severity}],
                             alsoAllowed=case.also, violates=case.violates or _requirements_of([case.code]))
            if case.deep:
                entry["deep"] = True
            cases.append(entry)
    return cases


def build_pyramid_decoder_cases(out: Path) -> list:
    """Decoder cases of pyramid views: a level and a region of it, evaluated from the level's tiles."""
    cases = []
    for name in folder_cases.DECODER_PYRAMIDS:
        path, case = folder_cases.write_decoder_pyramid(name, out / "decoder" / name)
        document = json.loads(path.read_text())
        expected = []
        for l_index, light in enumerate(LIGHTS):
            values = suite_decoder.evaluate(path, light, case.level, list(case.region))
            image = path.parent / f"expected_{l_index}.png"
            image.write_bytes(png_bytes(np.rint(values * 65535).astype(np.uint16)))
            entry = {"light": light, "image": str(image.relative_to(out))}
            if case.spec.jpeg_quality is not None:
                entry["tolerance"] = round(jpeg_tolerance(document, light), 8)
            expected.append(entry)
        x, y, w, h = case.region
        cases.append({"id": f"decoder-{name}", "kind": "decoder", "path": str(path.relative_to(out)), "valid": True,
                      "required": True, "description": f"Decoder case {name}: level {case.level} of a pyramid view, the "
                      f"{w} × {h} region at ({x}, {y}), read from the level's tiles; {len(LIGHTS)} lights.",
                      "requirements": sorted(set(BASE_REQUIREMENTS + case.requirements)), "tolerance": DECODER_TOLERANCE,
                      "level": case.level, "region": list(case.region), "expected": expected})
    return cases


def render(manifest: dict) -> str:
    return json.dumps(manifest, indent=1) + "\n"


def main() -> int:
    manifest = build()
    (SUITE / "manifest.json").write_text(render(manifest))
    print(f"{len(manifest['cases'])} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
