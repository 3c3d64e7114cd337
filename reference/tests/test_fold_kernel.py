"""The compiled least-squares fold of the shared pass (scml.fit._fold_kernel) against the same sums in float64."""
from __future__ import annotations

import numpy as np
import pytest

from scml.acquisition import linear_lookup_table
from scml.fit._fold_kernel import TILE_VALUES, fold_arrays


def expected_sums(images, table, channel_scale, weights, starts):
    """float64 Σ_j weights[t, j] · x_j for every term t, split into the folds' term-major M × P results."""
    values = np.stack([table[image] if len(table) else image.astype(np.float64) for image in images])
    channels = channel_scale.shape[1]
    values = values.reshape(len(images), -1, channels) * channel_scale[:, None, :]
    sums = weights.astype(np.float64) @ values.reshape(len(images), -1)
    return [sums[first:last] for first, last in zip(starts[:-1], starts[1:])]


# Term counts with their own unrolled loop (1, 3, 4, 6) and without (2, 5, 9, 16); photo counts below, at
# and above the four-photo sweep; value counts that end in a part tile.
@pytest.mark.parametrize("photos, terms, channels, dtype, looked_up, scaled", [
    (10, (6, 1), 3, np.uint8, False, False),
    (7, (9, 1), 3, np.uint8, False, True),
    (3, (16, 3), 3, np.uint16, False, False),
    (5, (4, 2, 5), 1, np.uint8, True, True),
    (1, (3,), 3, np.uint16, True, False),
])
def test_fold_adds_every_folds_weighted_sum_of_the_photos(photos, terms, channels, dtype, looked_up, scaled):
    rng = np.random.default_rng(photos)
    values = 2 * TILE_VALUES * channels + 7 * channels  # two whole tiles and a part one
    top = np.iinfo(dtype).max
    images = [rng.integers(0, top + 1, values, dtype=dtype) for _ in range(photos)]
    table = linear_lookup_table(np.dtype(dtype)) if looked_up else np.empty(0, np.float32)
    scale = (rng.uniform(0.5, 2.0, (photos, channels)) if scaled else np.ones((photos, channels))).astype(np.float32)
    weights = rng.standard_normal((sum(terms), photos)).astype(np.float32) / (top if not looked_up else 1)
    starts = np.cumsum((0,) + terms)
    earlier = [rng.standard_normal((m, values)).astype(np.float32) for m in terms]
    results = [r.copy() for r in earlier]
    fold_arrays(images, table, scale, weights, results)
    for result, before, added in zip(results, earlier, expected_sums(images, table.astype(np.float64), scale, weights, starts)):
        np.testing.assert_allclose(result, before + added, rtol=2e-6, atol=2e-5)


def test_a_run_of_tiles_adds_to_its_values_only():
    rng = np.random.default_rng(11)
    values = 5 * TILE_VALUES + 9
    images = [rng.integers(0, 256, values, dtype=np.uint8) for _ in range(6)]
    scale = np.ones((6, 3), np.float32)
    weights = rng.standard_normal((10, 6)).astype(np.float32) / 255
    earlier = [rng.standard_normal((m, values)).astype(np.float32) for m in (9, 1)]
    results = [r.copy() for r in earlier]
    start, stop = 2 * TILE_VALUES, 4 * TILE_VALUES + 5
    fold_arrays(images, np.empty(0, np.float32), scale, weights, results, start, stop)
    for result, before, added in zip(results, earlier, expected_sums(images, np.empty(0), scale, weights, (0, 9, 10))):
        np.testing.assert_array_equal(result[:, :start], before[:, :start])
        np.testing.assert_array_equal(result[:, stop:], before[:, stop:])
        np.testing.assert_allclose(result[:, start:stop], before[:, start:stop] + added[:, start:stop],
                                   rtol=2e-6, atol=2e-5)


def test_results_that_are_not_term_major_are_refused():
    images = [np.zeros(2 * TILE_VALUES, np.uint8)]
    with pytest.raises(ValueError, match="term-major"):
        fold_arrays(images, np.empty(0, np.float32), np.ones((1, 3), np.float32), np.ones((2, 1), np.float32),
                    [np.zeros((2 * TILE_VALUES, 2), np.float32)])
    with pytest.raises(ValueError, match="whole tiles"):
        fold_arrays(images, np.empty(0, np.float32), np.ones((1, 3), np.float32), np.ones((1, 1), np.float32),
                    [np.zeros((1, 2 * TILE_VALUES), np.float32)], 1, 2)
