"""``scml import --pyramid``: legacy views written as pyramid views.

Checked against the flat import of the same source: the full level's tiles
hold the flat planes' and maps' texels exactly, relighting the full level
gives the flat file's image byte for byte, coarser levels follow the
derivation rules (an independent float64 statement in test_pyramid_encode),
the band size changes nothing, and every file passes scml-validate --deep and
the Khronos glTF-Validator with no error and no warning.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scml.imageio import decode_image
from scml.legacy.ptm import PTMFile, write_ptm
from scml.legacy.rti import RTIFile, write_rti

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT / "reference" / "tests"))
from test_codec import khronos  # noqa: E402
from test_pyramid_encode import expected_coarser, level_texels, max_level, pyramid_images, scml  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
TABLET = DATA / "ptm" / "tablet1.ptm"


def smooth_texels(height: int, width: int, channels: int, seed: int) -> np.ndarray:
    """Smoothly varying uint8 texels with some noise: a plausible coefficient image of odd size."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    waves = [np.sin(x / (7 + 3 * c) + y / (11 + c)) * np.cos(y / (5 + 2 * c)) for c in range(channels)]
    values = 128 + 90 * np.stack(waves, axis=-1) + rng.normal(0, 6, (height, width, channels))
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    folder = tmp_path_factory.mktemp("legacy")
    height, width = 401, 237  # odd sizes: last tiles and coarser levels of odd size
    luminance = smooth_texels(height, width, 6, 1)
    colour = smooth_texels(height, width, 3, 2)
    write_ptm(folder / "lrgb.ptm", PTMFile("PTM_1.2", "PTM_FORMAT_LRGB", width, height,
                                          [1.8, 1.7, 0.9, 1.2, 1.1, 0.8], [120, 125, 110, 100, 90, 20], luminance, colour))
    # a plausible surface: a strong constant term and small higher terms, so that the derived normals face the camera
    texels = smooth_texels(height, width, 3 * 9, 3).reshape(height, width, 3, 9)
    write_rti(folder / "hsh.rti", RTIFile(3, width, height, [1.0] + [0.1] * 8, [0.2] + [-0.05] * 8, texels))
    return folder


def view_of(document):
    return document["extensions"]["EXT_scml"]["views"][0]


def flat_texels(folder: Path, document, entry) -> np.ndarray:
    """The texels of a flat file's texture of a plane or map entry."""
    image = document["images"][document["textures"][entry["texture"]["index"]]["source"]]
    texels = decode_image((folder / image["uri"]).read_bytes())
    return texels if texels.ndim == 3 else texels[..., None]


def entries(document):
    """Every plane and map entry of view 0's material, planes first, in order."""
    material = document["materials"][view_of(document)["material"]]["extensions"]["EXT_scml"]
    return [p for m in material["models"] for p in m.get("planes", [])] + material.get("maps", [])


