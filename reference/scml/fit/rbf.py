"""PCA-RBF fitting (Relight's representation): a PCA basis of the per-pixel light responses.

Each pixel's responses to the N capture lights form a vector (3N values for
``rgb``, N per channel for ``ycc``).  PCA over a sample of pixels gives a mean
and k components; each pixel keeps k coefficients.  A decoder relights by
blending the per-light basis with Gaussian kernel weights (SCML-RBF-1).
"""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition
from ..bases import median_nearest_chord, rgb_to_ycc
from ..models import RBFModel
from ._stack import DEFAULT_BUDGET_BYTES, band_rows, memory_mapped_stack

PCA_SAMPLE_PIXELS = 200_000
SIGMA_FACTOR = 0.6


def default_sigma(directions: np.ndarray) -> float:
    """σ from the layout: 0.6 × the median nearest-neighbour chord distance (methods.md's measured rule)."""
    return SIGMA_FACTOR * median_nearest_chord(directions)


def fit_rbf(acquisition: Acquisition, components: int = 18, color_model: str = "rgb", sigma: float | None = None,
            linear: bool = False, budget_bytes: int = DEFAULT_BUDGET_BYTES, seed: int = 0) -> RBFModel:
    """Fit a PCA-RBF model with ``components`` (k ≥ 1) principal components.

    ``color_model``: ``"rgb"`` (one PCA of 3N-vectors) or ``"ycc"`` (PCAs of
    Y with k and of Cb, Cr with max(1, k // 3) components each).  ``sigma``
    (chord units of unit vectors) defaults to :func:`default_sigma`.
    ``linear`` fits on linear values (output signal ``linear``).
    """
    if color_model not in ("rgb", "ycc"):
        raise ValueError(f"RBF colour model must be 'rgb' or 'ycc', not {color_model!r}")
    if components < 1:
        raise ValueError("an RBF model needs at least one component")
    directions = acquisition.directions
    n = len(directions)
    sigma = float(sigma) if sigma is not None else default_sigma(directions)
    rng = np.random.default_rng(seed)
    with memory_mapped_stack(acquisition) as stack:
        _, height, width, channels = stack.shape
        if channels != 3:
            raise ValueError("PCA-RBF needs 3-channel images")
        rows = band_rows(stack.shape, budget_bytes)
        keep = min(1.0, PCA_SAMPLE_PIXELS / (height * width))
        groups = _groups(color_model, components)
        sums = [np.zeros(size * n) for size in (g[1] for g in groups)]
        grams = [np.zeros((size * n, size * n)) for size in (g[1] for g in groups)]
        count = 0
        for top in range(0, height, rows):
            vectors = _vectors(stack.band(top, rows, linear), color_model)
            chosen = rng.random(vectors[0].shape[0]) < keep
            count += int(chosen.sum())
            for g, block in enumerate(vectors):
                sample = block[chosen].astype(np.float64)
                sums[g] += sample.sum(axis=0)
                grams[g] += sample.T @ sample
        count = max(count, 1)
        means, bases = [], []
        for g, (k, _) in enumerate(groups):
            mean = sums[g] / count
            covariance = grams[g] / count - np.outer(mean, mean)
            values, vectors_ = np.linalg.eigh(covariance)
            order = np.argsort(values)[::-1][:min(k, len(values))]
            means.append(mean)
            bases.append(vectors_[:, order].T)
        coefficients = np.zeros((height, width, sum(b.shape[0] for b in bases)), np.float32)
        for top in range(0, height, rows):
            vectors = _vectors(stack.band(top, rows, linear), color_model)
            band = vectors[0].shape[0] // width
            parts = [(block - means[g]) @ bases[g].T for g, block in enumerate(vectors)]
            coefficients[top:top + band] = np.concatenate(parts, axis=1).reshape(band, width, -1)
    basis = _layout(means, bases, n, color_model)
    counts = [b.shape[0] for b in bases]
    return RBFModel(coefficients, basis, counts, directions, sigma, color_model=color_model,
                    signal="linear" if linear or acquisition.signal == "linear" else "srgb")


def _groups(color_model: str, k: int) -> list[tuple[int, int]]:
    """(components, channels per vector) per PCA group."""
    if color_model == "rgb":
        return [(k, 3)]
    chroma = max(1, k // 3)
    return [(k, 1), (chroma, 1), (chroma, 1)]


def _vectors(band: np.ndarray, color_model: str) -> list[np.ndarray]:
    """Per-pixel light-response vectors of a band N×r×W×3: [(P, 3N)] or [(P, N)] × 3 for Y, Cb, Cr."""
    n = band.shape[0]
    pixels = np.moveaxis(np.asarray(band, dtype=np.float32), 0, 2).reshape(-1, n, 3)  # P×N×3
    if color_model == "rgb":
        return [pixels.reshape(len(pixels), n * 3)]
    ycc = rgb_to_ycc(pixels)
    return [ycc[..., c] for c in range(3)]


def _layout(means, bases, n, color_model) -> np.ndarray:
    """The spec's basis array: rgb [(p·N + i)·3 + c]; ycc blocks [o_g + p·N + i]."""
    blocks = []
    for mean, components in zip(means, bases):
        blocks.append(np.concatenate([mean[None, :], components], axis=0).reshape(-1))
    return np.concatenate(blocks).astype(np.float32)
