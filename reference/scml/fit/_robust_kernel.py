"""The per-pixel robust photometric-stereo estimator, compiled (numba) and run over all pixels of a band.

Why compiled: the estimator iterates per pixel (an L1 reweighting, then
consistent-sample refinements), and vectorised over all pixels with numpy
each iteration is some 15 passes over the lights × pixels samples.  On the
8-megapixel × 60-light benchmark that was over 50 times the time to merely
decode the images.  Here each pixel's samples stay in cache for all its
iterations, a pixel stops as soon as it has converged (its refinement weights
repeat, or its L1 estimate moves by less than :data:`L1_TOLERANCE`), and the
pixels of a band are shared between the cores.

Why float32 and a light table: every step is one sweep over a pixel's
samples that sums nine weighted products of the light components.  With the
six products of each light's components precomputed (:func:`light_table`)
and the samples in float32, a sweep is a few fused multiply-adds per sample
that the compiler spreads over eight SIMD lanes; the 3×3 solve that follows
is done in float64.  On the benchmark stack this, with the pixel-major
gather of a chunk's samples, made the kernel 4-5 times faster than the
float64 version that recomputed the products in every sweep.
"""
from __future__ import annotations

import threading

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

SATURATED = 0.98
DARK = 1e-4
TERMINATOR = 0.2
L1_ITERATIONS = 20
# The L1 estimate only starts the refinement: stopping at 3 % rather than 1 % of |g| saved about a fifth of the
# kernel's time, and changed the SynthRTI errors by 0.002-0.003° on three scenes and 6.115° -> 5.998° on Multi/Object1.
L1_TOLERANCE = 3e-2
REFINE_ITERATIONS = 5
CONSISTENT_WINDOWS = np.array([[0.8, 1.2], [0.9, 1.05]], np.float32)
MIN_SAMPLES = 4
CHUNK_PIXELS = 256

# What a sweep weights (see _sweep).
L1_REWEIGHT, CONSISTENT = 1, 2

FAST = dict(cache=True, nogil=True, fastmath=True, error_model="numpy")
# fastmath lets the sums over lights vectorise; the numpy error model drops the zero-divisor check before every
# division, which kept the L1 weights' loop scalar (3 times slower).


def light_table(directions: np.ndarray) -> np.ndarray:
    """9×N float32: the unit light components x, y, z and their products xx, yy, zz, xy, xz, yz."""
    d = np.asarray(directions, np.float64)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.ascontiguousarray(np.stack([x, y, z, x * x, y * y, z * z, x * y, x * z, y * z]), np.float32)


@njit(**FAST)
def _solve_sums(a, b, c, d, e, f, x, y, z, out):
    """Solve [[a d e] [d b f] [e f c]] g = (x, y, z) (float64) into ``out``; a singular system gives g = 0."""
    cofactor_xx = b * c - f * f
    cofactor_xy = e * f - d * c
    cofactor_xz = d * f - b * e
    determinant = a * cofactor_xx + d * cofactor_xy + e * cofactor_xz
    if abs(determinant) < 1e-12:
        out[0] = out[1] = out[2] = 0.0
        return
    inverse = 1.0 / determinant
    cofactor_yy = a * c - e * e
    cofactor_yz = d * e - a * f
    cofactor_zz = a * b - d * d
    out[0] = (cofactor_xx * x + cofactor_xy * y + cofactor_xz * z) * inverse
    out[1] = (cofactor_xy * x + cofactor_yy * y + cofactor_yz * z) * inverse
    out[2] = (cofactor_xz * x + cofactor_yz * y + cofactor_zz * z) * inverse


