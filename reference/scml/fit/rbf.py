"""PCA-RBF fitting (Relight's representation): a PCA basis of the per-pixel light responses.

Each pixel's responses to the N capture lights form a vector (3N values for
``rgb``, N per channel for ``ycc``).  PCA over a sample of pixels gives a mean
and k components; each pixel keeps k coefficients.  A decoder relights by
blending the per-light basis with Gaussian kernel weights (SCML-RBF-1).
"""
from __future__ import annotations

import threading

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from ..acquisition import Acquisition, to_float
from ..bases import RBF_DEFAULT_CUTOFF, YCC_FROM_RGB, median_nearest_chord, rbf_weights
from ..horizon import raise_to_horizon
from ..models import RBFModel
from ..progress import progress_bar
from ._convert_kernel import convert_rows
from ._streaming import DEFAULT_BLOCK_BYTES, FitPlan, MixedFold, run_plans
from .smoothing import (MEASURED_SIGMA_FACTORS, SPACES, Smoother, SmoothingChoice, choose_smoothing,
                        virtual_directions)

PCA_SAMPLE_PIXELS = 200_000
# σ candidates of the per-scene choice, as factors of the median nearest-light chord.
SIGMA_FACTORS = MEASURED_SIGMA_FACTORS
SIGMA_FACTOR = 0.6
# σ candidates of a smooth basis, as factors of the median nearest-light chord: wide enough for the blend to carry
# smooth functions, narrow enough to stay well conditioned.
RESAMPLING_FACTORS = (1.0, 1.25, 1.5, 2.0, 2.5)
SMOOTHING_SAMPLE_PIXELS = 4000  # pixels of the leave-one-light-out comparison, as displayed, of the finalists
SCREENING_SAMPLE_PIXELS = 50_000  # pixels of the lights' second moments that rank every candidate in closed form


def default_sigma(directions: np.ndarray) -> float:
    """σ from the layout: 0.6 × the median nearest-neighbour chord distance (methods.md's measured rule)."""
    return SIGMA_FACTOR * median_nearest_chord(directions)


def cross_validated_sigma(directions: np.ndarray, means: np.ndarray, covariance: np.ndarray,
                          factors=SIGMA_FACTORS) -> tuple[float, dict]:
    """(σ, {σ factor: RMS error}) of the kernel width that best predicts each light from the others.

    Each capture light is left out in turn and its responses are predicted
    by the decoder's kernel blend (SCML-RBF-1) of the other lights'
    responses; the mean squared error over the sampled pixels follows
    exactly from their per-light ``means`` (N×3) and ``covariance``
    (3N×3N, rows (light, channel)), so no pixel is revisited.  ``factors``
    multiply the median nearest-light chord; values are in the fit's signal
    space, RMS errors in its units (0–1).
    """
    n = len(directions)
    chord = median_nearest_chord(directions)
    blocks = covariance.reshape(n, 3, n, 3)
    errors = {}
    for factor in factors:
        sigma = factor * chord
        blend = np.zeros((n, n))
        for light in range(n):
            others = np.delete(np.arange(n), light)
            blend[light, others] = rbf_weights(directions[light], directions[others], sigma)
        residual = np.eye(n) - blend
        squared = 0.0
        for channel in range(3):
            spread = np.sum((residual @ blocks[:, channel, :, channel]) * residual, axis=1)
            squared += np.mean(spread + (residual @ means[:, channel]) ** 2)
        errors[factor] = float(np.sqrt(max(squared, 0.0) / 3))
    best = min(errors, key=errors.get)
    return best * chord, errors


