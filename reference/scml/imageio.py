"""PNG and JPEG reading and writing with exact control of bit depth and chunks.

Pillow reads a 16-bit RGB PNG as 8-bit and cannot write one, so 16-bit PNGs
are read with pypng and PNGs are written here directly (numpy + libdeflate).  Written PNGs
carry no gAMA, cHRM, sRGB or iCCP chunk (SCML-QUANT-6) and are byte-for-byte
deterministic.
"""
from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import deflate
import numpy as np
from zlib_ng import zlib_ng

# Pillow and pypng are imported by the functions that read images or write JPEG: writing PNGs, all that an import
# or a PNG-only encode needs, then does not load them.

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def encode_png(pixels: np.ndarray, srgb: bool = False, level: int = 6, strategy: str = "default",
               row_filter: str = "up") -> bytes:
    """PNG bytes of H×W, H×W×1, ×3 or ×4 uint8/uint16 ``pixels``; an ``sRGB`` chunk only when asked.

    Every row gets the same ``row_filter``: ``"up"`` (type 2) or ``"paeth"``
    (type 4, compiled; see :mod:`scml.gltf._png_filter_kernel`).

    With the ``"default"`` strategy the image data is deflated by libdeflate
    at ``level`` (1-12): at level 6 its output was 0.8 % smaller than zlib's
    level 6 on the eight planes of an 8-megapixel PTM encode, and made 3.2
    times faster (3.3 s against 10.7 s); it releases the GIL, so planes
    compress on every core.  ``"rle"`` and ``"huffman"`` deflate with
    zlib-ng's run-length or Huffman-only strategy instead (see
    :func:`zlib_ng_deflate`): on photographic maps (noise defeats long
    matches) run lengths are 10 times faster than zlib level 6 and within
    3 % of its size, and imports of large legacy maps use them; coefficient
    planes take Huffman codes after the Paeth filter (see
    :data:`scml.gltf.encode.PNG_OPTIONS`).
    """
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    if pixels.dtype not in (np.uint8, np.uint16) or channels not in (1, 3, 4):
        raise ValueError(f"cannot write a PNG of {pixels.dtype} with {channels} channels")
    if strategy not in ("default", "rle", "huffman"):
        raise ValueError(f"unknown deflate strategy {strategy!r}")
    depth = 16 if pixels.dtype == np.uint16 else 8
    colour_type = {1: 0, 3: 2, 4: 6}[channels]
    rows = np.ascontiguousarray(pixels.astype(">u2") if depth == 16 else pixels).reshape(height, -1).view(np.uint8)
    if row_filter == "paeth":
        from .gltf._png_filter_kernel import paeth_filter  # numba: only the encoder's planes and maps load it
        filtered = np.empty((rows.shape[0], rows.shape[1] + 1), np.uint8)
        paeth_filter(rows, channels * (depth // 8), filtered)
    elif row_filter == "up":
        filtered = _filter_up(rows)
    else:
        raise ValueError(f"unknown PNG row filter {row_filter!r}")
    chunks = [_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, colour_type, 0, 0, 0))]
    if srgb:
        chunks.append(_chunk(b"sRGB", b"\x00"))
    data = memoryview(filtered.reshape(-1))
    if strategy != "default":
        compressed = zlib_ng_deflate(data, strategy)
    else:
        chosen = _deflate_level(data, level)
        compressed = deflate.zlib_compress(data, chosen) if chosen else zlib.compress(data, 0)
    chunks += [_chunk(b"IDAT", compressed), _chunk(b"IEND", b"")]
    return PNG_SIGNATURE + b"".join(chunks)


def zlib_ng_deflate(data, strategy: str) -> bytes:
    """A zlib stream of ``data`` by zlib-ng at level 6 with its ``"rle"`` (run lengths of the previous byte only)
    or ``"huffman"`` (no matches: Huffman codes of the bytes) strategy."""
    kind = {"rle": zlib_ng.Z_RLE, "huffman": zlib_ng.Z_HUFFMAN_ONLY}[strategy]
    compressor = zlib_ng.compressobj(6, zlib_ng.DEFLATED, 15, 9, kind)
    return compressor.compress(data) + compressor.flush()


