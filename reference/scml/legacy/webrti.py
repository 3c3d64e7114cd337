"""Read ISTI-CNR WebRTIViewer multiresolution folders (``info.xml`` + ``{node}_{plane}.jpg`` quadtree tiles).

``<Content type>`` is LRGB_PTM (planes 1-2: a0…a5, plane 3: RGB), RGB_PTM
(planes 1-6: a_k for R, G, B) or HSH_RTI (plane k: term k − 1 for R, G, B).
PTM values follow the PTM convention, coefficient = scale · (byte − bias)
with bias in bytes; HSH values the RTI one, byte / 255 · scale + bias, where
webGLRTIMaker writes the two lists swapped (the RTI bias under ``<Scale>``),
which this reader undoes.  Node bounding boxes are in [0, 1] of the
power-of-two padded dataset with y up; tiles carry a one-pixel border.  The
finest level is reassembled at full resolution.
"""
from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import ScmlError
from ..models import HSHModel, PTMModel

MAX_SIDE = 1 << 16
LAYERS = {"LRGB_PTM": 3, "RGB_PTM": 6}


@dataclass
class WebRTIFolder:
    folder: Path
    content: str
    width: int
    height: int
    coefficients: int
    scale: list
    bias: list
    planes: list  # per tile plane, H×W×3 uint8 (top row first)
    tree: dict

    @property
    def header(self) -> dict:
        return {"type": self.content, "width": self.width, "height": self.height, "coefficients": self.coefficients,
                "Scale": self.scale, "Bias": self.bias, **self.tree}

    def imported(self):
        from .importer import Imported
        h, w = self.height, self.width
        if self.content == "LRGB_PTM":
            texels = np.concatenate([self.planes[0], self.planes[1], self.planes[2]], axis=-1)  # a0..a5, R, G, B
            offsets = [-s * b / 255.0 for s, b in zip(self.scale, self.bias)] + [0.0, 0.0, 0.0]
            scales = list(self.scale) + [1.0, 1.0, 1.0]
            coefficients = np.asarray(scales, np.float32) * (texels.astype(np.float32) / 255.0) + np.asarray(offsets, np.float32)
            model = PTMModel(coefficients, "lrgb", "srgb")
            kind = "ptm"
        elif self.content == "RGB_PTM":
            stacked = np.stack(self.planes, axis=-1)  # H×W×3(channel)×6(term)
            texels = stacked.reshape(h, w, 18)
            offsets = [-s * b / 255.0 for s, b in zip(self.scale, self.bias)] * 3
            scales = list(self.scale) * 3
            model = PTMModel((np.asarray(scales, np.float32) * texels.astype(np.float32) / 255.0
                              + np.asarray(offsets, np.float32)).reshape(h, w, 3, 6), "rgb", "srgb")
            kind = "ptm"
        else:
            n = self.coefficients
            stacked = np.stack(self.planes[:n], axis=-1)  # H×W×3×n
            texels = stacked.reshape(h, w, 3 * n)
            rti_scale, rti_bias = self.bias, self.scale  # webGLRTIMaker's swap
            offsets = [float(v) for v in rti_bias] * 3
            scales = [float(v) for v in rti_scale] * 3
            model = HSHModel((np.asarray(scales, np.float32) * texels.astype(np.float32) / 255.0
                              + np.asarray(offsets, np.float32)).reshape(h, w, 3, n), {4: 1, 9: 2, 16: 3}[n], "srgb")
            kind = "hsh"
        return Imported(w, h, kind, model, f"WebRTIViewer {self.content}", self.header,
                        exact=(np.ascontiguousarray(texels), offsets, scales))


