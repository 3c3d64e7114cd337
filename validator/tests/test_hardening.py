"""The validator under attack (issue 12): no crash, no hang, no memory bomb, no escape, on any input.

Every hostile input runs in a subprocess (``hostile_runner.py``) under an address-space ceiling; each test asserts
the report (never a traceback, never VALIDATOR_FAULT), the exit status, and the subprocess's CPU seconds (< 10)
and peak memory (< 1 GB) for inputs under 10 MB. The CPU bound is the acceptance bound of the issue, a hang and
super-linear-work detector, not a benchmark.
"""
import base64
import copy
import io
import json
import os
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
RUNNER = Path(__file__).with_name("hostile_runner.py")
CPU_SECONDS, PEAK_BYTES = 10.0, 1 << 30
HUGE_DIGITS = "9" * 5000
sys.path.insert(0, str(ROOT / "conformance" / "tools"))
import build_cases  # noqa: E402


def run(*args, timeout=120):
    """(exit status, parsed stdout or text, resource use) of scml-validate ARGS in a fresh, memory-capped process."""
    result = subprocess.run([sys.executable, str(RUNNER), *map(str, args)], capture_output=True, text=True,
                            timeout=timeout, stdin=subprocess.DEVNULL)
    lines = result.stderr.strip().splitlines()
    usage = json.loads(lines[-1])
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    try:
        output = json.loads(result.stdout)
    except ValueError:
        output = result.stdout
    return result.returncode, output, usage


def bounded(usage):
    assert usage["cpu"] < CPU_SECONDS, usage
    assert usage["peak"] < PEAK_BYTES, usage


def codes(report):
    return [m["code"] for m in report["issues"]["messages"]]


def no_fault(report):
    assert "VALIDATOR_FAULT" not in codes(report), report["issues"]["messages"][:5]


