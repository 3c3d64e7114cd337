"""``scml bench``: speed against accuracy for every method, and where each method fails.

For each method and setting it measures, in one run: the time to decode
the inputs (the floor), to fit, to write the file (8-bit PNG, 16-bit PNG,
JPEG), the relight time per megapixel against one pass over the
coefficient bytes, bytes per pixel, held-out PSNR and SSIM (display values)
and the normal angular error where ground truth exists.  The failure-mode
study perturbs one synthetic scene (specular strength, cast shadows, few
lights, one quadrant, high elevations only, noise, saturation, light
miscalibration) and records every method's held-out PSNR and normal error.
Results go to ``results.json`` with the machine, versions and date; charts
to PNG and SVG.
"""
from __future__ import annotations

import json
import math
import platform
import tempfile
import time
import tracemalloc
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

from . import __version__
from .acquisition import Acquisition, ArrayAcquisition, open_lp
from .bases import linear_to_srgb, median_nearest_chord
from .errors import FitError, ScmlWarning
from .fit import fit_hsh, fit_lambertian, fit_ptm, fit_rbf
from .gltf import ViewContent, read_file, write_file
from .gltf.encode import MapData
from .metrics import angular_error, psnr
from .scenes import high_elevation, quadrant, relief, ring_layout, synthrti_dome, synthrti_test

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def methods(quick: bool) -> dict:
    """Method name -> fitter. RBF at several k and σ (factors of the median nearest-neighbour chord, the basis as
    measured at the lights), and ``rbf27`` as ``scml encode --models rbf`` fits it (basis and σ chosen per scene)."""
    table = {
        "ptm": lambda a: fit_ptm(a), "ptm-lrgb": lambda a: fit_ptm(a, "lrgb"),
        "hsh1": lambda a: fit_hsh(a, 1), "hsh2": lambda a: fit_hsh(a, 2), "hsh3": lambda a: fit_hsh(a, 3),
        "ps-ls": lambda a: fit_lambertian(a, "ls"), "ps-robust": lambda a: fit_lambertian(a, "robust"),
    }
    for k in ((18,) if quick else (9, 18, 27)):
        for factor in ((0.6,) if quick else (0.5, 0.75)):
            table[f"rbf{k}-s{factor}"] = (lambda a, k=k, f=factor:
                                         fit_rbf(a, k, sigma=f * median_nearest_chord(a.directions), linear=True,
                                                 smooth=False))
    table["rbf27"] = lambda a: fit_rbf(a, 27, linear=None)
    return table


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM of two H×W×C images in [0, 1] (Gaussian window σ = 1.5, K1 = 0.01, K2 = 0.03, as scikit-image)."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    values = []
    for channel in range(a.shape[-1]):
        x, y = a[..., channel].astype(np.float64), b[..., channel].astype(np.float64)
        mx, my = gaussian_filter(x, 1.5), gaussian_filter(y, 1.5)
        sxx = gaussian_filter(x * x, 1.5) - mx * mx
        syy = gaussian_filter(y * y, 1.5) - my * my
        sxy = gaussian_filter(x * y, 1.5) - mx * my
        values.append(np.mean(((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))))
    return float(np.mean(values))


def _display(model, light):
    values = model.relight(light)
    return linear_to_srgb(values) if model.signal == "linear" else values


def _maps_for(model) -> list:
    if hasattr(model, "albedo"):
        return [MapData("albedo", "photometricStereo", model.albedo), MapData("normal", "photometricStereo", model.normal)]
    return []


