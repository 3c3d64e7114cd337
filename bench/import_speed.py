"""Benchmark: importing a 48 MB LRGB PTM (2310×2310, PTM_FORMAT_LRGB) into EXT_scml.

The published comparison in the design brief measured 42 s for a web viewer
to parse such a file. The coefficients here are noise (incompressible, and
almost every pixel takes the rim branch of the normal derivation), which is
a worst case. Writes ``bench/results/import_speed.json``.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> int:
    side = 2310
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(prefix="scml-import-bench-") as folder:
        source = Path(folder) / "big.ptm"
        luminance = np.clip(rng.normal(128, 20, (side, side, 6)), 0, 255).astype(np.uint8)
        colour = rng.integers(60, 200, (side, side, 3), dtype=np.uint8)
        header = f"PTM_1.2\nPTM_FORMAT_LRGB\n{side}\n{side}\n1.5 1.5 1.8 1.0 1.0 1.2\n120 128 100 127 127 0\n".encode()
        source.write_bytes(header + luminance.tobytes() + colour.tobytes())
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "scml.cli", "import", str(source), "-o", str(Path(folder) / "big.glb")],
                       check=True, capture_output=True)
        seconds = time.perf_counter() - start
        start = time.perf_counter()
        source.read_bytes()
        read_seconds = time.perf_counter() - start
        report = {"benchmark": "import_speed", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                  "source_bytes": source.stat().st_size, "output_bytes": (Path(folder) / "big.glb").stat().st_size,
                  "seconds": seconds, "read_only_seconds": read_seconds}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "import_speed.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