def write(folder: Path, name: str, document, raw: str | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(raw if raw is not None else json.dumps(document))
    assert path.stat().st_size < 10 << 20
    return path


def example_folder(tmp_path: Path, name: str) -> Path:
    folder = tmp_path / name
    shutil.copytree(EXAMPLES / name, folder)
    return folder / f"{name}.gltf"


# --- typed mutations of every JSON value -------------------------------------------------------------------------

REPLACEMENTS = [None, True, 7, -1, 2.5, 1e308, "x", "", [], [7], {}, {"a": 1}, "HUGE", 2.0, "data:,x", "%00"]


def _pointers(value, path=()):
    yield path
    if isinstance(value, dict):
        for key, child in value.items():
            yield from _pointers(child, path + (key,))
    elif isinstance(value, list):
        for index, child in enumerate(value):
            yield from _pointers(child, path + (index,))


def _set(document, path, value):
    if not path:
        return value
    target = document
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    return document


@pytest.mark.hostile_uris  # writes URIs that leave the asset on purpose
def test_typed_mutations_of_every_json_value_give_reports(tmp_path):
    """Each value of three examples (core glTF and EXT_scml alike) replaced by values of other JSON types."""
    folder = tmp_path / "mutations"
    count = 0
    for base in ("lambertian", "hsh1_8bit", "annotations", "tiles"):
        document = build_cases.example_document(base)
        for number, path in enumerate(_pointers(document)):
            if path and path[-1] == "uri" and len(path) >= 3 and path[0] in ("images", "buffers") and number % 5:
                continue  # every fifth data URI replaced is enough; each one costs a copy of the whole case
            for offset in (0, 7):
                replacement = REPLACEMENTS[(number + offset) % len(REPLACEMENTS)]
                mutated = _set(copy.deepcopy(document), path, replacement)
                text = json.dumps(mutated).replace('"HUGE"', HUGE_DIGITS)
                write(folder, f"{base}-{count}.gltf", None, text)
                count += 1
    status, reports, usage = run(folder, "--format", "json", "--max-issues", "50")
    assert len(reports) == count > 1000 and status in (0, 1)
    for report in reports:
        no_fault(report)
    assert usage["peak"] < PEAK_BYTES and usage["cpu"] / count < 0.1, usage


# --- FIFOs, symlinks, path forms -------------------------------------------------------------------------------

@pytest.mark.parametrize("what", ["image", "buffer", "annotations"])
def test_a_fifo_as_a_resource_is_reported_not_waited_on(tmp_path, what):
    path = example_folder(tmp_path, "annotations")
    document = json.loads(path.read_text())
    target = {"image": document["images"][0]["uri"], "buffer": document["buffers"][0]["uri"],
              "annotations": document["extensions"]["EXT_scml"]["annotations"].get("uri", "annotations.json")}[what]
    document["extensions"]["EXT_scml"]["annotations"]["uri"] = document["extensions"]["EXT_scml"]["annotations"].get("uri", "annotations.json")
    (path.parent / target).unlink(missing_ok=True)
    os.mkfifo(path.parent / target)
    path.write_text(json.dumps(document))
    status, report, usage = run(path, "--format", "json", timeout=60)
    assert status == 1 and "RESOURCE_MISSING" in codes(report) and "not a regular file" in json.dumps(report)
    no_fault(report)
    bounded(usage)


def test_a_fifo_named_gltf_in_a_folder_gets_an_io_error_report(tmp_path):
    folder = tmp_path / "scan"
    folder.mkdir()
    os.mkfifo(folder / "pipe.gltf")
    shutil.copy(EXAMPLES / "lambertian" / "lambertian.gltf", folder / "lambertian.gltf")
    for name in json.loads((folder / "lambertian.gltf").read_text())["buffers"]:
        shutil.copy(EXAMPLES / "lambertian" / name["uri"], folder)
    status, reports, usage = run(folder, "--format", "json", timeout=60)
    assert status == 2 and [r["uri"] for r in reports] == ["lambertian.gltf", "pipe.gltf"]
    assert codes(reports[1])[0] == "IO_ERROR" and "not a regular file" in reports[1]["issues"]["messages"][0]["message"]
    bounded(usage)


@pytest.mark.hostile_uris  # writes URIs that leave the asset on purpose
def test_symlinks_that_escape_or_loop_are_refused(tmp_path):
    path = example_folder(tmp_path, "lambertian")
    outside = tmp_path / "outside.png"
    shutil.copy(path.parent / json.loads(path.read_text())["images"][0]["uri"], outside)
    (path.parent / "escape.png").symlink_to(outside)
    (path.parent / "loop_a.png").symlink_to(path.parent / "loop_b.png")
    (path.parent / "loop_b.png").symlink_to(path.parent / "loop_a.png")
    document = json.loads(path.read_text())
    document["images"][0]["uri"] = "escape.png"
    document["images"][1]["uri"] = "loop_a.png"
    document["images"][2]["uri"] = "nul%00.png"
    document["images"][3]["uri"] = "nul\u0000.png"
    path.write_text(json.dumps(document))
    status, report, usage = run(path, "--format", "json")
    messages = {m["pointer"]: m for m in report["issues"]["messages"]}
    assert messages["/images/0/uri"]["code"] == "URI_OUTSIDE_ASSET"
    assert messages["/images/1/uri"]["code"] == "RESOURCE_MISSING" and "loop" in messages["/images/1/uri"]["message"]
    assert "NUL" in messages["/images/2/uri"]["message"] and "NUL" in messages["/images/3/uri"]["message"]
    no_fault(report)
    bounded(usage)


@pytest.mark.skipif(not shutil.which("node") and os.environ.get("CI") != "true", reason="Node.js is not installed")
@pytest.mark.hostile_uris  # writes URIs that leave the asset on purpose
def test_khronos_never_reads_through_a_symlink_out_of_the_asset(tmp_path):
    path = example_folder(tmp_path, "lambertian")
    document = json.loads(path.read_text())
    outside = tmp_path / "secret.bin"
    shutil.copy(path.parent / document["buffers"][0]["uri"], outside)
    (path.parent / document["buffers"][0]["uri"]).unlink()
    (path.parent / document["buffers"][0]["uri"]).symlink_to(outside)
    status, report, usage = run(path, "--format", "json", "--khronos")
    khronos = [m for m in report["issues"]["messages"] if m["code"].startswith("KHRONOS_")]
    assert any(m["code"] == "KHRONOS_IO_ERROR" and "outside the asset's folder" in m["message"] for m in khronos), khronos
    assert "KHRONOS_UNAVAILABLE" not in codes(report) and "CORE_NOT_CHECKED" not in codes(report)
    assert codes(report).count("URI_OUTSIDE_ASSET") == 1


# --- strict JSON ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("literal, reason", [("NaN", "NaN"), ("Infinity", "Infinity"), ("-Infinity", "Infinity"),
                                             ("1e999", "too large"), ('"\\ud800"', "surrogate")])
