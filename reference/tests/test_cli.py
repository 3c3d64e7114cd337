"""The scml command line: every subcommand, and every bad input gives one line, a non-zero exit, no partial file."""
import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.cli import main
from scml.gltf import read_file
from scml.scenes import sphere, synthrti_dome, write_acquisition

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    write_acquisition(sphere(size=24, seed=1, specular=0.2), synthrti_dome(), folder, fmt="jpg")
    return folder


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_encode_info_relight_maps(photos, tmp_path, capsys):
    meta = tmp_path / "dc.json"
    meta.write_text(json.dumps({"title": "Test sphere", "creator": ["Lab"], "rights": "CC0"}))
    notes = tmp_path / "notes.json"
    notes.write_text(json.dumps({"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:x:1", "type": "Annotation",
                                 "body": {"type": "TextualBody", "value": "rim"},
                                 "target": {"selector": {"type": "FragmentSelector", "value": "xywh=pixel:1,1,4,4"}}}))
    out = tmp_path / "s.glb"
    code, text, err = run(capsys, "encode", photos / "dirs.lp", "-o", out, "--models", "ptm,hsh2,rbf,ps",
                          "--metadata", meta, "--annotations", notes, "--style", "shaded", "--maps", "normal,albedo,ambient,depth")
    assert code == 0, err
    assert "wrote" in text and out.is_file()
    code, text, err = run(capsys, "info", out)
    assert code == 0 and "hsh2" in text and "Test sphere" in text and "annotations: 1 embedded" in text
    code, text, err = run(capsys, "relight", out, "--light", "0.3,0.2,0.9", "--model", "hsh2", "-o", tmp_path / "r.png")
    assert code == 0 and Image.open(tmp_path / "r.png").size == (24, 24)
    code, text, err = run(capsys, "relight", out, "--light", "0,0,1", "--bits", "16", "-o", tmp_path / "r16.png")
    assert code == 0
    code, text, err = run(capsys, "maps", out, "-o", tmp_path / "maps")
    assert code == 0
    assert {p.name for p in (tmp_path / "maps").iterdir()} == {"normal.png", "albedo.png", "ambient.png", "depth.png"}
    root = read_file(out).root
    assert root["viewer"]["style"] == "shaded" and len(root["processing"]) >= 4
    from scml_validator import validate_file
    report = validate_file(out)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    from test_codec import khronos
    issues = khronos([out])[0]["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    import pygltflib
    assert "EXT_scml" in pygltflib.GLTF2().load(str(out)).extensionsUsed
    code, text, err = run(capsys, "validate", out, "--format", "json")
    assert code == 0 and json.loads(text)["issues"]["numErrors"] == 0
    assert root["processing"][0]["software"] == "scml" and "date" in root["processing"][0]


def test_encode_auto_reports_the_candidates(photos, tmp_path, capsys):
    code, text, err = run(capsys, "encode", photos, "-o", tmp_path / "a.gltf", "--models", "auto")
    assert code == 0, err
    assert "auto: chose" in text and "hsh3" in text


def test_encode_auto_within_a_budget_records_it(photos, tmp_path, capsys):
    code, text, err = run(capsys, "encode", photos, "-o", tmp_path / "b.gltf", "--models", "auto", "--budget", "18")
    assert code == 0, err
    assert "auto: chose" in text and "hsh2" not in text and "hsh3" not in text  # only ps, hsh1 and ptm were scored
    fits = [s for s in json.loads((tmp_path / "b.gltf").read_text())["extensions"]["EXT_scml"]["processing"]
            if s["operation"] == "fit"]
    assert set(fits[0]["parameters"]["autoScores"]) == {"ps", "hsh1", "ptm"}


@pytest.mark.parametrize("models, budget", [("hsh2", "18"), ("auto", "0"), ("auto", "-3")])
def test_a_budget_without_auto_or_not_positive_is_refused(photos, tmp_path, capsys, models, budget):
    code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "c.glb", "--models", models, "--budget", budget)
    assert code == 1 and err.count("\n") == 1 and "--budget" in err
    assert no_output_left(tmp_path, "c")


