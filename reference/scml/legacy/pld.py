"""Read and write Portable Light Dome CUN and ZUN files (KU Leuven), as the pixel+ viewer parses them.

Layout (little-endian): the magic ``CUN01``, then chunks of a 3-character
tag and a uint32 length: ``CFD`` (descriptive fields), one ``CSP`` per side
of the object, ``EOF``.  A side starts with a 5-character version
(``CSP11``, ``CSP12``, ``CSP13``, ``CSP41``), uint32 width, height, offset X
and offset Y, and for ``CSP13``/``CSP41`` a float32 pixel size in mm; then
blocks of a 4-character tag and a uint32 block size:

* ``INFO``: uint32 side number, uint32 length, that many bytes of text;
* normals ``NORC`` (bzip2), ``NORZ``, ``NOZ2``..``NOZ5`` (zlib): uint32
  length, the compressed stream; it holds one uint16 code per pixel, all
  low bytes first, then all high bytes (see :func:`decode_normals`);
* albedo ``ALBC`` (bzip2), ``ALBZ``, ``ALZ2`` (zlib) and ambient ``AMBC``,
  ``AMBZ``, ``AMZ2``: uint32 bit count, float32 min, float32 max, uint32
  length, the stream; 8-bit data is planar R, G, B bytes.

pixel+ reads only ``CSP12`` and ``CSP41`` side headers, skips 16-bit
albedo/ambient data and never uses the block size or min/max; the choices
made here where it is silent are listed in ``docs/legacy.md``.  Every
length is checked against the bytes that hold it and every stream is
decompressed with a bound on its output, so a damaged file or a
decompression bomb gives a one-line :class:`~scml.errors.ScmlError`.
"""
from __future__ import annotations

import base64
import binascii
import bz2
import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from zlib_ng import zlib_ng

from ..errors import ScmlError

MAGIC = b"CUN01"
SIDE_VERSIONS = ("CSP11", "CSP12", "CSP13", "CSP41")
VERSIONS_WITH_PIXEL_SIZE = ("CSP13", "CSP41")
# pixel+ (data/js/webgl/main.js, buildSidePlane) numbers the sides in file order: front 0, back 1, bottom 2, top 3, left 4, right 5.
SIDE_NAMES = ("front", "back", "bottom", "top", "left", "right")
MAX_SIDES = len(SIDE_NAMES)
NORMAL_TAGS = {"NORC": ("bzip2", 0), "NORZ": ("zlib", 0), "NOZ2": ("zlib", 1), "NOZ3": ("zlib", 2),
               "NOZ4": ("zlib", 3), "NOZ5": ("zlib", 4)}
COLOUR_TAGS = {"ALBC": ("albedo", "bzip2", 0), "ALBZ": ("albedo", "zlib", 0), "ALZ2": ("albedo", "zlib", 1),
               "AMBC": ("ambient", "bzip2", 0), "AMBZ": ("ambient", "zlib", 0), "AMZ2": ("ambient", "zlib", 1)}
INT_FIELDS = {1: "timePeriodId", 2: "genreId", 3: "mediumId", 4: "sealId"}
FLOAT_FIELDS = {5: "width", 6: "height", 7: "thickness"}
TEXT_FIELDS = {101: "databaseNumber", 102: "collectionNumber", 103: "publicationNumber", 104: "siteProvenance",
               105: "relativeDate", 106: "publicationInfo", 107: "description", 108: "notes", 109: "creator",
               110: "creationDate", 111: "copyright"}
MAX_EDGE = 16384  # the largest untiled view (SCML-VIEW-2)
MAX_PIXELS = 1 << 26  # per side: 64 Mpx, a bound on what one stream may decompress to
CHUNK = 1 << 24


@dataclass
class ColourBlock:
    """An albedo or ambient block: texels H×W×3 (uint8, or uint16 for 16 bits), bit count, min and max as stored."""

    texels: np.ndarray
    bits: int
    minimum: float
    maximum: float


