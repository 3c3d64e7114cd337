"""Profile: where one ``scml encode`` spends its time, phase by phase, wall and CPU seconds.

Runs the command in this process with timers around the pipeline's phases
(imports, the shared pass and its folds, the fit PSNR, the normals, the
photometric-stereo fit, writing, and on the writer's threads each plane's
quantisation and PNG compression).  CPU seconds of a phase are the process's
(all threads) for phases on the main thread, the thread's own for work on
worker threads; "decoder CPU" is the decoding child's.  Under load the
seconds stretch, the shares much less.  Appends one JSON record per run to
``--output`` (default ``bench/results/encode_profile.json``) and prints a
table.

Usage: ``python bench/encode_profile.py STACK.lp -o OUT.glb --models ptm [other encode options]``.
"""
from __future__ import annotations

import functools
import json
import os
import resource
import sys
import time
from pathlib import Path

START = time.perf_counter()
RESULTS = Path(__file__).resolve().parent / "results"


def cpu_seconds() -> tuple[float, float]:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    output = RESULTS / "encode_profile.json"
    if "--output" in argv:
        index = argv.index("--output")
        output = Path(argv[index + 1])
        del argv[index:index + 2]
    records = []

    def wrap(module, name: str, label: str, threaded: bool = False) -> None:
        original = getattr(module, name)

        @functools.wraps(original)
        def timed(*args, **kwargs):
            wall, (cpu, child) = time.perf_counter(), cpu_seconds()
            thread = time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                cpu_end, child_end = cpu_seconds()
                spent = time.thread_time() - thread if threaded else cpu_end - cpu
                records.append((label, wall - START, time.perf_counter() - wall, spent, child_end - child))
        setattr(module, name, timed)

    from scml import cli, pipeline
    import scml.fit._streaming as streaming
    import scml.gltf.encode as encode
    records.append(("imports", 0.0, time.perf_counter() - START, sum(cpu_seconds()), 0.0))
    wrap(pipeline, "run_pass", "shared pass (decode, folds, spool)")
    wrap(streaming, "_fold_block", "  folds of the pass")
    wrap(pipeline, "fit_lambertian", "photometric-stereo fit")
    wrap(pipeline, "fit_psnrs", "fit PSNR")
    wrap(pipeline, "_maps", "maps (normals, depth)")
    wrap(pipeline, "write_file", "write the file")
    wrap(encode, "quantize", "  quantise a plane (thread)", threaded=True)
    wrap(encode, "encode_png", "  PNG compression (thread)", threaded=True)
    wrap(encode, "encode_jpeg", "  JPEG compression (thread)", threaded=True)
    code = cli.main(["encode", *argv])
    total_wall, (total_cpu, total_child) = time.perf_counter() - START, cpu_seconds()
    phases = {}
    for label, start, wall, cpu, child in records:
        phase = phases.setdefault(label, {"calls": 0, "first_start": round(start, 3), "wall": 0.0, "cpu": 0.0,
                                          "decoder_cpu": 0.0})
        phase["calls"] += 1
        phase["wall"] += wall
        phase["cpu"] += cpu
        phase["decoder_cpu"] += child
    record = {"command": ["scml", "encode", *argv], "load_average": list(os.getloadavg()),
              "wall_seconds": total_wall, "cpu_seconds": total_cpu, "decoder_cpu_seconds": total_child,
              "phases": phases}
    print(f"{'phase':<38} {'start':>7} {'wall':>7} {'CPU':>7} {'decoder':>8}")
    for label, phase in sorted(phases.items(), key=lambda item: item[1]["first_start"]):
        print(f"{label:<38} {phase['first_start']:7.2f} {phase['wall']:7.2f} {phase['cpu']:7.2f} "
              f"{phase['decoder_cpu']:8.2f}")
    print(f"{'total':<38} {'':>7} {total_wall:7.2f} {total_cpu:7.2f} {total_child:8.2f}   "
          f"load {os.getloadavg()[0]:.1f}")
    output.parent.mkdir(parents=True, exist_ok=True)
    runs = json.loads(output.read_text()) if output.exists() else []
    output.write_text(json.dumps(runs + [record], indent=2) + "\n")
    return code


if __name__ == "__main__":
    sys.exit(main())