def validated(path: Path) -> None:
    result = subprocess.run([str(BIN / "scml-validate"), "--deep", "--format", "json", str(path)], capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    issues = json.loads(result.stdout)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    for file_report in khronos([path]):
        assert file_report["issues"]["numErrors"] == 0 and file_report["issues"]["numWarnings"] == 0, file_report


@pytest.mark.parametrize("name", ["lrgb.ptm", "hsh.rti"])
def test_a_pyramid_import_holds_the_flat_import_at_its_full_level_and_derives_the_coarser_ones(sources, tmp_path, name):
    stem = Path(name).stem
    scml("import", sources / name, "-o", tmp_path / f"{stem}_flat.gltf", "--pyramid", "never")
    scml("import", sources / name, "-o", tmp_path / f"{stem}.gltf", "--pyramid", "always", "--tile-size", "64",
         "--overlap", "1")
    flat = json.loads((tmp_path / f"{stem}_flat.gltf").read_text())
    tiled = json.loads((tmp_path / f"{stem}.gltf").read_text())
    assert "pyramid" not in view_of(flat) and view_of(tiled)["pyramid"] == {"tileSize": 64, "overlap": 1, "baseLevel": 9}
    width, height = view_of(tiled)["width"], view_of(tiled)["height"]
    top = max_level(width, height)
    flat_entries, tiled_entries = entries(flat), entries(tiled)
    assert len(flat_entries) == len(tiled_entries) == len(pyramid_images(tiled))
    for flat_entry, (uri, semantic, tiled_entry) in zip(flat_entries, pyramid_images(tiled)):
        assert {k: v for k, v in flat_entry.items() if k != "texture"} == \
            {k: v for k, v in tiled_entry.items() if k not in ("texture", "pyramid")}
        finest = level_texels(tmp_path, uri, top, width, height, 64, 1)
        assert np.array_equal(finest, flat_texels(tmp_path, flat, flat_entry).astype(np.int64)), uri
        finer = finest
        for level in range(top - 1, top - 4, -1):
            coarser = level_texels(tmp_path, uri, level, width, height, 64, 1)
            assert np.array_equal(coarser, expected_coarser(finer, semantic)), (uri, level)
            finer = coarser
    scml("relight", tmp_path / f"{stem}_flat.gltf", "--light", "0.3,-0.2,0.9", "-o", tmp_path / "flat.png")
    scml("relight", tmp_path / f"{stem}.gltf", "--light", "0.3,-0.2,0.9", "--level", str(top), "-o", tmp_path / "full.png")
    assert (tmp_path / "flat.png").read_bytes() == (tmp_path / "full.png").read_bytes()
    scml("relight", tmp_path / f"{stem}.gltf", "--light", "0.3,-0.2,0.9", "--level", str(top), "--region", "70,130,100,90",
         "-o", tmp_path / "region.png")
    full, region = decode_image((tmp_path / "full.png").read_bytes()), decode_image((tmp_path / "region.png").read_bytes())
    assert np.array_equal(region, full[130:220, 70:170])
    validated(tmp_path / f"{stem}.gltf")


def test_the_band_size_changes_no_tile_and_a_glb_keeps_its_tiles_beside_it(sources, tmp_path):
    scml("import", sources / "lrgb.ptm", "-o", tmp_path / "one.glb", "--pyramid", "always", "--tile-size", "64")
    scml("import", sources / "lrgb.ptm", "-o", tmp_path / "many.glb", "--pyramid", "always", "--tile-size", "64",
         "--memory-budget", "16")
    one, many = sorted((tmp_path / "one_pyramid").rglob("*.png")), sorted((tmp_path / "many_pyramid").rglob("*.png"))
    assert len(one) == len(many) > 50
    for a, b in zip(one, many):
        assert a.relative_to(tmp_path / "one_pyramid") == b.relative_to(tmp_path / "many_pyramid")
        assert np.array_equal(decode_image(a.read_bytes()), decode_image(b.read_bytes())), a
    validated(tmp_path / "many.glb")


def test_auto_keeps_a_small_import_flat_and_bad_options_fail_in_one_line(sources, tmp_path):
    scml("import", sources / "hsh.rti", "-o", tmp_path / "auto.gltf")
    assert "pyramid" not in view_of(json.loads((tmp_path / "auto.gltf").read_text()))
    assert not (tmp_path / "auto_pyramid").exists()
    for options in (["--tile-size", "0"], ["--tile-size", "8", "--overlap", "8"], ["--memory-budget", "4"]):
        result = scml("import", sources / "hsh.rti", "-o", tmp_path / "bad.gltf", "--pyramid", "always", *options,
                      check=False)
        assert result.returncode == 1 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, options
        assert not list(tmp_path.glob("bad*")) and not list(tmp_path.glob(".bad*"))


@pytest.mark.skipif(not TABLET.is_file(), reason=f"{TABLET} is absent (real PTM from ../shared/data)")
def test_a_real_jpeg_lrgb_ptm_imports_as_a_valid_pyramid_equal_to_the_flat_import(tmp_path):
    scml("import", TABLET, "-o", tmp_path / "flat.gltf", "--pyramid", "never")
    scml("import", TABLET, "-o", tmp_path / "tablet.gltf", "--pyramid", "always", "--tile-size", "200")
    scml("relight", tmp_path / "flat.gltf", "--light", "-0.4,0.1,0.9", "-o", tmp_path / "a.png")
    scml("relight", tmp_path / "tablet.gltf", "--light", "-0.4,0.1,0.9", "--level", "9", "-o", tmp_path / "b.png")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    validated(tmp_path / "tablet.gltf")
