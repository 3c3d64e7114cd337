"""Random light sets (degenerate ones included) and random images never give non-finite output."""
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from scml.acquisition import ArrayAcquisition
from scml.errors import FitError, ScmlWarning
from scml.fit import fit_hsh, fit_lambertian, fit_ptm

finite = st.floats(-1, 1, allow_nan=False, width=32)


@st.composite
def acquisitions(draw):
    n = draw(st.integers(1, 20))
    directions = draw(arrays(np.float64, (n, 3), elements=finite))
    directions[:, 2] = np.abs(directions[:, 2]) + draw(st.floats(1e-3, 1.0))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    images = draw(arrays(np.float32, (n, 3, 4, 3), elements=st.floats(0, 1, width=32)))
    return ArrayAcquisition(directions, images, signal=draw(st.sampled_from(["srgb", "linear"])))


FITTERS = [lambda a: fit_ptm(a, "rgb"), lambda a: fit_ptm(a, "lrgb"), lambda a: fit_hsh(a, 1),
           lambda a: fit_hsh(a, 2), lambda a: fit_hsh(a, 3), lambda a: fit_lambertian(a, "ls"),
           lambda a: fit_lambertian(a, "robust")]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(acquisitions(), st.sampled_from(range(len(FITTERS))))
def test_fitting_random_acquisitions_is_finite_or_refused(acquisition, fitter):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScmlWarning)
        try:
            model = FITTERS[fitter](acquisition)
        except FitError:
            return
    relit = model.relight([0.2, 0.1, 0.97])
    assert np.all(np.isfinite(relit)) and relit.min() >= 0 and relit.max() <= 1
    assert np.all(np.isfinite(model.normals()))
