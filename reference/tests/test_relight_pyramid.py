"""Relight DeepZoom and tarzoom folders imported as pyramid views, and exported back with their tiles' bytes.

The openlime folders (one gold coin, 1024 x 1024) hold 4:2:0 JPEG tiles,
which an importer carries unchanged (SCML-QUANT-14; their texels are those
SCML-QUANT-15 defines, which libjpeg-turbo gives); the same folders with
every tile re-encoded 4:4:4 are carried too.  Exporting either gives back
every tile byte for byte.  Tiles of a sampling a plane may not have (R, G
and B stored subsampled) are refused, and their planes become PNG pyramids
of the decoded finest level, with the reason recorded.  Bad folders
(missing tiles, offsets past the blob, a tile of the wrong size, paths
leading out of the folder) fail in one line with no output.  Under CI=true
an absent openlime folder fails rather than skips.
"""
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.imageio import decode_image, encode_jpeg
from scml.legacy.ptm import PTMFile, write_ptm

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT / "reference" / "tests"))
from test_codec import khronos  # noqa: E402
from test_legacy_pyramid import smooth_texels  # noqa: E402
from test_pyramid_encode import scml  # noqa: E402

OPENLIME = ROOT.parent / "shared" / "data" / "openlime" / "dist" / "assets" / "rti"
FOLDERS = {"hsh": "deepzoom", "bln": "tarzoom", "ybln": "itarzoom"}
needs_openlime = pytest.mark.skipif(not (OPENLIME / "hsh" / "info.json").is_file() and os.environ.get("CI") != "true",
                                    reason=f"{OPENLIME} is absent (Relight folders from ../shared/data)")


def reencode_444(data: bytes) -> bytes:
    out = io.BytesIO()
    Image.open(io.BytesIO(data)).convert("RGB").save(out, format="JPEG", quality=90, subsampling=0)
    return out.getvalue()


def reencode_rgb_420(data: bytes) -> bytes:
    """The tile as a 4:2:0 JPEG of R, G and B stored as such (Adobe transform 0), which no plane may be."""
    # libjpeg writes no subsampled RGB: write the components unconverted (as YCbCr) and mark them RGB by APP14
    pixels = Image.open(io.BytesIO(data)).convert("RGB")
    out = io.BytesIO()
    Image.frombytes("YCbCr", pixels.size, pixels.tobytes()).save(out, format="JPEG", quality=90, subsampling=2)
    written = out.getvalue()
    assert written[2:4] == b"\xff\xe0", "Pillow wrote no JFIF APP0 segment first"
    app14 = b"Adobe" + bytes([0, 100, 0, 0, 0, 0, 0])  # version 100, flags 0, 0, transform 0 (RGB)
    return (written[:2] + b"\xff\xee" + (len(app14) + 2).to_bytes(2, "big") + app14
            + written[4 + int.from_bytes(written[4:6], "big"):])


def copy_444(source: Path, target: Path, reencode=reencode_444) -> Path:
    """The Relight folder ``source`` with every tile re-encoded by ``reencode`` (default 4:4:4 JPEG; tarzoom
    offsets rebuilt)."""
    target.mkdir(parents=True)
    for path in sorted(source.rglob("*")):
        relative = path.relative_to(source)
        if path.is_dir():
            (target / relative).mkdir(parents=True, exist_ok=True)
        elif path.suffix == ".jpg" and "_files" in str(relative):
            (target / relative).write_bytes(reencode(path.read_bytes()))
        elif path.suffix == ".tzi":
            index = json.loads(path.read_text())
            blob = path.with_suffix(".tzb").read_bytes()
            offsets, parts = [0], []
            for start, stop in zip(index["offsets"], index["offsets"][1:]):
                parts.append(reencode(blob[start:stop]))
                offsets.append(offsets[-1] + len(parts[-1]))
            (target / relative).write_text(json.dumps({**index, "offsets": offsets}))
            (target / relative).with_suffix(".tzb").write_bytes(b"".join(parts))
        elif path.suffix != ".tzb":
            shutil.copyfile(path, target / relative)
    return target