def test_json_that_is_not_json_is_invalid(tmp_path, literal, reason):
    text = (EXAMPLES / "lambertian" / "lambertian.gltf").read_text()
    text = text.replace('"translation": [\n        0.0,', f'"translation": [\n        {literal},', 1)
    assert literal in text
    status, report, usage = run(write(tmp_path, "x.gltf", None, text), "--format", "json")
    assert status == 1 and codes(report)[0] == "INVALID_JSON" and reason in report["issues"]["messages"][0]["message"]


def test_a_pattern_does_not_accept_a_trailing_newline(tmp_path):
    document = build_cases.example_document("lambertian")
    document["extensions"]["EXT_scml"]["version"] = "0.1\n"
    status, report, _ = run(write(tmp_path, "x.gltf", document), "--format", "json")
    assert codes(report)[0] == "SCHEMA_PATTERN"


def test_huge_integers_are_values_not_crashes(tmp_path):
    document = build_cases.example_document("annotations")
    document["extras"] = {"serial": "HUGE"}
    status, report, _ = run(write(tmp_path, "extras.gltf", None, json.dumps(document).replace('"HUGE"', HUGE_DIGITS)),
                            "--format", "json")
    assert status == 0 and "INVALID_JSON" not in codes(report)
    document["extensions"]["EXT_scml"]["annotations"]["items"][0]["target"]["source"] = "#/extensions/EXT_scml/views/" + HUGE_DIGITS
    document["materials"][0]["extensions"]["EXT_scml"]["maps"][0]["texture"]["index"] = "HUGE"
    text = json.dumps(document).replace('"HUGE"', HUGE_DIGITS)
    status, report, usage = run(write(tmp_path, "index.gltf", None, text), "--format", "json")
    assert status == 1 and {"ANNOTATION_TARGET", "INDEX_OUT_OF_RANGE"} <= set(codes(report))
    assert "an integer of 5000 digits" in json.dumps(report)
    no_fault(report)


def test_deep_nesting_in_the_file_and_in_folders(tmp_path):
    status, report, _ = run(write(tmp_path, "deep.gltf", None, '{"asset": {"version": "2.0"}, "extras": ' + "[" * 100000 + "]" * 100000 + "}"),
                            "--format", "json")
    assert codes(report)[0] == "INPUT_TOO_LARGE"
    folder = tmp_path / "nested"
    current = str(folder)
    os.mkdir(current)
    for _ in range(1500):  # os.makedirs recurses once per level
        current += "/d"
        os.mkdir(current)
    current = Path(current)
    shutil.copy(tmp_path / "deep.gltf", current / "deep.gltf")
    try:
        status, reports, usage = run(folder, "--format", "json")
    finally:  # pytest's clean-up (shutil.rmtree) recurses once per level too
        os.unlink(current / "deep.gltf")
        path = str(current)
        while len(path) >= len(str(folder)):
            os.rmdir(path)
            path = path.rsplit("/", 1)[0]
    assert status == 1 and reports["uri"] == "deep.gltf"
    bounded(usage)


