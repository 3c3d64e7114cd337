"""Independent decoders of the legacy formats, written for the tests from legacy-formats.md and the viewers' formulas.

Nothing here imports ``scml``: the importer is checked against these.
"""
from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
from PIL import Image

SQRT = math.sqrt
PI = math.pi


def hsh(light, n):
    """RTIViewer's hemispherical harmonics H_0..H_{n-1} (n = 4, 9, 16) at a unit light (no θ clamp)."""
    x, y, z = light
    phi = math.atan2(y, x) % (2 * PI)
    c = z
    s = SQRT(max(c - c * c, 0.0))
    h = [1 / SQRT(2 * PI), SQRT(6 / PI) * math.cos(phi) * s, SQRT(3 / (2 * PI)) * (2 * c - 1),
         SQRT(6 / PI) * s * math.sin(phi),
         SQRT(30 / PI) * math.cos(2 * phi) * (c * c - c), SQRT(30 / PI) * math.cos(phi) * (2 * c - 1) * s,
         SQRT(5 / (2 * PI)) * (6 * c * c - 6 * c + 1), SQRT(30 / PI) * (2 * c - 1) * s * math.sin(phi),
         SQRT(30 / PI) * (c * c - c) * math.sin(2 * phi),
         2 * SQRT(35 / PI) * math.cos(3 * phi) * (c - c * c) ** 1.5,
         SQRT(210 / PI) * math.cos(2 * phi) * (2 * c - 1) * (c * c - c),
         2 * SQRT(21 / PI) * math.cos(phi) * s * (5 * c * c - 5 * c + 1),
         SQRT(7 / (2 * PI)) * (20 * c ** 3 - 30 * c * c + 12 * c - 1),
         2 * SQRT(21 / PI) * s * (5 * c * c - 5 * c + 1) * math.sin(phi),
         SQRT(210 / PI) * (2 * c - 1) * (c * c - c) * math.sin(2 * phi),
         2 * SQRT(35 / PI) * (c - c * c) ** 1.5 * math.sin(3 * phi)]
    return np.array(h[:n])


def _image(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), np.float64)


def relight_planes(folder: Path, info: dict) -> list:
    """Every plane of a Relight folder at full resolution (plain images, DeepZoom or tarzoom), as floats 0-255."""
    count = math.ceil((info.get("nplanes") or sum(info.get("yccplanes", [0]))) / 3)
    suffix = "png" if info.get("format") == "png" else "jpg"
    w, h = info["width"], info["height"]
    if (folder / f"plane_0.{suffix}").exists():
        return [_image((folder / f"plane_{j}.{suffix}").read_bytes()) for j in range(count)]
    if (folder / "plane_0.dzi").exists():
        planes = []
        for j in range(count):
            files = folder / f"plane_{j}_files"
            level = files / str(max(int(p.name) for p in files.iterdir()))
            tile = int(re.search(r'TileSize="(\d+)"', (folder / f"plane_{j}.dzi").read_text()).group(1))
            rows = []
            for r in range(math.ceil(h / tile)):
                rows.append(np.concatenate([_image((level / f"{c}_{r}.{suffix}").read_bytes())
                                            for c in range(math.ceil(w / tile))], axis=1))
            planes.append(np.concatenate(rows, axis=0)[:h, :w])
        return planes
    interleaved = (folder / "planes.tzi").exists()
    planes = []
    for j in range(count):
        index = json.loads((folder / ("planes.tzi" if interleaved else f"plane_{j}.tzi")).read_text())
        blob = (folder / ("planes.tzb" if interleaved else f"plane_{j}.tzb")).read_bytes()
        stride = index.get("stride", 1) if interleaved else 1
        tile = index["tilesize"]
        columns, rows_count = math.ceil(w / tile), math.ceil(h / tile)
        first = (len(index["offsets"]) - 1) // stride - columns * rows_count  # the finest level comes last
        rows = []
        for r in range(rows_count):
            tiles = []
            for c in range(columns):
                k = (first + r * columns + c) * stride + (j if interleaved else 0)
                tiles.append(_image(blob[index["offsets"][k]:index["offsets"][k + 1]]))
            rows.append(np.concatenate(tiles, axis=1))
        planes.append(np.concatenate(rows, axis=0)[:h, :w])
    return planes


