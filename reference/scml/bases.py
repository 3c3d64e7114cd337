"""Basis functions of the EXT_scml models, exactly as the specification defines them.

All functions take light directions as an array of shape (..., 3): unit
vectors in the view frame (+X right, +Y up, +Z toward the camera).
"""
from __future__ import annotations

import math

import numpy as np

HSH_THETA_CLAMP = 1.52  # radians, SCML-HSH-2
_COS_CLAMP = math.cos(HSH_THETA_CLAMP)


def ptm_basis(directions: np.ndarray) -> np.ndarray:
    """PTM basis in HP order (lu², lv², lu·lv, lu, lv, 1), shape (..., 6)."""
    lu, lv = directions[..., 0], directions[..., 1]
    return np.stack([lu * lu, lv * lv, lu * lv, lu, lv, np.ones_like(lu)], axis=-1)


def hsh_terms(order: int) -> int:
    """Number of HSH terms per channel: (order + 1)², order in 1..3."""
    if order not in (1, 2, 3):
        raise ValueError(f"HSH order must be 1, 2 or 3, not {order}")
    return (order + 1) ** 2


def hsh_basis(directions: np.ndarray, order: int) -> np.ndarray:
    """Hemispherical harmonics H_0 … H_{n-1} (RTIViewer table, θ clamped at 1.52 rad), shape (..., n)."""
    n = hsh_terms(order)
    c = np.maximum(directions[..., 2], _COS_CLAMP)
    phi = np.mod(np.arctan2(directions[..., 1], directions[..., 0]), 2 * math.pi)
    s = np.sqrt(np.maximum(c - c * c, 0.0))
    pi = math.pi
    cos1, sin1 = np.cos(phi), np.sin(phi)
    terms = [np.full_like(c, 1 / math.sqrt(2 * pi)),
             math.sqrt(6 / pi) * cos1 * s,
             math.sqrt(3 / (2 * pi)) * (2 * c - 1),
             math.sqrt(6 / pi) * s * sin1]
    if n > 4:
        cos2, sin2 = np.cos(2 * phi), np.sin(2 * phi)
        terms += [math.sqrt(30 / pi) * cos2 * (c * c - c),
                  math.sqrt(30 / pi) * cos1 * (2 * c - 1) * s,
                  math.sqrt(5 / (2 * pi)) * (6 * c * c - 6 * c + 1),
                  math.sqrt(30 / pi) * (2 * c - 1) * s * sin1,
                  math.sqrt(30 / pi) * (c * c - c) * sin2]
    if n > 9:
        s3 = s ** 3
        quad = 5 * c * c - 5 * c + 1
        terms += [2 * math.sqrt(35 / pi) * np.cos(3 * phi) * s3,
                  math.sqrt(210 / pi) * cos2 * (2 * c - 1) * (c * c - c),
                  2 * math.sqrt(21 / pi) * cos1 * s * quad,
                  math.sqrt(7 / (2 * pi)) * (20 * c ** 3 - 30 * c * c + 12 * c - 1),
                  2 * math.sqrt(21 / pi) * s * quad * sin1,
                  math.sqrt(210 / pi) * (2 * c - 1) * (c * c - c) * sin2,
                  2 * math.sqrt(35 / pi) * s3 * np.sin(3 * phi)]
    return np.stack(terms, axis=-1)


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """sRGB EOTF (IEC 61966-2-1): display values in [0, 1] to linear values in [0, 1]."""
    values = np.clip(values, 0.0, 1.0)
    return np.where(values <= 0.04045, values / 12.92, ((values + 0.055) / 1.055) ** 2.4)


_EOTF_STEPS = 1 << 14
_EOTF_TABLE = None


def srgb_eotf_table() -> np.ndarray:
    """The sRGB EOTF sampled at 16 385 display values: entry i is the linear value of i / 16 384 (float32).

    Built on first use and shared; compiled kernels index it as ``srgb_to_linear_table`` does (round to nearest).
    """
    global _EOTF_TABLE
    if _EOTF_TABLE is None:
        _EOTF_TABLE = srgb_to_linear(np.linspace(0.0, 1.0, _EOTF_STEPS + 1)).astype(np.float32)
    return _EOTF_TABLE


