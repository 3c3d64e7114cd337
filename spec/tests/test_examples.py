"""The committed examples: fresh, accepted by the Khronos glTF-Validator, loadable by pygltflib."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pygltflib
import pytest


ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
GLTF_FILES = sorted(EXAMPLES.glob("*/*.gltf"))
# Views of any size have textures of any size: glTF allows them, the Khronos validator only informs.
ALLOWED_INFOS = {"UNSUPPORTED_EXTENSION", "IMAGE_NPOT_DIMENSIONS"}


def khronos_reports(paths):
    """Run the Khronos glTF-Validator (npm gltf-validator) with Node on ``paths``."""
    node = shutil.which("node")
    assert node, "Node.js is required: the Khronos glTF-Validator runs with it (see README)"
    script = ROOT / "tools" / "khronos_validate.js"
    assert (ROOT / "node_modules" / "gltf-validator").is_dir(), "run `make test` to install node_modules"
    result = subprocess.run([node, str(script), *map(str, paths)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_committed_examples_are_what_the_generator_writes(tmp_path):
    # A fresh process, as `make examples` runs it: the script fixes OpenBLAS's kernels before numpy loads them.
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "make_examples.py"), "--output", str(tmp_path)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    generated = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    committed = sorted(p.relative_to(EXAMPLES) for p in EXAMPLES.rglob("*") if p.is_file())
    assert generated == committed
    for relative in generated:
        assert (tmp_path / relative).read_bytes() == (EXAMPLES / relative).read_bytes(), f"{relative} is stale"


def test_every_example_passes_the_khronos_validator_without_errors_or_warnings():
    reports = khronos_reports(GLTF_FILES)
    assert len(reports) == len(GLTF_FILES)
    for path, report in zip(GLTF_FILES, reports):
        issues = report["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (path.name, issues["messages"])
        for message in issues["messages"]:
            unused_texture = message["code"] == "UNUSED_OBJECT" and message["pointer"].startswith("/textures/")
            assert message["code"] in ALLOWED_INFOS or unused_texture, (path.name, message)
            if message["code"] == "UNSUPPORTED_EXTENSION":
                assert "EXT_scml" in message["message"] or "KHR_xmp_json_ld" in message["message"]


def test_the_khronos_check_can_fail(tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(EXAMPLES / "lambertian", broken)
    gltf_path = broken / "lambertian.gltf"
    gltf = json.loads(gltf_path.read_text())
    gltf["meshes"][0]["primitives"][0]["attributes"].pop("TANGENT")
    gltf_path.write_text(json.dumps(gltf))
    issues = khronos_reports([gltf_path])[0]["issues"]
    assert issues["numErrors"] + issues["numWarnings"] > 0


@pytest.mark.parametrize("path", GLTF_FILES, ids=lambda p: p.stem)
def test_example_loads_in_pygltflib(path):
    document = pygltflib.GLTF2().load(str(path))
    assert "EXT_scml" in document.extensionsUsed
    assert document.extensions["EXT_scml"]["version"] == "0.1"
    assert len(document.meshes) == sum(len(v.get("tiles", [v])) for v in document.extensions["EXT_scml"]["views"])
