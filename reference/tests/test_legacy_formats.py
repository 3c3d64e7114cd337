"""RTI, Relight and WebRTIViewer import and export: real files and small generated ones, exact round trips, bad input.

Each imported file is relit by the reference decoder and compared with the
source format's own formula, implemented independently in legacy_reference.py.
"""
import filecmp
import io
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from legacy_reference import relight_render, rti_render, webrti_render
from scml.cli import main
from scml.errors import ScmlError
from scml.gltf import read_file

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
RELIGHT_TEST = DATA / "relight" / "test_c8328264" / "test"
OPENLIME = DATA / "openlime" / "dist" / "assets" / "rti"
WEBRTI = DATA / "webrtiviewer" / "webViewer" / "webrti"
# θ ≤ 65°: Relight's viewer clamps HSH at θ = π/2 − 0.15, the spec at 1.52; both leave these lights alone.
LIGHTS = [np.array(v) / np.linalg.norm(v) for v in
          ([0.0, 0.0, 1.0], [0.5, 0.3, 0.81], [-0.4, 0.2, 0.9], [0.0, -0.6, 0.8], [0.75, -0.2, 0.5], [-0.6, -0.5, 0.62])]
RNG = np.random.default_rng(11)
LEVEL = 1 / 255 + 1e-6


def real(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real legacy data not present at {path} (see ../shared/data/MANIFEST.md)")
    return path


def model_of(path: Path):
    decoded = read_file(path)
    (model,) = decoded.views[0].models.values()
    return model


def assert_clean(*paths: Path) -> None:
    """0 errors and 0 warnings from our validator and from the Khronos glTF-Validator."""
    from scml_validator import validate_file
    for path in paths:
        report = validate_file(path)
        assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    result = subprocess.run([shutil.which("node"), str(ROOT / "tools" / "khronos_validate.js"), *map(str, paths)],
                            capture_output=True, text=True, timeout=600)
    for report in json.loads(result.stdout):
        assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]


# ---------------------------------------------------------------- generated Relight folders

def jpeg(pixels: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="JPEG", quality=92, subsampling=0)
    return buffer.getvalue()


def relight_info(kind, space, n, width, height, lights=None, **extra):
    material = {"scale": [float(v) for v in RNG.uniform(0.5, 2.0, n)], "bias": [float(v) for v in RNG.uniform(0.1, 0.6, n)]}
    if space in ("mrgb", "mycc"):
        material["range"] = [float(v) for v in RNG.uniform(200, 900, n)]
    info = {"width": width, "height": height, "format": "jpg", "type": kind, "colorspace": space, "materials": [material]}
    info.update(extra)
    if lights is not None:
        info["lights"] = [float(v) for v in lights.reshape(-1)]
    return info


def dome(count=24):
    i = np.arange(count) + 0.5
    z = 1 - i / count * 0.85
    azimuth = math.pi * (3 - math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(azimuth), r * np.sin(azimuth), z], -1)


