"""Parsimony: the least complex model within the tolerance of the best cross-validated one."""
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import linear_to_srgb
from scml.fit.auto import CANDIDATES, TOLERANCE_DB, choose_model
from scml.scenes import relief, sphere, synthrti_dome


def acquisition_of(scene):
    directions = synthrti_dome()
    return ArrayAcquisition(directions, linear_to_srgb(scene.render(directions)), signal="srgb")


def test_a_lambertian_scene_does_not_get_hsh_order_3():
    choice = choose_model(acquisition_of(sphere(size=48, seed=1)))
    assert choice.model != "hsh3"
    assert set(choice.scores) == set(CANDIDATES)
    assert choice.scores[choice.model] >= max(choice.scores.values()) - TOLERANCE_DB


@pytest.mark.parametrize("scene", [sphere(size=48, seed=2, specular=0.5),
                                   relief(size=48, seed=2, specular=0.4, shininess=20)])
def test_a_glossy_scene_does_not_get_ptm(scene):
    assert choose_model(acquisition_of(scene)).model != "ptm"


def test_the_choice_is_the_least_complex_within_tolerance():
    choice = choose_model(acquisition_of(relief(size=32, seed=3)), tolerance_db=1e9)
    assert choice.model == "ps"  # with an unbounded tolerance the simplest candidate wins
    choice = choose_model(acquisition_of(relief(size=32, seed=3)), tolerance_db=0.0)
    assert choice.scores[choice.model] == max(choice.scores.values())


def test_unknown_candidate_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown model 'nerf'"):
        choose_model(acquisition_of(sphere(size=16)), candidates=("nerf",))