@njit(**FAST)
def _solve(lights, samples, weights, out):
    """Weighted least squares for the scaled normal: Σ w l lᵀ g = Σ w s l, summed in float32, solved into ``out``."""
    a = b = c = d = e = f = x = y = z = np.float32(0.0)
    for k in range(samples.shape[0]):
        w = weights[k]
        a += w * lights[3, k]
        b += w * lights[4, k]
        c += w * lights[5, k]
        d += w * lights[6, k]
        e += w * lights[7, k]
        f += w * lights[8, k]
        weighted = w * samples[k]
        x += weighted * lights[0, k]
        y += weighted * lights[1, k]
        z += weighted * lights[2, k]
    _solve_sums(np.float64(a), np.float64(b), np.float64(c), np.float64(d), np.float64(e), np.float64(f),
                np.float64(x), np.float64(y), np.float64(z), out)


# Inlined where it is called, so that ``rule`` is a constant there and each call keeps only its own loop.
@njit(inline="always", **FAST)
def _weigh(rule, lights, samples, usable, g, low, high, weights):
    """Sample weights by ``rule`` at the estimate ``g`` into ``weights``; returns (how many changed, how many are
    positive).

    ``rule``: :data:`L1_REWEIGHT` (1 / |residual| for usable samples with unit(g)·l >
    0.2: the L1 loss by reweighting) or :data:`CONSISTENT` (1 for usable
    samples with n·l > 0.2 whose observed / predicted ratio is in (low,
    high)).  ``usable`` is 1.0 or 0.0 per sample.  Each rule's loop is
    branch-free, so that the compiler vectorises it.
    """
    gx, gy, gz = np.float32(g[0]), np.float32(g[1]), np.float32(g[2])
    length = np.float32(np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]))
    lit_above = np.float32(TERMINATOR) * length
    floor = np.float32(1e-3) * max(length, np.float32(1e-3))
    zero, one = np.float32(0.0), np.float32(1.0)
    changed = count = zero
    n = samples.shape[0]
    if rule == L1_REWEIGHT:
        for k in range(n):
            predicted = gx * lights[0, k] + gy * lights[1, k] + gz * lights[2, k]
            lit = usable[k] if predicted > lit_above else zero
            weights[k] = lit / max(abs(samples[k] - predicted), floor)
            count += lit
    else:
        for k in range(n):
            predicted = gx * lights[0, k] + gy * lights[1, k] + gz * lights[2, k]
            inside = (predicted > lit_above) & (low * predicted < samples[k]) & (samples[k] < high * predicted)
            w = usable[k] if inside else zero
            changed += one if w != weights[k] else zero
            count += w
            weights[k] = w
    return int(changed), int(count)


@njit(**FAST)
def _pixel(lights, samples, usable, weights, g, candidate):
    """Robust scaled normal ``g`` of one pixel's linear ``samples``; ``weights`` ends as the final sample weights.

    1. least squares on the usable samples (the L1 steps that follow reject the shadows and highlights);
    2. L1 by reweighting, until g moves by less than 3 % (:data:`L1_TOLERANCE`) of its length (at most 20 steps);
    3. least squares on the samples consistent with the Lambertian prediction, observed / predicted in
       (0.8, 1.2), then in (0.9, 1.05), each until the samples repeat (at most 5 steps).
    A step that leaves fewer than 4 samples keeps the previous estimate and ends its stage.  Every step is
    :func:`_weigh` then :func:`_solve`; a step whose weights repeat, or are too few, skips the solve.
    """
    _solve(lights, samples, usable, g)  # the usable flags (1.0 or 0.0) are the first step's weights
    l1_steps = 0
    window_steps = 0  # the two windows' solves, as 100 × first + second
    for _ in range(L1_ITERATIONS):
        if _weigh(L1_REWEIGHT, lights, samples, usable, g, 0.0, 0.0, weights)[1] < MIN_SAMPLES:
            break
        _solve(lights, samples, weights, candidate)
        l1_steps += 1
        length = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        change = np.sqrt((candidate[0] - g[0]) ** 2 + (candidate[1] - g[1]) ** 2 + (candidate[2] - g[2]) ** 2)
        g[:] = candidate
        if change <= L1_TOLERANCE * max(length, 1e-6):
            break
    settled = False  # the weights are those of the final g, in the last window
    for window in range(CONSISTENT_WINDOWS.shape[0]):
        low, high = CONSISTENT_WINDOWS[window, 0], CONSISTENT_WINDOWS[window, 1]
        weights[:] = -1.0
        settled = False
        for _ in range(REFINE_ITERATIONS):
            changed, count = _weigh(CONSISTENT, lights, samples, usable, g, low, high, weights)
            settled = True
            if changed == 0 or count < MIN_SAMPLES:
                break  # the same samples as last time (a fixed point), or too few
            _solve(lights, samples, weights, g)
            window_steps += 100 if window == 0 else 1
            settled = False
    if settled:
        count = 0
        for k in range(weights.shape[0]):
            count += weights[k] > 0
    else:
        count = _weigh(CONSISTENT, lights, samples, usable, g, CONSISTENT_WINDOWS[-1, 0], CONSISTENT_WINDOWS[-1, 1],
                       weights)[1]
    if count < 3:
        weights[:] = usable
    return l1_steps, window_steps // 100, window_steps % 100, count