def write_relight(folder: Path, variant: str, layout: str = "image", width=40, height=24) -> None:
    """A small Relight folder: ptm, lptm, hsh4, hsh9, rbf, ycc, bln, ybln; planes plain, DeepZoom, tarzoom or interleaved."""
    folder.mkdir()
    lights = dome()
    if variant == "ptm":
        info = relight_info("ptm", "rgb", 18, width, height, nplanes=18)
    elif variant == "lptm":
        info = relight_info("ptm", "lrgb", 9, width, height, nplanes=9)
    elif variant.startswith("hsh"):
        terms = int(variant[3:])
        info = relight_info("hsh", "rgb", 3 * terms, width, height, nplanes=3 * terms)
    elif variant == "rbf":
        info = relight_info("rbf", "mrgb", 6, width, height, lights, nplanes=6, sigma=0.4)
        (folder / "materials.bin").write_bytes(RNG.integers(60, 200, (7 * len(lights) * 3), dtype=np.uint8).tobytes())
    elif variant == "bln":
        info = relight_info("bilinear", "mrgb", 6, width, height, lights, nplanes=6, resolution=5)
        info["basis"] = [int(v) for v in RNG.integers(60, 200, 7 * 25 * 3)]
    else:  # Y, Co, Cg with 5 luma and 2 + 2 chroma planes; rbf or bilinear
        kind, nodes = ("bilinear", 36) if variant == "ybln" else ("rbf", len(lights))
        extra = {"resolution": 6} if variant == "ybln" else {"sigma": 0.4}
        info = relight_info(kind, "mycc", 9, width, height, lights, yccplanes=[5, 2, 2], **extra)
        basis = RNG.integers(60, 200, (10, nodes, 3))
        for position in range(9):  # Relight fills the channels a chroma or luma plane does not use with 127
            used = position % 3 if position < 6 else 0
            basis[position + 1, :, [c for c in range(3) if c != used]] = 127
        info["basis"] = [int(v) for v in basis.reshape(-1)]
    n = info.get("nplanes") or sum(info["yccplanes"])
    planes = [RNG.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(math.ceil(n / 3))]
    tile = 16
    for j, plane in enumerate(planes):
        if layout == "image":
            (folder / f"plane_{j}.jpg").write_bytes(jpeg(plane))
        elif layout == "deepzoom":
            (folder / f"plane_{j}.dzi").write_text(
                '<?xml version="1.0" encoding="UTF-8"?><Image xmlns="http://schemas.microsoft.com/deepzoom/2008" '
                f'Format="jpg" Overlap="0" TileSize="{tile}"><Size Height="{height}" Width="{width}"/></Image>')
            level = folder / f"plane_{j}_files" / "2"
            level.mkdir(parents=True)
            (folder / f"plane_{j}_files" / "0").mkdir()
            for r in range(math.ceil(height / tile)):
                for c in range(math.ceil(width / tile)):
                    (level / f"{c}_{r}.jpg").write_bytes(jpeg(np.ascontiguousarray(plane[r * tile:(r + 1) * tile, c * tile:(c + 1) * tile])))
    if layout in ("tarzoom", "itarzoom"):
        levels = [(math.ceil(width / 2 ** (2 - k)), math.ceil(height / 2 ** (2 - k))) for k in range(3)]
        streams = [[] for _ in planes]
        for k, (w, h) in enumerate(levels):
            for j, plane in enumerate(planes):
                small = np.asarray(Image.fromarray(plane).resize((w, h))) if k < 2 else plane
                for r in range(math.ceil(h / tile)):
                    for c in range(math.ceil(w / tile)):
                        streams[j].append(jpeg(np.ascontiguousarray(small[r * tile:(r + 1) * tile, c * tile:(c + 1) * tile])))
        if layout == "tarzoom":
            for j, tiles in enumerate(streams):
                offsets = np.concatenate([[0], np.cumsum([len(t) for t in tiles])]).tolist()
                (folder / f"plane_{j}.tzb").write_bytes(b"".join(tiles))
                (folder / f"plane_{j}.tzi").write_text(json.dumps({"tilesize": tile, "overlap": 0, "format": "jpg",
                                                                   "nlevels": 3, "width": width, "height": height,
                                                                   "offsets": offsets}))
        else:
            ordered = [streams[j][t] for t in range(len(streams[0])) for j in range(len(planes))]
            offsets = np.concatenate([[0], np.cumsum([len(t) for t in ordered])]).tolist()
            (folder / "planes.tzb").write_bytes(b"".join(ordered))
            (folder / "planes.tzi").write_text(json.dumps({"mode": "interleaved", "stride": len(planes), "tilesize": tile,
                                                           "overlap": 0, "format": "jpg", "nlevels": 3, "width": width,
                                                           "height": height, "offsets": offsets}))
    (folder / "info.json").write_text(json.dumps(info))


RELIGHT_VARIANTS = ["ptm", "lptm", "hsh4", "hsh9", "rbf", "ycc", "bln", "ybln"]


