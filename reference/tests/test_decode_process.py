"""The child-process decoder: same texels as a direct decode, views valid while held, clear errors, no leftovers."""
import multiprocessing
import time
import traceback
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml import decode_process
from scml.acquisition import read_pixels
from scml.errors import AcquisitionError

needs_fork = pytest.mark.skipif(not decode_process.available(), reason="the process decoder needs Linux (fork)")


def images(folder: Path, count: int, size=(40, 24)) -> list:
    rng = np.random.default_rng(3)
    paths = []
    for index in range(count):
        path = folder / f"img{index:02d}.png"
        Image.fromarray(rng.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8)).save(path)
        paths.append(path)
    return paths


@needs_fork
def test_views_match_direct_decodes_while_the_caller_holds_hold_of_them(tmp_path):
    paths = images(tmp_path, 13)
    slot = read_pixels(paths[0]).nbytes
    held = []
    for index, pixels in enumerate(decode_process.iter_decoded(paths, slot, prefetch=2, hold=3)):
        held.append((index, pixels))
        held = held[-3:]
        for kept, view in held:  # the three newest views are intact although the decoder has moved on
            np.testing.assert_array_equal(view, read_pixels(paths[kept]))
    assert not multiprocessing.active_children()


def _wait(condition, seconds: float = 30.0) -> bool:
    for _ in range(int(seconds / 0.01)):
        if condition():
            return True
        time.sleep(0.01)
    return False


@needs_fork
def test_the_decoder_is_idle_only_once_every_image_asked_of_it_is_decoded(tmp_path, monkeypatch):
    """What lets the pass fold on the decoder's core: idle() is False while a requested image is still decoding."""
    import scml.acquisition
    paths = images(tmp_path, 6)
    release = tmp_path / "release"
    original = scml.acquisition.read_pixels

    def held(path, reduce=1, **options):  # the child decodes img02 and later only once the test allows it
        if Path(path).name >= "img02" and not _wait(release.exists):
            raise AssertionError("never released")
        return original(path, reduce, **options)
    monkeypatch.setattr(scml.acquisition, "read_pixels", held)
    decoding = decode_process.Decoding(paths, read_pixels(paths[0]).nbytes, prefetch=2, hold=2)
    try:
        assert decoding.requested == 4
        assert _wait(lambda: decoding.decoded.value == 2)
        time.sleep(0.2)
        assert not decoding.idle()  # img02 and img03 are asked for and not decoded
        release.touch()
        assert _wait(decoding.idle)
        assert decoding.decoded.value == 4
        for index, pixels in enumerate(decoding):
            np.testing.assert_array_equal(pixels, read_pixels(paths[index]))
        assert decoding.idle()
    finally:
        decoding.close()


@needs_fork
def test_a_broken_image_raises_a_clear_error_and_stops_the_child(tmp_path):
    paths = images(tmp_path, 6)
    paths[4].write_bytes(b"not a png at all")
    slot = read_pixels(paths[0]).nbytes
    with pytest.raises(AcquisitionError, match="img04.png: cannot decode image"):
        for _ in decode_process.iter_decoded(paths, slot, prefetch=2, hold=2):
            pass
    assert not multiprocessing.active_children()


@needs_fork
def test_an_image_larger_than_the_first_is_refused(tmp_path):
    paths = images(tmp_path, 4)
    Image.fromarray(np.zeros((30, 50, 3), np.uint8)).save(paths[2])
    with pytest.raises(AcquisitionError, match="img02.png: 50x30 8-bit RGB differs from the first image.s 40x24 8-bit RGB"):
        list(decode_process.iter_decoded(paths, read_pixels(paths[0]).nbytes, prefetch=1, hold=1))


def test_a_reduced_decode_shrinks_jpegs_by_dct_scaling_and_leaves_other_formats(tmp_path):
    rng = np.random.default_rng(5)
    smooth = np.kron(rng.integers(0, 256, (12, 16, 3)), np.ones((4, 4, 1))).astype(np.uint8)  # 48×64, constant 4×4 blocks
    Image.fromarray(smooth).save(tmp_path / "a.jpg", quality=98)
    Image.fromarray(smooth).save(tmp_path / "a.png")
    reduced = read_pixels(tmp_path / "a.jpg", reduce=4)
    assert reduced.shape == (12, 16, 3)
    assert np.abs(reduced.astype(int) - smooth[::4, ::4].astype(int)).mean() < 6  # the blocks' values, not a crop
    assert read_pixels(tmp_path / "a.png", reduce=4).shape == (48, 64, 3)


