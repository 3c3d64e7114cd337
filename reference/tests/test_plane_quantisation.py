"""All of a model's planes quantised in one pass, and normals derived band by band, give what the
plane-by-plane quantisation and the whole-image normals give, bit for bit."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from scml.bases import hsh_basis
from scml.gltf.encode import _plane_image, _submit_planes, channel_groups, term_planes
from scml.gltf.quantize import quantize, quantize_channels
from scml import models
from scml.models import HSHModel, PTMModel, _normalise_field, _ptm_normals_chunk, channel_mean


class _Inline:
    """An executor that runs each job at once (the results do not depend on the threads)."""

    def submit(self, function, *args):
        from concurrent.futures import Future
        future = Future()
        future.set_result(function(*args))
        return future


def _coefficients(seed: int, shape=(37, 53, 12)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    values = rng.standard_normal(shape).astype(np.float32)
    values[..., 3] = 0.25  # a constant channel: scale 1
    # channel 5 spans [0, 255] and holds every k + 1/2: at 8 bits many land exactly on half a level, where
    # the rounding must go to the even texel as np.rint does
    values[..., 5] = np.clip(np.abs(values[..., 5]) * 80, 0, 255)
    values[0, 0, 5], values[0, 1, 5] = 0.0, 255.0
    values[1, :51, 5] = np.arange(51) + 0.5
    return values


def test_the_coefficients_hold_exact_half_levels():
    halves = (_coefficients(0)[1, :51, 5].astype(np.float64) - 0.0) / 255.0 * 255
    assert np.count_nonzero(halves % 1 == 0.5) > 20


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("workers", [1, 3])
def test_quantising_every_channel_at_once_matches_each_group_alone(bits, workers):
    values = _coefficients(bits + workers)
    texels, offsets, scales = quantize_channels(values, bits, workers=workers)
    for group in channel_groups(values.shape[-1], 4) + [[5], [0, 1, 2]]:
        expected, expected_offsets, expected_scales, _ = quantize(values[..., group], bits)
        assert np.array_equal(texels[..., group], expected), group
        assert [offsets[i] for i in group] == expected_offsets
        assert [scales[i] for i in group] == expected_scales


@pytest.mark.parametrize("term_major", [False, True])
@pytest.mark.parametrize("bits, jpeg", [(8, None), (16, None), (8, 85)])
def test_planes_quantised_together_are_the_bytes_of_planes_quantised_alone(bits, jpeg, term_major):
    values = _coefficients(7)
    coefficients = values.reshape(values.shape[:2] + (3, 4))  # HSH1: 4 terms per channel, channel-major
    if term_major:  # as the shared pass leaves them: each term's plane contiguous
        coefficients = np.moveaxis(np.ascontiguousarray(np.moveaxis(coefficients, -1, 0)), 0, -1)
    model = HSHModel(coefficients, 1)
    assert (term_planes(model) is not None) == term_major
    together = [(group, future.result()) for group, future in _submit_planes(_Inline(), model, bits, jpeg)]
    alone = [(group, _plane_image(values[..., group], bits, jpeg)) for group in channel_groups(values.shape[-1], 4)]
    assert [g for g, _ in together] == [g for g, _ in alone]
    for (group, got), (_, expected) in zip(together, alone):
        assert got == expected, group


@pytest.mark.parametrize("compiled", [False, True])
def test_hsh_normals_follow_the_whole_image_formula(compiled, monkeypatch):
    monkeypatch.setattr(models, "COMPILED_NORMALS_PIXELS", 0 if compiled else 1 << 40)
    if not compiled:
        monkeypatch.delitem(sys.modules, "numba", raising=False)  # restored after the test
    rng = np.random.default_rng(3)
    coefficients = (rng.standard_normal((70, 41, 3, 9)) * 0.3).astype(np.float32)
    coefficients[5, 7] = 0.0  # a zero luminance gradient: the fallback normal
    theta = math.pi / 4
    lights = np.array([[math.sin(theta) * math.cos(p), math.sin(theta) * math.sin(p), math.cos(theta)]
                       for p in (math.pi / 6, 5 * math.pi / 6, 3 * math.pi / 2)])
    luminance = channel_mean(coefficients) @ hsh_basis(lights, 2).T.astype(np.float32)
    expected = _normalise_field(luminance @ np.linalg.inv(lights).T.astype(np.float32))
    got = HSHModel(coefficients, 2).normals()
    # float32 sums in term order against BLAS's: a few units in the last place, far below a 16-bit level (3e-5)
    assert got.dtype == np.float32 and np.abs(got - expected).max() < 2e-6
    assert np.array_equal(got[5, 7], [0, 0, 1])


def test_hsh_normals_are_the_same_floats_compiled_and_in_numpy(monkeypatch):
    rng = np.random.default_rng(5)
    coefficients = (rng.standard_normal((53, 37, 3, 16)) * 0.3).astype(np.float32)
    coefficients[2, 3] = 0.0
    monkeypatch.setattr(models, "COMPILED_NORMALS_PIXELS", 0)
    compiled = HSHModel(coefficients, 3).normals()
    # Term-major coefficients, as the shared pass leaves them, take the loop along each term's plane: the same floats.
    term_major = np.moveaxis(np.ascontiguousarray(np.moveaxis(coefficients, -1, 0)), 0, -1)
    assert np.array_equal(HSHModel(term_major, 3).normals(), compiled)
    monkeypatch.setattr(models, "PIXEL_CHUNK", 500)  # several chunks, the last one part-filled
    assert np.array_equal(HSHModel(term_major, 3).normals(), compiled)
    monkeypatch.setattr(models, "COMPILED_NORMALS_PIXELS", 1 << 40)
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    assert np.array_equal(HSHModel(coefficients, 3).normals(), compiled)


@pytest.mark.parametrize("compiled", [False, True])
def test_ptm_normals_by_bands_equal_the_whole_image_formula(compiled, monkeypatch):
    monkeypatch.setattr(models, "COMPILED_NORMALS_PIXELS", 0 if compiled else 1 << 40)
    if not compiled:
        monkeypatch.delitem(sys.modules, "numba", raising=False)
    rng = np.random.default_rng(4)
    coefficients = (rng.standard_normal((66, 29, 3, 6)) * 0.3).astype(np.float32)
    coefficients[..., 0:2] = -np.abs(coefficients[..., 0:2])  # many interior maxima besides the rim ones
    expected = _ptm_normals_chunk(channel_mean(coefficients).reshape(-1, 6).astype(np.float64))
    got = PTMModel(coefficients).normals()
    assert np.array_equal(got.reshape(-1, 3), expected.astype(np.float32))

