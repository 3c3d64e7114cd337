"""PTM import and export: every variant, the real JPEG_LRGB tablet, exact round trips, bad input."""
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.cli import main
from scml.errors import ScmlError
from scml.gltf import read_file
from scml.legacy.ptm import read_ptm

ROOT = Path(__file__).resolve().parents[2]
TABLET = ROOT.parent / "shared" / "data" / "ptm" / "tablet1.ptm"
LIGHTS = [np.array(v) / np.linalg.norm(v) for v in ([0.5, 0.3, 0.81], [-0.4, 0.2, 0.9], [0.0, -0.6, 0.8])]
RNG = np.random.default_rng(5)
SCALE = [1.5, 1.5, 1.8, 1.0, 1.0, 1.2]
BIAS = [120, 128, 100, 127, 127, 0]


def header(version, name, width, height):
    return (f"{version}\n{name}\n{width}\n{height}\n" + " ".join(map(str, SCALE)) + "\n" + " ".join(map(str, BIAS)) + "\n").encode()


def independent_render(stored_lum, stored_rgb, light, lrgb):
    """legacy-formats.md: coefficient = scale (byte - bias); value = sum(a_k P_k) / 255, times rgb / 255 for LRGB.
    Inputs are in the file's own (bottom-up) row order; the result is flipped to top-first here."""
    lu, lv = light[0], light[1]
    basis = np.array([lu * lu, lv * lv, lu * lv, lu, lv, 1.0])
    a = np.asarray(SCALE) * (stored_lum.astype(np.float64) - np.asarray(BIAS))
    value = a @ basis / 255.0
    out = (stored_rgb / 255.0) * value[..., None] if lrgb else value
    return np.clip(out[::-1], 0, 1)


def stream(plane):
    buffer = io.BytesIO()
    Image.fromarray(plane).save(buffer, format="JPEG", quality=95)
    return buffer.getvalue()


def make_variant(path, variant, width=6, height=4):
    lum = RNG.integers(0, 256, size=(height, width, 6), dtype=np.uint8)
    rgb = RNG.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    rgb_blocks = RNG.integers(0, 256, size=(3, height, width, 6), dtype=np.uint8)
    if variant == "rgb":
        path.write_bytes(header("PTM_1.2", "PTM_FORMAT_RGB", width, height) + rgb_blocks.tobytes())
        return np.moveaxis(rgb_blocks, 0, 2), None
    if variant == "lum":
        path.write_bytes(header("PTM_1.2", "PTM_FORMAT_LUM", width, height) + lum.tobytes())
        return lum[:, :, None, :], None
    if variant == "lrgb-1.2":
        path.write_bytes(header("PTM_1.2", "PTM_FORMAT_LRGB", width, height) + lum.tobytes() + rgb.tobytes())
        return lum, rgb
    if variant == "lrgb-1.1":
        path.write_bytes(header("PTM_1.1", "PTM_FORMAT_LRGB", width, height) + np.concatenate([lum, rgb], -1).tobytes())
        return lum, rgb
    # JPEG_LRGB with prediction: plane 1 predicted from plane 0, plane 7 from an inverted plane 6, a side-info patch.
    planes = [np.ascontiguousarray(lum[..., k]) for k in range(6)] + [np.ascontiguousarray(rgb[..., c]) for c in range(3)]
    decoded = [np.asarray(Image.open(io.BytesIO(stream(p)))) for p in planes]
    stored = list(planes)
    residual1 = ((decoded[1].astype(int) - decoded[0].astype(int) + 128) % 256).astype(np.uint8)
    residual7 = ((decoded[7].astype(int) - (255 - decoded[6].astype(int)) + 128) % 256).astype(np.uint8)
    stored[1], stored[7] = residual1, residual7
    streams = [stream(p) for p in stored]
    truth = [np.asarray(Image.open(io.BytesIO(s))) for s in streams]
    truth[1] = ((truth[1].astype(int) + truth[0].astype(int) - 128) % 256).astype(np.uint8)
    truth[7] = ((truth[7].astype(int) + (255 - truth[6].astype(int)) - 128) % 256).astype(np.uint8)
    for k in (0, 2, 3, 4, 5, 6, 8):
        truth[k] = np.asarray(Image.open(io.BytesIO(streams[k])))
    side = bytes([0, 0, 0, 5, 77])  # pixel 5 of plane 2 becomes 77
    truth[2] = truth[2].copy()
    truth[2].reshape(-1)[5] = 77
    sizes = [len(s) for s in streams]
    side_sizes = [0, 0, 5, 0, 0, 0, 0, 0, 0]
    text = header("PTM_1.2", "PTM_FORMAT_JPEG_LRGB", width, height) + (
        "95\n" + "0 0 0 0 0 0 0 1 0\n" + "0 " * 9 + "\n" + "0 " * 9 + "\n" + "0 2 1 3 4 5 6 8 7\n"
        + "-1 0 -1 -1 -1 -1 -1 6 -1\n" + " ".join(map(str, sizes)) + "\n" + " ".join(map(str, side_sizes)) + "\n").encode()
    body = b"".join(s + (side if i == 2 else b"") for i, s in enumerate(streams))
    path.write_bytes(text + body)
    return np.stack(truth[:6], -1), np.stack(truth[6:], -1)


@pytest.mark.parametrize("variant", ["rgb", "lum", "lrgb-1.2", "lrgb-1.1", "jpeg-lrgb-predicted"])
def test_each_variant_decodes_to_its_own_formula(tmp_path, variant):
    path = tmp_path / "x.ptm"
    stored_lum, stored_rgb = make_variant(path, variant)
    model = read_ptm(path).model()
    for light in LIGHTS:
        expected = independent_render(stored_lum, stored_rgb, light, stored_rgb is not None)
        np.testing.assert_allclose(model.relight(light), expected, atol=1e-5)


