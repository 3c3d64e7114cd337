"""``scml demo``: the main job on a built-in sample.

Synthesises a small acquisition (a glossy coin-like relief under a
SynthRTI-like 49-light dome), encodes every model into its own EXT_scml
file, validates each file, relights it from the file at 20 held-out
lights, and prints held-out PSNR, encode time and file size per model.
"""
from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from .bases import linear_to_srgb
from .errors import ScmlWarning
from .gltf import read_file
from .metrics import psnr
from .pipeline import encode_acquisition
from .scenes import coin, synthrti_dome, synthrti_test, write_acquisition

DEMO_MODELS = ("ptm", "ptm-lrgb", "hsh1", "hsh2", "hsh3", "rbf", "rbf-ycc", "ps")


def _validate(path: Path) -> str:
    """Our validator's verdict, plus the Khronos glTF-Validator's when Node and node_modules are present."""
    verdicts = []
    try:
        from scml_validator import validate_file
        report = validate_file(path)
        verdicts.append(f"{report['issues']['numErrors']}E/{report['issues']['numWarnings']}W")
    except ImportError:
        verdicts.append("no scml-validate")
    script = Path(__file__).resolve().parents[2] / "tools" / "khronos_validate.js"
    node = shutil.which("node")
    if node and script.exists() and (script.parents[1] / "node_modules" / "gltf-validator").is_dir():
        import json
        result = subprocess.run([node, str(script), str(path)], capture_output=True, text=True, timeout=120)
        if result.returncode == 0:
            issues = json.loads(result.stdout)[0]["issues"]
            verdicts.append(f"Khronos {issues['numErrors']}E/{issues['numWarnings']}W")
    return " ".join(verdicts)


def run_demo(size: int = 128, seed: int = 1, keep: Path | None = None) -> int:
    """Run the demo and print the table; returns the exit code."""
    scene = coin(size=size, seed=seed, specular=0.25, shadows=True)
    test_lights = synthrti_test()
    truth = linear_to_srgb(scene.render(test_lights))
    folder = Path(tempfile.mkdtemp(prefix="scml-demo-")) if keep is None else Path(keep)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        acquisition = write_acquisition(scene, synthrti_dome(), folder / "photos", fmt="jpg")
        start = time.perf_counter()
        for _ in acquisition.iter_pixels():
            pass
        decode_seconds = time.perf_counter() - start
        print(f"Synthetic coin {size}x{size}: 49 JPEG photos under a SynthRTI-like dome in {folder / 'photos'}; "
              f"decoding them alone takes {decode_seconds * 1000:.0f} ms.")
        print("Each model is encoded to its own .glb, validated, decoded and relit at 20 held-out lights.\n")
        print(f"{'model':<10}{'held-out PSNR dB':>18}{'encode s':>10}{'size KiB':>10}{'bytes/px':>10}  validation")
        for name in DEMO_MODELS:
            output = folder / f"demo_{name}.glb"
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ScmlWarning)
                encode_acquisition(acquisition, output, [name], maps=("normal", "albedo", "ambient", "depth"))
            seconds = time.perf_counter() - start
            model = next(iter(read_file(output).views[0].models.values()))
            relit = [model.relight(light) for light in test_lights]
            if model.signal == "linear":
                relit = [linear_to_srgb(r) for r in relit]
            score = float(np.mean([psnr(r, t) for r, t in zip(relit, truth)]))
            file_size = output.stat().st_size
            print(f"{name:<10}{score:>18.2f}{seconds:>10.2f}{file_size / 1024:>10.1f}{file_size / size ** 2:>10.2f}  "
                  f"{_validate(output)}")
        print("\nFiles carry every map (normal, albedo or ambient, depth) and the fallback material;"
              " open any .glb in a glTF viewer to see it.")
    finally:
        if keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    return 0