def measure(name: str, fit, acquisition: Acquisition, test_lights, truth, normals=None, mask=None,
            folder: Path | None = None) -> dict:
    """Every number for one method on one scene."""
    start = time.perf_counter()
    for _ in acquisition.iter_pixels():
        pass
    decode = time.perf_counter() - start
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScmlWarning)
        tracemalloc.start()
        start = time.perf_counter()
        model = fit(acquisition)
        fit_seconds = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    h, w = acquisition.shape[:2]
    row = {"method": name, "decode_seconds": decode, "fit_seconds": fit_seconds, "fit_peak_bytes": int(peak)}
    scores = [psnr(_display(model, l), t) for l, t in zip(test_lights, truth)]
    row["psnr"] = float(np.mean(scores))
    row["ssim"] = float(np.mean([ssim(np.clip(_display(model, l), 0, 1), t) for l, t in zip(test_lights[:4], truth[:4])]))
    start = time.perf_counter()
    repeats = 5
    for l in test_lights[:repeats]:
        model.relight(l)
    row["relight_seconds_per_mp"] = (time.perf_counter() - start) / repeats / (h * w / 1e6)
    coefficients = getattr(model, "coefficients", None)
    data = coefficients if coefficients is not None else model.normal
    start = time.perf_counter()
    for _ in range(repeats):
        float(np.add.reduce(data, axis=None))
    row["relight_floor_seconds_per_mp"] = (time.perf_counter() - start) / repeats / (h * w / 1e6)
    if normals is not None:
        row["normal_error_degrees"] = angular_error(model.normals(), normals, mask)
    if folder is not None:
        for label, options in (("png8", {"bits": 8}), ("png16", {"bits": 16}), ("jpeg90", {"jpeg_quality": 90})):
            if hasattr(model, "albedo") and label != "png8":
                continue
            path = folder / f"{name}-{label}.glb"
            if label == "png8":
                tracemalloc.start()
            start = time.perf_counter()
            write_file(path, [ViewContent(w, h, models={name: model}, maps=_maps_for(model), acquisition=0)],
                       acquisitions=[{"lights": [{"direction": [float(v) for v in d]} for d in acquisition.directions]}],
                       **options)
            row[f"write_seconds_{label}"] = time.perf_counter() - start
            if label == "png8":
                _, write_peak = tracemalloc.get_traced_memory()
                tracemalloc.stop()
                # Fit and write run one after the other and the model lives through both.
                row["encode_peak_bytes"] = int(max(peak, write_peak + model_bytes(model)))
            row[f"bytes_per_pixel_{label}"] = path.stat().st_size / (h * w)
            decoded = next(iter(read_file(path).views[0].models.values()))
            row[f"psnr_from_{label}_file"] = float(np.mean([psnr(_display(decoded, l), t) for l, t in zip(test_lights, truth)]))
    row["encode_seconds"] = decode + fit_seconds + row.get("write_seconds_png8", 0.0)
    return row


def model_bytes(model) -> int:
    """Bytes of the arrays a model holds (coefficients, or normals and albedo)."""
    return int(sum(getattr(model, key).nbytes for key in ("coefficients", "normal", "albedo", "basis")
                   if isinstance(getattr(model, key, None), np.ndarray)))


def synthetic_scene(size: int, seed: int = 3):
    return relief(size=size, seed=seed, specular=0.2, shininess=30, shadows=True)


def _array_acquisition(scene, directions, noise=0.0, saturate=1.0, seed=0):
    rng = np.random.default_rng(seed)
    stack = scene.render(directions) * saturate
    if noise:
        stack = stack + rng.normal(scale=noise, size=stack.shape)
    return ArrayAcquisition(directions, np.clip(linear_to_srgb(np.clip(stack, 0, 1)), 0, 1).astype(np.float32), signal="srgb")


def scenes(quick: bool, size: int, real_data: bool = True, folder: Path | None = None) -> list:
    """(name, acquisition, test lights, truth images, normals, mask) for the synthetic scene and SynthRTI.

    The synthetic capture is written as JPEG photographs (into ``folder``) so that its decode floor is real.
    """
    from .scenes import write_acquisition
    out = []
    scene = synthetic_scene(size)
    test = synthrti_test()
    photos = Path(folder or tempfile.mkdtemp(prefix="scml-bench-")) / "synthetic-photos"
    write_acquisition(scene, synthrti_dome(), photos, fmt="jpg")
    out.append(("synthetic-relief", open_lp(photos / "dirs.lp"), test, linear_to_srgb(scene.render(test)),
                scene.normals, None))
    names = [] if not real_data else ["Single/Object2"] if quick else ["Single/Object1", "Single/Object2", "Single/Object3",
                                                                          "Multi/Object1", "Multi/Object2"]
    for name in names:
        folder = DATA / "synthrti" / name / "material1"
        if not folder.exists():
            continue
        from PIL import Image
        dome, held = open_lp(folder / "Dome" / "dirs.lp"), open_lp(folder / "Test" / "dirs.lp")
        truth = np.stack(list(held.iter_images()))
        normals = np.asarray(Image.open(folder / "Dome" / "normals.png"))[..., :3].astype(np.float64) / 255 * 2 - 1
        mask = np.linalg.norm(normals, axis=-1) > 0.5
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True) + 1e-12
        out.append((f"synthrti-{name.replace('/', '-')}", dome, held.directions, truth, normals, mask))
    item = DATA / "realrti" / "item1"
    if real_data and item.exists():
        capture = open_lp(item / "dirs.lp")
        held_out = np.arange(len(capture)) % 6 == 3  # every sixth light scores, the rest fit
        train = Acquisition(capture.directions[~held_out], [p for p, h in zip(capture.images, held_out) if not h],
                            signal=capture.signal)
        truth = np.stack([image for image, h in zip(capture.iter_images(), held_out) if h])
        out.append(("realrti-item1-leave-1/6-out", train, capture.directions[held_out], truth, None, None))
    return out