def robust_band(texels, table, light_scale, row_gain, column_gain, lights, normals, albedo):
    """Robust normals and per-channel albedo of a band of P = R×W pixels from their integer texels.

    ``texels``: N×P×C uint8 or uint16 texels (any strides, rows of W
    pixels); ``table``: float32 texel value -> linear value in [0, 1];
    ``light_scale``: N×C float32 factors (1 / intensity); ``row_gain`` R×N
    and ``column_gain`` W×N: float32 factors whose product multiplies light
    k's values at row y, column x (the falloff correction, see
    :mod:`scml.fit.ps_falloff`), or both None without one; ``lights``: the 9×N
    :func:`light_table` of the unit light directions; ``normals`` P×3 and
    ``albedo`` P×C (float32) are written.  The luminance (channel mean)
    gives the normal (see :func:`_pixel`); saturated (≥ 0.98) and dark
    (≤ 1e-4) luminance samples never count; the albedo is each channel's
    least squares on n·l over the final samples.
    """
    row_gain, column_gain = _gains(row_gain, column_gain, len(texels))
    _band_from_texels(texels, table, light_scale, row_gain, column_gain, lights, normals, albedo, _NO_STATS)


def _gains(row_gain, column_gain, lights: int) -> tuple:
    """The gains as the compiled kernels take them: 0×N arrays stand for none (their gather skips the products)."""
    if row_gain is None or column_gain is None:
        if row_gain is not None or column_gain is not None:
            raise ValueError("give both row and column gains, or neither")
        return _no_gain(lights), _no_gain(lights)
    return row_gain, column_gain


def _no_gain(lights: int) -> np.ndarray:
    return np.zeros((0, lights), np.float32)


def robust_band_stats(texels, table, light_scale, row_gain, column_gain, lights, normals, albedo, stats):
    """:func:`robust_band`, also writing each pixel's L1 steps, solves in each consistency window and final sample
    count into the P×4 int32 ``stats`` (for profiling)."""
    row_gain, column_gain = _gains(row_gain, column_gain, len(texels))
    _band_from_texels(texels, table, light_scale, row_gain, column_gain, lights, normals, albedo, stats)


def robust_band_values(linear, light_scale, row_gain, column_gain, lights, normals, albedo):
    """:func:`robust_band` for N×P×C float linear values in [0, 1] instead of texels and a table."""
    row_gain, column_gain = _gains(row_gain, column_gain, len(linear))
    _band_from_values(linear, light_scale, row_gain, column_gain, lights, normals, albedo, _NO_STATS)


_NO_STATS = np.zeros((0, 4), np.int32)