@dataclass
class Side:
    """One ``CSP`` chunk: the side header, its normal codes per tag (uint16 H×W) and its colour blocks per tag."""

    width: int
    height: int
    version: str = "CSP41"
    offset_x: int = 0
    offset_y: int = 0
    mm_per_pixel: float = 0.0
    normals: dict = field(default_factory=dict)  # tag -> uint16 codes H×W
    colours: dict = field(default_factory=dict)  # tag -> ColourBlock
    info: tuple | None = None  # (side number, text bytes)
    order: list = field(default_factory=list)  # block tags in file order
    block_sizes: dict = field(default_factory=dict)  # tag -> the uint32 block size as stored


@dataclass
class PLDFile:
    """A CUN/ZUN file: the CFD version and fields (name -> value, in file order) and up to six sides."""

    sides: list
    cfd_version: float = 1.0
    fields: dict = field(default_factory=dict)
    unknown_text_fields: dict = field(default_factory=dict)  # id -> text of string fields pixel+ does not name
    has_cfd: bool = True


# ---------------------------------------------------------------- normal codes

XSIGN, YSIGN, ZSIGN = 0x8000, 0x4000, 0x2000


def _normal_table() -> np.ndarray:
    """65536 × 3 float32: the unit normal of every uint16 code, as pixel+ unpacks it."""
    codes = np.arange(1 << 16, dtype=np.int64)
    xbits = (codes & 0x1F80) >> 7
    ybits = codes & 0x7F
    folded = xbits + ybits >= 127
    x = np.where(folded, 127 - xbits, xbits).astype(np.float64)
    y = np.where(folded, 127 - ybits, ybits).astype(np.float64)
    z = 126.0 - x - y
    vectors = np.stack([x, y, z], axis=1) / np.sqrt(x * x + y * y + z * z)[:, None]
    for axis, mask in enumerate((XSIGN, YSIGN, ZSIGN)):
        vectors[(codes & mask) != 0, axis] *= -1
    return vectors.astype(np.float32)


_TABLE: np.ndarray | None = None


def decode_normals(codes: np.ndarray) -> np.ndarray:
    """Unit normals H×W×3 float32 of uint16 PLD codes H×W.

    A code holds sign bits for x (0x8000), y (0x4000) and z (0x2000), 6 bits
    of x (0x1F80) and 7 of y (0x7F) on the plane x + y + z = 126 of the
    positive octant; codes with x + y ≥ 127 are folded back (127 − x, 127 − y).
    The step between neighbouring codes is about 1/126 rad at the pole.
    """
    global _TABLE
    if _TABLE is None:
        _TABLE = _normal_table()
    return np.take(_TABLE, codes, axis=0)


def encode_normals(normals: np.ndarray) -> np.ndarray:
    """uint16 PLD codes H×W of normals H×W×3 (any length > 0; zero vectors give the code of (0, 0, 1)).

    Inverse of :func:`decode_normals` on the codes a PLD writer produces:
    the normal is scaled to |x| + |y| + |z| = 126, x and y are rounded, and
    x ≥ 64 is folded to (127 − x, 127 − y); a component that rounds to 0
    gets no sign bit.  Decoding and re-encoding gives the same code for
    every code except those with a sign bit on a zero component and those
    whose unfolded x + y is 127 (z = −1), which no writer produces.
    """
    normals = np.asarray(normals, np.float64)
    magnitude = np.abs(normals)
    total = magnitude.sum(axis=-1)
    safe = np.where(total > 0, total, 1.0)
    x = np.rint(126.0 * magnitude[..., 0] / safe)
    y = np.rint(126.0 * magnitude[..., 1] / safe)
    y = np.where(total > 0, y, 0)
    x = np.where(total > 0, x, 0)
    over = x + y > 126  # rounding both up can leave z = −1; take the step from the larger
    x = np.where(over & (x >= y), x - 1, x)
    y = np.where(over & (x < y), y - 1, y)
    bits = (x, y, 126 - x - y)
    fold = x >= 64
    codes = (np.where(fold, 127 - x, x).astype(np.uint16) << 7) | np.where(fold, 127 - y, y).astype(np.uint16)
    for axis, mask in enumerate((XSIGN, YSIGN, ZSIGN)):
        # a component that rounds to zero carries no sign, so decoding and re-encoding agree
        codes = np.where((normals[..., axis] < 0) & (bits[axis] > 0), codes | mask, codes)
    return codes.astype(np.uint16)


