"""PLD CUN/ZUN import and export: files of every block kind and side version built from known maps, exact round
trips, the cube net of six sides, bad input and fuzzing of both readers.

No public CUN/ZUN file exists, so every file here is built by the writer in
scml.legacy.pld from maps drawn at random; the container walk is checked
against an independent reading of pixel+'s parser (``_pixelplus_walk``).
"""
import base64
import bz2
import json
import math
import struct
import zlib
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from legacy_checks import (assert_import_refused, assert_only_one_line_errors, imported, mutated,
                           pixelplus_hsh_weights, pixelplus_normals)
from scml.cli import main
from scml.gltf import read_file
from scml.legacy.pld import (ColourBlock, PLDFile, Side, decode_normals, encode_normals, pld_bytes, read_pld,
                             write_pld)
from test_legacy_formats import assert_clean

RNG = np.random.default_rng(17)
SIDES = ("front", "back", "bottom", "top", "left", "right")
BANDS = ("IR", "R", "G", "B", "UV")
# Largest angle between a unit normal and the normal of its PLD code: the codes lie on x + y + z = 126 at unit
# spacing, so neighbouring codes are at most about 1/126 · √2 · √3 rad apart at the worst place.
PLD_STEP = math.sqrt(6) / 126


def known_normals(height: int, width: int) -> np.ndarray:
    """Unit normals facing the camera (z > 0.2), smooth plus noise, H×W×3."""
    y, x = np.mgrid[0:height, 0:width] / max(height, width)
    vectors = np.stack([np.sin(5 * x) * 0.6, np.cos(4 * y) * 0.5, np.ones_like(x)], axis=-1)
    vectors += RNG.normal(0, 0.15, vectors.shape) * [1, 1, 0]
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def colour(height: int, width: int, bits: int, channels: int = 3) -> np.ndarray:
    levels = (1 << bits) - 1
    return RNG.integers(0, levels + 1, (height, width, channels), dtype=np.uint16 if bits == 16 else np.uint8)


def packed_colour(height: int, width: int, bits: int, bands: int) -> list:
    """The colour blocks of a side: one RGB block, or for five bands R, G, B and then IR, UV and an empty channel."""
    if bands == 1:
        return [colour(height, width, bits)]
    empty = np.zeros((height, width, 1), np.uint16 if bits == 16 else np.uint8)
    return [colour(height, width, bits), np.concatenate([colour(height, width, bits, 2), empty], -1)]


def build(path: Path, compression="zlib", bands=1, sides=1, bits=8, version="CSP41", ambient=True):
    """Write a PLD file from known maps; returns (the PLDFile, {side index: {"normals": [per band], ...}})."""
    normal_tags = ("NORC",) if compression == "bzip2" else ("NORZ", "NOZ2", "NOZ3", "NOZ4", "NOZ5")
    albedo_tags = ("ALBC",) if compression == "bzip2" else ("ALBZ", "ALZ2")
    ambient_tags = ("AMBC",) if compression == "bzip2" else ("AMBZ", "AMZ2")
    built, truth = [], {}
    for index in range(sides):
        height, width = 18 + index, 26 - index
        normals = [known_normals(height, width) for _ in range(bands)]
        side = Side(width, height, version, offset_x=3 * index, offset_y=index, mm_per_pixel=0.04 + 0.01 * index,
                    info=(index, f"side {index} ü".encode("latin-1")))
        side.normals = {normal_tags[b]: encode_normals(n) for b, n in enumerate(normals)}
        packed = packed_colour(height, width, bits, bands)
        side.colours = {tag: ColourBlock(block, bits, 0.0, 1.0 + j) for j, (tag, block) in enumerate(zip(albedo_tags, packed))}
        ambients = []
        if ambient:
            ambients = packed_colour(height, width, 8, bands)
            side.colours.update({tag: ColourBlock(block, 8, 0.01, 0.99) for tag, block in zip(ambient_tags, ambients)})
        built.append(side)
        truth[index] = {"normals": normals, "albedo": packed, "ambient": ambients, "codes": list(side.normals.values())}
    fields = {"timePeriodId": 4, "width": 61.5, "description": "Clay tablet, obverse and reverse", "notes": "ink on edge",
              "collectionNumber": "NP 29", "creator": "KU Leuven PLD team", "copyright": "CC BY 4.0",
              "creationDate": "2012-05-03", "siteProvenance": "Sippar"}
    pld = PLDFile(built, fields=fields, unknown_text_fields={"150": "field pixel+ does not name"})
    write_pld(path, pld)
    return pld, truth


