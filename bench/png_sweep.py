"""Sweep: bytes against CPU seconds for deflate levels and PNG row filters, on the coefficient planes of real files.

Reads the planes (the PNG images a model's ``planes`` name) of each ``.glb``
given, decodes them (PNG is lossless: these are the texels the encoder
deflated) and deflates them again with libdeflate at each level and with
each row filter, and with zlib-ng's run-length and Huffman-only strategies
(levels "rle" and "huffman"; the encoder's planes take "huffman" after the
Paeth filter), one thread, timing CPU seconds
(``time.thread_time``) for the filter and the deflate apart.  Prints one table per file and writes the
records to ``--output`` (JSON).

Usage: ``python bench/png_sweep.py FILE.glb [FILE.glb ...] [--levels 1-12] [--filters up,paeth,...]
[--filter-levels 1,2,6]``.
"""
from __future__ import annotations

import argparse
import io
import json
import struct
import time
from pathlib import Path

import deflate
import numpy as np
from PIL import Image

FILTERS = ("none", "sub", "up", "average", "paeth", "adaptive")


def planes_of(path: Path) -> list[np.ndarray]:
    """The decoded coefficient planes of a GLB file: H×W×C uint8/uint16 arrays."""
    data = path.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    document = json.loads(data[20:20 + length])
    binary = data[20 + length + 8:]
    textures = set()
    for material in document.get("materials", []):
        for model in material.get("extensions", {}).get("EXT_scml", {}).get("models", []):
            textures.update(plane["texture"]["index"] for plane in model.get("planes", []))
    planes = []
    for index in sorted(textures):
        image = document["images"][document["textures"][index]["source"]]
        view = document["bufferViews"][image["bufferView"]]
        start = view.get("byteOffset", 0)
        with Image.open(io.BytesIO(binary[start:start + view["byteLength"]])) as decoded:
            planes.append(np.asarray(decoded))
    return planes


def filtered(pixels: np.ndarray, kind: str) -> np.ndarray:
    """The PNG filtered scanlines (filter byte first) of ``pixels`` with one filter for every row, or the
    ``adaptive`` choice per row (the smallest sum of absolute signed differences, the PNG book's heuristic)."""
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    step = pixels.shape[2] * pixels.dtype.itemsize
    rows = np.ascontiguousarray(pixels.astype(">u2") if pixels.dtype == np.uint16 else pixels)
    flat = np.ascontiguousarray(rows.reshape(rows.shape[0], -1).view(np.uint8))
    if kind == "up":  # the encoder's filter
        from scml.imageio import _filter_up
        return _filter_up(flat)
    if kind == "paeth":  # the encoder's compiled filter
        from scml.gltf._png_filter_kernel import paeth_filter
        out = np.empty((flat.shape[0], flat.shape[1] + 1), np.uint8)
        paeth_filter(flat, step, out)
        return out
    # The rest in numpy (slow: their filter seconds say nothing about a compiled filter's).
    raw = flat.astype(np.int16)
    left = np.zeros_like(raw)
    left[:, step:] = raw[:, :-step]
    up = np.zeros_like(raw)
    up[1:] = raw[:-1]
    upper_left = np.zeros_like(raw)
    upper_left[1:, step:] = raw[:-1, :-step]
    if kind == "adaptive":
        estimate = left + up - upper_left
        to_left, to_up, to_corner = np.abs(estimate - left), np.abs(estimate - up), np.abs(estimate - upper_left)
        predictor = np.where((to_left <= to_up) & (to_left <= to_corner), left, np.where(to_up <= to_corner, up,
                                                                                          upper_left))
    candidates = {
        "none": raw, "sub": raw - left, "up": raw - up, "average": raw - (left + up) // 2,
        "paeth": raw - predictor if kind == "adaptive" else None,
    }
    codes = {"none": 0, "sub": 1, "up": 2, "average": 3, "paeth": 4}
    if kind == "adaptive":
        stack = np.stack([(candidates[name] & 0xFF).astype(np.uint8) for name in codes])
        cost = np.abs(stack.view(np.int8).astype(np.int32)).sum(axis=2)
        choice = np.argmin(cost, axis=0)
        body = stack[choice, np.arange(raw.shape[0])]
    else:
        choice = np.full(raw.shape[0], codes[kind])
        body = (candidates[kind] & 0xFF).astype(np.uint8)
    out = np.empty((raw.shape[0], raw.shape[1] + 1), np.uint8)
    out[:, 0] = choice
    out[:, 1:] = body
    return out


def deflated_bytes(data: memoryview, level) -> int:
    """Bytes of ``data`` deflated in a zlib stream by libdeflate at ``level`` (1-12), or by zlib-ng's run-length or
    Huffman-only strategy for ``level`` "rle" or "huffman" (the strategies of :func:`scml.imageio.encode_png`)."""
    if level in ("rle", "huffman"):
        from scml.imageio import zlib_ng_deflate
        return len(zlib_ng_deflate(data, level))
    return len(deflate.zlib_compress(data, level))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--levels", default="1-12", help="libdeflate levels, e.g. 1-12 or 1,4,6")
    parser.add_argument("--filters", default="up", help=f"comma-separated of {', '.join(FILTERS)}")
    parser.add_argument("--filter-levels", default="6", help="levels at which the other filters are compared")
    parser.add_argument("--output", type=Path, default=Path("bench/results/png_sweep.json"))
    args = parser.parse_args()
    if "-" in args.levels:
        low, high = (int(v) for v in args.levels.split("-"))
        levels = list(range(low, high + 1))
    else:
        levels = [int(v) for v in args.levels.split(",")]
    filters = args.filters.split(",")
    records = []
    args.output.parent.mkdir(parents=True, exist_ok=True)
    for path in args.files:
        planes = planes_of(path)
        megapixels = sum(p.shape[0] * p.shape[1] for p in planes) / 1e6
        print(f"{path.name}: {len(planes)} planes, {megapixels:.1f} MP in all")
        runs = [("up", level) for level in levels] + [("up", "rle"), ("up", "huffman")] + [
            (f, level) for f in filters if f != "up"
            for level in [int(v) for v in args.filter_levels.split(",")] + ["rle", "huffman"]]
        print(f"{'filter':>9} {'level':>5} {'bytes':>12} {'× up 6':>7} {'filter s':>8} {'deflate s':>9}")
        baseline = None
        for kind, level in runs:
            total, filter_cpu, deflate_cpu = 0, 0.0, 0.0
            for plane in planes:
                start = time.thread_time()
                scanlines = filtered(plane, kind)
                middle = time.thread_time()
                total += deflated_bytes(memoryview(scanlines.reshape(-1)), level)
                filter_cpu += middle - start
                deflate_cpu += time.thread_time() - middle
            if kind == "up" and level == 6:
                baseline = total
            ratio = f"{total / baseline:.4f}" if baseline else "-"
            print(f"{kind:>9} {level:>5} {total:>12} {ratio:>7} {filter_cpu:>8.2f} {deflate_cpu:>9.2f}", flush=True)
            records.append({"file": path.name, "planes": len(planes), "megapixels": round(megapixels, 2),
                            "filter": kind, "level": level, "bytes": total, "filter_cpu_s": round(filter_cpu, 3),
                            "deflate_cpu_s": round(deflate_cpu, 3)})
            args.output.write_text(json.dumps(records, indent=1) + "\n")  # after every run: a long sweep can stop
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
