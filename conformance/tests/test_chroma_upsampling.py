"""SCML-QUANT-15, the texels of subsampled JPEG planes, written once more from the spec's text.

The suite's decoder (and the reference decoder) take JPEG texels from Pillow,
that is libjpeg-turbo.  These tests show that libjpeg-turbo gives exactly the
texels SCML-QUANT-15 defines, that a decoder written from the text alone
passes the 4:2:0 case, and that the case tells the spec's upsampling from
the plausible wrong ones (nearest, co-sited, one phase rounded like the other).
"""
import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml_conformance import runner
from scml_conformance.mutants import DECODER_MUTANTS, Chroma420Decoder, _bt601_rgb

SUITE = Path(__file__).resolve().parents[1]
CASE = next(case for case in json.loads((SUITE / "manifest.json").read_text())["cases"]
            if case["id"] == "decoder-hsh-1-jpeg420")


def _neighbours(samples: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples before and after each one along ``axis``, the first and last repeated beyond the edges."""
    count = samples.shape[axis]
    before = np.take(samples, [0] + list(range(count - 1)), axis)
    after = np.take(samples, list(range(1, count)) + [count - 1], axis)
    return before, after


def _interleave(even: np.ndarray, odd: np.ndarray, axis: int) -> np.ndarray:
    out = np.stack([even, odd], axis + 1)
    shape = list(even.shape)
    shape[axis] *= 2
    return out.reshape(shape)


def quant_15_upsampled(chroma: np.ndarray, vertical: bool, width: int, height: int) -> np.ndarray:
    """Chroma (rows x columns, integers) upsampled to height x width as SCML-QUANT-15 says: 4:2:0 when
    ``vertical``, else 4:2:2; samples repeated when the chroma is at most 2 wide."""
    c = chroma.astype(np.int64)
    if c.shape[1] <= 2:
        return c.repeat(2 if vertical else 1, 0).repeat(2, 1)[:height, :width]
    if vertical:
        above, below = _neighbours(c, 0)
        v = _interleave(3 * c + above, 3 * c + below, 0)
        left, right = _neighbours(v, 1)
        return _interleave((3 * v + left + 8) // 16, (3 * v + right + 7) // 16, 1)[:height, :width]
    left, right = _neighbours(c, 1)
    return _interleave((3 * c + left + 1) // 4, (3 * c + right + 2) // 4, 1)[:height, :width]


def _jpeg(texels: np.ndarray, subsampling: int, quality: int) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(texels).save(buffer, format="JPEG", quality=quality, subsampling=subsampling)
    return buffer.getvalue()


def _decoded_ycbcr(data: bytes) -> np.ndarray:
    image = Image.open(io.BytesIO(data))
    image.draft("YCbCr", image.size)  # the full-size decode, before the colour conversion
    return np.asarray(image).astype(np.int64)


def _texels(rng, height: int, width: int, kind: int) -> np.ndarray:
    if kind == 0:
        return rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    blocks = rng.choice([16, 240], size=(-(-height // 3), -(-width // 3), 3))  # sharp colour edges
    return blocks.repeat(3, 0).repeat(3, 1)[:height, :width].astype(np.uint8)


def test_libjpeg_turbo_upsamples_4_2_0_exactly_as_scml_quant_15_defines():
    rng = np.random.default_rng(15)
    sizes = [(h, w) for w in range(2, 9) for h in (2, 3, 9)] + [tuple(rng.integers(2, 80, 2)) for _ in range(30)]
    for index, (height, width) in enumerate(sizes):
        data = _jpeg(_texels(rng, height, width, index % 2), 2, int(rng.integers(50, 101)))
        parts = Image.open(io.BytesIO(data))
        assert [layer[1:3] for layer in parts.layer] == [(2, 2), (1, 1), (1, 1)]
        # the stored chroma: libjpeg-turbo's half-scale decode needs no upsampling of it
        parts.draft("YCbCr", (max(1, width // 2), max(1, height // 2)))
        stored = np.asarray(parts).astype(np.int64)[..., 1:]
        assert stored.shape[:2] == (-(-height // 2), -(-width // 2))
        decoded = _decoded_ycbcr(data)
        for k in range(2):
            expected = quant_15_upsampled(stored[..., k], True, width, height)
            assert np.array_equal(decoded[..., 1 + k], expected), (height, width, k)


def _consistent_422_row(row: np.ndarray, even: int, odd: int) -> bool:
    """Whether some integer chroma row upsamples to ``row`` under 4:2:2 rounding ``even``/``odd`` (a search over
    the pairs of neighbouring samples, since the stored 4:2:2 chroma cannot be read through Pillow)."""
    values = np.arange(256)
    a, b = values[:, None], values[None, :]
    width = len(row)
    if -(-width // 2) <= 2:
        return bool(np.all(row[0::2] == row[1::2][:len(row[0::2])])) if width > 1 else True
    alive = ((4 * values + even) >> 2) == row[0]
    for i in range(-(-width // 2) - 1):
        allowed = np.ones((256, 256), bool)
        if 2 * i + 1 < width:
            allowed &= ((3 * a + b + odd) >> 2) == row[2 * i + 1]
        if 2 * i + 2 < width:
            allowed &= ((3 * b + a + even) >> 2) == row[2 * i + 2]
        alive = (alive[:, None] & allowed).any(0)
    if width % 2 == 0:
        alive &= ((4 * values + odd) >> 2) == row[width - 1]
    return bool(alive.any())


def test_libjpeg_turbo_4_2_2_rows_are_those_of_scml_quant_15_rounding_and_not_of_another():
    rng = np.random.default_rng(22)
    consistent = {"+1/+2 (SCML-QUANT-15)": 0, "+2/+1": 0}
    trials = 16
    for index in range(trials):
        height, width = int(rng.integers(1, 12)), int(rng.integers(6, 50))
        data = _jpeg(_texels(rng, height, width, index % 2), 1, int(rng.integers(50, 101)))
        assert [layer[1:3] for layer in Image.open(io.BytesIO(data)).layer] == [(2, 1), (1, 1), (1, 1)]
        decoded = _decoded_ycbcr(data)
        for name, (even, odd) in (("+1/+2 (SCML-QUANT-15)", (1, 2)), ("+2/+1", (2, 1))):
            consistent[name] += all(_consistent_422_row(decoded[r, :, k], even, odd)
                                    for r in range(height) for k in (1, 2))
    assert consistent["+1/+2 (SCML-QUANT-15)"] == trials and consistent["+2/+1"] < trials // 2, consistent


class _FromTheText(Chroma420Decoder):
    """JPEG texels from Y, the stored chroma, SCML-QUANT-15's upsampling and SCML-QUANT-12's conversion."""

    def upsampled_rgb(self, luma, chroma, height, width):
        upsampled = np.stack([quant_15_upsampled(chroma[..., k], True, width, height) for k in range(2)], -1)
        return _bt601_rgb(luma, upsampled.astype(np.float64))


def test_a_decoder_written_from_the_text_passes_the_4_2_0_case():
    passed, detail = runner.judge_decoder_in_process(CASE, _FromTheText().evaluate)
    assert passed, detail


@pytest.mark.parametrize("name", ["jpeg-chroma-nearest", "jpeg-chroma-cosited", "jpeg-chroma-rounding"])
def test_nearest_co_sited_and_misrounded_chroma_fail_the_4_2_0_case(name):
    passed, detail = runner.judge_decoder_in_process(CASE, DECODER_MUTANTS[name].make().evaluate)
    assert not passed, detail


def test_the_4_2_0_case_has_sharp_chroma_edges_and_a_4_2_0_plane():
    document = json.loads((SUITE / CASE["path"]).read_text())
    import base64
    jpegs = [base64.b64decode(image["uri"].split(",", 1)[1]) for image in document["images"]
             if image["uri"].startswith("data:image/jpeg")]
    assert len(jpegs) == 1
    assert [layer[1:3] for layer in Image.open(io.BytesIO(jpegs[0])).layer] == [(2, 2), (1, 1), (1, 1)]
    chroma = _decoded_ycbcr(jpegs[0])[..., 1:]
    assert np.abs(np.diff(chroma, axis=1)).max() > 40 and np.abs(np.diff(chroma, axis=0)).max() > 40
