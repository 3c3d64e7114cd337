"""Encode/decode round trips within the quantisation bound, Khronos-valid output, determinism."""
import json
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from scml.acquisition import ArrayAcquisition
from scml.bases import hsh_basis, linear_to_srgb, ptm_basis
from scml.errors import ScmlError, ScmlWarning
from scml.fit import fit_hsh, fit_lambertian, fit_ptm, fit_rbf
from scml.gltf import MapData, ViewContent, read_file, write_file
from scml.gltf.encode import model_vector
from scml.scenes import coin, synthrti_dome

ROOT = Path(__file__).resolve().parents[2]
DIRECTIONS = synthrti_dome()
TEST_LIGHTS = [np.array(v) / np.linalg.norm(v) for v in ([0.3, 0.2, 0.93], [-0.6, 0.1, 0.79], [0.05, -0.7, 0.71])]


@pytest.fixture(scope="module")
def fitted():
    scene = coin(size=24, seed=2, specular=0.2)
    acquisition = ArrayAcquisition(DIRECTIONS, linear_to_srgb(scene.render(DIRECTIONS)), signal="srgb")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScmlWarning)
        return {"ptm": fit_ptm(acquisition), "ptm-lrgb": fit_ptm(acquisition, "lrgb"), "hsh1": fit_hsh(acquisition, 1),
                "hsh2": fit_hsh(acquisition, 2), "hsh3": fit_hsh(acquisition, 3),
                "rbf": fit_rbf(acquisition, 5, linear=True), "rbf-ycc": fit_rbf(acquisition, 6, "ycc", linear=True),
                "ps": fit_lambertian(acquisition, "robust")}


def view_of(models):
    ps = next((m for m in models.values() if hasattr(m, "albedo")), None)
    maps = [MapData("albedo", "robustPhotometricStereo", ps.albedo), MapData("normal", "robustPhotometricStereo", ps.normal)] if ps else []
    shape = next(iter(models.values())).coefficients.shape if not ps else ps.normal.shape
    return ViewContent(shape[1], shape[0], models=models, maps=maps, acquisition=0)


ACQUISITIONS = [{"lights": [{"direction": [float(v) for v in d]} for d in DIRECTIONS]}]


def coefficient_functions(model, light):
    """B_j(l) of each coefficient of the model's vector, for the quantisation bound."""
    if model.__class__.__name__ == "PTMModel":
        basis = ptm_basis(light)
        if model.color_model == "rgb":
            return np.tile(basis, model.coefficients.shape[2]), None
        return basis, "lrgb"
    if model.__class__.__name__ == "HSHModel":
        return np.tile(hsh_basis(light, model.order), model.coefficients.shape[2]), None
    _, components = model.blended_basis(light)
    return np.abs(components).max(axis=1), None


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("name", ["ptm", "hsh1", "hsh2", "hsh3", "rbf"])
def test_round_trip_is_within_the_quantisation_bound(fitted, tmp_path, name, bits):
    model = fitted[name]
    write_file(tmp_path / "m.gltf", [view_of({name: model})], bits=bits, acquisitions=ACQUISITIONS)
    decoded = read_file(tmp_path / "m.gltf").views[0].models[name]
    planes = json.loads((tmp_path / "m.gltf").read_text())["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"]
    scales = np.zeros(sum(len(p["coefficients"]) for p in planes))
    for plane in planes:
        scales[plane["coefficients"]] = np.abs(plane["scale"])
    for light in TEST_LIGHTS:
        functions, _ = coefficient_functions(model, light)
        # one coefficient's error is at most scale/(2(2^b-1)); the output error sums them (per channel for RBF/HSH/PTM).
        bound = np.sum(scales * np.abs(np.resize(functions, scales.shape))) / (2 * ((1 << bits) - 1)) + 1e-5
        error = np.abs(decoded.relight(light) - model.relight(light)).max()
        assert error <= bound, (name, bits, error, bound)
        if bits == 16:
            assert error < 1 / 1024


