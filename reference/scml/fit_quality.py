"""The fit PSNR an encode reports: each model relit at a sample of its own fitting lights, against the photos.

The photos' texels come from the shared pass's :class:`~scml.fit._streaming.ImageSpool`,
so no photo is decoded a second time.  Work goes a band of rows at a time
(the models are sliced, never copied) on every core.  Models linear in
their coefficients (PTM ``rgb``, HSH, RBF, bilinear) are relit at every
scored light by one matrix product per band and compared with the texels
in a compiled loop (:mod:`scml._fit_quality_kernel`); Lambertian models
(photometric stereo) are relit inside such a loop, which also replaces the
power function of the sRGB encoding by the interpolated table; the others
(PTM ``lrgb``) are relit light by light.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
from threadpoolctl import threadpool_limits

from .acquisition import Acquisition, to_float
from ._fit_quality_kernel import add_lambertian_squared_errors, add_squared_errors, oetf_table
from .errors import FitError
from .bases import RGB_FROM_YCC, RGB_FROM_YCOCG, hsh_basis, linear_to_srgb, ptm_basis, unit
from .horizon import raise_to_horizon
from .models import BilinearModel, HSHModel, LambertianModel, PTMModel, RBFModel

PSNR_LIGHTS = 16
BAND_VALUES = 1 << 16  # texel values per band and light: a band's relit values stay in the caches
# Texel values scored per light at most (every k-th row, see psnr_row_step): on the 8-megapixel benchmark stack
# and RealRTI item1 upscaled 6x the sampled score was within 0.01 dB of the full one (bench/psnr_sample.py,
# the Performance page) at a tenth of the CPU time.
PSNR_SAMPLE_VALUES = 1 << 22


def psnr_lights(lights: int, limit: int = PSNR_LIGHTS) -> list[int]:
    """Indices of the fitting lights the fit PSNR is measured at: every ``lights // limit``-th one, from the first."""
    return list(range(0, lights, max(1, lights // limit)))


def psnr_row_step(shape) -> int:
    """k, the fit PSNR scoring every k-th image row from row 0, for photos of H×W(×C) ``shape``: the smallest k
    prime to 6 that scores at most :data:`PSNR_SAMPLE_VALUES` texel values per light (1, every row, for photos up
    to that).

    Prime to 6 so that the sample meets every phase of the periodic row structure photos have (JPEG's 8-row
    blocks and 16-row chroma, Bayer's 2 rows, integer upscaling): on RealRTI item1 upscaled 6×, every 12th row
    scored 0.07-0.18 dB above the full PSNR, every 13th 0.01-0.03 dB, every 7th (this default there) under
    0.01 dB.
    """
    height, row_values = int(shape[0]), max(1, int(np.prod(shape[1:])))
    step = max(1, -(-height // max(1, PSNR_SAMPLE_VALUES // row_values)))
    while step > 1 and (step % 2 == 0 or step % 3 == 0):
        step += 1
    return step


def fit_psnrs(models: list, acquisition: Acquisition, spool, workers: int | None = None) -> list[float]:
    """Mean PSNR (dB, display values) of each model over the spooled lights of :func:`psnr_lights`.

    For each light, PSNR = 10 log10(1 / MSE) of the model's relit values
    (sRGB-encoded first when a linear model fits sRGB photos) against the
    photo's values in [0, 1] (divided by the light's intensity when given);
    the score is the mean over the lights.  A light at or below the horizon
    is evaluated raised to it (:func:`~scml.horizon.raise_to_horizon`), as
    the file stores it.  The MSE is taken over every k-th image row from
    row 0, k from :func:`psnr_row_step` (all rows for photos of up to 2²²
    texel values, about 1.4 megapixels of RGB; on larger ones a systematic
    sample of at most that many values per light).  ``spool`` holds the texels (at least those
    of the PSNR lights, at least those rows).
    """
    lights = [light for light in psnr_lights(len(acquisition)) if light in spool]
    directions = raise_to_horizon(acquisition.directions)  # models are evaluated above the horizon only
    slots = [spool.lights.index(light) for light in lights]
    if spool.shape is None:
        raise FitError("the acquisition has no images")
    height, width, channels = spool.shape
    dtype = np.dtype(spool.dtype)
    step = psnr_row_step(spool.shape)
    sampled_rows = -(-height // step)
    rows = max(1, BAND_VALUES // max(1, width * channels))
    bands = [(first * step, min(height, (first + rows) * step)) for first in range(0, sampled_rows, rows)]

    forms = [linear_form(model, directions[lights]) for model in models]
    # Lambertian models are relit inside the compiled comparison too: albedo · max(0, n·l), then the same encoding.
    lambertian = np.stack([unit(directions[light]) for light in lights]).astype(np.float32) if lights else None
    encode = [model.signal == "linear" and acquisition.signal == "srgb" for model in models]
    scale = np.stack([_texel_scale(acquisition, light, dtype, channels) for light in lights]) if lights else None
    # Each band reads the scored lights' rows from the spool (see ImageSpool.read_rows): band slot j is light j.
    slot_array = np.arange(len(lights), dtype=np.int64)
    oetf = oetf_table()

    def band_errors(band) -> np.ndarray:
        top, bottom = band
        errors = np.zeros((len(models), len(lights)))
        rows_read = spool.read_rows(slots, top, bottom, step)
        band_texels = rows_read.reshape(len(slots), -1, channels)
        for row, (model, form) in enumerate(zip(models, forms)):
            if form is None and isinstance(model, LambertianModel) and lights:
                add_lambertian_squared_errors(
                    np.ascontiguousarray(model.normal[top:bottom:step].reshape(-1, 3), np.float32),
                    np.ascontiguousarray(model.albedo[top:bottom:step].reshape(-1, channels), np.float32),
                    lambertian, band_texels, slot_array, scale, encode[row], oetf, errors[row])
                continue
            if form is None:
                continue
            # One GEMM relights the band at every scored light; the compiled loop compares with the texels.
            relit = _relit_band(form, _rows(model, top, bottom, step).coefficients, len(lights), channels)
            add_squared_errors(relit, band_texels, slot_array, scale, encode[row], oetf, errors[row])
        generic = [row for row, form in enumerate(forms) if form is None and not isinstance(models[row], LambertianModel)]
        for column, light in enumerate(lights):
            if not generic:
                break
            photo = _photo(acquisition, light, rows_read[column])
            for row in generic:
                relit = _rows(models[row], top, bottom, step).relight(directions[light])
                if encode[row]:
                    relit = linear_to_srgb(relit).astype(np.float32)
                difference = np.subtract(relit, photo, dtype=np.float32)
                errors[row, column] = float(np.dot(difference.reshape(-1), difference.reshape(-1)))
        return errors

    workers = workers or os.cpu_count() or 1
    # Each band's BLAS products are small: a multi-threaded BLAS inside every worker only oversubscribes the cores.
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=workers) as pool:
        total = sum(pool.map(band_errors, bands))
    count = sampled_rows * width * channels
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


def linear_form(model, directions: np.ndarray) -> tuple[str, np.ndarray, np.ndarray] | None:
    """How the model's unclamped output at the J unit ``directions`` follows from its coefficients by one matrix
    product; None for a model that is not linear in them (PTM ``lrgb``, Lambertian).

    ``("channels", basis n × J, zeros)`` for per-channel terms (PTM ``rgb``,
    HSH: output[p, j, c] = coefficients[p, c, :] @ basis[:, j]);
    ``("mixed", weights K × (J·C), bias (J·C,))`` for PCA models (RBF,
    bilinear: output[p, j·C + c] = coefficients[p, :] @ weights[:, j·C + c]
    + bias[j·C + c]), whose YCbCr / YCoCg output is a linear transform of
    the blended basis.  Arrays are float32.
    """
    directions = np.asarray(directions, np.float64).reshape(-1, 3)
    if isinstance(model, HSHModel) or (isinstance(model, PTMModel) and model.color_model == "rgb"):
        basis = hsh_basis(unit(directions), model.order) if isinstance(model, HSHModel) else ptm_basis(unit(directions))
        return "channels", np.ascontiguousarray(basis.T, np.float32), np.zeros(0, np.float32)
    if isinstance(model, (RBFModel, BilinearModel)):
        blocks, biases = [], []
        for direction in directions:
            mean, components = model.blended_basis(direction)
            if model.color_model != "rgb":
                transform = RGB_FROM_YCOCG if model.color_model == "ycocg" else RGB_FROM_YCC
                mean, components = mean @ transform.T, components @ transform.T
            blocks.append(components)
            biases.append(mean)
        return "mixed", np.concatenate(blocks, axis=1).astype(np.float32), np.concatenate(biases).astype(np.float32)
    return None


def _relit_band(form, coefficients: np.ndarray, lights: int, channels: int) -> np.ndarray:
    """The band's unclamped outputs P × J × C (a strided view for per-channel models) by :func:`linear_form`."""
    kind, weights, bias = form
    if kind == "channels":
        terms = weights.shape[0]
        flat = coefficients.reshape(-1, channels, terms)
        relit = np.empty((channels, len(flat), lights), np.float32)
        for c in range(channels):
            np.dot(flat[:, c, :], weights, out=relit[c])
        return relit.transpose(1, 2, 0)
    relit = np.dot(coefficients.reshape(-1, weights.shape[0]), weights)
    relit += bias
    return relit.reshape(len(relit), lights, channels)


def _texel_scale(acquisition: Acquisition, light: int, dtype, channels: int) -> np.ndarray:
    """Per channel, the factor from a texel of ``light``'s photo to its value in [0, 1] divided by its intensity."""
    scale = np.full(channels, 1.0 if dtype == np.float32 else 1.0 / np.iinfo(dtype).max)
    if acquisition.intensities is not None:
        intensity = np.atleast_1d(np.asarray(acquisition.intensities[light], np.float64))
        scale = scale / (intensity.mean() if intensity.size != channels else intensity)
    return scale.astype(np.float32)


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


def _rows(model, top: int, bottom: int, step: int = 1):
    """The model restricted to image rows ``range(top, bottom, step)``: a view of its per-pixel arrays."""
    rows = slice(top, bottom, step)
    if isinstance(model, (PTMModel, HSHModel, RBFModel, BilinearModel)):
        return replace(model, coefficients=model.coefficients[rows])
    if isinstance(model, LambertianModel):
        return replace(model, normal=model.normal[rows], albedo=model.albedo[rows])
    raise TypeError(f"cannot score a model of type {type(model).__name__}")