def band_of(bands: int, position: int) -> int:
    return position if bands > 1 else 0


def expected_colour(truth, bands, semantic):
    """{band: texels H×W×C} of the albedo or ambient a side holds, unpacked as the import places them."""
    blocks = truth[semantic]
    if bands == 1:
        return {0: blocks[0]} if blocks else {}
    return {1: blocks[0][..., :1], 2: blocks[0][..., 1:2], 3: blocks[0][..., 2:3], 0: blocks[1][..., :1], 4: blocks[1][..., 1:2]}


VARIANTS = [  # compression, bands, sides, albedo bits, side version
    ("zlib", 1, 1, 8, "CSP41"),
    ("bzip2", 1, 6, 8, "CSP12"),
    ("zlib", 5, 6, 16, "CSP13"),
    ("bzip2", 1, 1, 16, "CSP11"),
    ("zlib", 5, 1, 8, "CSP12"),
    ("zlib", 1, 6, 16, "CSP41"),
]


@pytest.mark.parametrize("compression, bands, sides, bits, version", VARIANTS)
def test_pld_files_import_to_the_maps_they_were_built_from(tmp_path, compression, bands, sides, bits, version, capsys):
    suffix = "cun" if compression == "bzip2" else "zun"
    pld, truth = build(tmp_path / f"t.{suffix}", compression, bands, sides, bits, version)
    decoded = imported(tmp_path / f"t.{suffix}", tmp_path / "t.glb", capsys)
    root = decoded.root
    assert [v.side for v in decoded.views] == list(SIDES[:sides])
    if bands == 1:
        assert "bands" not in root
    else:
        assert [b["name"] for b in root["bands"]] == list(BANDS) and all(b["channels"] == 1 for b in root["bands"])
    for index, view in enumerate(decoded.views):
        side = pld.sides[index]
        assert (view.width, view.height) == (side.width, side.height)
        pixel = root["views"][index].get("pixelSize")
        if version in ("CSP13", "CSP41"):
            assert pixel == pytest.approx(side.mm_per_pixel / 1000, rel=1e-6)
        else:
            assert pixel is None
        for position, (normals, codes) in enumerate(zip(truth[index]["normals"], truth[index]["codes"])):
            stored = view.map("normal", band_of(bands, position)).values
            # the 16-bit map holds the normal of each code within one texel step (2/65535, renormalised by the
            # decoder), and that normal is within a code step of the truth
            assert np.abs(stored - decode_normals(codes)).max() <= 2.0 / 65535
            angle = np.arccos(np.clip(np.sum(stored / np.linalg.norm(stored, axis=-1, keepdims=True) * normals, -1), -1, 1))
            assert angle.max() <= PLD_STEP
        for semantic in ("albedo", "ambient"):
            expected = expected_colour(truth[index], bands, semantic)
            for band, texels in expected.items():
                entry = view.map(semantic, band)
                levels = 65535 if texels.dtype == np.uint16 else 255
                assert entry.transfer == "srgb"
                assert np.array_equal(np.rint(entry.values * levels).astype(texels.dtype), texels), (semantic, band)
        expected_models = {"ps"} if bands == 1 else {f"ps_{b}" for b in BANDS}
        assert set(view.models) == expected_models


@pytest.mark.parametrize("compression, bands, sides, bits, version", VARIANTS)
def test_export_round_trips_are_byte_exact(tmp_path, compression, bands, sides, bits, version, capsys):
    suffix = "cun" if compression == "bzip2" else "zun"
    source = tmp_path / f"t.{suffix}"
    build(source, compression, bands, sides, bits, version)
    imported(source, tmp_path / "t.gltf", capsys)
    assert main(["export", str(tmp_path / "t.gltf"), "--to", suffix, "-o", str(tmp_path / f"back.{suffix}")]) == 0
    assert (tmp_path / f"back.{suffix}").read_bytes() == source.read_bytes()


@pytest.mark.parametrize("compression, bands, sides, bits, version", [v for v in VARIANTS if v[1] == 1])
def test_changing_the_compression_keeps_every_map(tmp_path, compression, bands, sides, bits, version, capsys):
    source = tmp_path / ("t.cun" if compression == "bzip2" else "t.zun")
    build(source, compression, bands, sides, bits, version)
    first = imported(source, tmp_path / "a.glb", capsys)
    other = "zun" if compression == "bzip2" else "cun"
    assert main(["export", str(tmp_path / "a.glb"), "--to", other, "-o", str(tmp_path / f"b.{other}")]) == 0
    tags = {t for s in read_pld(tmp_path / f"b.{other}").sides for t in s.order}
    assert tags <= ({"INFO", "NORZ", "ALBZ", "AMBZ"} if other == "zun" else {"INFO", "NORC", "ALBC", "AMBC"})
    second = imported(tmp_path / f"b.{other}", tmp_path / "b.glb", capsys)
    for a, b in zip(first.views, second.views):
        assert [(m.semantic, m.band) for m in a.maps] == [(m.semantic, m.band) for m in b.maps]
        for x, y in zip(a.maps, b.maps):
            assert np.array_equal(x.values, y.values)