@pytest.mark.parametrize("variant", RELIGHT_VARIANTS)
@pytest.mark.parametrize("layout", ["image", "deepzoom", "tarzoom", "itarzoom"])
def test_generated_relight_folders_import_to_their_own_formula(tmp_path, variant, layout, capsys):
    source = tmp_path / "web"
    write_relight(source, variant, layout)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    model = model_of(tmp_path / "x.glb")
    for light in LIGHTS:
        assert np.abs(model.relight(light) - relight_render(source, light)).max() <= LEVEL


@pytest.mark.parametrize("variant", RELIGHT_VARIANTS)
def test_relight_round_trip_reproduces_planes_basis_scale_and_bias(tmp_path, variant, capsys):
    source = tmp_path / "web"
    write_relight(source, variant)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    assert main(["export", str(tmp_path / "x.glb"), "--to", "relight", "-o", str(tmp_path / "back")]) == 0
    _assert_same_relight(source, tmp_path / "back")


def _assert_same_relight(source: Path, back: Path) -> None:
    before, after = json.loads((source / "info.json").read_text()), json.loads((back / "info.json").read_text())
    for j in range(len(list(source.glob("plane_*.jpg")))):
        assert filecmp.cmp(source / f"plane_{j}.jpg", back / f"plane_{j}.jpg", shallow=False), j
    for key in before["materials"][0]:
        np.testing.assert_allclose(after["materials"][0][key], before["materials"][0][key], rtol=1e-6, atol=1e-7)
    assert (before["type"], before["colorspace"], before.get("nplanes"), before.get("yccplanes")) == \
           (after["type"], after["colorspace"], after.get("nplanes"), after.get("yccplanes"))
    if before["colorspace"] in ("mrgb", "mycc"):
        raw = before.get("basis") or list(np.frombuffer((source / "materials.bin").read_bytes(), np.uint8))
        assert after["basis"] == [int(v) for v in raw]
        key = "sigma" if before["type"] == "rbf" else "resolution"
        assert after[key] == before[key]


def test_a_tiled_source_exports_lossless_png_planes(tmp_path, capsys):
    source = tmp_path / "web"
    write_relight(source, "hsh9", "deepzoom")
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    assert main(["export", str(tmp_path / "x.glb"), "--to", "relight", "--lossless", "-o", str(tmp_path / "back")]) == 0
    info = json.loads((tmp_path / "back" / "info.json").read_text())
    assert info["format"] == "png"
    for light in LIGHTS:
        assert np.abs(relight_render(tmp_path / "back", light) - relight_render(source, light)).max() <= 1e-6


@pytest.mark.realdata
@pytest.mark.parametrize("folder", ["ptm", "lptm", "hsh", "rbf27", "ycc1044", "bilinear18"])
def test_real_relight_outputs_import_exactly_and_round_trip(tmp_path, folder, capsys):
    source = real(RELIGHT_TEST / folder)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    model = model_of(tmp_path / "x.glb")
    for light in LIGHTS:
        assert np.abs(model.relight(light) - relight_render(source, light)).max() <= LEVEL
    assert main(["export", str(tmp_path / "x.glb"), "--to", "relight", "-o", str(tmp_path / "back")]) == 0
    _assert_same_relight(source, tmp_path / "back")
    decoded = read_file(tmp_path / "x.glb")
    assert {m.semantic for m in decoded.views[0].maps} == {"normal", "albedo", "ambient"}
    step = decoded.root["processing"][0]
    assert step["operation"] == "import" and step["parameters"]["materials"] == json.loads((source / "info.json").read_text())["materials"]


@pytest.mark.realdata
@pytest.mark.parametrize("folder", ["ptm", "hsh", "bln", "ybln"])
def test_openlime_layouts_reassemble_at_full_resolution(tmp_path, folder, capsys):
    source = real(OPENLIME / folder)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    model = model_of(tmp_path / "x.glb")
    for light in LIGHTS[:3]:
        assert np.abs(model.relight(light) - relight_render(source, light)).max() <= LEVEL


