"""An encode decodes each photo once, and its one shared pass gives the same models, maps and fit PSNR."""
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import scml.acquisition
from scml.acquisition import ArrayAcquisition, open_lp
from scml.bases import linear_to_srgb
from scml.fit import fit_hsh, fit_lambertian, fit_ptm, fit_rbf
from scml.fit._streaming import ImageSpool, LinearFold, run_pass
from scml.fit_quality import fit_psnrs, psnr_lights
from scml.gltf import read_file
from scml.maps import ambient_map
from scml.metrics import psnr
from scml.pipeline import encode_acquisition, fit_psnr
from scml.scenes import sphere, synthrti_dome, write_acquisition


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    write_acquisition(sphere(size=40, seed=3, specular=0.3), synthrti_dome(), folder, fmt="jpg")
    return folder / "dirs.lp"


@pytest.fixture
def decodes(monkeypatch):
    """Counts full-size decodes per photo (the thread decoder of small stacks calls read_pixels here)."""
    counts = Counter()
    original = scml.acquisition.read_pixels

    def counting(path, reduce=1, **options):
        if reduce == 1:
            counts[Path(path).name] += 1
        return original(path, reduce, **options)
    monkeypatch.setattr(scml.acquisition, "read_pixels", counting)
    monkeypatch.setattr(scml.acquisition, "PROCESS_DECODE_BYTES", 1 << 62)
    return counts


def test_an_encode_of_every_model_and_map_decodes_each_photo_once(photos, tmp_path, decodes):
    acquisition = open_lp(photos)
    encode_acquisition(acquisition, tmp_path / "all.glb", ["ptm", "ptm-lrgb", "hsh2", "rbf", "ps", "ps-ls"],
                       maps=("normal", "albedo", "ambient", "depth"))
    assert set(decodes) == {p.name for p in acquisition.images}
    assert set(decodes.values()) == {1}, decodes


def test_the_counter_sees_a_second_decode(photos, decodes):
    """The counting itself can fail: a fit followed by the stand-alone fit PSNR (its own pass) reads every photo twice."""
    acquisition = open_lp(photos)
    model = fit_ptm(acquisition)
    fit_psnr(model, acquisition)
    assert set(decodes.values()) == {2} and len(decodes) == len(acquisition)


def reference_psnr(model, acquisition, lights, row_step: int = 1) -> float:
    """The fit PSNR as defined, written out directly: relight, encode to sRGB when linear, PSNR over rows
    0, row_step, 2 row_step, ..., mean over the lights."""
    scores = []
    for index, image in enumerate(acquisition.iter_images()):
        if index in lights:
            relit = model.relight(acquisition.directions[index])
            if model.signal == "linear" and acquisition.signal == "srgb":
                relit = linear_to_srgb(relit)
            scores.append(psnr(relit[::row_step], image[::row_step]))
    return float(np.mean(scores))


def test_fit_psnr_from_the_spool_equals_the_direct_definition(photos):
    acquisition = open_lp(photos)
    models = [fit_ptm(acquisition), fit_ptm(acquisition, "lrgb"), fit_hsh(acquisition, 3),
              fit_rbf(acquisition, 8, linear=True), fit_rbf(acquisition, 6, color_model="ycc"),
              fit_lambertian(acquisition, "ls"), fit_lambertian(acquisition, "robust")]
    lights = psnr_lights(len(acquisition))
    spool = ImageSpool(lights)
    run_pass(acquisition, spool=spool)
    try:
        scores = fit_psnrs(models, acquisition, spool)
    finally:
        spool.close()
    for model, score in zip(models, scores):
        assert abs(score - reference_psnr(model, acquisition, lights)) < 0.01, type(model).__name__
    # A wrong model scores differently: the comparison can fail.
    worse = fit_hsh(acquisition, 1)
    assert abs(fit_psnrs([worse], acquisition, _spooled(acquisition, lights))[0] - scores[2]) > 0.5


def _spooled(acquisition, lights):
    spool = ImageSpool(lights)
    run_pass(acquisition, spool=spool)
    return spool


def test_shared_pass_folds_equal_separate_fits_and_the_spool_stands_in_for_the_photos(photos):
    acquisition = open_lp(photos)
    alone = fit_hsh(acquisition, 2).coefficients
    spool = ImageSpool(range(len(acquisition)))
    from scml.fit.linear import hsh_plan, ptm_plan
    hsh, ptm = hsh_plan(acquisition, 2), ptm_plan(acquisition)
    ambient = LinearFold(np.full((1, len(acquisition)), 1.0 / len(acquisition)))
    run_pass(acquisition, hsh.folds + ptm.folds + [ambient], spool=spool)
    try:
        np.testing.assert_array_equal(hsh.finish().coefficients, alone)
        np.testing.assert_array_equal(ptm.finish().coefficients, fit_ptm(acquisition).coefficients)
        mean = np.mean([image for image in acquisition.iter_images()], axis=0)
        np.testing.assert_allclose(ambient.values()[..., 0], mean, atol=2e-6)
        spooled = spool.acquisition(acquisition)
        for a, b in zip(spooled.iter_pixels(), acquisition.iter_pixels()):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_allclose(fit_lambertian(spooled, "robust").normal, fit_lambertian(acquisition, "robust").normal)
    finally:
        spool.close()


