"""Benchmark: a streamed pyramid encode of a generated 16 000 x 16 000 x 16-light capture against its decode floor.

The capture is a synthetic relief (a sum of sinusoidal bumps with a
patterned albedo and +-2 levels of sensor noise) shaded by a Lambertian law
under 16 lights and saved as sRGB JPEGs (quality 90).  It is generated a band
of rows at a time, so it needs little memory, and is cached under
``--work DIR`` (default ``build/pyramid_bench/``, outside git) and reused.

Two fresh processes are timed from outside, each with ``wait4`` (wall time,
CPU time, peak resident set): the floor, which only decodes every photo once
(libvips, sequential, as the encoder reads them), and ``scml encode --pyramid
always``.  Writes ``bench/results/pyramid_speed.json``: encode and floor
seconds, their ratio, peak memory against the budget, the number of files
and bytes written, and the bytes of the base level (the material's images).
The encoded file stays in ``DIR/out/`` for the viewer's first-frame
measurement (``bench/viewer_pyramid.py --file DIR/out/bench.gltf``).  The
record carries the load average before and after, since the machine is shared.

Usage: ``python bench/pyramid_speed.py [--size 16000] [--lights 16] [--models ptm] [--budget 1024] [--work DIR]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from encode_speed import timed  # noqa: E402 - the one fresh-process timer of the benchmarks

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
CACHE = ROOT / "build" / "pyramid_bench"
DECODE = ("import sys, pyvips\n"
          "for path in sys.argv[1:]:\n"
          "    pyvips.Image.new_from_file(path, access='sequential').avg()\n")


def light_directions(count: int) -> list[tuple[float, float, float]]:
    """``count`` lights on three rings at 25, 45 and 65 degrees from the zenith, evenly spread in azimuth."""
    directions = []
    for index in range(count):
        theta = math.radians((25, 45, 65)[index % 3])
        phi = 2 * math.pi * index / count
        directions.append((math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)))
    return directions


GENERATE_ROWS = 128  # rows per band of the generator


def relief_band(top: int, rows: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals rows x size x 3, linear albedo rows x size x 3) of the synthetic relief's rows [top, top + rows).

    Height h = a sin(x / p) sin(y / q) + b sin((x + y) / r) over a patterned albedo; the gradient is analytic.
    """
    a, p, q, b, r = 40.0, 180.0, 260.0, 25.0, 900.0
    y = np.arange(top, top + rows, dtype=np.float32)[:, None]
    x = np.arange(size, dtype=np.float32)[None, :]
    dhdx = (a / p) * np.cos(x / p) * np.sin(y / q) + (b / r) * np.cos((x + y) / r)
    dhdy = (a / q) * np.sin(x / p) * np.cos(y / q) + (b / r) * np.cos((x + y) / r)
    normals = np.stack([-dhdx, dhdy, np.ones_like(dhdx)], axis=-1)  # rows grow downward, +y is up
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    pattern = (np.sin(x / 1500) * np.cos(y / 1100) + 1) / 2
    albedo = np.stack([0.35 + 0.4 * pattern, 0.3 + 0.3 * pattern, 0.25 + 0.2 * (1 - pattern)], axis=-1)
    return normals.astype(np.float32), albedo.astype(np.float32)