@pytest.mark.realdata
@pytest.mark.parametrize("subsampling,factors", [(2, (2, 2)), (1, (2, 1))])
def test_flat_4_2_0_and_4_2_2_relight_planes_are_carried_unchanged_by_scml_quant_14(tmp_path, subsampling, factors,
                                                                                    capsys):
    """A flat Relight folder with subsampled JFIF planes (Relight's default JPEG): the import keeps their bytes
    (it had re-encoded them as PNG, several times the bytes), relights as Relight does, stays clean under both
    validators, and the export gives the author's planes back byte for byte."""
    source = tmp_path / "subsampled"
    shutil.copytree(real(OPENLIME / "ptm"), source)
    planes = sorted(source.glob("plane_*.jpg"))
    for plane in planes:
        Image.open(plane).convert("RGB").save(plane, quality=90, subsampling=subsampling)
        assert [layer[1:3] for layer in Image.open(plane).layer] == [factors, (1, 1), (1, 1)]
    assert main(["import", str(source), "-o", str(tmp_path / "x.gltf")]) == 0
    stored = [path for path in tmp_path.iterdir() if path.suffix in (".jpg", ".jpeg", ".png")]
    assert {plane.read_bytes() for plane in planes} <= {path.read_bytes() for path in stored}  # and the maps as PNG
    model = model_of(tmp_path / "x.gltf")
    for light in LIGHTS[:3]:
        assert np.abs(model.relight(light) - relight_render(source, light)).max() <= LEVEL
    assert_clean(tmp_path / "x.gltf")
    assert main(["export", str(tmp_path / "x.gltf"), "--to", "relight", "-o", str(tmp_path / "back")]) == 0
    for plane in planes:
        assert (tmp_path / "back" / plane.name).read_bytes() == plane.read_bytes(), plane.name


@pytest.mark.realdata
def test_every_real_import_passes_both_validators(tmp_path, capsys):
    sources = [real(RELIGHT_TEST / f) for f in ("ptm", "lptm", "hsh", "rbf27", "ycc1044", "bilinear18", "dem")] + \
              [real(OPENLIME / f) for f in ("ptm", "hsh", "bln", "ybln")] + [real(WEBRTI)]
    outputs = []
    for index, source in enumerate(sources):
        outputs.append(tmp_path / f"{index}.glb")
        assert main(["import", str(source), "-o", str(outputs[-1])]) == 0
    assert_clean(*outputs)


# ---------------------------------------------------------------- RTI

def write_rti(path: Path, rti_type: int, terms: int, width=7, height=5, texels=None, scale=None, bias=None) -> np.ndarray:
    texels = RNG.integers(0, 256, (height, width, 3, terms), dtype=np.uint8) if texels is None else texels
    scale = (RNG.uniform(0.5, 2.0, terms) if scale is None else np.asarray(scale)).astype("<f4")
    bias = (RNG.uniform(-1.0, 0.2, terms) if bias is None else np.asarray(bias)).astype("<f4")
    header = f"#HSH1.2\n{rti_type}\n{width} {height} 3\n{terms} 2 1\n".encode()
    path.write_bytes(header + scale.tobytes() + bias.tobytes() + texels.tobytes())
    return texels


@pytest.mark.parametrize("rti_type,terms", [(3, 4), (3, 9), (3, 16), (1, 6)])
def test_rti_files_import_to_their_formula_and_round_trip_byte_for_byte(tmp_path, rti_type, terms, capsys):
    source = tmp_path / "x.rti"
    write_rti(source, rti_type, terms)
    assert main(["import", str(source), "-o", str(tmp_path / "x.gltf")]) == 0
    model = model_of(tmp_path / "x.gltf")
    for light in LIGHTS:
        assert np.abs(model.relight(light) - rti_render(source, light)).max() <= 1e-5
    assert main(["export", str(tmp_path / "x.gltf"), "--to", "rti", "-o", str(tmp_path / "back.rti")]) == 0
    assert (tmp_path / "back.rti").read_bytes() == source.read_bytes()
    assert_clean(tmp_path / "x.gltf")


