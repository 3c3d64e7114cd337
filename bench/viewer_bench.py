"""What the browser benchmarks (``bench/viewer_load.py``, ``bench/viewer_pyramid.py``) share: running their Node
half and writing their record (date, browser, machine, load average, then the benchmark's own fields).

Each writes ``bench/results/NAME.json`` unless given ``--output`` (``make bench-viewer`` and ``make bench-pyramid``
pass ``docs/evidence/NAME.json``, where the docs cite it), written to a temporary file and renamed into place.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
BROWSER = "Debian chromium, headless, SwiftShader WebGL 2 (no GPU)"


def add_output_argument(parser: argparse.ArgumentParser, benchmark: str) -> None:
    """``--output PATH`` for the record of ``benchmark``, by default ``bench/results/{benchmark}.json``."""
    default = RESULTS / f"{benchmark}.json"
    parser.add_argument("--output", type=Path, default=default,
                        help=f"where the JSON record goes (default {default.relative_to(ROOT)})")


def run_browser_half(script: str, *arguments: str):
    """Run ``node bench/{script} arguments...`` and return the JSON it prints; exits with one line on stderr when
    Node.js is missing or the script fails (its stderr's last lines before it)."""
    node = shutil.which("node")
    if node is None:
        raise SystemExit("error: Node.js is required")
    result = subprocess.run([node, str(ROOT / "bench" / script), *arguments], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"{result.stderr[-3000:]}\nerror: bench/{script} exited with {result.returncode}")
    return json.loads(result.stdout)


def write_record(benchmark: str, output: Path, **fields) -> dict:
    """Write the record of ``benchmark`` to ``output`` (atomically) and return it: the UTC
    date, browser, machine and 1/5/15-minute load averages at the end, then ``fields``."""
    record = {"benchmark": benchmark, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "browser": BROWSER, "machine": f"{platform.machine()}, {os.cpu_count()} cores, shared with other jobs",
              "load_average_at_end": [round(value, 2) for value in os.getloadavg()], **fields}
    from scml.atomic_write import write_bytes_atomically
    output.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomically(output, (json.dumps(record, indent=2) + "\n").encode())
    return record