def test_every_normal_code_survives_the_import_exactly(tmp_path, capsys):
    """Every code of a camera-facing normal (32 005: z ≥ 0, no z sign, no sign on a zero component) comes back."""
    codes = np.arange(1 << 16, dtype=np.int64)
    xbits, ybits = (codes & 0x1F80) >> 7, codes & 0x7F
    folded = xbits + ybits >= 127
    x, y = np.where(folded, 127 - xbits, xbits), np.where(folded, 127 - ybits, ybits)
    z = 126 - x - y
    signed_zero = (((codes & 0x8000) > 0) & (x == 0)) | (((codes & 0x4000) > 0) & (y == 0)) | (((codes & 0x2000) > 0) & (z == 0))
    mask = (z >= 0) & ~signed_zero & ((codes & 0x2000) == 0)  # z ≥ 0: normals face the camera
    keep = codes[mask]
    signs = np.where(((codes[:, None] >> np.array([15, 14, 13])) & 1) == 1, -1.0, 1.0)
    vectors = np.stack([x, y, z], -1) * signs
    assert np.allclose(decode_normals(keep.astype(np.uint16)),
                       (vectors / np.linalg.norm(vectors, axis=-1, keepdims=True))[mask], atol=1e-6)
    width = 256
    grid = np.resize(keep, (math.ceil(len(keep) / width) * width)).reshape(-1, width).astype(np.uint16)
    write_pld(tmp_path / "all.zun", PLDFile([Side(width, grid.shape[0], normals={"NORZ": grid})]))
    decoded = imported(tmp_path / "all.zun", tmp_path / "all.glb", capsys)
    assert np.array_equal(encode_normals(decoded.views[0].map("normal").values), grid)


def test_a_hand_built_file_reads_as_pixelplus_lays_it_out(tmp_path):
    """Bytes laid out by hand from pixel+'s parser (not by scml's writer): planar low/high normal bytes, planar RGB."""
    width, height = 3, 2
    codes = np.array([[0x0000, 0x1F80 | 0x3F, 0x8000 | (10 << 7) | 20], [0x4000 | (63 << 7) | 64, 127, 0x8000 | 0x4000 | 5]],
                     np.uint16)
    planar = bytes(int(c) & 0xFF for c in codes.ravel()) + bytes(int(c) >> 8 for c in codes.ravel())
    rgb = np.arange(18, dtype=np.uint8).reshape(height, width, 3) * 7
    colour_planes = rgb.transpose(2, 0, 1).tobytes()
    normal_stream, colour_stream = zlib.compress(planar), zlib.compress(colour_planes)
    text = base64.b64encode("Tablet".encode())
    cfd = struct.pack("<f", 1.0) + struct.pack("<Bi", 1, -3) + struct.pack("<Bf", 7, 2.5) + struct.pack("<BI", 107, len(text)) \
        + text + b"\0"
    side = b"CSP41" + struct.pack("<IIIIf", width, height, 5, 6, 0.125)
    side += b"NORZ" + struct.pack("<II", 4 + len(normal_stream), len(normal_stream)) + normal_stream
    side += b"ALBZ" + struct.pack("<IIffI", 16 + len(colour_stream), 8, 0.0, 1.0, len(colour_stream)) + colour_stream
    data = b"CUN01" + b"CFD" + struct.pack("<I", len(cfd)) + cfd + b"CSP" + struct.pack("<I", len(side)) + side + b"EOF\0\0\0\0"
    (tmp_path / "hand.zun").write_bytes(data)
    pld = read_pld(tmp_path / "hand.zun")
    assert pld.fields == {"timePeriodId": -3, "thickness": 2.5, "description": "Tablet"}
    (side,) = pld.sides
    assert (side.width, side.height, side.offset_x, side.offset_y, side.mm_per_pixel) == (3, 2, 5, 6, 0.125)
    assert np.array_equal(side.normals["NORZ"], codes)
    assert np.array_equal(side.colours["ALBZ"].texels, rgb)
    # pixel+'s unpacking, by hand: code 0x1F80|0x3F has x = 63, y = 63 (no fold, z = 0); 127 folds to (127, 0, -1)
    assert np.allclose(decode_normals(codes)[0, 1], np.array([63, 63, 0]) / math.hypot(63, 63), atol=1e-6)
    assert np.allclose(decode_normals(codes)[0, 2], np.array([-10, 20, 96]) / np.linalg.norm([10, 20, 96]), atol=1e-6)
    assert np.allclose(decode_normals(codes)[1, 0], np.array([64, -63, -1]) / np.linalg.norm([64, 63, 1]), atol=1e-6)
    # the writer lays it out the same way: all but the deflate streams (another deflate library) are the same bytes
    again = pld_bytes(pld)
    at = data.index(b"CSP41")
    assert again[:at - 4] == data[:at - 4] and again[at:at + 25] == data[at:at + 25]  # magic, CFD, side header
    (tmp_path / "again.zun").write_bytes(again)
    assert np.array_equal(read_pld(tmp_path / "again.zun").sides[0].normals["NORZ"], codes)
    assert _pixelplus_walk(again) == [{"header": "CSP41", "mm": 0.125, "blocks": ["NORZ", "ALBZ"]}]


