"""PTM and HSH fitting by least squares, accumulated in one pass over the images."""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition
from ..bases import hsh_basis, hsh_terms, ptm_basis
from ..models import HSHModel, PTMModel
from ..progress import progress_bar
from ._streaming import DEFAULT_BLOCK_BYTES, FitPlan, LinearFold, run_plans, solve_operator


def _signal(acquisition: Acquisition, linear: bool) -> str:
    return "linear" if linear or acquisition.signal == "linear" else "srgb"


def fit_ptm(acquisition: Acquisition, color_model: str = "rgb", linear: bool = False,
            budget_bytes: int = DEFAULT_BLOCK_BYTES) -> PTMModel:
    """Fit a PTM (HP basis order) to the images, or to their linear values when ``linear``.

    ``color_model`` is ``"rgb"`` (6 coefficients per channel) or ``"lrgb"``
    (6 luminance coefficients and a per-pixel colour, see :func:`lrgb_from_rgb`).
    The model's output signal is ``linear`` when fitted on linear values.
    ``budget_bytes`` bounds the decoded images held besides the coefficients
    (see :func:`~scml.fit._streaming.accumulate`).
    """
    plan = ptm_plan(acquisition, color_model, linear)
    with progress_bar(len(acquisition), "fit PTM") as bar:
        return run_plans(acquisition, [plan], progress=bar, block_bytes=budget_bytes)[0]


def ptm_plan(acquisition: Acquisition, color_model: str = "rgb", linear: bool = False) -> FitPlan:
    """The PTM fit as a consumer of the shared pass (see :func:`fit_ptm`)."""
    if color_model not in ("rgb", "lrgb"):
        raise ValueError(f"PTM colour model must be 'rgb' or 'lrgb', not {color_model!r}")
    design = ptm_basis(acquisition.directions)
    operator, condition = solve_operator(design, "PTM")
    fold = LinearFold(operator, linear)
    signal = _signal(acquisition, linear)

    def finish() -> PTMModel:
        coefficients = fold.values()
        if color_model == "rgb":
            return PTMModel(coefficients, "rgb", signal, condition)
        return PTMModel(lrgb_from_rgb(coefficients, design), "lrgb", signal, condition)
    return FitPlan(f"PTM {color_model}", finish, folds=[fold])


def lrgb_from_rgb(coefficients: np.ndarray, design: np.ndarray) -> np.ndarray:
    """Turn H×W×3×6 RGB PTM coefficients into the spec's H×W×9 LRGB vector.

    Luminance a_L is the channel mean; colour_c = a_cᵀ G a_L / a_Lᵀ G a_L with
    G = DᵀD, the least-squares colour over the capture lights of the fitted
    RGB functions, computed from the coefficients alone (no second pass).
    """
    luminance = coefficients.mean(axis=2)
    gram = (design.T @ design).astype(np.float32)
    weighted = luminance @ gram
    energy = np.einsum("hwm,hwm->hw", weighted, luminance)
    projection = np.einsum("hwcm,hwm->hwc", coefficients, weighted)
    colour = np.where(energy[..., None] > 1e-12, projection / np.maximum(energy[..., None], 1e-12), 0.0)
    return np.concatenate([luminance, colour], axis=-1).astype(np.float32)


def fit_hsh(acquisition: Acquisition, order: int = 2, linear: bool = False,
            budget_bytes: int = DEFAULT_BLOCK_BYTES) -> HSHModel:
    """Fit hemispherical harmonics of ``order`` (1-3) per channel, on linear values when ``linear``.

    ``budget_bytes`` bounds the decoded images held besides the coefficients.
    """
    plan = hsh_plan(acquisition, order, linear)
    with progress_bar(len(acquisition), f"fit HSH{hsh_terms(order)}") as bar:
        return run_plans(acquisition, [plan], progress=bar, block_bytes=budget_bytes)[0]


def hsh_plan(acquisition: Acquisition, order: int = 2, linear: bool = False) -> FitPlan:
    """The HSH fit as a consumer of the shared pass (see :func:`fit_hsh`)."""
    terms = hsh_terms(order)
    operator, condition = solve_operator(hsh_basis(acquisition.directions, order), f"HSH order {order} ({terms} terms)")
    fold = LinearFold(operator, linear)
    signal = _signal(acquisition, linear)
    return FitPlan(f"HSH{terms}", lambda: HSHModel(fold.values(), order, signal, condition), folds=[fold])