def test_encode_is_deterministic(photos, tmp_path, capsys):
    for name in ("a.glb", "b.glb"):
        assert run(capsys, "encode", photos, "-o", tmp_path / name, "--models", "hsh2")[0] == 0
    assert (tmp_path / "a.glb").read_bytes() == (tmp_path / "b.glb").read_bytes()


def copy_of(photos: Path, folder: Path) -> Path:
    """A private copy of the sample acquisition that a test may break."""
    folder.mkdir()
    for path in photos.iterdir():
        (folder / path.name).write_bytes(path.read_bytes())
    return folder


def no_output_left(folder: Path, stem: str):
    return not [p for p in folder.iterdir() if p.name.startswith(stem) or p.name.startswith(f".{stem}")]


def test_unknown_model_name(photos, tmp_path, capsys):
    code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "x.glb", "--models", "hsh2,nerf")
    assert code == 1 and err.count("\n") == 1 and "unknown model 'nerf'" in err
    assert no_output_left(tmp_path, "x")


def test_missing_image(photos, tmp_path, capsys):
    folder = copy_of(photos, tmp_path / "broken")
    (folder / "light007.jpg").unlink()
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "x.glb")
    assert code == 1 and "light007.jpg" in err and err.count("\n") == 1
    assert no_output_left(tmp_path, "x")


def test_unreadable_image(photos, tmp_path, capsys):
    folder = copy_of(photos, tmp_path / "corrupt")
    (folder / "light003.jpg").write_bytes(b"not a jpeg")
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "x.glb")
    assert code == 1 and "light003.jpg" in err and "cannot decode" in err
    assert no_output_left(tmp_path, "x")


def test_mismatched_image_sizes(photos, tmp_path, capsys):
    folder = copy_of(photos, tmp_path / "sizes")
    Image.new("RGB", (20, 24)).save(folder / "light010.jpg")
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "x.glb")
    assert code == 1 and "differs" in err
    assert no_output_left(tmp_path, "x")


def test_light_file_that_does_not_match_the_folder(photos, tmp_path, capsys):
    folder = copy_of(photos, tmp_path / "count")
    lines = (folder / "dirs.lp").read_text().splitlines()
    (folder / "dirs.lp").write_text("\n".join(["50"] + lines[1:]) + "\n")
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "x.glb")
    assert code == 1 and "says 50 lights but 49" in err


def test_output_that_cannot_be_replaced(photos, tmp_path, capsys):
    (tmp_path / "x.glb").mkdir()  # even root cannot replace a folder by a file
    code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "x.glb", "--models", "hsh1")
    assert code == 1 and "is a folder, not a file" in err and err.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["x.glb"]


def test_unwritable_output(photos, tmp_path, capsys):
    code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "no" / "such" / "x.glb")
    assert code == 1 and "does not exist" in err
    code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "x.obj")
    assert code == 1 and "must end in .gltf or .glb" in err


def test_bad_light_and_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["relight", str(tmp_path / "x.glb"), "--light", "0,0,-1", "-o", str(tmp_path / "r.png")])
    assert exit_info.value.code == 2
    code, _, err = run(capsys, "relight", tmp_path / "missing.glb", "--light", "0,0,1", "-o", tmp_path / "r.png")
    assert code == 1 and "no such file" in err and not (tmp_path / "r.png").exists()
    (tmp_path / "junk.glb").write_bytes(b"\x00\x01garbage")
    code, _, err = run(capsys, "info", tmp_path / "junk.glb")
    assert code == 1 and "not a glTF file" in err


def test_relight_unknown_model_id(photos, tmp_path, capsys):
    assert run(capsys, "encode", photos, "-o", tmp_path / "s.glb", "--models", "hsh1")[0] == 0
    code, _, err = run(capsys, "relight", tmp_path / "s.glb", "--light", "0,0,1", "--model", "ptm", "-o", tmp_path / "r.png")
    assert code == 1 and "'ptm' is not in view 0" in err and not (tmp_path / "r.png").exists()


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["encode", "--help"])
    assert "examples:" in capsys.readouterr().out


