"""Benchmark: importing a generated 24 MB ZUN (six sides, normals, albedo, ambient) with ``scml import --no-maps``.

The issue cites 1.2 s for the pixel+ viewer to parse a ZUN of that size.
No public ZUN exists, so the source is generated: six sides of a tablet-like
relief (smooth normals with fine grain) with a textured albedo and an
ambient image, plus camera-like noise, sized so that the zlib-compressed
file is about 24 MB.  Each run is a fresh process; the floor is a fresh
process that reads the file and inflates every stream (the decoding every
importer must do).  Best of N runs each, wall time and the child's CPU time
(user + system), which a shared machine disturbs less.

The children read compiled bytecode of the scml package from a private
cache (``PYTHONPYCACHEPREFIX``, filled by one untimed run), as an installed
package does; the import is also timed without it (each run compiles
scml's modules from source, as under ``PYTHONDONTWRITEBYTECODE``).  Two
small commands show the start-up every command pays: ``scml --version``
and the import of a small PTM.  Writes ``bench/results/pld_import_speed.json``.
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
TARGET_BYTES = 24 * 10 ** 6
RUNS = 5
FLOOR = """
import struct, sys, zlib
data = open(sys.argv[1], 'rb').read()
position = 5
while True:
    tag, length = data[position:position + 3], struct.unpack_from('<I', data, position + 3)[0]
    position += 7
    if tag == b'EOF':
        break
    if tag != b'CSP':
        position += length
        continue
    end, position = position + length, position + 21 + (4 if data[position:position + 5] in (b'CSP13', b'CSP41') else 0)
    while position < end:
        block = data[position:position + 4]
        position += 8
        head = 4 if block.startswith(b'NO') else 8 if block == b'INFO' else 16
        size = struct.unpack_from('<I', data, position + head - 4)[0]
        if block != b'INFO':
            zlib.decompress(data[position + head:position + head + size])
        position += head + size
