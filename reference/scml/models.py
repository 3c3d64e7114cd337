"""Model objects: relight at any light direction, derive normals.

Every model stores per-pixel coefficients as float32 arrays H×W×…; relight
returns H×W×C values in the model's signal space, clamped to [0, 1]
(SCML-MODEL-3).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from .bases import hsh_basis, ptm_basis, unit

PIXEL_CHUNK = 1 << 16


def _light(direction) -> np.ndarray:
    direction = unit(np.asarray(direction, dtype=np.float64).reshape(3))
    if direction[2] <= 0:
        raise ValueError("a light direction must have a positive Z component")
    return direction


@dataclass
class PTMModel:
    """PTM coefficients: H×W×C×6 for ``rgb``, H×W×9 (6 luminance + RGB) for ``lrgb``."""

    coefficients: np.ndarray
    color_model: str = "rgb"
    signal: str = "srgb"
    condition: float = float("nan")

    def relight(self, direction) -> np.ndarray:
        """Values H×W×C at the unit light ``direction`` (lz > 0), clamped to [0, 1]."""
        basis = ptm_basis(_light(direction)).astype(np.float32)
        if self.color_model == "rgb":
            return np.clip(self.coefficients @ basis, 0, 1)
        luminance = self.coefficients[..., :6] @ basis
        return np.clip(self.coefficients[..., 6:9] * luminance[..., None], 0, 1)

    def luminance_coefficients(self) -> np.ndarray:
        """H×W×6 coefficients of the luminance polynomial."""
        return self.coefficients[..., :6] if self.color_model == "lrgb" else channel_mean(self.coefficients)

    def normals(self) -> np.ndarray:
        """Unit normals H×W×3: direction of the luminance maximum (closed form, rim fallback)."""
        if self.color_model == "lrgb":
            return ptm_normals(self.coefficients[..., :6])
        # The channel mean is taken pixel by pixel inside the normals' loop: no full-size luminance array.
        return ptm_normals(self.coefficients, per_channel=True)


def channel_mean(coefficients: np.ndarray) -> np.ndarray:
    """The mean over the channel axis of H×W×C×n per-channel coefficients: H×W×n (float32 in, float32 out).

    The same sums as ``coefficients.mean(axis=2)``, a channel at a time: the
    strided reduction over a middle axis was ten times slower on 8 MP.
    """
    total = coefficients[..., 0, :].copy()
    for channel in range(1, coefficients.shape[2]):
        total += coefficients[..., channel, :]
    total /= coefficients.shape[2]
    return total


# Below this many pixels, normals are computed in numpy unless numba is loaded already: importing it and loading
# compiled code costs about 1.3 s, which a small legacy import would spend for nothing.
COMPILED_NORMALS_PIXELS = 4 << 20


def compiled_normals(pixels: int) -> bool:
    """Whether normals of ``pixels`` pixels are computed by the compiled loops (both ways give the same floats)."""
    import sys
    return pixels >= COMPILED_NORMALS_PIXELS or "numba" in sys.modules


def ptm_normals(a: np.ndarray, per_channel: bool = False) -> np.ndarray:
    """Normals from H×W×6 PTM luminance coefficients (SCML-PTM-5), a band of rows at a time on every core.

    Interior maximum in closed form; otherwise the maximum on the rim (lz = 0),
    where L(θ) is a trigonometric polynomial of degree 2: the best of 32
    angles refined by Newton steps on L'(θ) = 0.  With ``per_channel``, ``a``
    is H×W×C×6 and the luminance is the channel mean (:func:`channel_mean`).
    On large images (see :func:`compiled_normals`) the per-pixel loop is
    compiled (:mod:`scml._polynomial_normals_kernel`, four times faster),
    else :func:`_ptm_normals_chunk`: the same arithmetic in the same order.
    """
    if compiled_normals(a.shape[0] * a.shape[1]):
        from ._polynomial_normals_kernel import ptm_normals_rows

        def band(rows: np.ndarray) -> np.ndarray:
            pixels = rows.reshape(-1, rows.shape[2], rows.shape[3]) if per_channel else rows.reshape(-1, 1, rows.shape[-1])
            out = np.empty((len(pixels), 3), np.float32)
            ptm_normals_rows(pixels, _RIM_ANGLES, _RIM_BASIS, out)
            return out
    else:
        def band(rows: np.ndarray) -> np.ndarray:
            coefficients = channel_mean(rows) if per_channel else rows
            return _ptm_normals_chunk(coefficients.reshape(-1, 6).astype(np.float64))
    return map_row_bands(band, a, 3)


def map_row_bands(function, values: np.ndarray, channels: int, pixels: int = PIXEL_CHUNK) -> np.ndarray:
    """float32 H×W×``channels``: ``function`` of each band of about ``pixels`` pixels' rows of H×W×… ``values``.

    The bands run on every core (numpy releases the GIL in their ufuncs and
    single-threaded BLAS calls) and stay in the caches, where one full-size
    array per step would stream the whole image through memory again.
    ``function`` must treat every pixel alone: the result is then the same
    as on the whole image at once.
    """
    from concurrent.futures import ThreadPoolExecutor
    import os

    from threadpoolctl import threadpool_limits
    height, width = values.shape[:2]
    rows = max(1, pixels // max(width, 1))
    out = np.empty((height, width, channels), np.float32)

    def band(top: int) -> None:
        out[top:top + rows] = function(values[top:top + rows]).reshape(-1, width, channels)

    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(band, range(0, height, rows)))
    return out


RIM_COARSE = 32
_RIM_ANGLES = np.linspace(0, 2 * math.pi, RIM_COARSE, endpoint=False)
_RIM_BASIS = np.stack([np.cos(_RIM_ANGLES) ** 2, np.sin(_RIM_ANGLES) ** 2, np.cos(_RIM_ANGLES) * np.sin(_RIM_ANGLES),
                       np.cos(_RIM_ANGLES), np.sin(_RIM_ANGLES)])


def _ptm_normals_chunk(a: np.ndarray) -> np.ndarray:
    """float64 P × 3 normals of float64 P × 6 luminance coefficients: :func:`ptm_normals` in numpy."""
    a0, a1, a2, a3, a4 = (a[:, k] for k in range(5))
    det = 4 * a0 * a1 - a2 * a2
    safe = np.where(np.abs(det) > 1e-12, det, 1.0)
    lu0 = (a2 * a4 - 2 * a1 * a3) / safe
    lv0 = (a2 * a3 - 2 * a0 * a4) / safe
    interior = (det > 1e-12) & (a0 < 0) & (lu0 * lu0 + lv0 * lv0 < 1)
    out = np.empty((len(a), 3))
    out[:, 0] = np.where(interior, lu0, 0.0)
    out[:, 1] = np.where(interior, lv0, 0.0)
    rim = ~interior
    if np.any(rim):
        r = a[rim]
        theta = _RIM_ANGLES[np.argmax(r[:, :5] @ _RIM_BASIS, axis=1)]
        for _ in range(4):
            c1, s1 = np.cos(theta), np.sin(theta)
            c2, s2 = 2 * c1 * c1 - 1, 2 * s1 * c1
            first = (r[:, 1] - r[:, 0]) * s2 + r[:, 2] * c2 - r[:, 3] * s1 + r[:, 4] * c1
            second = 2 * (r[:, 1] - r[:, 0]) * c2 - 2 * r[:, 2] * s2 - r[:, 3] * c1 - r[:, 4] * s1
            step = np.where(second < -1e-12, first / np.where(second < -1e-12, second, -1.0), 0.0)
            theta = theta - np.clip(step, -0.2, 0.2)
        out[rim, 0], out[rim, 1] = np.cos(theta), np.sin(theta)
    out[:, 2] = np.sqrt(np.clip(1 - out[:, 0] ** 2 - out[:, 1] ** 2, 0, 1))
    return out


@dataclass
class HSHModel:
    """HSH coefficients H×W×C×n, n = (order + 1)²."""

    coefficients: np.ndarray
    order: int = 2
    signal: str = "srgb"
    condition: float = float("nan")

    def relight(self, direction) -> np.ndarray:
        """Values H×W×C at the unit light ``direction`` (lz > 0), clamped to [0, 1]."""
        basis = hsh_basis(_light(direction), self.order).astype(np.float32)
        return np.clip(self.coefficients @ basis, 0, 1)

    def normals(self) -> np.ndarray:
        """Unit normals by the three-light method (SCML-HSH-4): float32 sums in term order, pixel by pixel in a
        compiled loop on large images (see :func:`compiled_normals`), else by numpy in the same order."""
        theta = math.pi / 4
        lights = np.array([[math.sin(theta) * math.cos(p), math.sin(theta) * math.sin(p), math.cos(theta)]
                           for p in (math.pi / 6, 5 * math.pi / 6, 3 * math.pi / 2)])
        basis = hsh_basis(lights, self.order).T.astype(np.float32)
        inverse = np.linalg.inv(lights).T.astype(np.float32)
        height, width = self.coefficients.shape[:2]
        planes = term_major_planes(self.coefficients)
        if compiled_normals(height * width) and planes is not None:
            return _hsh_normals_of_planes(planes.reshape(planes.shape[0], -1), height, width, basis, inverse)
        if compiled_normals(height * width):
            from ._polynomial_normals_kernel import hsh_normals_rows

            def band(rows: np.ndarray) -> np.ndarray:
                out = np.empty((rows.shape[0] * rows.shape[1], 3), np.float32)
                hsh_normals_rows(rows.reshape(-1, rows.shape[2], rows.shape[3]), basis, inverse, out)
                return out
        else:
            def band(rows: np.ndarray) -> np.ndarray:
                return _hsh_normals_chunk(channel_mean(rows).reshape(-1, basis.shape[0]), basis, inverse)
        return map_row_bands(band, self.coefficients, 3)


def term_major_planes(coefficients: np.ndarray) -> np.ndarray | None:
    """n×H×W×3 C-contiguous float32 planes (plane k: term k of R, G and B) when H×W×3×n ``coefficients`` are a
    view of term-major values, as the shared pass leaves them; else None."""
    planes = np.moveaxis(coefficients, -1, 0)
    if planes.ndim != 4 or planes.shape[-1] != 3 or planes.dtype != np.float32 or not planes.flags.c_contiguous:
        return None
    return planes


def _hsh_normals_of_planes(planes: np.ndarray, height: int, width: int, basis: np.ndarray,
                           inverse: np.ndarray) -> np.ndarray:
    """float32 H×W×3 normals of term-major RGB coefficients (n × H·W·3, as the shared pass leaves them), chunks
    of :data:`PIXEL_CHUNK` pixels on every core: the floats of the pixel-major loop."""
    from concurrent.futures import ThreadPoolExecutor
    import os

    from ._polynomial_normals_kernel import hsh_normals_planes
    pixels = height * width
    out = np.empty((pixels, 3), np.float32)

    def chunk(start: int) -> None:
        stop = min(pixels, start + PIXEL_CHUNK)
        hsh_normals_planes(planes, start, stop, basis, inverse, out[start:stop])
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(chunk, range(0, pixels, PIXEL_CHUNK)))
    return out.reshape(height, width, 3)


def _hsh_normals_chunk(luminance: np.ndarray, basis: np.ndarray, inverse: np.ndarray) -> np.ndarray:
    """float32 P × 3 unit normals of float32 P × n luminance coefficients: the sums of
    :func:`~scml._polynomial_normals_kernel.hsh_normals_rows` in numpy, term by term (a matrix product would sum
    them in BLAS's order)."""
    sums = [luminance[:, 0] * basis[0, light] for light in range(3)]
    for term in range(1, luminance.shape[1]):
        for light in range(3):
            sums[light] += luminance[:, term] * basis[term, light]
    x, y, z = (sums[0] * inverse[0, i] + sums[1] * inverse[1, i] + sums[2] * inverse[2, i] for i in range(3))
    length = np.sqrt(x * x + y * y + z * z)
    out = np.zeros((len(luminance), 3), np.float32)
    out[:, 2] = 1.0
    valid = length > np.float32(1e-12)
    for axis, value in enumerate((x, y, z)):
        out[valid, axis] = value[valid] / length[valid]
    return out


@dataclass
class LambertianModel:
    """Photometric-stereo model: unit normals H×W×3 and linear albedo H×W×C."""

    normal: np.ndarray
    albedo: np.ndarray
    signal: str = "linear"
    condition: float = float("nan")

    def relight(self, direction) -> np.ndarray:
        """Linear values albedo · max(0, n·l), H×W×C, clamped to [0, 1]."""
        shading = np.clip(self.normal @ _light(direction).astype(np.float32), 0, None)
        return np.clip(self.albedo * shading[..., None], 0, 1)

    def normals(self) -> np.ndarray:
        return self.normal


def _normalise_field(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    fallback = np.zeros_like(vectors)
    fallback[..., 2] = 1
    return np.where(length > 1e-12, vectors / np.maximum(length, 1e-12), fallback).astype(np.float32)


class _PCAModel(ABC):
    """Shared evaluation of PCA models whose basis is blended by per-light weights over D sample directions.

    Subclasses provide ``weights(direction)`` (D,) and ``sample_directions``
    (the unit directions normals are derived from); the basis layout is the
    spec's: ``rgb`` (k + 1) × D × 3, ``ycc``/``ycocg`` blocks of (k_g + 1) × D.
    """

    @abstractmethod
    def weights(self, direction) -> np.ndarray:
        """Weights (D,) of the basis samples at a unit light ``direction``, summing to 1."""

    @property
    def dimensions(self) -> int:
        return len(self.weights(np.array([0.0, 0.0, 1.0])))

    def blended_basis(self, direction) -> tuple[np.ndarray, np.ndarray]:
        """(mean (3,), components K×3) at ``direction``: the per-frame blend a decoder computes once."""
        weights = self.weights(_light(direction))
        n = len(weights)
        if self.color_model == "rgb":
            rows = self.basis.reshape(self.components[0] + 1, n, 3)
            blended = np.einsum("i,pic->pc", weights, rows)
            return blended[0], blended[1:]
        mean = np.zeros(3)
        parts = []
        offset = 0
        for channel, k in enumerate(self.components):
            rows = self.basis[offset:offset + (k + 1) * n].reshape(k + 1, n)
            offset += (k + 1) * n
            blended = rows @ weights
            mean[channel] = blended[0]
            part = np.zeros((k, 3))
            part[:, channel] = blended[1:]
            parts.append(part)
        return mean, np.concatenate(parts)

    def relight(self, direction) -> np.ndarray:
        """Values H×W×3 at ``direction``: 3k multiply-adds per pixel after the blend, clamped to [0, 1]."""
        from .bases import chroma_to_rgb
        mean, components = self.blended_basis(direction)
        values = self.coefficients @ components.astype(np.float32) + mean.astype(np.float32)
        if self.color_model != "rgb":
            values = chroma_to_rgb(values, self.color_model)
        return np.clip(values, 0, 1)

    def normals(self) -> np.ndarray:
        """Normals by least-squares photometric stereo on the model's own responses at its sample directions.

        The responses are linearised first when the model's signal is sRGB.
        A chunk of pixels is relit at every direction by one matrix product
        (the YCbCr / YCoCg transform folded into it; a row of the chunk's
        pixels per direction and channel), then offset by the
        mean, clamped, linearised, averaged over the channels, projected and
        normalised in one compiled loop (:mod:`scml._normals_kernel`);
        chunks run on every core.
        """
        from concurrent.futures import ThreadPoolExecutor
        import os

        from threadpoolctl import threadpool_limits

        from ._normals_kernel import project_responses
        from .bases import RGB_FROM_YCC, RGB_FROM_YCOCG, srgb_eotf_table
        eotf_table = srgb_eotf_table()
        directions = self.sample_directions
        operator = np.ascontiguousarray(np.linalg.pinv(directions), np.float32)  # 3×N
        h, w, k = self.coefficients.shape
        flat = self.coefficients.reshape(-1, k)
        out = np.empty((len(flat), 3), np.float32)
        responses_basis = [self.blended_basis(light) for light in directions]
        means = np.stack([m for m, _ in responses_basis])  # N×3
        components = np.stack([c for _, c in responses_basis], axis=1)  # K×N×3
        if self.color_model != "rgb":
            transform = RGB_FROM_YCOCG if self.color_model == "ycocg" else RGB_FROM_YCC
            means, components = means @ transform.T, components @ transform.T
        n = len(means)
        weights = np.ascontiguousarray(components.reshape(k, n * 3).T, np.float32)  # (N·3) × K
        means = np.ascontiguousarray(means, np.float32)
        chunk_size = max(1, PIXEL_CHUNK * 4 // max(n, 16))

        def chunk(start: int) -> None:
            responses = weights @ np.asarray(flat[start:start + chunk_size], np.float32).T  # direction by direction
            project_responses(responses, means, self.signal == "srgb", eotf_table, operator,
                              out[start:start + chunk_size])

        with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            list(pool.map(chunk, range(0, len(flat), chunk_size)))
        return out.reshape(h, w, 3)


@dataclass
class RBFModel(_PCAModel):
    """PCA-RBF model: per-pixel coefficients H×W×K, the basis in the spec's layout, kernel centres and σ.

    ``components`` is [k] for ``rgb`` and [kY, kC1, kC2] for ``ycc``/``ycocg``;
    ``basis`` is the flat array of SCML-RBF-3.
    """

    coefficients: np.ndarray
    basis: np.ndarray
    components: list
    centres: np.ndarray
    sigma: float
    cutoff: float = 0.001
    color_model: str = "rgb"
    signal: str = "srgb"
    condition: float = float("nan")
    fit_record: dict = field(default_factory=dict)  # the fit's choices, for its processing step

    def weights(self, direction) -> np.ndarray:
        from .bases import rbf_weights
        return rbf_weights(_light(direction), self.centres, self.sigma, self.cutoff)

    @property
    def sample_directions(self) -> np.ndarray:
        return self.centres


def bilinear_weights(direction: np.ndarray, resolution: int) -> np.ndarray:
    """Weights (resolution²,) of the grid nodes at a unit light (SCML-BLN-1): four non-zero, summing to 1."""
    lx, ly, lz = (float(v) for v in direction)
    s = abs(lx) + abs(ly) + abs(lz)
    x = ((lx + ly) / s + 1) / 2 * (resolution - 1)
    y = ((ly - lx) / s + 1) / 2 * (resolution - 1)
    i = min(resolution - 2, max(0, math.floor(x)))
    j = min(resolution - 2, max(0, math.floor(y)))
    dx, dy = x - i, y - j
    weights = np.zeros(resolution * resolution)
    weights[i + j * resolution] = (1 - dx) * (1 - dy)
    weights[i + 1 + j * resolution] = dx * (1 - dy)
    weights[i + (j + 1) * resolution] = (1 - dx) * dy
    weights[i + 1 + (j + 1) * resolution] = dx * dy
    return weights


# Grid lines per side the normals of a bilinear model are derived at.  On a dense fitted grid (32 × 32) all ~900
# nodes made the normal map of an 8-megapixel encode cost more than twice the whole RBF encode; 11 lines keep 100
# of the 32 × 32 grid's directions, a dome's lights or two.  Mean normal error of a 27-component bilinear fit under
# the SynthRTI dome (scml.scenes, 64 px): sphere 4.1° (all nodes 5.5°, the RBF 5.0°), relief 2.2° (all nodes 1.0°,
# the RBF 1.4°).
NORMAL_GRID_LINES = 11


def bilinear_node_directions(resolution: int, lines: int | None = None) -> np.ndarray:
    """Unit directions of the grid nodes that lie on the upper hemisphere (lz > 0.05), inverting the octahedral map.

    ``lines``: keep only the nodes on about that many evenly spread rows and columns, symmetric about the
    grid's centre (one more when ``resolution`` is even; all when None or ≥ ``resolution``).
    """
    kept = range(resolution)
    if lines is not None and lines < resolution:
        # The lower half's lines and their mirror images, so the subset is as symmetric as the grid.
        half = {math.floor(t) for t in np.linspace(0, (resolution - 1) / 2, (lines + 1) // 2)}
        kept = sorted(half | {resolution - 1 - h for h in half})
    nodes = []
    for j in kept:
        for i in kept:
            u = i / (resolution - 1) * 2 - 1
            v = j / (resolution - 1) * 2 - 1
            lx, ly = (u - v) / 2, (u + v) / 2
            lz = 1 - abs(lx) - abs(ly)
            if lz > 0.05:
                nodes.append(np.array([lx, ly, lz]) / math.sqrt(lx * lx + ly * ly + lz * lz))
    return np.array(nodes)


@dataclass
class BilinearModel(_PCAModel):
    """Bilinear PCA model (Relight's ``bilinear``): coefficients H×W×K and a basis sampled on a resolution² grid."""

    coefficients: np.ndarray
    basis: np.ndarray
    components: list
    resolution: int
    color_model: str = "rgb"
    signal: str = "srgb"
    condition: float = float("nan")
    fit_record: dict = field(default_factory=dict)  # the fit's choices, for its processing step

    def weights(self, direction) -> np.ndarray:
        return bilinear_weights(_light(direction), self.resolution)

    @property
    def sample_directions(self) -> np.ndarray:
        return bilinear_node_directions(self.resolution, NORMAL_GRID_LINES)
