"""Benchmark: importing a 48 MB LRGB PTM (2310×2310, PTM_FORMAT_LRGB) into EXT_scml.

The design brief cites 42 s for a published web viewer to parse such a file.
Two sources of the same size: the real tablet (../shared/data/ptm/tablet1.ptm)
tiled to 2310×2310, which behaves like a real capture, and Gaussian noise,
a worst case (hardly compressible, and nearly every pixel takes the rim branch
of the normal derivation).  Each is imported in a fresh process with the
default derived maps and with ``--no-maps`` (the coefficient transfer alone);
the floor is reading the file.

Then the PLD case of issue 17: a generated 24 MB ZUN (six sides, normals,
albedo, ambient; the generator of ``bench/pld_import_speed.py``; pixel+
parses a ZUN of that size in 1.2 s) imported with ``--no-maps``, best of 5
fresh processes, wall and CPU seconds (user + system of the child) against
the floor measured in the same run: a fresh process that reads the file and
inflates every stream with the importer's zlib-ng.  The load average is
recorded, since the machine may be shared.  Writes
``bench/results/import_speed.json``.
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
TABLET = ROOT.parent / "shared" / "data" / "ptm" / "tablet1.ptm"
SIDE = 2310
HEADER = f"PTM_1.2\nPTM_FORMAT_LRGB\n{SIDE}\n{SIDE}\n"


def noise_source(path: Path) -> None:
    rng = np.random.default_rng(0)
    luminance = np.clip(rng.normal(128, 20, (SIDE, SIDE, 6)), 0, 255).astype(np.uint8)
    colour = rng.integers(60, 200, (SIDE, SIDE, 3), dtype=np.uint8)
    path.write_bytes((HEADER + "1.5 1.5 1.8 1.0 1.0 1.2\n120 128 100 127 127 0\n").encode()
                     + luminance.tobytes() + colour.tobytes())


def tablet_source(path: Path) -> bool:
    """The real tablet's bytes tiled (mirrored, so that tiles meet smoothly) to SIDE×SIDE; False without the data."""
    if not TABLET.exists():
        return False
    sys.path.insert(0, str(ROOT / "reference"))
    from scml.legacy.ptm import read_ptm
    ptm = read_ptm(TABLET)
    def tile(array):
        row = np.concatenate([array, array[:, ::-1]] * 3, axis=1)
        return np.concatenate([row, row[::-1]] * 3, axis=0)[:SIDE, :SIDE][::-1]  # PTM rows are bottom-up
    header = HEADER + " ".join(f"{s:f}" for s in ptm.scale) + "\n" + " ".join(str(int(b)) for b in ptm.bias) + "\n"
    path.write_bytes(header.encode() + np.ascontiguousarray(tile(ptm.luminance)).tobytes()
                     + np.ascontiguousarray(tile(ptm.colour)).tobytes())
    return True


def timed_import(source: Path, output: Path, *options: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "scml.cli", "import", str(source), "-o", str(output), *options],
                   check=True, capture_output=True)
    return time.perf_counter() - start


ZUN_RUNS = 5


def fresh(*command: str) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the child: user + system) of one fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def zun_run(folder: Path) -> dict:
    """The 24 MB ZUN imported with --no-maps: best of ZUN_RUNS against the inflate floor, interleaved."""
    sys.path.insert(0, str(ROOT / "bench"))
    from pld_import_speed import FLOOR_ZLIB_NG, TARGET_BYTES, generate
    source = folder / "tablet.zun"
    edge = 1000
    generate(source, edge)
    edge = int(edge * (TARGET_BYTES / source.stat().st_size) ** 0.5)  # compressed size grows with the pixel count
    generate(source, edge)
    output = folder / "tablet-zun.glb"
    imports, floors = [], []
    for _ in range(ZUN_RUNS):
        floors.append(fresh(sys.executable, "-c", FLOOR_ZLIB_NG, str(source)))
        imports.append(fresh(sys.executable, "-m", "scml.cli", "import", str(source), "-o", str(output), "--no-maps"))
    best = {"import_wall": min(t[0] for t in imports), "import_cpu": min(t[1] for t in imports),
            "floor_wall": min(t[0] for t in floors), "floor_cpu": min(t[1] for t in floors)}
    result = {"source": "generated ZUN, 6 sides of %dx%d, NORZ + ALBZ + AMBZ" % (edge, edge * 3 // 4),
              "options": "--no-maps", "source_bytes": source.stat().st_size, "output_bytes": output.stat().st_size,
              "runs": ZUN_RUNS, "load_average_1_5_15_min": [round(v, 1) for v in os.getloadavg()],
              **{f"{k}_seconds": round(v, 3) for k, v in best.items()},
              "ratio_to_floor_wall": round(best["import_wall"] / best["floor_wall"], 2),
              "ratio_to_floor_cpu": round(best["import_cpu"] / best["floor_cpu"], 2),
              "target": "under 1 s (pixel+ parses a ZUN of this size in 1.2 s)"}
    print(f"zun           --no-maps (best of {ZUN_RUNS})                  {best['import_wall']:6.2f} s wall "
          f"{best['import_cpu']:5.2f} s CPU; floor {best['floor_wall']:.2f} s wall {best['floor_cpu']:.2f} s CPU; "
          f"load {result['load_average_1_5_15_min']}")
    return result


def main() -> int:
    runs = []
    with tempfile.TemporaryDirectory(prefix="scml-import-bench-") as folder:
        folder = Path(folder)
        sources = {"noise": folder / "noise.ptm"}
        noise_source(sources["noise"])
        if tablet_source(folder / "tablet.ptm"):
            sources["tablet-tiled"] = folder / "tablet.ptm"
        else:
            print(f"note: {TABLET} absent; only the noise source is measured", file=sys.stderr)
        for name, source in sources.items():
            start = time.perf_counter()
            source.read_bytes()
            floor = time.perf_counter() - start
            for label, options in (("default (normal, albedo, ambient maps)", ()), ("--no-maps", ("--no-maps",))):
                output = folder / f"{name}.glb"
                seconds = min(timed_import(source, output, *options) for _ in range(2))
                runs.append({"source": name, "options": label, "source_bytes": source.stat().st_size,
                             "output_bytes": output.stat().st_size, "seconds": round(seconds, 3),
                             "read_only_seconds": round(floor, 4), "ratio_to_read": round(seconds / floor, 1)})
                print(f"{name:13s} {label:40s} {seconds:6.2f} s  {output.stat().st_size / 1e6:6.1f} MB")
        zun = zun_run(folder)
    report = {"benchmark": "import_speed", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "runs": runs, "zun": zun}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "import_speed.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
