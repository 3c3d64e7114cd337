"""Cases that a single self-contained ``.gltf`` cannot hold: pyramid views with their tile folders, a ``.glb``,
files beside the asset (an external annotation page, a kept source photograph, a PNG read past 256 KiB) and
defects only the deep mode of a validator finds (decoded normals, pyramid levels).

Each folder case is written to a folder of its own (``files/valid/<name>/``, ``files/invalid/<name>/`` or
``decoder/<name>/``) holding ``<name>.gltf`` (or ``.glb``) and every file it names; ``build_cases.py`` calls
:func:`file_cases` and :func:`decoder_documents`.  The pyramids' coarser levels are derived with
``tools/pyramid_example.py``, the functions that write the specification's pyramid example, and the suite's
validator test checks them in deep mode (``valid-pyramid-deep``).
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import shutil
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from gltf_builder import Builder, png_bytes
from pyramid_example import add_pyramid_image, halve_linear, halve_normals, halve_srgb, levels_of, tile_rectangles

# a view of odd width and height: the last column and row of every level halve to one pixel (SCML-PYR-1)
PYRAMID_WIDTH, PYRAMID_HEIGHT = 37, 22
FILE_TILE_SIZE, FILE_OVERLAP, BASE_LEVEL = 16, 1, 4
DECODER_TILE_SIZE, DECODER_OVERLAP = 8, 2
TILES = "tiles"  # the folder of every pyramid image, beside the .gltf
MATERIAL = "/materials/0/extensions/EXT_scml"


# --- pyramids -------------------------------------------------------------------------------------
def _ring_lights() -> list:
    return [{"direction": [round(math.cos(e) * math.cos(a), 6), round(math.cos(e) * math.sin(a), 6), round(math.sin(e), 6)]}
            for e in (math.radians(30), math.radians(60)) for a in np.linspace(0, 2 * math.pi, 6, endpoint=False)]


def _smooth_texels(rng, spec, channels: int, bits: int) -> np.ndarray:
    """Texels of a smooth field with some noise, as coefficient planes are (JPEG of pure noise says nothing)."""
    y, x = np.mgrid[0:spec.height, 0:spec.width]
    levels = (1 << bits) - 1
    out = []
    for _ in range(channels):
        fx, fy, phase = rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4), rng.uniform(0, 2 * math.pi)
        field_ = 0.5 + 0.35 * np.sin(fx * x + phase) * np.cos(fy * y) + rng.normal(0, 0.04, x.shape)
        out.append(np.clip(field_, 0, 1) * levels)
    return np.rint(np.stack(out, -1)).astype(np.uint16 if bits == 16 else np.uint8)


def _unit_normals(rng, spec) -> np.ndarray:
    normals = rng.normal(size=(spec.height, spec.width, 3))
    normals[..., 2] = np.abs(normals[..., 2]) + 0.6
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def _jpeg(texels: np.ndarray, quality: int) -> bytes:
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(texels[..., 0] if texels.shape[-1] == 1 else texels).save(buffer, format="JPEG", quality=quality,
                                                                             subsampling=0)
    return buffer.getvalue()


@dataclass
class PyramidSpec:
    """What one pyramid document holds: its model, tile geometry and tile container."""

    name: str
    model: str = "ptm-lrgb"  # ptm-lrgb (3 planes and albedo + normal maps), hsh1 (4 planes) or lambertian (2 maps)
    bits: int = 8
    tile_size: int = FILE_TILE_SIZE
    overlap: int = FILE_OVERLAP
    jpeg_quality: int | None = None  # JPEG tiles (independently compressed, so neighbours' overlaps differ)
    normal_halve: Callable | None = None  # a wrong derivation of the normal map's coarser levels, for an invalid case
    width: int = PYRAMID_WIDTH
    height: int = PYRAMID_HEIGHT
    base_level: int = BASE_LEVEL
    levels: dict = field(default_factory=dict)  # pyramid uri -> texels of every level, coarsest first (filled in)


def _add_pyramid(builder: Builder, spec: PyramidSpec, uri: str, full: np.ndarray, halve) -> int:
    """Tiles of every level of one pyramid image; returns the texture index of its base level."""
    levels = levels_of(full, halve)
    spec.levels[uri] = levels
    base = levels[spec.base_level]
    if spec.jpeg_quality is None:
        add_pyramid_image(builder, uri, levels, spec.tile_size, spec.overlap)
        return builder.image(base[..., 0] if base.shape[-1] == 1 else base)
    for level, texels in enumerate(levels):
        for column, row, x0, y0, x1, y1 in tile_rectangles(texels.shape[1], texels.shape[0], spec.tile_size, spec.overlap):
            builder.files[f"{uri}_files/{level}/{column}_{row}.jpg"] = _jpeg(texels[y0:y1, x0:x1], spec.jpeg_quality)
    index = len(builder.gltf["images"])
    builder.files[f"{builder.name}_{index}.jpg"] = _jpeg(base, spec.jpeg_quality)
    builder.gltf["images"].append({"uri": f"{builder.name}_{index}.jpg"})
    builder.gltf["textures"].append({"source": index, "sampler": 0})
    return index


def _plane(builder, spec, rng, uri: str, coefficients: list) -> dict:
    texels = _smooth_texels(rng, spec, len(coefficients), spec.bits)
    plane = {"texture": {"index": _add_pyramid(builder, spec, uri, texels, lambda t: halve_linear(t, spec.bits))},
             "coefficients": coefficients,
             "offset": [round(float(rng.uniform(-0.6, 0.1)), 6) for _ in coefficients],
             "scale": [round(float(rng.uniform(0.4, 1.2)), 6) for _ in coefficients],
             "pyramid": {"uri": uri}}
    if spec.bits == 16:
        plane["bitDepth"] = 16
    return plane


def pyramid_builder(spec: PyramidSpec, seed: int) -> Builder:
    """A pyramid view (by default 37 × 22, base level 4: 10 × 6), every level's tiles in ``tiles/``."""
    rng = np.random.default_rng(seed)
    builder = Builder(spec.name)
    builder.root["acquisitions"] = [{"lights": _ring_lights()}]
    planes, maps, base_color, normal = [], [], None, None
    if spec.model in ("ptm-lrgb", "lambertian"):
        albedo = rng.integers(30, 256, size=(spec.height, spec.width, 3)).astype(np.uint8)
        normal_levels = 16 if spec.bits == 16 else 8
        normal_texels = np.rint((_unit_normals(rng, spec) + 1) / 2 * ((1 << normal_levels) - 1))
        normal_texels = normal_texels.astype(np.uint16 if normal_levels == 16 else np.uint8)
        halve_normal = spec.normal_halve or (lambda t: halve_normals(t, bits=normal_levels))
        base_color = _add_pyramid(builder, spec, f"{TILES}/v0-map-0", albedo, halve_srgb)
        normal = _add_pyramid(builder, spec, f"{TILES}/v0-map-1", normal_texels, halve_normal)
        maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": base_color},
                 "pyramid": {"uri": f"{TILES}/v0-map-0"}},
                {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal},
                 "pyramid": {"uri": f"{TILES}/v0-map-1"}}]
        if normal_levels == 16:
            maps[1]["bitDepth"] = 16
    if spec.model == "ptm-lrgb":
        planes = [_plane(builder, spec, rng, f"{TILES}/v0-ptm-{i}", [3 * i, 3 * i + 1, 3 * i + 2]) for i in range(3)]
        model = {"id": "ptm", "type": "ptm", "colorModel": "lrgb", "planes": planes}
    elif spec.model == "hsh1":
        planes = [_plane(builder, spec, rng, f"{TILES}/v0-hsh-{k}", [k, 4 + k, 8 + k]) for k in range(4)]
        model = {"id": "hsh", "type": "hsh", "order": 1, "planes": planes}
    else:
        model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
    extension = {"models": [model]}
    if maps:
        extension["maps"] = maps
    builder.add_view(spec.width, spec.height, extension, base_color=base_color, normal=normal, acquisition=0,
                     pyramid={"tileSize": spec.tile_size, "overlap": spec.overlap, "baseLevel": spec.base_level})
    return builder


