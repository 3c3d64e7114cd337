"""Basis smoothing of the PCA models: exact leave-one-light-out scores, the per-scene choices, the resampled RBF."""
import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import hsh_basis, linear_to_srgb
from scml.fit import fit_rbf
from scml.fit.auto import choose_model, least_squares_leave_one_out
from scml.fit.smoothing import Smoother, choose_smoothing, display_levels, harmonics, virtual_directions
from scml.metrics import psnr
from scml.scenes import relief, ring_layout, sphere, synthrti_dome


def test_harmonics_of_order_3_span_the_spec_hsh_basis():
    directions = synthrti_dome()
    ours, degrees = harmonics(directions, 3)
    assert ours.shape == (len(directions), 16) and degrees.tolist().count(3) == 7
    spec = hsh_basis(directions, 3)
    # Same function space: the spec's terms are exact linear combinations of ours.
    combination = np.linalg.lstsq(ours, spec, rcond=None)[0]
    np.testing.assert_allclose(ours @ combination, spec, atol=1e-9)


@pytest.mark.parametrize("order, ridge", [(4, 0.0), (6, 0.1), (8, 1.0)])
def test_leave_one_out_matches_refitting_without_the_light(order, ridge):
    directions = synthrti_dome()
    values = np.random.default_rng(order).uniform(0, 1, size=(len(directions), 5, 3))
    predicted = Smoother(directions, order, ridge).leave_one_out(values)
    # The closed form against an explicit refit with the same (fixed) design scaling and penalty.
    smoother = Smoother(directions, order, ridge)
    design = harmonics(directions, order)[0] / smoother._scale
    penalty = np.diag((harmonics(directions, order)[1] * (harmonics(directions, order)[1] + 1)) ** 2) * ridge
    for light in (3, 31):
        keep = np.delete(np.arange(len(directions)), light)
        gram = design[keep].T @ design[keep] + penalty
        gram += 1e-9 * np.trace(design.T @ design + penalty) / len(gram) * np.eye(len(gram))
        coefficients = np.linalg.solve(gram, design[keep].T @ values[keep].reshape(len(keep), -1))
        np.testing.assert_allclose(predicted[light].reshape(-1), design[light] @ coefficients, atol=2e-4)


def test_display_levels_of_linear_values_are_the_rounded_srgb_levels():
    linear = np.random.default_rng(1).uniform(-0.1, 1.1, size=20000).astype(np.float32)
    expected = np.round(linear_to_srgb(linear) * 255)
    assert np.mean(display_levels(linear, "linear") == expected) > 0.999  # float rounding at the level edges


def test_the_fitting_space_follows_where_the_data_are_smooth():
    directions = synthrti_dome()
    axes = np.random.default_rng(2).normal(size=(3, 400 * 3))
    axes /= np.linalg.norm(axes, axis=0)
    # Linear in the light direction, in [0.02, 0.38]: smooth in whichever space it is given in.
    smooth = (0.2 + 0.18 * (directions @ axes)).reshape(len(directions), 400, 3)
    # Smooth in sRGB values: stored as they are.
    assert choose_smoothing(directions, smooth, "srgb").space == "srgb"
    # Smooth in linear values, stored as sRGB (a gamma-encoded photograph of linear shading).
    assert choose_smoothing(directions, linear_to_srgb(smooth), "srgb").space == "linear"
    # Linear input is never fitted as sRGB.
    assert choose_smoothing(directions, smooth, "linear").space == "linear"


def test_virtual_directions_cover_the_lights_part_of_the_hemisphere():
    directions = ring_layout([(30, 8), (60, 8)], zenith=True)
    virtual = virtual_directions(directions)
    assert np.allclose(np.linalg.norm(virtual, axis=1), 1.0)
    assert virtual[:, 2].min() >= directions[:, 2].min() - 1e-12
    assert 300 < len(virtual) < 1200