def _rotate(directions, degrees, seed):
    """Each direction turned by ``degrees`` about a random axis (a light-calibration error)."""
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=directions.shape)
    axes -= (axes * directions).sum(1, keepdims=True) * directions
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angle = math.radians(degrees)
    turned = directions * math.cos(angle) + axes * math.sin(angle)
    turned[:, 2] = np.abs(turned[:, 2])
    return turned / np.linalg.norm(turned, axis=1, keepdims=True)


def failure_modes(quick: bool, size: int) -> list:
    """Held-out PSNR and normal error of each method as one perturbation grows."""
    base_methods = {k: v for k, v in methods(True).items() if k in ("ptm", "hsh2", "hsh3", "rbf18-s0.6", "ps-ls", "ps-robust")}
    test = synthrti_test()
    studies = {
        "specular strength": [(s, dict(specular=s)) for s in ((0.0, 0.4) if quick else (0.0, 0.1, 0.2, 0.4, 0.8))],
        "light count": [(n, dict(lights=n)) for n in ((12, 49) if quick else (8, 12, 24, 49))],
        "noise sigma": [(n, dict(noise=n)) for n in ((0.0, 0.02) if quick else (0.0, 0.005, 0.01, 0.02, 0.04))],
        "saturation gain": [(g, dict(saturate=g)) for g in ((1.0, 2.0) if quick else (1.0, 1.5, 2.0, 3.0))],
        "calibration error deg": [(d, dict(miscalibrate=d)) for d in ((0, 3) if quick else (0, 1, 2, 3, 5))],
        "layout": [(0, dict(layout="dome")), (1, dict(layout="quadrant")), (2, dict(layout="high-elevation"))],
        "cast shadows": [(0, dict(shadows=False)), (1, dict(shadows=True))],
        "test elevation deg": [(e, dict(test_elevation=e)) for e in ((5, 40) if quick else (5, 10, 20, 40, 60))],
    }
    rows = []
    for study, settings in studies.items():
        for value, setting in settings:
            scene = relief(size=size, seed=4, specular=setting.get("specular", 0.15), shininess=30,
                           shadows=setting.get("shadows", True))
            directions = {"dome": synthrti_dome(), "quadrant": quadrant(), "high-elevation": high_elevation()}[
                setting.get("layout", "dome")]
            if "lights" in setting:
                directions = synthrti_dome() if setting["lights"] == 49 else ring_layout(
                    [(30, setting["lights"] // 2), (60, setting["lights"] - setting["lights"] // 2)])
            captured = _array_acquisition(scene, directions, setting.get("noise", 0.0), setting.get("saturate", 1.0))
            if setting.get("miscalibrate"):
                captured = ArrayAcquisition(_rotate(directions, setting["miscalibrate"], 1), captured.stack, signal="srgb")
            scored = ring_layout([(setting["test_elevation"], 12)], offset_deg=7) if "test_elevation" in setting else test
            truth = linear_to_srgb(scene.render(scored))
            for name, fit in base_methods.items():
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    try:
                        model = fit(captured)
                    except FitError as error:
                        rows.append({"study": study, "value": value, "method": name, "refused": str(error)})
                        continue
                relit = [_display(model, l) for l in scored]
                finite = bool(all(np.all(np.isfinite(r)) for r in relit) and np.all(np.isfinite(model.normals())))
                rows.append({"study": study, "value": value, "method": name, "finite": finite,
                             "warnings": len(caught), "psnr": float(np.mean([psnr(r, t) for r, t in zip(relit, truth)])),
                             "normal_error_degrees": angular_error(model.normals(), scene.normals)})
    return rows


def pareto(points: list) -> list:
    """Indices of the points not dominated in (higher psnr, lower cost)."""
    front = []
    for i, (cost, value) in enumerate(points):
        if not any(c <= cost and v >= value and (c, v) != (cost, value) for c, v in points):
            front.append(i)
    return front


# Categorical failure studies: the value stored in the results is an index into these names.
CATEGORIES = {"layout": ("dome", "quadrant", "high-elevation"), "cast shadows": ("off", "on")}
# Charts are drawn at the width they are shown in the docs' text column (about 830 px), so that
# 10-point labels stay 10 points on the page; the PNG is rendered at twice that for sharp screens.
PAGE_WIDTH_INCHES = 8.6
CHART_FONT = {"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 10, "ytick.labelsize": 10,
              "legend.fontsize": 8, "svg.fonttype": "none"}


def _save(figure, folder: Path, stem: str, legend_below: float = 0.0) -> list:
    """Write ``figure`` as ``stem``.png (for the page) and .svg (full size), close it, return the paths.

    ``legend_below`` is the fraction of the figure's height kept free at the bottom for a figure legend.
    """
    import matplotlib.pyplot as plt
    figure.tight_layout(rect=(0, legend_below, 1, 1))
    paths = [folder / f"{stem}.{suffix}" for suffix in ("png", "svg")]
    figure.savefig(paths[0], dpi=192)
    # A fixed salt: the SVG's clip-path ids are otherwise random, so every redraw of unchanged data was a diff.
    with plt.rc_context({"svg.hashsalt": stem}):
        figure.savefig(paths[1], metadata={"Date": None})
    plt.close(figure)
    return paths


def _grid(count: int, columns: int, row_height: float):
    """A figure of ``count`` small multiples, at most ``columns`` per row, the unused cells hidden."""
    import matplotlib.pyplot as plt
    columns = max(1, min(columns, count))
    rows = -(-count // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(PAGE_WIDTH_INCHES, row_height * rows), squeeze=False)
    cells = [axis for row in axes for axis in row]
    for axis in cells[count:]:
        axis.set_visible(False)
    return figure, cells[:count]


def charts(results: dict, folder: Path) -> list:
    """PSNR against encode time and against bytes per pixel (Pareto front marked), normal error, failure modes, speed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    written = []
    rows = results["methods"]
    scene_names = sorted({r["scene"] for r in rows})
    with plt.rc_context(CHART_FONT):
        for x_key, label, stem in (("encode_seconds", "encode time (s)", "psnr-vs-time"),
                                   ("bytes_per_pixel_png8", "bytes per pixel (8-bit PNG)", "psnr-vs-size")):
            figure, axes = _grid(len(scene_names), 2, 3.4)
            for axis, scene in zip(axes, scene_names):
                subset = [r for r in rows if r["scene"] == scene and x_key in r]
                points = [(r[x_key], r["psnr"]) for r in subset]
                front = set(pareto(points))
                for index, (r, (x, y)) in enumerate(zip(subset, points)):
                    on_front = index in front
                    axis.scatter([x], [y], marker="o" if on_front else "x", color="C3" if on_front else "C0", s=18)
                    if on_front:
                        axis.annotate(r["method"], (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
                ordered = sorted(points[i] for i in front)
                if ordered:
                    axis.plot(*zip(*ordered), color="C3", linewidth=1, label="Pareto front (named)")
                if x_key == "encode_seconds":
                    axis.set_xscale("log")
                    axis.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
                axis.set_xlabel(label)
                axis.set_ylabel("held-out PSNR (dB)")
                axis.set_title(scene)
                axis.grid(alpha=0.3)
            axes[0].legend(loc="lower right")
            written += _save(figure, folder, stem)
        figure, axis = plt.subplots(figsize=(PAGE_WIDTH_INCHES, 3.6))
        names = sorted({r["method"] for r in rows if "normal_error_degrees" in r})
        with_normals = sorted({r["scene"] for r in rows if "normal_error_degrees" in r})
        for offset, scene in enumerate(with_normals):
            values = [next((r["normal_error_degrees"] for r in rows if r["scene"] == scene and r["method"] == n
                            and "normal_error_degrees" in r), np.nan) for n in names]
            axis.bar(np.arange(len(names)) + offset * 0.8 / len(with_normals), values, width=0.8 / len(with_normals), label=scene)
        axis.set_xticks(np.arange(len(names)) + 0.4 - 0.4 / max(len(with_normals), 1), names, rotation=45, ha="right")
        axis.set_ylabel("mean normal error (degrees)")
        axis.legend(ncols=2)
        written += _save(figure, folder, "normal-error")
        studies = sorted({r["study"] for r in results["failure_modes"]})
        for key, label, stem in (("psnr", "held-out PSNR (dB)", "failure-modes"),
                                 ("normal_error_degrees", "normal error (°)", "failure-modes-normals")):
            figure, axes = _grid(len(studies), 3, 2.6)
            for axis, study in zip(axes, studies):
                subset = [r for r in results["failure_modes"] if r["study"] == study and key in r]
                for method in sorted({r["method"] for r in subset}):
                    points = sorted((r["value"], r[key]) for r in subset if r["method"] == method)
                    axis.plot(*zip(*points), marker="o", markersize=3, label=method)
                if study in CATEGORIES:
                    axis.set_xticks(range(len(CATEGORIES[study])), CATEGORIES[study])
                axis.set_xlabel(study)
                axis.set_ylabel(label)
                axis.grid(alpha=0.3)
            handles, labels = axes[0].get_legend_handles_labels()
            figure.legend(handles, labels, loc="lower right", ncols=2, frameon=False)
            written += _save(figure, folder, stem)
        written += _speed_chart(rows, scene_names, folder)
    return written


def _speed_chart(rows: list, scene_names: list, folder: Path) -> list:
    """Fitting time over the decode floor and relighting time over one pass of the coefficient bytes, per method."""
    import matplotlib.pyplot as plt
    methods_seen = sorted({r["method"] for r in rows})
    figure, axes = _grid(2, 2, 4.4)
    for axis, (numerator, denominator, title) in zip(axes, (
            ("fit_seconds", "decode_seconds", "fit time / decode floor"),
            ("relight_seconds_per_mp", "relight_floor_seconds_per_mp", "relight time / coefficient-pass floor"))):
        for offset, scene in enumerate(scene_names):
            values = []
            for method in methods_seen:
                row = next((r for r in rows if r["scene"] == scene and r["method"] == method), None)
                values.append(row[numerator] / row[denominator] if row and row.get(denominator) else np.nan)
            axis.scatter(values, np.arange(len(methods_seen)), s=12, label=scene, color=f"C{offset}")
        axis.set_yticks(np.arange(len(methods_seen)), methods_seen)
        axis.set_xscale("log")
        axis.xaxis.set_minor_formatter(plt.NullFormatter())
        axis.axvline(1.0, color="black", linewidth=0.8)
        axis.set_xlabel(f"{title} (×)")
        axis.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncols=3, frameon=False)
    return _save(figure, folder, "speed-vs-floor", legend_below=0.17)


def run(out: Path, quick: bool = True, size: int = 96, failure_size: int = 64, real_data: bool = True) -> dict:
    """Run the benchmark; write ``out``/results.json and the charts; return the results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="scml-bench-") as folder:
        for scene_name, acquisition, test, truth, normals, mask in scenes(quick, size, real_data, Path(folder)):
            for name, fit in methods(quick).items():
                row = measure(name, fit, acquisition, test, truth, normals, mask, Path(folder))
                row["scene"] = scene_name
                rows.append(row)
    results = {"benchmark": "scml bench", "quick": quick, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "machine": {"platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
                           "scml": __version__}, "methods": rows, "failure_modes": failure_modes(quick, failure_size)}
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    results["charts"] = [str(p) for p in charts(results, out)]
    return results


def summary(results: dict) -> str:
    """A one-screen table: per scene and method, PSNR, SSIM, normal error, fit time, bytes per pixel."""
    lines = [f"{'scene':<30}{'method':<14}{'PSNR dB':>8}{'SSIM':>7}{'normal°':>8}{'fit s':>7}{'B/px':>7}"]
    for r in results["methods"]:
        normal = f"{r['normal_error_degrees']:.2f}" if "normal_error_degrees" in r else "-"
        lines.append(f"{r['scene']:<30}{r['method']:<14}{r['psnr']:>8.2f}{r['ssim']:>7.3f}{normal:>8}"
                     f"{r['fit_seconds']:>7.2f}{r.get('bytes_per_pixel_png8', float('nan')):>7.1f}")
    return "\n".join(lines)
