"""The PNG writer's row filters: Paeth bytes as the PNG specification defines them, and lossless round trips."""
import io

import numpy as np
import png
import pytest
from PIL import Image

from scml.gltf._png_filter_kernel import paeth_filter
from scml.imageio import encode_png


def paeth_by_the_book(raw: np.ndarray, step: int) -> np.ndarray:
    """Filter type 4 written out byte by byte from the PNG specification (section 9.4)."""
    raw = raw.astype(np.int64)
    out = np.zeros((raw.shape[0], raw.shape[1] + 1), np.uint8)
    out[:, 0] = 4
    for y in range(raw.shape[0]):
        for i in range(raw.shape[1]):
            a = raw[y, i - step] if i >= step else 0
            b = raw[y - 1, i] if y else 0
            c = raw[y - 1, i - step] if y and i >= step else 0
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            predictor = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            out[y, i + 1] = (raw[y, i] - predictor) % 256
    return out


@pytest.mark.parametrize("shape, step", [((9, 21), 3), ((6, 8), 1), ((5, 24), 4), ((7, 30), 6), ((1, 9), 3),
                                         ((4, 2), 3), ((3, 12), 8)])
def test_paeth_filter_matches_the_specification(shape, step):
    rng = np.random.default_rng(sum(shape) + step)
    # Smooth ramps with noise: ties between the three predictors happen often, so the tie order is exercised.
    raw = (np.add.outer(np.arange(shape[0]), np.arange(shape[1])) * 3 + rng.integers(0, 3, shape)).astype(np.uint8)
    raw[0, 0] = 255
    out = np.empty((shape[0], shape[1] + 1), np.uint8)
    paeth_filter(raw, step, out)
    np.testing.assert_array_equal(out, paeth_by_the_book(raw, step))
    noise = rng.integers(0, 256, shape, dtype=np.uint8)
    paeth_filter(noise, step, out)
    np.testing.assert_array_equal(out, paeth_by_the_book(noise, step))


@pytest.mark.parametrize("strategy", ["default", "rle", "huffman"])
@pytest.mark.parametrize("row_filter", ["up", "paeth"])
@pytest.mark.parametrize("shape, dtype", [((13, 17, 3), np.uint8), ((11, 6), np.uint8), ((9, 10, 4), np.uint8),
                                          ((8, 7, 3), np.uint16), ((6, 5, 1), np.uint16)])
def test_png_round_trips_with_either_filter_and_every_strategy(row_filter, strategy, shape, dtype):
    rng = np.random.default_rng(7)
    pixels = rng.integers(0, np.iinfo(dtype).max + 1, shape).astype(dtype)
    data = encode_png(pixels, row_filter=row_filter, level=2, strategy=strategy)
    # pypng undoes every filter type itself and reads 16-bit colour, which Pillow narrows to 8 bits.
    width, height, rows, info = png.Reader(bytes=data).read()
    decoded = np.vstack([np.asarray(row, np.int64) for row in rows]).reshape(shape)
    assert info["bitdepth"] == 8 * np.dtype(dtype).itemsize
    np.testing.assert_array_equal(decoded, pixels)
    with Image.open(io.BytesIO(data)) as image:  # and a second, independent decoder
        if dtype == np.uint8:
            np.testing.assert_array_equal(np.asarray(image).reshape(shape), pixels)


def test_an_unknown_filter_or_strategy_is_refused():
    with pytest.raises(ValueError):
        encode_png(np.zeros((2, 2), np.uint8), row_filter="average")
    with pytest.raises(ValueError, match="strategy"):
        encode_png(np.zeros((2, 2), np.uint8), strategy="fixed")