def held_out_psnr(model, directions, truth):
    return np.mean([psnr(model.relight(d), t) for d, t in zip(directions, truth)])


def test_a_smoothed_basis_relights_unseen_lights_better_and_is_recorded():
    scene = relief(size=40, seed=6, specular=0.3, shininess=12)
    fit_lights = synthrti_dome()
    test_lights = ring_layout([(20, 5), (40, 5), (60, 5)], zenith=False)
    stack = linear_to_srgb(scene.render(fit_lights))
    truth = linear_to_srgb(scene.render(test_lights))
    acquisition = ArrayAcquisition(fit_lights, stack, signal="srgb")
    smoothed = fit_rbf(acquisition, 12, linear=None)
    measured = fit_rbf(acquisition, 12, linear=True, smooth=False)
    shown = type("Shown", (), {"relight": lambda self, d, m=smoothed: (
        linear_to_srgb(m.relight(d)) if m.signal == "linear" else m.relight(d))})()
    shown_measured = type("Shown", (), {"relight": lambda self, d: linear_to_srgb(measured.relight(d))})()
    assert held_out_psnr(shown, test_lights, truth) > held_out_psnr(shown_measured, test_lights, truth) + 1.0
    record = smoothed.fit_record
    assert record["basisSmoothing"]["fitSpace"] in ("srgb", "linear")
    assert record["basisSmoothing"]["order"] >= 4 and record["basisResampling"]["relativeResidual"] < 0.05
    assert measured.fit_record == {}


def test_least_squares_leave_one_out_matches_refitting_each_light():
    directions = synthrti_dome()
    values = linear_to_srgb(sphere(size=6, seed=3).render(directions)).reshape(len(directions), -1, 3)
    values = values.astype(np.float32)
    design = hsh_basis(directions, 2)
    score = least_squares_leave_one_out(design, values, "srgb", display_levels(values, "srgb"))
    predictions = []
    for light in range(len(directions)):
        keep = np.delete(np.arange(len(directions)), light)
        coefficients = np.linalg.lstsq(design[keep], values[keep].reshape(len(keep), -1), rcond=None)[0]
        predictions.append((design[light] @ coefficients).reshape(values.shape[1:]))
    expected = np.mean([psnr(np.round(np.clip(p, 0, 1) * 255) / 255, np.round(v * 255) / 255)
                        for p, v in zip(predictions, values)])
    assert score == pytest.approx(expected, abs=0.02)


def test_auto_respects_the_budget_and_refuses_an_impossible_one():
    from scml.errors import FitError
    directions = synthrti_dome()
    scene = relief(size=24, seed=7, specular=0.5, shininess=30)
    acquisition = ArrayAcquisition(directions, linear_to_srgb(scene.render(directions)), signal="srgb")
    unbounded = choose_model(acquisition, tolerance_db=0.0)
    bounded = choose_model(acquisition, budget=18, tolerance_db=0.0)
    assert set(bounded.scores) == {"ps", "hsh1", "ptm"}
    assert bounded.model in bounded.scores and bounded.budget == 18
    assert unbounded.scores[unbounded.model] >= bounded.scores[bounded.model]
    with pytest.raises(FitError, match="budget of 5 bytes per pixel"):
        choose_model(acquisition, budget=5)


def test_the_vectorised_kernel_weights_are_the_spec_weights():
    from scml.bases import rbf_weights
    from scml.fit.rbf import kernel_weight_matrix
    centres = synthrti_dome()
    lights = virtual_directions(centres)[::7]
    for sigma in (1e-4, 0.2, 0.7):  # 1e-4: every weight under the cutoff, the nearest centre alone
        expected = np.stack([rbf_weights(light, centres, sigma) for light in lights])
        np.testing.assert_allclose(kernel_weight_matrix(lights, centres, sigma), expected, atol=1e-12)