@njit(cache=True, parallel=True, error_model="numpy")
def _band_from_texels(texels, table, light_scale, row_gain, column_gain, lights, normals, albedo, stats):
    n, pixels, channels = texels.shape
    for chunk in prange((pixels + CHUNK_PIXELS - 1) // CHUNK_PIXELS):
        first = chunk * CHUNK_PIXELS
        size = min(pixels, first + CHUNK_PIXELS) - first
        # Work arrays once per chunk of pixels: allocating them per pixel cost more than the estimator.
        values, samples, usable, weights, g, candidate = _work_arrays(size, n, channels)
        _gather(texels, table, light_scale, row_gain, column_gain, first, size, values, samples)
        _fit_chunk(lights, values, samples, usable, weights, g, candidate, normals, albedo, first, stats)


@njit(cache=True, parallel=True, error_model="numpy")
def _band_from_values(linear, light_scale, row_gain, column_gain, lights, normals, albedo, stats):
    n, pixels, channels = linear.shape
    for chunk in prange((pixels + CHUNK_PIXELS - 1) // CHUNK_PIXELS):
        first = chunk * CHUNK_PIXELS
        size = min(pixels, first + CHUNK_PIXELS) - first
        values, samples, usable, weights, g, candidate = _work_arrays(size, n, channels)
        _gather(linear, light_scale, light_scale, row_gain, column_gain, first, size, values, samples)
        _fit_chunk(lights, values, samples, usable, weights, g, candidate, normals, albedo, first, stats)


def _value(source, table, k, pixel, c):
    """Linear value of sample (light k, pixel, channel c): ``table[texel]`` for integer texels, the value itself
    for float ones (compiled code only; see the overload below)."""
    raise TypeError("_value is only called from compiled code")


@overload(_value, jit_options=FAST)
def _value_for(source, table, k, pixel, c):
    # Chosen by the texels' type when the caller is compiled, so the read costs nothing at run time.
    if isinstance(source.dtype, types.Integer):
        return lambda source, table, k, pixel, c: table[source[k, pixel, c]]
    return lambda source, table, k, pixel, c: source[k, pixel, c]


@njit(**FAST)
def _gather(source, table, light_scale, row_gain, column_gain, first, size, values, samples):
    """A chunk's C×N values (light scale and gains applied) and N luminance samples per pixel, pixels
    [first, first + size) of an N×P×C ``source`` (integer texels read through ``table``, or linear floats)."""
    n, _, channels = source.shape
    third = np.float32(1.0 / channels)
    # Gathered pixel by pixel (the lights' texels are read as 3N streams, each line used by a few pixels), so
    # that the writes are contiguous and each pixel's luminance is summed while its values are at hand:
    # 13 % less time than gathering light by light and summing the luminance in a second pass.
    if row_gain.shape[0] == 0:
        # No falloff: without the gains' two look-ups and product per sample the gather took 40 % less time.
        for q in range(size):
            for k in range(n):
                total = np.float32(0.0)
                for c in range(channels):
                    value = _value(source, table, k, first + q, c) * light_scale[k, c]
                    values[q, c, k] = value
                    total += value
                samples[q, k] = total * third
    else:
        row, column = _coordinates(first, size, column_gain.shape[0])
        for q in range(size):
            for k in range(n):
                gain = row_gain[row[q], k] * column_gain[column[q], k]
                total = np.float32(0.0)
                for c in range(channels):
                    value = _value(source, table, k, first + q, c) * (light_scale[k, c] * gain)
                    values[q, c, k] = value
                    total += value
                samples[q, k] = total * third


@njit(**FAST)
def _coordinates(first, size, width):
    """Row and column of the pixels [first, first + size) of a band W pixels wide (once per chunk: an integer
    division per sample cost as much as the gather itself)."""
    row, column = np.empty(size, np.int64), np.empty(size, np.int64)
    for q in range(size):
        row[q], column[q] = (first + q) // width, (first + q) % width
    return row, column


@njit(**FAST)
def _fit_chunk(lights, values, samples, usable, weights, g, candidate, normals, albedo, first, stats):
    """Fit the chunk's pixels from their C×N values and size×N luminance ``samples``; with a P×4 ``stats``
    (rather than 0×4), record what :func:`_pixel` returns for each pixel (for profiling)."""
    for q in range(values.shape[0]):
        _usable(samples[q], usable)
        l1_steps, first_window, second_window, count = _pixel(lights, samples[q], usable, weights, g, candidate)
        _store(lights, values[q], weights, g, normals, albedo, first + q)
        if stats.shape[0] > 0:
            stats[first + q, 0], stats[first + q, 1] = l1_steps, first_window
            stats[first + q, 2], stats[first + q, 3] = second_window, count


@njit(**FAST)
def _work_arrays(size, n, channels):
    """values size×C×N, luminance samples size×N, then usable, weights (N) and g, candidate (3)."""
    return (np.empty((size, channels, n), np.float32), np.empty((size, n), np.float32), np.empty(n, np.float32),
            np.empty(n, np.float32), np.zeros(3), np.zeros(3))


@njit(**FAST)
def _usable(samples, usable):
    """1.0 for the luminance samples strictly inside (1e-4, 0.98), else 0.0."""
    for k in range(samples.shape[0]):
        usable[k] = 1.0 if (samples[k] > DARK) & (samples[k] < SATURATED) else 0.0


@njit(**FAST)
def _store(lights, values, weights, g, normals, albedo, p):
    """Unit normal (+Z for a zero g) and per-channel albedo Σ w s n·l / Σ w (n·l)² over lit samples."""
    length = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    if length > 1e-12:
        nx, ny, nz = g[0] / length, g[1] / length, g[2] / length
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    normals[p, 0], normals[p, 1], normals[p, 2] = nx, ny, nz
    fx, fy, fz = np.float32(nx), np.float32(ny), np.float32(nz)
    # one pass for 1 or 3 channels (the stacks read_pixels gives)
    channels = values.shape[0]
    last = channels - 1
    red = green = blue = denominator = np.float32(0.0)
    for k in range(weights.shape[0]):
        shading = max(fx * lights[0, k] + fy * lights[1, k] + fz * lights[2, k], np.float32(0.0))
        weighted = weights[k] * shading
        denominator += weighted * shading
        red += weighted * values[0, k]
        green += weighted * values[min(1, last), k]
        blue += weighted * values[last, k]
    inverse = 1.0 / denominator if denominator > 1e-9 else 0.0
    albedo[p, 0] = red * inverse
    if channels == 3:
        albedo[p, 1] = green * inverse
        albedo[p, 2] = blue * inverse


def load_in_background() -> threading.Thread:
    """A started thread that runs :func:`robust_band` once on one pixel of 8-bit texels, so that its compiled code
    is loaded from numba's cache and numba's worker threads are up by the time the photos are decoded.

    Loading costs 0.4-1.5 s per process, and the fit cannot begin before the
    last photo is decoded: callers start this, decode, then ``join()`` it.
    A failure here is left for the fit itself to report.
    """
    def load() -> None:
        try:
            lights = 4
            directions = np.array([[0.3, 0.1, 0.95], [-0.3, 0.1, 0.95], [0.1, 0.3, 0.95], [0.1, -0.3, 0.95]])
            robust_band(np.full((lights, 1, 3), 100, np.uint8), np.linspace(0, 1, 256, dtype=np.float32),
                        np.ones((lights, 3), np.float32), None, None, light_table(directions),
                        np.zeros((1, 3), np.float32),
                        np.zeros((1, 3), np.float32))
        except Exception:  # noqa: BLE001 - only a head start: the fit calls the kernel again and reports any error
            pass
    thread = threading.Thread(target=load, name="scml-load-robust-ps", daemon=True)
    thread.start()
    return thread
