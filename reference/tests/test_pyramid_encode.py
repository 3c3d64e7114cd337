"""The streaming pyramid encoder: valid files, complete DeepZoom tiles, exact level derivation, bounded memory,
no output after a failure.

Level values are checked against an independent float64 statement of the
derivation rules (not the encoder's integer code), relighting a level against
relighting the flat encode's coefficients averaged 2 x 2, and memory by the
peak resident set (VmHWM) of fresh processes.
"""
import json
import math
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.bases import linear_to_srgb, ptm_basis
from scml.gltf.decode import read_view
from scml.imageio import decode_image
from scml.scenes import coin

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT / "reference" / "tests"))
from test_codec import khronos  # noqa: E402


def write_capture(folder: Path, width: int, height: int, lights: int = 8, seed: int = 1) -> Path:
    """A JPEG capture of a rendered coin scene (``width`` x ``height``, cropped from a square render) and its .lp."""
    folder.mkdir(parents=True, exist_ok=True)
    directions = []
    for index in range(lights):
        theta, phi = math.radians((25, 50)[index % 2]), 2 * math.pi * index / lights
        directions.append([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    directions = np.array(directions)
    images = linear_to_srgb(coin(size=max(width, height), seed=seed).render(directions))[:, :height, :width]
    lines = [str(lights)]
    for index, image in enumerate(images):
        name = f"p{index:02d}.jpg"
        Image.fromarray(np.rint(np.clip(image, 0, 1) * 255).astype(np.uint8)).save(folder / name, quality=92)
        lines.append(f"{name} {directions[index, 0]:.6f} {directions[index, 1]:.6f} {directions[index, 2]:.6f}")
    (folder / "dirs.lp").write_text("\n".join(lines) + "\n")
    return folder / "dirs.lp"


def scml(*arguments, check=True):
    result = subprocess.run([str(BIN / "scml"), *map(str, arguments)], capture_output=True, text=True, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def max_level(width, height):
    return math.ceil(math.log2(max(width, height)))


def level_texels(folder: Path, uri: str, level: int, width: int, height: int, tile: int, overlap: int) -> np.ndarray:
    """A whole level assembled from its tiles, checking every tile's size and that overlaps agree."""
    top = max_level(width, height)
    w, h = -(-width // 2 ** (top - level)), -(-height // 2 ** (top - level))
    assembled = None
    for row in range(-(-h // tile)):
        for column in range(-(-w // tile)):
            path = folder / f"{uri}_files/{level}/{column}_{row}.png"
            texels = decode_image(path.read_bytes())
            x0, y0 = max(0, column * tile - overlap), max(0, row * tile - overlap)
            x1, y1 = min(w, (column + 1) * tile + overlap), min(h, (row + 1) * tile + overlap)
            assert texels.shape[:2] == (y1 - y0, x1 - x0), (path, texels.shape)
            if assembled is None:
                assembled = np.full((h, w, texels.shape[2]), -1, np.int64)
            seen = assembled[y0:y1, x0:x1]
            known = seen >= 0
            assert np.array_equal(seen[known], texels.astype(np.int64)[known]), f"overlap of {path} disagrees"
            assembled[y0:y1, x0:x1] = texels
    assert assembled.min() >= 0
    extra = sorted(p.name for p in (folder / f"{uri}_files").iterdir() if not p.name.isdigit() or int(p.name) > top)
    assert not extra and (folder / f"{uri}_files" / str(top)).is_dir() and (folder / f"{uri}.dzi").is_file()
    return assembled


def two_by_two_mean(values: np.ndarray) -> np.ndarray:
    """The mean of the 1, 2 or 4 finer values under each coarser pixel, in float64."""
    h, w = values.shape[:2]
    padded = np.zeros((2 * -(-h // 2), 2 * -(-w // 2)) + values.shape[2:])
    counts = np.zeros(padded.shape[:2] + (1,) * (values.ndim - 2))
    padded[:h, :w], counts[:h, :w] = values, 1
    shape = (padded.shape[0] // 2, 2, padded.shape[1] // 2, 2) + values.shape[2:]
    return padded.reshape(shape).sum(axis=(1, 3)) / counts.reshape(shape[:4] + counts.shape[2:]).sum(axis=(1, 3))


def srgb_decode(v):
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def expected_coarser(finer: np.ndarray, semantic: str | None) -> np.ndarray:
    """The derivation rules of PYRAMID.md in float64: texel means, normal means renormalised, sRGB means in linear."""
    if semantic == "normal":
        normals = finer / 127.5 - 1
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        mean = two_by_two_mean(normals)
        length = np.linalg.norm(mean, axis=-1, keepdims=True)
        mean = np.where(length > 0, mean / np.where(length > 0, length, 1), [0, 0, 1])
        return np.floor((mean + 1) * 127.5 + 0.5)
    texel_mean = np.floor(two_by_two_mean(finer) + 0.5)
    if semantic in ("albedo", "ambient"):
        curve = np.floor(np.asarray(linear_to_srgb(two_by_two_mean(srgb_decode(finer / 255.0)))) * 255 + 0.5)
        # on the sRGB curve's linear segment (texels <= 10) the linear mean is the display mean: its exact ties
        # (a texel sum of 2 mod 4) go to the larger texel, which floating point would decide either way
        linear = two_by_two_mean((finer <= 10).astype(np.float64)) == 1
        return np.where(linear, texel_mean, curve)
    return texel_mean


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return write_capture(tmp_path_factory.mktemp("capture"), 300, 221, lights=12)


@pytest.fixture(scope="module")
def encoded(capture, tmp_path_factory):
    folder = tmp_path_factory.mktemp("encoded")
    for suffix in (".gltf", ".glb"):
        scml("encode", capture, "-o", folder / f"ps{suffix}", "--models", "ptm,ps", "--pyramid", "always",
             "--tile-size", "62", "--overlap", "1")
    scml("encode", capture, "-o", folder / "hsh.gltf", "--models", "hsh2,rbf,bilinear", "--pyramid", "always",
         "--tile-size", "100", "--overlap", "2", "--bits", "16", "--maps", "normal,ambient")
    scml("encode", capture, "-o", folder / "flat.gltf", "--models", "ptm,ps", "--pyramid", "never")
    scml("encode", capture, "-o", folder / "flat-rbf.gltf", "--models", "rbf,bilinear", "--pyramid", "never", "--maps", "none")
    return folder


def pyramid_images(document):
    """(uri, semantic or None, plane or map entry) of every pyramid image of view 0."""
    material = document["materials"][document["extensions"]["EXT_scml"]["views"][0]["material"]]
    extension = material["extensions"]["EXT_scml"]
    images = [(p["pyramid"]["uri"], None, p) for m in extension["models"] for p in m.get("planes", [])]
    return images + [(m["pyramid"]["uri"], m["semantic"], m) for m in extension.get("maps", [])]


def test_pyramid_files_pass_scml_validate_and_the_khronos_validator(encoded):
    paths = [encoded / name for name in ("ps.gltf", "ps.glb", "hsh.gltf")]
    for path in paths:
        result = subprocess.run([str(BIN / "scml-validate"), str(path)], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0 and " 0 errors, 0 warnings" in result.stdout, result.stdout + result.stderr
    for path, report in zip(paths, khronos(paths)):
        assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, (path, report["issues"])


def fit_parameters(path: Path, model: str) -> dict:
    steps = json.loads(path.read_text())["extensions"]["EXT_scml"]["processing"]
    return next(step["parameters"] for step in steps if step.get("operation") == "fit"
                and step["parameters"].get("model") == model)


def test_a_pyramid_rbf_is_the_same_fit_as_the_flat_one(encoded):
    """`--models rbf` means one model whatever the layout: its components and per-scene basis choice."""
    pyramid, flat = fit_parameters(encoded / "hsh.gltf", "rbf"), fit_parameters(encoded / "flat-rbf.gltf", "rbf")
    assert pyramid["components"] == flat["components"]
    assert pyramid.get("basisSmoothing") == flat.get("basisSmoothing")


def test_a_pyramid_bilinear_is_the_same_fit_as_the_flat_one(encoded):
    pyramid = fit_parameters(encoded / "hsh.gltf", "bilinear")
    flat = fit_parameters(encoded / "flat-rbf.gltf", "bilinear")
    assert (pyramid["components"], pyramid["resolution"]) == (flat["components"], flat["resolution"]) == ([27], 32)
    assert pyramid["basisSmoothing"] == flat["basisSmoothing"]


def test_pyramid_folders_and_tiles_have_the_usual_permissions(encoded):
    """A web server running as another user must read the tiles: folders 0777 and files 0666 less the umask."""
    mask = os.umask(0)
    os.umask(mask)
    folders = [path for path in encoded.glob("*_pyramid") if path.is_dir()]
    assert folders
    for folder in folders:
        for path in [folder, *folder.rglob("*")]:
            expected = (0o777 if path.is_dir() else 0o666) & ~mask
            assert stat.S_IMODE(path.stat().st_mode) == expected, path


def test_every_level_is_complete_and_derived_from_the_finer_one(encoded):
    for name, tile, overlap in (("ps.gltf", 62, 1), ("hsh.gltf", 100, 2)):
        document = json.loads((encoded / name).read_text())
        view = document["extensions"]["EXT_scml"]["views"][0]
        assert view["pyramid"] == {"tileSize": tile, "overlap": overlap, "baseLevel": 9}
        images = pyramid_images(document)
        assert len(images) >= 4
        for uri, semantic, entry in images:
            finer = None
            for level in range(max_level(300, 221), -1, -1):
                texels = level_texels(encoded, uri, level, 300, 221, tile, overlap)
                if finer is not None:
                    assert np.array_equal(texels, expected_coarser(finer.astype(np.float64), semantic)), (uri, level)
                finer = texels
            base = document["images"][document["textures"][entry["texture"]["index"]]["source"]]
            base_texels = decode_image((encoded / base["uri"]).read_bytes())
            assert np.array_equal(base_texels, level_texels(encoded, uri, 9, 300, 221, tile, overlap)), uri
            assert (entry.get("bitDepth", 8) == 16) == (base_texels.dtype == np.uint16)


def test_the_full_level_holds_the_flat_encodes_texels_and_a_relit_level_matches_the_flat_relit_means(encoded):
    """With the image small enough for an exact pre-pass, the full level is the flat encode's planes; a coarser
    level relit equals the flat relit values averaged 2 x 2 per level, within the per-level rounding bound."""
    flat = json.loads((encoded / "flat.gltf").read_text())
    pyramid = json.loads((encoded / "ps.gltf").read_text())

    def planes(document):
        material = document["materials"][0]["extensions"]["EXT_scml"]
        return next(m for m in material["models"] if m["id"] == "ptm")["planes"]
    light = np.array([0.3, -0.4, 0.866])
    basis = ptm_basis(light / np.linalg.norm(light)).reshape(-1)
    flat_values = np.zeros((221, 300, 3))
    for plane in planes(flat):
        image = flat["images"][flat["textures"][plane["texture"]["index"]]["source"]]
        texels = decode_image((encoded / image["uri"]).read_bytes()).astype(np.float64)
        values = np.asarray(plane["offset"]) + np.asarray(plane["scale"]) * texels / 255
        for channel, coefficient in enumerate(plane["coefficients"]):
            flat_values[..., coefficient // 6] += basis[coefficient % 6] * values[..., channel]
    for pyramid_plane, flat_plane in zip(planes(pyramid), planes(flat)):
        assert pyramid_plane["offset"] == flat_plane["offset"] and pyramid_plane["scale"] == flat_plane["scale"]
    top = max_level(300, 221)
    step = 0.5 / 255 * float(np.abs(basis).sum()) * max(max(p["scale"]) for p in planes(pyramid))
    expected = flat_values
    for level in range(top, top - 4, -1):
        relit = np.zeros(expected.shape)
        for plane in planes(pyramid):
            texels = level_texels(encoded, plane["pyramid"]["uri"], level, 300, 221, 62, 1).astype(np.float64)
            values = np.asarray(plane["offset"]) + np.asarray(plane["scale"]) * texels / 255
            for channel, coefficient in enumerate(plane["coefficients"]):
                relit[..., coefficient // 6] += basis[coefficient % 6] * values[..., channel]
        # the reference decoder reads the same level from the tiles
        decoded = read_view(encoded / "ps.gltf", 0, level).views[0].models["ptm"]
        by_decoder = np.einsum("hwcm,m->hwc", decoded.coefficients.astype(np.float64), basis)
        assert by_decoder.shape == relit.shape and np.abs(by_decoder - relit).max() < 1e-4, level
        error = np.abs(relit - expected)
        if level == top:
            assert error.max() < 1e-5
        else:
            # each coarser level rounds the finer level's mean to a texel once: at most half a texel per level
            assert error.max() <= (top - level) * step + 1e-6, (level, error.max(), step)
            assert error.mean() < 0.5 * (top - level) * step
        expected = two_by_two_mean(expected)


def test_the_processing_step_records_the_clipped_fraction(encoded):
    document = json.loads((encoded / "ps.gltf").read_text())
    steps = document["extensions"]["EXT_scml"]["processing"]
    ptm = next(s for s in steps if s["parameters"]["model"] == "ptm")
    assert ptm["residuals"]["clippedFraction"] == 0.0  # small view: exact pre-pass, minimum and maximum
    # 300 x 221 RGB photos are under the sampling threshold: every row of each of the 12 lights was scored
    assert (ptm["residuals"]["scoredLights"], ptm["residuals"]["scoredRowStep"]) == (12, 1)


def test_auto_keeps_small_views_flat(capture, tmp_path):
    scml("encode", capture, "-o", tmp_path / "auto.gltf", "--models", "ptm")
    view = json.loads((tmp_path / "auto.gltf").read_text())["extensions"]["EXT_scml"]["views"][0]
    assert "pyramid" not in view and not (tmp_path / "auto_pyramid").exists()


def test_a_corrupt_photo_mid_stream_leaves_no_output(tmp_path):
    lp = write_capture(tmp_path / "capture", 640, 480)
    victim = tmp_path / "capture" / "p05.jpg"
    data = victim.read_bytes()
    victim.write_bytes(data[:len(data) * 2 // 3])  # the header and the first rows decode; then the data ends
    out = tmp_path / "out"
    out.mkdir()
    result = scml("encode", lp, "-o", out / "broken.gltf", "--models", "ptm", "--pyramid", "always",
                  "--tile-size", "62", "--memory-budget", "256", check=False)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "p05.jpg" in lines[0] and "Traceback" not in result.stderr, result.stderr
    assert list(out.iterdir()) == []


MEMORY_CHILD = """
import json, sys
from pathlib import Path
from scml.acquisition import open_acquisition
from scml.pipeline import encode_acquisition
from scml.pyramid import PyramidOptions
import pyvips, scml.fit._robust_kernel  # libraries are a fixed cost, loaded before the baseline
from scml.fit._fold_kernel import load_compiled
load_compiled()  # so is numba's compiler state, which the encoder loads before it measures what it holds
def peak():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
before = peak()
# The budget bounds the whole process: the libraries' share plus argv[3] MiB for the work.
budget = -(-before // (1 << 20)) + int(sys.argv[3])
options = PyramidOptions("always", 126, 1, budget, base_target=128)
encode_acquisition(open_acquisition(Path(sys.argv[1])), Path(sys.argv[2]), ["ptm"], maps=("normal", "ambient"),
                   pyramid=options)
print(json.dumps({"before": before, "peak": peak(), "budget": budget << 20}))
"""


def peak_of(lp: Path, output: Path, work_mib: int) -> tuple[int, int]:
    """(peak resident bytes above the libraries' baseline, peak minus the whole-process budget) of one encode."""
    result = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(lp), str(output), str(work_mib)],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    numbers = json.loads(result.stdout.strip().splitlines()[-1])
    return numbers["peak"] - numbers["before"], numbers["peak"] - numbers["budget"]


def test_peak_memory_does_not_grow_with_the_image_at_a_fixed_budget_and_does_without_one(tmp_path):
    small = write_capture(tmp_path / "small", 384, 384, seed=3)
    large = write_capture(tmp_path / "large", 1152, 1152, seed=3)  # 9 times the pixels
    work = 32
    bounded_small, _ = peak_of(small, tmp_path / "s.gltf", work)
    bounded_large, over_budget = peak_of(large, tmp_path / "l.gltf", work)
    MiB = 1 << 20
    assert over_budget < 0, f"the process peaked {over_budget / MiB:.1f} MiB above --memory-budget"
    assert bounded_large - bounded_small < 12 * MiB, (bounded_small / MiB, bounded_large / MiB)
    # with the budget lifted, a band is the whole image: memory grows with it, so the bound above is the budget's
    unbounded_small, _ = peak_of(small, tmp_path / "us.gltf", 1 << 20)
    unbounded_large, _ = peak_of(large, tmp_path / "ul.gltf", 1 << 20)
    assert unbounded_large - unbounded_small > 100 * MiB, (unbounded_small / MiB, unbounded_large / MiB)