def fit_rbf(acquisition: Acquisition, components: int = 18, color_model: str = "rgb", sigma: float | None = None,
            linear: bool | None = False, budget_bytes: int = DEFAULT_BLOCK_BYTES, seed: int = 0,
            smooth: bool = True) -> RBFModel:
    """Fit a PCA-RBF model with ``components`` (k ≥ 1) principal components.

    ``color_model``: ``"rgb"`` (one PCA of 3N-vectors) or ``"ycc"`` (PCAs of
    Y with k and of Cb, Cr with max(1, k // 3) components each).
    ``linear`` fits on linear values (output signal ``linear``), ``False`` on
    the stored values, ``None`` chooses per scene (see below).

    With ``smooth`` (the default) the basis stored at the kernel centres is
    not the principal components as measured at the capture lights but
    values whose kernel blend (SCML-RBF-1) reproduces, over about a thousand virtual
    directions spread across the lights' part of the hemisphere, a ridge fit
    of hemispherical harmonics to each component (:mod:`scml.fit.smoothing`):
    the harmonics' order and ridge weight, and with ``linear=None`` the
    fitting space, are chosen by leave-one-light-out cross-validation, and
    σ (unless given) is the candidate whose blend reproduces the smooth
    functions best.  The measured components, blended at each σ of
    :data:`SIGMA_FACTORS`, compete in the same cross-validation and are kept
    where they predict the left-out lights better (on none of the SynthRTI
    and RealRTI scenes measured).  On the ten RealRTI items (``bench/realrti.py``, rank
    27) this raised held-out PSNR by 5.4 dB on average (2.0 to 11.6) over the
    measured-component basis.  Without ``smooth`` the basis is the measured
    components, which the blend reproduces exactly at the lights when σ is
    small, and σ defaults to :func:`cross_validated_sigma`.
    The choices are in the model's ``fit_record`` for the processing step.

    Two passes over the images and no stack: the first keeps a fixed random
    sample of pixels (up to 200 000; large JPEGs are decoded at reduced size
    for it, see :func:`sample_reduction`) for the PCA; the second projects every
    pixel, image by image, since a coefficient is linear in the pixel's
    responses (Σ_i x_i W_i minus the mean's projection).  ``budget_bytes``
    bounds the decoded images held in the second pass.
    """
    with progress_bar(2 * len(acquisition), "fit PCA-RBF") as bar:
        plan = rbf_plan(acquisition, components, color_model, sigma, linear, seed, bar, smooth)
        return run_plans(acquisition, [plan], progress=bar, block_bytes=budget_bytes)[0]


def rbf_plan(acquisition: Acquisition, components: int = 18, color_model: str = "rgb", sigma: float | None = None,
             linear: bool | None = False, seed: int = 0, progress=None, smooth: bool = True) -> FitPlan:
    """The PCA-RBF fit as a consumer of the shared pass (see :func:`fit_rbf`).

    The sampling pass (reduced-size decodes, the PCA and the choices) runs
    here, before the shared pass; the projection is the plan's :class:`MixedFold`.
    """
    # Single-threaded BLAS: on the shared 2-core machine a threaded GEMM beside the decoder ran 16 times slower.
    with threadpool_limits(limits=1, user_api="blas"):
        return _rbf_plan(acquisition, components, color_model, sigma, linear, seed, progress, smooth)


@dataclass
class PCAFit:
    """The sampling pass's result shared by the PCA models (PCA-RBF, bilinear): the basis at the capture lights.

    ``means``/``bases``/``variances`` per PCA group, at the N ``directions``
    (raised to the horizon); a pixel's coefficients are Σ_i x_i ``weights``[i]
    − ``offset`` over its responses x_i (linearised first when ``convert``);
    ``choice`` is the basis smoothing (None without ``smooth``), ``record``
    the choices so far, ``light_means``/``covariance`` the sample's moments.
    """

    directions: np.ndarray
    means: list
    bases: list
    variances: list
    weights: np.ndarray
    offset: np.ndarray
    convert: bool
    linear: bool
    choice: SmoothingChoice | None
    record: dict
    light_means: np.ndarray
    covariance: np.ndarray


def pca_fit(acquisition: Acquisition, components: int, color_model: str, linear: bool | None, seed: int, progress,
            smooth: bool) -> PCAFit:
    """The PCA of a sample of pixels at the capture lights, and with ``smooth`` the basis smoothing chosen for it."""
    if color_model not in ("rgb", "ycc"):
        raise ValueError(f"RBF colour model must be 'rgb' or 'ycc', not {color_model!r}")
    if components < 1:
        raise ValueError("an RBF model needs at least one component")
    # The kernel centres are stored lights, so a light below the horizon becomes one just above it.
    directions = raise_to_horizon(acquisition.directions)
    n = len(directions)
    scale = _intensity_scale(acquisition, n)
    loading = _load_in_background() if smooth else None
    texels = _sample_texels(acquisition, seed, progress)
    if loading is not None:
        loading.join()
    record = {}
    choice = None
    if smooth:
        sample = to_float(texels[:, :, :SMOOTHING_SAMPLE_PIXELS]).transpose(0, 2, 1) * scale[:, None, :]
        if acquisition.signal == "srgb" and linear is not None:
            spaces = ("linear",) if linear else ("srgb",)
        else:
            spaces = SPACES if acquisition.signal == "srgb" else ("linear",)
        grams = {space: _light_gram(texels[:, :, :SCREENING_SAMPLE_PIXELS], space == "linear" and
                                    acquisition.signal == "srgb", scale) for space in spaces}
        choice = choose_smoothing(directions, sample, acquisition.signal, spaces=spaces, grams=grams)
        linear = choice.space == "linear"
        record.update(choice.record())
    convert = bool(linear) and acquisition.signal == "srgb"
    light_means, covariance = _moments(texels, convert)
    light_means *= scale
    covariance *= np.outer(scale.reshape(-1), scale.reshape(-1))
    groups = _groups(color_model, components)
    means, bases, variances = [], [], []
    for (k, _), (mean, group_covariance) in zip(groups, _group_moments(light_means, covariance, color_model)):
        values, eigenvectors = np.linalg.eigh(group_covariance)
        order = np.argsort(values)[::-1][:min(k, len(values))]
        means.append(mean)
        bases.append(eigenvectors[:, order].T)
        variances.append(np.maximum(values[order], 0.0))
    weights, offset = _projection(means, bases, n, color_model)
    weights *= scale[:, :, None]
    return PCAFit(directions, means, bases, variances, weights, offset, convert, bool(linear), choice, record,
                  light_means, covariance)


