"""Acquisition lights at or below the horizon (lz ≤ 0), as real domes give at grazing angles.

Calibrated light files sometimes hold a light a hair below the object's plane
(RealRTI item7: lz = −0.0012).  The format stores and evaluates only lights
with a positive Z (SCML-FRAME-2, SCML-MODEL-1), so such a light is raised to
the lowest stored elevation, :data:`HORIZON_Z`, keeping its azimuth, wherever
a light is stored or a model is evaluated at it.  Fitting uses it as each
method needs (:data:`FIT_HANDLING`), and the processing step of each fit
records which lights were affected and what was done (:func:`fit_record`).
"""
from __future__ import annotations

import numpy as np

HORIZON_Z = 1e-3  # a stored lz at 6 decimals stays positive; 0.057° above the horizon

# What each model family's fit does with a light below the horizon, in the words the processing step records.
FIT_HANDLING = {
    "ptm": "used as measured (the PTM basis is defined for every direction)",
    "hsh": "used as measured (the HSH basis clamps the polar angle, SCML-HSH-2)",
    "lambertian": "used as measured (n·l is linear in the direction; the robust fit drops samples past the terminator)",
    "rbf": f"raised to lz = {HORIZON_Z} keeping its azimuth (the kernel centres are the stored lights, SCML-RBF-5)",
    "bilinear": f"raised to lz = {HORIZON_Z} keeping its azimuth (the basis smoothing is PCA-RBF's)",
}


def below_horizon(directions: np.ndarray) -> np.ndarray:
    """Indices of the unit ``directions`` (N×3) whose lz is below :data:`HORIZON_Z`."""
    return np.flatnonzero(np.asarray(directions, np.float64)[:, 2] < HORIZON_Z)


def raise_to_horizon(directions: np.ndarray) -> np.ndarray:
    """Unit ``directions`` (N×3 or 3) with every lz below :data:`HORIZON_Z` set to it, azimuth kept, unit length.

    Directions already above the horizon are returned unchanged (a copy).
    """
    directions = np.array(directions, dtype=np.float64)
    flat = directions.reshape(-1, 3)
    low = flat[:, 2] < HORIZON_Z
    if np.any(low):
        planar = np.linalg.norm(flat[low, :2], axis=1, keepdims=True)
        # A light straight below the object has no azimuth: put it on +X.
        azimuth = np.where(planar > 1e-12, flat[low, :2] / np.maximum(planar, 1e-12), [1.0, 0.0])
        flat[low, :2] = azimuth * np.sqrt(1 - HORIZON_Z ** 2)
        flat[low, 2] = HORIZON_Z
    return directions


def fit_record(directions: np.ndarray, family: str) -> dict:
    """The processing-step parameter for a fit of model ``family`` (``ptm``, ``hsh``, ``rbf``, ``bilinear``, ``lambertian``).

    Empty when no light is below the horizon; otherwise
    ``{"lightsBelowHorizon": {"lights": [...], "measuredZ": [...], "handling": "..."}}``, the lights
    given as 0-based indices into the acquisition's ``lights``.
    """
    low = below_horizon(directions)
    if not len(low):
        return {}
    return {"lightsBelowHorizon": {"lights": [int(i) for i in low],
                                   "measuredZ": [round(float(directions[i, 2]), 6) for i in low],
                                   "handling": FIT_HANDLING[family]}}