# ---------------------------------------------------------------- reading

class _Cursor:
    """Bounded little-endian reads from ``data[start:end]``; every overrun is a one-line error naming ``what``."""

    def __init__(self, data: bytes, name: str, start: int = 0, end: int | None = None):
        self.data, self.name, self.position = data, name, start
        self.end = len(data) if end is None else end

    def take(self, count: int, what: str) -> bytes:
        if count < 0 or self.position + count > self.end:
            available = self.end - self.position
            raise ScmlError(f"{self.name}: truncated or lying length at byte {self.position}: {what} needs {count} bytes, "
                            f"{max(available, 0)} remain")
        piece = self.data[self.position:self.position + count]
        self.position += count
        return piece

    def view(self, count: int, what: str) -> memoryview:
        """Like :meth:`take`, without copying (compressed streams)."""
        if count < 0 or self.position + count > self.end:
            self.take(count, what)  # raises the one-line error
        start = self.position
        self.position += count
        return memoryview(self.data)[start:start + count]

    def uint32(self, what: str) -> int:
        return struct.unpack("<I", self.take(4, what))[0]

    def int32(self, what: str) -> int:
        return struct.unpack("<i", self.take(4, what))[0]

    def float32(self, what: str) -> float:
        return struct.unpack("<f", self.take(4, what))[0]

    def uint8(self, what: str) -> int:
        return self.take(1, what)[0]

    def tag(self, size: int, what: str) -> str:
        return self.take(size, what).decode("latin-1")


def _inflate(stream: bytes, compression: str, expected: int, name: str, what: str) -> bytes:
    """Decompress ``stream`` to exactly ``expected`` bytes; a longer output (a bomb) or a shorter one is an error.

    Output is produced in bounded pieces, so memory never exceeds ``expected`` plus one piece.
    """
    pieces, produced = [], 0
    try:
        if compression == "bzip2":
            decompressor = bz2.BZ2Decompressor()
            piece = decompressor.decompress(stream, max_length=min(CHUNK, expected + 1))
        else:
            decompressor = zlib_ng.decompressobj()  # inflates about twice as fast as zlib
            piece = decompressor.decompress(stream, min(CHUNK, expected + 1))
        while True:
            pieces.append(piece)
            produced += len(piece)
            if produced > expected:
                raise ScmlError(f"{name}: {what} decompresses to more than the {expected} bytes its side needs "
                                f"(a damaged stream or a decompression bomb)")
            if decompressor.eof:
                break
            limit = min(CHUNK, expected - produced + 1)
            if compression == "bzip2":
                if decompressor.needs_input:
                    break
                piece = decompressor.decompress(b"", max_length=limit)
            else:
                if not decompressor.unconsumed_tail:
                    break
                piece = decompressor.decompress(decompressor.unconsumed_tail, limit)
    except (OSError, zlib.error, zlib_ng.error, EOFError, ValueError) as error:
        raise ScmlError(f"{name}: {what} is not a valid {compression} stream ({error})") from None
    if produced != expected:
        raise ScmlError(f"{name}: {what} decompresses to {produced} bytes; a {expected}-byte plane was expected "
                        f"(truncated stream or wrong side size)")
    return b"".join(pieces)


def _side_size(width: int, height: int, name: str, index: int) -> None:
    if not (0 < width <= MAX_EDGE and 0 < height <= MAX_EDGE) or width * height > MAX_PIXELS:
        raise ScmlError(f"{name}: side {index} has unsupported dimensions {width}x{height} "
                        f"(1-{MAX_EDGE} pixels a side, at most {MAX_PIXELS} pixels)")


