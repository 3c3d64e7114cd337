"""``scml demo``: synthesise a small acquisition, fit every model, print accuracy and speed."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from .acquisition import open_lp
from .bases import linear_to_srgb
from .fit import fit_hsh, fit_lambertian, fit_ptm
from .metrics import angular_error, psnr
from .scenes import sphere, synthrti_dome, synthrti_test, write_acquisition


def _display(model, direction):
    values = model.relight(direction)
    return linear_to_srgb(values) if model.signal == "linear" else values


def run_demo(size: int = 128, seed: int = 1) -> int:
    """Run the demo and print a table; returns the process exit code (0)."""
    scene = sphere(size=size, seed=seed, specular=0.15)
    test_lights = synthrti_test()
    truth = linear_to_srgb(scene.render(test_lights))
    mask = scene.normals[..., 2] < 0.999
    with tempfile.TemporaryDirectory(prefix="scml-demo-") as folder:
        write_acquisition(scene, synthrti_dome(), Path(folder))
        acquisition = open_lp(Path(folder) / "dirs.lp")
        start = time.perf_counter()
        for _ in acquisition.iter_images():
            pass
        decode_seconds = time.perf_counter() - start
        candidates = [("PTM RGB", lambda: fit_ptm(acquisition, "rgb")),
                      ("PTM LRGB", lambda: fit_ptm(acquisition, "lrgb")),
                      ("HSH order 1", lambda: fit_hsh(acquisition, 1)),
                      ("HSH order 2", lambda: fit_hsh(acquisition, 2)),
                      ("HSH order 3", lambda: fit_hsh(acquisition, 3)),
                      ("PS least squares", lambda: fit_lambertian(acquisition, "ls")),
                      ("PS robust", lambda: fit_lambertian(acquisition, "robust"))]
        print(f"Synthetic sphere {size}x{size}, 49-light dome, scored on 20 held-out lights (sRGB values).")
        print(f"Decoding the 49 inputs alone: {decode_seconds * 1000:.0f} ms")
        print(f"{'model':<18}{'held-out PSNR dB':>18}{'normal error deg':>18}{'fit ms':>10}{'x decode':>10}")
        for name, fit in candidates:
            start = time.perf_counter()
            model = fit()
            seconds = time.perf_counter() - start
            scores = [psnr(_display(model, light), truth[i]) for i, light in enumerate(test_lights)]
            error = angular_error(model.normals(), scene.normals, mask)
            print(f"{name:<18}{np.mean(scores):>18.2f}{error:>18.2f}{seconds * 1000:>10.0f}{seconds / decode_seconds:>10.2f}")
    print("Encoding to EXT_scml files and validating them come with the encoder and validator (issues 4 and 5).")
    return 0
