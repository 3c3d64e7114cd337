"""Benchmark: the whole ``scml encode`` command against the floor of merely decoding its photos.

Each job is a fresh process timed from outside (interpreter start, reading,
fitting, maps, writing the file): the floor is a fresh process that only
decodes every photo once, the way the encoder reads them.  Rounds run every
job once in turn, so a busy machine slows all jobs of a round alike; the
fastest of ``--repeats`` rounds counts, every run is recorded.  Peak memory
is the largest resident set of the job's processes, CPU seconds their user
plus system time (both from ``wait4``): on a machine shared with other work
CPU time varies less than wall time.  Before the rounds every encode job
runs once untimed, so that no round pays numba's one-time compilation of
the kernels (recorded as ``warm_up_seconds``).  Writes
``bench/results/encode_speed.json``.

Usage: ``python bench/encode_speed.py [--stack FOLDER] [--repeats 2]``; without
``--stack`` the 8-megapixel × 60 stack of ``bench/fit_speed.py`` is rendered
into a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
FLOOR = "decode"
JOBS = {
    FLOOR: None,
    "ptm": ["--models", "ptm"],
    "hsh2": ["--models", "hsh2"],
    "rbf": ["--models", "rbf"],
    "bilinear": ["--models", "bilinear"],
    "hsh2,ps": ["--models", "hsh2,ps"],
    "ptm --maps none --jpeg 90": ["--models", "ptm", "--maps", "none", "--jpeg", "90"],
    "hsh2 --maps none --jpeg 90": ["--models", "hsh2", "--maps", "none", "--jpeg", "90"],
    "rbf --maps none --jpeg 90": ["--models", "rbf", "--maps", "none", "--jpeg", "90"],
}
# The side-by-side measurement of issue 15 on this machine type (2 vCPUs), on RealRTI item1 upscaled 6x
# (2922x2634 x 60 JPEG): Relight's CLI built from source (C++, `-I srgb`, writing its web folder with JPEG planes)
# against the decode floor of that run (4.6-4.8 s).  Relight cannot be built here (no network for its sources), so
# its figures stay constants and are compared as ratios to their own floor.
RELIGHT_REFERENCE = {
    "stack": "RealRTI item1 upscaled 6x (2922x2634 x 60 JPEG)",
    "floor_seconds": 4.7,
    "jobs": {"ptm --maps none --jpeg 90": 27.4, "hsh2 --maps none --jpeg 90": 34.0, "rbf --maps none --jpeg 90": 43.0},
    "relight_models": {"ptm --maps none --jpeg 90": "ptm", "hsh2 --maps none --jpeg 90": "hsh (9 terms)",
                       "rbf --maps none --jpeg 90": "rbf 18"},
}
RELIGHT_JOBS = list(RELIGHT_REFERENCE["jobs"])
# The acceptance of issue 15: the whole encode on the 8 MP x 60 stack within these multiples of the decode floor.
TARGET_RATIOS = {"ptm": 2.0, "hsh2": 2.0, "rbf": 3.0, "hsh2,ps": 3.5}
REALRTI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "realrti" / "item1"
DECODE = ("import sys; from pathlib import Path; from scml.acquisition import open_acquisition\n"
          "for _ in open_acquisition(Path(sys.argv[1])).iter_pixels(): pass\n")
# The floor on both cores: two processes, each decoding every other photo with the decoder the encoder uses.
PAIR_FLOOR = "decode on 2 cores"
DECODE_PAIR = ("import os, sys; from pathlib import Path; from scml.acquisition import read_pixels, open_acquisition\n"
               "images = open_acquisition(Path(sys.argv[1])).images\n"
               "child = os.fork()\n"
               "for path in images[(child == 0)::2]: read_pixels(path)\n"
               "os._exit(0) if child == 0 else os.waitpid(child, 0)\n")
BEFORE = " (before)"


def upscaled_item1(folder: Path, factor: int = 6) -> Path:
    """RealRTI item1 with every photo upscaled ``factor`` times (bicubic, JPEG quality 95): the stack Relight was timed on."""
    from PIL import Image

    if not (REALRTI / "dirs.lp").is_file():
        raise SystemExit(f"--relight needs {REALRTI} (see ../shared/data/MANIFEST.md)")
    lines = (REALRTI / "dirs.lp").read_text().splitlines()
    for line in lines[1:]:
        name = line.split()[0] if line.strip() else ""
        if not name:
            continue
        with Image.open(REALRTI / name) as photo:
            photo.convert("RGB").resize((photo.width * factor, photo.height * factor), Image.BICUBIC).save(
                folder / Path(name).name, quality=95)
    (folder / "dirs.lp").write_text("\n".join(lines) + "\n")
    return folder / "dirs.lp"


def timed(command: list[str], env: dict | None = None) -> dict:
    """Wall seconds and peak resident bytes of ``command`` run as a fresh process; raises on failure."""
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - start
    stdout, stderr = process.stdout.read(), process.stderr.read()
    process.stdout.close()
    process.stderr.close()
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode:
        raise SystemExit(f"{' '.join(command)} failed: {stderr.decode(errors='replace').strip()[-400:]}")
    return {"seconds": seconds, "cpu_seconds": usage.ru_utime + usage.ru_stime, "peak_rss_bytes": usage.ru_maxrss * 1024,
            "output": stdout.decode(errors="replace"), "load_average": os.getloadavg()[0]}


def command(job: str, lp: Path, output: Path) -> list[str]:
    job = job.removesuffix(BEFORE)
    if job == PAIR_FLOOR:
        return [sys.executable, "-c", DECODE_PAIR, str(lp)]
    if JOBS[job] is None:
        return [sys.executable, "-c", DECODE, str(lp)]
    scml = Path(sys.executable).with_name("scml")
    return [str(scml), "encode", str(lp), "-o", str(output), *JOBS[job]]


def environment(job: str, before: Path | None) -> dict | None:
    """The job's environment: a "(before)" job imports ``scml`` from ``before`` (a copy of an earlier package)."""
    if not job.endswith(BEFORE):
        return None
    return {**os.environ, "PYTHONPATH": str(before)}