def test_screening_scores_are_the_float_leave_one_out_errors_of_the_pixels():
    from scml.fit.smoothing import light_gram, screening_psnr
    directions = synthrti_dome()
    values = linear_to_srgb(relief(size=20, seed=4, specular=0.4, shininess=20).render(directions))
    values = values.reshape(len(directions), -1, 3).astype(np.float32)
    smoother = Smoother(directions, 6, 0.1)
    leverage = np.diag(smoother.hat)
    residual_operator = (np.eye(len(directions)) - smoother.hat) / (1 - leverage)[:, None]
    exact = values.astype(np.float64)
    errors = smoother.leave_one_out(exact) - exact
    expected = np.mean(10 * np.log10(1 / np.mean(errors ** 2, axis=(1, 2))))
    assert screening_psnr(residual_operator, light_gram(values)) == pytest.approx(expected, abs=1e-3)
    flat = values.reshape(len(directions), -1).astype(np.float64)
    np.testing.assert_allclose(light_gram(values), flat @ flat.T / flat.shape[1], rtol=1e-5)


def exhaustive_choice(directions, sample, signal):
    """Every candidate of choose_smoothing scored as displayed (the rule before the closed-form screening)."""
    from scml.bases import median_nearest_chord, srgb_to_linear
    from scml.fit.smoothing import (MEASURED_SIGMA_FACTORS, ORDERS, RIDGES, blend_leave_one_out, display_psnr)
    values = {"srgb": sample, "linear": srgb_to_linear(sample).astype(np.float32)}
    truth = display_levels(sample, signal)
    scores = {}
    for order in ORDERS:
        for ridge in RIDGES:
            for space in values:
                predicted = Smoother(directions, order, ridge).leave_one_out(values[space])
                scores[(space, order, ridge)] = display_psnr(display_levels(predicted, space), truth)
    for factor in MEASURED_SIGMA_FACTORS:
        blend = blend_leave_one_out(directions, factor * median_nearest_chord(directions))
        for space in values:
            predicted = np.tensordot(blend, values[space], axes=(1, 0))
            scores[(space, "measured", factor)] = display_psnr(display_levels(predicted, space), truth)
    return max(scores, key=scores.get), scores


@pytest.mark.parametrize("seed, specular", [(5, 0.2), (8, 0.8)])
def test_the_screened_choice_is_the_exhaustive_one(seed, specular):
    directions = synthrti_dome()
    rendered = relief(size=30, seed=seed, specular=specular, shininess=25).render(directions)
    sample = linear_to_srgb(rendered).reshape(len(directions), -1, 3).astype(np.float32)
    best, scores = exhaustive_choice(directions, sample, "srgb")
    choice = choose_smoothing(directions, sample, "srgb")
    key = (choice.space, "measured", choice.sigma_factor) if choice.measured else (choice.space, choice.order,
                                                                                   choice.ridge)
    # The same candidate, or one whose displayed score is within 0.05 dB of it.
    assert key == best or scores[key] >= scores[best] - 0.05, (key, best)
    assert len(choice.scores) == 12 and set(choice.screening) == set(choice.scores)  # 3 of each kind and space
    assert choice.scores[key] == pytest.approx(scores[key], abs=1e-6)


def test_the_fit_screens_on_the_scaled_second_moments_of_its_texels():
    from scml.fit.rbf import _light_gram
    from scml.fit.smoothing import light_gram
    texels = np.random.default_rng(9).integers(0, 256, size=(7, 3, 500), dtype=np.uint8)
    scale = np.random.default_rng(10).uniform(0.5, 2.0, size=(7, 3)).astype(np.float32)
    for convert in (False, True):
        values = texels.astype(np.float64) / 255
        if convert:
            from scml.bases import srgb_to_linear
            values = srgb_to_linear(values)
        scaled = (values * scale[:, :, None]).transpose(0, 2, 1)
        np.testing.assert_allclose(_light_gram(texels, convert, scale), light_gram(scaled), rtol=1e-4)