def test_header_values_metadata_and_the_cube_net(tmp_path, capsys):
    pld, _ = build(tmp_path / "t.zun", sides=6)
    decoded = imported(tmp_path / "t.zun", tmp_path / "t.glb", capsys)
    gltf, root = decoded.gltf, decoded.root
    (step,) = root["processing"]
    assert step["operation"] == "import" and step["source"] == "t.zun (PLD ZUN, 6 sides)"
    parameters = step["parameters"]
    assert parameters["fields"]["timePeriodId"] == 4 and parameters["fields"]["width"] == 61.5
    assert parameters["unknownTextFields"] == {"150": "field pixel+ does not name"}
    assert parameters["sides"][2]["offsetX"] == 6 and parameters["sides"][2]["info"] == {"side": 2, "text": "side 2 ü"}
    assert [b["tag"] for b in parameters["sides"][0]["blocks"]] == ["INFO", "NORZ", "ALBZ", "AMBZ"]
    assert parameters["sides"][0]["blocks"][3]["min"] == pytest.approx(0.01)
    packet = gltf["extensions"]["KHR_xmp_json_ld"]["packets"][0]
    assert packet["dc:title"]["rdf:_1"]["@value"] == "NP 29"
    assert packet["dc:creator"]["@list"] == ["KU Leuven PLD team"]
    assert packet["dc:rights"]["rdf:_1"]["@value"] == "CC BY 4.0"
    assert packet["dc:description"]["rdf:_1"]["@value"] == "Clay tablet, obverse and reverse\n\nink on edge"
    assert packet["dc:source"]["@set"] == ["Sippar"]
    # the fallback scene: each side's quad on its cube-net cell, the albedo as base colour, the normal map as normal texture
    cells = {"front": (0, 0), "top": (0, 1), "bottom": (0, -1), "left": (-1, 0), "right": (1, 0), "back": (2, 0)}
    widths = [v["width"] * v["pixelSize"] for v in root["views"]]
    heights = [v["height"] * v["pixelSize"] for v in root["views"]]
    gap = 0.05 * max(max(widths), max(heights))
    for view in root["views"]:
        column, row = cells[view["side"]]
        translation = gltf["nodes"][view["node"]].get("translation", [0, 0, 0])
        assert translation[:2] == pytest.approx([column * (max(widths) + gap), row * (max(heights) + gap)])
        material = gltf["materials"][view["material"]]
        maps = material["extensions"]["EXT_scml"]["maps"]
        albedo = next(m for m in maps if m["semantic"] == "albedo")
        # the fallback textures have samplers of their own (mipmapped), so compare the images they show
        image = lambda texture_info: gltf["textures"][texture_info["index"]]["source"]  # noqa: E731
        assert image(material["pbrMetallicRoughness"]["baseColorTexture"]) == image(albedo["texture"])
        assert image(material["normalTexture"]) == image(next(m for m in maps if m["semantic"] == "normal")["texture"])


