"""The photometric-stereo light-falloff correction (``--light-falloff plane``) on a stack with a known falloff."""
import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.cli import main
from scml.fit import fit_lambertian
from scml.fit.ps_falloff import LightFalloff
from scml.gltf import read_file
from scml.metrics import angular_error
from scml.scenes import relief, synthrti_dome, write_acquisition

FALLOFF = 0.5  # log-brightness slope across the half image per unit of the light's x or y: like near lights


def flat_panel(size=64):
    """A flat, textured panel facing the camera (the case of the real captures that lean: panels, canvases)."""
    scene = relief(size=size, seed=5)
    scene.normals = np.zeros_like(scene.normals)
    scene.normals[..., 2] = 1.0
    return scene


def near_light_stack(size=64):
    """A flat panel lit by the SynthRTI dome with each photo multiplied by exp(0.5 (lx u + ly v)), linear values."""
    scene = flat_panel(size)
    directions = synthrti_dome()
    truth = LightFalloff(FALLOFF * directions[:, :2])
    images = []
    for index, light in enumerate(directions):
        row, column = truth.gains(0, size, size, size)
        gain = 1.0 / (row[:, index, None] * column[None, :, index])  # the gains divide the falloff out
        shading = np.clip(scene.normals @ light.astype(np.float32), 0, None)
        images.append(np.clip(0.8 * scene.albedo * (shading * gain)[..., None], 0, 1))
    return scene, directions, np.stack(images).astype(np.float32), truth


@pytest.mark.parametrize("method", ["robust", "ls"])
def test_the_plane_correction_moves_the_normals_of_a_near_light_stack_toward_the_truth(method):
    scene, directions, images, truth = near_light_stack()
    acquisition = ArrayAcquisition(directions, images, "linear")
    plain = fit_lambertian(acquisition, method)
    corrected = fit_lambertian(acquisition, method, light_falloff="plane")
    before = angular_error(plain.normal, scene.normals)
    after = angular_error(corrected.normal, scene.normals)
    assert before > 5.0, before  # the falloff does lean the uncorrected normals
    assert after < before / 10, (before, after)
    # the estimate is the falloff that was put in, less its mean over the lights
    expected = truth.slopes - truth.slopes.mean(axis=0)
    assert np.abs(corrected.falloff.slopes - expected).max() < 0.05, corrected.falloff.slopes[:5]
    assert getattr(plain, "falloff", None) is None


def test_without_falloff_the_plane_correction_changes_little():
    directions = synthrti_dome()
    scene = flat_panel()
    uniform = np.stack([np.clip(0.8 * scene.albedo * np.clip(scene.normals @ l.astype(np.float32), 0, None)[..., None],
                                0, 1) for l in directions]).astype(np.float32)
    acquisition = ArrayAcquisition(directions, uniform, "linear")
    plain = angular_error(fit_lambertian(acquisition, "robust").normal, scene.normals)
    corrected = fit_lambertian(acquisition, "robust", light_falloff="plane")
    assert np.abs(corrected.falloff.slopes).max() < 0.15, corrected.falloff.slopes
    assert angular_error(corrected.normal, scene.normals) < plain + 1.0


def test_an_unknown_falloff_model_is_refused():
    scene, directions, images, _ = near_light_stack(size=16)
    with pytest.raises(ValueError, match="light falloff"):
        fit_lambertian(ArrayAcquisition(directions, images, "linear"), "robust", light_falloff="sphere")


def test_encode_records_the_correction_in_the_fit_step_and_the_file_validates(tmp_path, capsys):
    from scml_validator import validate_file
    from test_codec import khronos

    scene = relief(size=48, seed=5)
    write_acquisition(scene, synthrti_dome(), tmp_path / "photos")
    out = tmp_path / "falloff.glb"
    assert main(["encode", str(tmp_path / "photos" / "dirs.lp"), "-o", str(out), "--models", "hsh2,ps",
                 "--light-falloff", "plane"]) == 0
    steps = read_file(out).root["processing"]
    fits = {step["parameters"]["model"]: step["parameters"] for step in steps if step.get("operation") == "fit"}
    record = fits["ps"]["lightFalloff"]
    assert record["method"] == "plane" and len(record["slopes"]) == len(synthrti_dome())
    assert "lightFalloff" not in fits["hsh2"]  # RTI fits reproduce the photos as captured
    report = validate_file(out)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    issues = khronos([out])[0]["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    plain = tmp_path / "plain.glb"
    assert main(["encode", str(tmp_path / "photos" / "dirs.lp"), "-o", str(plain), "--models", "ps"]) == 0
    plain_fit = next(s for s in read_file(plain).root["processing"] if s.get("operation") == "fit")
    assert "lightFalloff" not in plain_fit["parameters"]


def test_an_unknown_falloff_option_is_one_line_on_stderr(tmp_path, capsys):
    write_acquisition(relief(size=16, seed=1), synthrti_dome(), tmp_path / "photos")
    with pytest.raises(SystemExit) as exit_info:
        main(["encode", str(tmp_path / "photos"), "-o", str(tmp_path / "x.glb"), "--light-falloff", "sphere"])
    assert exit_info.value.code != 0
    assert "--light-falloff" in capsys.readouterr().err
    assert not (tmp_path / "x.glb").exists()
