"""Profile of robust photometric stereo: time per phase, and how many iterations the pixels take.

Phases, each timed on its own in this process: the pass (decoding every
image into the disk-backed stack), reading the stack back band by band, and
the kernel (:func:`scml.fit._robust_kernel.robust_band`) on those bands; the
kernel's CPU seconds are given too.  Then, on ``--sample`` pixels spread
over the image, the per-pixel stage counts of the estimator as the kernel
reports them (its ``stats`` output): L1 reweighting steps, and the
consistent-sample steps of each window.

Usage: ``python bench/ps_profile.py LIGHT_FILE [--sample 200000]``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np


def cpu_seconds() -> float:
    return time.process_time()


def histogram(values: np.ndarray) -> dict:
    """{count: share of pixels (%)}, for the distinct counts in ``values``."""
    counts = np.bincount(values.astype(np.int64))
    return {int(k): round(100.0 * c / len(values), 2) for k, c in enumerate(counts) if c}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("lp", type=Path)
    parser.add_argument("--sample", type=int, default=200_000, help="pixels whose iteration counts are recorded")
    args = parser.parse_args(argv)

    from scml.acquisition import open_lp
    from scml.errors import ScmlWarning
    from scml.fit._robust_kernel import light_table, robust_band, robust_band_stats
    from scml.fit._stack import band_rows, texel_stack
    from scml.fit.photometric_stereo import _light_scale, _texel_table

    warnings.simplefilter("ignore", ScmlWarning)
    acquisition = open_lp(args.lp)
    report = {"stack": str(args.lp)}
    lights = light_table(acquisition.directions)
    n = len(acquisition)
    start, cpu = time.perf_counter(), cpu_seconds()
    with texel_stack(acquisition) as stack:
        report["pass_seconds"] = round(time.perf_counter() - start, 3)
        report["pass_cpu_seconds"] = round(cpu_seconds() - cpu, 3)
        _, height, width, channels = stack.shape
        report["shape"] = list(stack.shape)
        scale = _light_scale(acquisition, n, channels)
        table = _texel_table(stack.dtype, acquisition.signal == "srgb")
        rows = min(height, band_rows(stack.shape, stack.dtype.itemsize))
        buffer = np.empty((n, rows, width, channels), stack.dtype)
        normal = np.zeros((height * width, 3), np.float32)
        albedo = np.zeros((height * width, channels), np.float32)
        gains = (None, None)  # no falloff correction, as in the default fit
        # compile / load outside the timings
        robust_band(buffer[:, :1, :1].reshape(n, 1, channels).copy(), table, scale, *gains,
                    lights, normal[:1], albedo[:1])
        read = kernel = kernel_cpu = 0.0
        for top in range(0, height, rows):
            t0 = time.perf_counter()
            band = stack.read_band(top, rows, buffer)
            t1, c1 = time.perf_counter(), cpu_seconds()
            count = band.shape[1]
            flat = band.reshape(n, count * width, channels)
            robust_band(flat, table, scale, gains[0], gains[1], lights, normal[top * width:(top + count) * width],
                        albedo[top * width:(top + count) * width])
            read += t1 - t0
            kernel += time.perf_counter() - t1
            kernel_cpu += cpu_seconds() - c1
        report.update(read_seconds=round(read, 3), kernel_seconds=round(kernel, 3), kernel_cpu_seconds=round(kernel_cpu, 3),
                      rows_per_band=rows)
        # iteration counts on pixels spread over the image: whole rows, evenly spaced
        sample_rows = max(1, min(height, args.sample // width))
        picked = np.linspace(0, height - 1, sample_rows).astype(int)
        stats = []
        for y in picked:
            band = stack.read_band(int(y), 1, buffer)
            flat = band.reshape(n, width, channels)
            out = np.zeros((width, 4), np.int32)
            robust_band_stats(flat, table, scale, *gains, lights, normal[:width], albedo[:width], out)
            stats.append(out)
        stats = np.concatenate(stats)
    report["sampled_pixels"] = len(stats)
    for column, name in enumerate(("l1_steps", "window1_steps", "window2_steps", "final_samples")):
        report[name + "_mean"] = round(float(stats[:, column].mean()), 3)
        if column < 3:
            report[name + "_histogram_percent"] = histogram(stats[:, column])
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
