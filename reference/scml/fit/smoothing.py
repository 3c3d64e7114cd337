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
where the lights demand it.  The order (8 or 10, see :data:`ORDERS`), the ridge weight and the fitting
space (sRGB or linear values) are chosen per scene by exact leave-one-light-out
cross-validation on a sample of pixels, scored as displayed (sRGB, 8-bit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import lpmv

from ..bases import HSH_THETA_CLAMP, median_nearest_chord, srgb_to_linear

# Orders of the harmonics.  Only high ones: the degree penalty, not the truncation, is what keeps the fit smooth.
# Truncating at a low order bends the fit less along the lights' densest direction only, which leave-one-light-out
# rewards on layouts in elevation rings (a left-out light is predicted from its ring) and relighting between the
# rings punishes: on SynthRTI Multi/Object1 orders 4-8 chose order 5 (leave-one-out 37.8 dB, held out 30.3 dB),
# orders 8 and 10 choose order 10 (37.4 dB, 31.4 dB).  Order 10 also wins on RealRTI item3 and item11.
ORDERS = (8, 10)
# σ candidates of the measured basis (the components as measured, blended by the decoder's kernel), as factors of
# the median nearest-light chord: the alternative that wins where no smooth function follows the data (cast shadows).
MEASURED_SIGMA_FACTORS = (0.35, 0.45, 0.6, 0.75, 0.9, 1.1, 1.4, 1.8, 2.4)
RIDGES = (0.01, 0.03, 0.1, 0.3, 1.0)
SPACES = ("srgb", "linear")
FINALISTS = 3  # candidates per fitting space and kind (harmonics, measured) scored as displayed after the screening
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

    @property
    def hat(self) -> np.ndarray:
        """N×N matrix taking values at the lights to the fit's values there (its diagonal: the leverages)."""
        return self._hat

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
    ``scores`` holds the finalists of :func:`choose_smoothing` (the best
    few harmonics and measured blends of each fitting space), keyed
    (space, order, ridge) and (space, "measured", factor).
    """

    order: int
    ridge: float
    space: str
    scores: dict
    measured: bool = False
    sigma_factor: float = 0.0
    screening: dict = field(default_factory=dict)  # the finalists' closed-form scores (:func:`screening_psnr`)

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


def light_gram(values: np.ndarray) -> np.ndarray:
    """N×N second moments Σ_p,c v_i v_j / (P·C) of per-light ``values`` (N×P×C): what a linear predictor's error needs."""
    # float64: the candidates' errors are small differences of these moments.
    flat = np.asarray(values, np.float64).reshape(len(values), -1)
    return flat @ flat.T / max(flat.shape[1], 1)


def screening_psnr(residual_operator: np.ndarray, gram: np.ndarray) -> float:
    """Mean over lights of the PSNR (dB) of the errors R·v, from the lights' second moments, without the pixels.

    ``residual_operator`` R (N×N) maps each pixel's per-light values to its
    leave-one-light-out errors; the mean squared error of light j over the
    pixels is (R G Rᵀ)_jj.  Values are floats (no 8-bit rounding or
    clipping), so this ranks candidates within one fitting space only.
    """
    squared = np.einsum("ij,jk,ik->i", residual_operator, gram, residual_operator)
    return float(np.mean(10 * np.log10(1.0 / np.maximum(squared, 1e-12))))


def choose_smoothing(directions: np.ndarray, sample: np.ndarray, signal: str, orders=ORDERS, ridges=RIDGES,
                     spaces=SPACES, measured_factors=MEASURED_SIGMA_FACTORS, grams: dict | None = None
                     ) -> SmoothingChoice:
    """The smoothing whose leave-one-light-out prediction of ``sample`` is best as displayed.

    ``directions``: unit N×3 lights; ``sample``: N×P×3 values in ``signal``
    (``srgb`` or ``linear``, 0-1) of P pixels.  A linear input is fitted
    in linear values only; an sRGB one in each of ``spaces``, scored as sRGB
    8-bit levels.  Besides the harmonics, the measured basis blended at each
    of ``measured_factors`` competes (none when empty).

    Every candidate is a linear predictor, so within a fitting space it is
    first ranked in closed form from the lights' second moments
    (:func:`screening_psnr`; ``grams``: {space: N×N :func:`light_gram`},
    from more pixels than ``sample`` when given); only the best
    :data:`FINALISTS` harmonics and measured blends of each space are then
    scored on ``sample`` as displayed, which is what compares spaces.  On the ten RealRTI items
    this picked the same smoothing as scoring every candidate as displayed,
    at a fraction of the cost.
    """
    sample = np.asarray(sample, np.float32)
    if signal == "linear":
        spaces = ("linear",)
        values = {"linear": sample}
    else:
        spaces = tuple(spaces)
        values = {"srgb": sample}
        if "linear" in spaces:
            values["linear"] = srgb_to_linear(sample).astype(np.float32)
    grams = {space: (grams or {}).get(space) for space in spaces}
    grams = {space: gram if gram is not None else light_gram(values[space]) for space, gram in grams.items()}
    n = len(directions)
    identity = np.eye(n)
    screened = {}  # (space, kind) -> {key: (closed-form score, predictor of the left-out values)}
    for order in orders:
        for ridge in ridges:
            smoother = Smoother(directions, order, ridge)
            leverage = np.minimum(np.diag(smoother.hat), 1 - 1e-6)
            residual = (identity - smoother.hat) / (1 - leverage)[:, None]
            for space in spaces:
                screened.setdefault((space, "harmonics"), {})[(space, order, ridge)] = (
                    screening_psnr(residual, grams[space]), smoother.leave_one_out)
    chord = median_nearest_chord(directions)
    for factor in measured_factors:
        blend = blend_leave_one_out(directions, factor * chord)
        predict = (lambda v, b=blend.astype(np.float32): np.tensordot(b, v, axes=(1, 0)))
        for space in spaces:
            screened.setdefault((space, "measured"), {})[(space, "measured", factor)] = (
                screening_psnr(identity - blend, grams[space]), predict)
    truth = display_levels(sample, signal)
    scores, screening = {}, {}
    for (space, _), candidates in screened.items():
        # Float errors in linear values weigh highlights more than a viewer's sRGB levels do, so the closed form
        # ranks but does not decide: its best few per space and kind are scored as displayed.
        for key in sorted(candidates, key=lambda k: candidates[k][0], reverse=True)[:FINALISTS]:
            score, predict = candidates[key]
            screening[key] = score
            scores[key] = display_psnr(display_levels(predict(values[space]), space), truth)
    space, order, ridge = max(scores, key=scores.get)
    if order == "measured":
        return SmoothingChoice(0, 0.0, space, scores, measured=True, sigma_factor=ridge, screening=screening)
    return SmoothingChoice(order, ridge, space, scores, screening=screening)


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
