"""Study: the low-frequency tilt of photometric-stereo normals on real captures, its cause, and a remedy.

For each RealRTI item (and the lion), fits least-squares and robust PS
and reports the mean normal's tilt from +Z over the whole image and in its
left, centre and right thirds (most items are flat panels, canvases and
reliefs, whose mean normal should be near +Z).

Cause test: for a distant light and a flat surface, an image's brightness
has no large-scale gradient beyond the albedo's, which is the same for every
light.  The per-light gradient of log brightness (after removing the
per-pixel mean over lights, i.e. the albedo) is fitted by a plane; its slope
is compared with the light's own direction.  Near lights brighten the side
of the object facing them, so the slope grows with lx, ly.

Remedy measured: the encoder's ``--light-falloff plane`` (the same plane
divided out of each image, estimated from the stack, see
:mod:`scml.fit.ps_falloff`) before fitting.  It is an option, not the
default: on a curved object (the psm sets' balls) the plane also holds shape.
Also measured: whether it would help an RTI fit, as the HSH order-2 fit
PSNR against the photos with and without the correction.

Writes ``bench/results/ps_tilt.json`` and ``ps_tilt.png``.  Usage:
``python bench/ps_tilt.py [--data ../shared/data]``.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def tilt_degrees(normals: np.ndarray, mask: np.ndarray | None = None) -> dict:
    """Tilt from +Z (degrees) of the mean normal over the image (inside ``mask``) and its thirds, with the mean's
    x and y angles."""
    width = normals.shape[1]
    inside = np.ones(normals.shape[:2], bool) if mask is None else mask
    thirds = {"whole": slice(0, width), "left": slice(0, width // 3), "centre": slice(width // 3, 2 * width // 3),
              "right": slice(2 * width // 3, width)}
    out = {}
    for name, columns in thirds.items():
        part = normals[:, columns][inside[:, columns]].reshape(-1, 3)
        if len(part) == 0:  # the mask leaves this third empty
            out[name] = None
            continue
        mean = part.mean(axis=0)
        mean /= np.linalg.norm(mean)
        out[name] = {"tilt": round(float(np.degrees(np.arccos(np.clip(mean[2], -1, 1)))), 2),
                     "towardX": round(float(np.degrees(np.arctan2(mean[0], mean[2]))), 2),
                     "towardY": round(float(np.degrees(np.arctan2(mean[1], mean[2]))), 2)}
    return out


def falloff_planes(stack: np.ndarray) -> np.ndarray:
    """Per light, the plane a + b·u + c·v (u, v in [-1, 1] across the image) fitted to log brightness minus each
    pixel's mean log brightness over the lights; returns N×3 (a, b, c)."""
    n, height, width = stack.shape
    logs = np.log(np.maximum(stack, 1e-3))
    relative = logs - logs.mean(axis=0, keepdims=True)
    v, u = np.meshgrid(np.linspace(1, -1, height), np.linspace(-1, 1, width), indexing="ij")
    design = np.stack([np.ones(u.size), u.ravel(), v.ravel()], axis=1)
    lit = stack.reshape(n, -1) > 0.02
    planes = np.zeros((n, 3))
    for light in range(n):
        rows = lit[light]
        if rows.sum() > 100:
            planes[light] = np.linalg.lstsq(design[rows], relative[light].ravel()[rows], rcond=None)[0]
    return planes


def study(acquisition, name: str) -> dict:
    from scml.acquisition import ArrayAcquisition, to_float
    from scml.bases import linear_to_srgb
    from scml.errors import ScmlWarning
    from scml.fit import fit_hsh, fit_lambertian
    from scml.metrics import psnr

    warnings.simplefilter("ignore", ScmlWarning)
    linear = np.stack([to_float(p, linear=acquisition.signal == "srgb") for p in acquisition.iter_pixels()])
    directions = acquisition.directions
    stack = ArrayAcquisition(directions, linear, "linear")
    stack.mask = acquisition.mask
    fits = {(method, falloff): fit_lambertian(stack, method, light_falloff=falloff)
            for method in ("ls", "robust") for falloff in ("none", "plane")}
    before = {method: tilt_degrees(fits[method, "none"].normal, acquisition.mask) for method in ("ls", "robust")}
    after = {method: tilt_degrees(fits[method, "plane"].normal, acquisition.mask) for method in ("ls", "robust")}
    slopes = fits["robust", "plane"].falloff.slopes
    n, height, width = linear.shape[:3]
    row, column = fits["robust", "plane"].falloff.gains(0, height, height, width)
    corrected = np.clip(linear * (row.T[:, :, None] * column.T[:, None, :])[..., None], 0, 1).astype(np.float32)
    truth = linear_to_srgb(linear)
    hsh = {}
    for label, values in (("none", linear), ("plane", corrected)):
        model = fit_hsh(ArrayAcquisition(directions, values, "linear"), 2)
        scored = [i for i in range(0, n, 4) if directions[i, 2] > 0]  # every fourth light above the horizon
        hsh[label] = round(float(np.mean([psnr(np.clip(linear_to_srgb(model.relight(directions[i])), 0, 1), truth[i])
                                          for i in scored])), 2)
    return {"item": name, "size": [width, height], "lights": n, "before": before, "after": after,
            "hshFitPsnr": hsh,
            "falloff": {"correlationX": round(float(np.corrcoef(directions[:, 0], slopes[:, 0])[0, 1]), 3),
                        "correlationY": round(float(np.corrcoef(directions[:, 1], slopes[:, 1])[0, 1]), 3),
                        "meanAbsSlope": round(float(np.abs(slopes).mean()), 3)}}


