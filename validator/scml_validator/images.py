"""Image headers without decoding pixels (PNG and JPEG), read from a seekable stream.

The parsers walk the container's structure (PNG chunks to IEND, JPEG
segments to the first scan) by seeking, so a large APP segment or a colour
chunk far into the file is found without reading the pixel data, and a
truncated file is noticed from its structure alone (a cheap end-of-stream
check: the last chunk must be a complete IEND, a JPEG must end with EOI).
"""
from __future__ import annotations

import struct

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
PNG_BIT_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
COLOUR_CHUNKS = ("gAMA", "cHRM", "sRGB", "iCCP")
MAX_CHUNKS = 1 << 20
JPEG_FRAMES = {0xC0: "baseline", 0xC1: "extended", 0xC2: "progressive", 0xC3: "lossless", 0xC5: "hierarchical",
               0xC6: "hierarchical progressive", 0xC7: "hierarchical lossless", 0xC9: "arithmetic",
               0xCA: "arithmetic progressive", 0xCB: "arithmetic lossless", 0xCD: "hierarchical arithmetic",
               0xCE: "hierarchical arithmetic progressive", 0xCF: "hierarchical arithmetic lossless"}


class ImageError(ValueError):
    """The header cannot be read (one line, for a report)."""


def _exact(stream, length: int) -> bytes:
    data = stream.read(length)
    if len(data) != length:
        raise ImageError("the file ends inside its header (truncated)")
    return data


def png_header(stream, size: int) -> dict:
    """width, height, bits, channels, colourType, the colour chunks present, and whether the chunk list is complete.

    ``size`` is the stream's length in bytes.
    """
    head = _exact(stream, 33)
    if head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise ImageError("not a PNG")
    width, height, bits, colour_type, compression, filtering, interlace = struct.unpack(">IIBBBBB", head[16:29])
    if colour_type not in PNG_CHANNELS or bits not in PNG_BIT_DEPTHS[colour_type]:
        raise ImageError(f"invalid PNG colour type {colour_type} with bit depth {bits}")
    if width == 0 or height == 0 or width >= 1 << 31 or height >= 1 << 31:
        raise ImageError(f"invalid PNG size {width}x{height}")
    if compression or filtering or interlace > 1:
        raise ImageError("invalid PNG compression, filter or interlace method")
    colour_chunks, idat, complete, offset, count = [], False, False, 33, 0
    while offset + 12 <= size and count < MAX_CHUNKS:
        stream.seek(offset)
        length, tag = struct.unpack(">I4s", _exact(stream, 8))
        name = tag.decode("latin-1")
        count += 1
        if offset + 12 + length > size:
            break
        if name in COLOUR_CHUNKS and name not in colour_chunks:
            colour_chunks.append(name)
        idat = idat or name == "IDAT"
        offset += 12 + length
        if name == "IEND":
            complete = True
            break
    problem = None
    if count >= MAX_CHUNKS:
        problem = f"the PNG has more than {MAX_CHUNKS} chunks"
    elif not complete:
        problem = "the PNG ends before its IEND chunk (truncated)"
    elif not idat:
        problem = "the PNG has no IDAT chunk"
    return {"mimeType": "image/png", "width": width, "height": height, "bits": bits,
            "channels": PNG_CHANNELS[colour_type], "colourType": colour_type, "colourChunks": colour_chunks,
            "icc": "iCCP" in colour_chunks, "interlaced": interlace == 1, "problem": problem}


def chroma_sampling(factors: list) -> str:
    """"4:4:4", "4:2:2" or "4:2:0" for (horizontal, vertical) sampling factors of Y, Cb, Cr (or one grey
    component), else the factors themselves, e.g. "4x1,1x1,1x1" (4:1:1)."""
    if len(set(factors)) == 1:
        return "4:4:4"
    if len(factors) == 3 and factors[1] == factors[2] == (1, 1):
        named = {(2, 1): "4:2:2", (2, 2): "4:2:0"}.get(factors[0])
        if named:
            return named
    return ",".join(f"{h}x{v}" for h, v in factors)


def jpeg_header(stream, size: int) -> dict:
    """width, height, bits, channels, frame kind, chroma sampling, Adobe APP14 transform and ICC presence of a JPEG."""
    if _exact(stream, 2) != b"\xff\xd8":
        raise ImageError("not a JPEG")
    offset, icc, frame, adobe_transform = 2, False, None, None
    while offset + 4 <= size:
        stream.seek(offset)
        prefix = _exact(stream, 2)
        if prefix[0] != 0xFF:
            raise ImageError(f"corrupt JPEG marker at byte {offset}")
        marker = prefix[1]
        if marker == 0xFF:  # a fill byte
            offset += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            offset += 2
            continue
        if marker == 0xD9:
            break
        length = struct.unpack(">H", _exact(stream, 2))[0]
        if length < 2 or offset + 2 + length > size:
            raise ImageError("the JPEG ends inside a segment (truncated)")
        if marker == 0xE2 and _exact(stream, min(12, length - 2)).startswith(b"ICC_PROFILE"):
            icc = True
        elif marker == 0xEE and length >= 14:
            app14 = _exact(stream, 12)
            if app14.startswith(b"Adobe"):
                adobe_transform = app14[11]
        elif marker in JPEG_FRAMES and frame is None:
            body = _exact(stream, length - 2)
            if len(body) < 6:
                raise ImageError("the JPEG frame header is too short")
            bits, height, width, channels = struct.unpack(">BHHB", body[:6])
            if len(body) < 6 + 3 * channels or channels == 0:
                raise ImageError("the JPEG frame header is too short for its components")
            factors = [(body[7 + 3 * c] >> 4, body[7 + 3 * c] & 15) for c in range(channels)]
            frame = {"kind": JPEG_FRAMES[marker], "bits": bits, "width": width, "height": height,
                     "channels": channels, "subsampled": len(set(factors)) > 1, "sampling": chroma_sampling(factors)}
        elif marker == 0xDA:
            break
        offset += 2 + length
    if frame is None:
        raise ImageError("no JPEG frame header before the first scan")
    if frame["width"] == 0 or frame["height"] == 0:
        raise ImageError("the JPEG frame declares a zero size")
    stream.seek(max(0, size - 64))
    tail = stream.read(64)
    problem = None if b"\xff\xd9" in tail else "the JPEG does not end with an EOI marker (truncated)"
    return {"mimeType": "image/jpeg", "width": frame["width"], "height": frame["height"], "bits": frame["bits"],
            "channels": frame["channels"], "frame": frame["kind"], "subsampled": frame["subsampled"],
            "sampling": frame["sampling"], "adobeTransform": adobe_transform, "icc": icc,
            "colourChunks": [], "problem": problem}


def image_header(stream, size: int) -> dict:
    """The header of a PNG or JPEG image in ``stream`` (``size`` bytes); :class:`ImageError` for anything else."""
    start = stream.read(8)
    stream.seek(0)
    try:
        if start == PNG_SIGNATURE:
            return png_header(stream, size)
        if start[:2] == b"\xff\xd8":
            return jpeg_header(stream, size)
    except struct.error:
        raise ImageError("the header is truncated") from None
    raise ImageError("neither PNG nor JPEG")
