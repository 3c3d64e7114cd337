"""Bilinear PCA fitting: PCA-RBF's basis, stored on a dense octahedral grid instead of at the capture lights.

The PCA and the basis smoothing are PCA-RBF's (:func:`scml.fit.rbf.pca_fit`):
a mean and k components per capture light, and a ridge fit of hemispherical
harmonics to each, chosen by leave-one-light-out cross-validation.  A
PCA-RBF file can only carry that smooth function as far as a Gaussian blend
of values at the N capture lights reproduces it; a bilinear file samples it
at the resolution² nodes of the octahedral grid (SCML-BLN-1), so a decoder
relights between the lights along the smooth fit itself.

On the ten RealRTI items (``bench/realrti.py``, 27 components) the grid of
32 × 32 nodes raised held-out PSNR over PCA-RBF on nine items (by 0.06 to
0.97 dB) and lost 0.41 dB on item7; the smooth function evaluated exactly at
the held-out lights scores within 0.15 dB of the grid on every item.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from ..acquisition import Acquisition
from ..bases import median_nearest_chord
from ..models import BilinearModel
from ..progress import progress_bar
from ._streaming import DEFAULT_BLOCK_BYTES, FitPlan, MixedFold, run_plans
from .rbf import _layout, kernel_weight_matrix, pca_fit
from .smoothing import Smoother

# Nodes per side of the grid.  Measured on RealRTI item2 (held-out PSNR of the float model, dB): 16: 38.03,
# 24: 38.06, 32: 38.18, 48: 38.17, 64: 38.17, the smooth function itself 38.17; coarser grids lose the
# harmonics' detail between nodes, finer ones only add basis numbers ((k + 1) · 3 per node).
DEFAULT_RESOLUTION = 32


def grid_directions(resolution: int) -> np.ndarray:
    """Unit directions (resolution² × 3, row i + j · resolution) of every node of the octahedral grid (SCML-BLN-1).

    The inverse of the spec's map; the square's edge is the horizon (lz = 0).
    """
    steps = np.arange(resolution) / (resolution - 1) * 2 - 1
    v, u = np.meshgrid(steps, steps, indexing="ij")  # row j, column i: node i + j · resolution
    lx, ly = (u - v) / 2, (u + v) / 2
    lz = np.maximum(1 - np.abs(lx) - np.abs(ly), 0.0)
    nodes = np.stack([lx, ly, lz], axis=-1).reshape(-1, 3)
    return nodes / np.linalg.norm(nodes, axis=1, keepdims=True)


def sample_at_nodes(operator: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Apply the D×N ``operator`` to per-light ``values`` (rows of N·C numbers, or one such vector): rows of D·C."""
    flat = np.atleast_2d(values)
    per_light = flat.reshape(len(flat), n, -1)
    out = np.einsum("ij,rjc->ric", operator, per_light).reshape(len(flat), -1)
    return out if values.ndim > 1 else out[0]


def fit_bilinear(acquisition: Acquisition, components: int = 27, resolution: int = DEFAULT_RESOLUTION,
                 color_model: str = "rgb", linear: bool | None = None, budget_bytes: int = DEFAULT_BLOCK_BYTES,
                 seed: int = 0) -> BilinearModel:
    """Fit a bilinear PCA model with ``components`` (k ≥ 1) components on a ``resolution``² grid (≥ 2).

    ``color_model`` and ``linear`` as for :func:`~scml.fit.fit_rbf` (``None``:
    the fitting space is chosen per scene).  The basis at each node is the
    smooth function PCA-RBF's cross-validation chose, evaluated there; where
    that cross-validation preferred the components as measured, it is their
    Gaussian blend at the chosen σ instead.  Two passes over the images, as
    for PCA-RBF; ``budget_bytes`` bounds the decoded images held in the second.
    """
    with progress_bar(2 * len(acquisition), "fit bilinear PCA") as bar:
        plan = bilinear_plan(acquisition, components, resolution, color_model, linear, seed, bar)
        return run_plans(acquisition, [plan], progress=bar, block_bytes=budget_bytes)[0]


def bilinear_plan(acquisition: Acquisition, components: int = 27, resolution: int = DEFAULT_RESOLUTION,
                  color_model: str = "rgb", linear: bool | None = None, seed: int = 0, progress=None) -> FitPlan:
    """The bilinear PCA fit as a consumer of the shared pass (see :func:`fit_bilinear`)."""
    if resolution < 2:
        raise ValueError("a bilinear grid needs at least 2 nodes per side")
    # Single-threaded BLAS, as for PCA-RBF: a threaded GEMM beside the decoder slows both on a shared machine.
    with threadpool_limits(limits=1, user_api="blas"):
        fit = pca_fit(acquisition, components, color_model, linear, seed, progress, smooth=True)
    n = len(fit.directions)
    nodes = grid_directions(resolution)
    choice = fit.choice
    record = dict(fit.record)
    if choice.measured:
        sigma = choice.sigma_factor * median_nearest_chord(fit.directions)
        sampling = kernel_weight_matrix(nodes, fit.directions, sigma)
    else:
        sampling = Smoother(fit.directions, choice.order, choice.ridge).operator(nodes)
    means = [sample_at_nodes(sampling, m, n) for m in fit.means]
    bases = [sample_at_nodes(sampling, b, n) for b in fit.bases]
    basis = _layout(means, bases, resolution * resolution, color_model)
    counts = [b.shape[0] for b in fit.bases]
    signal = "linear" if fit.linear or acquisition.signal == "linear" else "srgb"
    offset = fit.offset.astype(np.float32)

    def finish_for(source: Acquisition, projection: MixedFold) -> Callable[[], BilinearModel]:
        def finish() -> BilinearModel:
            coefficients = projection.result
            coefficients -= offset
            height, width = source.shape[:2]
            return BilinearModel(coefficients.reshape(height, width, -1), basis, counts, resolution,
                                 color_model=color_model, signal=signal, fit_record=record)
        return finish

    def rows(other: Acquisition) -> FitPlan:
        projection = MixedFold(fit.weights, fit.convert)
        return FitPlan(f"bilinear PCA {components}", finish_for(other, projection), mixed=[projection])
    fold = MixedFold(fit.weights, fit.convert)
    return FitPlan(f"bilinear PCA {components}", finish_for(acquisition, fold), mixed=[fold], rows=rows)
