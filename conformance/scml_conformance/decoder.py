"""The suite's own, independent evaluation of EXT_scml files, written from the specification's formulas.

It shares no code with the reference implementation in ``reference/``: the
expected images of the decoder cases come from here, so that a decoder is
checked against the specification, not against another decoder.

Every step a decoder can get wrong is one method of :class:`Decoder`, so
that :mod:`scml_conformance.mutants` can replace exactly one step by a
deliberately wrong one and show that the suite catches it.

Command line (usable as the runner's ``--decoder`` template)::

    python -m scml_conformance.decoder FILE --light=X,Y,Z [--level=L --region=X,Y,W,H] -o OUT.png
"""
from __future__ import annotations

import argparse
import base64
import io
import json
import math
import os
import sys
import tempfile
import urllib.parse
from pathlib import Path

import numpy as np
import png
from PIL import Image

HSH_COS_CLAMP = math.cos(1.52)  # SCML-HSH-2
DEFAULT_CUTOFF = 0.001
SUPPORTED_SIGNALS = ("srgb", "linear")


class DecodeError(Exception):
    """The file or the light cannot be decoded; the message is one line for the user."""


def srgb_oetf(v: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 encoding of linear values in [0, 1] to display values in [0, 1]."""
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def srgb_eotf(v: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding of display values in [0, 1] to linear values in [0, 1] (SCML-MAP-10)."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


class Decoder:
    """Evaluates the model a decoder must choose for view 0 (SCML-COMPAT-4), tiles assembled.

    :meth:`evaluate` returns H×W×C float64 values in [0, 1] in the model's own
    signal space, C = 3, or 1 for a model of a one-channel band (SCML-CONF-10).
    """

    # --- the light -------------------------------------------------------
    def light(self, light) -> np.ndarray:
        """The unit light direction (SCML-MODEL-1); lz ≤ 0 is rejected (SCML-MODEL-6)."""
        l = np.asarray(light, np.float64).reshape(3)
        norm = float(np.linalg.norm(l))
        if not norm > 0 or l[2] <= 0:
            raise DecodeError(f"light {list(map(float, l))} has no positive Z component")
        return l / norm

    # --- images and quantisation ----------------------------------------
    def image_bytes(self, gltf: dict, folder: Path, texture: int) -> bytes:
        source = gltf["images"][gltf["textures"][texture]["source"]]
        uri = source["uri"]
        if uri.startswith("data:"):
            return base64.b64decode(uri.split(",", 1)[1])
        target = (folder / urllib.parse.unquote(uri)).resolve()
        if urllib.parse.urlparse(uri).scheme or not target.is_relative_to(folder.resolve()):
            raise DecodeError(f"refusing to read {uri!r}: not inside the asset's folder")
        return target.read_bytes()

    def texels(self, data: bytes) -> np.ndarray:
        """Integer texels H×W×C of a PNG or JPEG (decoded once per decoder object: a case asks for several lights)."""
        cache = self.__dict__.setdefault("_texel_cache", {})
        if data not in cache:
            cache[data] = self.decode_texels(data)
        return cache[data]

    def decode_texels(self, data: bytes) -> np.ndarray:
        """Integer texels H×W×C of a PNG or JPEG, as the PNG and JPEG specifications decode them."""
        if data[:8] == b"\x89PNG\r\n\x1a\n":
            width, height, rows, info = png.Reader(bytes=data).read_flat()
            return np.asarray(rows, np.float64).reshape(height, width, info["planes"])
        return self.jpeg_texels(data)

    def jpeg_texels(self, data: bytes) -> np.ndarray:
        """JPEG texels (SCML-QUANT-12): JFIF YCbCr → RGB by full-range BT.601; APP14 transform 0 as stored; grey as is."""
        pixels = np.asarray(Image.open(io.BytesIO(data)), np.float64)
        return pixels[:, :, None] if pixels.ndim == 2 else pixels

    def dequantise(self, texels: np.ndarray, offset, scale, bits: int) -> np.ndarray:
        """SCML-QUANT-1: offset + scale · t / (2^b − 1), per channel."""
        return np.asarray(offset, np.float64) + np.asarray(scale, np.float64) * texels / (2 ** bits - 1)

    def plane_texels(self, gltf, folder, plane) -> np.ndarray:
        return self.entry_texels(gltf, folder, plane)

    def entry_texels(self, gltf, folder, entry: dict) -> np.ndarray:
        """The texels of a plane or map: its texture's, or for a pyramid view the requested level's region."""
        request = getattr(self, "_level_request", None)
        if request is not None and "pyramid" in entry:
            view, level, region = request
            texels = self.level_texels(folder, view, entry, level)
            rows, columns = self.region_slices(region, texels.shape[1], texels.shape[0])
            return texels[rows, columns]
        return self.texels(self.image_bytes(gltf, folder, entry["texture"]["index"]))

    # --- pyramids (multiresolution views) --------------------------------
    def max_level(self, width: int, height: int) -> int:
        """SCML-PYR-1: ceil(log2(max(width, height))), DeepZoom's finest level."""
        return (max(width, height) - 1).bit_length()

    def level_size(self, width: int, height: int, level: int) -> tuple[int, int]:
        """SCML-PYR-1: (ceil(W / 2^(maxLevel − l)), ceil(H / 2^(maxLevel − l))) pixels."""
        step = 2 ** (self.max_level(width, height) - level)
        return -(-width // step), -(-height // step)

    def tile_name(self, uri: str, level: int, column: int, row: int, ext: str) -> str:
        """SCML-PYR-7: ``{uri}_files/l/c_r.ext``."""
        return f"{uri}_files/{level}/{column}_{row}.{ext}"

    def tile_origin(self, column: int, row: int, tile_size: int, overlap: int) -> tuple[int, int]:
        """SCML-PYR-5: the level pixel of a tile's first texel, (max(0, cT − O), max(0, rT − O))."""
        return max(0, column * tile_size - overlap), max(0, row * tile_size - overlap)

    def tile_extension(self, folder: Path, pyramid: dict) -> str:
        """``png`` or ``jpg``: from ``mimeType``, else the extension the tiles have (SCML-PYR-7)."""
        mime = pyramid.get("mimeType")
        if mime:
            return {"image/png": "png", "image/jpeg": "jpg"}[mime]
        for ext in ("png", "jpg"):
            if self.asset_path(folder, self.tile_name(pyramid["uri"], 0, 0, 0, ext)).is_file():
                return ext
        raise DecodeError(f"pyramid {pyramid['uri']!r} has no tile 0/0_0.png or 0/0_0.jpg")

    def asset_path(self, folder: Path, uri: str) -> Path:
        target = (folder / urllib.parse.unquote(uri)).resolve()
        if urllib.parse.urlparse(uri).scheme or not target.is_relative_to(folder.resolve()):
            raise DecodeError(f"refusing to read {uri!r}: not inside the asset's folder")
        return target

    def level_texels(self, folder: Path, view: dict, entry: dict, level: int) -> np.ndarray:
        """Integer texels of a whole level of a pyramid image, every pixel from the tile whose core holds it (SCML-PYR-15)."""
        pyramid, geometry = entry["pyramid"], view["pyramid"]
        tile_size, overlap = geometry["tileSize"], geometry["overlap"]
        width, height = self.level_size(view["width"], view["height"], level)
        ext = self.tile_extension(folder, pyramid)
        out = None
        for row in range(-(-height // tile_size)):
            for column in range(-(-width // tile_size)):
                path = self.asset_path(folder, self.tile_name(pyramid["uri"], level, column, row, ext))
                tile = self.texels(path.read_bytes())
                if out is None:
                    out = np.zeros((height, width, tile.shape[-1]))
                self.place_tile(out, tile, column, row, tile_size, overlap)
        return out

    def place_tile(self, out: np.ndarray, tile: np.ndarray, column: int, row: int, tile_size: int, overlap: int) -> None:
        """Copy the core of a tile (the level pixels of column ``column`` and row ``row``) into the level ``out``."""
        height, width = out.shape[:2]
        x0, y0 = self.tile_origin(column, row, tile_size, overlap)
        cx0, cy0 = column * tile_size, row * tile_size
        cx1, cy1 = min(width, cx0 + tile_size), min(height, cy0 + tile_size)
        core = tile[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
        if core.shape[:2] != (cy1 - cy0, cx1 - cx0):
            raise DecodeError(f"tile {column}_{row} is {tile.shape[1]}x{tile.shape[0]}: too small for its core")
        out[cy0:cy1, cx0:cx1] = core

    def region_slices(self, region, width: int, height: int) -> tuple[slice, slice]:
        """SCML-PYR-16: rows y..y+h and columns x..x+w of the level, row 0 at the top."""
        x, y, w, h = region if region is not None else (0, 0, width, height)
        if not (0 <= x and 0 <= y and w > 0 and h > 0 and x + w <= width and y + h <= height):
            raise DecodeError(f"region {x},{y},{w},{h} is not inside the {width}x{height} level")
        return slice(y, y + h), slice(x, x + w)

    def coefficients(self, gltf, folder, model) -> np.ndarray:
        """The H×W×K coefficient vector: channel c of a plane holds entry ``coefficients[c]``."""
        planes = model["planes"]
        size = max(max(p["coefficients"]) for p in planes) + 1
        out = None
        for plane in planes:
            texels = self.plane_texels(gltf, folder, plane)
            values = self.dequantise(texels[..., :len(plane["coefficients"])], plane["offset"], plane["scale"],
                                     plane.get("bitDepth", 8))
            if out is None:
                out = np.zeros(texels.shape[:2] + (size,))
            for channel, index in enumerate(plane["coefficients"]):
                out[..., index] = values[..., channel]
        return out

    # --- bases -----------------------------------------------------------
    def ptm_terms(self, l) -> np.ndarray:
        """SCML-PTM-1: lu², lv², lu·lv, lu, lv, 1 with lu = lx, lv = ly."""
        lu, lv = l[0], l[1]
        return np.array([lu * lu, lv * lv, lu * lv, lu, lv, 1.0])

    def hsh_angles(self, l) -> tuple[float, float]:
        """(c, φ) of SCML-HSH-2: c = max(lz, cos 1.52), φ = atan2(ly, lx) in [0, 2π)."""
        return max(l[2], HSH_COS_CLAMP), math.atan2(l[1], l[0]) % (2 * math.pi)

    def hsh_terms(self, l, n: int) -> np.ndarray:
        """H_0 … H_{n−1} of the specification's table (SCML-HSH-1)."""
        c, phi = self.hsh_angles(l)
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

    def per_channel(self, a: np.ndarray, basis: np.ndarray, channels: int) -> np.ndarray:
        """Output of channel c = Σ_k a[n·c + k] B_k (SCML-PTM-2, SCML-HSH-3)."""
        n = len(basis)
        return np.stack([a[..., n * c:n * c + n] @ basis for c in range(channels)], -1)

    def lrgb(self, a: np.ndarray, basis: np.ndarray) -> np.ndarray:
        """SCML-PTM-3: entry (6 + c) · L(l)."""
        return a[..., 6:9] * (a[..., :6] @ basis)[..., None]

    # --- PCA models ------------------------------------------------------
    def grid_position(self, l, r: int) -> tuple[float, float]:
        """(x, y) of SCML-BLN-1."""
        s = abs(l[0]) + abs(l[1]) + abs(l[2])
        return ((l[0] + l[1]) / s + 1) / 2 * (r - 1), ((l[1] - l[0]) / s + 1) / 2 * (r - 1)

    def node_index(self, a: int, b: int, r: int) -> int:
        return a + b * r

    def grid_weights(self, l, r: int) -> np.ndarray:
        """Bilinear weights over the r² grid nodes (SCML-BLN-1)."""
        x, y = self.grid_position(l, r)
        i = int(min(r - 2, max(0, np.floor(x))))
        j = int(min(r - 2, max(0, np.floor(y))))
        dx, dy = x - i, y - j
        w = np.zeros(r * r)
        for a, b, weight in ((i, j, (1 - dx) * (1 - dy)), (i + 1, j, dx * (1 - dy)), (i, j + 1, (1 - dx) * dy),
                             (i + 1, j + 1, dx * dy)):
            w[self.node_index(a, b, r)] += weight
        return w

    def centre_indices(self, model: dict, count: int) -> list[int]:
        """SCML-RBF-5: ``lights`` in its order, or every light of the acquisition."""
        return list(model.get("lights", range(count)))

    def centres(self, stored: np.ndarray) -> np.ndarray:
        """SCML-RBF-8: kernel-centre directions normalised to unit length."""
        return stored / np.linalg.norm(stored, axis=1, keepdims=True)

    def squared_distances(self, l, centres: np.ndarray) -> np.ndarray:
        """Squared chord distances d_i² between ``l`` and the centres."""
        return np.sum((centres - l) ** 2, axis=1)

    def kernel(self, d2: np.ndarray, sigma: float) -> np.ndarray:
        return np.exp(-d2 / sigma ** 2)

    def cut(self, w: np.ndarray, cutoff: float) -> np.ndarray:
        """Weights above ``cutoff`` kept, the others 0 (SCML-RBF-1)."""
        return np.where(w > cutoff, w, 0.0)

    def renormalise(self, w: np.ndarray) -> np.ndarray:
        return w / w.sum()

    def nearest(self, d2: np.ndarray) -> int:
        """SCML-RBF-2: the smallest d_i, ties to the lowest index."""
        return int(np.argmin(d2))

    def rbf_weights(self, l, centres: np.ndarray, sigma: float, cutoff: float) -> np.ndarray:
        d2 = self.squared_distances(l, centres)
        u = self.kernel(d2, sigma)
        w = self.cut(u / u.sum(), cutoff) if u.sum() > 0 else np.zeros(len(centres))
        if w.sum() == 0:
            return self.fallback_weights(d2)
        return self.renormalise(w)

    def fallback_weights(self, d2: np.ndarray) -> np.ndarray:
        w = np.zeros(len(d2))
        w[self.nearest(d2)] = 1.0
        return w

    def pca_output(self, a: np.ndarray, basis: np.ndarray, w: np.ndarray, model: dict) -> np.ndarray:
        """The output formulas of PCA-RBF (SCML-RBF-9), for RBF and bilinear weights alike."""
        n = len(w)
        color_model = model.get("colorModel", "rgb")
        if color_model == "rgb":
            k = model["components"][0]
            blended = self.blend_rgb(basis, w, k, n)
            return blended[0] + a[..., :k] @ blended[1:]
        offset, q, parts = 0, 0, []
        for k in model["components"]:
            blended = basis[offset:offset + (k + 1) * n].reshape(k + 1, n) @ w
            parts.append(blended[0] + a[..., q:q + k] @ blended[1:])
            offset += (k + 1) * n
            q += k
        return self.ycocg_to_rgb(*parts) if color_model == "ycocg" else self.ycc_to_rgb(*parts)

    def blend_rgb(self, basis: np.ndarray, w: np.ndarray, k: int, n: int) -> np.ndarray:
        """(k + 1)×3 blend of basis[(p · N + i) · 3 + c] with the weights."""
        return np.einsum("i,pic->pc", w, basis.reshape(k + 1, n, 3))

    def ycc_to_rgb(self, y, cb, cr) -> np.ndarray:
        return np.stack([y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb], -1)

    def ycocg_to_rgb(self, y, co, cg) -> np.ndarray:
        return np.stack([y + co / 2 - cg / 2, y + cg / 2, y - co / 2 - cg / 2], -1)

    # --- maps and the Lambertian model -----------------------------------
    def map_values(self, gltf, folder, entry: dict) -> np.ndarray:
        """SCML-MAP-9: offset + scale · t / (2^b − 1), defaults −1/2 for normals and 0/1 otherwise."""
        texels = self.entry_texels(gltf, folder, entry)
        channels = texels.shape[-1]
        default_offset, default_scale = (-1.0, 2.0) if entry["semantic"] == "normal" else (0.0, 1.0)
        offset = entry.get("offset", [default_offset] * channels)
        scale = entry.get("scale", [default_scale] * channels)
        return self.dequantise(texels, offset, scale, entry.get("bitDepth", 8))

    def unit_normals(self, n: np.ndarray) -> np.ndarray:
        """SCML-MAP-1, SCML-LAMB-1: decoded normals renormalised."""
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def linear_albedo(self, rho: np.ndarray, transfer: str) -> np.ndarray:
        """SCML-MAP-3, SCML-MAP-10: clamp to [0, 1], then the sRGB EOTF when ``transfer`` is ``srgb``."""
        return srgb_eotf(np.clip(rho, 0.0, 1.0)) if transfer == "srgb" else rho

    def lambertian(self, gltf, folder, extension, model, l) -> np.ndarray:
        maps = extension["maps"]
        normal_map, albedo_map = maps[model["normalMap"]], maps[model["albedoMap"]]
        n = self.unit_normals(self.map_values(gltf, folder, normal_map))
        rho = self.linear_albedo(self.map_values(gltf, folder, albedo_map), albedo_map.get("transfer", "srgb"))
        return rho * np.clip(n @ l, 0, None)[..., None]

    # --- choosing what to evaluate ---------------------------------------
    def band_channels(self, root: dict, model: dict) -> int | None:
        """SCML-BAND-4, SCML-BAND-5: the channel count of the band the model names (None: no such band)."""
        bands = root.get("bands") or [{"name": "visible", "channels": 3}]
        index = model.get("band", 0)
        return bands[index].get("channels", 3) if isinstance(index, int) and 0 <= index < len(bands) else None

    def supported(self, root: dict, model: dict) -> bool:
        """SCML-COMPAT-1, SCML-COMPAT-2: known type, colour model, order, signal and band."""
        kind = model.get("type")
        if model.get("signal", "srgb") not in SUPPORTED_SIGNALS or self.band_channels(root, model) not in (1, 3):
            return False
        if kind == "ptm":
            return model.get("colorModel") in ("rgb", "lrgb")
        if kind == "hsh":
            return model.get("order") in (1, 2, 3)
        if kind in ("rbf", "bilinear"):
            return model.get("colorModel", "rgb") in ("rgb", "ycc", "ycocg")
        if kind == "lambertian":
            return model.get("signal", "srgb") == "linear"
        return False

    def view_material(self, gltf: dict, view: dict, tile: dict | None) -> dict:
        """SCML-VIEW-3: the material the view (or the tile) names."""
        return gltf["materials"][(tile or view)["material"]]

    def choose(self, root: dict, models: list) -> dict | None:
        """SCML-COMPAT-4, SCML-COMPAT-8: ``viewer.model`` when this view has it, else the first supported model."""
        supported = [m for m in models if self.supported(root, m)]
        preferred = root.get("viewer", {}).get("model")
        return next((m for m in supported if m.get("id") == preferred), supported[0] if supported else None)

    def tile_rectangles(self, view: dict) -> list[dict]:
        return view.get("tiles") or [{"x": 0, "y": 0, "width": view["width"], "height": view["height"],
                                      "material": view["material"]}]

    def place(self, out: np.ndarray, tile: dict, values: np.ndarray) -> None:
        """SCML-TILE-4: a tile's pixels at its rectangle of the view."""
        out[tile["y"]:tile["y"] + tile["height"], tile["x"]:tile["x"] + tile["width"], :] = values

    def output_channels(self, channels: int) -> int:
        """SCML-CONF-10: one output channel for a one-channel band, else three."""
        return channels

    def clamp(self, values: np.ndarray) -> np.ndarray:
        """SCML-MODEL-3."""
        return np.clip(values, 0.0, 1.0)

    def in_signal_space(self, values: np.ndarray, signal: str) -> np.ndarray:
        """SCML-MODEL-2, SCML-CONF-3: the output stays in the model's own signal space (no OETF for ``linear``)."""
        return values

    def fallback(self, gltf, folder, material: dict, height: int, width: int) -> np.ndarray:
        """SCML-COMPAT-7: the core base colour, sRGB-encoded: OETF(factor · EOTF(texel)), alpha dropped."""
        pbr = material.get("pbrMetallicRoughness", {})
        factor = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])[:3], np.float64)
        if "baseColorTexture" in pbr:
            data = self.image_bytes(gltf, folder, pbr["baseColorTexture"]["index"])
            colour = self.texels(data)[..., :3] / (2 ** _png_bit_depth(data) - 1)
            if colour.shape[-1] == 1:
                colour = np.repeat(colour, 3, axis=-1)
        else:
            colour = np.ones((height, width, 3))
        return self.fallback_encode(factor * srgb_eotf(colour))

    def fallback_encode(self, linear: np.ndarray) -> np.ndarray:
        return srgb_oetf(linear)

    # --- the whole evaluation --------------------------------------------
    def evaluate(self, path, light, level: int | None = None, region=None) -> np.ndarray:
        """Output of view 0 at ``light`` (X, Y, Z, any length with Z > 0), H×W×C in [0, 1].

        For a pyramid view, ``level`` (0 … maxLevel, default maxLevel) and
        ``region`` (x, y, w, h in level pixels, row 0 at the top; default the
        whole level) select what is evaluated (SCML-PYR-14, SCML-PYR-16); the
        output is then h×w.
        """
        path = Path(path)
        gltf = json.loads(path.read_text())
        root = gltf["extensions"]["EXT_scml"]
        view = root["views"][0]
        l = self.light(light)
        if "pyramid" in view:
            return self.evaluate_level(gltf, root, view, path.parent, l, level, region)
        if level is not None or region is not None:
            raise DecodeError("--level and --region apply to pyramid views only")
        out = None
        for tile in self.tile_rectangles(view):
            material = self.view_material(gltf, view, tile if "tiles" in view else None)
            extension = material.get("extensions", {}).get("EXT_scml", {})
            model = self.choose(root, extension.get("models", []))
            if model is None:
                values = self.fallback(gltf, path.parent, material, tile["height"], tile["width"])
            else:
                values = self.evaluate_model(gltf, root, view, extension, model, path.parent, l)
            if out is None:
                out = np.zeros((view["height"], view["width"], values.shape[-1]))
            self.place(out, tile, values)
        return out

    def evaluate_level(self, gltf, root, view, folder, l, level, region) -> np.ndarray:
        """SCML-PYR-14: a level of a pyramid view evaluated as a view of the level's size whose textures are its tiles."""
        finest = self.max_level(view["width"], view["height"])
        level = finest if level is None else level
        if not 0 <= level <= finest:
            raise DecodeError(f"level {level} is not in 0..{finest}")
        material = self.view_material(gltf, view, None)
        extension = material.get("extensions", {}).get("EXT_scml", {})
        model = self.choose(root, extension.get("models", []))
        if model is None:
            raise DecodeError("the pyramid view has no supported model")
        self._level_request = (view, level, region)
        try:
            return self.evaluate_model(gltf, root, view, extension, model, folder, l)
        finally:
            self._level_request = None

    def evaluate_model(self, gltf, root, view, extension, model, folder, l) -> np.ndarray:
        channels = self.band_channels(root, model)
        kind = model["type"]
        if kind == "ptm":
            a = self.coefficients(gltf, folder, model)
            basis = self.ptm_terms(l)
            out = self.per_channel(a, basis, channels) if model["colorModel"] == "rgb" else self.lrgb(a, basis)
        elif kind == "hsh":
            a = self.coefficients(gltf, folder, model)
            out = self.per_channel(a, self.hsh_terms(l, (model["order"] + 1) ** 2), channels)
        elif kind in ("rbf", "bilinear"):
            a = self.coefficients(gltf, folder, model)
            if kind == "rbf":
                lights = root["acquisitions"][view["acquisition"]]["lights"]
                chosen = self.centre_indices(model, len(lights))
                centres = self.centres(np.array([lights[i]["direction"] for i in chosen], np.float64))
                w = self.rbf_weights(l, centres, model["sigma"], model.get("cutoff", DEFAULT_CUTOFF))
            else:
                w = self.grid_weights(l, model["resolution"])
            out = self.pca_output(a, np.asarray(model["basis"], np.float64), w, model)
        else:
            out = self.lambertian(gltf, folder, extension, model, l)
        out = self.in_signal_space(self.clamp(out), model.get("signal", "srgb"))
        wanted = self.output_channels(channels)
        if wanted != out.shape[-1]:
            out = np.repeat(out[..., :1], wanted, axis=-1) if out.shape[-1] == 1 else out[..., :wanted]
        return out


def _png_bit_depth(data: bytes) -> int:
    return data[24] if data[:8] == b"\x89PNG\r\n\x1a\n" else 8


def evaluate(path, light, level: int | None = None, region=None) -> np.ndarray:
    """The correct evaluation: :meth:`Decoder.evaluate`."""
    return Decoder().evaluate(path, light, level, region)


def write_png16(path: Path, values: np.ndarray) -> None:
    """Write H×W×C values in [0, 1] as a 16-bit PNG (texel = round(65535 · value)), by temp file and rename."""
    texels = np.rint(np.clip(values, 0.0, 1.0) * 65535).astype(np.uint16)
    height, width, channels = texels.shape
    path = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            png.Writer(width, height, greyscale=channels == 1, bitdepth=16).write(stream, texels.reshape(height, -1))
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def parse_light(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z numbers, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers X,Y,Z, got {text!r}")
    return values


def parse_region(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,W,H integers, got {text!r}") from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"expected four integers X,Y,W,H, got {text!r}")
    return values


def decode_command(decoder: Decoder, argv: list[str] | None, prog: str) -> int:
    """``prog FILE --light=X,Y,Z [--level=L] [--region=X,Y,W,H] -o OUT.png`` with ``decoder``; one-line errors, exit 1."""
    parser = argparse.ArgumentParser(prog=prog, description="Evaluate view 0 of an EXT_scml file at a light "
                                     "and write a 16-bit PNG, as the conformance contract asks.")
    parser.add_argument("file", type=Path)
    parser.add_argument("--light", type=parse_light, required=True, metavar="X,Y,Z")
    parser.add_argument("--level", type=int, help="pyramid views: the level, 0 … maxLevel (default maxLevel)")
    parser.add_argument("--region", type=parse_region, metavar="X,Y,W,H",
                        help="pyramid views: the rectangle of the level, in level pixels, row 0 at the top")
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args(argv)
    try:
        values = decoder.evaluate(args.file, args.light, args.level, args.region)
        write_png16(args.output, values)
    except DecodeError as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 1
    except (OSError, ValueError, KeyError, IndexError, TypeError) as error:
        print(f"{prog}: cannot decode {args.file}: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(decode_command(Decoder(), None, "python -m scml_conformance.decoder"))
