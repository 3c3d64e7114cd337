"""Ridge-regularised smoothing of per-light values over the light hemisphere, chosen per scene.

The PCA models (PCA-RBF, bilinear) store their basis at a few sample
directions and interpolate between them.  Storing the principal components
exactly as measured at the capture lights makes every held-out light an
interpolation between noisy, shadowed samples; storing instead a smooth
function fitted to them generalises better (``bench/realrti.py``).

The smooth functions are hemispherical harmonics of any order (the shifted
associated Legendre functions of 2 cos θ − 1 times cos mφ or sin mφ, the
family whose orders 1-3 are the spec's HSH), fitted by ridge regression with
a penalty growing with the degree, (l (l + 1))², so high orders only bend
where the lights demand it.  The order, the ridge weight and the fitting
space (sRGB or linear values) are chosen per scene by exact leave-one-light-out
cross-validation on a sample of pixels, scored as displayed (sRGB, 8-bit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import lpmv

from ..bases import HSH_THETA_CLAMP, median_nearest_chord, srgb_to_linear

ORDERS = (4, 5, 6, 7, 8)
# σ candidates of the measured basis (the components as measured, blended by the decoder's kernel), as factors of
# the median nearest-light chord: the alternative that wins where no smooth function follows the data (cast shadows).
MEASURED_SIGMA_FACTORS = (0.35, 0.45, 0.6, 0.75, 0.9, 1.1, 1.4, 1.8, 2.4)
RIDGES = (0.01, 0.03, 0.1, 0.3, 1.0)
SPACES = ("srgb", "linear")
_COS_CLAMP = math.cos(HSH_THETA_CLAMP)


def harmonics(directions: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(design (..., T), degrees (T,)) of the hemispherical harmonics up to ``order`` (T = (order + 1)²).

    ``directions`` are unit vectors (..., 3); θ is clamped at 1.52 rad as
    SCML-HSH-2 clamps it, so lights at or below the horizon are evaluated
    at the clamp.  The columns are not normalised (see :class:`Smoother`).
    """
    directions = np.asarray(directions, np.float64)
    x = 2 * np.maximum(directions[..., 2], _COS_CLAMP) - 1
    phi = np.arctan2(directions[..., 1], directions[..., 0])
    columns, degrees = [], []
    for degree in range(order + 1):
        for m in range(-degree, degree + 1):
            legendre = lpmv(abs(m), degree, x)
            columns.append(legendre * (np.cos(m * phi) if m >= 0 else np.sin(-m * phi)))
            degrees.append(degree)
    return np.stack(columns, axis=-1), np.array(degrees, np.float64)


@dataclass
class Smoother:
    """A ridge fit of harmonics of ``order`` to values at the unit ``directions`` (N×3) of the lights.

    ``ridge`` ≥ 0 weighs the penalty Σ_t (l_t (l_t + 1))² c_t² against the
    squared error summed over the lights; columns are scaled to unit RMS over
    the lights first, so one ridge value means the same for any layout.
    """

    directions: np.ndarray
    order: int
    ridge: float
    _scale: np.ndarray = field(init=False, repr=False)
    _solve: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        design, degrees = harmonics(self.directions, self.order)
        self._scale = np.sqrt(np.mean(design ** 2, axis=0)) + 1e-12
        design = design / self._scale
        penalty = np.diag((degrees * (degrees + 1)) ** 2) * self.ridge
        # Terms × lights: the harmonic coefficients of any values given at the lights.
        gram = design.T @ design + penalty
        # A hair of ridge on every term keeps the unpenalised ridge-free case solvable with fewer lights than terms.
        self._solve = np.linalg.solve(gram + 1e-9 * np.trace(gram) / len(gram) * np.eye(len(gram)), design.T)
        self._hat = design @ self._solve

    def operator(self, targets: np.ndarray) -> np.ndarray:
        """M×N matrix taking values at the lights to the smooth function's values at unit ``targets`` (M×3)."""
        return (harmonics(targets, self.order)[0] / self._scale) @ self._solve

    def leave_one_out(self, values: np.ndarray) -> np.ndarray:
        """Each light's value predicted by the fit to the other lights' (N×... in, same out), in closed form.

        For a linear smoother with hat matrix H the left-out residual is the
        in-sample residual divided by 1 − H_jj.
        """
        fitted = np.tensordot(self._hat.astype(values.dtype), values, axes=(1, 0))
        leverage = np.minimum(np.diag(self._hat), 1 - 1e-6).reshape((-1,) + (1,) * (values.ndim - 1))
        return values - (values - fitted) / (1 - leverage).astype(values.dtype)