def write_builder(builder: Builder, folder: Path) -> Path:
    """Write the builder's document and files into an empty ``folder``; without the .dzi descriptors (SCML-PYR-9 is a SHOULD)."""
    if folder.exists():
        shutil.rmtree(folder)
    builder.files = {uri: data for uri, data in builder.files.items() if not uri.endswith(".dzi")}
    return builder.write(folder)


# --- editing a case folder ------------------------------------------------------------------------
def _read_png(data: bytes) -> np.ndarray:
    import png
    width, height, rows, info = png.Reader(bytes=data).read_flat()
    dtype = np.uint16 if info["bitdepth"] == 16 else np.uint8
    return np.asarray(rows, dtype).reshape(height, width, info["planes"])


def _edit_png(path: Path, change: Callable[[np.ndarray], np.ndarray]) -> None:
    pixels = change(_read_png(path.read_bytes()).copy())
    path.write_bytes(png_bytes(pixels[..., 0] if pixels.shape[-1] == 1 else pixels))


def _edit_json(path: Path, change: Callable[[dict], None]) -> None:
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document, indent=1) + "\n")


def _view(document: dict) -> dict:
    return document["extensions"]["EXT_scml"]["views"][0]


def _bump(pixels: np.ndarray, y: int, x: int, amount: int = 60) -> np.ndarray:
    top = 65535 if pixels.dtype == np.uint16 else 255
    pixels[y, x] = (pixels[y, x].astype(np.int64) + amount) % (top + 1)
    return pixels