def _read_cfd(cursor: _Cursor, pld: PLDFile) -> None:
    pld.cfd_version = cursor.float32("the CFD version")
    if pld.cfd_version != 1.0:
        raise ScmlError(f"{cursor.name}: CFD version {pld.cfd_version:g} is not 1.0 (the only one pixel+ reads)")
    while True:
        identifier = cursor.uint8("a CFD field id")
        if identifier == 0:
            return
        if identifier in INT_FIELDS:
            pld.fields[INT_FIELDS[identifier]] = cursor.int32(INT_FIELDS[identifier])
        elif identifier in FLOAT_FIELDS:
            value = cursor.float32(FLOAT_FIELDS[identifier])
            pld.fields[FLOAT_FIELDS[identifier]] = value if np.isfinite(value) else None
        elif identifier >= 101:
            length = cursor.uint32(f"the length of CFD field {identifier}")
            encoded = cursor.take(length, f"CFD field {identifier}")
            try:
                raw = base64.b64decode(encoded, validate=True)
            except (binascii.Error, ValueError):
                raise ScmlError(f"{cursor.name}: CFD field {identifier} is not base64") from None
            text = _text(raw)
            if identifier in TEXT_FIELDS:
                pld.fields[TEXT_FIELDS[identifier]] = text
            else:
                pld.unknown_text_fields[str(identifier)] = text
        else:
            raise ScmlError(f"{cursor.name}: unknown CFD field id {identifier} (its size is unknown, as it is to pixel+)")


def _text(raw: bytes) -> str:
    """UTF-8 when it decodes, else Latin-1 (pixel+ shows the bytes as Latin-1 characters)."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _normal_codes(stream, compression: str, height: int, width: int, name: str, what: str) -> np.ndarray:
    """uint16 codes H×W of a normal stream (all low bytes, then all high bytes)."""
    pixels = height * width
    planar = np.frombuffer(_inflate(stream, compression, 2 * pixels, name, what), np.uint8)
    codes = np.empty(pixels, np.uint16)
    codes.view(np.uint8)[0::2] = planar[:pixels]  # little-endian uint16: low byte first
    codes.view(np.uint8)[1::2] = planar[pixels:]
    return codes.reshape(height, width)


def _colour_texels(stream, compression: str, height: int, width: int, bits: int, name: str, what: str) -> np.ndarray:
    """Texels H×W×3 of a planar R, G, B stream: bytes, or little-endian uint16 for 16 bits."""
    depth = 2 if bits == 16 else 1
    data = _inflate(stream, compression, 3 * depth * height * width, name, what)
    planes = np.frombuffer(data, "<u2" if depth == 2 else np.uint8).reshape(3, height, width)
    texels = np.empty((height, width, 3), np.uint16 if depth == 2 else np.uint8)
    texels[...] = planes.transpose(1, 2, 0)
    return texels


def _read_side(cursor: _Cursor, index: int, jobs: list) -> Side:
    """Walk one side's header and blocks; the decompression of each stream is appended to ``jobs`` (callables)."""
    name = cursor.name
    version = cursor.tag(5, "the side header")
    if version not in SIDE_VERSIONS:
        raise ScmlError(f"{name}: side {index} has header {version!r}, not one of {', '.join(SIDE_VERSIONS)}")
    width, height = cursor.uint32("the side width"), cursor.uint32("the side height")
    _side_size(width, height, name, index)
    side = Side(width, height, version, cursor.uint32("offset X"), cursor.uint32("offset Y"))
    if version in VERSIONS_WITH_PIXEL_SIZE:
        side.mm_per_pixel = cursor.float32("the pixel size")
    pixels = width * height
    while cursor.position < cursor.end:
        tag = cursor.tag(4, "a block tag")
        size = cursor.uint32(f"the size of block {tag!r}")
        if tag in side.order:
            raise ScmlError(f"{name}: side {index} holds two {tag!r} blocks")
        if tag == "INFO":
            number = cursor.uint32("the INFO side number")
            side.info = (number, cursor.take(cursor.uint32("the INFO length"), "the INFO text"))
        elif tag in NORMAL_TAGS:
            stream = cursor.view(cursor.uint32(f"the {tag} length"), f"the {tag} stream")
            jobs.append(lambda tag=tag, stream=stream: side.normals.__setitem__(
                tag, _normal_codes(stream, NORMAL_TAGS[tag][0], height, width, name, f"side {index} {tag}")))
        elif tag in COLOUR_TAGS:
            bits = cursor.uint32(f"the {tag} bit count")
            minimum, maximum = cursor.float32(f"the {tag} min"), cursor.float32(f"the {tag} max")
            if not (1 <= bits <= 8 or bits == 16):
                raise ScmlError(f"{name}: side {index} {tag} has {bits} bits per value (1-8 or 16 are read)")
            stream = cursor.view(cursor.uint32(f"the {tag} length"), f"the {tag} stream")
            jobs.append(lambda tag=tag, stream=stream, block=(bits, minimum, maximum): side.colours.__setitem__(
                tag, ColourBlock(_colour_texels(stream, COLOUR_TAGS[tag][1], height, width, block[0], name,
                                                f"side {index} {tag}"), *block)))
        else:
            raise ScmlError(f"{name}: side {index} has an unknown block tag {tag!r} (pixel+ stops there too)")
        side.order.append(tag)
        side.block_sizes[tag] = size
    return side


