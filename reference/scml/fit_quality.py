"""The fit PSNR an encode reports: each model relit at a sample of its own fitting lights, against the photos.

The photos' texels come from the shared pass's :class:`~scml.fit._streaming.ImageSpool`,
so no photo is decoded a second time.  Work goes a band of rows at a time
(the models are sliced, never copied) on every core: each band's photos are
converted to floats once for all models.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
from threadpoolctl import threadpool_limits

from .acquisition import Acquisition, to_float
from .bases import hsh_basis, linear_to_srgb, ptm_basis, unit
from .horizon import raise_to_horizon
from .models import BilinearModel, HSHModel, LambertianModel, PTMModel, RBFModel

PSNR_LIGHTS = 16
BAND_VALUES = 1 << 19  # texel values per band and light: a band's floats stay in the caches


def psnr_lights(lights: int, limit: int = PSNR_LIGHTS) -> list[int]:
    """Indices of the fitting lights the fit PSNR is measured at: every ``lights // limit``-th one, from the first."""
    return list(range(0, lights, max(1, lights // limit)))


def fit_psnrs(models: list, acquisition: Acquisition, spool, workers: int | None = None) -> list[float]:
    """Mean PSNR (dB, display values) of each model over the spooled lights of :func:`psnr_lights`.

    For each light, PSNR = 10 log10(1 / MSE) of the model's relit values
    (sRGB-encoded first when a linear model fits sRGB photos) against the
    photo's values in [0, 1] (divided by the light's intensity when given);
    the score is the mean over the lights.  A light at or below the horizon
    is evaluated raised to it (:func:`~scml.horizon.raise_to_horizon`), as
    the file stores it.  ``spool`` holds the texels (at least those of the
    PSNR lights).
    """
    lights = [light for light in psnr_lights(len(acquisition)) if light in spool]
    directions = raise_to_horizon(acquisition.directions)  # models are evaluated above the horizon only
    texels = spool.texels()
    slots = [spool.lights.index(light) for light in lights]
    height, width, channels = texels.shape[1:]
    rows = max(1, BAND_VALUES // max(1, width * channels))
    bands = [(top, min(height, top + rows)) for top in range(0, height, rows)]

    def band_errors(band) -> np.ndarray:
        top, bottom = band
        errors = np.zeros((len(models), len(lights)))
        for column, (light, slot) in enumerate(zip(lights, slots)):
            photo = _photo(acquisition, light, np.asarray(texels[slot, top:bottom]))
            for row, model in enumerate(models):
                relit = _relight(_rows(model, top, bottom), directions[light])
                if model.signal == "linear" and acquisition.signal == "srgb":
                    relit = linear_to_srgb(relit).astype(np.float32)
                difference = np.subtract(relit, photo, dtype=np.float32)
                errors[row, column] = float(np.dot(difference.reshape(-1), difference.reshape(-1)))
        return errors

    workers = workers or os.cpu_count() or 1
    # Each band's BLAS products are small: a multi-threaded BLAS inside every worker only oversubscribes the cores.
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=workers) as pool:
        total = sum(pool.map(band_errors, bands))
    count = height * width * channels
    scores = []
    for row in range(len(models)):
        mse = np.asarray(total[row], np.float64) / count if len(lights) else np.zeros(0)
        with np.errstate(divide="ignore"):
            per_light = np.where(mse > 0, 10 * np.log10(1.0 / np.maximum(mse, 1e-300)), np.inf)
        scores.append(float(np.mean(per_light)) if len(per_light) else float("nan"))
    return scores


def _photo(acquisition: Acquisition, light: int, texels: np.ndarray) -> np.ndarray:
    """A band of one photo as float32 values in [0, 1], divided by the light's intensity (as ``iter_images``)."""
    image = to_float(texels)
    if acquisition.intensities is not None:
        intensity = np.atleast_1d(acquisition.intensities[light]).astype(np.float32)
        image = image / (intensity.mean() if image.shape[-1] != intensity.size else intensity)
    return image


def _relight(model, direction) -> np.ndarray:
    """``model.relight(direction)``; for per-channel polynomial models one BLAS matrix-vector product instead of
    numpy's stacked matmul of many small vectors (the same sums, several times faster)."""
    if isinstance(model, HSHModel) or (isinstance(model, PTMModel) and model.color_model == "rgb"):
        light = unit(np.asarray(direction, np.float64).reshape(3))
        basis = (hsh_basis(light, model.order) if isinstance(model, HSHModel) else ptm_basis(light)).astype(np.float32)
        terms = model.coefficients.shape[-1]
        values = np.dot(model.coefficients.reshape(-1, terms), basis.reshape(terms))
        return np.clip(values, 0, 1, out=values).reshape(model.coefficients.shape[:-1])
    return model.relight(direction)


def _rows(model, top: int, bottom: int):
    """The model restricted to image rows [top, bottom): a view of its per-pixel arrays."""
    if isinstance(model, (PTMModel, HSHModel, RBFModel, BilinearModel)):
        return replace(model, coefficients=model.coefficients[top:bottom])
    if isinstance(model, LambertianModel):
        return replace(model, normal=model.normal[top:bottom], albedo=model.albedo[top:bottom])
    raise TypeError(f"cannot score a model of type {type(model).__name__}")
