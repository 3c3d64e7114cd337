"""Benchmark: fitting speed against the floor of merely decoding the inputs, and peak memory.

Renders a synthetic relief under a 60-light layout at about 8 megapixels,
writes the images as JPEG (quality 95), then, each in a fresh process,
measures decode-only, PTM, HSH order 2 and 3, PCA-RBF, least-squares and
robust photometric stereo (``ps``, which includes importing numba and
loading its compiled kernel): wall time (best of ``--repeats`` runs, every job alike)
and peak resident memory.  Writes
``bench/results/fit_speed.json``.

Usage: ``python bench/fit_speed.py [--width 3264 --height 2448 --lights 60]``.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
JOBS = ("decode", "ptm", "hsh2", "hsh3", "rbf18", "ps-ls", "ps")


def make_stack(folder: Path, width: int, height: int, lights: int) -> Path:
    from PIL import Image

    from scml.bases import linear_to_srgb
    from scml.scenes import pld_dome, relief

    small = relief(size=512, seed=7)
    directions = pld_dome(lights)
    rows = (np.arange(height) * 512 // height)[:, None]
    cols = (np.arange(width) * 512 // width)[None, :]
    normals = small.normals[rows, cols]
    albedo = small.albedo[rows, cols].astype(np.float32)
    lines = [str(lights)]
    for index, light in enumerate(directions):
        shading = np.clip(normals @ light.astype(np.float32), 0, None)
        pixels = (linear_to_srgb(albedo * shading[..., None]) * 255 + 0.5).astype(np.uint8)
        name = f"img{index:03d}.jpg"
        Image.fromarray(pixels).save(folder / name, quality=95)
        lines.append(f"{name} {light[0]:.6f} {light[1]:.6f} {light[2]:.6f}")
    (folder / "dirs.lp").write_text("\n".join(lines) + "\n")
    return folder / "dirs.lp"


def run_job(job: str, lp: str) -> dict:
    """Run one job in this process; return seconds and peak RSS in bytes."""
    import warnings

    from scml.acquisition import open_lp
    from scml.errors import ScmlWarning
    from scml.fit import fit_hsh, fit_lambertian, fit_ptm, fit_rbf

    warnings.simplefilter("ignore", ScmlWarning)
    acquisition = open_lp(Path(lp))
    start, cpu_start = time.perf_counter(), cpu_seconds()
    if job == "decode":
        for _ in acquisition.iter_pixels():
            pass
    elif job == "ptm":
        fit_ptm(acquisition)
    elif job == "hsh2":
        fit_hsh(acquisition, 2)
    elif job == "hsh3":
        fit_hsh(acquisition, 3)
    elif job == "rbf18":
        fit_rbf(acquisition, 18)
    elif job == "ps-ls":
        fit_lambertian(acquisition, "ls")
    elif job == "ps":
        fit_lambertian(acquisition, "robust")
    seconds = time.perf_counter() - start
    return {"job": job, "seconds": seconds, "cpu_seconds": cpu_seconds() - cpu_start, "peak_rss_bytes": peak_resident_bytes()}


def cpu_seconds() -> float:
    """User plus system CPU seconds of this process and its ended children (the decoder process): on a machine
    shared with other work CPU time varies less than wall time."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def peak_resident_bytes() -> int:
    """This process's peak resident set (VmHWM): unlike ru_maxrss it is not inherited across exec."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=3264)
    parser.add_argument("--height", type=int, default=2448)
    parser.add_argument("--lights", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=2, help="fresh-process runs per job; the fastest counts (default 2)")
    parser.add_argument("--jobs", default=",".join(JOBS),
                        help="comma-separated jobs to run (default all); the decode floor always runs first")
    parser.add_argument("--stack", type=Path, help="an existing light file to benchmark instead of rendering the stack")
    parser.add_argument("--job", choices=JOBS, help=argparse.SUPPRESS)
    parser.add_argument("--lp", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.job:
        print(json.dumps(run_job(args.job, args.lp)))
        return 0
    jobs = ["decode"] + [job for job in args.jobs.split(",") if job and job != "decode"]
    unknown = [job for job in jobs if job not in JOBS]
    if unknown:
        parser.error(f"unknown job {unknown[0]!r}; choose from {', '.join(JOBS)}")
    with tempfile.TemporaryDirectory(prefix="scml-bench-") as folder:
        lp = args.stack or make_stack(Path(folder), args.width, args.height, args.lights)
        input_bytes = sum(p.stat().st_size for p in Path(lp).parent.glob("*.jpg"))
        results = []
        for job in jobs:
            # Best of --repeats fresh processes, the floor included: this VM's timings vary by ±30 % from run to run.
            runs = [json.loads(subprocess.run([sys.executable, __file__, "--job", job, "--lp", str(lp)],
                                              capture_output=True, text=True, check=True).stdout)
                    for _ in range(args.repeats)]
            best = min(runs, key=lambda run: run["seconds"])
            best["all_seconds"] = [round(run["seconds"], 3) for run in runs]
            results.append(best)
            print(f"{job:<8} {results[-1]['seconds']:7.2f} s  peak {results[-1]['peak_rss_bytes'] / 2**20:7.0f} MiB",
                  flush=True)
    floor = results[0]["seconds"]
    for result in results:
        result["ratio_to_decode"] = result["seconds"] / floor
        result["cpu_ratio_to_decode"] = result["cpu_seconds"] / results[0]["cpu_seconds"]
    import numpy
    report = {"benchmark": "fit_speed", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "machine": {"platform": platform.platform(), "python": platform.python_version(),
                          "numpy": numpy.__version__, "cpus": __import__("os").cpu_count()},
              "stack": {"width": args.width, "height": args.height, "lights": args.lights,
                        "megapixels": args.width * args.height / 1e6, "jpeg_bytes": input_bytes},
              "results": results}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "fit_speed.json").write_text(json.dumps(report, indent=2) + "\n")
    for result in results:
        print(f"{result['job']:<8} {result['ratio_to_decode']:5.2f}x decode, CPU {result['cpu_ratio_to_decode']:5.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
