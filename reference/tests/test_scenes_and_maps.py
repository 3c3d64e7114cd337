"""Synthetic scenes (reproducible, with shadows and layouts) and derived maps (depth, ambient)."""
import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.maps import ambient_map, depth_from_normals
from scml.scenes import (LAYOUTS, cast_shadow, coin, from_height, relief, sphere, synthrti_dome, synthrti_test,
                         tablet, write_acquisition)
from scml.acquisition import open_lp


@pytest.mark.parametrize("name,count", [("synthrti", 49), ("synthrti-test", 20), ("pld", 260), ("sparse12", 12),
                                        ("quadrant", 16), ("high-elevation", 19)])
def test_layouts_have_their_light_counts_and_lie_in_the_upper_hemisphere(name, count):
    directions = LAYOUTS[name]()
    assert directions.shape == (count, 3)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1)
    assert np.all(directions[:, 2] > 0)


def test_layout_elevations():
    elevations = np.degrees(np.arcsin(LAYOUTS["high-elevation"]()[:, 2]))
    assert elevations.min() >= 50 - 1e-9
    azimuths = np.degrees(np.arctan2(LAYOUTS["quadrant"]()[:, 1], LAYOUTS["quadrant"]()[:, 0]))
    assert azimuths.min() >= 0 and azimuths.max() <= 90


@pytest.mark.parametrize("make", [relief, tablet, coin, sphere])
def test_scenes_are_reproducible_from_their_seed(make):
    a, b = make(size=32, seed=5), make(size=32, seed=5)
    np.testing.assert_array_equal(a.render(synthrti_test()), b.render(synthrti_test()))
    np.testing.assert_allclose(np.linalg.norm(a.normals, axis=-1), 1)


def test_a_step_casts_a_shadow_away_from_the_light():
    height = np.zeros((20, 20))
    height[:, 10] = 5.0  # a wall in column 10
    light = np.array([0.8, 0.0, 0.6])  # from the right, low
    shadow = cast_shadow(height, light)
    # rise 0.75 per pixel: a 5-pixel wall shades the 6 pixels before it (5 / 0.75 = 6.7)
    assert shadow[:, 4:10].all() and not shadow[:, :4].any() and not shadow[:, 11:].any()


def test_rendered_shadows_darken_the_render():
    scene = tablet(size=64, seed=1, shadows=True)
    lit = from_height(scene.depth, scene.albedo).render(synthrti_dome()[:1])
    assert scene.render(synthrti_dome()[:1]).sum() < lit.sum()


def test_depth_from_normals_recovers_a_smooth_height_field():
    scene = relief(size=64, seed=4)
    depth = depth_from_normals(scene.normals)
    truth = scene.depth - scene.depth.mean()
    assert np.sqrt(np.mean((depth - truth) ** 2)) < 0.02 * (truth.max() - truth.min())


def test_depth_with_a_mask_ignores_the_outside():
    scene = relief(size=48, seed=6)
    mask = np.zeros((48, 48), bool)
    mask[8:40, 8:40] = True
    noisy = scene.normals.copy()
    noisy[~mask] = [0.7, 0.0, 0.714]
    depth = depth_from_normals(noisy, mask)
    truth = scene.depth - scene.depth[mask].mean()
    assert np.sqrt(np.mean((depth[mask] - truth[mask]) ** 2)) < 0.05 * np.ptp(truth[mask])


def test_ambient_map_of_a_uniform_dome_is_the_cosine_weighted_mean(tmp_path):
    directions = synthrti_dome()
    stack = np.random.default_rng(0).uniform(size=(49, 3, 3, 3)).astype(np.float32)
    ambient = ambient_map(ArrayAcquisition(directions, stack))
    expected = np.einsum("nhwc,n->hwc", stack, directions[:, 2]) / directions[:, 2].sum()
    np.testing.assert_allclose(ambient, expected, rtol=1e-5)


def test_written_acquisition_round_trips_through_the_lp_reader(tmp_path):
    scene = sphere(size=16, seed=0)
    written = write_acquisition(scene, synthrti_dome(), tmp_path)
    read = open_lp(tmp_path / "dirs.lp")
    np.testing.assert_allclose(read.directions, written.directions, atol=1e-6)
    assert read.signal == "srgb" and len(read) == 49