def source_tiles(folder: Path) -> dict:
    """{(plane, Relight level, column, row): bytes} of a DeepZoom, tarzoom or interleaved tarzoom folder."""
    tiles = {}
    if (folder / "plane_0.dzi").is_file():
        for path in folder.glob("plane_*_files/*/*_*.*"):
            column, row = path.stem.split("_")
            tiles[(int(path.parent.parent.name[6:-6]), int(path.parent.name), int(column), int(row))] = path.read_bytes()
        return tiles
    indexes = sorted(folder.glob("plane_*.tzi")) or [folder / "planes.tzi"]
    for number, index_path in enumerate(indexes):
        index = json.loads(index_path.read_text())
        blob = index_path.with_suffix(".tzb").read_bytes()
        stride = index.get("stride", 1)
        position = 0
        for level in range(index["nlevels"]):
            side = -(-index["width"] // 2 ** (index["nlevels"] - 1 - level))
            count = -(-side // index["tilesize"])
            for row in range(count):
                for column in range(count):
                    for plane in range(stride):
                        start, stop = index["offsets"][position], index["offsets"][position + 1]
                        tiles[(number + plane, level, column, row)] = blob[start:stop]
                        position += 1
    return tiles


def import_step(document) -> dict:
    return next(s for s in document["extensions"]["EXT_scml"]["processing"] if s["operation"] == "import")["parameters"]


def validated(path: Path) -> None:
    result = subprocess.run([str(BIN / "scml-validate"), "--deep", "--format", "json", str(path)], capture_output=True,
                            text=True, timeout=600)
    issues = json.loads(result.stdout)["issues"]
    assert result.returncode == 0 and issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    report = khronos([path])[0]
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]


def index_fields(folder: Path) -> dict:
    """The descriptor and index fields a viewer reads, per file."""
    fields = {}
    for path in sorted(folder.glob("*.dzi")):
        root = ET.fromstring(path.read_bytes())
        size = next(child for child in root if child.tag.endswith("Size"))
        fields[path.name] = (root.get("Format"), int(root.get("Overlap")), int(root.get("TileSize")),
                             int(size.get("Width")), int(size.get("Height")))
    for path in sorted(folder.glob("*.tzi")):
        fields[path.name] = json.loads(path.read_text())
    return fields


import xml.etree.ElementTree as ET  # noqa: E402


def same_info(exported: dict, source: dict) -> None:
    for key in ("width", "height", "type", "colorspace", "nplanes", "yccplanes", "resolution", "sigma", "format"):
        assert exported.get(key) == source.get(key), key
    assert np.allclose(exported["lights"], source["lights"], atol=1e-3)
    for key in ("scale", "bias", "range"):
        if key in source["materials"][0]:
            assert np.allclose(exported["materials"][0][key], source["materials"][0][key], rtol=1e-5, atol=1e-6), key
    if "basis" in source:
        assert exported["basis"] == source["basis"]


@pytest.fixture(scope="module")
def unsubsampled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("relight444")
    return {name: copy_444(OPENLIME / name, folder / name) for name in FOLDERS}


def sampling_of(data: bytes) -> list:
    return [layer[1:3] for layer in Image.open(io.BytesIO(data)).layer]


@needs_openlime
@pytest.mark.parametrize("sampling", ["4:2:0", "4:4:4"])
@pytest.mark.parametrize("name", list(FOLDERS))
def test_relight_tiles_are_carried_unchanged_and_export_back_byte_for_byte(unsubsampled, tmp_path, name, sampling):
    source = OPENLIME / name if sampling == "4:2:0" else unsubsampled[name]
    tiles = source_tiles(source)
    factors = [(2, 2), (1, 1), (1, 1)] if sampling == "4:2:0" else [(1, 1)] * 3
    assert all(sampling_of(data) == factors for data in tiles.values())  # as the folders are, and as copied
    scml("import", source, "-o", tmp_path / "coin.gltf", "--pyramid", "always")
    document = json.loads((tmp_path / "coin.gltf").read_text())
    view = document["extensions"]["EXT_scml"]["views"][0]
    assert view["pyramid"] == {"tileSize": 256, "overlap": 0, "baseLevel": 10}
    record = import_step(document)["pyramid"]
    assert record == {"tilesCarried": len(tiles), "tilesDerived": len({k[0] for k in tiles}) * 8}
    planes = [p for m in document["materials"][0]["extensions"]["EXT_scml"]["models"] for p in m["planes"]]
    for (plane, level, column, row), data in tiles.items():
        carried = tmp_path / f"{planes[plane]['pyramid']['uri']}_files/{level + 8}/{column}_{row}.jpg"
        assert carried.read_bytes() == data, carried
    # the levels Relight lacks: SCML-PYR-11 on the texels of the coarsest carried level, then JPEG
    coarsest = decode_image(tiles[(0, 0, 0, 0)]).astype(np.float64)
    expected = np.floor(coarsest.reshape(128, 2, 128, 2, 3).mean(axis=(1, 3)) + 0.5)
    derived = (tmp_path / f"{planes[0]['pyramid']['uri']}_files/7/0_0.jpg").read_bytes()
    # the documented compression of derived levels: JPEG of quality 95, 4:4:4 (SCML-QUANT-9), of exactly those texels
    assert sampling_of(derived) == [(1, 1)] * 3
    assert np.array_equal(decode_image(derived), decode_image(encode_jpeg(expected.astype(np.uint8), 95)))
    validated(tmp_path / "coin.gltf")
    scml("import", source, "-o", tmp_path / "flat.gltf", "--pyramid", "never")
    scml("relight", tmp_path / "flat.gltf", "--light", "0.2,0.3,0.9", "-o", tmp_path / "flat.png")
    scml("relight", tmp_path / "coin.gltf", "--light", "0.2,0.3,0.9", "--level", "10", "-o", tmp_path / "level.png")
    assert (tmp_path / "flat.png").read_bytes() == (tmp_path / "level.png").read_bytes()
    scml("export", tmp_path / "coin.gltf", "--to", "relight", "-o", tmp_path / "back")
    back = source_tiles(tmp_path / "back")
    assert back.keys() == tiles.keys() and all(back[key] == data for key, data in tiles.items())
    assert index_fields(tmp_path / "back") == index_fields(source)
    same_info(json.loads((tmp_path / "back" / "info.json").read_text()), json.loads((source / "info.json").read_text()))


@needs_openlime
def test_subsampled_rgb_tiles_are_refused_by_scml_quant_14_and_their_planes_become_exact_png_pyramids(tmp_path):
    name = "hsh"
    source = copy_444(OPENLIME / name, tmp_path / "rgb420" / name, reencode_rgb_420)
    tiles = source_tiles(source)
    assert all(sampling_of(data) == [(2, 2), (1, 1), (1, 1)] and "adobe" in Image.open(io.BytesIO(data)).info
               for data in tiles.values())
    scml("import", source, "-o", tmp_path / "coin.gltf", "--pyramid", "always")
    document = json.loads((tmp_path / "coin.gltf").read_text())
    record = import_step(document)["pyramid"]
    assert record["tilesCarried"] == 0 and all("SCML-QUANT-14" in reason for reason in record["reencoded"])
    assert import_step(document)["tiles"]["layout"] == FOLDERS[name]
    planes = [p for m in document["materials"][0]["extensions"]["EXT_scml"]["models"] for p in m["planes"]]
    for (plane, level, column, row), data in tiles.items():
        if level == 2:  # the finest level: the decoded source tile, texel for texel
            tile = tmp_path / f"{planes[plane]['pyramid']['uri']}_files/10/{column}_{row}.png"
            assert np.array_equal(decode_image(tile.read_bytes()), decode_image(data)), tile
    validated(tmp_path / "coin.gltf")
    scml("export", tmp_path / "coin.gltf", "--to", "relight", "-o", tmp_path / "back")
    back = source_tiles(tmp_path / "back")
    assert back.keys() == tiles.keys()
    for key, data in tiles.items():
        if key[1] == 2:
            assert np.array_equal(decode_image(back[key]), decode_image(data)), key
    info = json.loads((tmp_path / "back" / "info.json").read_text())
    assert info["format"] == "png"
    same_info({**info, "format": "jpg"}, json.loads((source / "info.json").read_text()))


@pytest.fixture(scope="module")
def png_deepzoom(tmp_path_factory):
    """A small Relight PNG DeepZoom folder (scml export --lossless of an imported PTM): 128 x 128, 32 px tiles."""
    folder = tmp_path_factory.mktemp("pngdz")
    write_ptm(folder / "s.ptm", PTMFile("PTM_1.2", "PTM_FORMAT_RGB", 128, 128, [1.8, 1.7, 0.9, 1.2, 1.1, 0.8],
                                       [120, 125, 110, 100, 90, 20], smooth_texels(128, 128, 18, 5).reshape(128, 128, 3, 6),
                                       None))
    scml("import", folder / "s.ptm", "-o", folder / "s.gltf")
    assert (folder / "s.gltf").is_file()
    relight = folder / "relight"
    scml("export", folder / "s.gltf", "--to", "relight", "--lossless", "-o", relight)
    # tiles of 32 px: rewrite the exported 256 px pyramid (one tile per level here) as OpenLIME's layout of 32 px tiles
    info = json.loads((relight / "info.json").read_text())
    from scml.legacy.deepzoom import pyramid_files
    import scml.legacy.deepzoom as deepzoom
    original = deepzoom.TILE_SIZE
    deepzoom.TILE_SIZE = 32
    try:
        small = folder / "small"
        small.mkdir()
        (small / "info.json").write_text(json.dumps(info))
        for j in range(6):
            texels = decode_image((relight / f"plane_{j}_files/0/0_0.png").read_bytes())
            for name, data in pyramid_files(texels, f"plane_{j}").items():
                (small / name).parent.mkdir(parents=True, exist_ok=True)
                (small / name).write_bytes(data)
    finally:
        deepzoom.TILE_SIZE = original
    return small


def test_png_tiles_the_spec_derives_alike_are_carried_and_export_back_byte_for_byte(png_deepzoom, tmp_path):
    scml("import", png_deepzoom, "-o", tmp_path / "s.gltf", "--pyramid", "always")
    document = json.loads((tmp_path / "s.gltf").read_text())
    tiles = source_tiles(png_deepzoom)
    assert import_step(document)["pyramid"]["tilesCarried"] == len(tiles) == 6 * (16 + 4 + 1)
    validated(tmp_path / "s.gltf")
    scml("export", tmp_path / "s.gltf", "--to", "relight", "-o", tmp_path / "back")
    assert source_tiles(tmp_path / "back") == tiles
    assert index_fields(tmp_path / "back") == index_fields(png_deepzoom)


def to_tarzoom(deepzoom: Path, target: Path) -> Path:
    """The DeepZoom folder as per-plane tarzoom (.tzi/.tzb), tiles in Relight's order."""
    shutil.copytree(deepzoom, target, ignore=shutil.ignore_patterns("*.dzi", "*_files"))
    tiles = source_tiles(deepzoom)
    for j in range(6):
        parts, offsets = [], [0]
        for level in range(3):
            count = 4 // 2 ** (2 - level)
            for row in range(count):
                for column in range(count):
                    parts.append(tiles[(j, level, column, row)])
                    offsets.append(offsets[-1] + len(parts[-1]))
        (target / f"plane_{j}.tzb").write_bytes(b"".join(parts))
        (target / f"plane_{j}.tzi").write_text(json.dumps({"nlevels": 3, "offsets": offsets, "format": "png",
                                                             "overlap": 0, "width": 128, "height": 128, "tilesize": 32}))
    return target


def fails_cleanly(source: Path, tmp_path: Path, needle: str) -> None:
    output = tmp_path / "out" / "bad.gltf"
    output.parent.mkdir(exist_ok=True)
    result = scml("import", source, "-o", output, "--pyramid", "always", check=False)
    assert result.returncode == 1, result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("scml: error:") and needle in result.stderr, \
        result.stderr
    assert not list(output.parent.iterdir()), list(output.parent.iterdir())


def test_bad_relight_pyramids_fail_in_one_line_with_no_output(png_deepzoom, tmp_path):
    missing = shutil.copytree(png_deepzoom, tmp_path / "missing")
    (missing / "plane_3_files/2/1_2.png").unlink()
    fails_cleanly(missing, tmp_path, "missing")
    coarse = shutil.copytree(png_deepzoom, tmp_path / "coarse")  # a coarser tile is not data: it is derived
    (coarse / "plane_1_files/0/0_0.png").unlink()
    scml("import", coarse, "-o", tmp_path / "coarse.gltf", "--pyramid", "always")
    document = json.loads((tmp_path / "coarse.gltf").read_text())
    assert import_step(document)["pyramid"]["tilesCarried"] == 6 * 21 - 1
    assert (tmp_path / "coarse_pyramid/v0-ptm-1_files/5/0_0.png").is_file()
    wrong = shutil.copytree(png_deepzoom, tmp_path / "wrong")
    Image.new("RGB", (31, 32)).save(wrong / "plane_2_files/2/3_3.png")
    fails_cleanly(wrong, tmp_path, "not 32×32")
    outside = tmp_path / "elsewhere.png"
    shutil.copyfile(png_deepzoom / "plane_0_files/2/0_0.png", outside)
    linked = shutil.copytree(png_deepzoom, tmp_path / "linked")
    (linked / "plane_0_files/2/0_0.png").unlink()
    (linked / "plane_0_files/2/0_0.png").symlink_to(outside)
    fails_cleanly(linked, tmp_path, "outside")
    named = shutil.copytree(png_deepzoom, tmp_path / "named")
    descriptor = (named / "plane_0.dzi").read_text().replace('Format="png"', 'Format="../../png"')
    (named / "plane_0.dzi").write_text(descriptor)
    fails_cleanly(named, tmp_path, "Format")
    tarzoom = to_tarzoom(png_deepzoom, tmp_path / "tarzoom")
    scml("import", tarzoom, "-o", tmp_path / "fine.gltf", "--pyramid", "always")  # the well-formed tarzoom imports
    past = shutil.copytree(tarzoom, tmp_path / "past")
    index = json.loads((past / "plane_4.tzi").read_text())
    index["offsets"][-1] += 10
    (past / "plane_4.tzi").write_text(json.dumps(index))
    fails_cleanly(past, tmp_path, "points up to byte")
    lying = shutil.copytree(tarzoom, tmp_path / "lying")
    index = json.loads((lying / "plane_5.tzi").read_text())
    index["offsets"][7], index["offsets"][8] = index["offsets"][8], index["offsets"][7]
    (lying / "plane_5.tzi").write_text(json.dumps(index))
    fails_cleanly(lying, tmp_path, "increasing")
    blob_link = shutil.copytree(tarzoom, tmp_path / "bloblink")
    shutil.move(blob_link / "plane_0.tzb", tmp_path / "plane_0.tzb")
    (blob_link / "plane_0.tzb").symlink_to(tmp_path / "plane_0.tzb")
    fails_cleanly(blob_link, tmp_path, "outside")


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_corrupted_tarzoom_indexes_and_blobs_fail_in_one_error_or_import(png_deepzoom, tmp_path_factory, data):
    """Any change of a .tzi's numbers or a .tzb's bytes ends in a ScmlError or a file, never another exception."""
    from scml.errors import ScmlError
    from scml.legacy.importer import import_with_report
    from scml.pyramid import PyramidOptions
    folder = tmp_path_factory.mktemp("fuzz")
    tarzoom = to_tarzoom(png_deepzoom, folder / "tarzoom")
    plane = data.draw(st.integers(0, 5))
    index = json.loads((tarzoom / f"plane_{plane}.tzi").read_text())
    key = data.draw(st.sampled_from(["offsets", "nlevels", "tilesize", "overlap", "width", "format", "blob"]))
    if key == "offsets":
        position = data.draw(st.integers(0, len(index["offsets"]) - 1))
        index["offsets"][position] = data.draw(st.integers(-5, 10 ** 7))
    elif key == "format":
        index["format"] = data.draw(st.sampled_from(["jpg", "png", "gif", "", "../png"]))
    elif key == "blob":
        blob = bytearray((tarzoom / f"plane_{plane}.tzb").read_bytes())
        at = data.draw(st.integers(0, len(blob) - 1))
        blob[at:at + 8] = data.draw(st.binary(min_size=1, max_size=8))
        (tarzoom / f"plane_{plane}.tzb").write_bytes(bytes(blob))
    else:
        index[key] = data.draw(st.one_of(st.integers(-3, 5000), st.none(), st.text(max_size=3)))
    (tarzoom / f"plane_{plane}.tzi").write_text(json.dumps(index))
    try:
        import_with_report(tarzoom, folder / "out.gltf", maps=False, pyramid=PyramidOptions("always"))
    except ScmlError:
        assert not (folder / "out.gltf").exists() and not (folder / "out_pyramid").exists()
    assert not list(folder.glob(".out*"))  # no temporary file or folder is left behind