def srgb_to_linear_table(values: np.ndarray) -> np.ndarray:
    """sRGB EOTF by a 16 385-entry table (float32 out, error < 1e-4): for derived maps over many relightings."""
    index = np.clip(values, 0.0, 1.0) * np.float32(_EOTF_STEPS) + np.float32(0.5)
    return np.take(srgb_eotf_table(), index.astype(np.int32))


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """sRGB OETF: linear values (clamped to [0, 1]) to display values in [0, 1]."""
    values = np.clip(values, 0.0, 1.0)
    return np.where(values <= 0.0031308, 12.92 * values, 1.055 * values ** (1 / 2.4) - 0.055)


def unit(directions: np.ndarray) -> np.ndarray:
    """Normalise directions to unit length along the last axis."""
    directions = np.asarray(directions, dtype=np.float64)
    return directions / np.linalg.norm(directions, axis=-1, keepdims=True)


RBF_DEFAULT_CUTOFF = 0.001


def rbf_weights(direction: np.ndarray, centres: np.ndarray, sigma: float, cutoff: float = RBF_DEFAULT_CUTOFF) -> np.ndarray:
    """Kernel weights ŵ (N,) at one unit ``direction`` over unit ``centres`` (N×3), SCML-RBF-1 and -2.

    u_i = exp(−‖l − l_i‖² / σ²), normalised to sum 1, weights ≤ ``cutoff``
    dropped, renormalised; when none survives, the nearest centre gets 1.
    """
    distances = np.sum((centres - direction[None, :]) ** 2, axis=1)
    raw = np.exp(-(distances - distances.min()) / (sigma * sigma))  # shifted: the ratio is what counts
    weights = raw / raw.sum()
    weights = np.where(weights > cutoff, weights, 0.0)
    total = weights.sum()
    if total <= 0:
        weights = np.zeros(len(centres))
        weights[int(np.argmin(distances))] = 1.0
        return weights
    return weights / total


def median_nearest_chord(directions: np.ndarray) -> float:
    """Median over lights of the chord distance to the nearest other light (unit vectors)."""
    if len(directions) < 2:
        return 1.0
    distances = np.linalg.norm(directions[:, None, :] - directions[None, :, :], axis=-1)
    np.fill_diagonal(distances, np.inf)
    return float(np.median(distances.min(axis=1)))


YCC_FROM_RGB = np.array([[0.299, 0.587, 0.114],
                         [-0.168736, -0.331264, 0.5],
                         [0.5, -0.418688, -0.081312]])
RGB_FROM_YCC = np.array([[1.0, 0.0, 1.402],
                         [1.0, -0.344136, -0.714136],
                         [1.0, 1.772, 0.0]])


def rgb_to_ycc(values: np.ndarray) -> np.ndarray:
    """Full-range YCbCr (BT.601 weights, no offsets) of RGB values along the last axis."""
    return values @ YCC_FROM_RGB.T.astype(values.dtype)


def ycc_to_rgb(values: np.ndarray) -> np.ndarray:
    """RGB from full-range YCbCr, the spec's inverse (SCML-RBF ycc output)."""
    return values @ RGB_FROM_YCC.T.astype(values.dtype)


RGB_FROM_YCOCG = np.array([[1.0, 0.5, -0.5],
                           [1.0, 0.0, 0.5],
                           [1.0, -0.5, -0.5]])


def ycocg_to_rgb(values: np.ndarray) -> np.ndarray:
    """RGB from (Y, Co, Cg) along the last axis, the spec's ``ycocg`` output (Relight's ``mycc`` transform)."""
    return values @ RGB_FROM_YCOCG.T.astype(values.dtype)


def chroma_to_rgb(values: np.ndarray, color_model: str) -> np.ndarray:
    """RGB from the three channels of a separate-PCA colour model (``ycc`` or ``ycocg``)."""
    return ycocg_to_rgb(values) if color_model == "ycocg" else ycc_to_rgb(values)
