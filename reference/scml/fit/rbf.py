"""PCA-RBF fitting (Relight's representation): a PCA basis of the per-pixel light responses.

Each pixel's responses to the N capture lights form a vector (3N values for
``rgb``, N per channel for ``ycc``).  PCA over a sample of pixels gives a mean
and k components; each pixel keeps k coefficients.  A decoder relights by
blending the per-light basis with Gaussian kernel weights (SCML-RBF-1).
"""
from __future__ import annotations

import numpy as np

from ..acquisition import Acquisition, to_float
from ..bases import YCC_FROM_RGB, median_nearest_chord, rbf_weights
from ..horizon import raise_to_horizon
from ..models import RBFModel
from ..progress import progress_bar
from ._streaming import DEFAULT_BLOCK_BYTES, FitPlan, MixedFold, run_plans

PCA_SAMPLE_PIXELS = 200_000
COVARIANCE_BATCH = 8
# σ candidates of the per-scene choice, as factors of the median nearest-light chord.
SIGMA_FACTORS = (0.35, 0.45, 0.6, 0.75, 0.9, 1.1, 1.4, 1.8, 2.4)
SIGMA_FACTOR = 0.6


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
            linear: bool = False, budget_bytes: int = DEFAULT_BLOCK_BYTES, seed: int = 0) -> RBFModel:
    """Fit a PCA-RBF model with ``components`` (k ≥ 1) principal components.

    ``color_model``: ``"rgb"`` (one PCA of 3N-vectors) or ``"ycc"`` (PCAs of
    Y with k and of Cb, Cr with max(1, k // 3) components each).  ``sigma``
    (chord units of unit vectors) is by default chosen per scene by
    :func:`cross_validated_sigma` from the sample the PCA uses.  Against the
    fixed :func:`default_sigma` (rank 18, linear fit, ``bench/realrti.py``)
    held-out PSNR on the RealRTI items changed by +0.61 dB on average
    (−1.12 on item5 to +2.29 on item6); on the five SynthRTI scenes it chose
    0.6 and the figures are unchanged.
    ``linear`` fits on linear values (output signal ``linear``).

    Two passes over the images and no stack: the first keeps a fixed random
    sample of pixels (up to 200 000; large JPEGs are decoded at reduced size
    for it, see :func:`sample_reduction`) for the PCA; the second projects every
    pixel, image by image, since a coefficient is linear in the pixel's
    responses (Σ_i x_i W_i minus the mean's projection).  ``budget_bytes``
    bounds the decoded images held in the second pass.
    """
    with progress_bar(2 * len(acquisition), "fit PCA-RBF") as bar:
        plan = rbf_plan(acquisition, components, color_model, sigma, linear, seed, bar)
        return run_plans(acquisition, [plan], progress=bar, block_bytes=budget_bytes)[0]