def _numbers(text: str | None, name: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        raise ScmlError(f"{name}: malformed numbers in {what}") from None
    if not all(math.isfinite(v) for v in values):
        raise ScmlError(f"{name}: non-finite numbers in {what}")
    return values


def read_webrti(path: Path) -> WebRTIFolder:
    """Read a WebRTIViewer folder (or its ``info.xml``)."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    info = folder / "info.xml"
    name = str(info)
    try:
        data = info.read_bytes()
    except OSError as error:
        raise ScmlError(f"{info}: cannot read ({error.strerror})") from None
    if len(data) > 1 << 24:
        raise ScmlError(f"{name}: too large for an info.xml")
    if b"<!ENTITY" in data:
        raise ScmlError(f"{name}: entity declarations are not accepted")
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as error:
        raise ScmlError(f"{name}: not valid XML ({error})") from None
    content, size, tree = root.find("Content"), root.find("Content/Size"), root.find("Tree")
    if root.tag != "MultiRes" or content is None or size is None or tree is None:
        raise ScmlError(f"{name}: not a WebRTIViewer info.xml (needs MultiRes, Content, Size and Tree)")
    kind = content.get("type")
    suffix = "png" if root.get("format") == "1" else "jpg"
    if kind == "IMAGE":
        raise ScmlError(f"{name}: content type IMAGE holds a plain image, not a relightable model")
    if kind not in ("LRGB_PTM", "RGB_PTM", "HSH_RTI"):
        raise ScmlError(f"{name}: unknown content type {kind!r} (known: LRGB_PTM, RGB_PTM, HSH_RTI)")
    try:
        width, height = int(size.get("width")), int(size.get("height"))
        coefficients = int(size.get("coefficients"))
    except (TypeError, ValueError):
        raise ScmlError(f"{name}: Size needs integer width, height and coefficients") from None
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise ScmlError(f"{name}: absurd size {width}x{height}")
    if kind == "HSH_RTI" and coefficients not in (4, 9, 16):
        raise ScmlError(f"{name}: HSH_RTI needs 4, 9 or 16 coefficients, not {coefficients}")
    if kind != "HSH_RTI" and coefficients != 6:
        raise ScmlError(f"{name}: {kind} needs 6 coefficients, not {coefficients}")
    scale = _numbers(content.findtext("Scale"), name, "Scale")
    bias = _numbers(content.findtext("Bias"), name, "Bias")
    if len(scale) < coefficients or len(bias) < coefficients:
        raise ScmlError(f"{name}: Scale and Bias need {coefficients} values each")
    scale, bias = scale[:coefficients], bias[:coefficients]
    lines = [line.split() for line in (tree.text or "").strip().splitlines() if line.strip()]
    try:
        count, _root_index = int(lines[0][0]), int(lines[0][1])
        tile = int(lines[1][0])
        padded_w, padded_h = int(float(lines[2][0])), int(float(lines[2][1]))
        nodes = [[float(v) for v in line] for line in lines[4:4 + count]]
    except (IndexError, ValueError):
        raise ScmlError(f"{name}: malformed Tree") from None
    if len(nodes) != count or any(len(node) < 12 for node in nodes):
        raise ScmlError(f"{name}: Tree lists {len(nodes)} nodes of the {count} it announces")
    if not (0 < tile <= 1 << 14 and width <= padded_w <= MAX_SIDE and height <= padded_h <= MAX_SIDE):
        raise ScmlError(f"{name}: implausible tile size {tile} or dataset size {padded_w}x{padded_h}")
    layers = LAYERS.get(kind, coefficients)
    leaves = [node for node in nodes if all(child < 0 for child in node[2:6])]
    finest = min(node[-3] - node[-6] for node in leaves)
    leaves = [node for node in leaves if abs((node[-3] - node[-6]) - finest) < 1e-9]
    level_w = round(tile / finest)
    if level_w != padded_w:
        raise ScmlError(f"{name}: the finest tiles cover {level_w} px, the dataset is {padded_w} px wide")
    covered = np.zeros((padded_h, padded_w), bool)
    planes = [np.zeros((padded_h, padded_w, 3), np.uint8) for _ in range(layers)]
    for node in leaves:
        x0, y1 = round(node[-6] * padded_w), round((1 - node[-2]) * padded_h)
        for plane in range(layers):
            tile_path = folder / f"{int(node[0])}_{plane + 1}.{suffix}"
            try:
                with Image.open(io.BytesIO(tile_path.read_bytes())) as image:
                    pixels = np.asarray(image.convert("RGB"), np.uint8)
            except FileNotFoundError:
                raise ScmlError(f"{tile_path}: missing tile") from None
            except (OSError, ValueError) as error:
                raise ScmlError(f"{tile_path}: cannot decode ({error})") from None
            if pixels.shape[:2] != (tile + 2, tile + 2):
                raise ScmlError(f"{tile_path}: tile is {pixels.shape[1]}×{pixels.shape[0]}, expected {tile + 2}² (with border)")
            planes[plane][y1:y1 + tile, x0:x0 + tile] = pixels[1:-1, 1:-1]
        covered[y1:y1 + tile, x0:x0 + tile] = True
    top, left = (padded_h - height) // 2, (padded_w - width) // 2
    if not covered[top:top + height, left:left + width].all():
        raise ScmlError(f"{name}: the finest level of the tree does not cover the whole image")
    planes = [np.ascontiguousarray(p[top:top + height, left:left + width]) for p in planes]
    tree_info = {"nodes": count, "tileSize": tile, "datasetSize": [padded_w, padded_h], "finestTiles": len(leaves)}
    return WebRTIFolder(folder, kind, width, height, coefficients, scale, bias, planes, tree_info)
