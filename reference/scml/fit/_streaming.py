"""One-pass least squares shared by every fitter whose design matrix is the same for all pixels."""
from __future__ import annotations

import warnings
from typing import Iterable

import numpy as np

from ..errors import FitError, ScmlWarning

CONDITION_WARNING = 1e3


def solve_operator(design: np.ndarray, what: str, ridge: float | None = None) -> tuple[np.ndarray, float]:
    """Return (M×N operator mapping N samples to M coefficients, condition number of ``design``).

    More terms than lights is refused.  Above a condition number of 1e3 the
    fit is regularised (Tikhonov, λ = 1e-3 · largest eigenvalue of DᵀD unless
    ``ridge`` is given) and a :class:`ScmlWarning` says so.
    """
    lights, terms = design.shape
    if terms > lights:
        raise FitError(f"{what} needs at least {terms} lights, the acquisition has {lights}")
    singular = np.linalg.svd(design, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    gram = design.T @ design
    if ridge is None and condition > CONDITION_WARNING:
        ridge = 1e-3 * float(singular[0] ** 2)
        warnings.warn(f"{what}: the light layout is ill-conditioned (condition number {condition:.3g}); "
                      f"fitting with Tikhonov regularisation λ={ridge:.3g}", ScmlWarning, stacklevel=3)
    if ridge:
        gram = gram + ridge * np.eye(terms)
    return np.linalg.solve(gram, design.T), condition


def accumulate(images: Iterable[np.ndarray], operator: np.ndarray, progress=None) -> np.ndarray:
    """Σ_i operator[:, i] ⊗ image_i in one pass: returns float32 H×W×C×M coefficients.

    Memory is M coefficient planes; each image is used once and dropped.
    """
    result = None
    for index, image in enumerate(images):
        if result is None:
            result = np.zeros(image.shape + (operator.shape[0],), np.float32)
        weights = operator[:, index].astype(np.float32)
        result += image[..., None] * weights
        if progress is not None:
            progress.update(1)
    if result is None:
        raise FitError("the acquisition has no images")
    return result
