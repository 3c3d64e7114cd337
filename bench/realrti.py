"""Benchmark: held-out relighting accuracy on the real RealRTI captures, against Relight's figures.

For every item of ``../shared/data/realrti`` it holds out every sixth light
(index i with i % 6 == 3), fits each model setting on the other lights, writes
the file as ``scml encode --maps none`` does (8-bit PNG planes), reads the file
back, relights the held-out lights and compares them with the held-out
photographs as 8-bit sRGB: mean PSNR and SSIM per item and setting, the fit
time, the file's bytes per pixel and the coefficients per pixel (the bytes
per pixel of 8-bit planes, the size Relight's planes have too).

Relight's figures are reference constants: the mean held-out PSNR of the
Relight CLI (built from source, ``-I srgb``, relit by Relight itself) on the
same split, as measured by the session that filed issue 21 on this machine.

Writes ``bench/results/realrti.json`` and ``realrti.png``/``.svg`` (PSNR
against coefficient bytes per pixel, one small multiple per item).

Usage: ``python bench/realrti.py [--quick] [--items item1,item3] [--out bench/results]``.
The machine's other load makes the fit times noisy; the PSNR figures are not.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "realrti"
HELD_OUT_PHASE = 3  # light i is held out when i % 6 == 3
# Relight's mean held-out PSNR (dB) per item, from issue 21's table (Relight CLI at -I srgb, relit by Relight).
RELIGHT_PSNR = {
    "item1": {"ptm": 33.31, "hsh": 35.69, "rbf27": 33.85},
    "item2": {"ptm": 29.54, "hsh": 37.14, "rbf27": 32.43},
    "item3": {"ptm": 25.31, "hsh": 25.66, "rbf27": 29.61},
    "item4": {"ptm": 25.79, "hsh": 27.45, "rbf27": 28.44},
    "item5": {"ptm": 31.05, "hsh": 34.22, "rbf27": 28.23},
    "item6": {"ptm": 33.19, "hsh": 40.36, "rbf27": 33.27},
    "item7": {"ptm": 27.42, "hsh": 34.41, "rbf27": 27.93},
    "item8": {"ptm": 27.73, "hsh": 32.11, "rbf27": 28.03},
    "item10": {"ptm": 20.70, "hsh": 22.24, "rbf27": 22.32},
    "item11": {"ptm": 28.55, "hsh": 29.45, "rbf27": 28.59},
}
# Coefficients per pixel of Relight's models (RGB planes: PTM 6 terms, HSH 9 terms, RBF 27 components).
RELIGHT_COEFFICIENTS = {"ptm": 18, "hsh": 27, "rbf27": 27}
# rbf18 and rbf27 store a smoothed basis fitted in the space cross-validation picks, as `scml encode --models rbf`
# does; rbf27-raw stores the components as measured at the lights, fitted on linear values (the earlier fit).
# bln27 is the bilinear model: rbf27's smoothed basis sampled on a 32 × 32 grid, as `scml encode --models bilinear`.
SETTINGS = ("ptm", "hsh1", "hsh2", "hsh3", "rbf18", "rbf27", "rbf27-raw", "bln27", "auto")
QUICK_SETTINGS = ("hsh2", "rbf27", "auto")


def fitter(setting: str):
    """The fit function of a benchmark setting (an acquisition -> a model), as ``scml encode`` runs it."""
    from scml.fit import fit_bilinear, fit_hsh, fit_ptm, fit_rbf
    table = {"ptm": lambda a: fit_ptm(a, "rgb"), "hsh1": lambda a: fit_hsh(a, 1), "hsh2": lambda a: fit_hsh(a, 2),
             "hsh3": lambda a: fit_hsh(a, 3), "rbf18": lambda a: fit_rbf(a, 18, linear=None),
             "rbf27": lambda a: fit_rbf(a, 27, linear=None),
             "rbf27-raw": lambda a: fit_rbf(a, 27, linear=True, smooth=False),
             "bln27": lambda a: fit_bilinear(a, 27, linear=None)}
    return table[setting]


def split(capture):
    """(training acquisition, held-out directions, held-out photographs as a list of H×W×3 float arrays).

    A held-out light below the horizon (item7's lz = −0.0012) is scored at the horizon, where a viewer shows it.
    """
    from scml.acquisition import Acquisition
    from scml.horizon import raise_to_horizon
    held = np.arange(len(capture)) % 6 == HELD_OUT_PHASE
    train = Acquisition(capture.directions[~held], [p for p, h in zip(capture.images, held) if not h],
                        signal=capture.signal)
    photos = [image for image, h in zip(capture.iter_images(), held) if h]
    return train, raise_to_horizon(capture.directions[held]), photos


def to_8bit(values: np.ndarray) -> np.ndarray:
    """Display values in [0, 1] rounded to the 8-bit levels a viewer shows (still as floats in [0, 1])."""
    return np.round(np.clip(values, 0.0, 1.0) * 255.0) / 255.0


def held_out_scores(model, directions, photos) -> tuple[float, float]:
    """(mean PSNR dB, mean SSIM) of ``model`` relit at ``directions`` against ``photos``, as 8-bit sRGB."""
    from scml.bases import linear_to_srgb
    from scml.benchmark import ssim
    from scml.metrics import psnr
    scores, similarities = [], []
    for direction, photo in zip(directions, photos):
        values = model.relight(direction)
        shown = to_8bit(linear_to_srgb(values) if model.signal == "linear" else values)
        truth = to_8bit(photo)
        scores.append(psnr(shown, truth))
        similarities.append(ssim(shown, truth))
    return float(np.mean(scores)), float(np.mean(similarities))


def measure(setting: str, train, directions, photos, folder: Path) -> dict:
    """Fit one setting, write it, read it back and score it on the held-out lights."""
    from scml.errors import ScmlWarning
    from scml.fit.auto import choose_model
    from scml.gltf import ViewContent, read_file, write_file
    row = {"setting": setting}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScmlWarning)
        start = time.perf_counter()
        name = setting
        if setting == "auto":
            choice = choose_model(train)
            # auto's PCA models are the encoder's (k = 27)
            name = {"rbf": "rbf27", "bilinear": "bln27"}.get(choice.model, choice.model)
            row.update({"chosen": name, "leaveOneLightOut": {k: round(v, 3) for k, v in choice.scores.items()}})
        model = fitter(name)(train)
        row["fit_seconds"] = time.perf_counter() - start
    height, width = train.shape[:2]
    path = folder / f"{setting}.glb"
    write_file(path, [ViewContent(width, height, models={setting: model}, acquisition=0)],
               acquisitions=[{"lights": [{"direction": [float(v) for v in d]} for d in train.directions]}], bits=8)
    row["bytes_per_pixel"] = path.stat().st_size / (height * width)
    row["coefficients_per_pixel"] = int(np.prod(model.coefficients.shape[2:]))
    if hasattr(model, "sigma"):
        row["sigma"] = float(model.sigma)
    if hasattr(model, "fit_record"):
        row["fit_record"] = model.fit_record
    decoded = next(iter(read_file(path).views[0].models.values()))
    row["psnr"], row["ssim"] = held_out_scores(decoded, directions, photos)
    return row


def decode_floor(acquisition) -> float:
    """Seconds to merely decode every training photograph once (the floor of any fit)."""
    start = time.perf_counter()
    for _ in acquisition.iter_pixels():
        pass
    return time.perf_counter() - start


def summarise(item: str, rows: list) -> dict:
    """Best-of comparisons for one item: ours against Relight's constants, and auto against the best."""
    scored = {r["setting"]: r for r in rows}
    out = {}
    relight = RELIGHT_PSNR.get(item)
    if relight:
        best = max(relight, key=relight.get)
        limit = RELIGHT_COEFFICIENTS[best]
        fitting = [r for r in rows if r["setting"] != "auto" and r["coefficients_per_pixel"] <= limit]
        out["relight_best"] = {"model": best, "psnr": relight[best], "coefficients_per_pixel": limit}
        if fitting:
            ours = max(fitting, key=lambda r: r["psnr"])
            out["ours_best_no_larger"] = {"setting": ours["setting"], "psnr": ours["psnr"],
                                          "margin_db": ours["psnr"] - relight[best]}
        if "rbf27" in scored:
            out["rbf27_minus_relight_rbf27_db"] = scored["rbf27"]["psnr"] - relight["rbf27"]
    if "auto" in scored:
        auto = scored["auto"]
        candidates = [r for r in rows if r["setting"] != "auto"
                      and r["coefficients_per_pixel"] <= auto["coefficients_per_pixel"]]
        if candidates:
            best = max(candidates, key=lambda r: r["psnr"])
            out["auto_vs_best_no_larger"] = {"best": best["setting"], "gap_db": auto["psnr"] - best["psnr"]}
    return out


def run(items: list[str], settings: tuple, out: Path) -> dict:
    """Measure ``settings`` on ``items`` and write ``realrti.json`` and the chart into ``out``."""
    from scml.acquisition import open_lp
    from scml.errors import ScmlWarning
    out.mkdir(parents=True, exist_ok=True)
    results = {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                           "processor": platform.processor() or platform.machine()},
               "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "split": "Every sixth light held out (i % 6 == 3), fit on the rest",
               "relight_reference": RELIGHT_PSNR, "items": {}}
    for item in items:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ScmlWarning)
            capture = open_lp(DATA / item / "dirs.lp")
        train, directions, photos = split(capture)
        floor = decode_floor(train)
        rows = []
        with tempfile.TemporaryDirectory(prefix="scml-realrti-") as folder:
            for setting in settings:
                row = measure(setting, train, directions, photos, Path(folder))
                row["fit_over_decode_floor"] = row["fit_seconds"] / max(floor, 1e-9)
                rows.append(row)
                chosen = f" (chose {row['chosen']})" if "chosen" in row else ""
                print(f"{item:7s} {setting:10s}{chosen:14s} {row['psnr']:6.2f} dB  SSIM {row['ssim']:.4f}  "
                      f"{row['bytes_per_pixel']:6.2f} B/px  fit {row['fit_seconds']:.2f} s", file=sys.stderr)
        height, width = train.shape[:2]
        results["items"][item] = {"width": width, "height": height, "fit_lights": len(train),
                                  "held_out_lights": len(directions), "decode_floor_seconds": floor,
                                  "rows": rows, "summary": summarise(item, rows)}
    (out / "realrti.json").write_text(json.dumps(results, indent=1) + "\n")
    chart(results, out)
    return results


