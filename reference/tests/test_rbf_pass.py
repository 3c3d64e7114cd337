"""PCA-RBF's part of an encode: the projection folded on every core, the decoding started beside the sampling
pass, and the normals as the spec's photometric stereo on the model's responses."""
import multiprocessing
from pathlib import Path

import numpy as np
import pytest

import scml.acquisition
import scml.fit._streaming as streaming
import scml.fit.rbf
from scml import decode_process
from scml.acquisition import Acquisition, linear_lookup_table, open_lp
from scml.bases import srgb_to_linear
from scml.fit._blas import accumulate_product
from scml.models import RBFModel
from scml.pipeline import encode_acquisition
from scml.scenes import sphere, synthrti_dome, write_acquisition

needs_fork = pytest.mark.skipif(not decode_process.available(), reason="the process decoder needs Linux (fork)")


def test_the_product_accumulates_into_a_slice_of_rows_and_refuses_shapes_that_do_not_chain():
    rng = np.random.default_rng(2)
    weights_t = rng.standard_normal((5, 7)).astype(np.float32)
    values = rng.standard_normal((40, 9)).astype(np.float32)[:, :7]  # rows strided beyond their length
    total = rng.standard_normal((60, 5)).astype(np.float32)
    expected = total.astype(np.float64)
    expected[10:50] += values.astype(np.float64) @ weights_t.T.astype(np.float64)
    accumulate_product(weights_t, values, total[10:50])
    np.testing.assert_allclose(total, expected, rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="do not chain"):
        accumulate_product(weights_t, values, total[:39])
    with pytest.raises(ValueError, match="contiguous rows"):
        accumulate_product(weights_t, values.astype(np.float64), total[10:50])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("linear", [False, True])
def test_a_mixed_fold_split_over_threads_equals_the_product_of_the_converted_texels(monkeypatch, dtype, linear):
    monkeypatch.setattr(streaming, "MIXED_TILE_PIXELS", 64)
    monkeypatch.setattr(streaming, "fold_threads", lambda: 3)  # 7 tiles in runs of 2, 2 and 3: uneven on purpose
    rng = np.random.default_rng(4)
    pixels, images, channels, components = 64 * 6 + 17, 4, 3, 5
    top = np.iinfo(dtype).max
    block = [rng.integers(0, top + 1, (pixels, channels), dtype=dtype) for _ in range(images)]
    weights = rng.standard_normal((images, channels, components)).astype(np.float32)
    result = np.ones((pixels, components), np.float32)
    streaming._fold_mixed(result, block, weights, linear)
    floats = [linear_lookup_table(dtype)[image] if linear else image / top for image in block]
    expected = 1.0 + sum(f.astype(np.float64) @ w.astype(np.float64) for f, w in zip(floats, weights))
    np.testing.assert_allclose(result, expected, rtol=1e-5, atol=1e-5)


def _responses_normals(model: RBFModel) -> np.ndarray:
    """The spec's rbfPhotometricStereo, written out: relight at each centre, linearise an sRGB signal, mean over
    the channels, least squares over the centres, unit length ((0, 0, 1) for a zero vector)."""
    means = []
    for centre in model.centres:
        relit = model.relight(centre)
        if model.signal == "srgb":
            relit = srgb_to_linear(relit)
        means.append(relit.mean(axis=-1))
    gradient = np.tensordot(np.stack(means, axis=-1), np.linalg.pinv(model.centres).T, axes=1)
    length = np.linalg.norm(gradient, axis=-1, keepdims=True)
    return np.where(length > 1e-12, gradient / np.maximum(length, 1e-12), [0.0, 0.0, 1.0])


@pytest.mark.parametrize("signal", ["srgb", "linear"])
def test_rbf_normals_are_photometric_stereo_on_the_clamped_responses_at_the_centres(signal):
    rng = np.random.default_rng(6)
    centres = rng.standard_normal((12, 3))
    centres[:, 2] = np.abs(centres[:, 2]) + 0.3
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    k = 4
    # A negative mean: many responses clamp at 0, and pixel (0, 0), all of them clamped, has no direction.
    basis = np.concatenate([rng.uniform(-0.3, -0.01, (1, 12, 3)), rng.standard_normal((k, 12, 3)) * 0.6]).reshape(-1)
    coefficients = rng.standard_normal((9, 11, k)).astype(np.float32)
    coefficients[0, 0] = 0.0
    model = RBFModel(coefficients, basis.astype(np.float32), [k], centres, 0.5, signal=signal)
    normals = model.normals()
    expected = _responses_normals(model)
    assert normals.dtype == np.float32 and normals.shape == (9, 11, 3)
    np.testing.assert_array_equal(normals[0, 0], [0, 0, 1])
    np.testing.assert_allclose(normals, expected, atol=2e-3 if signal == "srgb" else 1e-5)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-6)