# --- external annotations ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("first", ["https://example.org/page1", [{"type": "AnnotationPage", "items": []}], 7])
def test_an_annotation_collection_of_any_w3c_form_gives_a_report(tmp_path, first):
    path = example_folder(tmp_path, "annotations")
    document = json.loads(path.read_text())
    document["extensions"]["EXT_scml"]["annotations"] = {"uri": "collection.json"}
    (path.parent / "collection.json").write_text(json.dumps({"type": "AnnotationCollection", "first": first}))
    path.write_text(json.dumps(document))
    status, report, _ = run(path, "--format", "json")
    no_fault(report)
    expected = [] if isinstance(first, list) else ["ANNOTATION_PAGE_EXTERNAL"]
    assert [c for c in codes(report) if c.startswith("ANNOTATION")] == expected + (
        ["ANNOTATION_ID_DUPLICATE"] if "annotationLayers" in json.dumps(document) else [])


# --- super-linear work ---------------------------------------------------------------------------------------------

def test_many_tiles_textures_and_shared_buffers_stay_linear(tmp_path):
    tiles = build_cases.example_document("tiles")
    view = tiles["extensions"]["EXT_scml"]["views"][0]
    view["width"], view["height"] = 20000, 1
    view["tiles"] = [dict(view["tiles"][0], x=i, y=0, width=1, height=1) for i in range(20000)]
    lambertian = build_cases.example_document("lambertian")
    textures = copy.deepcopy(lambertian)
    scml = textures["materials"][0]["extensions"]["EXT_scml"]
    textures["textures"] = [{"source": 0, "sampler": 0}] * 20000
    scml["maps"] = [dict(scml["maps"][0], texture={"index": i}, method=f"m{i}") for i in range(20000)]
    shared = copy.deepcopy(lambertian)
    png = lambertian["images"][0]["uri"]
    length = len(base64.b64decode(png.split(",", 1)[1]))
    shared["buffers"].append({"uri": png.replace("image/png", "application/octet-stream"), "byteLength": length})
    shared["bufferViews"].append({"buffer": 1, "byteLength": length})
    shared["images"] = [{"bufferView": len(shared["bufferViews"]) - 1, "mimeType": "image/png"}] * 5000
    shared["textures"] = [{"source": i, "sampler": 0} for i in range(5000)]
    scml = shared["materials"][0]["extensions"]["EXT_scml"]
    scml["maps"] = [dict(scml["maps"][0], texture={"index": i}, method=f"m{i}") for i in range(5000)]
    for name, document in (("tiles", tiles), ("textures", textures), ("shared", shared)):
        status, report, usage = run(write(tmp_path / name, f"{name}.gltf", document), "--format", "json", "--max-issues", "20")
        no_fault(report)
        assert status in (0, 1) and report["issues"]["numErrors"] == (name == "tiles") * 20
        bounded(usage)


def test_millions_of_schema_errors_are_streamed_up_to_the_cap(tmp_path):
    document = build_cases.example_document("ptm_rgb")
    document["extensions"]["EXT_scml"]["acquisitions"][0]["lights"] = [{"direction": "x"}] * 450000
    status, report, usage = run(write(tmp_path, "errors.gltf", document), "--format", "json")
    assert status == 1 and report["issues"]["numErrors"] == 1000 and set(codes(report)) == {"SCHEMA_TYPE", "CORE_NOT_CHECKED"}
    bounded(usage)


def test_many_lights_are_checked_in_linear_time(tmp_path):
    document = build_cases.example_document("ptm_rgb")
    light = document["extensions"]["EXT_scml"]["acquisitions"][0]["lights"][0]
    document["extensions"]["EXT_scml"]["acquisitions"][0]["lights"] = [dict(light, id=f"l{i}") for i in range(150000)]
    status, report, usage = run(write(tmp_path, "lights.gltf", document), "--format", "json")
    no_fault(report)
    bounded(usage)