def _base_texture(folder: Path, document: dict, entry: dict) -> Path:
    return folder / document["images"][document["textures"][entry["texture"]["index"]]["source"]]["uri"]


def _png_with_chunk_after(data: bytes, filler: int, tag: bytes, payload: bytes) -> bytes:
    """A PNG with a private ancillary chunk of ``filler`` bytes, then chunk ``tag``, after IHDR (before IDAT)."""
    def chunk(name: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + name + body + struct.pack(">I", zlib.crc32(name + body) & 0xFFFFFFFF)
    return data[:33] + chunk(b"scMl", bytes(filler)) + chunk(tag, payload) + data[33:]


def _glb(document: dict, blob: bytes | None) -> bytes:
    """A GLB container of ``document`` and, when given, a BIN chunk of ``blob``."""
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if blob is not None:
        blob += bytes(-len(blob) % 4)
        chunks += struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


@dataclass
class FolderCase:
    """A file case in a folder of its own: how it is made, and what a validator reports on it."""

    name: str
    make: Callable[[Path], Path] | None  # writes the case into the (empty) folder and returns the file to validate
    code: str | None = None
    pointer: str = ""
    severity: int = 0
    deep: bool = False
    violates: list = field(default_factory=list)
    also: list = field(default_factory=list)
    requirements: list = field(default_factory=list)
    description: str = ""
    same_file_as: str = ""  # a case of another mode on the file of this valid case (no folder of its own)


def _pyramid_case(edit: Callable[[Path, dict], None] | None = None, **spec_changes) -> Callable[[Path], Path]:
    """Make the small pyramid case in a folder, then apply ``edit(folder, document)`` to it (document edits are saved)."""
    def make(folder: Path) -> Path:
        spec = PyramidSpec(folder.name, **spec_changes)
        path = write_builder(pyramid_builder(spec, seed=19), folder)
        if edit:
            document = json.loads(path.read_text())
            edit(folder, document)
            path.write_text(json.dumps(document, indent=2) + "\n")
        return path
    return make


def _example_case(example: str, edit: Callable[[Path, dict], None], glb: bool = False) -> Callable[[Path], Path]:
    """Copy an example's folder (its .gltf renamed to the case's name) and apply ``edit(folder, document)``."""
    def make(folder: Path) -> Path:
        from build_cases import EXAMPLES
        if folder.exists():
            shutil.rmtree(folder)
        shutil.copytree(EXAMPLES / example, folder)
        source = folder / f"{example}.gltf"
        path = folder / f"{folder.name}.gltf"
        source.rename(path)
        document = json.loads(path.read_text())
        edit(folder, document)
        path.write_text(json.dumps(document, indent=2) + "\n")
        return path
    return make


def _glb_case(with_bin: bool) -> Callable[[Path], Path]:
    """The lambertian example as a GLB: images in buffer views of buffer 0, the BIN chunk (or that chunk missing)."""
    def make(folder: Path) -> Path:
        from build_cases import EXAMPLES
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        example = EXAMPLES / "lambertian"
        document = json.loads((example / "lambertian.gltf").read_text())
        blob = bytearray((example / document["buffers"][0].pop("uri")).read_bytes())
        for image in document["images"]:
            blob.extend(bytes(-len(blob) % 4))
            data = (example / image.pop("uri")).read_bytes()
            document["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
            blob.extend(data)
            image.update(bufferView=len(document["bufferViews"]) - 1, mimeType="image/png")
        document["buffers"][0]["byteLength"] = len(blob)
        path = folder / f"{folder.name}.glb"
        path.write_bytes(_glb(document, bytes(blob) if with_bin else None))
        return path
    return make


def _delete_tile(folder, document):
    (folder / TILES / "v0-ptm-0_files" / "6" / "2_1.png").unlink()


def _crop_tile(folder, document):
    _edit_png(folder / TILES / "v0-ptm-0_files" / "6" / "1_0.png", lambda t: t[:, 1:])


def _overlap_as_tile_size(folder, document):
    _view(document)["pyramid"]["overlap"] = FILE_TILE_SIZE


def _base_level(level):
    def edit(folder, document):
        _view(document)["pyramid"]["baseLevel"] = level
    return edit


def _drop_plane_pyramid(folder, document):
    del document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][1]["pyramid"]


def _uri_outside(folder, document):
    document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][0]["pyramid"]["uri"] = "../v0-ptm-0"


