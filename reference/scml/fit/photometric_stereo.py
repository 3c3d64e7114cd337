"""Lambertian photometric stereo: least squares, and a robust variant that rejects outliers.

Both fit on linear values (the sRGB transfer of the inputs is undone first).
"""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition
from ..models import LambertianModel, _normalise_field
from ..progress import progress_bar
from ._streaming import accumulate, solve_operator


def fit_lambertian(acquisition: Acquisition, method: str = "ls") -> LambertianModel:
    """Fit normals and linear albedo.

    ``method``: ``"ls"`` (least squares, one pass over the images) or
    ``"robust"`` (per-pixel trimming of shadows, highlights and saturated
    samples, then iteratively reweighted least squares with Cauchy weights).
    """
    if method == "ls":
        operator, condition = solve_operator(acquisition.directions, "photometric stereo")
        with progress_bar(len(acquisition), "fit PS") as bar:
            g = accumulate(acquisition.iter_images(linear=True), operator, bar)
        return _from_scaled_normals(g, condition)
    if method == "robust":
        return _fit_robust(acquisition)
    raise ValueError(f"photometric-stereo method must be 'ls' or 'robust', not {method!r}")


def _from_scaled_normals(g: np.ndarray, condition: float) -> LambertianModel:
    """g: H×W×C×3 scaled normals per channel -> unit normal of the channel mean, per-channel albedo."""
    normal = _normalise_field(g.mean(axis=2))
    albedo = np.clip(np.einsum("hwcj,hwj->hwc", g, normal), 0, None)
    return LambertianModel(normal, albedo.astype(np.float32), "linear", condition)


SATURATED = 0.98
DARK = 0.02


def _fit_robust(acquisition: Acquisition, iterations: int = 4, tile_rows: int = 64) -> LambertianModel:
    """Robust PS over a stack kept on disk (memory-mapped), a band of rows at a time."""
    import tempfile

    directions = acquisition.directions.astype(np.float64)
    _, condition = solve_operator(directions, "photometric stereo")
    n = len(acquisition)
    with tempfile.TemporaryFile() as backing, progress_bar(n, "read stack") as bar:
        stack = None
        for index, image in enumerate(acquisition.iter_images(linear=True)):
            if stack is None:
                h, w, c = image.shape
                stack = np.memmap(backing, dtype=np.float32, mode="w+", shape=(n, h, w, c))
            stack[index] = image
            bar.update(1)
        normal = np.zeros((h, w, 3), np.float32)
        albedo = np.zeros((h, w, c), np.float32)
        for top in range(0, h, tile_rows):
            block = np.asarray(stack[:, top:top + tile_rows])  # N×r×W×C
            rows = block.shape[1]
            samples = block.mean(axis=-1).reshape(n, -1).T  # P×N luminance
            n_tile, weights = _robust_normals(samples, directions, iterations)
            g_channels = _weighted_albedo(block.reshape(n, -1, c).transpose(1, 0, 2), weights, directions, n_tile)
            normal[top:top + rows] = n_tile.reshape(rows, w, 3)
            albedo[top:top + rows] = g_channels.reshape(rows, w, c)
    return LambertianModel(normal, albedo, "linear", condition)


def _solve_weighted(samples: np.ndarray, weights: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Per-pixel weighted least squares: returns scaled normals P×3."""
    gram = np.einsum("pn,ni,nj->pij", weights, directions, directions)
    rhs = np.einsum("pn,pn,ni->pi", weights, samples, directions)
    gram += np.eye(3) * 1e-9
    singular = np.linalg.det(gram) < 1e-12
    gram[singular] = np.eye(3)
    rhs[singular] = 0
    return np.linalg.solve(gram, rhs[..., None])[..., 0]


def _robust_normals(samples: np.ndarray, directions: np.ndarray, iterations: int):
    n = samples.shape[1]
    order = np.argsort(samples, axis=1)
    ranks = np.empty_like(order)
    np.put_along_axis(ranks, order, np.arange(n)[None, :].repeat(len(samples), 0), axis=1)
    low, high = int(0.25 * n), int(0.9 * n)
    keep = (ranks >= low) & (ranks < max(high, low + 3)) & (samples < SATURATED) & (samples > DARK)
    too_few = keep.sum(axis=1) < 3
    keep[too_few] = (samples[too_few] < SATURATED)
    weights = keep.astype(np.float64)
    g = _solve_weighted(samples, weights, directions)
    for _ in range(iterations):
        predicted = g @ directions.T
        residual = samples - np.clip(predicted, 0, None)
        scale = 1.4826 * np.median(np.abs(residual), axis=1, keepdims=True) + 1e-4
        cauchy = 1 / (1 + (residual / (2.385 * scale)) ** 2)
        weights = cauchy * (predicted > 0) * (samples < SATURATED) * (samples > DARK)
        weak = weights.sum(axis=1) < 1e-6
        weights[weak] = keep[weak]
        g = _solve_weighted(samples, weights, directions)
    return _normalise_field(g), weights


def _weighted_albedo(samples: np.ndarray, weights: np.ndarray, directions: np.ndarray, normal: np.ndarray):
    """Per-channel albedo: weighted LS of samples P×N×C on shading n·l."""
    shading = np.clip(normal @ directions.T, 0, None)  # P×N
    w = weights * (shading > 0)
    numerator = np.einsum("pn,pnc,pn->pc", w, samples, shading)
    denominator = np.einsum("pn,pn,pn->p", w, shading, shading)[:, None]
    return np.where(denominator > 1e-9, numerator / np.maximum(denominator, 1e-9), 0).astype(np.float32)
