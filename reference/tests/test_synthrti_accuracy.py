"""Accuracy on SynthRTI against the published baselines of ../shared/design/methods.md.

Fit on ``Dome/`` (49 lights), score on the 20 ``Test/`` lights, whole 320×320
image, sRGB values; normals against the ground-truth ``normals.png``.
The baseline numbers are measurements of other tools, not values this code
was tuned to produce.
"""
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.acquisition import open_lp
from scml.bases import linear_to_srgb
from scml.errors import ScmlWarning
from scml.fit import fit_hsh, fit_lambertian, fit_ptm, fit_rbf
from scml.metrics import angular_error, psnr

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "synthrti"
SCENES = ["Single/Object1", "Single/Object2", "Single/Object3", "Multi/Object1"]
# methods.md, "Measured baselines": best Relight figure per scene (PTM, HSH9, RBF9, RBF27 by Relight).
RELIGHT_BEST = {"Single/Object1": 49.1, "Single/Object2": 26.9, "Single/Object3": 30.0, "Multi/Object1": 26.6}
RELIGHT_RBF = {"Single/Object1": 35.1, "Single/Object2": 26.5, "Single/Object3": 28.4, "Multi/Object1": 26.6}
TRIMMED_LS_NORMALS = {"Single/Object1": 0.40, "Single/Object2": 8.2, "Single/Object3": 3.9, "Multi/Object1": 8.2}
# Mean normal error (degrees) of the earlier numpy robust estimator, as issue 16 quotes it: the compiled one may
# differ in its details (its start, convergence tests) but must not lose more than 0.1° on any scene.
EARLIER_ROBUST_NORMALS = {"Single/Object1": 0.39, "Single/Object2": 6.35, "Single/Object3": 3.40, "Multi/Object1": 6.17}

# Mean held-out PSNR (dB) of the 27-component PCA-RBF as the encoder fitted it before the smoothed basis (the
# components as measured, linear values, σ by leave-one-light-out), measured with that code on this data (issue 21).
EARLIER_RBF27 = {"Single/Object1": 42.59, "Single/Object2": 28.08, "Single/Object3": 30.84, "Multi/Object1": 30.81}

pytestmark = [pytest.mark.realdata, pytest.mark.slow]


def scene_folder(scene):
    folder = DATA / scene / "material1"
    if not folder.exists():
        pytest.skip(f"SynthRTI data not present at {folder} (see ../shared/data/MANIFEST.md)")
    return folder


@lru_cache(maxsize=None)
def held_out(scene):
    folder = scene_folder(scene)
    test = open_lp(folder / "Test" / "dirs.lp")
    return test.directions, list(test.iter_images())


@lru_cache(maxsize=None)
def scores(scene):
    """Mean held-out PSNR (dB) per model."""
    folder = scene_folder(scene)
    dome = open_lp(folder / "Dome" / "dirs.lp")
    directions, truth = held_out(scene)
    models = {"ptm": lambda: fit_ptm(dome), "hsh9": lambda: fit_hsh(dome, 2),
              "hsh16_linear": lambda: fit_hsh(dome, 3, linear=True),
              "rbf27": lambda: fit_rbf(dome, 27, linear=None),
              "rbf27_measured_linear": lambda: fit_rbf(dome, 27, linear=True, smooth=False)}
    result = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScmlWarning)
        for name, fit in models.items():
            model = fit()
            relit = (lambda l: linear_to_srgb(model.relight(l))) if model.signal == "linear" else model.relight
            result[name] = float(np.mean([psnr(relit(l), t) for l, t in zip(directions, truth)]))
    return result


def test_best_model_beats_the_best_relight_figure_on_every_scene_by_1_5_db_on_average():
    margins = []
    for scene in SCENES:
        best = max(scores(scene).values())
        assert best > RELIGHT_BEST[scene], (scene, scores(scene))
        margins.append(best - RELIGHT_BEST[scene])
    assert np.mean(margins) >= 1.5, margins


@pytest.mark.parametrize("scene", SCENES)
def test_pca_rbf_beats_relights_rbf(scene):
    assert scores(scene)["rbf27"] > RELIGHT_RBF[scene]  # as `scml encode --models rbf` fits it
    assert scores(scene)["rbf27_measured_linear"] > RELIGHT_RBF[scene]


@pytest.mark.parametrize("scene", SCENES)
def test_robust_normals_beat_trimmed_and_plain_least_squares(scene):
    folder = scene_folder(scene)
    truth = np.asarray(Image.open(folder / "Dome" / "normals.png"))[..., :3].astype(np.float64) / 255 * 2 - 1
    mask = np.linalg.norm(truth, axis=-1) > 0.5
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True) + 1e-12
    dome = open_lp(folder / "Dome" / "dirs.lp")
    robust = angular_error(fit_lambertian(dome, "robust").normals(), truth, mask)
    plain = angular_error(fit_lambertian(dome, "ls").normals(), truth, mask)
    assert robust < TRIMMED_LS_NORMALS[scene]
    assert robust < plain
    assert robust <= EARLIER_ROBUST_NORMALS[scene] + 0.1, robust


@pytest.mark.parametrize("scene", SCENES)
def test_the_encoders_rbf_does_not_regress_by_more_than_0_1_db(scene):
    assert scores(scene)["rbf27"] >= EARLIER_RBF27[scene] - 0.1, scores(scene)