@pytest.mark.parametrize("variant", ["rgb", "lum", "lrgb-1.2", "lrgb-1.1", "jpeg-lrgb-predicted"])
def test_import_then_export_reproduces_the_coefficient_bytes(tmp_path, variant, capsys):
    source = tmp_path / "x.ptm"
    make_variant(source, variant)
    original = read_ptm(source)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    assert main(["export", str(tmp_path / "x.glb"), "--to", "ptm", "-o", str(tmp_path / "back.ptm")]) == 0
    back = read_ptm(tmp_path / "back.ptm")
    np.testing.assert_array_equal(back.luminance, original.luminance)
    if original.colour is not None:
        np.testing.assert_array_equal(back.colour, original.colour)
    assert back.scale == pytest.approx(original.scale, rel=1e-6) and back.bias == original.bias


def tablet():
    if not TABLET.exists():
        pytest.skip(f"real PTM not present at {TABLET} (see ../shared/data/MANIFEST.md)")
    return TABLET


def independent_tablet_bytes(path):
    """A second, minimal JPEG_LRGB reader written from legacy-formats.md, for the test only."""
    data = path.read_bytes()
    lines = data.split(b"\n")
    width, height = int(lines[2]), int(lines[3])
    fields = [list(map(int, line.split())) for line in lines[7:14]]
    transforms, _, _, order, references, sizes, side_sizes = fields
    offset = sum(len(line) + 1 for line in lines[:14])
    planes = []
    for size, side in zip(sizes, side_sizes):
        planes.append(np.asarray(Image.open(io.BytesIO(data[offset:offset + size])), np.int32))
        offset += size + side
        assert side == 0
    for rank in range(9):
        index = order.index(rank)
        if references[index] >= 0:
            source = planes[references[index]]
            planes[index] = (planes[index] + (255 - source if transforms[index] & 1 else source) - 128) % 256
    return np.stack(planes[:6], -1), np.stack(planes[6:], -1), width, height


@pytest.mark.realdata
def test_the_real_tablet_imports_and_relights_as_its_format_says(tmp_path, capsys):
    lum, rgb, width, height = independent_tablet_bytes(tablet())
    assert main(["import", str(tablet()), "-o", str(tmp_path / "tablet.glb")]) == 0
    decoded = read_file(tmp_path / "tablet.glb")
    model = decoded.views[0].models["ptm"]
    global SCALE, BIAS
    header_values = decoded.root["processing"][0]["parameters"]
    assert decoded.root["processing"][0]["operation"] == "import" and "JPEG_LRGB" in decoded.root["processing"][0]["source"]
    saved = (SCALE, BIAS)
    SCALE, BIAS = header_values["scale"], header_values["bias"]
    try:
        for light in LIGHTS:
            expected = independent_render(lum, rgb, light, True)
            assert np.abs(model.relight(light) - expected).max() <= 1 / 255  # within one 8-bit level
    finally:
        SCALE, BIAS = saved
    from scml_validator import validate_file
    report = validate_file(tmp_path / "tablet.glb")
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    node = shutil.which("node")
    result = subprocess.run([node, str(ROOT / "tools" / "khronos_validate.js"), str(tmp_path / "tablet.glb")],
                            capture_output=True, text=True, timeout=300)
    issues = json.loads(result.stdout)[0]["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0
    assert {m.semantic for m in decoded.views[0].maps} == {"normal", "albedo", "ambient"}


@pytest.mark.parametrize("content,message", [
    (b"", "truncated PTM header"),
    (b"GIF89a\n", "not a PTM file"),
    (b"PTM_1.2\nPTM_FORMAT_WEIRD\n", "unknown PTM format"),
    (b"PTM_1.2\nPTM_FORMAT_PTM_LUT\n4\n4\n", "not supported"),
    (b"PTM_1.2\nPTM_FORMAT_LUM\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n" + b"\0" * 95, "truncated"),
    (b"PTM_1.2\nPTM_FORMAT_RGB\n100000000\n100000000\n1 1 1 1 1 1\n0 0 0 0 0 0\n", "absurd PTM dimensions"),
    (b"PTM_1.2\nPTM_FORMAT_RGB\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n" + b"\0" * 100, "truncated"),
    (b"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n90\n" + b"0 " * 27 + b"\n0 1 2 3 4 5 6 7 8\n"
     + b"-1 " * 9 + b"\n" + b"10 " * 9 + b"\n" + b"0 " * 9 + b"\n" + b"\0" * 95, "JPEG stream 0 cannot be decoded"),
    (b"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n90\n" + b"0 " * 27 + b"\n0 1 2 3 4 5 6 7 8\n"
     + b"-1 " * 9 + b"\n" + b"100 " * 9 + b"\n" + b"0 " * 9 + b"\n" + b"\0" * 20, "truncated"),
    (b"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n90\n" + b"0 " * 27 + b"\n0 1 2 3 4 5 6 7 7\n"
     + b"-1 " * 9 + b"\n" + b"10 " * 9 + b"\n" + b"0 " * 9 + b"\n", "inconsistent plane order"),
    (b"PTM_1.2\nPTM_FORMAT_RGB\n4\nfour\n", "malformed number"),
])
def test_bad_ptm_files_give_one_clear_error(tmp_path, content, message, capsys):
    path = tmp_path / "bad.ptm"
    path.write_bytes(content)
    with pytest.raises(ScmlError, match=message):
        read_ptm(path)
    assert main(["import", str(path), "-o", str(tmp_path / "out.glb")]) == 1
    assert not (tmp_path / "out.glb").exists()
    assert capsys.readouterr().err.count("\n") == 1