# --- memory bombs ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("base", ["rbf_rgb", "bilinear"])
def test_a_billion_components_is_counted_not_enumerated(tmp_path, base):
    document = build_cases.example_document(base)
    document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["components"] = [1000000000]
    status, report, usage = run(write(tmp_path, "bomb.gltf", document), "--format", "json")
    assert status == 1 and ("RBF_COMPONENTS" in codes(report) or "BILINEAR_COMPONENTS" in codes(report))
    no_fault(report)
    bounded(usage)


def _png(width, height, payload=b"\0" * 100, colour_type=2):
    chunk = lambda tag, data: struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(payload)) + chunk(b"IEND", b""))


def _jpeg_declaring(width, height):
    from PIL import Image
    buffer = io.BytesIO()
    Image.new("RGB", (16, 16)).save(buffer, "JPEG")
    data = bytearray(buffer.getvalue())
    at = data.index(b"\xff\xc0")
    data[at + 5:at + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def test_deep_mode_refuses_decompression_bombs_within_budget(tmp_path):
    path = example_folder(tmp_path, "lambertian")
    document = json.loads(path.read_text())
    (path.parent / document["images"][1]["uri"]).write_bytes(_png(100000, 100000, zlib.compress(b"\0" * 400000)))
    (path.parent / "bomb.jpg").write_bytes(_jpeg_declaring(13000, 13000))
    document["images"][0] = {"uri": "bomb.jpg"}
    path.write_text(json.dumps(document))
    status, report, usage = run(path, "--format", "json", "--deep")
    assert status == 1 and "INPUT_TOO_LARGE" in codes(report)
    no_fault(report)
    bounded(usage)


def test_deep_mode_with_a_wrong_offset_length_and_a_truncated_plane(tmp_path):
    path = example_folder(tmp_path, "lambertian")
    document = json.loads(path.read_text())
    document["materials"][0]["extensions"]["EXT_scml"]["maps"][1]["offset"] = [-1.0, -1.0]
    image = path.parent / document["images"][2]["uri"]
    image.write_bytes(image.read_bytes()[:-20])
    path.write_text(json.dumps(document))
    status, report, usage = run(path, "--format", "json", "--deep")
    assert "MAP_ARRAY_LENGTH" in codes(report) and "IMAGE_UNREADABLE" in codes(report)
    status, default, _ = run(path, "--format", "json")
    assert any(m["code"] == "IMAGE_UNREADABLE" and "truncated" in m["message"] for m in default["issues"]["messages"])
    no_fault(report)
    bounded(usage)


@pytest.mark.slow
def test_deep_mode_decodes_a_valid_8192_view_within_the_memory_budget(tmp_path):
    from PIL import Image
    path = example_folder(tmp_path, "lambertian")
    document = json.loads(path.read_text())
    size = 8192
    view = document["extensions"]["EXT_scml"]["views"][0]
    view["width"] = view["height"] = size
    normal = Image.new("RGB", (size, size), (128, 128, 255))
    normal.save(path.parent / document["images"][1]["uri"], compress_level=1)
    path.write_text(json.dumps(document))
    status, report, usage = run(path, "--format", "json", "--deep", "--only", "NORMAL_NOT_UNIT", "--only", "INPUT_TOO_LARGE",
                                "--only", "IMAGE_UNREADABLE", "--only", "NORMAL_BELOW_HORIZON", timeout=300)
    assert report["issues"]["messages"] == [] and usage["peak"] < PEAK_BYTES, (report["issues"]["messages"], usage)


# --- false alarms ------------------------------------------------------------------------------------------------

def test_a_jpeg_with_large_app_segments_and_2x2_sampling_everywhere(tmp_path):
    from scml_validator.images import image_header
    from PIL import Image
    buffer = io.BytesIO()
    Image.new("RGB", (8, 4)).save(buffer, "JPEG", subsampling=0)
    data = buffer.getvalue()
    app = b"\xff\xe1" + struct.pack(">H", 65535) + b"\0" * 65533
    large = data[:2] + app * 6 + data[2:]  # 384 KiB of APP1 before the frame header
    header = image_header(io.BytesIO(large), len(large))
    assert (header["width"], header["height"], header["subsampled"], header["problem"]) == (8, 4, False, None)
    at = large.index(b"\xff\xc0")
    all_2x2 = bytearray(large)
    for component in range(3):
        all_2x2[at + 11 + 3 * component] = 0x22
    assert image_header(io.BytesIO(bytes(all_2x2)), len(all_2x2))["subsampled"] is False
    assert image_header(io.BytesIO(bytes(all_2x2)), len(all_2x2))["sampling"] == "4:4:4"
    for component in (1, 2):
        all_2x2[at + 11 + 3 * component] = 0x11
    assert image_header(io.BytesIO(bytes(all_2x2)), len(all_2x2))["subsampled"] is True
    # the sampling a plane may have (SCML-QUANT-14) is named; any other is spelt out as its factors
    for luma, named in ((0x22, "4:2:0"), (0x21, "4:2:2"), (0x41, "4x1,1x1,1x1"), (0x12, "1x2,1x1,1x1")):
        all_2x2[at + 11] = luma
        assert image_header(io.BytesIO(bytes(all_2x2)), len(all_2x2))["sampling"] == named
    all_2x2[at + 11], all_2x2[at + 17] = 0x22, 0x21  # Cr sampled unlike Cb
    assert image_header(io.BytesIO(bytes(all_2x2)), len(all_2x2))["sampling"] == "2x2,1x1,2x1"


def test_a_colour_chunk_past_the_first_256_kib_is_found(tmp_path):
    from scml_validator.images import image_header
    png = _png(8, 4)
    text = struct.pack(">I", 300000) + b"tEXt" + b"k\0" + b"x" * 299998 + b"\0\0\0\0"
    gama = struct.pack(">I", 4) + b"gAMA" + struct.pack(">I", 45455) + b"\0\0\0\0"
    data = png[:33] + text + gama + png[33:]
    assert image_header(io.BytesIO(data), len(data))["colourChunks"] == ["gAMA"]


def test_a_glb_without_its_bin_chunk_is_invalid(tmp_path):
    document = build_cases.example_document("lambertian")
    document["buffers"] = [{"byteLength": 204}]
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    glb = b"glTF" + struct.pack("<II", 2, 20 + len(text)) + struct.pack("<II", len(text), 0x4E4F534A) + text
    path = tmp_path / "nobin.glb"
    path.write_bytes(glb)
    status, report, _ = run(path, "--format", "json")
    assert status == 1 and any(m["code"] == "GLB_INVALID" and m["pointer"] == "/buffers/0" for m in report["issues"]["messages"])


# --- the command line --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("arguments", [["--max-issues", "-1"], ["--severity", "IO_ERROR=7"], ["--severity", "IO_ERROR"],
                                       ["--ignore", "NOT_A_CODE"], ["--format", "xml"], ["--config", "missing.json"]])
