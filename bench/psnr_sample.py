"""Measure: the sampled fit PSNR (every k-th row, :func:`scml.fit_quality.psnr_row_step`) against the full one.

For each acquisition given, fits PTM, HSH order 2 and least-squares
photometric stereo in one shared pass that spools the fit-PSNR lights whole,
then scores each model twice on the same spool: over every row (the full
definition) and over the sampled rows the encoder scores.  Prints the two
scores, their difference in dB and the CPU seconds of each scoring, and
writes the records to ``--output`` (JSON).

Usage: ``python bench/psnr_sample.py STACK.lp [STACK.lp ...] [--sample-values N] [--output FILE]``.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import scml.fit_quality as fit_quality
from scml.acquisition import open_lp
from scml.fit import fit_lambertian
from scml.fit._streaming import ImageSpool, run_pass
from scml.fit.linear import hsh_plan, ptm_plan


def scores(models: list, acquisition, spool, every_row: bool) -> tuple[list[float], float]:
    """(fit PSNR of each model, CPU seconds), over every row when ``every_row`` else the encoder's sample."""
    kept = fit_quality.PSNR_SAMPLE_VALUES
    if every_row:
        fit_quality.PSNR_SAMPLE_VALUES = 1 << 62
    try:
        start = time.process_time()
        result = fit_quality.fit_psnrs(models, acquisition, spool)
        return result, time.process_time() - start
    finally:
        fit_quality.PSNR_SAMPLE_VALUES = kept


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stacks", nargs="+", type=Path)
    parser.add_argument("--output", type=Path, default=Path("bench/results/psnr_sample.json"))
    parser.add_argument("--sample-values", type=int, help="texel values scored per light (default: the encoder's)")
    args = parser.parse_args()
    if args.sample_values:
        fit_quality.PSNR_SAMPLE_VALUES = args.sample_values
    records = []
    print(f"{'stack':<28} {'size':>11} {'k':>3} {'model':<6} {'full dB':>9} {'sampled dB':>10} {'diff dB':>8}"
          f" {'full CPU s':>10} {'sampled CPU s':>13}")
    for path in args.stacks:
        acquisition = open_lp(path)
        plans = {"ptm": ptm_plan(acquisition, "rgb"), "hsh2": hsh_plan(acquisition, 2)}
        spool = ImageSpool(range(len(acquisition)))
        try:
            run_pass(acquisition, [f for p in plans.values() for f in p.folds], spool=spool)
            models = {name: plan.finish() for name, plan in plans.items()}
            models["ps-ls"] = fit_lambertian(spool.acquisition(acquisition), "ls")
            full, full_cpu = scores(list(models.values()), acquisition, spool, True)
            sampled, sampled_cpu = scores(list(models.values()), acquisition, spool, False)
            step = fit_quality.psnr_row_step(spool.shape)
            height, width = spool.shape[:2]
        finally:
            spool.close()
        label = f"{path.parent.name}/{path.name}"
        for name, a, b in zip(models, full, sampled):
            print(f"{label:<28} {width:>5}×{height:<5} {step:>3} {name:<6} {a:>9.4f} {b:>10.4f} {b - a:>+8.4f}"
                  f" {full_cpu:>10.2f} {sampled_cpu:>13.2f}", flush=True)
            records.append({"stack": label, "width": width, "height": height, "row_step": step, "model": name,
                            "full_db": round(a, 5), "sampled_db": round(b, 5), "difference_db": round(b - a, 5),
                            "full_cpu_s": round(full_cpu, 3), "sampled_cpu_s": round(sampled_cpu, 3)})
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
