"""The compiled robust photometric-stereo kernel on hand-made pixels: what each stage keeps, and that its texel
and float entry points, grey and colour, and its per-light gains agree."""
import numpy as np
import pytest

pytest.importorskip("numba")
from scml.fit._robust_kernel import light_table, robust_band, robust_band_stats, robust_band_values  # noqa: E402


def dome(count=40, seed=3):
    """Unit light directions over the upper hemisphere, elevations 10-80°."""
    rng = np.random.default_rng(seed)
    azimuth = rng.uniform(0, 2 * np.pi, count)
    elevation = np.radians(rng.uniform(10, 80, count))
    return np.stack([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     np.sin(elevation)], axis=1)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def degrees_between(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(unit(a) * unit(b), axis=-1), -1, 1)))


def run_values(linear, directions):
    """robust_band_values on N×P×C linear values; returns normals, albedo, stats-free."""
    n, pixels, channels = linear.shape
    normals, albedo = np.zeros((pixels, 3), np.float32), np.zeros((pixels, channels), np.float32)
    robust_band_values(linear.astype(np.float32), np.ones((n, channels), np.float32), np.ones((1, n), np.float32),
                       np.ones((pixels, n), np.float32), light_table(directions), normals, albedo)
    return normals, albedo


def test_a_highlight_and_the_shadowed_lights_are_left_out_and_the_rest_kept():
    directions = dome()
    normal = unit([0.3, -0.2, 0.93])
    shading = directions @ normal
    albedo = np.array([0.5, 0.3, 0.2])
    linear = np.clip(shading, 0, None)[:, None] * albedo[None, :]
    brightest = int(np.argmax(shading))
    linear[brightest] = np.minimum(linear[brightest] * 1.8, 0.97)  # a highlight, below saturation
    n = len(directions)
    texels = None
    stats = np.zeros((1, 4), np.int32)
    normals, albedos = np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)
    table = np.linspace(0, 1, 65536, dtype=np.float32)  # 16-bit linear texels: quantisation far below the test
    texels = np.round(linear * 65535).astype(np.uint16).reshape(n, 1, 3)
    robust_band_stats(texels, table, np.ones((n, 3), np.float32), np.ones((1, n), np.float32),
                      np.ones((1, n), np.float32), light_table(directions), normals, albedos, stats)
    assert degrees_between(normals[0], normal) < 0.05
    np.testing.assert_allclose(albedos[0], albedo, rtol=2e-3)
    lit_well = int(np.sum(shading > 0.2 * 1.0))  # n·l above the terminator, the highlight among them
    assert stats[0, 3] == lit_well - 1, stats  # every well-lit sample but the highlight
    assert stats[0, 0] >= 1  # the L1 stage ran and stopped before its cap
    assert stats[0, 0] < 20


def test_texels_through_the_table_give_what_their_linear_values_give_grey_and_colour():
    rng = np.random.default_rng(5)
    directions = dome(24, seed=9)
    normals_true = unit(np.column_stack([rng.normal(0, 0.4, (700, 2)), np.ones(700)]))
    albedo = rng.uniform(0.2, 0.9, (700, 3))
    linear = np.clip(directions @ normals_true.T, 0, None)[:, :, None] * albedo[None]
    texels = np.round(np.clip(linear, 0, 1) * 255).astype(np.uint8)  # 700 pixels: three chunks, the last short
    table = (np.arange(256) / 255).astype(np.float32)
    n = len(directions)
    for channels in (3, 1):
        chosen = texels[..., :channels]
        normals, albedos = np.zeros((700, 3), np.float32), np.zeros((700, channels), np.float32)
        robust_band(np.ascontiguousarray(chosen), table, np.ones((n, channels), np.float32),
                    np.ones((1, n), np.float32), np.ones((700, n), np.float32), light_table(directions), normals,
                    albedos)
        from_values, albedo_values = run_values(table[chosen], directions)
        np.testing.assert_allclose(normals, from_values, atol=1e-6)
        np.testing.assert_allclose(albedos, albedo_values, atol=1e-6)
        assert np.median(degrees_between(normals, normals_true)) < 1.0  # 8-bit quantisation only


def test_per_light_gains_undo_a_per_light_brightness_error():
    rng = np.random.default_rng(11)
    directions = dome(30, seed=4)
    normals_true = unit(np.column_stack([rng.normal(0, 0.3, (300, 2)), np.ones(300)]))
    linear = 0.6 * np.clip(directions @ normals_true.T, 0, None)[:, :, None].repeat(3, axis=2)
    brightness = rng.uniform(0.5, 1.5, len(directions))
    n = len(directions)
    width = 100  # three rows of 100 pixels; the error split between the row and column factors
    row_gain = np.tile(np.sqrt(1 / brightness), (3, 1)).astype(np.float32)
    column_gain = np.tile(np.sqrt(1 / brightness), (width, 1)).astype(np.float32)
    normals, albedos = np.zeros((300, 3), np.float32), np.zeros((300, 3), np.float32)
    robust_band_values((linear * brightness[:, None, None]).astype(np.float32), np.ones((n, 3), np.float32),
                       row_gain, column_gain, light_table(directions), normals, albedos)
    clean, clean_albedo = run_values(linear, directions)
    assert np.max(degrees_between(normals, clean)) < 0.01
    np.testing.assert_allclose(albedos, clean_albedo, rtol=1e-4)
    uncorrected, _ = run_values(linear * brightness[:, None, None], directions)
    assert np.mean(degrees_between(uncorrected, normals_true)) > 1.0  # the error the gains remove is real
