"""HP Labs Polynomial Texture Maps (PTM 1.1 and 1.2): read every common variant, write the raw ones.

Supported: PTM_FORMAT_RGB, PTM_FORMAT_LUM (six interleaved bytes per pixel,
one grey channel), PTM_FORMAT_LRGB (1.2 block layout and 1.1 per-pixel interleaving), PTM_FORMAT_JPEG_RGB and PTM_FORMAT_JPEG_LRGB with
plane prediction (reference planes, the inversion transform) and side
information.  Coefficients are transferred, never refitted: the decoded
bytes are kept with the header's scale and bias, and rows are turned
top-first (PTM stores them bottom-up).

A PTM coefficient is a_k = scale_k · (byte − bias_k); the rendered value in
[0, 1] is Σ a_k P_k(l) / 255 per channel (RGB) or (rgb / 255) · Σ a_k P_k(l) / 255 (LRGB).
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ScmlError
from ..models import PTMModel

FORMATS = {"PTM_FORMAT_RGB": 0, "PTM_FORMAT_LUM": 1, "PTM_FORMAT_LRGB": 2, "PTM_FORMAT_PTM_LUT": 3,
           "PTM_FORMAT_PTM_C_LUT": 4, "PTM_FORMAT_JPEG_RGB": 5, "PTM_FORMAT_JPEG_LRGB": 6,
           "PTM_FORMAT_JPEGLS_RGB": 7, "PTM_FORMAT_JPEGLS_LRGB": 8}
SUPPORTED = ("PTM_FORMAT_RGB", "PTM_FORMAT_LUM", "PTM_FORMAT_LRGB", "PTM_FORMAT_JPEG_RGB", "PTM_FORMAT_JPEG_LRGB")
MAX_SIDE = 1 << 15  # pixels per side; larger headers are refused before any allocation


@dataclass
class PTMFile:
    """A decoded PTM: integer coefficient bytes (top row first) and the header values."""

    version: str
    format: str
    width: int
    height: int
    scale: list
    bias: list
    luminance: np.ndarray  # H×W×6 uint8 for LRGB, H×W×3×6 for RGB, H×W×1×6 for LUM
    colour: np.ndarray | None  # H×W×3 uint8 for LRGB
    header: dict = field(default_factory=dict)

    def model(self) -> PTMModel:
        """The PTM as a model with outputs in [0, 1] (coefficients a_k / 255, colour rgb / 255)."""
        scale = np.asarray(self.scale, np.float32) / np.float32(255.0)
        bias = np.asarray(self.bias, np.float32)
        if self.colour is None:
            coefficients = self.luminance.astype(np.float32)
            coefficients -= bias
            coefficients *= scale
            return PTMModel(coefficients, "rgb", "srgb")
        # One output array filled in place: fresh memory is slow to touch, so no temporaries of the full size.
        out = np.empty(self.luminance.shape[:2] + (9,), np.float32)
        np.subtract(self.luminance, bias, out=out[..., :6], dtype=np.float32)
        out[..., :6] *= scale
        np.multiply(self.colour, np.float32(1 / 255.0), out=out[..., 6:], dtype=np.float32)
        return PTMModel(out, "lrgb", "srgb")

    def texels(self) -> tuple[np.ndarray, list, list]:
        """The coefficient vector as bytes with its exact offsets and scales (EXT_scml layout, SCML-PTM-4)."""
        offsets = [-s * b / 255.0 for s, b in zip(self.scale, self.bias)]
        if self.colour is None:
            channels = self.luminance.shape[2]
            vector = self.luminance.reshape(self.height, self.width, 6 * channels)
            return vector, offsets * channels, list(self.scale) * channels
        vector = np.concatenate([self.luminance, self.colour], axis=-1)
        return vector, offsets + [0.0, 0.0, 0.0], list(self.scale) + [1.0, 1.0, 1.0]


class _Reader:
    def __init__(self, data: bytes, name: str):
        self.data, self.position, self.name = data, 0, name

    def token(self) -> str:
        match = re.compile(rb"\s*(\S+)").match(self.data, self.position)
        if not match:
            raise ScmlError(f"{self.name}: truncated PTM header")
        self.position = match.end()
        return match.group(1).decode("latin-1")

    def line(self) -> str:
        end = self.data.find(b"\n", self.position)
        if end < 0:
            raise ScmlError(f"{self.name}: truncated PTM header")
        text = self.data[self.position:end].decode("latin-1").strip()
        self.position = end + 1
        return text

    def numbers(self, count: int, kind=float) -> list:
        try:
            return [kind(float(self.token())) if kind is int else kind(self.token()) for _ in range(count)]
        except ValueError:
            raise ScmlError(f"{self.name}: malformed number in the PTM header") from None

    def skip_newline(self) -> None:
        end = self.data.find(b"\n", self.position)
        if end >= 0 and not self.data[self.position:end].strip():
            self.position = end + 1

    def take(self, count: int) -> bytes:
        if count < 0 or self.position + count > len(self.data):
            raise ScmlError(f"{self.name}: the file is truncated ({len(self.data) - self.position} bytes left, {count} needed)")
        chunk = self.data[self.position:self.position + count]
        self.position += count
        return chunk


def read_ptm(path: Path) -> PTMFile:
    """Read a PTM file; raises :class:`ScmlError` with a one-line reason for anything it cannot read."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ScmlError(f"{path}: cannot read ({error.strerror})") from None
    reader = _Reader(data, path.name)
    version = reader.line()
    if not version.startswith("PTM_1."):
        raise ScmlError(f"{path.name}: not a PTM file (first line {version[:20]!r}, expected PTM_1.1 or PTM_1.2)")
    name = reader.line()
    if name not in FORMATS:
        raise ScmlError(f"{path.name}: unknown PTM format {name[:40]!r}")
    if name not in SUPPORTED:
        raise ScmlError(f"{path.name}: {name} is not supported (no known reader handles it; "
                        f"supported: {', '.join(SUPPORTED)})")
    width, height = reader.numbers(2, int)
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE):
        raise ScmlError(f"{path.name}: absurd PTM dimensions {width}x{height}")
    scale = reader.numbers(6, float)
    bias = reader.numbers(6, int)
    header = {"version": version, "format": name, "width": width, "height": height, "scale": scale, "bias": bias}
    lrgb = "LRGB" in name
    if name.startswith("PTM_FORMAT_JPEG"):
        planes = _jpeg_planes(reader, header, 9 if lrgb else 18, width, height)
        planes = planes[:, ::-1]  # bottom-up rows to top-first
        if lrgb:
            luminance = np.moveaxis(planes[:6], 0, -1)
            colour = np.moveaxis(planes[6:9], 0, -1)
        else:
            luminance = np.moveaxis(planes.reshape(3, 6, height, width), (0, 1), (2, 3))
            colour = None
    else:
        reader.skip_newline()
        pixels = width * height
        if lrgb and version == "PTM_1.2":
            luminance = np.frombuffer(reader.take(6 * pixels), np.uint8).reshape(height, width, 6)
            colour = np.frombuffer(reader.take(3 * pixels), np.uint8).reshape(height, width, 3)
        elif lrgb:
            both = np.frombuffer(reader.take(9 * pixels), np.uint8).reshape(height, width, 9)
            luminance, colour = both[..., :6], both[..., 6:]
        elif name == "PTM_FORMAT_LUM":
            luminance = np.frombuffer(reader.take(6 * pixels), np.uint8).reshape(height, width, 1, 6)
            colour = None
        else:
            blocks = np.frombuffer(reader.take(18 * pixels), np.uint8).reshape(3, height, width, 6)
            luminance, colour = np.moveaxis(blocks, 0, 2), None
        luminance = luminance[::-1]
        colour = colour[::-1] if colour is not None else None
    return PTMFile(version, name, width, height, scale, bias, np.ascontiguousarray(luminance),
                   None if colour is None else np.ascontiguousarray(colour), header)


