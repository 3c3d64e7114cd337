"""Benchmark: ``scml batch`` on 100 small legacy files against a serial loop of ``scml import``.

The collection is 100 PTM files (128×128 LRGB and RGB, exported from one
synthetic acquisition and varied by a byte so that every item is its own
content). Three jobs, each a fresh process or processes, timed end to end:
a shell-style loop of ``scml import`` (one process per file, the way a user
converts files one at a time), and ``scml batch`` with 1 and with 2 local
Dask workers (cluster start-up and validation of every output included).
A second ``scml batch`` run over the unchanged collection measures the cost
of deciding that nothing needs doing. Writes ``bench/results/batch_speed.json``
(or ``--output``; ``make bench-batch`` writes ``docs/evidence/batch_speed.json`` for the Performance page).

Usage: ``python bench/batch_speed.py [--items 100] [--output FILE]``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def build_collection(folder: Path, items: int) -> None:
    from scml.cli import main
    from scml.scenes import coin, sparse_twelve, write_acquisition

    write_acquisition(coin(size=128, seed=4), sparse_twelve(), folder / "photos", fmt="png")
    seed = folder / "seed.glb"
    if main(["encode", str(folder / "photos" / "dirs.lp"), "-o", str(seed), "--models", "ptm,ptm-lrgb", "--maps", "none"]):
        raise SystemExit("could not encode the seed acquisition")
    templates = []
    for model in ("ptm", "ptm-lrgb"):
        target = folder / f"{model}.ptm"
        if main(["export", str(seed), "--to", "ptm", "--model", model, "-o", str(target)]):
            raise SystemExit("could not export the seed PTM")
        templates.append(target.read_bytes())
    collection = folder / "collection"
    for index in range(items):
        data = bytearray(templates[index % 2])
        data[-1 - index % 97] ^= 1 + index // 97
        box = collection / f"box{index // 25:02d}"
        box.mkdir(parents=True, exist_ok=True)
        (box / f"item{index:03d}.ptm").write_bytes(bytes(data))


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if result.returncode:
        raise SystemExit(f"{' '.join(command[:4])} ... failed: {result.stderr.strip()[-400:]}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--items", type=int, default=100)
    parser.add_argument("--output", type=Path, default=RESULTS / "batch_speed.json", help="where the JSON goes")
    arguments = parser.parse_args()
    items = arguments.items
    scml = [sys.executable, "-m", "scml.cli"]
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        build_collection(folder, items)
        sources = sorted((folder / "collection").rglob("*.ptm"))
        (folder / "serial").mkdir()
        start = time.perf_counter()
        for source in sources:
            timed(scml + ["import", str(source), "-o", str(folder / "serial" / f"{source.stem}.glb")])
        serial = time.perf_counter() - start
        runs = {}
        for workers in (1, 2):
            out = folder / f"batch{workers}"
            first = timed(scml + ["batch", str(folder / "collection"), "-o", str(out), "--workers", str(workers)])
            again = timed(scml + ["batch", str(folder / "collection"), "-o", str(out), "--workers", str(workers)])
            runs[workers] = {"seconds": round(first, 3), "itemsPerMinute": round(items / first * 60, 1),
                             "unchangedRerunSeconds": round(again, 3)}
    record = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "items": items,
              "cpus": os.cpu_count(), "item": "PTM 128x128 (RGB and LRGB), default derived maps, validated",
              "serialImportLoop": {"seconds": round(serial, 3), "itemsPerMinute": round(items / serial * 60, 1)},
              "batch": runs}
    record["load_average_at_end"] = [round(value, 2) for value in os.getloadavg()]
    arguments.output.parent.mkdir(parents=True, exist_ok=True)
    arguments.output.write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