def read_pld(path: Path) -> PLDFile:
    """Read a CUN or ZUN file; a one-line :class:`ScmlError` for anything it cannot hold."""
    path = Path(path)
    name = path.name
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ScmlError(f"{path}: cannot read ({error.strerror})") from None
    if data[:5] != MAGIC:
        raise ScmlError(f"{name}: not a PLD file (header {data[:5]!r}, expected b'CUN01')")
    cursor = _Cursor(data, name, 5)
    pld = PLDFile(sides=[], has_cfd=False)
    jobs = []
    while True:
        tag = cursor.tag(3, "a chunk tag (the file ends without EOF)")
        length = cursor.uint32(f"the length of chunk {tag!r}")
        if tag == "EOF":
            break
        if tag == "CFD":
            if pld.has_cfd:
                raise ScmlError(f"{name}: two CFD chunks")
            start = cursor.position
            inner = _Cursor(data, name, start, start + length if length else len(data))
            _read_cfd(inner, pld)
            if length and inner.position != start + length:
                raise ScmlError(f"{name}: the CFD chunk says {length} bytes but its fields take {inner.position - start}")
            cursor.position = inner.position
            pld.has_cfd = True
        elif tag == "CSP":
            if length == 0:
                continue  # pixel+ skips an empty side without giving it a number
            if len(pld.sides) == MAX_SIDES:
                raise ScmlError(f"{name}: more than {MAX_SIDES} sides")
            start = cursor.position
            cursor.view(length, f"side {len(pld.sides)}")  # the whole chunk must be in the file (checked, not copied)
            pld.sides.append(_read_side(_Cursor(data, name, start, start + length), len(pld.sides), jobs))
        else:
            raise ScmlError(f"{name}: unknown chunk tag {tag!r} at byte {cursor.position - 7}")
    if not pld.sides:
        raise ScmlError(f"{name}: the file holds no side (no CSP chunk)")
    # The structure is sound: inflate the streams on all cores (zlib-ng and bz2 release the GIL); the first
    # failing stream in file order is the one reported.
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        for result in [pool.submit(job) for job in jobs]:
            result.result()
    return pld


# ---------------------------------------------------------------- writing

def _compress(data: bytes, compression: str) -> bytes:
    return bz2.compress(data, 9) if compression == "bzip2" else zlib_ng.compress(data, 6)


def _text_field(identifier: int, text: str) -> bytes:
    try:
        raw = text.encode("utf-8")
    except UnicodeEncodeError:
        raw = text.encode("latin-1", "replace")
    encoded = base64.b64encode(raw)
    return struct.pack("<BI", identifier, len(encoded)) + encoded


