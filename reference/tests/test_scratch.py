"""Scratch files: in memory when they fit the stated share of the available memory, else on disk, the same texels
either way, and nothing left behind; the robust kernel's gather without gains equals the one with unit gains."""
import errno
import os
import tempfile
import time

import numpy as np
import pytest

import scml.acquisition
import scml.decode_process
import scml.fit._streaming
import scml.scratch
from scml.acquisition import open_lp
from scml.fit import fit_lambertian
from scml.fit._robust_kernel import light_table, robust_band
from scml.fit._stack import texel_stack
from scml.fit._streaming import ImageSpool, run_pass
from scml.scenes import sphere, synthrti_dome, write_acquisition

needs_memfd = pytest.mark.skipif(not hasattr(os, "memfd_create") or not scml.scratch.available_memory_bytes(),
                                 reason="in-memory scratch needs os.memfd_create and /proc/meminfo (Linux)")


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    write_acquisition(sphere(size=32, seed=5, specular=0.3), synthrti_dome(), folder, fmt="jpg")
    return folder / "dirs.lp"


@pytest.fixture
def scratch_folder(tmp_path, monkeypatch):
    """The temporary folder on-disk scratch goes to, empty, so that anything left in it shows."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def open_descriptors() -> dict:
    """This process's open descriptors and what they point at."""
    found = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            found[name] = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            pass
    return found


def test_the_rule_compares_the_size_with_the_share_of_available_memory(monkeypatch):
    monkeypatch.setattr(scml.scratch, "available_memory_bytes", lambda: 1000)
    monkeypatch.setattr(scml.scratch.os, "memfd_create", lambda *a: None, raising=False)
    assert scml.scratch.keeps_in_memory(250, 0.25)
    assert not scml.scratch.keeps_in_memory(251, 0.25)
    assert not scml.scratch.keeps_in_memory(1, 0.0)
    monkeypatch.setattr(scml.scratch, "available_memory_bytes", lambda: 0)  # unknown: on disk
    assert not scml.scratch.keeps_in_memory(1, 0.25)


def test_without_memfd_scratch_goes_to_disk(monkeypatch, scratch_folder):
    monkeypatch.delattr(scml.scratch.os, "memfd_create", raising=False)
    with scml.scratch.scratch_file(10, "scml-test-") as file:
        assert not scml.scratch.in_memory(file)


@needs_memfd
def test_available_memory_is_read():
    assert scml.scratch.available_memory_bytes() > 16 << 20


@needs_memfd
@pytest.mark.parametrize("share, in_memory", [(scml.scratch.MEMORY_SHARE, True), (0.0, False)])
def test_the_spool_keeps_the_same_texels_in_memory_or_on_disk_and_leaves_nothing(photos, scratch_folder, share,
                                                                                  in_memory):
    acquisition = open_lp(photos)
    before = open_descriptors()
    spool = ImageSpool(range(len(acquisition)), memory_share=share)
    try:
        run_pass(acquisition, spool=spool)
        assert spool.in_memory is in_memory
        # On disk the file is unlinked from the start: nothing ever shows in the folder.
        assert list(scratch_folder.iterdir()) == []
        for light, pixels in enumerate(acquisition.iter_pixels()):
            np.testing.assert_array_equal(spool.read_rows([light], 0, pixels.shape[0])[0], pixels)
        from_spool = fit_lambertian(spool.acquisition(acquisition), "robust")
    finally:
        spool.close()
    direct = fit_lambertian(acquisition, "robust")
    np.testing.assert_array_equal(from_spool.normal, direct.normal)
    np.testing.assert_array_equal(from_spool.albedo, direct.albedo)
    assert open_descriptors() == before
    assert list(scratch_folder.iterdir()) == []