@needs_fork
def test_an_rbf_encode_decodes_beside_its_sampling_pass_each_photo_once_and_writes_the_same_file(tmp_path, monkeypatch):
    """The shared pass's decoder starts before the reduced-size sampling pass and serves the pass; the file is the
    one written when the decoding starts only with the pass."""
    write_acquisition(sphere(size=40, seed=3, specular=0.3), synthrti_dome(), tmp_path, fmt="jpg")
    monkeypatch.setattr(scml.fit.rbf, "PCA_SAMPLE_PIXELS", 40)  # 40×40 photos then sample at quarter size
    monkeypatch.setattr(scml.acquisition, "PROCESS_DECODE_BYTES", 0)
    monkeypatch.setattr(streaming, "block_images", lambda block_bytes, image_bytes, lights: 4)  # as on a large stack
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    log = tmp_path / "decodes.txt"
    original_read = scml.acquisition.read_pixels

    def logging(path, reduce=1, **options):  # the children are forked with the patch, so they log too
        with open(log, "a") as stream:
            stream.write(f"{Path(path).name} {reduce}\n")
        return original_read(path, reduce, **options)
    monkeypatch.setattr(scml.acquisition, "read_pixels", logging)
    started = []
    original_start = decode_process.Decoding.__init__

    def recording(self, paths, slot_bytes, prefetch, hold, reduce=1):
        started.append(reduce)
        original_start(self, paths, slot_bytes, prefetch, hold, reduce)
    monkeypatch.setattr(decode_process.Decoding, "__init__", recording)
    acquisition = open_lp(tmp_path / "dirs.lp")
    encode_acquisition(acquisition, tmp_path / "early.glb", ["rbf"])
    entries = [line.split() for line in log.read_text().splitlines()]
    full = sorted(name for name, reduce in entries if reduce == "1")
    assert full == sorted(p.name for p in acquisition.images)  # every photo decoded in full once
    assert sorted(name for name, reduce in entries if reduce == "4") == full  # and once at a quarter for the sample
    assert started == [1, 4]  # the full-size decoder first, and no second one for the pass
    assert not multiprocessing.active_children()
    monkeypatch.setattr(Acquisition, "start_decoding", lambda self, prefetch, hold: False)
    encode_acquisition(open_lp(tmp_path / "dirs.lp"), tmp_path / "plain.glb", ["rbf"])
    assert (tmp_path / "early.glb").read_bytes() == (tmp_path / "plain.glb").read_bytes()


@needs_fork
def test_a_failed_sampling_pass_stops_the_decoder_started_for_the_shared_pass(tmp_path, monkeypatch):
    write_acquisition(sphere(size=40, seed=3), synthrti_dome(), tmp_path, fmt="jpg")
    monkeypatch.setattr(scml.fit.rbf, "PCA_SAMPLE_PIXELS", 40)
    monkeypatch.setattr(scml.acquisition, "PROCESS_DECODE_BYTES", 0)
    monkeypatch.setattr(streaming, "block_images", lambda block_bytes, image_bytes, lights: 4)
    started = []
    original_start = decode_process.Decoding.__init__

    def recording(self, *args):
        started.append(args)
        original_start(self, *args)
    monkeypatch.setattr(decode_process.Decoding, "__init__", recording)

    def failing(*args, **kwargs):
        raise ValueError("sampling failed")
    monkeypatch.setattr(scml.fit.rbf, "_sample_texels", failing)
    with pytest.raises(ValueError, match="sampling failed"):
        encode_acquisition(open_lp(tmp_path / "dirs.lp"), tmp_path / "out.glb", ["rbf"])
    assert len(started) == 1  # the decoder had started
    assert not multiprocessing.active_children()