def _grey_tile(folder, document):
    _edit_png(folder / TILES / "v0-ptm-0_files" / "3" / "0_0.png", lambda t: t[..., :1])


def _jpeg_named_png(folder, document):
    path = folder / TILES / "v0-map-0_files" / "2" / "0_0.png"
    path.write_bytes(_jpeg(_read_png(path.read_bytes()), 95))


def _rgb_subsampled_tile(folder, document):
    # a JPEG tile of R, G and B stored as such (Adobe APP14 transform 0) with 4:2:0 sampling (SCML-QUANT-14)
    from PIL import Image
    path = sorted((folder / TILES).glob("*-0_files/3/0_0.jpg"))[0]
    texels = np.asarray(Image.open(io.BytesIO(path.read_bytes())).convert("RGB"))
    buffer = io.BytesIO()
    Image.frombytes("YCbCr", (texels.shape[1], texels.shape[0]), texels.tobytes()).save(buffer, format="JPEG",
                                                                                       quality=90, subsampling=2)
    data = buffer.getvalue()
    app14 = b"Adobe" + bytes([0, 100, 0, 0, 0, 0, 0])  # version 100, flags 0, 0, transform 0 (RGB)
    path.write_bytes(data[:2] + b"\xff\xee" + (len(app14) + 2).to_bytes(2, "big") + app14
                     + data[4 + int.from_bytes(data[4:6], "big"):])