def test_rti_rows_run_top_to_bottom(tmp_path, capsys):
    """A file whose first stored row is bright must show a bright top row."""
    texels = np.zeros((6, 4, 3, 4), np.uint8)
    texels[0, :, :, 0] = 255
    write_rti(tmp_path / "top.rti", 3, 4, width=4, height=6, texels=texels, scale=[1.0] * 4, bias=[0.0] * 4)
    assert main(["import", str(tmp_path / "top.rti"), "-o", str(tmp_path / "top.glb"), "--no-maps"]) == 0
    image = model_of(tmp_path / "top.glb").relight(np.array([0.0, 0.0, 1.0])).mean(axis=(1, 2))
    assert image[0] > image[-1]


def test_exporting_a_refitted_hsh_model_to_rti_requantises_within_a_level(tmp_path, capsys):
    from scml.cli import main as cli
    sample = tmp_path / "acq"
    assert cli(["demo", "--size", "24", "--keep", str(sample)]) == 0
    hsh = next(sample.glob("*hsh2*.glb"))
    assert cli(["export", str(hsh), "--to", "rti", "-o", str(tmp_path / "fit.rti")]) == 0
    model = model_of(hsh)
    for light in LIGHTS:
        assert np.abs(model.relight(light) - rti_render(tmp_path / "fit.rti", light)).max() <= 3 * LEVEL


# ---------------------------------------------------------------- WebRTIViewer

def write_webrti(folder: Path, kind: str, size=8) -> None:
    """A two-level tree: one root tile (half resolution) and four quadrant tiles of size/2 with a 1-pixel border."""
    folder.mkdir()
    n = {"LRGB_PTM": 6, "RGB_PTM": 6, "HSH_RTI": 9}[kind]
    layers = {"LRGB_PTM": 3, "RGB_PTM": 6}.get(kind, n)
    scale = RNG.uniform(0.5, 2.0, n) if kind == "HSH_RTI" else np.full(n, 2.0)
    bias = RNG.uniform(-0.5, 0.2, n) if kind == "HSH_RTI" else RNG.integers(60, 180, n)
    half = size // 2
    planes = [RNG.integers(0, 256, (size + 2, size + 2, 3), dtype=np.uint8) for _ in range(layers)]
    boxes = {1: (0, 0, 1, 1), 2: (0, 0, 0.5, 0.5), 3: (0.5, 0, 1, 0.5), 4: (0, 0.5, 0.5, 1), 5: (0.5, 0.5, 1, 1)}
    for node, (x0, y0, x1, y1) in boxes.items():
        for k, plane in enumerate(planes):
            if node == 1:
                pixels = np.asarray(Image.fromarray(plane).resize((half + 2, half + 2)))
            else:
                top, left = round((1 - y1) * size), round(x0 * size)
                pixels = plane[top:top + half + 2, left:left + half + 2]
            Image.fromarray(np.ascontiguousarray(pixels)).save(folder / f"{node}_{k + 1}.jpg", quality=95, subsampling=0)
    lines = [f"5 0", f"{half}", f"{size} {size} 255", "0 0 0", f"1 -1 1 2 3 4 {half} 1 0 0 0 1 1 1"]
    lines += [f"{node} 0 -1 -1 -1 -1 {half} 1 {x0} {y0} 0 {x1} {y1} 1" for node, (x0, y0, x1, y1) in boxes.items() if node > 1]
    (folder / "info.xml").write_text(
        f'<!DOCTYPE Doc>\n<MultiRes>\n<Content type="{kind}">\n<Size width="{size}" height="{size}" coefficients="{n}"/>\n'
        f'<Scale>{" ".join(map(str, scale))} </Scale>\n<Bias>{" ".join(map(str, bias))} </Bias>\n</Content>\n'
        f'<Tree>{chr(10).join(lines)}\n</Tree>\n</MultiRes>\n')


