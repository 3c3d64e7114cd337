"""fit_bilinear: PCA-RBF's smoothed basis sampled on the octahedral grid (SCML-BLN-1)."""
import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import linear_to_srgb
from scml.fit import fit_bilinear, fit_rbf
from scml.fit.bilinear import grid_directions
from scml.fit.rbf import pca_fit
from scml.fit.smoothing import Smoother
from scml.models import bilinear_weights
from scml.scenes import relief, ring_layout, synthrti_dome


@pytest.mark.parametrize("resolution", [2, 5, 32])
def test_each_grid_direction_is_its_own_node_under_the_spec_map(resolution):
    directions = grid_directions(resolution)
    assert directions.shape == (resolution * resolution, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert np.all(directions[:, 2] >= 0)
    for index, direction in enumerate(directions):
        weights = bilinear_weights(direction, resolution)
        assert weights[index] == pytest.approx(1.0, abs=1e-9), index


@pytest.fixture(scope="module")
def specular_relief():
    scene = relief(size=40, seed=6, specular=0.3, shininess=12)
    lights = synthrti_dome()
    return ArrayAcquisition(lights, linear_to_srgb(scene.render(lights)), signal="srgb")


def basis_error(model, smooth_means, smooth_components, directions) -> float:
    """Largest difference between the model's blended basis and the smooth basis at ``directions``."""
    worst = 0.0
    for mean, components, direction in zip(smooth_means, smooth_components, directions):
        blended_mean, blended_components = model.blended_basis(direction)
        worst = max(worst, np.abs(blended_mean - mean).max(), np.abs(blended_components - components).max())
    return worst


def test_the_grid_follows_the_smooth_basis_between_the_lights_closer_than_the_kernel_blend(specular_relief):
    between = ring_layout([(20, 5), (40, 5), (60, 5)], zenith=False)
    fit = pca_fit(specular_relief, 12, "rgb", None, 0, None, True)
    n = len(fit.directions)
    at_lights = Smoother(fit.directions, fit.choice.order, fit.choice.ridge).operator(between)
    smooth_means = at_lights @ fit.means[0].reshape(n, 3)
    smooth_components = np.einsum("mi,kic->mkc", at_lights, fit.bases[0].reshape(-1, n, 3))
    errors = {r: basis_error(fit_bilinear(specular_relief, 12, resolution=r), smooth_means, smooth_components, between)
              for r in (8, 16, 32)}
    rbf = fit_rbf(specular_relief, 12, linear=None)
    # Sampling a smooth function on a finer grid converges to it; the kernel blend of N centre values cannot.
    assert errors[32] < errors[16] / 2 < errors[8] / 4
    assert errors[32] < 0.7 * basis_error(rbf, smooth_means, smooth_components, between)


def test_bilinear_and_rbf_share_the_pca_and_its_record(specular_relief):
    bilinear = fit_bilinear(specular_relief, 12)
    rbf = fit_rbf(specular_relief, 12, linear=None)
    np.testing.assert_allclose(bilinear.coefficients, rbf.coefficients, atol=1e-5)
    assert bilinear.signal == rbf.signal and bilinear.components == [12] and bilinear.resolution == 32
    assert bilinear.fit_record["basisSmoothing"] == rbf.fit_record["basisSmoothing"]
    assert len(bilinear.basis) == 13 * 32 * 32 * 3


def test_a_grid_of_one_node_per_side_is_refused(specular_relief):
    with pytest.raises(ValueError, match="at least 2 nodes"):
        fit_bilinear(specular_relief, 4, resolution=1)


def test_where_the_measured_components_win_the_grid_samples_their_kernel_blend(specular_relief, monkeypatch):
    import scml.fit.rbf as rbf_module
    from scml.bases import median_nearest_chord
    from scml.fit.smoothing import SmoothingChoice
    measured = SmoothingChoice(0, 0.0, "srgb", {("srgb", "measured", 0.6): 30.0}, measured=True, sigma_factor=0.6)
    monkeypatch.setattr(rbf_module, "choose_smoothing", lambda *args, **kwargs: measured)
    bilinear = fit_bilinear(specular_relief, 6, resolution=9)
    sigma = 0.6 * median_nearest_chord(specular_relief.directions)
    blended = fit_rbf(specular_relief, 6, sigma=sigma, linear=False, smooth=False)
    assert bilinear.fit_record["basisSmoothing"]["family"].startswith("none")
    nodes = grid_directions(9)
    for index in (10, 30, 40, 52, 70):  # interior nodes: the edge is the horizon, where no light is evaluated
        for ours, theirs in zip(bilinear.blended_basis(nodes[index]), blended.blended_basis(nodes[index])):
            np.testing.assert_allclose(ours, theirs, atol=1e-5)


def test_normals_of_a_dense_grid_come_from_evenly_spread_grid_lines():
    from scml.models import NORMAL_GRID_LINES, bilinear_node_directions
    every = bilinear_node_directions(32)
    lines = bilinear_node_directions(32, NORMAL_GRID_LINES)
    assert len(every) > 800 and 50 <= len(lines) <= (NORMAL_GRID_LINES + 1) ** 2
    assert all(np.min(np.linalg.norm(every - d, axis=1)) < 1e-12 for d in lines)  # a subset of the nodes
    np.testing.assert_allclose(lines.mean(axis=0)[:2], 0.0, atol=1e-9)  # spread evenly around the zenith
    np.testing.assert_array_equal(bilinear_node_directions(8, NORMAL_GRID_LINES), bilinear_node_directions(8))