def test_ambient_map_with_per_channel_intensities_matches_the_weighted_mean():
    directions = synthrti_dome()
    stack = np.random.default_rng(4).uniform(size=(len(directions), 4, 5, 3)).astype(np.float32)
    acquisition = ArrayAcquisition(directions, stack)
    acquisition.intensities = np.random.default_rng(5).uniform(0.5, 2.0, size=(len(directions), 3))
    expected = np.einsum("nhwc,n->hwc", stack / acquisition.intensities[:, None, None, :], directions[:, 2])
    np.testing.assert_allclose(ambient_map(acquisition), expected / directions[:, 2].sum(), rtol=1e-5)


def test_encoded_file_keeps_the_fit_psnr_it_reports(photos, tmp_path):
    acquisition = open_lp(photos)
    report = encode_acquisition(acquisition, tmp_path / "h.glb", ["hsh2", "ps"])
    model = read_file(tmp_path / "h.glb").views[0].models["hsh2"]
    decoded = reference_psnr(model, acquisition, psnr_lights(len(acquisition)))
    # 8-bit planes cost a little accuracy, never much: the reported number describes the fit.
    assert abs(report.models["hsh2"]["fitPsnr"] - decoded) < 0.5
    assert report.models["ps"]["fitPsnr"] > 20


def test_robust_ps_reads_the_spool_in_place_and_gives_the_normals_of_a_direct_fit(photos, monkeypatch):
    acquisition = open_lp(photos)
    direct = fit_lambertian(acquisition, "robust")
    spool = ImageSpool(range(len(acquisition)))
    try:
        run_pass(acquisition, spool=spool)
        spooled = spool.acquisition(acquisition)

        def no_copy(*args, **kwargs):
            raise AssertionError("the spool was copied into a second stack")
        monkeypatch.setattr(type(spooled), "iter_pixels", no_copy)
        from_spool = fit_lambertian(spooled, "robust")
    finally:
        spool.close()
    np.testing.assert_array_equal(from_spool.normal, direct.normal)
    np.testing.assert_array_equal(from_spool.albedo, direct.albedo)


def test_spool_rows_read_back_equal_the_spooled_photos(photos):
    """The fit PSNR reads bands of rows from the spool file (not its memory map): the same texels."""
    acquisition = open_lp(photos)
    spool = ImageSpool([0, 5, 9])
    try:
        run_pass(acquisition, spool=spool)
        photos_read = [p for i, p in enumerate(acquisition.iter_pixels()) if i in (0, 5, 9)]
        band = spool.read_rows([2, 0], 7, 19)
        np.testing.assert_array_equal(band[0], photos_read[2][7:19])
        np.testing.assert_array_equal(band[1], photos_read[0][7:19])
        assert spool.read_rows([1], 35, 99).shape[1] == photos_read[1].shape[0] - 35  # clipped at the bottom
    finally:
        spool.close()