@pytest.mark.parametrize("kind", ["LRGB_PTM", "RGB_PTM", "HSH_RTI"])
def test_generated_webrti_trees_import_to_their_formula(tmp_path, kind, capsys):
    write_webrti(tmp_path / "web", kind)
    assert main(["import", str(tmp_path / "web" / "info.xml"), "-o", str(tmp_path / "x.glb")]) == 0
    model = model_of(tmp_path / "x.glb")
    for light in LIGHTS:
        assert np.abs(model.relight(light) - webrti_render(tmp_path / "web", light)).max() <= LEVEL


@pytest.mark.realdata
def test_the_real_webrti_tablet_imports_upright_and_lit_from_the_light_side(tmp_path, capsys):
    source = real(WEBRTI)
    assert main(["import", str(source), "-o", str(tmp_path / "x.glb")]) == 0
    model = model_of(tmp_path / "x.glb")
    for light in LIGHTS:
        assert np.abs(model.relight(light) - webrti_render(source, light)).max() <= LEVEL
    left = model.relight(np.array([-0.8, 0.0, 0.6])).mean(-1)
    right = model.relight(np.array([0.8, 0.0, 0.6])).mean(-1)
    # The tablet's left bevel faces left: brighter under a light from the left, and the right one likewise.
    assert left[:, 20:60].mean() > right[:, 20:60].mean() and right[:, -60:-20].mean() > left[:, -60:-20].mean()


# ---------------------------------------------------------------- bad input

def _relight_broken(tmp_path: Path, damage) -> Path:
    source = tmp_path / "web"
    write_relight(source, "hsh4", "tarzoom")
    damage(source)
    return source


@pytest.mark.parametrize("damage,message", [
    (lambda f: (f / "plane_2.tzb").unlink(), "missing tarzoom blob"),
    (lambda f: (f / "plane_1.tzb").write_bytes((f / "plane_1.tzb").read_bytes()[:100]), "truncated"),
    (lambda f: (f / "info.json").write_text("{"), "not valid JSON"),
    (lambda f: (f / "info.json").write_text(json.dumps({**json.loads((f / "info.json").read_text()), "width": 10 ** 9})),
     "'width' must be an integer"),
    (lambda f: (f / "info.json").write_text(json.dumps({**json.loads((f / "info.json").read_text()), "type": "neural"})),
     "unknown Relight type"),
    (lambda f: (f / "info.json").write_text(json.dumps({**json.loads((f / "info.json").read_text()), "type": "sh"})),
     "no EXT_scml model yet"),
    (lambda f: (f / "plane_0.tzi").write_text(json.dumps({**json.loads((f / "plane_0.tzi").read_text()), "offsets": [0, 5]})),
     "increasing byte offsets"),
])
def test_bad_relight_folders_give_one_line_and_no_output(tmp_path, damage, message, capsys):
    source = _relight_broken(tmp_path, damage)
    assert main(["import", str(source), "-o", str(tmp_path / "out.glb")]) == 1
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not (tmp_path / "out.glb").exists()


@pytest.mark.parametrize("content,message", [
    (b"", "truncated or malformed"),
    (b"#HSH1.2\n2\n4 4 3\n9 2 1\n", "not supported"),
    (b"#HSH1.2\n3\n100000 100000 3\n9 2 1\n", "absurd RTI dimensions"),
    (b"#HSH1.2\n3\n4 4 3\n9 2 1\n" + b"\0" * 50, "truncated"),
    (b"#HSH1.2\n3\n4 4 3\n7 2 1\n", "4, 9 or 16 terms"),
    (b"#HSH1.2\n3\n4 4 1\n9 2 1\n", "only 3 are supported"),
    (b"#HSH1.2\n3\n4 4 3\n9 2 2\n", "element size"),
    (b"GIF89a\n", "expected 1 integers"),
    (b"PTM_1.2\nPTM_FORMAT_RGB\n", "this is a PTM file"),
])
def test_bad_rti_files_give_one_line_and_no_output(tmp_path, content, message, capsys):
    path = tmp_path / "bad.rti"
    path.write_bytes(content)
    assert main(["import", str(path), "-o", str(tmp_path / "out.glb")]) == 1
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not (tmp_path / "out.glb").exists()