def captures(data: Path) -> list:
    """(name, acquisition) of every real capture present: RealRTI items, the lion, the psm sets."""
    from scml.acquisition import open_lp, open_ps_set

    found = []
    for folder in sorted((data / "realrti").glob("item*"), key=lambda p: int(p.name[4:])) + [data / "lion" / "data"]:
        if (folder / "dirs.lp").is_file():
            found.append((folder.name if folder.name != "data" else "lion", lambda f=folder: open_lp(f)))
    psm = data / "psm" / "psmImages"
    for listing in sorted(psm.glob("*.txt")):
        if listing.stem != "lights" and (psm / listing.stem).is_dir():
            found.append((f"psm-{listing.stem}", lambda l=listing: open_ps_set(l, psm / "lights.txt")))
    return found


def synthrti_errors(data: Path) -> dict:
    """Mean normal error (degrees) of robust PS on each SynthRTI Dome/ stack present, without and with the plane
    falloff correction (distant lights: the correction can only take shape away)."""
    from PIL import Image

    from scml.acquisition import open_lp
    from scml.fit import fit_lambertian
    from scml.metrics import angular_error

    errors = {}
    for scene in ("Single/Object1", "Single/Object2", "Single/Object3", "Multi/Object1"):
        folder = data / "synthrti" / scene / "material1" / "Dome"
        if not (folder / "normals.png").is_file():
            continue
        truth = np.asarray(Image.open(folder / "normals.png"))[..., :3].astype(np.float64) / 255 * 2 - 1
        mask = np.linalg.norm(truth, axis=-1) > 0.5
        truth /= np.linalg.norm(truth, axis=-1, keepdims=True) + 1e-12
        dome = open_lp(folder / "dirs.lp")
        errors[scene] = {falloff: round(angular_error(fit_lambertian(dome, "robust", light_falloff=falloff).normals(),
                                                      truth, mask), 3) for falloff in ("none", "plane")}
    return errors


def chart(results: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["item"] for r in results]
    x = np.arange(len(names))
    figure, axis = plt.subplots(figsize=(9, 4))
    for offset, (when, label) in enumerate((("before", "robust PS"), ("after", "robust PS, --light-falloff plane"))):
        axis.bar(x + (offset - 0.5) * 0.38, [r[when]["robust"]["whole"]["tilt"] for r in results], 0.38, label=label)
    axis.set_xticks(x, names, rotation=30)
    axis.set_ylabel("tilt of the mean normal from +Z (°)")
    axis.set_title("Low-frequency tilt of PS normals on real captures")
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args(argv)
    found = captures(args.data)
    if not found:
        print(f"ps_tilt: no real captures under {args.data} (see ../shared/data/MANIFEST.md)", file=sys.stderr)
        return 1
    results = []
    for name, opener in found:
        result = study(opener(), name)
        results.append(result)
        b, a = result["before"]["robust"], result["after"]["robust"]
        def thirds(part):
            return " ".join(f"{part[t]['tilt']:5.1f}" if part[t] else "    -" for t in ("whole", "left", "right"))
        print(f"{result['item']:<7} robust tilt whole/left/right {thirds(b)} -> {thirds(a)}"
              f"   falloff corr x {result['falloff']['correlationX']:+.2f} y {result['falloff']['correlationY']:+.2f}"
              f"   hsh2 PSNR {result['hshFitPsnr']['none']:.2f} -> {result['hshFitPsnr']['plane']:.2f} dB",
              flush=True)
    RESULTS.mkdir(exist_ok=True)
    synthrti = synthrti_errors(args.data)
    (RESULTS / "ps_tilt.json").write_text(json.dumps({"benchmark": "ps_tilt", "items": results, "synthrti": synthrti},
                                                     indent=2) + "\n")
    chart(results, RESULTS / "ps_tilt.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