def test_lrgb_round_trip(fitted, tmp_path):
    model = fitted["ptm-lrgb"]
    write_file(tmp_path / "m.glb", [view_of({"l": model})], bits=16, acquisitions=ACQUISITIONS)
    decoded = read_file(tmp_path / "m.glb").views[0].models["l"]
    for light in TEST_LIGHTS:
        assert np.abs(decoded.relight(light) - model.relight(light)).max() < 1 / 1024


def test_lambertian_round_trip_within_the_8_bit_map_bound(fitted, tmp_path):
    model = fitted["ps"]
    write_file(tmp_path / "m.glb", [view_of({"ps": model})], acquisitions=ACQUISITIONS)
    decoded = read_file(tmp_path / "m.glb").views[0].models["ps"]
    # albedo: one 8-bit sRGB level, slope of the EOTF at most 2.3 -> 0.0045; normal: 1/255 per component.
    bound = 2.3 * 0.5 / 255 + np.sqrt(3) / 255
    for light in TEST_LIGHTS:
        assert np.abs(decoded.relight(light) - model.relight(light)).max() <= bound


def test_jpeg_planes_stay_within_the_jpeg_tolerance(fitted, tmp_path):
    model = fitted["hsh2"]
    write_file(tmp_path / "m.glb", [view_of({"h": model})], jpeg_quality=95, acquisitions=ACQUISITIONS)
    gltf = read_file(tmp_path / "m.glb")
    assert all(image.get("mimeType") == "image/jpeg" for image in gltf.gltf["images"])
    decoded = gltf.views[0].models["h"]
    assert np.abs(decoded.relight(TEST_LIGHTS[0]) - model.relight(TEST_LIGHTS[0])).mean() < 0.02


