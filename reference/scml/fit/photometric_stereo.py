"""Lambertian photometric stereo: least squares, and a robust variant that rejects outliers.

Both fit on linear values (the sRGB transfer of the inputs is undone first).
"""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition
from ..models import LambertianModel, _normalise_field
from ..progress import progress_bar
from ._stack import DEFAULT_BUDGET_BYTES, band_rows, memory_mapped_stack
from ._streaming import accumulate, solve_operator


def fit_lambertian(acquisition: Acquisition, method: str = "ls",
                   budget_bytes: int = DEFAULT_BUDGET_BYTES) -> LambertianModel:
    """Fit normals and linear albedo.

    ``method``: ``"ls"`` (least squares, one pass over the images) or
    ``"robust"`` (see :func:`robust_normals`: trimming, L1 IRLS, then a
    Lambertian-consistency refinement; saturated samples never count).
    ``budget_bytes`` bounds the working memory: the decoded images held by
    least squares, the bands of the memory-mapped stack of the robust method.
    """
    if method == "ls":
        operator, condition = solve_operator(acquisition.directions, "photometric stereo")
        with progress_bar(len(acquisition), "fit PS") as bar:
            g = accumulate(acquisition, operator, True, bar, budget_bytes)
        return _from_scaled_normals(g, condition)
    if method == "robust":
        return _fit_robust(acquisition, budget_bytes)
    raise ValueError(f"photometric-stereo method must be 'ls' or 'robust', not {method!r}")


def _from_scaled_normals(g: np.ndarray, condition: float) -> LambertianModel:
    """g: H×W×C×3 scaled normals per channel -> unit normal of the channel mean, per-channel albedo."""
    normal = _normalise_field(g.mean(axis=2))
    albedo = np.clip(np.einsum("hwcj,hwj->hwc", g, normal), 0, None)
    return LambertianModel(normal, albedo.astype(np.float32), "linear", condition)


SATURATED = 0.98
DARK = 1e-4
TERMINATOR = 0.2
L1_ITERATIONS = 20
REFINE_ITERATIONS = 5
CONSISTENT_WINDOWS = ((0.8, 1.2), (0.9, 1.05))


def _fit_robust(acquisition: Acquisition, budget_bytes: int = DEFAULT_BUDGET_BYTES) -> LambertianModel:
    """Robust PS over a memory-mapped stack, a band of rows at a time (peak memory set by ``budget_bytes``)."""
    directions = acquisition.directions.astype(np.float64)
    _, condition = solve_operator(directions, "photometric stereo")
    n = len(acquisition)
    with memory_mapped_stack(acquisition) as stack:
        _, h, w, c = stack.shape
        normal = np.zeros((h, w, 3), np.float32)
        albedo = np.zeros((h, w, c), np.float32)
        rows = band_rows(stack.shape, budget_bytes, copies=8)
        for top in range(0, h, rows):
            block = stack.band(top, rows, linear=True).astype(np.float64)  # N×r×W×C
            band = block.shape[1]
            samples = block.mean(axis=-1).reshape(n, -1).T  # P×N luminance
            normals, weights = robust_normals(samples, directions)
            per_channel = block.reshape(n, -1, c).transpose(1, 0, 2)
            normal[top:top + band] = normals.reshape(band, w, 3)
            albedo[top:top + band] = _weighted_albedo(per_channel, weights, directions, normals).reshape(band, w, c)
    return LambertianModel(normal, albedo, "linear", condition)


def _solve_weighted(samples: np.ndarray, weights: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Per-pixel weighted least squares for the scaled normal: samples, weights P×N -> P×3."""
    gram = np.einsum("pn,ni,nj->pij", weights, directions, directions)
    rhs = np.einsum("pn,pn,ni->pi", weights, samples, directions)
    singular = np.abs(np.linalg.det(gram)) < 1e-12
    gram[singular] = np.eye(3)
    rhs[singular] = 0
    return np.linalg.solve(gram, rhs[..., None])[..., 0]


def _trimmed_start(samples: np.ndarray, directions: np.ndarray, dark: float = 0.4, bright: float = 0.1) -> np.ndarray:
    """Least squares on each pixel's samples between the ``dark`` and 1 − ``bright`` rank fractions."""
    n = samples.shape[1]
    ranks = np.argsort(np.argsort(samples, axis=1), axis=1)
    low, high = int(dark * n), n - int(bright * n)
    if high - low < 3:
        low, high = 0, n
    weights = ((ranks >= low) & (ranks < high)).astype(np.float64)
    return _solve_weighted(samples, weights, directions)


def _keep_previous_where_too_few(previous, candidate, weights, minimum=4):
    too_few = (weights > 0).sum(axis=1) < minimum
    return np.where(too_few[:, None], previous, candidate)


def robust_normals(samples: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robust Lambertian normals of P pixels from their P×N linear samples.

    1. least squares on the rank-trimmed samples (drop darkest 40 %, brightest 10 %);
    2. IRLS for the L1 loss (weights 1/|r|), ignoring samples near or past the
       terminator (n·l ≤ 0.2) and saturated ones: shadows and highlights are
       sparse outliers;
    3. refinement on the samples consistent with the Lambertian prediction
       (observed / predicted in [0.8, 1.2], then in [0.9, 1.05]).
    Pixels with fewer than 4 usable samples keep the previous estimate.
    Returns unit normals P×3 and the final sample weights P×N.
    """
    g = _trimmed_start(samples, directions)
    usable = (samples < SATURATED) & (samples > DARK)
    for _ in range(L1_ITERATIONS):
        scale = np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-3)
        residual = samples - g @ directions.T
        lit = (_unit(g) @ directions.T) > TERMINATOR
        weights = usable * lit / np.maximum(np.abs(residual), 1e-3 * scale)
        g = _keep_previous_where_too_few(g, _solve_weighted(samples, weights, directions), weights)
    for window in CONSISTENT_WINDOWS:
        for _ in range(REFINE_ITERATIONS):
            weights = _consistent(samples, g, directions, usable, window)
            g = _keep_previous_where_too_few(g, _solve_weighted(samples, weights, directions), weights)
    final = _consistent(samples, g, directions, usable, CONSISTENT_WINDOWS[-1])
    sparse = final.sum(axis=1) < 3
    final[sparse] = usable[sparse]
    return _unit(g), final


def _consistent(samples, g, directions, usable, window) -> np.ndarray:
    """Weights 1 for lit, unsaturated samples whose observed/predicted ratio lies inside ``window``."""
    shading = _unit(g) @ directions.T
    ratio = samples / np.maximum(np.linalg.norm(g, axis=1, keepdims=True) * shading, 1e-6)
    return (usable & (shading > TERMINATOR) & (ratio > window[0]) & (ratio < window[1])).astype(np.float64)


def _unit(g: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(g, axis=1, keepdims=True)
    out = np.zeros_like(g)
    out[:, 2] = 1
    return np.where(length > 1e-12, g / np.maximum(length, 1e-12), out)


def _weighted_albedo(samples: np.ndarray, weights: np.ndarray, directions: np.ndarray, normal: np.ndarray):
    """Per-channel albedo: weighted LS of samples P×N×C on shading n·l."""
    shading = np.clip(normal @ directions.T, 0, None)  # P×N
    w = weights * (shading > 0)
    numerator = np.einsum("pn,pnc,pn->pc", w, samples, shading)
    denominator = np.einsum("pn,pn,pn->p", w, shading, shading)[:, None]
    return np.where(denominator > 1e-9, numerator / np.maximum(denominator, 1e-9), 0).astype(np.float32)
