"""Per-pixel maps derived from an acquisition or a model: ambient, depth from normals.

Depth integration follows Simchony et al.: the Poisson equation ∇²z = ∂p/∂x + ∂q/∂y
with Neumann boundaries, solved by a 2-D DCT in O(n log n), as Quéau et al.'s
survey recommends over Frankot-Chellappa's periodic FFT.
"""
from __future__ import annotations

import numpy as np

from .acquisition import Acquisition
from .fit._streaming import LinearFold, run_pass


def ambient_fold(acquisition: Acquisition) -> LinearFold:
    """The ambient map as a consumer of the shared pass: Σ_i lz_i · image_i / Σ_i lz_i (see :func:`ambient_map`)."""
    lz = np.asarray(acquisition.directions, np.float64)[:, 2]
    return LinearFold((lz / lz.sum())[None, :], linear=False)


def ambient_map(acquisition: Acquisition) -> np.ndarray:
    """Mean of the input images (H×W×C, the acquisition's signal space), weighted by each light's lz.

    Weighting by lz = cos θ makes a hemisphere of lights act like diffuse sky light.
    One pass over the images (an encode adds :func:`ambient_fold` to its shared pass instead).
    """
    fold = ambient_fold(acquisition)
    run_pass(acquisition, [fold])
    return ambient_values(fold)


def ambient_values(fold: LinearFold) -> np.ndarray:
    """The H×W×C float32 ambient map of a finished :func:`ambient_fold`."""
    return fold.values()[..., 0]


def depth_from_normals(normals: np.ndarray, mask: np.ndarray | None = None, pixel_size: float = 1.0) -> np.ndarray:
    """Height z (toward the camera, in units of ``pixel_size``) from unit normals H×W×3, by DCT-Poisson.

    Gradients p = −nx/nz along +x (columns) and q = −ny/nz along +y (image up,
    so rows run opposite).  Without a mask (or with a full one) the DCT solves
    the whole rectangle.  With a mask, the least-squares integration uses only
    differences between neighbouring pixels that are both inside (Neumann
    boundary on the mask's edge), solved by conjugate gradients started from
    the DCT solution; outside the mask the height is 0.  The mean height
    inside the mask is 0.
    """
    from scipy.fft import dctn, idctn  # only integration needs scipy.fft: every other command skips its import
    nz = np.clip(normals[..., 2], 0.05, None)
    p = -normals[..., 0] / nz
    q = -normals[..., 1] / nz
    if mask is not None:
        p = np.where(mask, p, 0.0)
        q = np.where(mask, q, 0.0)
    # Row index grows downward while +y is up: dz/d(row) = -q.
    gx, gy = p, -q
    divergence = np.zeros_like(gx)
    divergence[:, :-1] += gx[:, :-1]
    divergence[:, 1:] -= gx[:, :-1]
    divergence[:-1, :] += gy[:-1, :]
    divergence[1:, :] -= gy[:-1, :]
    h, w = gx.shape
    transform = dctn(-divergence, type=2, norm="ortho")
    kx = 2 * np.cos(np.pi * np.arange(w) / w) - 2
    ky = 2 * np.cos(np.pi * np.arange(h) / h) - 2
    denominator = ky[:, None] + kx[None, :]
    denominator[0, 0] = 1.0
    transform = transform / -denominator
    transform[0, 0] = 0.0
    depth = idctn(transform, type=2, norm="ortho")
    if mask is not None and np.any(mask) and not np.all(mask):
        depth = _masked_poisson(gx, gy, mask, depth)
    if mask is not None and np.any(mask):
        depth = np.where(mask, depth - depth[mask].mean(), 0.0)
    return (depth * pixel_size).astype(np.float32)


def _masked_poisson(gx: np.ndarray, gy: np.ndarray, mask: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Least-squares integration over the mask only (sparse normal equations, conjugate gradients)."""
    from scipy import sparse
    from scipy.sparse.linalg import cg
    h, w = mask.shape
    count = int(mask.sum())
    index = -np.ones((h, w), np.int64)
    index[mask] = np.arange(count)
    rows, columns, values, targets = [], [], [], []
    offset = 0
    for a, b, gradient in ((index[:, :-1], index[:, 1:], (gx[:, :-1] + gx[:, 1:]) / 2),
                           (index[:-1, :], index[1:, :], (gy[:-1, :] + gy[1:, :]) / 2)):
        both = (a >= 0) & (b >= 0)
        k = np.arange(int(both.sum())) + offset
        rows += [k, k]
        columns += [a[both], b[both]]
        values += [-np.ones(len(k)), np.ones(len(k))]
        targets.append(gradient[both])
        offset += len(k)
    difference = sparse.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(columns))),
                                   shape=(offset, count))
    laplacian = (difference.T @ difference).tocsr()
    solution, _ = cg(laplacian, difference.T @ np.concatenate(targets), x0=start[mask], rtol=1e-8, maxiter=2000)
    out = np.zeros((h, w))
    out[mask] = solution
    return out