def test_demo_prints_a_row_per_model(capsys):
    assert main(["demo", "--size", "24"]) == 0
    out = capsys.readouterr().out
    for name in ("ptm", "ptm-lrgb", "hsh1", "hsh2", "hsh3", "rbf", "rbf-ycc", "ps"):
        assert f"\n{name} " in out
    assert "held-out PSNR" in out and "Khronos 0E/0W" in out


@pytest.mark.realdata
def test_real_capture_round_trip(tmp_path, capsys):
    lion = DATA / "lion" / "data"
    if not lion.exists():
        pytest.skip(f"real data not present at {lion} (see ../shared/data/MANIFEST.md)")
    out = tmp_path / "lion.glb"
    code, _, err = run(capsys, "encode", lion / "dirs.lp", "-o", out, "--models", "ptm,hsh2", "--bits", "16")
    assert code == 0, err
    from scml.acquisition import open_lp
    from scml.fit import fit_hsh
    reference = fit_hsh(open_lp(lion / "dirs.lp"), 2)
    decoded = read_file(out).views[0].models["hsh2"]
    light = np.array([0.4, 0.3, 0.866])
    assert np.abs(decoded.relight(light) - reference.relight(light)).max() < 1 / 1024


def test_outputs_get_the_usual_permissions(photos, tmp_path, capsys):
    assert run(capsys, "encode", photos, "-o", tmp_path / "p.glb", "--models", "hsh1")[0] == 0
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "p.glb").stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.realdata
def test_files_are_no_larger_than_the_equivalent_raw_ptm_or_rti(tmp_path, capsys):
    item = DATA / "realrti" / "item1"
    if not item.exists():
        pytest.skip(f"real data not present at {item} (see ../shared/data/MANIFEST.md)")
    width, height = Image.open(item / "image00.jpg").size
    header = 200  # a generous PTM/RTI text header
    # PTM_FORMAT_RGB: 18 bytes per pixel; PTM_FORMAT_LRGB: 9; RTI HSH order 2: 27 bytes per pixel plus 2 x 9 floats.
    for model, raw in (("ptm", 18), ("ptm-lrgb", 9), ("hsh2", 27)):
        out = tmp_path / f"{model}.glb"
        assert run(capsys, "encode", item, "-o", out, "--models", model, "--maps", "none")[0] == 0
        assert out.stat().st_size <= raw * width * height + header, (model, out.stat().st_size)


def relight_equivalent_bytes(model, lights, quality: int) -> int:
    """Bytes of the Relight web output (info.json + plane_j.jpg) holding the same coefficients.

    Relight's layout (legacy-formats.md): plane_j.jpg packs coefficient planes 3j..3j+2 as RGB, one basis
    term for R, G, B; value = (texel / 255 - bias) * scale per plane; 4:4:4 JPEG with optimised Huffman
    tables (Relight's own files in ../shared/data are within 0.4 % of Pillow's optimised re-encoding and 3-4 %
    under its standard tables). Returns (plane bytes, info.json bytes).
    """
    import io
    from scml.models import HSHModel
    coefficients = model.coefficients  # H x W x C x M, M basis terms per channel
    height, width, channels, terms = coefficients.shape
    total, scales, biases = 0, [], []
    for term in range(terms):
        values = coefficients[:, :, :, term]
        low, high = values.reshape(-1, channels).min(0), values.reshape(-1, channels).max(0)
        scale = np.where(high > low, high - low, 1.0)
        texels = np.rint((values - low) / scale * 255).clip(0, 255).astype(np.uint8)
        buffer = io.BytesIO()
        Image.fromarray(texels).save(buffer, format="JPEG", quality=quality, subsampling=0, optimize=True)
        total += buffer.tell()
        scales += [round(float(s), 6) for s in scale]
        biases += [round(float(b), 6) for b in -low / scale]
    info = {"width": width, "height": height, "format": "jpg", "type": "hsh" if isinstance(model, HSHModel) else "ptm",
            "colorspace": "rgb", "nplanes": terms * channels, "quality": quality,
            "lights": [round(float(v), 6) for v in np.asarray(lights).reshape(-1)],
            "materials": [{"scale": scales, "bias": biases}]}
    return total, len(json.dumps(info).encode())