def chart(results: dict, out: Path) -> list:
    """PSNR against coefficient bytes per pixel, one panel per item (at most three per row), Relight hollow."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scml.benchmark import CHART_FONT, _grid, _save
    items = results["items"]
    with plt.rc_context(CHART_FONT):
        figure, cells = _grid(len(items), 3, 2.6)
        for axis, (item, entry) in zip(cells, items.items()):
            for row in entry["rows"]:
                if row["setting"] == "auto":
                    continue
                axis.plot(row["coefficients_per_pixel"], row["psnr"], "o", color="tab:blue")
                axis.annotate(row["setting"], (row["coefficients_per_pixel"], row["psnr"]), fontsize=7,
                              xytext=(3, 2), textcoords="offset points")
            for name, value in RELIGHT_PSNR.get(item, {}).items():
                axis.plot(RELIGHT_COEFFICIENTS[name], value, "o", mfc="none", color="tab:red")
                axis.annotate(f"Relight {name}", (RELIGHT_COEFFICIENTS[name], value), fontsize=7, color="tab:red",
                              xytext=(3, -8), textcoords="offset points")
            axis.set_title(item)
            axis.set_xlabel("bytes per pixel (8-bit planes)")
            axis.set_ylabel("held-out PSNR (dB)")
        return _save(figure, out, "realrti")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="two items and three settings (a smoke test)")
    parser.add_argument("--items", help="comma-separated item folders (default: every item present)")
    parser.add_argument("--settings", help=f"comma-separated settings from {', '.join(SETTINGS)}")
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder of realrti.json and the chart")
    args = parser.parse_args(argv)
    if not DATA.is_dir():
        print(f"realrti: skipped: the RealRTI data is absent ({DATA})", file=sys.stderr)
        return 0
    present = sorted((p.name for p in DATA.iterdir() if (p / "dirs.lp").exists()), key=lambda n: int(n[4:]))
    items = args.items.split(",") if args.items else present[:2] if args.quick else present
    missing = [i for i in items if i not in present]
    if missing:
        print(f"realrti: error: no item {missing[0]!r} in {DATA}", file=sys.stderr)
        return 2
    settings = tuple(args.settings.split(",")) if args.settings else QUICK_SETTINGS if args.quick else SETTINGS
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        print(f"realrti: error: unknown setting {unknown[0]!r}; choose from {', '.join(SETTINGS)}", file=sys.stderr)
        return 2
    run(items, settings, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