def rbf_plan(acquisition: Acquisition, components: int = 18, color_model: str = "rgb", sigma: float | None = None,
             linear: bool = False, seed: int = 0, progress=None) -> FitPlan:
    """The PCA-RBF fit as a consumer of the shared pass (see :func:`fit_rbf`).

    The sampling pass (reduced-size decodes, the PCA) runs here, before the
    shared pass; the projection is the plan's :class:`MixedFold`.
    """
    if color_model not in ("rgb", "ycc"):
        raise ValueError(f"RBF colour model must be 'rgb' or 'ycc', not {color_model!r}")
    if components < 1:
        raise ValueError("an RBF model needs at least one component")
    # The kernel centres are stored lights, so a light below the horizon becomes one just above it.
    directions = raise_to_horizon(acquisition.directions)
    n = len(directions)
    convert = linear and acquisition.signal == "srgb"
    scale = _intensity_scale(acquisition, n)
    light_means, covariance = _sample_moments(acquisition, convert, seed, progress)
    light_means *= scale
    covariance *= np.outer(scale.reshape(-1), scale.reshape(-1))
    if sigma is None:
        sigma, _ = cross_validated_sigma(directions, light_means, covariance)
    sigma = float(sigma)
    groups = _groups(color_model, components)
    means, bases = [], []
    for (k, _), (mean, group_covariance) in zip(groups, _group_moments(light_means, covariance, color_model)):
        values, eigenvectors = np.linalg.eigh(group_covariance)
        order = np.argsort(values)[::-1][:min(k, len(values))]
        means.append(mean)
        bases.append(eigenvectors[:, order].T)
    weights, offset = _projection(means, bases, n, color_model)
    weights *= scale[:, :, None]
    fold = MixedFold(weights, convert)
    basis = _layout(means, bases, n, color_model)
    counts = [b.shape[0] for b in bases]
    signal = "linear" if linear or acquisition.signal == "linear" else "srgb"

    def finish_for(source: Acquisition, projection: MixedFold) -> Callable[[], RBFModel]:
        def finish() -> RBFModel:
            coefficients = projection.result
            coefficients -= offset.astype(np.float32)
            height, width = source.shape[:2]
            return RBFModel(coefficients.reshape(height, width, -1), basis, counts, directions, sigma,
                            color_model=color_model, signal=signal)
        return finish

    def rows(other: Acquisition) -> FitPlan:
        projection = MixedFold(weights, convert)
        return FitPlan(f"PCA-RBF {components}", finish_for(other, projection), mixed=[projection])
    return FitPlan(f"PCA-RBF {components}", finish_for(acquisition, fold), mixed=[fold], rows=rows)


def _intensity_scale(acquisition: Acquisition, n: int) -> np.ndarray:
    """N×3 factors dividing each light's values by its intensity (ones when none are given)."""
    if acquisition.intensities is None:
        return np.ones((n, 3), np.float32)
    intensities = np.asarray(acquisition.intensities, np.float64).reshape(n, -1)
    return (1.0 / np.broadcast_to(intensities, (n, 3))).astype(np.float32)


def _sample_moments(acquisition: Acquisition, convert: bool, seed: int, bar) -> tuple[np.ndarray, np.ndarray]:
    """(N×3 means, 3N×3N covariance) of a fixed random sample of pixels' responses, from one pass over the images.

    Each image's samples are centred on their own mean as they arrive and
    their covariance with every earlier light is added at once, so the PCA's
    work overlaps the decoding and no cancellation of large raw moments occurs.
    """
    centred = means = covariance = None
    lights = len(acquisition)
    for light, pixels in enumerate(acquisition.iter_pixels(reduce=sample_reduction(acquisition))):
        flat = pixels.reshape(-1, pixels.shape[-1])
        if flat.shape[1] != 3:
            raise ValueError("PCA-RBF needs 3-channel images")
        if centred is None:
            count = min(PCA_SAMPLE_PIXELS, len(flat))
            index = np.sort(np.random.default_rng(seed).choice(len(flat), size=count, replace=False))
            centred = np.empty((3 * lights, count), np.float32)  # rows (light, channel)
            means = np.empty((lights, 3))
            covariance = np.empty((3 * lights, 3 * lights))
        values = to_float(flat[index], linear=convert).astype(np.float64)
        means[light] = values.mean(axis=0)
        centred[3 * light:3 * light + 3] = (values - means[light]).T
        if (light + 1) % COVARIANCE_BATCH == 0 or light + 1 == lights:
            # The new lights' covariance with every light so far: one product per batch keeps it compute-bound.
            rows = slice(3 * (light + 1 - ((light % COVARIANCE_BATCH) + 1)), 3 * light + 3)
            block = (centred[:rows.stop] @ centred[rows].T).astype(np.float64) / centred.shape[1]
            covariance[:rows.stop, rows] = block
            covariance[rows, :rows.stop] = block.T
        if bar is not None:
            bar.update(1)
    if centred is None:
        raise ValueError("the acquisition has no images")
    return means, covariance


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