def _plane_level_changed(folder, document):
    # a core pixel of level 5 that no other tile repeats: only the derivation from level 6 (and of level 4) breaks
    _edit_png(folder / TILES / "v0-ptm-0_files" / "5" / "0_0.png", lambda t: _bump(t, 3, 3))


def _base_texture_changed(folder, document):
    plane = document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][1]
    _edit_png(_base_texture(folder, document, plane), lambda t: _bump(t, 2, 5))


def _overlap_changed(folder, document):
    # column 16 of tile 6/0_0 repeats the first core column of tile 6/1_0
    _edit_png(folder / TILES / "v0-ptm-2_files" / "6" / "0_0.png", lambda t: _bump(t, 4, 16))


def _normals(change: Callable[[np.ndarray], np.ndarray]):
    """Edit the decoded normals of the lambertian example's normal map (a data URI) and re-encode them."""
    def edit(folder, document):
        path = _base_texture(folder, document, document["materials"][0]["extensions"]["EXT_scml"]["maps"][1])
        texels = _read_png(path.read_bytes()).astype(np.float64)
        normals = change(texels / 255 * 2 - 1)
        path.write_bytes(png_bytes(np.rint((np.clip(normals, -1, 1) + 1) / 2 * 255).astype(np.uint8)))
    return edit


def _shorter(normals):
    return normals * 0.7