@pytest.mark.parametrize("mode, reduce", [("RGB", 1), ("L", 1), ("RGB", 4)])
def test_a_jpeg_decoded_into_a_buffer_is_the_same_texels_in_it(tmp_path, mode, reduce):
    rng = np.random.default_rng(7)
    picture = rng.integers(0, 256, (61, 83, 3), dtype=np.uint8)
    Image.fromarray(picture).convert(mode).save(tmp_path / "a.jpg", quality=90)
    expected = read_pixels(tmp_path / "a.jpg", reduce)
    buffer = bytearray(expected.nbytes + 5)
    got = read_pixels(tmp_path / "a.jpg", reduce, into=buffer)
    assert np.shares_memory(got, np.frombuffer(buffer, np.uint8))  # decoded in place, not copied in
    assert got.shape == expected.shape and got.dtype == expected.dtype
    np.testing.assert_array_equal(got, expected)


def test_images_that_cannot_go_into_the_buffer_come_back_as_their_own_array(tmp_path):
    Image.fromarray(np.full((20, 30, 3), 9, np.uint8)).save(tmp_path / "a.jpg")
    Image.fromarray(np.full((20, 30, 3), 9, np.uint8)).save(tmp_path / "a.png")
    Image.fromarray(np.full((20, 30, 4), 9, np.uint8)).save(tmp_path / "rgba.tga")
    for name, size in (("a.jpg", 20 * 30 * 3 - 1), ("a.png", 1 << 16), ("rgba.tga", 1 << 16)):  # too small; PNG; RGBA
        buffer = bytearray(size)
        got = read_pixels(tmp_path / name, into=buffer)
        assert not np.shares_memory(got, np.frombuffer(buffer, np.uint8)), name
        np.testing.assert_array_equal(got, read_pixels(tmp_path / name))
    (tmp_path / "broken.jpg").write_bytes((tmp_path / "a.jpg").read_bytes()[:200])
    with pytest.raises(AcquisitionError, match="broken.jpg: cannot decode image"):
        read_pixels(tmp_path / "broken.jpg", into=bytearray(1 << 16))


def test_the_rbf_sample_pass_reduces_only_images_large_enough():
    from scml.fit.rbf import PCA_SAMPLE_PIXELS, sample_reduction

    class Header:
        def __init__(self, pixels):
            self.pixels = pixels

        def image_bytes(self):
            return 3 * self.pixels

    assert sample_reduction(Header(8_000_000)) == 4
    assert sample_reduction(Header(2_000_000)) == 2
    assert sample_reduction(Header(2 * PCA_SAMPLE_PIXELS)) == 1


def _logged_decodes(monkeypatch, log: Path):
    """Log every full-size decode to ``log``, from whichever process makes it (the child is forked with the patch)."""
    import scml.acquisition
    original = scml.acquisition.read_pixels

    def logging(path, reduce=1, **options):
        if reduce == 1:
            with open(log, "a") as stream:
                stream.write(Path(path).name + "\n")
        return original(path, reduce, **options)
    monkeypatch.setattr(scml.acquisition, "read_pixels", logging)
    monkeypatch.setattr(scml.acquisition, "PROCESS_DECODE_BYTES", 0)