def _cfd_bytes(pld: PLDFile) -> bytes:
    out = [struct.pack("<f", pld.cfd_version)]
    by_name = {v: k for k, v in {**INT_FIELDS, **FLOAT_FIELDS, **TEXT_FIELDS}.items()}
    for key, value in pld.fields.items():
        identifier = by_name.get(key)
        if identifier is None or value is None:
            continue
        if identifier in INT_FIELDS:
            out.append(struct.pack("<Bi", identifier, int(value)))
        elif identifier in FLOAT_FIELDS:
            out.append(struct.pack("<Bf", identifier, float(value)))
        else:
            out.append(_text_field(identifier, str(value)))
    for key, value in pld.unknown_text_fields.items():
        out.append(_text_field(int(key), str(value)))
    out.append(b"\x00")
    return b"".join(out)


def _block(tag: str, payload: bytes, size: int | None) -> bytes:
    return tag.encode("latin-1") + struct.pack("<I", len(payload) if size is None else size) + payload


def side_bytes(side: Side) -> bytes:
    """The payload of one ``CSP`` chunk; blocks in ``side.order`` (then any others), sizes as recorded or computed."""
    header = side.version.encode("latin-1") + struct.pack("<IIII", side.width, side.height, side.offset_x, side.offset_y)
    if side.version in VERSIONS_WITH_PIXEL_SIZE:
        header += struct.pack("<f", side.mm_per_pixel)
    tags = [t for t in side.order if t == "INFO" or t in side.normals or t in side.colours]
    tags += [t for t in (*side.normals, *side.colours) if t not in tags]
    if side.info is not None and "INFO" not in tags:
        tags.insert(0, "INFO")
    blocks = []
    for tag in tags:
        size = side.block_sizes.get(tag)
        if tag == "INFO":
            number, text = side.info
            payload = struct.pack("<II", number, len(text)) + bytes(text)
        elif tag in side.normals:
            codes = np.ascontiguousarray(side.normals[tag], np.uint16)
            planar = np.concatenate([(codes & 0xFF).astype(np.uint8).ravel(), (codes >> 8).astype(np.uint8).ravel()])
            stream = _compress(planar.tobytes(), NORMAL_TAGS[tag][0])
            payload = struct.pack("<I", len(stream)) + stream
        else:
            block = side.colours[tag]
            dtype = "<u2" if block.bits == 16 else np.uint8
            planes = np.ascontiguousarray(np.asarray(block.texels).transpose(2, 0, 1)).astype(dtype)
            stream = _compress(planes.tobytes(), COLOUR_TAGS[tag][1])
            payload = struct.pack("<Iff", block.bits, block.minimum, block.maximum) + struct.pack("<I", len(stream)) + stream
        if size is not None and size != len(payload):
            size = None  # the content changed: a recorded size no longer describes it
        blocks.append(_block(tag, payload, size))
    return header + b"".join(blocks)


def pld_bytes(pld: PLDFile) -> bytes:
    """The bytes of a CUN/ZUN file."""
    if not 1 <= len(pld.sides) <= MAX_SIDES:
        raise ScmlError(f"a PLD file holds 1 to {MAX_SIDES} sides, not {len(pld.sides)}")
    out = [MAGIC]
    if pld.has_cfd:
        cfd = _cfd_bytes(pld)
        out.append(b"CFD" + struct.pack("<I", len(cfd)) + cfd)
    for side in pld.sides:
        payload = side_bytes(side)
        out.append(b"CSP" + struct.pack("<I", len(payload)) + payload)
    out.append(b"EOF" + struct.pack("<I", 0))
    return b"".join(out)


def write_pld(path: Path, pld: PLDFile) -> None:
    """Write ``pld`` atomically (temporary file in the target folder, then rename)."""
    from ..atomic_write import write_bytes_atomically
    write_bytes_atomically(path, pld_bytes(pld))