def _jpeg_planes(reader: _Reader, header: dict, count: int, width: int, height: int) -> np.ndarray:
    quality = reader.numbers(1, int)[0]
    transforms = reader.numbers(count, int)
    motion_x = reader.numbers(count, int)
    motion_y = reader.numbers(count, int)
    order = reader.numbers(count, int)
    references = reader.numbers(count, int)
    sizes = reader.numbers(count, int)
    side_sizes = reader.numbers(count, int)
    header.update({"quality": quality, "transforms": transforms, "motionX": motion_x, "motionY": motion_y,
                   "order": order, "referencePlanes": references, "compressedSizes": sizes, "sideInfoSizes": side_sizes})
    if any(motion_x) or any(motion_y):
        raise ScmlError(f"{reader.name}: motion-compensated prediction is not supported (no known reader handles it)")
    if sorted(order) != list(range(count)) or any(not -1 <= r < count for r in references):
        raise ScmlError(f"{reader.name}: inconsistent plane order or reference planes in the PTM header")
    reader.skip_newline()
    from PIL import Image  # only JPEG PTMs need it

    planes = np.empty((count, height, width), np.uint8)
    side = []
    for index in range(count):
        stream = reader.take(sizes[index])
        try:
            with Image.open(io.BytesIO(stream)) as image:
                if image.size != (width, height) or image.mode != "L":
                    raise ScmlError(f"{reader.name}: JPEG stream {index} is {image.size[0]}x{image.size[1]} {image.mode}, "
                                    f"expected {width}x{height} greyscale")
                planes[index] = np.asarray(image)
        except (OSError, SyntaxError) as error:
            raise ScmlError(f"{reader.name}: JPEG stream {index} cannot be decoded ({error})") from None
        side.append(reader.take(side_sizes[index]))
    for rank in range(count):
        index = order.index(rank)
        reference = references[index]
        if reference >= 0:
            if order[reference] >= rank:
                raise ScmlError(f"{reader.name}: plane {index} is predicted from plane {reference}, decoded later")
            source = planes[reference].astype(np.int32)
            if transforms[index] & 1:
                source = 255 - source
            planes[index] = ((planes[index].astype(np.int32) + source - 128) % 256).astype(np.uint8)
        record = np.frombuffer(side[index], np.uint8)
        if len(record) % 5:
            raise ScmlError(f"{reader.name}: side information of plane {index} is not a list of 5-byte records")
        records = record.reshape(-1, 5)
        offsets = (records[:, 0].astype(np.int64) << 24) | (records[:, 1].astype(np.int64) << 16) | \
                  (records[:, 2].astype(np.int64) << 8) | records[:, 3]
        keep = offsets < width * height
        planes[index].reshape(-1)[offsets[keep]] = records[keep, 4]
    return planes


def write_ptm(path: Path, ptm: PTMFile) -> None:
    """Write ``ptm`` as an uncompressed PTM 1.2 (RGB, LUM or LRGB; JPEG sources are written raw)."""
    lrgb = ptm.colour is not None
    grey = not lrgb and ptm.luminance.shape[2] == 1
    name = "PTM_FORMAT_LRGB" if lrgb else "PTM_FORMAT_LUM" if grey else "PTM_FORMAT_RGB"
    header = (f"PTM_1.2\n{name}\n{ptm.width}\n{ptm.height}\n" + " ".join(f"{s:f}" for s in ptm.scale) + "\n"
              + " ".join(str(int(b)) for b in ptm.bias) + "\n").encode()
    if lrgb:
        body = ptm.luminance[::-1].tobytes() + ptm.colour[::-1].tobytes()
    elif grey:
        body = ptm.luminance[::-1, :, 0].tobytes()
    else:
        body = np.moveaxis(ptm.luminance[::-1], 2, 0).tobytes()
    Path(path).write_bytes(header + body)