PROBE = 1 << 17


def _deflate_level(data: bytes, level: int) -> int:
    """``level``, or 0 (stored blocks) for large data that three probes show to be incompressible.

    Deflating noise-like planes gains nothing and costs ~20 ms per MB; storing
    them is 15 times faster and the PNG stays valid.
    """
    if len(data) < 8 * PROBE:
        return level
    for start in (0, len(data) // 2, len(data) - PROBE):
        if len(zlib.compress(data[start:start + PROBE], 1)) < 0.98 * PROBE:
            return level
    return 0


def _filter_up(rows: np.ndarray) -> np.ndarray:
    """Each row prefixed with filter type 2 (Up): smooth coefficient planes compress well with it."""
    out = np.empty((rows.shape[0], rows.shape[1] + 1), np.uint8)
    out[:, 0] = 2
    out[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=out[1:, 1:])  # uint8 arithmetic wraps modulo 256, as the filter does
    return out


def _chunk(tag: bytes, data: bytes) -> bytes:
    # the CRC runs on tag then data without joining them: an IDAT holds megabytes
    return b"".join((struct.pack(">I", len(data)), tag, data, struct.pack(">I", zlib.crc32(data, zlib.crc32(tag)) & 0xFFFFFFFF)))


def decode_image(data: bytes) -> np.ndarray:
    """Texels H×W×C (uint8 or uint16) of PNG or JPEG ``data``, with no colour conversion."""
    if data[:8] == PNG_SIGNATURE and png_bit_depth(data) == 16:
        import png
        width, height, rows, info = png.Reader(bytes=data).read_flat()
        planes = info["planes"]
        return np.asarray(rows, dtype=np.uint16).reshape(height, width, planes)
    from PIL import Image
    with Image.open(io.BytesIO(data)) as image:
        image.load()
        if image.mode in ("P", "PA", "LA", "CMYK", "YCbCr", "1"):
            image = image.convert("RGBA" if "A" in image.mode else "RGB")
        pixels = np.asarray(image)
    return pixels[:, :, None] if pixels.ndim == 2 else pixels


def png_bit_depth(data: bytes) -> int:
    """Bit depth from a PNG's IHDR (0 when ``data`` is not a PNG)."""
    if data[:8] != PNG_SIGNATURE or len(data) < 29:
        return 0
    return data[24]


def encode_jpeg(pixels: np.ndarray, quality: int, progressive: bool = True) -> bytes:
    """JPEG bytes of uint8 grey or RGB ``pixels``: 4:4:4 sampling, no ICC profile (SCML-QUANT-9), optimised Huffman
    tables and, by default, progressive scans (SCML-QUANT-4 allows both; progressive is ~3.5 % smaller)."""
    from PIL import Image
    buffer = io.BytesIO()
    image = Image.fromarray(pixels[..., 0] if pixels.ndim == 3 and pixels.shape[2] == 1 else pixels)
    # optimize: optimal Huffman tables, smaller files with the same decoded pixels
    image.save(buffer, format="JPEG", quality=int(quality), subsampling=0, optimize=True, progressive=progressive)
    return buffer.getvalue()


def read_file_pixels(path: Path) -> np.ndarray:
    """Texels of an image file (PNG, JPEG, or anything Pillow reads), 16-bit PNGs at full depth."""
    return decode_image(Path(path).read_bytes())


def describe_texels(shape: tuple, dtype) -> str:
    """``612x512 16-bit RGB``-style description of an H×W×C texel array, for error messages."""
    dtype = np.dtype(dtype)
    depth = "float" if dtype.kind == "f" else f"{dtype.itemsize * 8}-bit"
    channels = {1: "grey", 3: "RGB"}.get(shape[2] if len(shape) > 2 else 1, f"{shape[2]}-channel")
    return f"{shape[1]}x{shape[0]} {depth} {channels}"
