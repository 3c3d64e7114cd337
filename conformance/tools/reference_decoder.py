"""The suite's own, independent evaluation of EXT_scml models, written from the specification's formulas.

It shares no code with the reference implementation in ``reference/``: the
expected images of the decoder cases come from here, so that a decoder is
checked against the specification, not against another decoder.

evaluate(gltf_path, light) -> H×W×3 float64, the model output of view 0's
first model in its signal space, clamped to [0, 1].
"""
from __future__ import annotations

import base64
import io
import json
import math
from pathlib import Path

import numpy as np
import png
from PIL import Image


def _image(gltf: dict, folder: Path, texture: int) -> np.ndarray:
    source = gltf["images"][gltf["textures"][texture]["source"]]
    uri = source["uri"]
    data = base64.b64decode(uri.split(",", 1)[1]) if uri.startswith("data:") else (folder / uri).read_bytes()
    if data[:8] == b"\x89PNG\r\n\x1a\n" and data[24] == 16:  # PNG bit depth in IHDR
        width, height, rows, info = png.Reader(bytes=data).read_flat()
        return np.asarray(rows, np.float64).reshape(height, width, info["planes"])
    pixels = np.asarray(Image.open(io.BytesIO(data)), np.float64)
    return pixels[:, :, None] if pixels.ndim == 2 else pixels


def _vector(gltf, folder, model) -> np.ndarray:
    planes = model["planes"]
    size = max(max(p["coefficients"]) for p in planes) + 1
    out = None
    for plane in planes:
        texels = _image(gltf, folder, plane["texture"]["index"])
        levels = 2 ** plane.get("bitDepth", 8) - 1
        if out is None:
            out = np.zeros(texels.shape[:2] + (size,))
        for channel, index in enumerate(plane["coefficients"]):
            out[..., index] = plane["offset"][channel] + plane["scale"][channel] * texels[..., channel] / levels
    return out


def ptm_terms(l):
    lu, lv = l[0], l[1]
    return np.array([lu * lu, lv * lv, lu * lv, lu, lv, 1.0])


def hsh_terms(l, n):
    c = max(l[2], math.cos(1.52))
    phi = math.atan2(l[1], l[0]) % (2 * math.pi)
    s = math.sqrt(max(c - c * c, 0.0))
    p = math.pi
    table = [1 / math.sqrt(2 * p), math.sqrt(6 / p) * math.cos(phi) * s, math.sqrt(3 / (2 * p)) * (2 * c - 1),
             math.sqrt(6 / p) * s * math.sin(phi), math.sqrt(30 / p) * math.cos(2 * phi) * (c * c - c),
             math.sqrt(30 / p) * math.cos(phi) * (2 * c - 1) * s, math.sqrt(5 / (2 * p)) * (6 * c * c - 6 * c + 1),
             math.sqrt(30 / p) * (2 * c - 1) * s * math.sin(phi), math.sqrt(30 / p) * (c * c - c) * math.sin(2 * phi),
             2 * math.sqrt(35 / p) * math.cos(3 * phi) * (c - c * c) ** 1.5,
             math.sqrt(210 / p) * math.cos(2 * phi) * (2 * c - 1) * (c * c - c),
             2 * math.sqrt(21 / p) * math.cos(phi) * s * (5 * c * c - 5 * c + 1),
             math.sqrt(7 / (2 * p)) * (20 * c ** 3 - 30 * c * c + 12 * c - 1),
             2 * math.sqrt(21 / p) * s * (5 * c * c - 5 * c + 1) * math.sin(phi),
             math.sqrt(210 / p) * (2 * c - 1) * (c * c - c) * math.sin(2 * phi),
             2 * math.sqrt(35 / p) * (c - c * c) ** 1.5 * math.sin(3 * phi)]
    return np.array(table[:n])


def grid_weights(l, resolution):
    """Bilinear grid weights of SCML-BLN-1: the octahedral grid position, then the four surrounding nodes."""
    r = resolution
    s = abs(l[0]) + abs(l[1]) + abs(l[2])
    x = ((l[0] + l[1]) / s + 1) / 2 * (r - 1)
    y = ((l[1] - l[0]) / s + 1) / 2 * (r - 1)
    i = int(min(r - 2, max(0, np.floor(x))))
    j = int(min(r - 2, max(0, np.floor(y))))
    dx, dy = x - i, y - j
    w = np.zeros(r * r)
    for a, b, weight in ((i, j, (1 - dx) * (1 - dy)), (i + 1, j, dx * (1 - dy)), (i, j + 1, (1 - dx) * dy), (i + 1, j + 1, dx * dy)):
        w[a + b * r] += weight
    return w


def rbf_weights(l, centres, sigma, cutoff):
    d2 = np.sum((centres - l) ** 2, axis=1)
    u = np.exp(-d2 / sigma ** 2)
    if u.sum() == 0:
        w = np.zeros(len(centres))
    else:
        w = u / u.sum()
        w = np.where(w > cutoff, w, 0.0)
    if w.sum() == 0:
        w = np.zeros(len(centres))
        w[int(np.argmin(d2))] = 1.0
        return w
    return w / w.sum()


