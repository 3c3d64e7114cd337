"""The three.js plugin and the viewer page in headless Chromium (and their pure modules in Node), from pytest.

Each module of ``viewer/test/browser/`` launches the browser once (Debian's chromium, SwiftShader WebGL 2) against
pages served from localhost: the GLSL path on every conformance decoder case, the viewer page (annotations, styles,
viewer settings, errors, dropped files) and the real-capture screenshot comparison with ``scml relight``.

Under ``CI=true`` a missing Node.js or browser fails these tests; elsewhere they skip with a message. A module whose
tests all skip (the real capture without ../shared/data) skips here with the module's reason.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VIEWER = ROOT / "viewer"
BROWSER = Path(os.environ.get("SCML_CHROMIUM", "/usr/bin/chromium"))


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        message = "Node.js is required for the viewer tests (see README)"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    return node


def _requirements() -> str:
    node = shutil.which("node")
    missing = None
    if node is None:
        missing = "Node.js is required for the browser tests (see README)"
    elif not BROWSER.exists():
        missing = f"{BROWSER} is not installed (make setup installs Debian's chromium)"
    elif not (VIEWER / "node_modules" / "playwright-core").is_dir():
        missing = "viewer/node_modules is missing: run `make setup`"
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(missing)
        pytest.skip(missing)
    return node


def _run(module: str, minimum_passed: int, needs_browser: bool = True, env: dict | None = None) -> str:
    node = _requirements() if needs_browser else _node()
    result = subprocess.run([node, "--test", module], cwd=VIEWER, capture_output=True, text=True,
                            timeout=900, env={**os.environ, **(env or {})})
    counts = {name: int(value) for name, value in re.findall(r"^# (pass|fail|skipped|cancelled) (\d+)$", result.stdout, re.M)}
    if result.returncode == 0 and counts.get("pass", 0) == 0 and counts.get("skipped", 0) > 0:
        reasons = sorted(set(re.findall(r"# SKIP (.+)$", result.stdout, re.M)))
        pytest.skip("; ".join(reasons) or "every browser test skipped")
    assert result.returncode == 0, f"node --test {module} failed:\n{result.stdout[-6000:]}\n{result.stderr[-2000:]}"
    assert counts.get("fail", 0) == 0 and counts.get("cancelled", 0) == 0, result.stdout[-3000:]
    assert counts.get("pass", 0) >= minimum_passed, f"only {counts.get('pass', 0)} browser tests passed:\n{result.stdout[-3000:]}"
    return result.stdout


def test_plugin_and_page_modules_unit_tests():
    """The browser PNG decoder, URL parameters, the light disc and the view-to-screen mapping, in Node."""
    _run("test/three/", minimum_passed=9, needs_browser=False)


@pytest.mark.slow
def test_glsl_path_passes_every_conformance_decoder_case():
    _run("test/browser/conformance.test.mjs", minimum_passed=19)


@pytest.mark.slow
def test_viewer_page_annotations_styles_settings_and_errors():
    _run("test/browser/viewer.test.mjs", minimum_passed=7)


@pytest.mark.slow
@pytest.mark.realdata
def test_real_capture_relit_in_the_viewer_matches_scml_relight():
    _run("test/browser/realcapture.test.mjs", minimum_passed=2)


@pytest.mark.slow
def test_pyramid_view_streams_only_the_tiles_on_screen_at_the_fitting_level():
    _run("test/browser/pyramid.test.mjs", minimum_passed=2)


@pytest.mark.slow
def test_first_frame_from_previews_then_exact_planes():
    _run("test/browser/firstframe.test.mjs", minimum_passed=3)


@pytest.mark.slow
def test_pyramid_import_opens_from_its_base_level_and_streams_only_fitting_tiles():
    _run("test/browser/pyramidimport.test.mjs", minimum_passed=2)


def _jpeg_fixtures(folder: Path) -> int:
    """4:2:0, 4:2:2 and 4:4:4 JPEGs (noise, sharp colour edges, 4 px wide, a Relight tile when ../shared/data has
    it) and their texels as Pillow (libjpeg-turbo, SCML-QUANT-15) decodes them; returns how many."""
    import io
    import json

    import numpy as np
    from PIL import Image
    rng = np.random.default_rng(19)
    edges = np.zeros((64, 64, 3), np.uint8)
    edges[:, 21:] = (255, 0, 0)
    edges[33:, :, 2] = 255
    edges[::7, ::5, 1] = 255
    sources = {"noise": rng.integers(0, 256, (67, 93, 3), dtype=np.uint8), "edges": edges,
               "narrow": rng.integers(0, 256, (9, 4, 3), dtype=np.uint8)}
    files = {}
    for subsampling, sampling in ((2, "4:2:0"), (1, "4:2:2"), (0, "4:4:4")):
        for name, texels in sources.items():
            buffer = io.BytesIO()
            Image.fromarray(texels).save(buffer, format="JPEG", quality=92, subsampling=subsampling)
            files[f"{name}-{sampling.replace(':', '')}"] = (buffer.getvalue(), sampling)
    relight = ROOT.parent / "shared" / "data" / "openlime" / "dist" / "assets" / "rti" / "hsh" / "plane_0_files" / "2" / "1_1.jpg"
    if relight.is_file():
        files["relight-tile"] = (relight.read_bytes(), "4:2:0")
    items = []
    for name, (data, sampling) in files.items():
        texels = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
        (folder / f"{name}.jpg").write_bytes(data)
        (folder / f"{name}.rgb").write_bytes(texels.tobytes())
        items.append({"name": name, "sampling": sampling, "width": texels.shape[1], "height": texels.shape[0]})
    (folder / "items.json").write_text(json.dumps(items))
    return len(items)


@pytest.mark.slow
def test_subsampled_jpeg_planes_reach_the_viewer_texture_as_the_spec_defines(tmp_path):
    count = _jpeg_fixtures(tmp_path)
    output = _run("test/browser/jpegchroma.test.mjs", minimum_passed=count, env={"SCML_JPEG_FIXTURES": str(tmp_path)})
    print("\n".join(line for line in output.splitlines() if "Chromium max" in line))