def test_the_lambertian_model_relights_from_the_maps(tmp_path, capsys):
    _, truth = build(tmp_path / "t.zun")
    decoded = imported(tmp_path / "t.zun", tmp_path / "t.glb", capsys)
    light = np.array([0.3, -0.2, 0.93])
    light /= np.linalg.norm(light)
    albedo = truth[0]["albedo"][0] / 255.0
    linear = np.where(albedo <= 0.04045, albedo / 12.92, ((albedo + 0.055) / 1.055) ** 2.4)
    expected = linear * np.clip(decode_normals(truth[0]["codes"][0]) @ light, 0, None)[..., None]
    assert np.abs(decoded.views[0].models["ps"].relight(light) - expected).max() < 1e-4


def test_every_variant_passes_both_validators(tmp_path, capsys):
    outputs = []
    for number, (compression, bands, sides, bits, version) in enumerate(VARIANTS):
        source = tmp_path / f"v{number}.{'cun' if compression == 'bzip2' else 'zun'}"
        build(source, compression, bands, sides, bits, version, ambient=number % 2 == 0)
        outputs.append(tmp_path / f"v{number}.{'glb' if number % 2 else 'gltf'}")
        assert main(["import", str(source), "-o", str(outputs[-1])]) == 0
    assert_clean(*outputs)


def test_exporting_a_fitted_file_gives_what_pixelplus_reads(tmp_path, capsys):
    """A file with 8-bit maps of linear albedo (not from PLD) goes out as CSP41 sides after a CFD, as pixel+ needs."""
    from scml.bases import linear_to_srgb
    from scml.gltf.encode import MapData, ViewContent, write_file
    from scml.models import LambertianModel
    height, width = 12, 16
    normals = known_normals(height, width).astype(np.float32)
    albedo = RNG.uniform(0.05, 0.9, (height, width, 3)).astype(np.float32)
    views = [ViewContent(width, height, models={"ps": LambertianModel(normals, albedo)}, side=side, pixel_size=2e-5,
                         maps=[MapData("normal", "photometricStereo", normals), MapData("albedo", "photometricStereo", albedo)])
             for side in ("front", "back")]
    write_file(tmp_path / "fit.glb", views)
    assert main(["export", str(tmp_path / "fit.glb"), "--to", "zun", "-o", str(tmp_path / "fit.zun")]) == 0
    walked = _pixelplus_walk((tmp_path / "fit.zun").read_bytes())
    assert [s["header"] for s in walked] == ["CSP41", "CSP41"]
    assert [s["mm"] for s in walked] == pytest.approx([0.02, 0.02])
    assert [sorted(s["blocks"]) for s in walked] == [["ALBZ", "NORZ"]] * 2
    side = read_pld(tmp_path / "fit.zun").sides[0]
    stored = read_file(tmp_path / "fit.glb").views[0]
    assert np.array_equal(side.colours["ALBZ"].texels, np.rint(stored.map("albedo").values * 255).astype(np.uint8))
    assert np.array_equal(side.colours["ALBZ"].texels, np.rint(linear_to_srgb(albedo) * 255).astype(np.uint8))
    unit = stored.map("normal").values / np.linalg.norm(stored.map("normal").values, axis=-1, keepdims=True)
    assert np.arccos(np.clip(np.sum(decode_normals(side.normals["NORZ"]) * unit, -1), -1, 1)).max() <= PLD_STEP


def _pixelplus_walk(data: bytes) -> list:
    """The container walk of pixel+'s parser.js as its facts say, written independently of scml.legacy.pld:
    CUN01, then 3-character tags and uint32 lengths; the CFD fields are read record by record; a CSP chunk is
    walked block by block to its end; side headers CSP12 and CSP41 only."""
    assert data[:5] == b"CUN01"
    position, sides, cfd_seen = 5, [], False
    while True:
        tag, length = data[position:position + 3].decode(), struct.unpack_from("<I", data, position + 3)[0]
        position += 7
        if tag == "EOF":
            return sides
        if tag == "CFD":
            assert struct.unpack_from("<f", data, position)[0] == 1.0
            position += 4
            while data[position] != 0:
                identifier = data[position]
                position += 1
                position += 4 if identifier < 101 else 4 + struct.unpack_from("<I", data, position)[0]
            position += 1
            cfd_seen = True
        elif tag == "CSP":
            assert cfd_seen, "pixel+'s worker starts where the CFD fields end"
            end = position + length
            header = data[position:position + 5].decode()
            assert header in ("CSP12", "CSP41")
            mm = struct.unpack_from("<f", data, position + 21)[0] if header == "CSP41" else 0.0
            position += 25 if header == "CSP41" else 21
            blocks = []
            while position < end:
                block = data[position:position + 4].decode()
                position += 8
                if block.startswith("NO"):
                    size = struct.unpack_from("<I", data, position)[0]
                    zlib.decompress(data[position + 4:position + 4 + size]) if block != "NORC" else \
                        bz2.decompress(data[position + 4:position + 4 + size])
                    position += 4 + size
                elif block[:2] in ("AL", "AM"):
                    position += 16 + struct.unpack_from("<I", data, position + 12)[0]
                else:
                    assert block == "INFO"
                    position += 8 + struct.unpack_from("<I", data, position + 4)[0]
                blocks.append(block)
            assert position == end
            sides.append({"header": header, "mm": mm, "blocks": blocks})
        else:
            raise AssertionError(f"pixel+ knows no chunk {tag!r}")


