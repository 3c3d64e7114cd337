"""Reading a level and a region of a pyramid view (SCML-PYR-14..16) and `scml relight --level --region`."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.errors import ScmlError
from scml.gltf import read_file
from scml.gltf.decode import read_view
from scml.imageio import decode_image

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "spec" / "EXT_scml" / "examples" / "pyramid" / "pyramid.gltf"
LIGHT = np.array([0.3, 0.2, 0.9])
LIGHT = LIGHT / np.linalg.norm(LIGHT)


def relit(level=None, region=None, path=EXAMPLE):
    decoded = read_view(path, 0, level, region)
    return decoded.views[0].models["ptm"].relight(LIGHT), decoded.level_resources


def test_a_region_is_the_same_pixels_as_the_whole_level():
    full, _ = relit(10)
    part, resources = relit(10, (250, 240, 20, 30))
    assert part.shape[:2] == (30, 20)
    np.testing.assert_array_equal(part, full[240:270, 250:270])
    # the region lies in the cores of tiles (0,0) and (1,0) at columns <254 and >=254, rows <254 and >=254
    assert sorted(Path(n).name for n in resources.tiles_read if "v0-ptm-0" in n) == ["0_0.png", "0_1.png", "1_0.png", "1_1.png"]


def test_a_region_inside_one_core_reads_one_tile_per_plane():
    _, resources = relit(10, (300, 10, 40, 40))
    assert len(resources.tiles_read) == 5  # three planes, two maps
    assert all(name.endswith("_files/10/1_0.png") for name in resources.tiles_read)


def test_the_default_is_the_full_view_and_the_base_level_equals_the_material_alone():
    full, _ = relit()
    assert full.shape[:2] == (400, 600)
    base, _ = relit(8)
    material_only = read_file(EXAMPLE).views[0].models["ptm"].relight(LIGHT)
    assert base.shape[:2] == (100, 150)
    np.testing.assert_array_equal(base, material_only)


def test_a_level_is_evaluated_from_its_own_texels():
    """Level 6 (38 x 25, one tile) by the PTM lrgb formula written out here from the tile's texels."""
    folder = EXAMPLE.parent
    gltf = json.loads(EXAMPLE.read_text())
    planes = gltf["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"]
    vector = np.zeros((25, 38, 9))
    for plane in planes:
        texels = decode_image((folder / f"{plane['pyramid']['uri']}_files/6/0_0.png").read_bytes()).astype(float)
        vector[..., plane["coefficients"]] = np.asarray(plane["offset"]) + np.asarray(plane["scale"]) * texels / 255
    u, v = LIGHT[0], LIGHT[1]
    luminance = vector[..., :6] @ np.array([u * u, v * v, u * v, u, v, 1.0])
    expected = luminance[..., None] * vector[..., 6:9]
    found, _ = relit(6)
    np.testing.assert_allclose(found, expected, atol=1e-5)


def test_levels_and_regions_outside_the_view_and_views_without_pyramid_are_refused(tmp_path):
    with pytest.raises(ScmlError, match="levels are 0..10"):
        relit(11)
    with pytest.raises(ScmlError, match="not inside level 9"):
        relit(9, (290, 0, 20, 5))
    plain = ROOT / "spec" / "EXT_scml" / "examples" / "ptm_lrgb" / "ptm_lrgb.gltf"
    with pytest.raises(ScmlError, match="has no pyramid"):
        read_view(plain, 0, 2, None)


def test_a_tile_uri_escaping_the_asset_is_refused(tmp_path):
    folder = tmp_path / "hostile_pyramid"
    shutil.copytree(EXAMPLE.parent, folder)
    path = folder / "pyramid.gltf"
    gltf = json.loads(path.read_text())
    gltf["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][0]["pyramid"]["uri"] = "../../etc/v0"
    path.write_text(json.dumps(gltf))
    with pytest.raises(ScmlError, match="outside the asset"):
        read_view(path, 0, 0, None)


def test_the_command_line_writes_the_region(tmp_path):
    out = tmp_path / "region.png"
    result = subprocess.run([str(Path(sys.executable).with_name("scml")), "relight", str(EXAMPLE), "--light", "0.3,0.2,0.9",
                             "--raw", "--bits", "16", "--level", "9", "--region", "10,20,30,40", "-o", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    with Image.open(out) as image:
        assert image.size == (30, 40)
    bad = subprocess.run([str(Path(sys.executable).with_name("scml")), "relight", str(EXAMPLE), "--light", "0,0,1",
                          "--region", "1,2", "-o", str(tmp_path / "x.png")], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr and not (tmp_path / "x.png").exists()


def test_info_shows_the_pyramid():
    result = subprocess.run([str(Path(sys.executable).with_name("scml")), "info", str(EXAMPLE)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "levels 0..10, tiles 254 + overlap 1, base level 8 (150x100" in result.stdout.replace("levels      ", "levels ")