@needs_memfd
@pytest.mark.parametrize("share, in_memory", [(scml.scratch.MEMORY_SHARE, True), (0.0, False)])
def test_the_texel_stack_is_the_same_in_memory_or_on_disk_and_leaves_nothing(photos, scratch_folder, share,
                                                                              in_memory):
    acquisition = open_lp(photos)
    photos_read = list(acquisition.iter_pixels())
    before = open_descriptors()
    with texel_stack(acquisition, memory_share=share) as stack:
        assert scml.scratch.in_memory(stack.backing) is in_memory
        band = stack.read_band(3, 11)
        for light, pixels in enumerate(photos_read):
            np.testing.assert_array_equal(band[light], pixels[3:14])
    assert open_descriptors() == before
    assert list(scratch_folder.iterdir()) == []


def test_a_spool_too_large_for_its_share_goes_to_disk(photos, monkeypatch, scratch_folder):
    """The share is of the memory available: the same spool goes to disk when less is available."""
    acquisition = open_lp(photos)
    spool_bytes = len(acquisition) * acquisition.image_bytes()
    monkeypatch.setattr(scml.scratch, "available_memory_bytes", lambda: int(spool_bytes / 0.25) - 4)
    spool = ImageSpool(range(len(acquisition)), memory_share=0.25)
    try:
        run_pass(acquisition, spool=spool)
        assert not spool.in_memory
    finally:
        spool.close()


def test_the_gather_without_gains_equals_unit_gains_and_real_gains_change_it(photos):
    acquisition = open_lp(photos)
    stack = np.stack(list(acquisition.iter_pixels()))
    n, height, width, channels = stack.shape
    flat = stack.reshape(n, height * width, channels)
    table = np.linspace(0, 1, 256, dtype=np.float32) ** 2.2
    scale = np.ones((n, channels), np.float32)
    lights = light_table(acquisition.directions)

    def fit(row_gain, column_gain):
        normals, albedo = np.zeros((height * width, 3), np.float32), np.zeros((height * width, channels), np.float32)
        robust_band(flat, table, scale, row_gain, column_gain, lights, normals, albedo)
        return normals, albedo

    unit = fit(np.ones((height, n), np.float32), np.ones((width, n), np.float32))
    none = fit(None, None)
    np.testing.assert_array_equal(none[0], unit[0])
    np.testing.assert_array_equal(none[1], unit[1])
    column_gain = np.linspace(0.5, 1.5, width * n, dtype=np.float32).reshape(width, n)
    gained = fit(np.ones((height, n), np.float32), column_gain)
    assert np.abs(gained[1] - unit[1]).max() > 1e-3
    with pytest.raises(ValueError):
        fit(None, column_gain)


@pytest.mark.skipif(not scml.decode_process.available(), reason="the decoding process needs fork (Linux)")
def test_a_slow_spool_writer_still_keeps_the_photos_the_decoder_gave(photos, monkeypatch):
    """The writes run on the spool's thread while the decoding process refills its slots: the pass must wait for
    them before it asks for more photos than it holds, or late writes would copy later photos' texels."""
    monkeypatch.setattr(scml.acquisition, "PROCESS_DECODE_BYTES", 0)
    acquisition = open_lp(photos)
    photos_read = [pixels.copy() for pixels in acquisition.iter_pixels()]  # views of slots the decoder reuses
    original = ImageSpool._write

    def slow(self, slot, pixels):
        time.sleep(0.02)
        original(self, slot, pixels)
    monkeypatch.setattr(ImageSpool, "_write", slow)
    spool = ImageSpool(range(len(acquisition)))
    try:
        # three photos per block: the decoder's slots are reused many times over
        run_pass(acquisition, spool=spool, block_bytes=7 * acquisition.image_bytes())
        for light, pixels in enumerate(photos_read):
            np.testing.assert_array_equal(spool.read_rows([light], 0, pixels.shape[0])[0], pixels)
    finally:
        spool.close()


def test_a_failed_spool_write_raises_from_the_pass(photos, monkeypatch):
    acquisition = open_lp(photos)

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(scml.fit._streaming.os, "pwrite", full)
    spool = ImageSpool(range(len(acquisition)))
    try:
        with pytest.raises(OSError, match="No space"):
            run_pass(acquisition, spool=spool)
    finally:
        spool.close()