def _rbf_plan(acquisition, components, color_model, sigma, linear, seed, progress, smooth) -> FitPlan:
    fit = pca_fit(acquisition, components, color_model, linear, seed, progress, smooth)
    directions, means, bases, variances, choice, record = (fit.directions, fit.means, fit.bases, fit.variances,
                                                           fit.choice, fit.record)
    weights, offset, convert, linear, n = fit.weights, fit.offset, fit.convert, fit.linear, len(fit.directions)
    light_means, covariance = fit.light_means, fit.covariance
    fold = MixedFold(weights, convert)
    if choice is not None and choice.measured:
        smooth = False  # cross-validation preferred the components as measured (no smooth function follows them)
        if sigma is None:
            sigma = choice.sigma_factor * median_nearest_chord(directions)
    if smooth:
        smoother = Smoother(directions, choice.order, choice.ridge)
        sigma, resample, fidelity = resampling(directions, smoother, means, bases, variances, n, sigma)
        means = [resample_values(resample, m, n) for m in means]
        bases = [resample_values(resample, b, n) for b in bases]
        record["basisResampling"] = {"virtualDirections": fidelity["virtual"], "sigmaFactor": fidelity["factor"],
                                     "relativeResidual": round(fidelity["residual"], 6)}
    elif sigma is None:
        sigma, _ = cross_validated_sigma(directions, light_means, covariance)
    sigma = float(sigma)
    basis = _layout(means, bases, n, color_model)
    counts = [b.shape[0] for b in bases]
    signal = "linear" if linear or acquisition.signal == "linear" else "srgb"

    def finish_for(source: Acquisition, projection: MixedFold) -> Callable[[], RBFModel]:
        def finish() -> RBFModel:
            coefficients = projection.result
            coefficients -= offset.astype(np.float32)
            height, width = source.shape[:2]
            return RBFModel(coefficients.reshape(height, width, -1), basis, counts, directions, sigma,
                            color_model=color_model, signal=signal, fit_record=record)
        return finish

    def rows(other: Acquisition) -> FitPlan:
        projection = MixedFold(weights, convert)
        return FitPlan(f"PCA-RBF {components}", finish_for(other, projection), mixed=[projection])
    return FitPlan(f"PCA-RBF {components}", finish_for(acquisition, fold), mixed=[fold], rows=rows)


def kernel_weight_matrix(lights: np.ndarray, centres: np.ndarray, sigma: float,
                         cutoff: float = RBF_DEFAULT_CUTOFF) -> np.ndarray:
    """M×N kernel weights ŵ at M unit ``lights`` over N unit ``centres``: :func:`~scml.bases.rbf_weights` row by row."""
    distances = np.sum((lights[:, None, :] - centres[None, :, :]) ** 2, axis=2)
    raw = np.exp(-(distances - distances.min(axis=1, keepdims=True)) / (sigma * sigma))
    weights = raw / raw.sum(axis=1, keepdims=True)
    weights = np.where(weights > cutoff, weights, 0.0)
    totals = weights.sum(axis=1, keepdims=True)
    nearest = np.zeros_like(weights)
    nearest[np.arange(len(lights)), np.argmin(distances, axis=1)] = 1.0
    return np.where(totals > 0, weights / np.where(totals > 0, totals, 1.0), nearest)


