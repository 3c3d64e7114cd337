"""Per-light brightness falloff across the image, estimated from the stack, for photometric stereo.

Why: on real captures the lights are near the object, so each photo is
brighter on the side facing its light.  Least-squares and robust PS read that
large-scale gradient as a tilt of the surface toward the light's side (on
RealRTI item1, a flat panel, the mean normal leans 20° in the left third of
the image and 40° in the right third; ``bench/ps_tilt.py`` measures it).

The ``plane`` model: each light's luminance is multiplied across the image
by exp(bx·u + by·v), u from -1 (left edge) to +1 (right edge), v from -1
(bottom) to +1 (top).  The slopes (bx, by) are the least-squares plane
through the light's log luminance minus each pixel's mean log luminance over
the lights (which removes the albedo), over the pixels lit in that photo and
inside the mask.  Their mean over the lights is removed: a factor common to
every light cannot be told from albedo and does not change a normal.

The model cannot tell falloff from shape: on a curved object the shading
itself has such a gradient, so the correction flattens it.  It is therefore an
option (``scml encode --light-falloff plane``), not a default.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FALLOFF_MODELS = ("none", "plane")
LIT = 0.02  # linear luminance below which a sample counts as shadowed (the plane fit leaves it out)
SATURATED = 0.98
SAMPLE_PIXELS = 250_000  # about this many pixels (a regular grid) estimate the planes
MIN_LIT_PIXELS = 100  # a light lit on fewer sampled pixels keeps a flat plane


@dataclass
class LightFalloff:
    """Per-light falloff planes: ``slopes`` N×2 (bx, by), log-luminance change from the image centre to its
    right edge (bx) and to its top edge (by)."""

    slopes: np.ndarray

    def gains(self, top: int, rows: int, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Factors that divide the falloff out of rows [top, top + rows): (rows×N, W×N) float32, whose
        product for row y and column x is exp(-(bx·u(x) + by·v(y)))."""
        u = _across(width)
        v = -_across(height)[top:top + rows]
        row = np.exp(-np.outer(v, self.slopes[:, 1]))
        column = np.exp(-np.outer(u, self.slopes[:, 0]))
        return np.ascontiguousarray(row, np.float32), np.ascontiguousarray(column, np.float32)

    def record(self) -> dict:
        """The processing-step record: the method, the coordinates, the slopes per light and their size."""
        return {"method": "plane",
                "model": "luminance of light i multiplied by exp(bx_i u + by_i v); u = -1..1 left to right, "
                         "v = -1..1 bottom to top; divided out before fitting",
                "slopes": [[round(float(bx), 4), round(float(by), 4)] for bx, by in self.slopes],
                "meanAbsoluteSlope": round(float(np.abs(self.slopes).mean()), 4)}


def _across(count: int) -> np.ndarray:
    """Pixel centres mapped to [-1, 1] (one pixel: 0)."""
    return np.linspace(-1.0, 1.0, count) if count > 1 else np.zeros(1)


def estimate_falloff(stack, table: np.ndarray | None, srgb: bool, light_scale: np.ndarray,
                     mask: np.ndarray | None = None) -> LightFalloff:
    """Falloff planes of a :class:`~scml.fit._stack.TexelStack` (N×H×W×C) from a grid of about
    :data:`SAMPLE_PIXELS` pixels.

    ``table`` maps texels to linear values (None for float32 stacks, whose
    values are linear unless ``srgb``); ``light_scale`` N×C divides out the
    light intensities; ``mask`` (H×W bool) limits the estimate to the object.
    """
    n, height, width, channels = stack.shape
    step = max(1, int(np.sqrt(height * width / SAMPLE_PIXELS)))
    rows = np.arange(step // 2, height, step)
    columns = np.arange(step // 2, width, step)
    u = _across(width)[columns]
    normal = np.zeros((n, 3, 3))
    target = np.zeros((n, 3))
    buffer = np.empty((n, 1, width, channels), stack.dtype)
    for y in rows:
        texels = stack.read_band(int(y), 1, buffer)[:, 0, columns]  # N×W'×C
        if table is not None:
            linear = table[texels]
        else:
            from ..bases import srgb_to_linear
            linear = srgb_to_linear(texels).astype(np.float32) if srgb else texels.astype(np.float32)
        luminance = (linear * light_scale[:, None, :]).mean(axis=-1)  # N×W'
        logs = np.log(np.maximum(luminance, 1e-3))
        relative = logs - logs.mean(axis=0, keepdims=True)
        lit = (luminance > LIT) & (luminance < SATURATED)
        if mask is not None:
            lit &= mask[y, columns][None, :]
        design = np.stack([np.ones_like(u), u, np.full_like(u, -_across(height)[y])], axis=1)  # W'×3
        weights = lit.astype(np.float64)
        normal += np.einsum("kp,pi,pj->kij", weights, design, design)
        target += np.einsum("kp,pi->ki", weights * relative, design)
    slopes = np.zeros((n, 2))
    estimated = np.array([normal[k, 0, 0] >= MIN_LIT_PIXELS and np.linalg.cond(normal[k]) < 1e8 for k in range(n)])
    for light in np.flatnonzero(estimated):
        slopes[light] = np.linalg.solve(normal[light], target[light])[1:]
    if estimated.any():
        slopes[estimated] -= slopes[estimated].mean(axis=0, keepdims=True)
    return LightFalloff(slopes)