"""
# The floor inflates with the library the importer uses (zlib-ng); stdlib zlib is slower.
FLOOR_ZLIB_NG = FLOOR.replace("import struct, sys, zlib", "import struct, sys\nfrom zlib_ng import zlib_ng as zlib")


def generate(path: Path, edge: int) -> None:
    """Six sides of edge × (3/4 edge) pixels, as a PLD capture of a clay tablet might look."""
    sys.path.insert(0, str(ROOT / "reference"))
    from scml.legacy.pld import ColourBlock, PLDFile, Side, encode_normals, write_pld
    rng = np.random.default_rng(7)
    sides = []
    for index in range(6):
        height, width = edge * 3 // 4, edge
        y, x = np.mgrid[0:height, 0:width].astype(np.float32) / edge
        relief_x = 0.35 * np.sin(40 * x + index) * np.cos(23 * y) + rng.normal(0, 0.04, (height, width))
        relief_y = 0.35 * np.cos(31 * y - index) * np.sin(17 * x) + rng.normal(0, 0.04, (height, width))
        normals = np.stack([relief_x, relief_y, np.ones_like(x)], -1)
        shade = 0.55 + 0.25 * np.sin(9 * x + 3 * y)[..., None] * np.float32([1.0, 0.9, 0.8])
        albedo = np.clip(shade + rng.normal(0, 0.02, (height, width, 3)), 0, 1)
        ambient = np.clip(albedo * (0.8 + 0.2 * normals[..., 2:3] / np.linalg.norm(normals, axis=-1, keepdims=True))
                          + rng.normal(0, 0.02, (height, width, 3)), 0, 1)
        side = Side(width, height, "CSP41", mm_per_pixel=0.02, info=(index, b""))
        side.normals["NORZ"] = encode_normals(normals)
        side.colours["ALBZ"] = ColourBlock(np.rint(albedo * 255).astype(np.uint8), 8, 0.0, 1.0)
        side.colours["AMBZ"] = ColourBlock(np.rint(ambient * 255).astype(np.uint8), 8, 0.0, 1.0)
        sides.append(side)
    write_pld(path, PLDFile(sides, fields={"description": "generated benchmark tablet"}))


def fresh(*command: str, env: dict | None = None) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the child: user + system) of one fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    start_load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="scml-pld-bench-") as folder:
        folder = Path(folder)
        source = folder / "tablet.zun"
        edge = 1000
        generate(source, edge)
        # The compressed size grows with the pixel count: one correction lands within a few per cent of the target.
        edge = int(edge * (TARGET_BYTES / source.stat().st_size) ** 0.5)
        generate(source, edge)
        output = folder / "tablet.glb"
        small = folder / "small.ptm"
        small.write_bytes(b"PTM_1.2\nPTM_FORMAT_RGB\n64\n48\n1 1 1 1 1 1\n0 0 0 0 0 0\n"
                          + np.random.default_rng(3).integers(0, 256, 3 * 48 * 64 * 6, dtype=np.uint8).tobytes())
        compiled = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        compiled["PYTHONPYCACHEPREFIX"] = str(folder / "bytecode")
        uncompiled = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        scml = (sys.executable, "-m", "scml.cli")
        command = (*scml, "import", str(source), "-o", str(output), "--no-maps")
        fresh(*command, env=compiled)  # fills the bytecode cache
        imports, floors, sources, versions, ptms = [], [], [], [], []
        for _ in range(RUNS):
            floors.append(fresh(sys.executable, "-c", FLOOR_ZLIB_NG, str(source), env=compiled))
            imports.append(fresh(*command, env=compiled))
            sources.append(fresh(*command, env=uncompiled))
            versions.append(fresh(*scml, "--version", env=compiled))
            ptms.append(fresh(*scml, "import", str(small), "-o", str(folder / "small.glb"), env=compiled))
        python = min(fresh(sys.executable, "-c", "pass", env=compiled) for _ in range(RUNS))
        load = os.getloadavg()
        pixels = 6 * edge * (edge * 3 // 4)
        result = {
            "benchmark": "pld_import_speed",
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "machine": "shared with other jobs: timings are noisy; ratios to the floor measured in the same run",
            "source": {"kind": "generated ZUN, 6 sides, NORZ + ALBZ + AMBZ, 8-bit", "bytes": source.stat().st_size,
                       "side": f"{edge}x{edge * 3 // 4}", "pixels": pixels},
            "command": "scml import tablet.zun -o tablet.glb --no-maps (fresh process)",
            "bytecode": "scml's modules from a cache filled by one untimed run (PYTHONPYCACHEPREFIX), as installed",
            "load_average_1_5_15_min": [round(v, 1) for v in load],
            "load_average_at_start": [round(v, 1) for v in start_load],
            "wall_seconds": {"import_best": round(min(imports)[0], 3), "import_runs": [round(t[0], 3) for t in imports],
                             "floor_best": round(min(floors)[0], 3), "floor_runs": [round(t[0], 3) for t in floors],
                             "python_startup": round(python[0], 3)},
            "cpu_seconds": {"import_best": round(min(t[1] for t in imports), 3),
                            "floor_best": round(min(t[1] for t in floors), 3), "python_startup": round(python[1], 3)},
            "without_bytecode_cache": {"import_best_wall": round(min(sources)[0], 3),
                                       "import_best_cpu": round(min(t[1] for t in sources), 3),
                                       "runs_wall": [round(t[0], 3) for t in sources]},
            "small_commands": {"scml_version_best_wall": round(min(versions)[0], 3),
                               "scml_version_best_cpu": round(min(t[1] for t in versions), 3),
                               "import_64x48_ptm_best_wall": round(min(ptms)[0], 3),
                               "import_64x48_ptm_best_cpu": round(min(t[1] for t in ptms), 3)},
            "ratio_import_to_floor_wall": round(min(imports)[0] / min(floors)[0], 2),
            "ratio_import_to_floor_cpu": round(min(t[1] for t in imports) / min(t[1] for t in floors), 2),
            "output_bytes": output.stat().st_size,
            "target": "under 1 s (pixel+ parses a ZUN of this size in 1.2 s)",
        }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "pld_import_speed.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