def resample_values(operator: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Apply the N×N light ``operator`` to per-light ``values``: rows of N·3 (rgb) or N (ycc) numbers, or one such vector."""
    flat = np.atleast_2d(values)
    per_light = flat.reshape(len(flat), n, -1)
    out = np.einsum("ij,rjc->ric", operator, per_light).reshape(flat.shape)
    return out if values.ndim > 1 else out[0]


def resampling(directions: np.ndarray, smoother: Smoother, means: list, bases: list, variances: list, n: int,
               sigma: float | None = None, factors=RESAMPLING_FACTORS) -> tuple[float, np.ndarray, dict]:
    """(σ, N×N operator, fidelity) storing at the centres the values whose blend follows the smooth fits.

    The operator maps per-light values v to centre values b minimising
    Σ_virtual (Φ b − S v)² + ε ‖b‖² over virtual directions, Φ the decoder's
    kernel weights there and S the smoother; ε (10⁻⁶ of the mean diagonal
    of ΦᵀΦ) keeps b bounded.  Unless ``sigma`` is given, the factor of the
    median nearest-light chord whose blend reproduces the smooth mean and
    components (weighted by their variances) with the least relative residual wins.
    """
    virtual = virtual_directions(directions)
    targets = smoother.operator(virtual)  # V×N
    chord = median_nearest_chord(directions)
    vectors = []
    for mean, basis, variance in zip(means, bases, variances):
        vectors.append(mean.reshape(n, -1))
        vectors += [component.reshape(n, -1) * np.sqrt(v) for component, v in zip(basis, variance)]
    stacked = np.concatenate(vectors, axis=1)  # N × (all weighted per-light columns)
    smooth = targets @ stacked
    candidates = [sigma / chord] if sigma is not None else list(factors)
    best = None
    for factor in candidates:
        blend = kernel_weight_matrix(virtual, directions, factor * chord)  # V×N
        gram = blend.T @ blend
        ridge = 1e-6 * np.trace(gram) / n
        operator = np.linalg.solve(gram + ridge * np.eye(n), blend.T @ targets)
        residual = float(np.linalg.norm(blend @ operator @ stacked - smooth) / max(np.linalg.norm(smooth), 1e-12))
        if best is None or residual < best[2]:
            best = (factor, operator, residual)
    factor, operator, residual = best
    return factor * chord, operator, {"virtual": len(virtual), "factor": round(float(factor), 4), "residual": residual}


def _intensity_scale(acquisition: Acquisition, n: int) -> np.ndarray:
    """N×3 factors dividing each light's values by its intensity (ones when none are given)."""
    if acquisition.intensities is None:
        return np.ones((n, 3), np.float32)
    intensities = np.asarray(acquisition.intensities, np.float64).reshape(n, -1)
    return (1.0 / np.broadcast_to(intensities, (n, 3))).astype(np.float32)


def _load_in_background() -> threading.Thread:
    """A started thread that loads what the sample's analysis needs next (numba's compiler state with the compiled
    conversion, SciPy's Legendre functions), about 1.2 s in a fresh process, while this one waits for the sample's
    photos to decode (the wait releases the GIL).  A failure here is left for the real call to report."""
    def load() -> None:
        try:
            from scipy.special import lpmv  # noqa: F401 - imported for the smoothing choice
            convert_rows(np.zeros((1, 1), np.uint8), np.zeros(256, np.float32), np.zeros((1, 1), np.float32))
        except Exception:  # noqa: BLE001 - only a head start
            pass
    thread = threading.Thread(target=load, name="scml-load-pca", daemon=True)
    thread.start()
    return thread


def _sample_texels(acquisition: Acquisition, seed: int, bar) -> np.ndarray:
    """N×3×P integer texels of a fixed random sample of P pixels (up to 200 000), from one pass over the images."""
    texels = None
    for light, pixels in enumerate(acquisition.iter_pixels(reduce=sample_reduction(acquisition))):
        flat = pixels.reshape(-1, pixels.shape[-1])
        if flat.shape[1] != 3:
            raise ValueError("PCA-RBF needs 3-channel images")
        if texels is None:
            count = min(PCA_SAMPLE_PIXELS, len(flat))
            index = np.random.default_rng(seed).choice(len(flat), size=count, replace=False)
            texels = np.empty((len(acquisition), 3, count), flat.dtype)
        for channel in range(3):  # a gather per channel: assigning flat[index].T was five times slower
            texels[light, channel] = flat[index, channel]
        if bar is not None:
            bar.update(1)
    if texels is None:
        raise ValueError("the acquisition has no images")
    return texels


def _floats(texels: np.ndarray, linear: bool) -> np.ndarray:
    """:func:`~scml.acquisition.to_float` of 2-D ``texels`` (float32, 0–1, linearised when ``linear``) by a compiled
    look-up: ``np.take`` widens every uint8 index first, several times slower on the sample's 36 million values."""
    if texels.dtype == np.float32:
        return to_float(texels, linear)
    table = to_float(np.arange(np.iinfo(texels.dtype).max + 1, dtype=texels.dtype), linear)
    out = np.empty(texels.shape, np.float32)
    convert_rows(texels, table, out)
    return out


def _light_gram(texels: np.ndarray, convert: bool, scale: np.ndarray) -> np.ndarray:
    """N×N second moments over pixels and channels of the texels (N×3×P) as floats scaled by ``scale`` (N×3)."""
    lights, channels, count = texels.shape
    values = _floats(texels.reshape(lights * channels, count), convert).reshape(lights, channels, count)
    gram = np.zeros((lights, lights))
    for channel in range(channels):
        scaled = values[:, channel].astype(np.float64) * scale[:, channel, None]
        gram += scaled @ scaled.T  # float64: the candidates' errors are small differences of these moments
    return gram / (channels * count)


def _moments(texels: np.ndarray, convert: bool) -> tuple[np.ndarray, np.ndarray]:
    """(N×3 means, 3N×3N covariance, rows (light, channel)) of the sampled texels as floats, linearised when ``convert``."""
    lights, _, count = texels.shape
    values = _floats(texels.reshape(3 * lights, count), convert)
    means = values.mean(axis=1, dtype=np.float64)
    values -= means[:, None].astype(np.float32)
    covariance = (values @ values.T).astype(np.float64) / count
    return means.reshape(lights, 3), covariance


def sample_reduction(acquisition: Acquisition) -> int:
    """The JPEG decode reduction (1, 2 or 4) that still leaves twice the PCA sample in pixels.

    On the 8-megapixel benchmark stack, a basis from quarter-size decodes
    reconstructed held-out full-resolution pixels at 42.209 dB against 42.210
    dB from full decodes (rank 18), and the decodes were 7.5 times faster.
    """
    pixels = acquisition.image_bytes() // 3
    for reduce in (4, 2):
        if pixels // (reduce * reduce) >= 2 * PCA_SAMPLE_PIXELS:
            return reduce
    return 1


def _group_moments(means: np.ndarray, covariance: np.ndarray, color_model: str) -> list:
    """(mean, covariance) of each PCA group: the RGB 3N-vectors, or Y, Cb and Cr N-vectors (linear in RGB)."""
    if color_model == "rgb":
        return [(means.reshape(-1), covariance)]
    n = len(means)
    blocks = covariance.reshape(n, 3, n, 3)
    transform = YCC_FROM_RGB.astype(np.float64)
    return [(means @ transform[g], np.einsum("c,icjd,d->ij", transform[g], blocks, transform[g])) for g in range(3)]


def _projection(means: list, bases: list, n: int, color_model: str) -> tuple[np.ndarray, np.ndarray]:
    """(W: N×3×K float32, offset: K) with coefficient = Σ_i x_i · W[i] − offset for a pixel's RGB responses x_i."""
    if color_model == "rgb":
        (mean,), (basis,) = means, bases
        weights = basis.T.reshape(n, 3, -1)  # basis rows index (light, channel) as i·3 + c
        return weights.astype(np.float32), basis @ mean
    transform = YCC_FROM_RGB.astype(np.float64)  # ycc = M · rgb
    columns, offsets = [], []
    for g, (mean, basis) in enumerate(zip(means, bases)):
        # coefficient m of group g = Σ_i (M[g] · x_i) B[m, i] − B[m] · mean
        columns.append(np.einsum("c,mi->icm", transform[g], basis))
        offsets.append(basis @ mean)
    return np.concatenate(columns, axis=2).astype(np.float32), np.concatenate(offsets)


def _groups(color_model: str, k: int) -> list[tuple[int, int]]:
    """(components, channels per vector) per PCA group."""
    if color_model == "rgb":
        return [(k, 3)]
    chroma = max(1, k // 3)
    return [(k, 1), (chroma, 1), (chroma, 1)]


def _layout(means, bases, n, color_model) -> np.ndarray:
    """The spec's basis array: rgb [(p·N + i)·3 + c]; ycc blocks [o_g + p·N + i]."""
    blocks = []
    for mean, components in zip(means, bases):
        blocks.append(np.concatenate([mean[None, :], components], axis=0).reshape(-1))
    return np.concatenate(blocks).astype(np.float32)