def test_a_multispectral_file_cannot_go_to_cun_and_a_gap_in_the_sides_is_warned(tmp_path, capsys):
    build(tmp_path / "ms.zun", bands=5)
    imported(tmp_path / "ms.zun", tmp_path / "ms.glb", capsys)
    assert main(["export", str(tmp_path / "ms.glb"), "--to", "cun", "-o", str(tmp_path / "ms.cun")]) == 1
    assert "hold one band" in capsys.readouterr().err and not (tmp_path / "ms.cun").exists()
    from scml.gltf.encode import MapData, ViewContent, write_file
    normals = known_normals(8, 8).astype(np.float32)
    write_file(tmp_path / "gap.glb", [ViewContent(8, 8, maps=[MapData("normal", "photometricStereo", normals)], side=s)
                                      for s in ("front", "top")])
    assert main(["export", str(tmp_path / "gap.glb"), "--to", "zun", "-o", str(tmp_path / "gap.zun")]) == 0
    assert "places sides by their order" in capsys.readouterr().err


# ---------------------------------------------------------------- bad input: one line, exit 1, no output

def _chunks(data: bytes) -> list:
    """(tag, start, payload start, payload end) of the top-level chunks of a PLD file."""
    found, position = [], 5
    while position < len(data):
        tag, length = data[position:position + 3], struct.unpack_from("<I", data, position + 3)[0]
        found.append((tag, position, position + 7, position + 7 + length))
        position += 7 + length
        if tag == b"EOF":
            break
    return found


def _first_block(data: bytes, name: bytes) -> int:
    return data.index(name)


def _bomb(compression: str) -> bytes:
    """A side of 8×8 whose normal stream inflates to 64 MiB of zeros."""
    zeros = bytes(1 << 26)
    stream = bz2.compress(zeros, 9) if compression == "bzip2" else zlib.compress(zeros, 9)
    tag = b"NORC" if compression == "bzip2" else b"NORZ"
    side = b"CSP41" + struct.pack("<IIIIf", 8, 8, 0, 0, 0.1) + tag + struct.pack("<II", 4 + len(stream), len(stream)) + stream
    return b"CUN01" + b"CFD" + struct.pack("<I", 5) + struct.pack("<f", 1.0) + b"\0" + b"CSP" + struct.pack("<I", len(side)) \
        + side + b"EOF" + struct.pack("<I", 0)


