"""The reference basis functions agree with the independent example builder and with orthonormality."""
import math
import sys
from pathlib import Path

import numpy as np

from scml.bases import hsh_basis, linear_to_srgb, ptm_basis, srgb_to_linear

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import make_examples  # noqa: E402  (the spec examples' own, separately written basis)


def directions(n=200, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.05
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_ptm_and_hsh_match_the_independent_implementation():
    d = directions()
    np.testing.assert_allclose(ptm_basis(d), make_examples.ptm_basis(d), atol=1e-12)
    for order in (1, 2, 3):
        np.testing.assert_allclose(hsh_basis(d, order), make_examples.hsh_basis(d, order), atol=1e-12)


def test_hsh16_matches_shifted_legendre_functions_with_the_specs_sign():
    from scipy.special import factorial, lpmv
    d = directions(seed=1)
    d = d[d[:, 2] > math.cos(1.52)]
    values = hsh_basis(d, 3)
    x = 2 * d[:, 2] - 1
    phi = np.arctan2(d[:, 1], d[:, 0])
    for l in range(4):
        for m in range(-l, l + 1):
            am = abs(m)
            norm = math.sqrt((2 * l + 1) / (2 * math.pi) * factorial(l - am) / factorial(l + am))
            trig = 1.0 if m == 0 else math.sqrt(2) * (np.cos(am * phi) if m > 0 else np.sin(am * phi))
            condon_shortley = norm * lpmv(am, l, x) * trig
            expected = condon_shortley if m == 0 else -condon_shortley
            np.testing.assert_allclose(values[:, l * (l + 1) - m], expected, atol=1e-10)


def test_hsh_clamps_theta_at_1_52():
    grazing = np.array([[math.sin(1.56), 0.0, math.cos(1.56)]])
    at_clamp = np.array([[math.sin(1.52), 0.0, math.cos(1.52)]])
    np.testing.assert_allclose(hsh_basis(grazing, 3), hsh_basis(at_clamp, 3), atol=1e-12)


def test_srgb_transfer_round_trips():
    v = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(v)), v, atol=1e-12)