def khronos(paths):
    node = shutil.which("node")
    assert node and (ROOT / "node_modules" / "gltf-validator").is_dir(), "make test installs Node's gltf-validator"
    result = subprocess.run([node, str(ROOT / "tools" / "khronos_validate.js"), *map(str, paths)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_every_model_and_container_passes_the_khronos_validator_and_loads_in_pygltflib(fitted, tmp_path):
    paths = []
    for name, model in fitted.items():
        for suffix in (".gltf", ".glb"):
            path = tmp_path / f"{name}{suffix}"
            write_file(path, [view_of({name: model})], acquisitions=ACQUISITIONS)
            paths.append(path)
    together = tmp_path / "all.glb"
    write_file(together, [view_of(dict(fitted)), view_of({"hsh2": fitted["hsh2"]})], acquisitions=ACQUISITIONS,
               bands=[{"name": "visible", "wavelengthRange": [400, 700]}])
    paths.append(together)
    for path, report in zip(paths, khronos(paths)):
        issues = report["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (path.name, issues["messages"])
        document = pygltflib.GLTF2().load(str(path))
        assert "EXT_scml" in document.extensionsUsed


def test_output_is_deterministic(fitted, tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        write_file(tmp_path / folder / "m.glb", [view_of({"h": fitted["hsh2"], "ps": fitted["ps"]})], acquisitions=ACQUISITIONS)
    assert (tmp_path / "a" / "m.glb").read_bytes() == (tmp_path / "b" / "m.glb").read_bytes()


def test_unknown_models_and_properties_are_ignored(fitted, tmp_path):
    write_file(tmp_path / "m.gltf", [view_of({"h": fitted["hsh1"]})], acquisitions=ACQUISITIONS)
    gltf = json.loads((tmp_path / "m.gltf").read_text())
    extension = gltf["materials"][0]["extensions"]["EXT_scml"]
    extension["models"].insert(0, {"id": "future", "type": "neuralRti", "network": "x"})
    extension["models"][1]["futureProperty"] = {"a": 1}
    extension["models"].append({"id": "odd", "type": "ptm", "colorModel": "spectral", "planes": []})
    (tmp_path / "m.gltf").write_text(json.dumps(gltf))
    view = read_file(tmp_path / "m.gltf").views[0]
    assert list(view.models) == ["h"] and set(view.ignored_models) == {"future", "odd"}


@pytest.mark.hostile_uris
def test_the_decoder_refuses_uris_outside_the_folder_and_remote_ones(fitted, tmp_path):
    write_file(tmp_path / "m.gltf", [view_of({"h": fitted["hsh1"]})], acquisitions=ACQUISITIONS)
    gltf = json.loads((tmp_path / "m.gltf").read_text())
    for uri, message in (("../outside.png", "outside the asset's folder"), ("https://example.org/a.png", "remote")):
        gltf["images"][0]["uri"] = uri
        (tmp_path / "m.gltf").write_text(json.dumps(gltf))
        with pytest.raises(ScmlError, match=message):
            read_file(tmp_path / "m.gltf")


def test_model_vector_layout_matches_the_spec(fitted):
    _, vector = model_vector(fitted["ptm"])
    np.testing.assert_array_equal(vector[..., 6 * 2 + 4], fitted["ptm"].coefficients[..., 2, 4])  # entry 6c + k
    _, vector = model_vector(fitted["hsh2"])
    np.testing.assert_array_equal(vector[..., 9 * 1 + 7], fitted["hsh2"].coefficients[..., 1, 7])  # entry n c + k


def test_encoder_output_passes_the_independent_validator(fitted, tmp_path):
    from scml_validator import validate_file
    for suffix in (".gltf", ".glb"):
        path = tmp_path / f"all{suffix}"
        write_file(path, [view_of(dict(fitted))], bits=16, acquisitions=ACQUISITIONS)
        report = validate_file(path)
        assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]


@pytest.mark.parametrize("bits, jpeg", [(8, None), (16, None), (8, 90)])
def test_planes_started_before_the_write_give_the_same_file(fitted, tmp_path, bits, jpeg):
    """An encoder starts each model's planes as soon as it is fitted (start_planes); the file must not change."""
    from concurrent.futures import ThreadPoolExecutor

    from scml.gltf.encode import start_planes
    models = {name: fitted[name] for name in ("ps", "ptm", "hsh2", "rbf-ycc")}
    write_file(tmp_path / "direct.glb", [view_of(models)], bits=bits, jpeg_quality=jpeg, acquisitions=ACQUISITIONS)
    with ThreadPoolExecutor(max_workers=2) as pool:
        pending = {name: start_planes(pool, model, bits, jpeg) for name, model in models.items()}
        assert pending["ps"] is None and all(pending[name] for name in ("ptm", "hsh2", "rbf-ycc"))
        view = view_of(models)
        view.pending = {name: work for name, work in pending.items() if work}
        write_file(tmp_path / "early.glb", [view], bits=bits, jpeg_quality=jpeg, acquisitions=ACQUISITIONS)
    assert (tmp_path / "early.glb").read_bytes() == (tmp_path / "direct.glb").read_bytes()
    # The comparison can fail: planes started for another bit depth give other bytes.
    with ThreadPoolExecutor(max_workers=2) as pool:
        view = view_of(models)
        view.pending = {"ptm": start_planes(pool, models["ptm"], 24 - bits if jpeg is None else 8, None)}
        write_file(tmp_path / "other.glb", [view], bits=bits, jpeg_quality=jpeg, acquisitions=ACQUISITIONS)
    assert (tmp_path / "other.glb").read_bytes() != (tmp_path / "direct.glb").read_bytes()


def test_start_planes_refuses_what_the_writer_refuses(fitted):
    from concurrent.futures import ThreadPoolExecutor

    from scml.gltf.encode import start_planes
    with ThreadPoolExecutor(max_workers=1) as pool:
        with pytest.raises(ScmlError, match="--bits"):
            start_planes(pool, fitted["ptm"], 12)
        with pytest.raises(ScmlError, match="JPEG quality"):
            start_planes(pool, fitted["ptm"], 8, 0)