@pytest.mark.realdata
def test_jpeg_files_are_no_larger_than_the_equivalent_relight_web_output(tmp_path, capsys):
    item = DATA / "realrti" / "item1"
    if not item.exists():
        pytest.skip(f"real data not present at {item} (see ../shared/data/MANIFEST.md)")
    from scml.acquisition import open_lp
    from scml.fit import fit_hsh, fit_ptm
    acquisition = open_lp(item / "dirs.lp")
    for name, model in (("ptm", fit_ptm(acquisition)), ("hsh2", fit_hsh(acquisition, 2))):
        out = tmp_path / f"{name}.glb"
        # Like Relight's info.json, the file then holds the coefficients and the lights, not the photographs' references.
        assert run(capsys, "encode", item, "-o", out, "--models", name, "--maps", "none", "--jpeg", "90", "--no-sources")[0] == 0
        planes, info = relight_equivalent_bytes(model, acquisition.directions, 90)
        document = read_file(out).gltf
        ours = sum(document["bufferViews"][image["bufferView"]]["byteLength"] for image in document["images"])
        assert ours <= planes, (name, ours, planes)
        assert out.stat().st_size <= planes + info, (name, out.stat().st_size, planes + info)


# What a new user tripped on (issue 23, point 3)

@pytest.fixture(scope="module")
def small_file(photos, tmp_path_factory):
    path = tmp_path_factory.mktemp("small") / "s.glb"
    assert main(["encode", str(photos), "-o", str(path), "--models", "hsh2"]) == 0
    return path


@pytest.mark.parametrize("form", ["separate", "joined"])
def test_negative_light_components_are_values_not_options(small_file, tmp_path, capsys, form):
    value = "-0.73,0.2,0.65"
    light = ["--light", value] if form == "separate" else [f"--light={value}"]
    code, out, err = run(capsys, "relight", small_file, *light, "-o", tmp_path / "r.png")
    assert code == 0, err
    assert "-0.7" in out and (tmp_path / "r.png").is_file()


def test_negative_view_light_in_encode(photos, tmp_path, capsys):
    for argv in (["--view-light", "-0.5,-0.1,0.8"], ["--view-light=-0.5,-0.1,0.8"]):
        code, _, err = run(capsys, "encode", photos, "-o", tmp_path / "v.glb", "--models", "hsh1", *argv)
        assert code == 0, err
        light = read_file(tmp_path / "v.glb").root["viewer"]["lights"][0]
        assert light[0] < 0 and light[1] < 0


def test_a_light_that_is_not_a_direction_is_still_a_usage_error(small_file, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["relight", str(small_file), "--light", "-0.7,0.2,-0.6", "-o", str(tmp_path / "r.png")])
    assert stop.value.code == 2 and "Z > 0" in capsys.readouterr().err


def forbid_decoding(monkeypatch):
    """Make any image decode, file read or fit fail loudly, so that a test proves the output was checked first."""
    import scml.acquisition
    import scml.gltf

    def refuse(*args, **kwargs):
        raise AssertionError("work started before the output path was checked")
    monkeypatch.setattr(scml.acquisition, "open_acquisition", refuse)
    monkeypatch.setattr(scml.acquisition, "read_pixels", refuse)
    monkeypatch.setattr(scml.gltf, "read_file", refuse)
    import scml.legacy.export
    import scml.legacy.importer
    import scml.refit
    monkeypatch.setattr(scml.legacy.importer, "import_file", refuse)
    monkeypatch.setattr(scml.legacy.export, "model_planes", refuse)
    monkeypatch.setattr(scml.refit, "open_document", refuse)