def srgb_eotf(v):
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


SUPPORTED = {"ptm": ("colorModel", ("rgb", "lrgb")), "hsh": ("order", (1, 2, 3)), "rbf": ("colorModel", ("rgb", "ycc", "ycocg")),
             "bilinear": ("colorModel", ("rgb", "ycc", "ycocg")),
             "lambertian": ("signal", ("linear",))}


def _supported(model: dict) -> bool:
    if model.get("type") not in SUPPORTED:
        return False
    key, values = SUPPORTED[model["type"]]
    default = {"colorModel": "rgb", "signal": "srgb"}.get(key)
    return model.get(key, default) in values


def evaluate(path, light) -> np.ndarray:
    """Output of the model a decoder must choose (SCML-COMPAT-4) for view 0, tiles assembled."""
    path = Path(path)
    gltf = json.loads(path.read_text())
    root = gltf["extensions"]["EXT_scml"]
    view = root["views"][0]
    tiles = view.get("tiles") or [{"x": 0, "y": 0, "width": view["width"], "height": view["height"], "material": view["material"]}]
    out = np.zeros((view["height"], view["width"], 3))
    for tile in tiles:
        extension = gltf["materials"][tile["material"]]["extensions"]["EXT_scml"]
        models = [m for m in extension["models"] if _supported(m)]
        preferred = root.get("viewer", {}).get("model")
        model = next((m for m in models if m["id"] == preferred), models[0])
        values = _evaluate_model(gltf, root, view, extension, model, path, light)
        out[tile["y"]:tile["y"] + tile["height"], tile["x"]:tile["x"] + tile["width"], :values.shape[-1]] = values
    return out


def _evaluate_model(gltf, root, view, extension, model, path, light) -> np.ndarray:
    l = np.asarray(light, np.float64)
    l = l / np.linalg.norm(l)
    channels = (root.get("bands") or [{"channels": 3}])[model.get("band", 0)].get("channels", 3)
    kind = model["type"]
    if kind == "ptm":
        a = _vector(gltf, path.parent, model)
        basis = ptm_terms(l)
        if model["colorModel"] == "rgb":
            out = np.stack([a[..., 6 * c:6 * c + 6] @ basis for c in range(channels)], -1)
        else:
            out = a[..., 6:9] * (a[..., :6] @ basis)[..., None]
    elif kind == "hsh":
        n = (model["order"] + 1) ** 2
        a = _vector(gltf, path.parent, model)
        basis = hsh_terms(l, n)
        out = np.stack([a[..., n * c:n * c + n] @ basis for c in range(channels)], -1)
    elif kind in ("rbf", "bilinear"):
        a = _vector(gltf, path.parent, model)
        if kind == "rbf":
            lights = root["acquisitions"][view["acquisition"]]["lights"]
            chosen = model.get("lights", list(range(len(lights))))
            centres = np.array([lights[i]["direction"] for i in chosen], np.float64)
            centres /= np.linalg.norm(centres, axis=1, keepdims=True)
            w = rbf_weights(l, centres, model["sigma"], model.get("cutoff", 0.001))
        else:
            w = grid_weights(l, model["resolution"])
        basis = np.asarray(model["basis"], np.float64)
        n = len(w)
        if model.get("colorModel", "rgb") == "rgb":
            k = model["components"][0]
            rows = basis.reshape(k + 1, n, 3)
            blended = np.einsum("i,pic->pc", w, rows)
            out = blended[0] + a[..., :k] @ blended[1:]
        else:
            offset, q = 0, 0
            ycc = []
            for k in model["components"]:
                rows = basis[offset:offset + (k + 1) * n].reshape(k + 1, n)
                blended = rows @ w
                ycc.append(blended[0] + a[..., q:q + k] @ blended[1:])
                offset += (k + 1) * n
                q += k
            if model.get("colorModel") == "ycocg":
                y, co, cg = ycc
                out = np.stack([y + co / 2 - cg / 2, y + cg / 2, y - co / 2 - cg / 2], -1)
            else:
                y, cb, cr = ycc
                out = np.stack([y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb], -1)
    elif kind == "lambertian":
        maps = extension["maps"]
        normal_map, albedo_map = maps[model["normalMap"]], maps[model["albedoMap"]]
        n = _map(gltf, path.parent, normal_map, -1.0, 2.0)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        rho = _map(gltf, path.parent, albedo_map, 0.0, 1.0)
        if albedo_map.get("transfer", "srgb") == "srgb":
            rho = srgb_eotf(np.clip(rho, 0, 1))
        out = rho * np.clip(n @ l, 0, None)[..., None]
    else:
        raise ValueError(f"unknown model type {kind}")
    return np.clip(out, 0.0, 1.0)


def _map(gltf, folder, entry, default_offset, default_scale):
    texels = _image(gltf, folder, entry["texture"]["index"])
    levels = 2 ** entry.get("bitDepth", 8) - 1
    channels = texels.shape[-1]
    offset = np.asarray(entry.get("offset", [default_offset] * channels))
    scale = np.asarray(entry.get("scale", [default_scale] * channels))
    return offset + scale * texels / levels
