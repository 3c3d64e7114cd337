"""PCA-RBF: exact in its span, kernel weights as the spec defines, ycc variant, normals."""
import math

import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import median_nearest_chord, rbf_weights
from scml.fit import fit_rbf
from scml.fit.rbf import default_sigma
from scml.metrics import angular_error
from scml.scenes import ring_layout, sphere, synthrti_dome


def low_rank_stack(n_lights, k, seed=0):
    rng = np.random.default_rng(seed)
    mean = rng.uniform(0.3, 0.6, size=(n_lights, 3))
    components = rng.normal(scale=0.05, size=(k, n_lights, 3))
    coefficients = rng.normal(size=(6, 7, k))
    stack = mean[:, None, None, :] + np.einsum("hwk,knc->nhwc", coefficients, components)
    return stack


def test_rbf_reproduces_data_in_its_span_at_the_capture_lights():
    directions = synthrti_dome()
    stack = low_rank_stack(len(directions), 3)
    model = fit_rbf(ArrayAcquisition(directions, stack), components=3, sigma=0.02, smooth=False)
    for i in (0, 17, 48):
        np.testing.assert_allclose(model.relight(directions[i]), np.clip(stack[i], 0, 1), atol=1e-4)


def test_rbf_ycc_reproduces_data_in_its_span():
    directions = synthrti_dome()
    stack = low_rank_stack(len(directions), 2, seed=1)
    model = fit_rbf(ArrayAcquisition(directions, stack), components=6, color_model="ycc", sigma=0.02, smooth=False)
    assert model.components == [6, 2, 2]
    np.testing.assert_allclose(model.relight(directions[5]), np.clip(stack[5], 0, 1), atol=2e-3)


def test_kernel_weights_follow_the_spec():
    centres = ring_layout([(30, 8)], zenith=True)
    light = np.array([0.1, 0.2, math.sqrt(0.95)])
    sigma = 0.5
    weights = rbf_weights(light, centres, sigma, cutoff=0.001)
    u = np.exp(-np.sum((centres - light) ** 2, axis=1) / sigma ** 2)
    w = u / u.sum()
    w = np.where(w > 0.001, w, 0)
    np.testing.assert_allclose(weights, w / w.sum(), rtol=1e-12)
    assert rbf_weights(light, centres, 1e-4, cutoff=0.001).tolist() == [0.0] * 8 + [1.0]  # nearest centre


def test_default_sigma_follows_the_measured_rule():
    directions = synthrti_dome()
    assert default_sigma(directions) == pytest.approx(0.6 * median_nearest_chord(directions))
    assert median_nearest_chord(directions) == pytest.approx(0.342, abs=0.01)


def test_rbf_normals_by_photometric_stereo_on_its_responses():
    scene = sphere(size=32, seed=3)
    directions = ring_layout([(45, 12), (65, 8)], zenith=True)
    model = fit_rbf(ArrayAcquisition(directions, scene.render(directions), signal="linear"), components=8)
    inner = scene.normals[..., 2] > math.cos(math.radians(20))
    assert angular_error(model.normals(), scene.normals, inner) < 1.0


def test_cross_validated_sigma_is_the_exact_leave_one_light_out_error():
    from scml.fit.rbf import cross_validated_sigma
    directions = synthrti_dome()
    rng = np.random.default_rng(4)
    responses = rng.uniform(0.1, 0.9, size=(len(directions), 500, 3))  # light, pixel, channel
    flat = responses.transpose(1, 0, 2).reshape(500, -1)
    means, covariance = responses.mean(axis=1), np.cov(flat, rowvar=False, bias=True)
    factors = (0.4, 0.8, 1.6)
    sigma, errors = cross_validated_sigma(directions, means, covariance, factors)
    chord = median_nearest_chord(directions)
    for factor in factors:
        squared = []
        for light in range(len(directions)):
            others = np.delete(np.arange(len(directions)), light)
            weights = rbf_weights(directions[light], directions[others], factor * chord)
            predicted = np.einsum("i,ipc->pc", weights, responses[others])
            squared.append(np.mean((responses[light] - predicted) ** 2))
        assert errors[factor] == pytest.approx(math.sqrt(np.mean(squared)), rel=1e-9)
    assert sigma == pytest.approx(min(errors, key=errors.get) * chord)


def test_rbf_chooses_a_wide_kernel_for_smooth_shading_and_records_it():
    from scml.fit.rbf import SIGMA_FACTORS
    scene = sphere(size=24, seed=5)
    directions = synthrti_dome()
    acquisition = ArrayAcquisition(directions, np.clip(scene.render(directions), 0, 1))
    model = fit_rbf(acquisition, components=6, smooth=False)
    chord = median_nearest_chord(directions)
    assert any(model.sigma == pytest.approx(f * chord) for f in SIGMA_FACTORS)
    # Lambertian shading varies slowly with the light: the narrowest kernel would interpolate it worst.
    assert model.sigma > min(SIGMA_FACTORS) * chord