def _below_horizon(normals):
    normals[: normals.shape[0] // 2, :, 2] *= -1
    return normals


def _colour_chunk_late(folder, document):
    path = _base_texture(folder, document, document["materials"][0]["extensions"]["EXT_scml"]["maps"][1])
    path.write_bytes(_png_with_chunk_after(path.read_bytes(), 300 << 10, b"gAMA", struct.pack(">I", 45455)))


def _external_page(folder, document):
    annotations = document["extensions"]["EXT_scml"]["annotations"]
    collection = {"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:example:collection:1",
                  "type": "AnnotationCollection", "total": 1, "first": "urn:example:collection:1:page:1"}
    (folder / annotations["uri"]).write_text(json.dumps(collection, indent=1) + "\n")


def _kept_source(tampered: bool):
    def edit(folder, document):
        photo = b"\xff\xd8 the bytes of a kept source photograph \xff\xd9"
        (folder / "sources").mkdir()
        (folder / "sources" / "img_001.jpg").write_bytes(b"changed after the asset was written" if tampered else photo)
        document["extensions"]["EXT_scml"]["acquisitions"][0]["lights"][0]["image"] = {
            "name": "img_001.jpg", "uri": "sources/img_001.jpg", "mimeType": "image/jpeg",
            "sha256": hashlib.sha256(photo).hexdigest()}
    return edit


def _wrong_normal_halve(texels):
    return halve_linear(texels, 8)  # the mean texel, not the renormalised mean normal


PLANE0 = f"{MATERIAL}/models/0/planes/0"
PLANE1 = f"{MATERIAL}/models/0/planes/1"
PLANE2 = f"{MATERIAL}/models/0/planes/2"
VIEW = "/extensions/EXT_scml/views/0"
VALID_FOLDER_CASES = [
    FolderCase("pyramid", _pyramid_case(), requirements=["SCML-PYR-1", "SCML-PYR-5", "SCML-PYR-7", "SCML-PYR-8"],
               description="A 37 × 22 pyramid view (PTM lrgb planes, albedo and normal maps; tiles of 16 + 1 overlap, "
                           "base level 4) with its tile folders."),
    FolderCase("pyramid-deep", None, deep=True, same_file_as="pyramid",
               requirements=["SCML-PYR-11", "SCML-PYR-12", "SCML-PYR-13", "SCML-PYR-15"],
               description="The pyramid case in deep mode: every coarser level derived as the specification says."),
    FolderCase("lambertian-glb", _glb_case(with_bin=True), description="The lambertian example as a GLB file."),
    FolderCase("kept-source", _example_case("ptm_rgb", _kept_source(tampered=False)), deep=True,
               requirements=["SCML-ACQ-5"], description="A kept source photograph whose SHA-256 matches (deep mode)."),
]
INVALID_FOLDER_CASES = [
    FolderCase("pyramid-tile-missing", _pyramid_case(_delete_tile), "PYRAMID_TILE_MISSING", f"{PLANE0}/pyramid/uri",
               violates=["SCML-PYR-8"]),
    FolderCase("pyramid-tile-without-overlap", _pyramid_case(_crop_tile), "PYRAMID_TILE_SIZE", f"{PLANE0}/pyramid/uri",
               violates=["SCML-PYR-5"]),
    FolderCase("pyramid-overlap-as-large-as-tiles", _pyramid_case(_overlap_as_tile_size), "PYRAMID_TILE_SIZE",
               f"{VIEW}/pyramid/overlap", violates=["SCML-PYR-4"]),
    FolderCase("pyramid-base-level-above-max", _pyramid_case(_base_level(7)), "PYRAMID_BASE_SIZE",
               f"{VIEW}/pyramid/baseLevel", violates=["SCML-PYR-2"], also=["IMAGE_SIZE_MISMATCH"]),
    # a view one pixel wider than 8192 whose base level is its full level (SCML-PYR-3), in tiles of 4096
    FolderCase("pyramid-base-level-wider-than-8192",
               _pyramid_case(model="lambertian", width=8193, height=1, base_level=14, tile_size=4096),
               "PYRAMID_BASE_SIZE", f"{VIEW}/pyramid/baseLevel", violates=["SCML-PYR-3"]),
    FolderCase("pyramid-base-textures-of-another-level", _pyramid_case(_base_level(5)), "PYRAMID_BASE_SIZE",
               f"{PLANE0}/texture", violates=["SCML-PYR-2"]),
    FolderCase("pyramid-plane-without-pyramid", _pyramid_case(_drop_plane_pyramid), "PYRAMID_URI", PLANE1,
               violates=["SCML-PYR-6"]),
    FolderCase("pyramid-uri-outside-asset", _pyramid_case(_uri_outside), "PYRAMID_URI", f"{PLANE0}/pyramid/uri",
               violates=["SCML-PYR-7"]),
    FolderCase("pyramid-tile-grey", _pyramid_case(_grey_tile), "PYRAMID_TILE_FORMAT", f"{PLANE0}/pyramid/uri",
               violates=["SCML-PYR-10"]),
    FolderCase("pyramid-tile-jpeg-rgb-420", _pyramid_case(_rgb_subsampled_tile, model="hsh1", jpeg_quality=90),
               "PYRAMID_TILE_FORMAT", f"{PLANE0}/pyramid/uri", violates=["SCML-QUANT-14"]),
    FolderCase("pyramid-tile-jpeg-named-png", _pyramid_case(_jpeg_named_png), "PYRAMID_TILE_FORMAT",
               f"{MATERIAL}/maps/0/pyramid/uri", violates=["SCML-PYR-7"]),
    FolderCase("pyramid-plane-level-not-derived", _pyramid_case(_plane_level_changed), "PYRAMID_LEVEL_MISMATCH", f"{PLANE0}/pyramid/uri",
               deep=True, violates=["SCML-PYR-11"]),
    FolderCase("pyramid-normal-levels-not-renormalised", _pyramid_case(normal_halve=_wrong_normal_halve),
               "PYRAMID_LEVEL_MISMATCH", f"{MATERIAL}/maps/1/pyramid/uri", deep=True, violates=["SCML-PYR-12"]),
    FolderCase("pyramid-base-texture-differs", _pyramid_case(_base_texture_changed), "PYRAMID_LEVEL_MISMATCH", f"{PLANE1}/pyramid/uri",
               deep=True, violates=["SCML-PYR-13"]),
    FolderCase("pyramid-overlap-differs", _pyramid_case(_overlap_changed), "PYRAMID_OVERLAP_MISMATCH", f"{PLANE2}/pyramid/uri",
               deep=True, violates=["SCML-PYR-15"]),
    FolderCase("glb-without-bin-chunk", _glb_case(with_bin=False), "GLB_INVALID", "/buffers/0"),
    FolderCase("map-colour-chunk-past-256-kib", _example_case("lambertian", _colour_chunk_late), "IMAGE_COLOR_CHUNK",
               f"{MATERIAL}/maps/1/texture", violates=["SCML-MAP-7"]),
    FolderCase("normal-not-unit", _example_case("lambertian", _normals(_shorter)), "NORMAL_NOT_UNIT",
               f"{MATERIAL}/maps/1/texture", severity=1, deep=True),
    FolderCase("normal-below-horizon", _example_case("lambertian", _normals(_below_horizon)), "NORMAL_BELOW_HORIZON",
               f"{MATERIAL}/maps/1/texture", deep=True),
    FolderCase("annotation-page-external", _example_case("annotations", _external_page), "ANNOTATION_PAGE_EXTERNAL",
               "/extensions/EXT_scml/annotations/uri", severity=1),
    FolderCase("kept-source-changed", _example_case("ptm_rgb", _kept_source(tampered=True)), "SOURCE_HASH_MISMATCH",
               "/extensions/EXT_scml/acquisitions/0/lights/0/image", deep=True, violates=["SCML-ACQ-5"]),
]


@dataclass
class PyramidDecoderCase:
    """A decoder case of a pyramid view: the document, and the level and region (x, y, w, h) a decoder outputs."""

    spec: PyramidSpec
    level: int
    region: tuple
    requirements: list


DECODER_PYRAMIDS = {
    # level 5 (19 × 11) in tiles of 8 + 2: the region crosses both tile columns' and the tile rows' boundaries
    "pyramid-hsh1-region-8": PyramidDecoderCase(
        PyramidSpec("pyramid-hsh1-region-8", "hsh1", tile_size=DECODER_TILE_SIZE, overlap=DECODER_OVERLAP), 5,
        (3, 1, 13, 7), ["SCML-HSH-1", "SCML-PYR-1", "SCML-PYR-5", "SCML-PYR-7", "SCML-PYR-14", "SCML-PYR-16"]),
    # independently compressed JPEG tiles: their overlaps differ from the neighbours' cores (SCML-PYR-15)
    "pyramid-hsh1-jpeg": PyramidDecoderCase(
        PyramidSpec("pyramid-hsh1-jpeg", "hsh1", tile_size=DECODER_TILE_SIZE, overlap=DECODER_OVERLAP, jpeg_quality=60),
        6, (0, 0, PYRAMID_WIDTH, PYRAMID_HEIGHT),
        ["SCML-HSH-1", "SCML-CONF-4", "SCML-PYR-1", "SCML-PYR-5", "SCML-PYR-14", "SCML-PYR-15", "SCML-PYR-16"]),
    # level 3 (5 × 3), coarser than the base level: normals and albedo of a derived level
    "pyramid-lambertian-16": PyramidDecoderCase(
        PyramidSpec("pyramid-lambertian-16", "lambertian", bits=16, tile_size=DECODER_TILE_SIZE, overlap=DECODER_OVERLAP),
        3, (0, 0, 5, 3), ["SCML-LAMB-1", "SCML-MAP-1", "SCML-MAP-10", "SCML-PYR-1", "SCML-PYR-12", "SCML-PYR-14",
                          "SCML-PYR-16"]),
}


def write_decoder_pyramid(name: str, folder: Path) -> tuple[Path, PyramidDecoderCase]:
    """Write decoder case ``name`` into ``folder``; the path of its .gltf and its definition."""
    case = DECODER_PYRAMIDS[name]
    return write_builder(pyramid_builder(case.spec, seed=1900 + sorted(DECODER_PYRAMIDS).index(name)), folder), case