def _damage(kind: str, data: bytes) -> bytes:
    chunks = _chunks(data)
    side = next(c for c in chunks if c[0] == b"CSP")
    if kind == "header":
        return b"CUN02" + data[5:]
    if kind == "truncated":
        return data[:side[2] + (side[3] - side[2]) // 2]
    if kind == "lying side length":
        return data[:side[1] + 3] + struct.pack("<I", len(data)) + data[side[2]:]
    if kind == "lying stream length":
        at = _first_block(data, b"NORZ") + 8
        return data[:at] + struct.pack("<I", 1 << 30) + data[at + 4:]
    if kind == "short stream":
        at = _first_block(data, b"NORZ") + 8
        length = struct.unpack_from("<I", data, at)[0]
        stream = zlib.compress(zlib.decompress(data[at + 4:at + 4 + length])[:-10])
        body = data[side[2]:side[3]]
        local = at - side[2]
        new_body = body[:local] + struct.pack("<I", len(stream)) + stream + body[local + 4 + length:]
        return data[:side[1] + 3] + struct.pack("<I", len(new_body)) + new_body + data[side[3]:]
    if kind == "zlib bomb":
        return _bomb("zlib")
    if kind == "bzip2 bomb":
        return _bomb("bzip2")
    if kind == "seven sides":
        chunk = data[side[1]:side[3]]
        return data[:side[1]] + chunk * 7 + data[side[3]:]
    if kind == "unknown chunk":
        return data[:side[1]] + b"XYZ" + data[side[1] + 3:]
    if kind == "unknown block":
        at = _first_block(data, b"ALBZ")
        return data[:at] + b"ALBQ" + data[at + 4:]
    if kind == "unknown cfd id":
        cfd = chunks[0]
        return data[:cfd[2] + 4] + b"\x2a" + data[cfd[2] + 5:]
    if kind == "cfd version":
        cfd = chunks[0]
        return data[:cfd[2]] + struct.pack("<f", 2.0) + data[cfd[2] + 4:]
    if kind == "side header":
        return data[:side[2]] + b"CSP99" + data[side[2] + 5:]
    if kind == "absurd size":
        return data[:side[2] + 5] + struct.pack("<I", 1 << 20) + data[side[2] + 9:]
    if kind == "no EOF":
        return data[:chunks[-1][1]]
    if kind == "lying cfd length":
        cfd = chunks[0]
        return data[:cfd[1] + 3] + struct.pack("<I", cfd[3] - cfd[2] + 3) + data[cfd[2]:]
    if kind == "bad base64":
        at = data.index(base64.b64encode(b"NP 29"))
        return data[:at] + b"!!!!" + data[at + 4:]
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, message", [
    ("header", "not a PLD file"), ("truncated", "truncated"), ("lying side length", "lying length"),
    ("lying stream length", "lying length"), ("short stream", "decompresses to"),
    ("zlib bomb", "decompression bomb"), ("bzip2 bomb", "decompression bomb"), ("seven sides", "more than 6 sides"),
    ("unknown chunk", "unknown chunk tag"), ("unknown block", "unknown block tag"), ("unknown cfd id", "unknown CFD field"),
    ("cfd version", "CFD version"), ("side header", "CSP99"), ("absurd size", "unsupported dimensions"),
    ("no EOF", "without EOF"), ("bad base64", "not base64"), ("lying cfd length", "CFD chunk says")])
def test_bad_pld_files_give_one_line_and_no_output(tmp_path, kind, message, capsys):
    build(tmp_path / "good.zun")
    bad = tmp_path / "bad.zun"
    bad.write_bytes(_damage(kind, (tmp_path / "good.zun").read_bytes()))
    # 96 MiB: the 64 MiB bombs are stopped after one bounded piece.
    assert_import_refused(bad, tmp_path, capsys, message, 96 << 20)


# ---------------------------------------------------------------- fuzzing: only one-line errors, bounded time and memory

FUZZ = settings(max_examples=80, deadline=timedelta(seconds=10), suppress_health_check=[HealthCheck.function_scoped_fixture])
MUTATIONS = (st.integers(0, 300), st.lists(st.tuples(st.integers(0, 120) | st.integers(0, 10 ** 5), st.integers(0, 255)),
                                           max_size=6))


@pytest.mark.parametrize("compression, suffix", [("zlib", "zun"), ("bzip2", "cun")])
@FUZZ
@given(*MUTATIONS)
def test_fuzzed_pld_files_give_only_one_line_errors(tmp_path, compression, suffix, cuts, flips):
    source = tmp_path / f"seed.{compression}"
    if not source.exists():
        build(source, compression, sides=2, bits=8)
    path = tmp_path / f"fuzz.{suffix}"
    path.write_bytes(mutated(source.read_bytes(), cuts, flips))
    # 5 CPU seconds: a hang bound, far above the milliseconds a read takes.
    assert_only_one_line_errors(lambda: read_pld(path), 32 << 20, 5)


# ---------------------------------------------------------------- the pixel+ viewer's glTF-like JSON

def _png(path: Path, texels: np.ndarray) -> None:
    from PIL import Image
    Image.fromarray(texels).save(path)


def write_pixelplus(folder: Path, width=20, height=14, hsh=True, pld=True) -> dict:
    """A pixel+ glTF-like JSON with its images; returns the texels and numbers it was built from."""
    folder.mkdir(parents=True, exist_ok=True)
    truth = {"normal": np.rint((known_normals(height, width) + 1) / 2 * 255).astype(np.uint8),
             "albedo": colour(height, width, 8), "hsh": [colour(height, width, 8) for _ in range(4)],
             "scale": [0.9, 0.45, 0.4, 0.42], "bias": [0.05, -0.2, -0.25, -0.21]}
    data = {"width": width, "height": height,
            "Metadata": [{"Original Filename": "O.196.zun", "Publication": "CDLI P123", "Description": "seal impression",
                          "Notes": "left edge"}],
            "shaderConfig": [{"lightDirection0": "0.3 0.2 0.9", "shader": "4", "param0": "0.5", "param1": "1"}]}
    if pld:
        _png(folder / "normals.png", truth["normal"])
        _png(folder / "albedo.png", truth["albedo"])
        data["pld"] = [{"normalTex": "normals.png", "albTex": "albedo.png"}]
    if hsh:
        for k in range(4):
            _png(folder / f"hsh{k}.png", truth["hsh"][k])
        data["hsh"] = [{f"hshCoef{k}": [{"path": f"hsh{k}.png", "scale": str(truth["scale"][k]),
                                          "bias": str(truth["bias"][k])}] for k in range(4)}]
    (folder / "object.gltf").write_text(json.dumps(data))
    return truth