def generate(folder: Path, size: int, lights: int) -> Path:
    """Write the capture (``lights`` JPEGs of ``size`` x ``size`` and a ``dirs.lp``) unless it is cached.

    Bands of rows are shaded for every light at once into raw files, each then saved as JPEG by libvips as
    it reads the raw rows, so memory stays a band; the raw files are removed.
    """
    import pyvips

    lp = folder / "dirs.lp"
    if lp.is_file():
        return lp
    folder.mkdir(parents=True, exist_ok=True)
    directions = np.asarray(light_directions(lights), np.float32)
    levels = 4095
    to_srgb = np.rint(np.where(np.arange(levels + 1) / levels <= 0.0031308, 12.92 * np.arange(levels + 1) / levels,
                               1.055 * (np.arange(levels + 1) / levels) ** (1 / 2.4) - 0.055) * 255).astype(np.int16)
    rng = np.random.default_rng(7)
    noise = rng.integers(-2, 3, size=(lights, 509, 509, 3), dtype=np.int16)  # sensor noise, +-2 levels
    raws = [open(folder / f".light{i:02d}.raw", "wb") for i in range(lights)]
    try:
        for top in range(0, size, GENERATE_ROWS):
            rows = min(GENERATE_ROWS, size - top)
            normals, albedo = relief_band(top, rows, size)
            ys = np.arange(top, top + rows) % 509
            xs = np.arange(size) % 509
            for index, raw in enumerate(raws):
                shade = np.maximum(normals @ directions[index], 0)[..., None]
                linear = np.clip(albedo * shade, 0, 1)
                texels = to_srgb[np.rint(linear * levels).astype(np.int16)] + noise[index][ys][:, xs]
                raw.write(np.clip(texels, 0, 255).astype(np.uint8).tobytes())
    finally:
        for raw in raws:
            raw.close()
    lines = [str(lights)]
    for index, (lx, ly, lz) in enumerate(directions):
        name = f"light{index:02d}.jpg"
        raw = folder / f".light{index:02d}.raw"
        image = pyvips.Image.rawload(str(raw), size, size, 3).copy(interpretation="srgb")
        image.jpegsave(str(folder / f".{name}.tmp"), Q=90, strip=True)
        os.replace(folder / f".{name}.tmp", folder / name)
        raw.unlink()
        lines.append(f"{name} {lx:.6f} {ly:.6f} {lz:.6f}")
        print(f"generated {name}", file=sys.stderr)
    (folder / ".dirs.lp.tmp").write_text("\n".join(lines) + "\n")
    os.replace(folder / ".dirs.lp.tmp", lp)
    return lp


def run(command: list[str]) -> dict:
    """Wall seconds, CPU seconds and peak resident set of ``command`` as a fresh process (``wait4``); raises on failure."""
    result = timed(command)
    return {"seconds": round(result["seconds"], 2), "cpuSeconds": round(result["cpu_seconds"], 2),
            "peakRssMiB": round(result["peak_rss_bytes"] / 2**20, 1), "output": result["output"].strip()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=16000, help="side of the square capture in pixels (default 16000)")
    parser.add_argument("--lights", type=int, default=16, help="number of lights (default 16)")
    parser.add_argument("--models", default="ptm", help="models to encode (default ptm)")
    parser.add_argument("--budget", type=int, default=1024, help="--memory-budget of the encode in MiB (default 1024)")
    parser.add_argument("--work", type=Path, default=CACHE,
                        help="folder for the generated capture (reused) and the encoded file (default build/pyramid_bench)")
    parser.add_argument("--output", type=Path, default=RESULTS / "pyramid_speed.json")
    args = parser.parse_args()
    work = args.work.resolve()
    capture = work / f"capture-{args.size}-{args.lights}"
    lp = generate(capture, args.size, args.lights)
    photos = sorted(str(p) for p in capture.glob("light*.jpg"))
    out = work / "out"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    target = out / "bench.gltf"
    load_before = os.getloadavg()
    floor = run([sys.executable, "-c", DECODE, *photos])
    scml = str(Path(sys.executable).with_name("scml"))
    encode = run([scml, "encode", str(lp), "-o", str(target), "--models", args.models, "--pyramid", "always",
                  "--memory-budget", str(args.budget), "--no-sources"])
    files = [p for p in out.rglob("*") if p.is_file()]
    document = json.loads(target.read_text())
    base_bytes = sum((out / image["uri"]).stat().st_size for image in document.get("images", []))
    result = {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "loadAverage1minBefore": round(load_before[0], 2), "loadAverage1minAfter": round(os.getloadavg()[0], 2)},
        "capture": {"width": args.size, "height": args.size, "lights": args.lights, "format": "JPEG Q90 sRGB",
                    "photoBytes": sum(Path(p).stat().st_size for p in photos)},
        "models": args.models, "memoryBudgetMiB": args.budget,
        "pyramid": document["extensions"]["EXT_scml"]["views"][0]["pyramid"],
        "decodeFloor": floor, "encode": encode,
        "ratio": round(encode["seconds"] / floor["seconds"], 2),
        "cpuRatio": round(encode["cpuSeconds"] / floor["cpuSeconds"], 2),
        "files": len(files), "totalBytes": sum(p.stat().st_size for p in files), "baseLevelBytes": base_bytes,
        "output": str(target.relative_to(ROOT)) if target.is_relative_to(ROOT) else str(target),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("ratio", "files", "totalBytes", "baseLevelBytes")}
                     | {"encodeSeconds": encode["seconds"], "floorSeconds": floor["seconds"],
                        "peakRssMiB": encode["peakRssMiB"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