def test_usage_errors_exit_2_with_one_line(tmp_path, arguments):
    status, output, _ = run(EXAMPLES / "lambertian" / "lambertian.gltf", *arguments)
    assert status == 2


@pytest.mark.parametrize("config", [{"maxIssues": "5"}, {"severityOverrides": {"IO_ERROR": "high"}}, {"ignoredIssues": "IO_ERROR"}, []])
def test_config_values_are_checked(tmp_path, config):
    (tmp_path / "config.json").write_text(json.dumps(config))
    status, _, _ = run(EXAMPLES / "lambertian" / "lambertian.gltf", "--config", tmp_path / "config.json")
    assert status == 2


def test_reports_of_files_with_one_name_do_not_overwrite_each_other(tmp_path):
    for name in ("a", "b"):
        shutil.copytree(EXAMPLES / "lambertian", tmp_path / name)
    status, _, _ = run(tmp_path / "a" / "lambertian.gltf", tmp_path / "b" / "lambertian.gltf", "-o", tmp_path / "out")
    assert status == 0 and sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "lambertian.gltf-2.report.json", "lambertian.gltf.report.json"]
    status, _, _ = run(tmp_path, "-o", tmp_path / "out2")
    assert sorted(p.name for p in (tmp_path / "out2").iterdir()) == ["a__lambertian.gltf.report.json", "b__lambertian.gltf.report.json"]