def test_a_pixelplus_json_imports_its_maps_hsh_and_viewer_settings(tmp_path, capsys):
    truth = write_pixelplus(tmp_path / "pp")
    decoded = imported(tmp_path / "pp" / "object.gltf", tmp_path / "pp.glb", capsys)
    view = decoded.views[0]
    assert np.array_equal(np.rint(view.map("albedo").values * 255).astype(np.uint8), truth["albedo"])
    assert np.abs(view.map("normal").values - pixelplus_normals(truth["normal"])).max() < 1e-5
    light = np.array([0.2, -0.3, 0.93])
    light /= np.linalg.norm(light)
    relit = sum(w * (s * t / 255 + b)
                for w, s, b, t in zip(pixelplus_hsh_weights(light), truth["scale"], truth["bias"], truth["hsh"]))
    assert np.abs(view.models["hsh1"].relight(light) - np.clip(relit, 0, 1)).max() < 1e-5
    assert "ps" in view.models
    root = decoded.root
    assert root["viewer"]["model"] == "hsh1"
    assert root["viewer"]["lights"][0] == pytest.approx(list(np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9])), abs=1e-6)
    assert root["processing"][0]["parameters"]["shaderConfig"][0]["shader"] == "4"
    packet = decoded.gltf["extensions"]["KHR_xmp_json_ld"]["packets"][0]
    assert packet["dc:description"]["rdf:_1"]["@value"] == "seal impression\n\nleft edge"
    assert_clean(tmp_path / "pp.glb")


def test_a_pixelplus_json_may_not_reach_outside_its_folder(tmp_path, capsys):
    write_pixelplus(tmp_path / "pp", hsh=False)
    (tmp_path / "secret.png").write_bytes((tmp_path / "pp" / "albedo.png").read_bytes())
    data = json.loads((tmp_path / "pp" / "object.gltf").read_text())
    data["pld"][0]["albTex"] = "../secret.png"
    (tmp_path / "pp" / "object.gltf").write_text(json.dumps(data))
    assert main(["import", str(tmp_path / "pp" / "object.gltf"), "-o", str(tmp_path / "out.glb")]) == 1
    error = capsys.readouterr().err
    assert "outside the file's folder" in error and error.count("\n") == 1 and not (tmp_path / "out.glb").exists()
    (tmp_path / "pp" / "link.png").symlink_to(tmp_path / "secret.png")
    data["pld"][0]["albTex"] = "link.png"
    (tmp_path / "pp" / "object.gltf").write_text(json.dumps(data))
    assert main(["import", str(tmp_path / "pp" / "object.gltf"), "-o", str(tmp_path / "out.glb")]) == 1
    assert "outside the file's folder" in capsys.readouterr().err


def test_a_real_gltf_is_not_taken_for_a_pixelplus_file(tmp_path, capsys):
    (tmp_path / "real.gltf").write_text(json.dumps({"asset": {"version": "2.0"}}))
    assert main(["import", str(tmp_path / "real.gltf"), "-o", str(tmp_path / "out.glb")]) == 1
    assert "not a legacy one" in capsys.readouterr().err


def test_normals_facing_away_are_laid_on_the_horizon_with_a_warning(tmp_path, capsys):
    codes = np.full((2, 3), (30 << 7) | 40, np.uint16)
    codes[0, 0] |= 0x2000  # z < 0
    write_pld(tmp_path / "away.zun", PLDFile([Side(3, 2, normals={"NORZ": codes})]))
    decoded = imported(tmp_path / "away.zun", tmp_path / "away.glb", capsys)
    assert "1 normals facing away" in capsys.readouterr().err
    normal = decoded.views[0].map("normal").values
    assert abs(normal[0, 0, 2]) < 1e-4 and np.allclose(normal[0, 0, :2] / np.linalg.norm(normal[0, 0, :2]), [0.6, 0.8], atol=1e-4)
    assert np.allclose(normal[1, 1], decode_normals(codes[1:, 1:])[0, 0], atol=2 / 65535)
