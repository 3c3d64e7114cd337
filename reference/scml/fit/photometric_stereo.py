"""Lambertian photometric stereo: least squares, and a robust variant that rejects outliers.

Both fit on linear values (the sRGB transfer of the inputs is undone first).
"""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition, linear_lookup_table
from ..bases import srgb_to_linear
from ..models import LambertianModel, _normalise_field
from ..progress import progress_bar
from ._stack import DEFAULT_BUDGET_BYTES, band_rows, texel_stack
from ._streaming import accumulate, solve_operator
from .ps_falloff import FALLOFF_MODELS, estimate_falloff


def fit_lambertian(acquisition: Acquisition, method: str = "ls",
                   budget_bytes: int = DEFAULT_BUDGET_BYTES, light_falloff: str = "none") -> LambertianModel:
    """Fit normals and linear albedo.

    ``method``: ``"ls"`` (least squares, one pass over the images) or
    ``"robust"`` (per pixel: trimming, L1 reweighting, then a
    Lambertian-consistency refinement; saturated samples never count; see
    :mod:`scml.fit._robust_kernel`).  ``budget_bytes`` bounds the working
    memory: the decoded images held by least squares, the band buffer of the
    robust method's disk-backed stack.  ``light_falloff``: ``"none"``, or
    ``"plane"`` to estimate each light's brightness falloff across the image
    from the stack and divide it out first (see :mod:`scml.fit.ps_falloff`);
    the model's ``falloff`` then holds the estimate.
    """
    if light_falloff not in FALLOFF_MODELS:
        raise ValueError(f"light falloff must be one of {', '.join(FALLOFF_MODELS)}, not {light_falloff!r}")
    if method == "ls" and light_falloff == "none":
        operator, condition = solve_operator(acquisition.directions, "photometric stereo")
        with progress_bar(len(acquisition), "fit PS") as bar:
            g = accumulate(acquisition, operator, True, bar, budget_bytes)
        return _from_scaled_normals(g, condition)
    if method in ("ls", "robust"):
        return _fit_bands(acquisition, method, light_falloff == "plane", budget_bytes)
    raise ValueError(f"photometric-stereo method must be 'ls' or 'robust', not {method!r}")


def _from_scaled_normals(g: np.ndarray, condition: float) -> LambertianModel:
    """g: H×W×C×3 scaled normals per channel -> unit normal of the channel mean, per-channel albedo."""
    normal = _normalise_field(g.mean(axis=2))
    albedo = np.clip(np.einsum("hwcj,hwj->hwc", g, normal), 0, None)
    return LambertianModel(normal, albedo.astype(np.float32), "linear", condition)


