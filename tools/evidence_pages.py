"""Write the docs' evidence pages from the committed benchmark results (docs/evidence/results.json).

``docs/choosing-a-method.md`` and ``docs/performance.md`` are generated, never
edited by hand: run ``scml bench -o docs/evidence`` and then
``python tools/evidence_pages.py`` (``make evidence`` does both).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EVIDENCE = ROOT / "docs" / "evidence"
PAGES = {"choosing": ROOT / "docs" / "choosing-a-method.md", "performance": ROOT / "docs" / "performance.md"}


def _pareto(rows, cost):
    front = []
    for r in rows:
        if not any(o[cost] <= r[cost] and o["psnr"] >= r["psnr"] and (o[cost], o["psnr"]) != (r[cost], r["psnr"]) for o in rows):
            front.append(r["method"])
    return front


def choosing(results: dict) -> str:
    rows = results["methods"]
    scenes = sorted({r["scene"] for r in rows})
    lines = ["# Choosing a method", "",
             f"Generated from `docs/evidence/results.json` ({'quick' if results['quick'] else 'full'} run of `scml bench`, "
             f"{results['date']}, {results['machine']['platform']}); do not edit by hand.", "",
             "Every method on the same axes: held-out PSNR (display values, lights not used for fitting) against encode time "
             "and against file size. Circles on the red line are the Pareto front: no other method is both better and cheaper.", "",
             "![PSNR against encode time](evidence/psnr-vs-time.png)", "",
             "![PSNR against file size](evidence/psnr-vs-size.png)", "",
             "![Normal error per method](evidence/normal-error.png)", ""]
    for scene in scenes:
        subset = [r for r in rows if r["scene"] == scene]
        lines += [f"## {scene}", "", "| method | held-out PSNR dB | SSIM | normal error ° | fit s | bytes/px (8-bit PNG) |",
                  "|---|---|---|---|---|---|"]
        for r in sorted(subset, key=lambda r: -r["psnr"]):
            normal = f"{r['normal_error_degrees']:.2f}" if "normal_error_degrees" in r else "-"
            lines.append(f"| {r['method']} | {r['psnr']:.2f} | {r['ssim']:.3f} | {normal} | {r['fit_seconds']:.2f} | "
                         f"{r.get('bytes_per_pixel_png8', float('nan')):.1f} |")
        lines += ["", f"Pareto front by size: {', '.join(_pareto([r for r in subset if 'bytes_per_pixel_png8' in r], 'bytes_per_pixel_png8'))}; "
                  f"by encode time: {', '.join(_pareto(subset, 'encode_seconds'))}.", ""]
    lines += ["## Where methods fail", "",
              "One synthetic relief, one perturbation at a time; every run's output was finite, and the rows below list the "
              "refusals and warnings the fitters raised.", "", "![Failure modes: held-out PSNR](evidence/failure-modes.png)", "",
              "![Failure modes: normal error](evidence/failure-modes-normals.png)", "",
              "| study | value | method | held-out PSNR dB | normal error ° | note |", "|---|---|---|---|---|---|"]
    for r in results["failure_modes"]:
        if "refused" in r:
            lines.append(f"| {r['study']} | {r['value']} | {r['method']} | - | - | refused: {r['refused']} |")
        else:
            note = f"{r['warnings']} warning(s)" if r["warnings"] else ""
            lines.append(f"| {r['study']} | {r['value']} | {r['method']} | {r['psnr']:.2f} | {r['normal_error_degrees']:.2f} | {note} |")
    lines += ["", "## The parsimony rule behind `--models auto`", "",
              "`auto` scores photometric stereo, HSH orders 1-3, PTM and PCA-RBF by 5-fold leave-lights-out cross-validation "
              "on a sample of 20 000 pixels and keeps the least complex candidate whose held-out PSNR is within 0.5 dB of the "
              "best (complexity: PS 3, HSH1 4, PTM 6, HSH2 9, HSH3 16, RBF). A matte scene gets photometric stereo, "
              "a glossy one never PTM (tests in `reference/tests/test_auto.py`).", ""]
    return "\n".join(lines)


def performance(results: dict) -> str:
    rows = results["methods"]
    lines = ["# Performance", "", f"Generated from `docs/evidence/results.json` ({results['date']}); do not edit by hand.", "",
             "Ratios to the physical floors measured in the same run: fitting against the time to merely decode the input "
             "images, relighting against one pass over the model's coefficient bytes.", "",
             "| scene | method | decode s | fit s | fit / decode | fit peak MiB | write s (8-bit PNG) | relight ms/MP | floor ms/MP | relight / floor |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['method']} | {r['decode_seconds']:.3f} | {r['fit_seconds']:.3f} | "
                     f"{r['fit_seconds'] / max(r['decode_seconds'], 1e-9):.2f} | {r.get('fit_peak_bytes', 0) / 2**20:.1f} | "
                     f"{r.get('write_seconds_png8', float('nan')):.3f} | "
                     f"{1000 * r['relight_seconds_per_mp']:.1f} | {1000 * r['relight_floor_seconds_per_mp']:.1f} | "
                     f"{r['relight_seconds_per_mp'] / max(r['relight_floor_seconds_per_mp'], 1e-12):.1f} |")
    lines += ["", "## Plane options: size against accuracy", "",
              "The same fitted model written with 8-bit PNG, 16-bit PNG and JPEG (quality 90) planes, decoded again from "
              "the file and scored on the held-out lights; the encode peak covers fitting and writing the 8-bit file.", "",
              "| scene | method | fitted PSNR dB | 8-bit PNG dB | B/px | 16-bit PNG dB | B/px | JPEG 90 dB | B/px | encode peak MiB |",
              "|---|---|---|---|---|---|---|---|---|---|"]

    def cell(r, label):
        value, size = r.get(f"psnr_from_{label}_file"), r.get(f"bytes_per_pixel_{label}")
        return ("-", "-") if value is None else (f"{value:.2f}", f"{size:.1f}")
    for r in rows:
        cells = [c for label in ("png8", "png16", "jpeg90") for c in cell(r, label)]
        lines.append(f"| {r['scene']} | {r['method']} | {r['psnr']:.2f} | " + " | ".join(cells) +
                     f" | {r.get('encode_peak_bytes', 0) / 2**20:.1f} |")
    lines += ["", "Large-stack figures (8 megapixels × 60 lights, `bench/fit_speed.py`), legacy import speed "
              "(`bench/import_speed.py`) and validator speed against the Khronos glTF-Validator (`bench/validate_speed.py`) "
              "are produced by those scripts.", ""]
    return "\n".join(lines)


def render(results: dict) -> dict:
    return {PAGES["choosing"]: choosing(results), PAGES["performance"]: performance(results)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    results = json.loads((EVIDENCE / "results.json").read_text())
    stale = []
    for path, text in render(results).items():
        if not path.exists() or path.read_text() != text:
            stale.append(path.name)
            if not args.check:
                path.write_text(text)
    if args.check and stale:
        print("stale: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
