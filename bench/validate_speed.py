"""Benchmark: scml-validate (default and --deep) against the Khronos glTF-Validator on a large file.

Writes a 4096×4096 first-order HSH file (four RGB coefficient planes of
noise, incompressible) plus a normal map, about 250 MB of PNG textures,
with the reference encoder, then times, in the same run: our validator in default mode (image
headers only), in deep mode, and the Khronos glTF-Validator under Node.
Writes ``bench/results/validate_speed.json``.
"""
from __future__ import annotations

import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def make_file(folder: Path, size: int) -> Path:
    from scml.gltf import MapData, ViewContent, write_file
    from scml.models import HSHModel

    rng = np.random.default_rng(0)
    coefficients = rng.random((size, size, 3, 4), dtype=np.float32)
    normals = rng.normal(size=(size, size, 3)).astype(np.float32)
    normals[..., 2] = np.abs(normals[..., 2])
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    path = folder / "big.gltf"
    write_file(path, [ViewContent(size, size, models={"hsh1": HSHModel(coefficients, 1, "srgb")},
                                  maps=[MapData("normal", "photometricStereo", normals)])])
    return path


def timed(command: list[str]) -> tuple[float, int]:
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    return time.perf_counter() - start, result.returncode


def main() -> int:
    size = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
    with tempfile.TemporaryDirectory(prefix="scml-validate-bench-") as folder:
        path = make_file(Path(folder), size)
        texture_bytes = sum(p.stat().st_size for p in Path(folder).glob("*.png"))
        ours, _ = timed([sys.executable, "-m", "scml_validator.cli", str(path)])
        deep, _ = timed([sys.executable, "-m", "scml_validator.cli", "--deep", str(path)])
        khronos = None
        if shutil.which("node") and (ROOT / "node_modules" / "gltf-validator").is_dir():
            khronos, _ = timed(["node", str(ROOT / "tools" / "khronos_validate.js"), str(path)])
    megapixels = size * size / 1e6  # deep mode decodes the one normal map
    report = {"benchmark": "validate_speed", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "machine": {"platform": platform.platform(), "python": platform.python_version()},
              "file": {"side": size, "texture_bytes": texture_bytes, "planes": 4, "maps": ["normal"]},
              "seconds": {"scml_validate": ours, "scml_validate_deep": deep, "khronos": khronos},
              "ratio_default_to_khronos": ours / khronos if khronos else None,
              "deep_seconds_per_megapixel": (deep - ours) / megapixels}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "validate_speed.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