def _fit_bands(acquisition: Acquisition, method: str, correct_falloff: bool,
               budget_bytes: int = DEFAULT_BUDGET_BYTES) -> LambertianModel:
    """Robust PS (see :func:`~scml.fit._robust_kernel.robust_band`), or least squares with the falloff divided
    out, over a disk-backed stack, a band of rows at a time.

    Every image is decoded once into the stack (an encode's spool is used in
    place); the falloff, when corrected, is estimated from a grid of its
    pixels; then the bands are fitted, robust PS on all cores.  Peak memory
    is the band buffer (at most half of ``budget_bytes``) plus the normal and
    albedo maps.
    """
    # numba is imported here, so that commands without robust PS never pay for it.
    from ._robust_kernel import light_table, load_in_background, robust_band, robust_band_values

    # The compiled kernel loads from numba's cache while the photos are decoded, not after (when an encode's
    # pass has decoded them already, its own loader has had the pass to load it and this one finds it loaded).
    loading = load_in_background() if method == "robust" else None
    directions = np.ascontiguousarray(acquisition.directions, dtype=np.float64)
    operator, condition = solve_operator(directions, "photometric stereo")
    lights = light_table(directions)
    n = len(acquisition)
    with texel_stack(acquisition) as stack:
        _, height, width, channels = stack.shape
        normal = np.zeros((height, width, 3), np.float32)
        albedo = np.zeros((height, width, channels), np.float32)
        scale = _light_scale(acquisition, n, channels)
        itemsize = stack.dtype.itemsize if method == "robust" else 4 + stack.dtype.itemsize  # LS holds floats too
        rows = min(height, band_rows(stack.shape, itemsize, budget_bytes))
        buffer = np.empty((n, rows, width, channels), stack.dtype)
        srgb = acquisition.signal == "srgb"
        table = None if stack.dtype == np.float32 else _texel_table(stack.dtype, srgb)
        falloff = estimate_falloff(stack, table, srgb, scale, acquisition.mask) if correct_falloff else None
        # Least squares applies the gains itself and needs arrays; the robust kernel is faster told there are none.
        flat_gain = (np.ones((rows, n), np.float32), np.ones((width, n), np.float32)) if method == "ls" else (None, None)
        label = "fit PS (robust), rows" if method == "robust" else "fit PS, rows"
        if loading is not None:
            loading.join()
        with progress_bar(height, label) as bar:
            for top in range(0, height, rows):
                band = stack.read_band(top, rows, buffer)
                count = band.shape[1]
                flat = band.reshape(n, count * width, channels)
                row_gain, column_gain = falloff.gains(top, count, height, width) if falloff else flat_gain
                normals_out = normal[top:top + count].reshape(-1, 3)
                albedo_out = albedo[top:top + count].reshape(-1, channels)
                if method == "ls":
                    _least_squares_band(flat, table, srgb, scale, row_gain, column_gain, operator, normals_out,
                                        albedo_out)
                elif table is None:
                    values = srgb_to_linear(flat).astype(np.float32) if srgb else flat
                    robust_band_values(values, scale, row_gain, column_gain, lights, normals_out, albedo_out)
                else:
                    robust_band(flat, table, scale, row_gain, column_gain, lights, normals_out, albedo_out)
                bar.update(count)
    model = LambertianModel(normal, albedo, "linear", condition)
    model.falloff = falloff
    return model


def _least_squares_band(texels, table, srgb, scale, row_gain, column_gain, operator, normals_out, albedo_out):
    """Least-squares PS of one band (N×P×C texels) with per-light, per-pixel gains applied first."""
    n, pixels, channels = texels.shape
    if table is not None:
        values = table[texels]
    else:
        values = srgb_to_linear(texels).astype(np.float32) if srgb else texels.astype(np.float32)
    rows, width = row_gain.shape[0], column_gain.shape[0]
    gain = (row_gain.T[:, :rows, None] * column_gain.T[:, None, :]).reshape(n, -1)[:, :pixels]
    values *= gain[:, :, None] * scale[:, None, :].astype(np.float32)
    g = np.tensordot(operator.astype(np.float32), values, axes=(1, 0))  # 3×P×C
    model = _from_scaled_normals(np.moveaxis(g, 0, -1)[None], 1.0)
    normals_out[:] = model.normal[0]
    albedo_out[:] = model.albedo[0]


def _texel_table(dtype, srgb: bool) -> np.ndarray:
    """float32 value of every texel of ``dtype``: linear (the sRGB transfer undone when ``srgb``), in [0, 1]."""
    if srgb:
        return linear_lookup_table(dtype)
    levels = np.iinfo(dtype).max
    return (np.arange(levels + 1, dtype=np.float64) / levels).astype(np.float32)


def _light_scale(acquisition: Acquisition, n: int, channels: int) -> np.ndarray:
    """N×C factors dividing each light's values by its intensity (per channel, or the mean for grey images)."""
    if acquisition.intensities is None:
        return np.ones((n, channels), np.float32)
    intensities = np.asarray(acquisition.intensities, np.float64).reshape(n, -1)
    if intensities.shape[1] != channels:
        intensities = intensities.mean(axis=1, keepdims=True)
    return np.ascontiguousarray(1.0 / np.broadcast_to(intensities, (n, channels)), np.float32)