@pytest.mark.parametrize("damage,message", [
    (lambda f: (f / "3_2.jpg").unlink(), "missing tile"),
    (lambda f: (f / "info.xml").write_text("<MultiRes>"), "not valid XML"),
    (lambda f: (f / "info.xml").write_text((f / "info.xml").read_text().replace("LRGB_PTM", "IMAGE")), "plain image"),
    (lambda f: (f / "info.xml").write_text((f / "info.xml").read_text().replace('width="8"', 'width="99999999"')), "absurd size"),
    (lambda f: (f / "info.xml").write_text('<!DOCTYPE d [<!ENTITY a "aaaa">]><MultiRes/>'), "entity declarations"),
])
def test_bad_webrti_folders_give_one_line_and_no_output(tmp_path, damage, message, capsys):
    write_webrti(tmp_path / "web", "LRGB_PTM")
    damage(tmp_path / "web")
    assert main(["import", str(tmp_path / "web"), "-o", str(tmp_path / "out.glb")]) == 1
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not (tmp_path / "out.glb").exists()


def test_unknown_sources_and_unexportable_models_are_refused(tmp_path, capsys):
    (tmp_path / "x.txt").write_text("hello")
    assert main(["import", str(tmp_path / "x.txt"), "-o", str(tmp_path / "out.glb")]) == 1
    assert "unknown legacy format" in capsys.readouterr().err
    write_webrti(tmp_path / "web", "LRGB_PTM")
    assert main(["import", str(tmp_path / "web"), "-o", str(tmp_path / "x.glb"), "--no-maps"]) == 0
    assert main(["export", str(tmp_path / "x.glb"), "--to", "rti", "-o", str(tmp_path / "x.rti")]) == 1
    assert "lrgb PTM has no .rti form" in capsys.readouterr().err and not (tmp_path / "x.rti").exists()
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    assert main(["export", str(tmp_path / "x.glb"), "--to", "relight", "-o", str(tmp_path / "full")]) == 1
    assert "not an empty folder" in capsys.readouterr().err and (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_import_errors_raise_scml_error_not_tracebacks(tmp_path):
    with pytest.raises(ScmlError):
        from scml.legacy.importer import import_file
        import_file(tmp_path / "missing.rti", tmp_path / "x.glb")


def _dem(folder: Path, low=90.0, high=100.0, cell=0.5, size=(12, 8)) -> np.ndarray:
    folder.mkdir()
    values = RNG.integers(0, 65536, (size[1], size[0]))
    values.flat[0], values.flat[1] = 0, 65535
    pixels = np.stack([values >> 8, values & 255, np.zeros_like(values)], -1).astype(np.uint8)
    Image.fromarray(pixels).save(folder / "elevation.png")
    (folder / "info.json").write_text(json.dumps({"width": size[0], "height": size[1], "format": "png", "type": "dem",
                                                  "cellsize": cell, "min": low, "max": high}))
    return (low + (high - low) * values / 65535.0) / cell


def test_a_relight_dem_becomes_a_depth_map_in_pixels(tmp_path, capsys):
    expected = _dem(tmp_path / "dem")
    assert main(["import", str(tmp_path / "dem"), "-o", str(tmp_path / "dem.glb")]) == 0
    (depth,) = [m for m in read_file(tmp_path / "dem.glb").views[0].maps if m.semantic == "depth"]
    step = (expected.max() - expected.min()) / 65535
    assert np.abs(depth.values[..., 0] - expected).max() <= step
    assert_clean(tmp_path / "dem.glb")


@pytest.mark.realdata
def test_the_real_relight_dem_imports(tmp_path, capsys):
    source = real(RELIGHT_TEST / "dem")
    assert main(["import", str(source), "-o", str(tmp_path / "dem.glb")]) == 0
    (depth,) = [m for m in read_file(tmp_path / "dem.glb").views[0].maps if m.semantic == "depth"]
    assert depth.values.shape[:2] == (1000, 1000)
    assert 90 / 0.5 - 1e-6 <= depth.values.min() and depth.values.max() <= 100 / 0.5 + 1e-6


# ---------------------------------------------------------------- fuzzing: only one-line errors, never a crash

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


def _mutated(data: bytes, cuts, flips) -> bytes:
    data = bytearray(data[:max(0, len(data) - cuts)] if cuts else data)
    for position, value in flips:
        if data:
            data[position % len(data)] = value
    return bytes(data)


def _mutated_copy(source: Path, target: Path, names: tuple, cuts, flips) -> Path:
    """A fresh copy of folder ``source`` at ``target`` with the files ``names`` mutated."""
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(source, target)
    for name in names:
        (target / name).write_bytes(_mutated((source / name).read_bytes(), cuts, flips))
    return target


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
# Flips land anywhere, or in the first 80 bytes where headers and indexes live.
MUTATIONS = (st.integers(0, 400), st.lists(st.tuples(st.integers(0, 80) | st.integers(0, 10 ** 6), st.integers(0, 255)),
                                             max_size=6))


@FUZZ
@given(*MUTATIONS)
def test_fuzzed_rti_files_never_crash_the_reader(tmp_path, cuts, flips):
    source = tmp_path / "x.rti"
    if not source.exists():
        write_rti(source, 3, 9)
    path = tmp_path / "fuzz.rti"
    path.write_bytes(_mutated(source.read_bytes(), cuts, flips))
    from scml.legacy.rti import read_rti
    try:
        read_rti(path).model()
    except ScmlError:
        pass


@FUZZ
@given(*MUTATIONS)
def test_fuzzed_relight_indexes_never_crash_the_reader(tmp_path, cuts, flips):
    source = tmp_path / "web"
    if not source.exists():
        write_relight(source, "ycc", "tarzoom")
    target = _mutated_copy(source, tmp_path / "fuzz", ("info.json", "plane_0.tzi", "plane_1.tzb"), cuts, flips)
    from scml.legacy.importer import _relight
    try:
        _relight(target)
    except ScmlError:
        pass


@FUZZ
@given(*MUTATIONS)
def test_fuzzed_webrti_folders_never_crash_the_reader(tmp_path, cuts, flips):
    source = tmp_path / "web"
    if not source.exists():
        write_webrti(source, "HSH_RTI")
    target = _mutated_copy(source, tmp_path / "fuzz", ("info.xml",), cuts, flips)
    from scml.legacy.webrti import read_webrti
    try:
        read_webrti(target).imported()
    except ScmlError:
        pass


def test_generated_imports_of_every_kind_pass_both_validators(tmp_path, capsys):
    outputs = []
    for variant, layout in [(v, "image") for v in RELIGHT_VARIANTS] + [("hsh9", "deepzoom"), ("ybln", "itarzoom")]:
        source = tmp_path / f"{variant}-{layout}"
        write_relight(source, variant, layout)
        outputs.append(tmp_path / f"{variant}-{layout}.glb")
        assert main(["import", str(source), "-o", str(outputs[-1])]) == 0
    for kind in ("LRGB_PTM", "RGB_PTM", "HSH_RTI"):
        write_webrti(tmp_path / kind, kind)
        outputs.append(tmp_path / f"{kind}.gltf")
        assert main(["import", str(tmp_path / kind), "-o", str(outputs[-1])]) == 0
    assert_clean(*outputs)


@pytest.mark.realdata
@pytest.mark.slow
def test_the_large_relight_bilinear_head_imports_to_its_formula(tmp_path, capsys):
    source = real(DATA / "relight" / "head" / "demo")
    assert main(["import", str(source), "-o", str(tmp_path / "head.glb")]) == 0
    model = model_of(tmp_path / "head.glb")
    for light in LIGHTS[1:3]:
        assert np.abs(model.relight(light) - relight_render(source, light)).max() <= LEVEL
    assert_clean(tmp_path / "head.glb")