def warm_up(lp: Path, jobs: list[str], folder: Path, before: Path | None) -> dict[str, float]:
    """Run every encode job once on the stack, untimed: the seconds of each, in which numba compiles and caches the
    job's kernels if this machine has not yet.  A first encode after installing pays that once: on a fresh VM,
    round 1 took longer than round 2 on the 8 MP stack by 4.1 s (ptm), 1.9 (hsh2), 2.0 (rbf) and 23.9 (hsh2,ps).
    A smaller stack would not do, since at 8 MP some kernels see other array layouts and compile again."""
    seconds = {}
    for job in jobs:
        if job == PAIR_FLOOR or JOBS[job.removesuffix(BEFORE)] is None:
            continue
        output = folder / "warm-up.glb"
        seconds[job] = round(timed(command(job, lp, output), environment(job, before))["seconds"], 3)
        output.unlink(missing_ok=True)
        print(f"warm-up: {job:<28} {seconds[job]:7.2f} s", flush=True)
    return seconds


def run(lp: Path, jobs: list[str], repeats: int, folder: Path, before: Path | None = None) -> list[dict]:
    warm_up_seconds = warm_up(lp, jobs, folder, before)
    runs = {job: [] for job in jobs}
    sizes = {}
    for round_index in range(repeats):
        for job in jobs:
            output = folder / f"{job.split()[0].replace(',', '_')}.glb"
            result = timed(command(job, lp, output), environment(job, before))
            runs[job].append(result)
            if output.exists():
                sizes[job] = output.stat().st_size
                output.unlink()
            print(f"round {round_index + 1}: {job:<28} {result['seconds']:7.2f} s  "
                  f"peak {result['peak_rss_bytes'] / 2**20:6.0f} MiB", flush=True)
    floor = min(run["seconds"] for run in runs[FLOOR])
    floor_cpu = min(run["cpu_seconds"] for run in runs[FLOOR])
    results = []
    for job in jobs:
        best = min(runs[job], key=lambda run: run["seconds"])
        row = {"job": job, "seconds": best["seconds"], "ratio_to_decode": best["seconds"] / floor,
               "cpu_seconds": min(run["cpu_seconds"] for run in runs[job]),
               "cpu_ratio_to_decode": min(run["cpu_seconds"] for run in runs[job]) / floor_cpu,
               "peak_rss_bytes": max(run["peak_rss_bytes"] for run in runs[job]),
               "all_seconds": [round(run["seconds"], 3) for run in runs[job]],
               "all_ratios": [round(run["seconds"] / floor_run["seconds"], 3)
                              for run, floor_run in zip(runs[job], runs[FLOOR])],
               "load_averages": [round(run["load_average"], 2) for run in runs[job]]}
        if PAIR_FLOOR in runs:
            row["ratio_to_two_core_decode"] = best["seconds"] / min(run["seconds"] for run in runs[PAIR_FLOOR])
        if job in sizes:
            row["file_bytes"] = sizes[job]
        if job in warm_up_seconds:
            row["warm_up_seconds"] = warm_up_seconds[job]
        results.append(row)
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stack", type=Path, help="an existing acquisition (.lp or folder); default: render one")
    parser.add_argument("--width", type=int, default=3264)
    parser.add_argument("--height", type=int, default=2448)
    parser.add_argument("--lights", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=2, help="rounds of fresh processes; the fastest counts (default 2)")
    parser.add_argument("--jobs", default=";".join(JOBS), help="jobs to run, separated by ';' (the floor always runs)")
    parser.add_argument("--output", type=Path, default=RESULTS / "encode_speed.json")
    parser.add_argument("--before", type=Path, metavar="FOLDER",
                        help="a folder holding an earlier copy of the scml package: every encode job also runs with "
                             "it, in the same rounds, as '<job> (before)'")
    parser.add_argument("--two-core-floor", action="store_true",
                        help="also time decoding the photos in two processes at once (the floor on both cores)")
    parser.add_argument("--relight", action="store_true",
                        help="the comparison with Relight: RealRTI item1 upscaled 6x, JPEG planes, no maps "
                             "(writes the reference figures beside ours; default output encode_vs_relight.json)")
    args = parser.parse_args(argv)
    if args.relight:
        args.jobs = ";".join(RELIGHT_JOBS)
        if args.output == RESULTS / "encode_speed.json":
            args.output = RESULTS / "encode_vs_relight.json"
    unknown = [job for job in args.jobs.split(";") if job not in JOBS]
    if unknown:
        parser.error(f"unknown job {unknown[0]!r}; choose from {'; '.join(JOBS)}")
    jobs = [FLOOR] + [job for job in args.jobs.split(";") if job != FLOOR]
    if args.before:
        if not (args.before / "scml" / "__init__.py").is_file():
            parser.error(f"--before {args.before}: no scml package there")
        jobs = [FLOOR] + [variant for job in jobs[1:] for variant in (job + BEFORE, job)]
    if args.two_core_floor:
        jobs.insert(1, PAIR_FLOOR)
    with tempfile.TemporaryDirectory(prefix="scml-encode-bench-") as folder:
        folder = Path(folder)
        if args.relight and not args.stack:
            (folder / "stack").mkdir()
            args.stack = upscaled_item1(folder / "stack")
        if args.stack:
            lp = args.stack
            photos = [p for p in (lp if lp.is_dir() else lp.parent).iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png")]
            from scml.acquisition import open_acquisition
            from PIL import Image
            acquisition = open_acquisition(lp)
            with Image.open(acquisition.images[0]) as first:
                width, height = first.size
            stack = {"source": str(lp), "width": width, "height": height, "lights": len(acquisition),
                     "megapixels": width * height / 1e6, "input_bytes": sum(p.stat().st_size for p in photos)}
        else:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from fit_speed import make_stack
            (folder / "stack").mkdir()
            lp = make_stack(folder / "stack", args.width, args.height, args.lights)
            stack = {"width": args.width, "height": args.height, "lights": args.lights,
                     "megapixels": args.width * args.height / 1e6,
                     "input_bytes": sum(p.stat().st_size for p in (folder / "stack").glob("*.jpg"))}
        results = run(lp, jobs, args.repeats, folder, args.before)
    import numpy
    report = {"benchmark": "encode_speed", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "machine": {"platform": platform.platform(), "python": platform.python_version(),
                          "numpy": numpy.__version__, "cpus": os.cpu_count(),
                          "load_average_at_end": list(os.getloadavg())},
              "stack": stack, "target_ratios_to_decode": TARGET_RATIOS, "results": results}
    if args.relight:
        report["relight_reference"] = RELIGHT_REFERENCE
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    for row in results:
        print(f"{row['job']:<28} {row['seconds']:7.2f} s  {row['ratio_to_decode']:5.2f}x decode  "
              f"peak {row['peak_rss_bytes'] / 2**20:6.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