@pytest.mark.parametrize("command,output,message", [
    (["encode", "PHOTOS", "--models", "hsh2"], "missing/x.glb", "output folder does not exist"),
    (["encode", "PHOTOS"], "x.obj", "must end in .gltf or .glb"),
    (["relight", "FILE", "--light", "0,0,1"], "missing/r.png", "output folder does not exist"),
    (["relight", "FILE", "--light", "0,0,1"], "r.jpg", "must end in .png"),
    (["maps", "FILE"], "missing/deeper/maps", "output folder does not exist"),
    (["import", "FILE"], "missing/x.glb", "output folder does not exist"),
    (["export", "FILE", "--to", "ptm"], "x.rti", "must end in .ptm"),
    (["export", "FILE", "--to", "relight"], "missing/web", "output folder does not exist"),
    (["refit", "FILE"], "missing/x.gltf", "output folder does not exist"),
])
def test_every_output_path_is_checked_before_any_work(photos, small_file, tmp_path, capsys, monkeypatch, command, output, message):
    forbid_decoding(monkeypatch)
    argv = [str(photos) if a == "PHOTOS" else str(small_file) if a == "FILE" else a for a in command]
    code, _, err = run(capsys, *argv, "-o", tmp_path / output)
    assert code == 1 and message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_folder_is_refused_before_fitting(photos, tmp_path, capsys, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    # Root may write into a read-only folder, so the folder's permission is what os.access is made to answer.
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: False if Path(path) == locked else real_access(path, mode, **kw))
    forbid_decoding(monkeypatch)
    code, _, err = run(capsys, "encode", photos, "-o", locked / "x.glb")
    assert code == 1 and "not writable" in err and err.count("\n") == 1


def test_a_closed_pipe_ends_quietly(small_file):
    import subprocess
    import sys
    process = subprocess.Popen([sys.executable, "-c", "import sys; from scml.cli import main; sys.exit(main())",
                                "info", str(small_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # the reader is gone before the first line is written, as with `| head` on a long listing
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141
    assert err == ""


def test_an_unambiguous_light_file_mismatch_proceeds_and_is_recorded(photos, tmp_path, capsys):
    folder = copy_of(photos, tmp_path / "extra")
    lines = (folder / "dirs.lp").read_text().splitlines()
    (folder / "dirs.lp").write_text("\n".join(lines + ["light050.jpg 0.1 0.1 0.99"]) + "\n")  # 49 said, 50 listed
    code, _, err = run(capsys, "encode", folder, "-o", tmp_path / "x.glb", "--models", "hsh1")
    assert code == 0, err
    assert "scml: warning:" in err and "light050.jpg (line 51)" in err and err.count("\n") == 1
    steps = read_file(tmp_path / "x.glb").root["processing"]
    assert steps[0]["parameters"]["skippedLightEntries"] == ["light050.jpg (line 51)"]
    assert steps[0]["parameters"]["lights"] == 49


def test_fallback_textures_are_mipmapped_and_the_scml_textures_keep_nearest(photos, tmp_path, capsys):
    assert run(capsys, "encode", photos, "-o", tmp_path / "f.gltf", "--models", "hsh2,ps")[0] == 0
    document = json.loads((tmp_path / "f.gltf").read_text())
    material = document["materials"][0]
    extension = material["extensions"]["EXT_scml"]
    textures, samplers = document["textures"], document["samplers"]
    scml_textures = {m["texture"]["index"] for m in extension["maps"]}
    scml_textures |= {p["texture"]["index"] for model in extension["models"] for p in model.get("planes", [])}
    for index in scml_textures:
        sampler = samplers[textures[index]["sampler"]]
        assert sampler["magFilter"] == 9728 and sampler["minFilter"] == 9728, index
    by_semantic = {m["semantic"]: m["texture"]["index"] for m in extension["maps"]}
    for slot, semantic in ((material["pbrMetallicRoughness"]["baseColorTexture"], "albedo"), (material["normalTexture"], "normal")):
        fallback = textures[slot["index"]]
        assert slot["index"] not in scml_textures
        assert fallback["source"] == textures[by_semantic[semantic]]["source"]  # the same image, no second copy
        assert samplers[fallback["sampler"]]["minFilter"] == 9987 and samplers[fallback["sampler"]]["magFilter"] == 9729
    assert len(document["images"]) == len(scml_textures)
    from scml_validator import validate_file
    assert validate_file(tmp_path / "f.gltf")["issues"]["numErrors"] == 0
    from test_codec import khronos
    issues = khronos([tmp_path / "f.gltf"])[0]["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
