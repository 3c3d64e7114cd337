"""Pyramid views (SCML-PYR-*): the example is clean; each defect of a copy of it gets its code; hostile pyramids
are refused in bounded time and memory (a fresh, memory-capped process, as in test_hardening)."""
import io
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
from test_hardening import bounded, codes, no_fault, run  # noqa: E402

from scml_validator import validate_file
from scml_validator.report import Options

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "spec" / "EXT_scml" / "examples" / "pyramid"
TILES = "pyramid/v0-ptm-0_files"


@pytest.fixture
def copy(tmp_path):
    target = tmp_path / "pyramid"
    shutil.copytree(EXAMPLE, target)
    return target


def report_codes(folder: Path, deep: bool = False):
    report = validate_file(folder / "pyramid.gltf", Options(deep=deep))
    return [m["code"] for m in report["issues"]["messages"] if m["severity"] <= 1], report


def texels(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image).copy()


def save(path: Path, pixels: np.ndarray) -> None:
    Image.fromarray(pixels).save(path, format="PNG")


def edit_gltf(folder: Path, change) -> None:
    path = folder / "pyramid.gltf"
    gltf = json.loads(path.read_text())
    change(gltf)
    path.write_text(json.dumps(gltf))


def view(gltf):
    return gltf["extensions"]["EXT_scml"]["views"][0]


def test_the_example_is_clean_in_both_modes(copy):
    assert report_codes(copy)[0] == []
    assert report_codes(copy, deep=True)[0] == []


def test_a_missing_tile(copy):
    (copy / TILES / "10" / "2_1.png").unlink()
    found, report = report_codes(copy)
    assert found == ["PYRAMID_TILE_MISSING"]
    message = report["issues"]["messages"][0]
    assert message["pointer"] == "/materials/0/extensions/EXT_scml/models/0/planes/0/pyramid/uri"
    assert "10/2_1.png" in message["message"]


def test_a_tile_without_its_overlap(copy):
    path = copy / TILES / "9" / "1_0.png"
    save(path, texels(path)[:, 1:])
    assert report_codes(copy)[0] == ["PYRAMID_TILE_SIZE"]


def test_a_tile_of_another_channel_count(copy):
    path = copy / TILES / "4" / "0_0.png"
    save(path, texels(path)[..., 0])
    assert report_codes(copy)[0] == ["PYRAMID_TILE_FORMAT"]


def test_a_jpeg_named_png(copy):
    path = copy / TILES / "3" / "0_0.png"
    pixels = texels(path)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="JPEG")
    path.write_bytes(buffer.getvalue())
    assert report_codes(copy)[0] == ["PYRAMID_TILE_FORMAT"]


def test_a_coarse_level_that_is_not_the_mean_is_found_in_deep_mode_only(copy):
    path = copy / TILES / "7" / "0_0.png"
    pixels = texels(path)
    pixels[10, 10] = (pixels[10, 10].astype(int) + 40) % 256
    save(path, pixels)
    assert report_codes(copy)[0] == []
    assert report_codes(copy, deep=True)[0] == ["PYRAMID_LEVEL_MISMATCH"]


def test_a_level_taken_by_subsampling_instead_of_the_mean_fails(copy):
    finer = texels(copy / TILES / "4" / "0_0.png")
    save(copy / TILES / "3" / "0_0.png", np.ascontiguousarray(finer[::2, ::2]))
    assert "PYRAMID_LEVEL_MISMATCH" in report_codes(copy, deep=True)[0]


def test_overlap_texels_that_differ_from_the_neighbour(copy):
    path = copy / TILES / "10" / "1_0.png"
    pixels = texels(path)
    pixels[5, 0] = 255 - pixels[5, 0]  # column 0 of tile 1 is the overlap: column 253 of the level, tile 0's core
    save(path, pixels)
    assert report_codes(copy, deep=True)[0] == ["PYRAMID_OVERLAP_MISMATCH"]


def test_a_base_texture_that_is_not_the_base_level(copy):
    path = copy / "pyramid_0.png"
    pixels = texels(path)
    pixels[50, 50] = 255 - pixels[50, 50]
    save(path, pixels)
    assert report_codes(copy, deep=True)[0] == ["PYRAMID_LEVEL_MISMATCH"]


def test_base_level_size_and_range(copy):
    edit_gltf(copy, lambda g: view(g)["pyramid"].update(baseLevel=9))
    found = report_codes(copy)[0]
    assert set(found) == {"PYRAMID_BASE_SIZE"} and len(found) == 5 + 2  # five data textures, two core slots share them
    edit_gltf(copy, lambda g: view(g)["pyramid"].update(baseLevel=11))
    assert "PYRAMID_BASE_SIZE" in report_codes(copy)[0]


def test_overlap_not_less_than_tile_size(copy):
    edit_gltf(copy, lambda g: view(g)["pyramid"].update(overlap=254))
    assert report_codes(copy)[0] == ["PYRAMID_TILE_SIZE"]


@pytest.mark.hostile_uris
@pytest.mark.parametrize("uri", ["../../v0-ptm-0", "/etc/v0", "https://example.org/v0", "pyramid/v0?x=1"])
def test_unusable_uris(copy, uri):
    edit_gltf(copy, lambda g: g["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][0]["pyramid"].update(uri=uri))
    assert report_codes(copy)[0] == ["PYRAMID_URI"]


@pytest.mark.hostile_uris
def test_a_symlinked_tile_folder_escaping_the_asset_is_refused(copy, tmp_path):
    outside = tmp_path / "outside"
    shutil.move(copy / TILES, outside)
    os.symlink(outside, copy / TILES)
    found = report_codes(copy)[0]
    assert found == ["PYRAMID_URI"] or set(found) == {"PYRAMID_TILE_MISSING"}, found


def test_a_fifo_tile_never_blocks(copy):
    path = copy / TILES / "0" / "0_0.png"
    path.unlink()
    os.mkfifo(path)
    code, report, usage = run("--format", "json", copy / "pyramid.gltf")
    bounded(usage)
    no_fault(report)
    assert "PYRAMID_TILE_MISSING" in codes(report)


def test_a_plane_without_pyramid_and_a_pyramid_plane_in_a_plain_view(copy):
    edit_gltf(copy, lambda g: g["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][1].pop("pyramid"))
    assert report_codes(copy)[0] == ["PYRAMID_URI"]
    edit_gltf(copy, lambda g: view(g).pop("pyramid"))
    found = report_codes(copy)[0]
    assert "PYRAMID_URI" in found


@pytest.mark.parametrize("size,tile", [(100_000, 1), (1 << 40, 254), (10 ** 30, 510)])
def test_hostile_geometry_is_refused_without_enumerating(copy, size, tile):
    edit_gltf(copy, lambda g: view(g).update(width=size, height=size, pyramid={"tileSize": tile, "overlap": 0, "baseLevel": 0}))
    code, report, usage = run("--format", "json", "--deep", copy / "pyramid.gltf")
    bounded(usage)
    no_fault(report)
    assert "INPUT_TOO_LARGE" in codes(report)
    assert usage["cpu"] < 5
