"""Parsimony: choose the smallest model whose held-out error is close to the best, within a size budget.

Every candidate is scored by exact leave-one-light-out prediction on a
random sample of pixels, as a viewer shows it (8-bit sRGB levels): each
light in turn is predicted by the model fitted to all the other lights.
For the least-squares models (PTM, HSH, Lambertian least squares) the
left-out prediction follows in closed form from the hat matrix; for PCA-RBF
and bilinear PCA the score is their shared basis smoothing's
(:mod:`scml.fit.smoothing`), which the kernel blend and the grid reproduce.
Leaving out every light once spreads the validation lights exactly as the
acquisition's are spread.

On the ten RealRTI items (``bench/realrti.py``, every sixth light held out)
the earlier 5-fold refitting scores picked a model up to 3.7 dB worse than
the best on the held-out lights; these scores put ``auto`` within 0.5 dB
of the best held-out model of no larger size on every item (docs, Choosing
a method).

The choice is the candidate with the fewest values per pixel, among those
no larger than ``budget`` bytes per pixel (8-bit planes), whose score is
within ``tolerance_db`` of the best such candidate's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..acquisition import Acquisition, ArrayAcquisition
from ..bases import hsh_basis, ptm_basis
from ..errors import FitError
from ..horizon import raise_to_horizon
from .linear import fit_hsh, fit_ptm
from .photometric_stereo import fit_lambertian
from .bilinear import fit_bilinear
from .rbf import fit_rbf
from .smoothing import choose_smoothing, display_levels, display_psnr

TOLERANCE_DB = 0.2
RBF_COMPONENTS = 27
# name: (fit, values stored per pixel, i.e. bytes per pixel at 8-bit planes). Ordered by size; PTM before an
# RBF of its size and HSH2 before one of its size, as the cheaper decodes.  The PCA models' basis is shared by all
# pixels, so it adds nothing per pixel.  Bilinear and RBF share one score (their basis smoothing); bilinear comes
# first, so it is the one chosen: four grid weights per frame instead of a kernel over every light, and on the
# RealRTI items it scored higher held out on nine of ten (by up to 0.97 dB; item7 0.41 dB lower).
CANDIDATES = {
    "ps": (lambda a: fit_lambertian(a, "robust"), 6),
    "hsh1": (lambda a: fit_hsh(a, 1), 12),
    "ptm": (lambda a: fit_ptm(a, "rgb"), 18),
    "hsh2": (lambda a: fit_hsh(a, 2), 27),
    "bilinear": (lambda a: fit_bilinear(a, RBF_COMPONENTS, linear=None), RBF_COMPONENTS),
    "rbf": (lambda a: fit_rbf(a, RBF_COMPONENTS, linear=None), RBF_COMPONENTS),
    "hsh3": (lambda a: fit_hsh(a, 3), 48),
}


@dataclass
class Choice:
    """The chosen candidate, every candidate's leave-one-light-out PSNR in dB, and the rule's settings."""

    model: str
    scores: dict
    tolerance_db: float
    budget: float | None = None


def sample_pixels(acquisition: Acquisition, count: int, seed: int) -> ArrayAcquisition:
    """An N×1×P×C in-memory acquisition of ``count`` random pixels (each image decoded once)."""
    rng = np.random.default_rng(seed)
    rows = []
    chosen = None
    for image in acquisition.iter_images():
        flat = image.reshape(-1, image.shape[-1])
        if chosen is None:
            chosen = np.sort(rng.choice(len(flat), size=min(count, len(flat)), replace=False))
        rows.append(flat[chosen])
    stack = np.stack(rows)[:, None, :, :]
    return ArrayAcquisition(acquisition.directions, stack, signal=acquisition.signal)


def least_squares_leave_one_out(design: np.ndarray, values: np.ndarray, space: str, truth: np.ndarray,
                                clamp_negative_shading: bool = False) -> float:
    """Leave-one-light-out PSNR (dB, 8-bit sRGB) of a per-pixel least-squares fit of ``values`` (N×P×C) on ``design`` (N×T).

    ``space`` is the space of ``values`` (``srgb`` or ``linear``); ``truth``
    the displayed 8-bit levels.  −∞ when some light's leverage is 1 (it
    cannot be predicted from the others).
    """
    pseudo_inverse = np.linalg.pinv(design)
    hat = design @ pseudo_inverse
    leverage = np.diag(hat)
    if np.any(leverage > 1 - 1e-6) or design.shape[1] >= len(design):
        return float("-inf")
    fitted = np.tensordot(hat.astype(np.float32), values, axes=(1, 0))
    predicted = values - (values - fitted) / (1 - leverage).astype(np.float32)[:, None, None]
    if clamp_negative_shading:
        predicted = np.maximum(predicted, 0)
    return display_psnr(display_levels(predicted, space), truth)


def leave_one_out_scores(sample: ArrayAcquisition, candidates) -> dict:
    """{candidate: leave-one-light-out PSNR dB} on the N×1×P×3 ``sample``."""
    from ..bases import srgb_to_linear
    values = sample.stack[:, 0].astype(np.float32)
    directions = np.asarray(sample.directions, np.float64)
    signal = sample.signal
    truth = display_levels(values, signal)
    linear = values if signal == "linear" else srgb_to_linear(values).astype(np.float32)
    designs = {"hsh1": hsh_basis(directions, 1), "ptm": ptm_basis(directions), "hsh2": hsh_basis(directions, 2),
               "hsh3": hsh_basis(directions, 3)}
    scores = {}
    smoothing_score = None
    for name in candidates:
        if name in designs:
            scores[name] = least_squares_leave_one_out(designs[name], values, signal, truth)
        elif name == "ps":
            scores[name] = least_squares_leave_one_out(directions, linear, "linear", truth, True)
        elif name in ("rbf", "bilinear"):
            if smoothing_score is None:
                smoothing_score = max(choose_smoothing(raise_to_horizon(directions), values, signal).scores.values())
            scores[name] = smoothing_score
    return scores


def choose_model(acquisition: Acquisition, candidates=tuple(CANDIDATES), tolerance_db: float = TOLERANCE_DB,
                 budget: float | None = None, pixels: int = 4000, seed: int = 0) -> Choice:
    """Score ``candidates`` (names of :data:`CANDIDATES`) and return the parsimonious :class:`Choice`.

    ``budget``: the most bytes per pixel (values per pixel at 8-bit planes,
    for example 27 for HSH2 or a 27-component RBF) a chosen model may
    store; ``None`` for no limit.  ``tolerance_db`` ≥ 0: how much score
    a smaller model may give up.
    """
    unknown = [name for name in candidates if name not in CANDIDATES]
    if unknown:
        raise ValueError(f"unknown model {unknown[0]!r}; choose from {', '.join(CANDIDATES)}")
    allowed = [c for c in CANDIDATES if c in candidates and (budget is None or CANDIDATES[c][1] <= budget)]
    if not allowed:
        smallest = min(CANDIDATES[c][1] for c in candidates)
        raise FitError(f"no candidate model fits a budget of {budget:g} bytes per pixel (the smallest needs {smallest})")
    scores = leave_one_out_scores(sample_pixels(acquisition, pixels, seed), allowed)
    best = max(scores.values())
    if best == float("-inf"):
        raise FitError("no candidate model can be fitted to these lights")
    chosen = next(name for name in allowed if scores[name] >= best - tolerance_db)
    return Choice(chosen, scores, tolerance_db, budget)