@needs_fork
@pytest.mark.parametrize("models", ["hsh2", "hsh2,ps"])
def test_an_encode_started_early_decodes_each_photo_once_and_writes_the_same_file(tmp_path, monkeypatch, capsys,
                                                                                 models):
    """`scml encode` starts the decoder before importing the fitters; the file equals one from encode_acquisition."""
    from scml.acquisition import open_lp
    from scml.cli import main
    from scml.pipeline import encode_acquisition
    from scml.scenes import sphere, synthrti_dome, write_acquisition

    import scml.cli
    monkeypatch.setattr(scml.cli, "EARLY_DECODING", True)
    write_acquisition(sphere(size=40, seed=3, specular=0.3), synthrti_dome(), tmp_path, fmt="jpg")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    log = tmp_path / "decodes.txt"
    _logged_decodes(monkeypatch, log)
    import scml.fit._streaming
    import scml.memory
    for module in (scml.memory, scml.fit._streaming):  # blocks of 4 photos, as on a large stack
        monkeypatch.setattr(module, "block_images", lambda block_bytes, image_bytes, lights: 4)
    started = []
    original_start = decode_process.Decoding.__init__

    def recording(self, *args, **kwargs):
        started.append(any(frame.name == "_start_decoding" for frame in traceback.extract_stack()))
        original_start(self, *args, **kwargs)
    monkeypatch.setattr(decode_process.Decoding, "__init__", recording)
    assert main(["encode", str(tmp_path / "dirs.lp"), "-o", str(tmp_path / "cli.glb"), "--models", models]) == 0
    capsys.readouterr()
    names = log.read_text().split()
    lights = len(open_lp(tmp_path / "dirs.lp"))
    assert sorted(names) == sorted(set(names)) and len(names) == lights  # every photo once
    assert started == [True]  # started by the CLI before the fit, and it served the pass: no second one
    log.unlink()
    # and the file of the plain, step-by-step API
    encode_acquisition(open_lp(tmp_path / "dirs.lp"), tmp_path / "api.glb", models.split(","))
    assert (tmp_path / "cli.glb").read_bytes() == (tmp_path / "api.glb").read_bytes()
    assert not multiprocessing.active_children()


@needs_fork
def test_early_decoding_with_other_settings_is_stopped_and_a_pass_decodes_afresh(tmp_path, monkeypatch):
    from scml.acquisition import Acquisition
    paths = images(tmp_path, 9)
    log = tmp_path / "decodes.txt"
    _logged_decodes(monkeypatch, log)
    acquisition = Acquisition(np.tile([0.0, 0.0, 1.0], (9, 1)), paths, signal="srgb")
    assert acquisition.start_decoding(2, 2)
    got = list(np.array(p) for p in acquisition.iter_pixels(prefetch=3, hold=1))  # not the settings started
    for path, pixels in zip(paths, got):
        np.testing.assert_array_equal(pixels, read_pixels(path))
    assert len(got) == 9 and not multiprocessing.active_children()
    assert acquisition.start_decoding(2, 2)
    acquisition.stop_decoding()
    assert not multiprocessing.active_children()
    acquisition.stop_decoding()  # stopping twice is harmless


FUZZ_CHILD = """
import resource, sys
from pathlib import Path
import numpy as np
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))  # a decode that runs away fails here, not the machine
from scml.acquisition import read_pixels
from scml.errors import AcquisitionError
source = Path(sys.argv[1]).read_bytes()
rng = np.random.default_rng(11)
outcomes = {"same": 0, "refused": 0}
for trial in range(int(sys.argv[2])):
    data = bytearray(source)
    for _ in range(int(rng.integers(1, 8))):  # flip bytes, cut the tail or repeat a run
        if not data:
            break
        kind, at = int(rng.integers(3)), int(rng.integers(len(data)))
        if kind == 0:
            data[at] = int(rng.integers(256))
        elif kind == 1:
            del data[at:]
        else:
            data[at:at] = data[at:at + int(rng.integers(1, 64))]
    path = Path(sys.argv[3]) / "fuzzed.jpg"
    path.write_bytes(bytes(data))
    try:
        plain = read_pixels(path)
    except AcquisitionError:
        plain = None
    try:
        into = read_pixels(path, into=bytearray(1 << 16))
    except AcquisitionError:
        into = None
    # both ways agree: the same texels, or both refuse with the one-line error
    assert (plain is None) == (into is None), trial
    if plain is not None:
        assert np.array_equal(plain, into), trial
    outcomes["same" if plain is not None else "refused"] += 1
print(outcomes)
"""


def test_fuzzed_jpegs_decoded_into_a_buffer_give_the_same_texels_or_the_same_refusal(tmp_path):
    """Mutated JPEGs, each read with and without a buffer, in a process held to 1 GiB of address space and 120 s."""
    import subprocess
    import sys
    rng = np.random.default_rng(2)
    Image.fromarray(rng.integers(0, 256, (40, 56, 3), dtype=np.uint8)).save(tmp_path / "seed.jpg", quality=85)
    result = subprocess.run([sys.executable, "-c", FUZZ_CHILD, str(tmp_path / "seed.jpg"), "300", str(tmp_path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    outcomes = eval(result.stdout.strip().splitlines()[-1])  # noqa: S307 - the child's own dict literal
    assert outcomes["same"] > 0 and outcomes["refused"] > 0, outcomes  # the mutations reached both outcomes