@dataclass
class SmoothingChoice:
    """The chosen basis and fitting space, and every candidate's leave-one-light-out PSNR in dB.

    ``order`` and ``ridge`` are those of the harmonics when ``measured`` is
    false; when it is true the basis is the components as measured and
    ``sigma_factor`` the kernel width (× the median nearest-light chord).
    Scores are keyed (space, order, ridge) and (space, "measured", factor).
    """

    order: int
    ridge: float
    space: str
    scores: dict
    measured: bool = False
    sigma_factor: float = 0.0

    def record(self) -> dict:
        """The processing-step parameter recording the choice."""
        if self.measured:
            best = self.scores[(self.space, "measured", self.sigma_factor)]
            return {"basisSmoothing": {"family": "none (components as measured)", "sigmaFactor": self.sigma_factor,
                                       "fitSpace": self.space, "leaveOneLightOutPsnr": round(best, 3)}}
        best = self.scores[(self.space, self.order, self.ridge)]
        return {"basisSmoothing": {"family": "hemisphericalHarmonics", "order": self.order, "ridge": self.ridge,
                                   "fitSpace": self.space, "leaveOneLightOutPsnr": round(best, 3)}}


def blend_leave_one_out(directions: np.ndarray, sigma: float) -> np.ndarray:
    """N×N matrix predicting each light from the others by the decoder's kernel blend (SCML-RBF-1), zero diagonal."""
    from ..bases import rbf_weights
    n = len(directions)
    blend = np.zeros((n, n))
    for light in range(n):
        others = np.delete(np.arange(n), light)
        blend[light, others] = rbf_weights(directions[light], directions[others], sigma)
    return blend


def display_levels(values: np.ndarray, space: str) -> np.ndarray:
    """The 8-bit sRGB levels (0-255, float32) a viewer shows for ``values`` in ``space`` (``srgb`` or ``linear``).

    Linear values are placed between the linear values of the midpoints
    between sRGB levels, which gives the rounded sRGB level exactly without
    evaluating the transfer function per value.
    """
    if space == "srgb":
        return np.round(np.clip(values, 0, 1) * np.float32(255))
    return np.searchsorted(_LINEAR_LEVEL_EDGES, values).astype(np.float32)


_LINEAR_LEVEL_EDGES = srgb_to_linear((np.arange(255) + 0.5) / 255).astype(np.float32)


def display_psnr(levels: np.ndarray, truth: np.ndarray) -> float:
    """Mean over lights of PSNR (dB) of 8-bit ``levels`` against ``truth`` levels (N×P×C, 0-255)."""
    mse = np.mean((levels - truth) ** 2, axis=tuple(range(1, truth.ndim))) / 255.0 ** 2
    return float(np.mean(10 * np.log10(1.0 / np.maximum(mse, 1e-12))))


def choose_smoothing(directions: np.ndarray, sample: np.ndarray, signal: str, orders=ORDERS, ridges=RIDGES,
                     spaces=SPACES, measured_factors=MEASURED_SIGMA_FACTORS) -> SmoothingChoice:
    """The smoothing whose leave-one-light-out prediction of ``sample`` is best as displayed.

    ``directions``: unit N×3 lights; ``sample``: N×P×3 values in ``signal``
    (``srgb`` or ``linear``, 0-1) of P pixels.  A linear input is fitted
    in linear values only; an sRGB one in each of ``spaces``, scored as sRGB
    8-bit levels.  Besides the harmonics, the measured basis blended at each
    of ``measured_factors`` competes (none when empty).
    """
    sample = np.asarray(sample, np.float32)
    if signal == "linear":
        spaces = ("linear",)
        values = {"linear": sample}
    else:
        values = {"srgb": sample, "linear": srgb_to_linear(sample).astype(np.float32)}
    truth = display_levels(sample, signal)
    scores = {}
    for order in orders:
        for ridge in ridges:
            smoother = Smoother(directions, order, ridge)
            for space in spaces:
                predicted = display_levels(smoother.leave_one_out(values[space]), space)
                scores[(space, order, ridge)] = display_psnr(predicted, truth)
    chord = median_nearest_chord(directions)
    for factor in measured_factors:
        blend = blend_leave_one_out(directions, factor * chord).astype(np.float32)
        for space in spaces:
            predicted = display_levels(np.tensordot(blend, values[space], axes=(1, 0)), space)
            scores[(space, "measured", factor)] = display_psnr(predicted, truth)
    space, order, ridge = max(scores, key=scores.get)
    if order == "measured":
        return SmoothingChoice(0, 0.0, space, scores, measured=True, sigma_factor=ridge)
    return SmoothingChoice(order, ridge, space, scores)


def virtual_directions(directions: np.ndarray, count: int = 1200) -> np.ndarray:
    """Unit directions spread evenly over the part of the hemisphere the lights cover (no lower than the lowest).

    A Fibonacci lattice of ``count`` points on the upper hemisphere, keeping
    those at or above the lowest light's elevation (at least 0.001).
    """
    index = np.arange(count) + 0.5
    z = 1 - index / count
    radius = np.sqrt(1 - z * z)
    angle = math.pi * (1 + math.sqrt(5)) * index
    points = np.stack([radius * np.cos(angle), radius * np.sin(angle), z], axis=1)
    lowest = max(float(np.min(np.asarray(directions)[:, 2])), 1e-3)
    return points[points[:, 2] >= lowest]