def test_khronos_codes_can_be_ignored_and_core_checks_are_announced(tmp_path):
    status, report, _ = run(EXAMPLES / "lambertian" / "lambertian.gltf", "--format", "json", "--ignore", "KHRONOS_UNSUPPORTED_EXTENSION")
    assert status == 0 and codes(report) == ["CORE_NOT_CHECKED"] and "--khronos" in report["issues"]["messages"][0]["message"]


def test_one_faulty_file_does_not_end_a_folder_run(tmp_path, monkeypatch, capsys):
    from scml_validator import cli
    for name in ("a", "b"):
        shutil.copytree(EXAMPLES / "lambertian", tmp_path / name)
    real = cli.validate_file

    def faulty(path, options):
        if "a" in Path(path).parent.name:
            raise RuntimeError("a defect of the validator")
        return real(path, options)

    monkeypatch.setattr(cli, "validate_file", faulty)
    assert cli.main([str(tmp_path), "--format", "json"]) == 1
    reports = json.loads(capsys.readouterr().out)
    assert codes(reports[0]) == ["VALIDATOR_FAULT"] and reports[1]["issues"]["numErrors"] == 0


def test_human_output_of_a_name_that_is_not_text(tmp_path):
    folder = tmp_path / "names"
    shutil.copytree(EXAMPLES / "lambertian", folder)
    os.rename(folder / "lambertian.gltf", os.fsencode(folder) + b"/\xff\xfe.gltf")
    status, output, usage = run(folder)
    assert status == 0 and "0 errors" in output


# --- a read that never returns (a stalled network file system) ---------------------------------------------------

STALLING_VALIDATOR = """
import sys, threading
import scml_validator.resources as resources
def stalled(path):
    threading.Event().wait()  # the read of a file on a file system that stopped answering
resources._open_regular = stalled
from scml_validator.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("timeout", ["1", "0.5"])
def test_a_stalled_read_ends_in_a_timeout_report_and_the_run_goes_on(tmp_path, timeout):
    stalled = example_folder(tmp_path, "ptm_rgb")
    readable = tmp_path / "inline.gltf"
    readable.write_text(json.dumps({"asset": {"version": "2.0"}}))
    assert any(not b.get("uri", "data:").startswith("data:") for b in json.loads(stalled.read_text()).get("buffers", [])), \
        "the example must read an external file for the read to stall"
    started = __import__("time").monotonic()
    result = subprocess.run([sys.executable, "-c", STALLING_VALIDATOR, str(stalled), str(readable), "--format", "json",
                             "--timeout", timeout], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    elapsed = __import__("time").monotonic() - started
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert result.returncode == 2, (result.returncode, result.stderr)
    first, second = json.loads(result.stdout)
    assert codes(first) == ["VALIDATION_TIMEOUT"], first
    assert "VALIDATION_TIMEOUT" not in codes(second)
    assert elapsed < 30, elapsed


def test_without_a_timeout_the_stalled_read_would_block(tmp_path):
    """The stall is real: with no limit the same run is still waiting when the test gives up on it."""
    stalled = example_folder(tmp_path, "ptm_rgb")
    with pytest.raises(subprocess.TimeoutExpired):
        subprocess.run([sys.executable, "-c", STALLING_VALIDATOR, str(stalled), "--timeout", "0"],
                       capture_output=True, timeout=8, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "soon"])
def test_a_wrong_timeout_is_a_usage_error(tmp_path, value):
    status, output, _ = run(example_folder(tmp_path, "ptm_rgb"), "--timeout", value)
    assert status == 2 and not output, output  # one line on stderr, no report
