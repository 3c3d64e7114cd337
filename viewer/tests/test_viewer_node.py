"""The JavaScript decoder core from pytest: its Node unit tests, the conformance suite with
``viewer/bin/scml-js`` as the decoder (every decoder case, required and optional), and the glTF
Transform round trip checked by the Python tools (``scml-validate`` and the reference relighting).

Under ``CI=true`` a missing Node.js fails these tests; elsewhere they skip with a message.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
VIEWER = ROOT / "viewer"
SCML_JS = VIEWER / "bin" / "scml-js"
COPY = VIEWER / "src" / "gltf-transform" / "copy.js"
CONFORMANCE = ROOT / "conformance"
BIN = Path(sys.executable).parent

# Files covering every model type, colour model, tiles, six views, bands and annotations.
ROUND_TRIP_FILES = ["ptm_lrgb", "ptm_rgb", "hsh2_16bit", "hsh3_8bit", "rbf_rgb", "rbf_ycc", "bilinear", "lambertian",
                    "tiles", "six_views", "multispectral", "annotations", "metadata"]
LIGHTS = [(0.3, 0.2, 0.932738), (-0.6, 0.1, 0.793725), (0.05, -0.7, 0.712)]


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        message = "Node.js is required for the JavaScript decoder tests (see README)"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    if not (VIEWER / "node_modules" / "fast-png").is_dir():
        pytest.fail("viewer/node_modules is missing: run `make setup`")
    return node


@pytest.mark.slow
def test_node_unit_tests_pass():
    node = _node()
    result = subprocess.run([node, "--test", "test/unit/"], cwd=VIEWER, capture_output=True, text=True, timeout=600)
    tail = "\n".join(result.stdout.splitlines()[-12:])
    assert result.returncode == 0, f"node --test failed:\n{result.stdout[-4000:]}\n{result.stderr[-2000:]}"
    passed = [int(line.split()[-1]) for line in result.stdout.splitlines() if line.startswith("# pass ")]
    failed = [int(line.split()[-1]) for line in result.stdout.splitlines() if line.startswith("# fail ")]
    assert passed and passed[0] >= 30 and failed == [0], tail


@pytest.mark.slow
def test_scml_js_passes_every_conformance_decoder_case(tmp_path):
    _node()
    junit = tmp_path / "results.xml"
    result = subprocess.run(
        [str(BIN / "scml-conformance"), "--optional", "--junit", str(junit),
         "--decoder", f"{SCML_JS} relight {{file}} --light={{light}} --level={{level}} --region={{region}} -o {{out}}"],
        capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    manifest = json.loads((CONFORMANCE / "manifest.json").read_text())
    decoder_cases = {case["id"] for case in manifest["cases"] if case["kind"] == "decoder"}
    optional = {case["id"] for case in manifest["cases"] if case["kind"] == "decoder" and not case["required"]}
    cases = ET.parse(junit).getroot().iter("testcase")
    outcome = {case.get("name"): not any(child.tag in ("failure", "error", "skipped") for child in case) for case in cases}
    ran = {name for name in outcome if name in decoder_cases}
    assert ran == decoder_cases, f"not run: {sorted(decoder_cases - ran)}"
    assert all(outcome[name] for name in decoder_cases), [name for name in decoder_cases if not outcome[name]]
    assert optional <= ran


def _copy(node: str, source: Path, target: Path) -> None:
    result = subprocess.run([node, str(COPY), str(source), str(target)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def _relight_all(path: Path) -> dict:
    from scml.gltf import read_file

    decoded = read_file(path)
    return {(v, model_id, light): np.clip(model.relight(light), 0, 1)
            for v, view in enumerate(decoded.views) for model_id, model in view.models.items() for light in LIGHTS}


@pytest.mark.slow
def test_gltf_transform_round_trip_keeps_ext_scml_for_the_python_tools(tmp_path):
    node = _node()
    sources = [CONFORMANCE / "files" / "valid" / f"{name}.gltf" for name in ROUND_TRIP_FILES]
    written = []
    for source in sources:
        for suffix in (".glb", ".gltf"):
            folder = tmp_path / f"{source.stem}{suffix.replace('.', '_')}"
            folder.mkdir()
            target = folder / f"{source.stem}{suffix}"
            _copy(node, source, target)
            written.append((source, target))

    report = subprocess.run([str(BIN / "scml-validate"), "--format", "json", *(str(t) for _, t in written)],
                            capture_output=True, text=True, timeout=600)
    reports = json.loads(report.stdout)
    reports = reports if isinstance(reports, list) else [reports]
    errors = {r["uri"]: [m["code"] for m in r["issues"]["messages"] if m["severity"] == 0] for r in reports}
    assert all(not codes for codes in errors.values()), errors
    assert len(reports) == len(written)

    for source, target in written:
        before, after = _relight_all(source), _relight_all(target)
        assert before.keys() == after.keys(), f"{target.name}: models {sorted(before)} vs {sorted(after)}"
        assert before, f"{source.name} has no model the reference relights"
        for key, values in before.items():
            np.testing.assert_array_equal(after[key], values, err_msg=f"{target.name} {key}")

    # The same through the reference command line, once per container.
    for source, target in written[:2]:
        outputs = []
        for path in (source, target):
            out = tmp_path / f"{path.name}.png"
            result = subprocess.run([str(BIN / "scml"), "relight", str(path), "--light=0.3,0.2,0.93", "--raw", "--bits", "16",
                                     "-o", str(out)], capture_output=True, text=True, timeout=120)
            assert result.returncode == 0, result.stderr
            outputs.append(out.read_bytes())
        assert outputs[0] == outputs[1], f"scml relight differs after the round trip of {source.name}"


def test_scml_js_matches_the_reference_on_every_example(tmp_path):
    """Two independent decoders, one from the Python reference and one from the spec text in JS."""
    node = _node()
    import png  # pypng reads 16-bit RGB exactly (Pillow reduces it to 8 bits)
    from scml.gltf import read_file

    for name in ROUND_TRIP_FILES:
        path = CONFORMANCE / "files" / "valid" / f"{name}.gltf"
        decoded = read_file(path)
        for model_id, model in decoded.views[0].models.items():
            light = LIGHTS[1]
            out = tmp_path / f"{name}-{model_id}.png"
            result = subprocess.run([node, str(SCML_JS), "relight", str(path), f"--light={','.join(map(str, light))}",
                                     "--model", model_id, "-o", str(out)], capture_output=True, text=True, timeout=120)
            assert result.returncode == 0, result.stderr
            width, height, rows, info = png.Reader(filename=str(out)).read_flat()
            assert info["bitdepth"] == 16
            produced = np.asarray(rows, np.float64) / 65535
            expected = np.clip(model.relight(light), 0, 1)
            produced = produced.reshape(expected.shape)
            assert np.abs(produced - expected).max() <= 1 / 1024 + 1 / 65535, f"{name} model {model_id}"


PYRAMID_EXAMPLE = ROOT / "spec" / "EXT_scml" / "examples" / "pyramid" / "pyramid.gltf"


@pytest.mark.parametrize("level_and_region", [["--level", "3"], ["--level", "9", "--region", "10,20,200,100"],
                                              ["--level", "10", "--region", "240,230,31,57"], []])
def test_scml_js_matches_the_reference_at_a_pyramid_level_and_region(level_and_region, tmp_path):
    """scml-js and scml relight read the same level and region of the pyramid example from its tiles."""
    node = _node()
    import png

    light = "0.3,0.2,0.93"
    ours, theirs = tmp_path / "js.png", tmp_path / "reference.png"
    result = subprocess.run([node, str(SCML_JS), "relight", str(PYRAMID_EXAMPLE), f"--light={light}", *level_and_region,
                             "-o", str(ours)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    result = subprocess.run([sys.executable, "-m", "scml.cli", "relight", str(PYRAMID_EXAMPLE), "--light", light,
                             "--bits", "16", "--raw", *level_and_region, "-o", str(theirs)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    images = []
    for path in (ours, theirs):
        width, height, rows, info = png.Reader(filename=str(path)).read_flat()
        images.append((width, height, np.asarray(rows, np.float64) / 65535))
    assert images[0][:2] == images[1][:2]
    assert np.abs(images[0][2] - images[1][2]).max() <= 1 / 1024 + 1 / 65535


DATA = ROOT.parent / "shared" / "data"
REAL_SOURCES = ["ptm/tablet1.ptm", "relight/test_c8328264/test/hsh", "relight/test_c8328264/test/rbf27",
                "relight/test_c8328264/test/ycc1044", "relight/test_c8328264/test/bilinear18"]


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.parametrize("source", REAL_SOURCES)
def test_scml_js_matches_the_reference_on_real_imports(source, tmp_path):
    """Real legacy files (JPEG planes, 512 x 512) imported by `scml import`, relit by both decoders."""
    node = _node()
    path = DATA / source
    if not path.exists():
        pytest.skip(f"real data not present: {path} (see ../shared/data/MANIFEST.md)")
    import png
    from scml.gltf import read_file

    glb = tmp_path / "real.glb"
    result = subprocess.run([str(BIN / "scml"), "import", str(path), "-o", str(glb)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    decoded = read_file(glb)
    for model_id, model in decoded.views[0].models.items():
        for light in LIGHTS[:2]:
            out = tmp_path / f"{model_id}.png"
            result = subprocess.run([node, str(SCML_JS), "relight", str(glb), f"--light={','.join(map(str, light))}",
                                     "--model", model_id, "-o", str(out)], capture_output=True, text=True, timeout=300)
            assert result.returncode == 0, result.stderr
            width, height, rows, info = png.Reader(filename=str(out)).read_flat()
            expected = np.clip(model.relight(light), 0, 1)
            produced = (np.asarray(rows, np.float64) / 65535).reshape(expected.shape)
            error = np.abs(produced - expected).max()
            assert error <= 1 / 1024 + 1 / 65535, f"{source} model {model_id} at {light}: max error {error:.2e}"
