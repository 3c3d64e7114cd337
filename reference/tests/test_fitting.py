"""Fitters recover what generated the data; bad light layouts are refused or warned about."""
import math
import warnings

import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import hsh_basis, ptm_basis
from scml.errors import FitError, ScmlWarning
from scml.fit import fit_hsh, fit_lambertian, fit_ptm
from scml.metrics import angular_error
from scml.scenes import ring_layout, sphere, synthrti_dome

RNG = np.random.default_rng(3)


def stack_from(coefficients, basis):
    """N×H×W×C images from H×W×C×M coefficients and an N×M design matrix."""
    return np.einsum("hwcm,nm->nhwc", coefficients, basis)


def test_ptm_rgb_recovers_generating_coefficients():
    directions = synthrti_dome()
    truth = RNG.normal(scale=0.2, size=(5, 7, 3, 6)).astype(np.float32)
    model = fit_ptm(ArrayAcquisition(directions, stack_from(truth, ptm_basis(directions))))
    np.testing.assert_allclose(model.coefficients, truth, atol=2e-5)


@pytest.mark.parametrize("order", [1, 2, 3])
def test_hsh_recovers_generating_coefficients(order):
    directions = synthrti_dome()
    truth = RNG.normal(scale=0.2, size=(4, 6, 3, (order + 1) ** 2)).astype(np.float32)
    model = fit_hsh(ArrayAcquisition(directions, stack_from(truth, hsh_basis(directions, order))), order)
    np.testing.assert_allclose(model.coefficients, truth, atol=2e-5)


def test_ptm_lrgb_reproduces_a_separable_scene():
    directions = synthrti_dome()
    luminance = RNG.normal(scale=0.2, size=(4, 5, 6))
    colour = RNG.uniform(0.2, 1.0, size=(4, 5, 3))
    coefficients = colour[..., None] * luminance[:, :, None, :]
    stack = stack_from(coefficients, ptm_basis(directions))
    model = fit_ptm(ArrayAcquisition(directions, stack), "lrgb")
    light = np.array([0.3, -0.2, math.sqrt(1 - 0.13)])
    expected = np.clip(np.einsum("hwcm,m->hwc", coefficients, ptm_basis(light)), 0, 1)
    np.testing.assert_allclose(model.relight(light), expected, atol=1e-5)


def test_least_squares_photometric_stereo_is_exact_without_shadows():
    scene = sphere(size=48, seed=2)
    directions = ring_layout([(60, 8), (75, 6)], zenith=True)
    tilted = scene.normals[..., 2] > math.cos(math.radians(25))
    stack = scene.render(directions)
    assert np.all(np.einsum("hwc,nc->nhw", scene.normals, directions)[:, tilted] > 0)
    model = fit_lambertian(ArrayAcquisition(directions, stack, signal="linear"), "ls")
    assert angular_error(model.normals(), scene.normals, tilted) < 0.1
    np.testing.assert_allclose(model.albedo[tilted], scene.albedo[tilted], atol=1e-4)


def test_robust_photometric_stereo_rejects_attached_shadows_and_highlights():
    scene = sphere(size=48, seed=4, specular=0.3)
    directions = synthrti_dome()
    acquisition = ArrayAcquisition(directions, scene.render(directions), signal="linear")
    mask = scene.normals[..., 2] < 0.999
    robust = angular_error(fit_lambertian(acquisition, "robust").normals(), scene.normals, mask)
    plain = angular_error(fit_lambertian(acquisition, "ls").normals(), scene.normals, mask)
    assert robust < 1.0
    assert robust < plain / 5


def test_a_model_with_more_terms_than_lights_is_refused():
    directions = ring_layout([(40, 12)])
    with pytest.raises(FitError, match="at least 16 lights"):
        fit_hsh(ArrayAcquisition(directions, np.zeros((12, 2, 2, 3))), 3)


def test_an_ill_conditioned_layout_warns_and_regularises():
    directions = ring_layout([(50, 6), (60, 6), (70, 6)], zenith=True)
    truth = RNG.normal(scale=0.1, size=(2, 2, 3, 16))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = fit_hsh(ArrayAcquisition(directions, stack_from(truth, hsh_basis(directions, 3))), 3)
    assert any(issubclass(w.category, ScmlWarning) and "ill-conditioned" in str(w.message) for w in caught)
    assert np.all(np.isfinite(model.coefficients))
    assert model.condition > 1e3


def test_ptm_normal_is_the_maximum_of_the_polynomial():
    normal = np.array([0.3, -0.4, math.sqrt(1 - 0.25)])
    # L(l) = -(lu - nx)^2 - (lv - ny)^2 expands to a PTM with its maximum at (nx, ny).
    a = np.array([-1.0, -1.0, 0.0, 2 * normal[0], 2 * normal[1], -(normal[0] ** 2 + normal[1] ** 2)])
    from scml.models import ptm_normals
    np.testing.assert_allclose(ptm_normals(a[None, None, :])[0, 0], normal, atol=1e-6)


def test_ptm_normal_falls_back_to_the_rim():
    a = np.array([1.0, 1.0, 0.0, 0.5, 0.0, 0.0])  # a minimum, not a maximum: the rim holds the maximum
    from scml.models import ptm_normals
    normal = ptm_normals(a[None, None, :])[0, 0]
    np.testing.assert_allclose(normal, [1.0, 0.0, 0.0], atol=1e-3)


def test_hsh_three_light_normals_of_a_lambertian_fit():
    scene = sphere(size=32, seed=5)
    directions = ring_layout([(45, 12), (65, 8)], zenith=True)
    inner = scene.normals[..., 2] > math.cos(math.radians(20))
    model = fit_hsh(ArrayAcquisition(directions, scene.render(directions)), 2)
    assert angular_error(model.normals(), scene.normals, inner) < 5.0