def test_sampled_fit_psnr_scores_every_kth_row_as_defined(photos, monkeypatch):
    """Above PSNR_SAMPLE_VALUES texel values the score is the definition taken over rows 0, k, 2k, ...: the
    encoder's spool keeps only those rows, a whole spool gives the same score, and all rows would differ."""
    import scml.fit_quality as fit_quality
    acquisition = open_lp(photos)
    # One of each scoring path: a linear form (HSH), the Lambertian kernel, and light-by-light relighting (LRGB).
    models = [fit_hsh(acquisition, 2), fit_lambertian(acquisition, "ls"), fit_ptm(acquisition, "lrgb")]
    height, width, channels = next(iter(acquisition.iter_pixels())).shape
    monkeypatch.setattr(fit_quality, "PSNR_SAMPLE_VALUES", height * width * channels // 3)
    step = fit_quality.psnr_row_step((height, width, channels))
    assert step == 5  # 3 would keep more values than the threshold allows, 4 is not prime to 6
    lights = psnr_lights(len(acquisition))
    expected = [reference_psnr(model, acquisition, lights, step) for model in models]
    sampled, whole = ImageSpool(lights, fit_quality.psnr_row_step), ImageSpool(lights)
    run_pass(acquisition, spool=sampled)
    run_pass(acquisition, spool=whole)
    try:
        assert sampled.row_step == step and whole.row_step == 1
        assert sampled.backing.seek(0, 2) == len(lights) * -(-height // step) * width * channels
        from_sampled = fit_psnrs(models, acquisition, sampled)
        from_whole = fit_psnrs(models, acquisition, whole)
        with pytest.raises(ValueError):
            sampled.read_rows([0], 1, 9)  # rows the sampled spool did not keep
        with pytest.raises(ValueError):
            sampled.acquisition(acquisition)
    finally:
        sampled.close()
        whole.close()
    np.testing.assert_allclose(from_sampled, expected, atol=1e-3)
    np.testing.assert_allclose(from_whole, expected, atol=1e-3)
    monkeypatch.setattr(fit_quality, "PSNR_SAMPLE_VALUES", 1 << 40)
    every_row = _spooled(acquisition, lights)
    try:
        assert abs(fit_psnrs(models[:1], acquisition, every_row)[0] - expected[0]) > 1e-3
    finally:
        every_row.close()


def test_strided_spool_rows_equal_the_photos_rows(photos):
    acquisition = open_lp(photos)
    photos_read = [p for i, p in enumerate(acquisition.iter_pixels()) if i in (0, 5)]
    for spool in (ImageSpool([0, 5]), ImageSpool([0, 5], 3)):
        try:
            run_pass(acquisition, spool=spool)
            band = spool.read_rows([1, 0], 6, 31, 6)
            np.testing.assert_array_equal(band[0], photos_read[1][6:31:6])
            np.testing.assert_array_equal(band[1], photos_read[0][6:31:6])
            tail = spool.read_rows([0], 33, 99, 3)
            np.testing.assert_array_equal(tail[0], photos_read[0][33::3])
        finally:
            spool.close()


def test_the_fit_step_records_which_lights_and_rows_its_psnr_scored(photos, tmp_path, monkeypatch):
    """The file says how its fit PSNR was sampled (residuals.scoredLights, scoredRowStep), as the encode scored it."""
    import json
    import scml.fit_quality as fit_quality
    acquisition = open_lp(photos)
    height, width, channels = next(iter(acquisition.iter_pixels())).shape
    for limit, expected_step in ((fit_quality.PSNR_SAMPLE_VALUES, 1), (height * width * channels // 3, 5)):
        monkeypatch.setattr(fit_quality, "PSNR_SAMPLE_VALUES", limit)
        output = tmp_path / f"k{expected_step}.gltf"
        report = encode_acquisition(open_lp(photos), output, ["hsh2"], maps=())
        step = next(s for s in json.loads(output.read_text())["extensions"]["EXT_scml"]["processing"]
                    if s.get("operation") == "fit")
        assert step["residuals"]["scoredRowStep"] == expected_step
        assert step["residuals"]["scoredLights"] == len(psnr_lights(len(acquisition)))
        assert step["residuals"]["psnr"] == round(report.models["hsh2"]["fitPsnr"], 3)


ONE_THREAD_CHILD = """
import sys
from threadpoolctl import threadpool_info
import scml.fit._streaming as streaming
from scml.acquisition import open_lp
from scml.fit import fit_hsh
seen = []
original = streaming._fold_blas
def recording(*args, **kwargs):
    original(*args, **kwargs)  # then every BLAS library it used is loaded: each must be held to one thread
    seen.extend(library["num_threads"] for library in threadpool_info() if library["user_api"] == "blas")
streaming._fold_blas = recording
fit_hsh(open_lp(sys.argv[1]), 3)  # sixteen terms: the BLAS path
print(sorted(set(seen)))
"""


def test_the_passs_blas_folds_run_on_one_thread(photos):
    """BLAS threads beside the decoding process only contend with it: every BLAS library the folds use is limited
    to one thread while they run (SciPy's OpenBLAS is limited only if loaded before the limit is set).  A fresh
    process, so that no earlier import has loaded SciPy's BLAS already."""
    import subprocess
    import sys
    result = subprocess.run([sys.executable, "-c", ONE_THREAD_CHILD, str(photos)], capture_output=True, text=True,
                            timeout=300, env={**__import__("os").environ, "OPENBLAS_NUM_THREADS": "2"})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[1]", result.stdout


FLOAT_CHILD = """
import sys
import numpy as np
from threadpoolctl import threadpool_info
import scml.fit._streaming as streaming
from scml.acquisition import ArrayAcquisition
from scml.fit import fit_hsh
from scml.scenes import synthrti_dome
seen = []
original = streaming._fold_blas
def recording(*args, **kwargs):
    original(*args, **kwargs)
    seen.extend(library["num_threads"] for library in threadpool_info() if library["user_api"] == "blas")
streaming._fold_blas = recording
directions = synthrti_dome()
stack = np.random.default_rng(3).uniform(0.1, 0.9, (len(directions), 40, 40, 3)).astype(np.float32)
fit_hsh(ArrayAcquisition(directions, stack), 2)  # nine terms, compiled for integer texels: BLAS for float ones
print(sorted(set(seen)))
"""


def test_float_texels_fold_through_blas_on_one_thread():
    """Float texels fold through BLAS whatever the term count (into the term-major results), held to one thread
    like the rest of the pass."""
    import subprocess
    import sys
    result = subprocess.run([sys.executable, "-c", FLOAT_CHILD], capture_output=True, text=True, timeout=300,
                            env={**__import__("os").environ, "OPENBLAS_NUM_THREADS": "2"})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[1]", result.stdout
