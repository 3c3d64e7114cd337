"""Image headers without decoding pixels: size, channels, bit depth, colour chunks (PNG and JPEG)."""
from __future__ import annotations

import struct

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def png_header(data: bytes) -> dict:
    """width, height, bits, channels, colourType and the names of chunks before IDAT."""
    if data[:8] != PNG_SIGNATURE or len(data) < 33 or data[12:16] != b"IHDR":
        raise ValueError("not a PNG")
    width, height, bits, colour_type = struct.unpack(">IIBB", data[16:26])
    if colour_type not in PNG_CHANNELS:
        raise ValueError(f"invalid PNG colour type {colour_type}")
    chunks, offset = [], 8
    while offset + 8 <= len(data) and len(chunks) < 10000:  # data may be only the file's first bytes
        length, tag = struct.unpack(">I4s", data[offset:offset + 8])
        name = tag.decode("latin-1")
        chunks.append(name)
        if name in ("IDAT", "IEND"):
            break
        offset += 12 + length
    return {"mimeType": "image/png", "width": width, "height": height, "bits": bits,
            "channels": PNG_CHANNELS[colour_type], "colourType": colour_type, "chunks": chunks}


def jpeg_header(data: bytes) -> dict:
    """width, height, channels of a JPEG (from its SOF marker), bits 8 for baseline and extended."""
    if data[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG")
    offset, icc = 2, False
    while offset + 4 <= len(data):
        if data[offset] != 0xFF:
            raise ValueError("corrupt JPEG marker")
        marker = data[offset + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            offset += 2
            continue
        length = struct.unpack(">H", data[offset + 2:offset + 4])[0]
        if marker == 0xE2 and data[offset + 4:offset + 16].startswith(b"ICC_PROFILE"):
            icc = True
        if marker in (0xC0, 0xC1, 0xC2):
            bits, height, width, channels = struct.unpack(">BHHB", data[offset + 4:offset + 10])
            sampling = [data[offset + 11 + 3 * c] for c in range(channels) if offset + 11 + 3 * c < len(data)]
            return {"mimeType": "image/jpeg", "width": width, "height": height, "bits": bits, "channels": channels,
                    "progressive": marker == 0xC2, "icc": icc, "sampling": sampling}
        offset += 2 + length
    raise ValueError("no JPEG frame header")


def image_header(data: bytes) -> dict:
    """The header of a PNG or JPEG image; ``ValueError`` for anything else."""
    if data[:8] == PNG_SIGNATURE:
        return png_header(data)
    if data[:2] == b"\xff\xd8":
        return jpeg_header(data)
    raise ValueError("neither PNG nor JPEG")
