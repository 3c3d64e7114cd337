"""Accuracy metrics on float images in [0, 1] (never on integer arrays, which wrap)."""
from __future__ import annotations

import numpy as np


def psnr(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio in dB of two float arrays with values in [0, 1]."""
    difference = np.asarray(estimate, np.float64) - np.asarray(reference, np.float64)
    if mask is not None:
        difference = difference[mask]
    mse = float(np.mean(difference ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


def angular_error(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean angle in degrees between unit normal fields H×W×3, inside ``mask`` when given."""
    cosine = np.clip(np.sum(np.asarray(estimate, np.float64) * reference, axis=-1), -1, 1)
    angles = np.degrees(np.arccos(cosine))
    return float(np.mean(angles[mask] if mask is not None else angles))
