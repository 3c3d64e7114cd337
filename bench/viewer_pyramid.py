"""Benchmark: the viewer's first frame of a pyramid view (bytes fetched and time), in headless Chromium.

The file: ``--file PATH`` (a pyramid ``.gltf``, e.g. the encoder benchmark's ``scml encode --pyramid always``
output), or else one generated here: an 8192 x 6144 PTM ``lrgb`` view of a synthetic relief (analytic
coefficients, no fit), tiles of 510 + 1 overlap, base level 11 (2048 x 1536), every level derived by 2 x 2 texel
means as the spec says, written plane by plane (one plane's levels in memory at a time).

``bench/viewer_pyramid.mjs`` opens the viewer page on it 5 times (cold) for each of two scenes (the whole view;
its centre zoomed 8 times) and records, as medians: the first relit frame (the base level, from the material's own textures) with the bytes fetched by then; the frame with every
on-screen tile of the level that fits the canvas drawn, with the bytes and tile requests by then; and, in the same
run, the floor: fetching the same base images and tiles and decoding them with the browser's decoder, nothing else.
Writes ``bench/results/viewer_pyramid.json`` (or ``--output``), with the file's name, count and bytes.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from viewer_bench import add_output_argument, run_browser_half, write_record

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

WIDTH, HEIGHT = 8192, 6144
TILE_SIZE, OVERLAP = 510, 1
BAND = 512  # rows generated at a time
# Quantisation of the three planes: (a0, a1, a2), (a3, a4, a5), (R, G, B).
PLANES = [([0, 1, 2], [-0.5, -0.5, -0.1], [0.5, 0.5, 0.2]), ([3, 4, 5], [-1.0, -1.0, 0.0], [2.0, 2.0, 1.0]),
          ([6, 7, 8], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])]


def relief_coefficients(top: int, rows: int) -> np.ndarray:
    """PTM lrgb coefficients (rows x WIDTH x 9, float32) of a Lambertian relief: L = n.l with the light's z taken as
    1 - (lu^2 + lv^2) / 2, i.e. a0 = a1 = -nz / 2, a3 = nx, a4 = ny, a5 = nz, a2 a faint pattern; RGB a patterned
    albedo."""
    y = np.arange(top, top + rows, dtype=np.float32)[:, None]
    x = np.arange(WIDTH, dtype=np.float32)[None, :]
    a, p, q, b, r = 40.0, 180.0, 260.0, 25.0, 900.0
    dhdx = (a / p) * np.cos(x / p) * np.sin(y / q) + (b / r) * np.cos((x + y) / r)
    dhdy = (a / q) * np.sin(x / p) * np.cos(y / q) + (b / r) * np.cos((x + y) / r)
    length = np.sqrt(dhdx ** 2 + dhdy ** 2 + 1)
    nx, ny, nz = -dhdx / length, dhdy / length, 1 / length
    pattern = (np.sin(x / 1500) * np.cos(y / 1100) + 1) / 2
    out = np.empty((rows, WIDTH, 9), np.float32)
    out[..., 0] = out[..., 1] = -nz / 2
    out[..., 2] = 0.1 * np.sin(x / 37) * np.cos(y / 53)
    out[..., 3], out[..., 4], out[..., 5] = nx, ny, nz
    out[..., 6], out[..., 7], out[..., 8] = 0.35 + 0.4 * pattern, 0.3 + 0.3 * pattern, 0.25 + 0.2 * (1 - pattern)
    return out


def halve(texels: np.ndarray) -> np.ndarray:
    """The next coarser level of 8-bit texels: the mean of the 1, 2 or 4 finer texels, nearest texel, ties up."""
    height, width = texels.shape[:2]
    sums = np.zeros(((height + 1) // 2, (width + 1) // 2, texels.shape[2]), np.uint16)
    counts = np.zeros(sums.shape[:2] + (1,), np.uint16)
    for dy in (0, 1):
        for dx in (0, 1):
            part = texels[dy::2, dx::2]
            sums[:part.shape[0], :part.shape[1]] += part
            counts[:part.shape[0], :part.shape[1]] += 1
    return ((2 * sums + counts) // (2 * counts)).astype(np.uint8)


def build(folder: Path) -> Path:
    """Write the generated pyramid file into ``folder``; returns the .gltf path."""
    from gltf_builder import Builder
    from pyramid_example import dzi, level_sizes, tile_rectangles
    from scml.imageio import encode_png

    sizes = level_sizes(WIDTH, HEIGHT)
    base_level = max(level for level, (w, h) in enumerate(sizes) if max(w, h) <= 2048)
    builder = Builder("pyramid")
    planes, base_textures = [], []
    for index, (coefficients, offset, scale) in enumerate(PLANES):
        full = np.empty((HEIGHT, WIDTH, 3), np.uint8)
        for top in range(0, HEIGHT, BAND):
            values = relief_coefficients(top, min(BAND, HEIGHT - top))[..., coefficients]
            full[top:top + values.shape[0]] = np.clip(np.floor((values - offset) / scale * 255 + 0.5), 0, 255)
        uri = f"pyramid/v0-ptm-{index}"
        (folder / f"{uri}.dzi").parent.mkdir(parents=True, exist_ok=True)
        (folder / f"{uri}.dzi").write_bytes(dzi(WIDTH, HEIGHT, TILE_SIZE, OVERLAP, "png"))
        texels = full
        for level in range(len(sizes) - 1, -1, -1):
            target = folder / f"{uri}_files" / str(level)
            target.mkdir(parents=True, exist_ok=True)
            for column, row, x0, y0, x1, y1 in tile_rectangles(texels.shape[1], texels.shape[0], TILE_SIZE, OVERLAP):
                (target / f"{column}_{row}.png").write_bytes(encode_png(texels[y0:y1, x0:x1]))
            if level == base_level:
                base_textures.append(builder.image(texels))
            if level:
                texels = halve(texels)
        planes.append({"texture": {"index": base_textures[-1]}, "coefficients": coefficients, "offset": offset,
                       "scale": scale, "pyramid": {"uri": uri}})
        del full, texels
    model = {"id": "ptm", "type": "ptm", "colorModel": "lrgb", "signal": "linear", "planes": planes}
    builder.add_view(WIDTH, HEIGHT, {"models": [model]}, base_color=base_textures[2],
                     pyramid={"tileSize": TILE_SIZE, "overlap": OVERLAP, "baseLevel": base_level})
    return builder.write(folder)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path, help="a pyramid .gltf to measure instead of the generated one")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="generate into DIR and keep it (reused when present)")
    add_output_argument(parser, "viewer_pyramid")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="scml-viewer-pyramid-") as temporary:
        if arguments.file:
            gltf = arguments.file.resolve()
        else:
            folder = arguments.keep.resolve() if arguments.keep else Path(temporary)
            gltf = folder / "pyramid.gltf"
            if not gltf.exists():
                folder.mkdir(parents=True, exist_ok=True)
                gltf = build(folder)
        files = [p for p in gltf.parent.rglob("*") if p.is_file()]
        record = run_browser_half("viewer_pyramid.mjs", str(gltf.parent), gltf.name)
        record["file_count"] = len(files)
        record["file_bytes"] = sum(p.stat().st_size for p in files)
    write_record("viewer_pyramid", arguments.output, record=record)
    print(f"{record['file']}: {record['file_count']} files, {record['file_bytes'] / 1e6:.1f} MB")
    print(f"{'scene':24s} {'first frame':>12s} {'MB by then':>10s} {'level':>5s} {'tiles':>5s} {'requests':>8s} "
          f"{'all drawn':>10s} {'MB':>6s} {'floor':>8s}")
    for r in record["scenes"]:
        print(f"{r['query'] or 'whole view':24s} {r['first_frame_ms']:9d} ms {r['first_frame_bytes'] / 1e6:10.2f} "
              f"{str(r['level']):>5s} {r['tiles_drawn']:5d} {r['tile_requests']:8d} {r['tiles_ms']:7d} ms "
              f"{r['tiles_bytes'] / 1e6:6.2f} {r['floor_ms']:5d} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