def relight_render(folder: Path, light) -> np.ndarray:
    """A Relight folder relit at ``light`` by Relight's viewer formulas (OpenLIME's shader), clamped to [0, 1]."""
    folder = Path(folder)
    info = json.loads((folder / "info.json").read_text())
    material = info["materials"][0]
    planes = relight_planes(folder, info)
    stack = np.concatenate(planes, axis=-1)
    n = info.get("nplanes") or sum(info["yccplanes"])
    coefficient = (stack[..., :n] / 255.0 - np.array(material["bias"])) * np.array(material["scale"])
    x, y, z = light
    kind, space = info["type"], info["colorspace"]
    if kind == "ptm":
        w = [1.0, x, y, x * x, x * y, y * y]
        if space == "lrgb":
            lum = sum(w[k] * coefficient[..., 3 + k] for k in range(6))
            out = lum[..., None] * coefficient[..., 0:3]
        else:
            out = sum(w[j] * coefficient[..., 3 * j:3 * j + 3] for j in range(6))
    elif kind == "hsh":
        w = hsh(light, n // 3)
        out = sum(w[j] * coefficient[..., 3 * j:3 * j + 3] for j in range(n // 3))
    else:
        raw = np.frombuffer((folder / "materials.bin").read_bytes(), np.uint8) if "basis" not in info \
            else np.array(info["basis"], np.uint8)
        if kind == "rbf":
            lights = np.array(info["lights"]).reshape(-1, 3)
            weights = np.exp(-np.sum((lights - np.array(light)) ** 2, axis=1) / info["sigma"] ** 2)
            weights /= weights.sum()
            weights = np.where(weights > 0.001, weights, 0.0)
            weights /= weights.sum()
        else:  # OpenLIME's BLN: the light rotated 45° on the octahedral map, four grid samples
            r = info["resolution"]
            s = abs(x) + abs(y) + abs(z)
            gx, gy = ((x + y) / s + 1) / 2 * (r - 1), ((y - x) / s + 1) / 2 * (r - 1)
            sx, sy = min(r - 2, max(0, math.floor(gx))), min(r - 2, max(0, math.floor(gy)))
            dx, dy = gx - sx, gy - sy
            weights = np.zeros(r * r)
            weights[sx + sy * r] += (1 - dx) * (1 - dy)
            weights[sx + 1 + sy * r] += dx * (1 - dy)
            weights[sx + (sy + 1) * r] += (1 - dx) * dy
            weights[sx + 1 + (sy + 1) * r] += dx * dy
        basis = raw.reshape(n + 1, len(weights), 3).astype(np.float64)
        basis[0] /= 255.0
        basis[1:] = (basis[1:] - 127) / np.array(material["range"])[:, None, None]
        lw = np.einsum("l,plk->pk", weights, basis)  # (n + 1) × 3
        if space == "mrgb":
            out = lw[0] + coefficient @ lw[1:]
        else:
            chroma = info["yccplanes"][1]
            ycc = np.broadcast_to(lw[0], coefficient.shape[:2] + (3,)).copy()
            for j in range(math.ceil(n / 3)):
                for c in range(3):
                    p = 3 * j + c
                    if p >= n:
                        continue
                    if j < chroma:
                        ycc[..., c] += lw[p + 1, c] * coefficient[..., p]
                    else:
                        ycc[..., 0] += lw[p + 1, 0] * coefficient[..., p]
            yy, co, cg = ycc[..., 0], ycc[..., 1], ycc[..., 2]
            b = yy - cg / 2 - co / 2
            out = np.stack([b + co, yy + cg / 2, b], -1)
    return np.clip(out, 0, 1)


def rti_render(path: Path, light) -> np.ndarray:
    """An .rti file relit: per-pixel R, G, B blocks of bytes, value = byte/255 · scale + bias, rows top first."""
    data = Path(path).read_bytes()
    lines, position = [], 0
    while len(lines) < 3:
        end = data.index(b"\n", position)
        text = data[position:end].decode().strip()
        position = end + 1
        if not text.startswith("#"):
            lines.append(text)
    rti_type = int(lines[0])
    width, height, _ = map(int, lines[1].split())
    terms = int(lines[2].split()[0])
    scale = np.frombuffer(data, "<f4", terms, position)
    bias = np.frombuffer(data, "<f4", terms, position + 4 * terms)
    texels = np.frombuffer(data, np.uint8, width * height * 3 * terms, position + 8 * terms).reshape(height, width, 3, terms)
    values = texels / 255.0 * scale + bias
    if rti_type == 1:
        x, y = light[0], light[1]
        w = np.array([x * x, y * y, x * y, x, y, 1.0])
    else:
        w = hsh(light, terms)
    return np.clip(values @ w, 0, 1)


def webrti_render(folder: Path, light) -> np.ndarray:
    """A WebRTIViewer folder relit from its finest tiles (one-pixel border, y-up boxes)."""
    import xml.etree.ElementTree as ElementTree
    root = ElementTree.fromstring((Path(folder) / "info.xml").read_bytes())
    kind = root.find("Content").get("type")
    size = root.find("Content/Size")
    width, height, n = int(size.get("width")), int(size.get("height")), int(size.get("coefficients"))
    scale = np.array(root.findtext("Content/Scale").split(), float)[:n]
    bias = np.array(root.findtext("Content/Bias").split(), float)[:n]
    lines = root.findtext("Tree").strip().splitlines()
    tile = int(lines[1])
    nodes = [list(map(float, line.split())) for line in lines[4:]]
    leaves = [v for v in nodes if all(c < 0 for c in v[2:6])]
    smallest = min(v[-3] - v[-6] for v in leaves)
    layers = {"LRGB_PTM": 3, "RGB_PTM": 6}.get(kind, n)
    planes = np.zeros((layers, height, width, 3))
    for v in leaves:
        if v[-3] - v[-6] > smallest + 1e-9:
            continue
        x0, top = round(v[-6] * width), round((1 - v[-2]) * height)
        for k in range(layers):
            planes[k, top:top + tile, x0:x0 + tile] = _image((Path(folder) / f"{int(v[0])}_{k + 1}.jpg").read_bytes())[1:-1, 1:-1]
    x, y = light[0], light[1]
    if kind == "LRGB_PTM":
        a = (np.concatenate([planes[0], planes[1]], -1) - bias) * scale
        lum = a @ np.array([x * x, y * y, x * y, x, y, 1.0]) / 255.0
        return np.clip(planes[2] / 255.0 * lum[..., None], 0, 1)
    if kind == "RGB_PTM":
        a = (np.stack(list(planes), -1) - bias) * scale  # H×W×3×6
        return np.clip(a @ np.array([x * x, y * y, x * y, x, y, 1.0]) / 255.0, 0, 1)
    values = np.stack(list(planes), -1) / 255.0 * bias + scale  # the <Scale> list holds the RTI bias
    return np.clip(values @ hsh(light, n), 0, 1)
