"""Deep mode on the largest untiled view the specification allows (SCML-VIEW-2): 16 384 × 16 384 pixels.

The view's PNG planes are constant colours written straight as a zlib stream (a few MB each, built in about a
second), so the test costs what the validator costs. ``scml-validate --deep`` runs in a fresh process under the
address-space ceiling of ``hostile_runner.py`` (3 GiB): a deep mode that refused the view through Pillow's
decompression-bomb limit would report an error, and one that decoded a whole image into float64 (6 GiB for one
RGB plane) or float32 (3 GiB) would exceed the ceiling or the peak bound asserted here.
"""
import json
import math
import struct
import sys
import zlib
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_hardening import no_fault, run  # noqa: E402

from scml_validator.deep import DECODE_BUDGET_BYTES

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
from gltf_builder import Builder  # noqa: E402

SIDE = 16384
ROWS_PER_BLOCK = 256
# the interpreter, numpy and the report beside the decode budget; far below one float32 copy of a plane (3 GiB)
OVERHEAD_BYTES = 320 << 20
CPU_SECONDS = 60


def _chunk(tag: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)


def constant_png(width: int, height: int, pixel: bytes) -> bytes:
    """An 8-bit RGB PNG of one colour, every row after the first filtered 'Up' to zeros.

    Deflate after a full flush does not depend on earlier data, so one compressed block of zero rows is repeated
    instead of compressing 800 MB; the Adler-32 of the whole stream is computed over the same blocks.
    """
    first = b"\x00" + pixel * width
    zero_row = b"\x02" + bytes(len(pixel) * width)
    block = zero_row * ROWS_PER_BLOCK
    blocks, rest = divmod(height - 1, ROWS_PER_BLOCK)
    deflate = zlib.compressobj(1, zlib.DEFLATED, -15)
    head = deflate.compress(first) + deflate.flush(zlib.Z_FULL_FLUSH)
    repeated = deflate.compress(block) + deflate.flush(zlib.Z_FULL_FLUSH)
    assert deflate.compress(block) + deflate.flush(zlib.Z_FULL_FLUSH) == repeated, "zlib output depends on history"
    tail = deflate.compress(zero_row * rest) + deflate.flush(zlib.Z_FINISH)
    checksum = zlib.adler32(first)
    for _ in range(blocks):
        checksum = zlib.adler32(block, checksum)
    checksum = zlib.adler32(zero_row * rest, checksum)
    stream = b"\x78\x01" + head + repeated * blocks + tail + struct.pack(">I", checksum)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", stream) + _chunk(b"IEND", b"")


def _texture(builder: Builder, data: bytes) -> int:
    index = len(builder.gltf["images"])
    uri = f"{builder.name}_{index}.png"
    builder.files[uri] = data
    builder.gltf["images"].append({"uri": uri})
    builder.gltf["textures"].append({"source": index, "sampler": 0})
    return index


def write_view(folder: Path) -> Path:
    """A valid 16 384² photometric-stereo view: albedo and normal maps, also the core baseColor and normal textures."""
    builder = Builder("deep16k")
    builder.root["acquisitions"] = [{"lights": [
        {"direction": [round(math.cos(a) * 0.5, 6), round(math.sin(a) * 0.5, 6), 0.866025]}
        for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]}]
    albedo = _texture(builder, constant_png(SIDE, SIDE, bytes((180, 150, 120))))
    normal = _texture(builder, constant_png(SIDE, SIDE, bytes((128, 128, 255))))
    maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": albedo}},
            {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal}}]
    model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
    builder.add_view(SIDE, SIDE, {"models": [model], "maps": maps}, base_color=albedo, normal=normal, acquisition=0)
    return builder.write(folder)


def test_the_constant_png_decodes_to_its_colour():
    import io

    import numpy as np
    from PIL import Image
    with Image.open(io.BytesIO(constant_png(300, 700, bytes((1, 2, 3))))) as image:
        pixels = np.asarray(image)
    assert pixels.shape == (700, 300, 3) and (pixels == [1, 2, 3]).all()


@pytest.mark.slow  # about 10 s on an idle machine; make test runs slow tests too (only -m "not slow" skips it)
def test_deep_mode_validates_a_16384_view_within_its_memory_budget(tmp_path):
    path = write_view(tmp_path / "deep16k")
    assert sum(p.stat().st_size for p in path.parent.iterdir()) < 20 << 20
    status, report, usage = run(path, "--format", "json", "--deep", timeout=600)
    no_fault(report)
    errors = [m for m in report["issues"]["messages"] if m["severity"] == 0]
    warnings = {m["code"] for m in report["issues"]["messages"] if m["severity"] == 1}
    assert status == 0 and errors == [], errors
    assert warnings == {"VIEW_LARGE"}, warnings  # SCML-VIEW-2: above 8192 a view should be tiled; it need not be
    assert usage["peak"] < DECODE_BUDGET_BYTES + OVERHEAD_BYTES, usage
    # CPU seconds, not wall time: on a machine shared by several test sessions the wall time measures the others
    assert usage["cpu"] < CPU_SECONDS, usage
