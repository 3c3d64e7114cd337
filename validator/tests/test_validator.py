"""The validator: valid files pass, each defect is reported exactly, hostile input never crashes it."""
import json
import shutil
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scml_validator import Options, validate_file
from scml_validator.cli import main
from scml_validator.registry import BY_CODE, ISSUES

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
CASES = json.loads((ROOT / "conformance" / "file_cases.json").read_text())["cases"]


def errors(report):
    return [m for m in report["issues"]["messages"] if m["severity"] == 0]


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*/*.gltf")), ids=lambda p: p.stem)
def test_every_example_is_valid_without_warnings(path):
    report = validate_file(path)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    assert report["info"]["views"] and report["mimeType"] == "model/gltf+json"


def make_case(case, tmp_path):
    """The case's file, built by the conformance suite's own builder (one implementation of the edits)."""
    sys.path.insert(0, str(ROOT / "conformance" / "tools"))
    import build_cases
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / f"{case['base']}.gltf"
    path.write_text(json.dumps(build_cases.apply(build_cases.example_document(case["base"]), case)))
    return path


@pytest.mark.parametrize("case", CASES, ids=lambda c: c["name"])
@pytest.mark.hostile_uris
def test_each_defect_is_reported_exactly(case, tmp_path):
    report = validate_file(make_case(case, tmp_path))
    messages = report["issues"]["messages"]
    severity = case.get("severity", 0)
    assert any(m["code"] == case["code"] and m["pointer"] == case["pointer"] and m["severity"] == severity
               for m in messages), messages
    allowed = {case["code"], *case.get("also", [])}
    assert {m["code"] for m in errors(report)} <= allowed, messages


def test_every_issue_code_cites_requirements_that_exist():
    ids = {r["id"] for r in json.loads((ROOT / "spec" / "requirements.json").read_text())["requirements"]}
    for issue in ISSUES:
        assert issue.requirements and set(issue.requirements) <= ids, issue.code


def test_options_ignore_only_severity_and_max_issues(tmp_path):
    path = make_case(CASES[0], tmp_path)
    ignored = validate_file(path, Options(ignored=frozenset({"EXTENSION_REQUIRED"})))["issues"]["messages"]
    assert [m["code"] for m in ignored] == ["CORE_NOT_CHECKED"]
    overridden = validate_file(path, Options(severity_overrides={"EXTENSION_REQUIRED": 1}))
    assert overridden["issues"]["numErrors"] == 0 and overridden["issues"]["numWarnings"] == 1
    light = make_case(CASES[6], tmp_path / "b")
    assert validate_file(light, Options(only=frozenset({"LIGHT_NOT_UNIT"})))["issues"]["numErrors"] == 1
    limited = validate_file(make_case(CASES[9], tmp_path / "c"), Options(max_issues=1))
    assert len(limited["issues"]["messages"]) == 1 and limited["issues"]["truncated"]


def test_cli_exit_codes_and_json(tmp_path, capsys):
    assert main([str(EXAMPLES / "lambertian" / "lambertian.gltf")]) == 0
    assert "0 errors, 0 warnings" in capsys.readouterr().out
    bad = make_case(CASES[0], tmp_path)
    assert main([str(bad), "--format", "json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["issues"]["numErrors"] == 1 and report["issues"]["messages"][0]["code"] == "EXTENSION_REQUIRED"
    assert main([str(tmp_path / "nothing.glb")]) == 2
    assert main([str(EXAMPLES), "-o", str(tmp_path / "reports")]) == 0
    assert len(list((tmp_path / "reports").glob("*.report.json"))) == len(list(EXAMPLES.glob("*/*.gltf")))


def mutations():
    base = (EXAMPLES / "hsh2_16bit" / "hsh2_16bit.gltf").read_bytes()
    return st.one_of(
        st.integers(0, len(base)).map(lambda n: base[:n]),
        st.lists(st.tuples(st.integers(0, len(base) - 1), st.integers(0, 255)), min_size=1, max_size=20).map(
            lambda flips: bytes(b if i not in dict(flips) else dict(flips)[i] for i, b in enumerate(base))),
        st.recursive(st.none() | st.booleans() | st.integers(-10, 10**12) | st.floats(allow_nan=False) | st.text(max_size=5),
                     lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
                     max_leaves=30).map(lambda value: json.dumps(_graft(json.loads(base), value)).encode()),
    )


def _graft(document, value):
    document["extensions"]["EXT_scml"]["views"][0]["material"] = value if not isinstance(value, dict) else 0
    document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][0] = value
    return document


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutations())
def test_hostile_input_never_crashes(tmp_path, data):
    folder = tmp_path / "fuzz"
    if not folder.exists():
        shutil.copytree(EXAMPLES / "hsh2_16bit", folder)
    path = folder / "fuzz.gltf"
    path.write_bytes(data)
    report = validate_file(path)
    assert isinstance(report["issues"]["numErrors"], int)
    assert all(m["code"] in BY_CODE for m in report["issues"]["messages"])
    assert "VALIDATOR_FAULT" not in {m["code"] for m in report["issues"]["messages"]}


@pytest.mark.parametrize("payload", [b"", b"glTF", b"glTF\x02\x00\x00\x00\xff\xff\xff\xff", b"[]", b'{"asset":', b"\xff\xfe"])
def test_garbage_and_truncated_glb_give_reports(tmp_path, payload):
    path = tmp_path / "x.glb"
    path.write_bytes(payload)
    report = validate_file(path)
    assert report["issues"]["numErrors"] >= 1


def test_deep_nesting_is_refused_quickly(tmp_path):
    path = tmp_path / "deep.gltf"
    path.write_text('{"asset":{"version":"2.0"},"extras":' + "[" * 5000 + "]" * 5000 + "}")
    report = validate_file(path)
    assert report["issues"]["messages"][0]["code"] in ("INPUT_TOO_LARGE", "INVALID_JSON")


def test_the_validator_never_imports_the_reference_package():
    for path in (ROOT / "validator" / "scml_validator").rglob("*.py"):
        text = path.read_text()
        assert "import scml\n" not in text and "from scml." not in text and "from scml import" not in text, path


def test_every_checkable_requirement_has_an_issue_code():
    requirements = {r["id"] for r in json.loads((ROOT / "spec" / "requirements.json").read_text())["requirements"]}
    exempt = json.loads((ROOT / "validator" / "requirement_coverage.json").read_text())["notCheckedByValidator"]
    cited = {r for issue in ISSUES for r in issue.requirements}
    assert set(exempt) <= requirements, set(exempt) - requirements
    assert not cited & set(exempt), f"listed as not checkable but cited: {cited & set(exempt)}"
    assert requirements - cited - set(exempt) == set(), f"checkable requirements without an issue code: {requirements - cited - set(exempt)}"
    assert all(reason.strip() for reason in exempt.values())


def test_issues_md_and_docs_page_are_fresh():
    from scml_validator.docs import TARGETS, render
    for path, link in TARGETS.items():
        assert path.read_text(encoding="utf-8") == render(link), f"{path} is stale: run python -m scml_validator.docs"


def test_khronos_messages_are_merged_with_a_prefix(tmp_path):
    from scml_validator.khronos import merge_khronos
    broken = make_case({"name": "x", "base": "lambertian", "delete": ["/meshes/0/primitives/0/attributes/TANGENT"]}, tmp_path)
    report = merge_khronos(validate_file(broken), broken)
    codes = {m["code"] for m in report["issues"]["messages"]}
    assert "KHRONOS_UNSUPPORTED_EXTENSION" in codes and report["khronos"]["validatorVersion"]
    assert any(c.startswith("KHRONOS_") and c != "KHRONOS_UNSUPPORTED_EXTENSION" for c in codes)


def test_without_node_the_report_says_so(monkeypatch):
    import scml_validator.khronos as khronos
    monkeypatch.setattr(khronos.shutil, "which", lambda name: None)
    report = khronos.merge_khronos(validate_file(EXAMPLES / "lambertian" / "lambertian.gltf"), EXAMPLES / "lambertian" / "lambertian.gltf")
    assert report["issues"]["numErrors"] == 0
    assert report["issues"]["messages"][-1]["code"] == "KHRONOS_UNAVAILABLE" and "Node.js" in report["issues"]["messages"][-1]["message"]


def test_deep_mode_finds_non_unit_normals(tmp_path):
    import numpy as np
    from PIL import Image
    folder = tmp_path / "lambertian"
    shutil.copytree(EXAMPLES / "lambertian", folder)
    normal_image = json.loads((folder / "lambertian.gltf").read_text())["images"][1]["uri"]
    Image.fromarray(np.full((4, 8, 3), 250, np.uint8)).save(folder / normal_image)  # (0.96, 0.96, 0.96): length 1.66
    assert validate_file(folder / "lambertian.gltf")["issues"]["numWarnings"] == 0
    deep = validate_file(folder / "lambertian.gltf", Options(deep=True))
    assert any(m["code"] == "NORMAL_NOT_UNIT" for m in deep["issues"]["messages"])
    assert not any(m["code"] == "NORMAL_BELOW_HORIZON" for m in deep["issues"]["messages"])


def test_deep_mode_finds_normals_facing_away(tmp_path):
    import numpy as np
    from PIL import Image
    folder = tmp_path / "lambertian"
    shutil.copytree(EXAMPLES / "lambertian", folder)
    normal_image = json.loads((folder / "lambertian.gltf").read_text())["images"][1]["uri"]
    Image.fromarray(np.full((4, 8, 3), (128, 128, 0), np.uint8)).save(folder / normal_image)  # (0, 0, -1): unit, below
    deep = validate_file(folder / "lambertian.gltf", Options(deep=True))
    found = [m for m in deep["issues"]["messages"] if m["code"] == "NORMAL_BELOW_HORIZON"]
    assert found and found[0]["severity"] == 0 and found[0]["pointer"].endswith("/maps/1/texture")
    assert not any(m["code"] == "NORMAL_NOT_UNIT" for m in deep["issues"]["messages"])


def test_a_decompression_bomb_header_is_refused_without_decoding(tmp_path):
    import struct as st
    import zlib
    folder = tmp_path / "lambertian"
    shutil.copytree(EXAMPLES / "lambertian", folder)
    normal_image = json.loads((folder / "lambertian.gltf").read_text())["images"][1]["uri"]
    ihdr = st.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
    chunk = lambda tag, data: st.pack(">I", len(data)) + tag + data + st.pack(">I", zlib.crc32(tag + data))
    (folder / normal_image).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))
    report = validate_file(folder / "lambertian.gltf", Options(deep=True))
    codes = {m["code"] for m in report["issues"]["messages"]}
    assert "IMAGE_SIZE_MISMATCH" in codes and "INPUT_TOO_LARGE" in codes


GOLDEN = Path(__file__).parent / "golden"


@pytest.mark.parametrize("case", sorted(GOLDEN.glob("*.gltf")), ids=lambda p: p.stem)
def test_golden_report_matches_whole(case):
    expected = json.loads(case.with_suffix(".report.json").read_text())
    report = validate_file(case)
    report.pop("validatorVersion")
    assert report == expected


def test_golden_inputs_are_what_the_generator_writes():
    import make_golden
    names = [*make_golden.all_cases(), *make_golden.defect_cases()]
    assert {p.stem for p in GOLDEN.glob("*.gltf")} == set(names)
    for name in names:
        assert (GOLDEN / f"{name}.gltf").read_text() == json.dumps(make_golden.build_document(name), indent=1) + "\n", name


def test_every_semantic_issue_code_has_a_golden_case():
    from scml_validator.registry import ISSUES
    reported = set()
    for report in GOLDEN.glob("*.report.json"):
        reported |= {m["code"] for m in json.loads(report.read_text())["issues"]["messages"]}
    semantic = {issue.code for issue in ISSUES if issue.group in ("Semantic", "Link", "Data", "Structure")}
    # Codes that need inputs a self-contained golden file cannot hold (deep-mode pixels, an external annotation file)
    # are proved by the unit tests of test_validator.py and test_hardening.py.
    exempt = {"NORMAL_NOT_UNIT", "NORMAL_BELOW_HORIZON", "ANNOTATION_PAGE_EXTERNAL",
              "SOURCE_HASH_MISMATCH",  # SOURCE_HASH_MISMATCH: test_source_records.py
              # a pyramid's tiles are files beside the .gltf, which a self-contained golden file cannot hold:
              # validator/tests/test_pyramid.py provokes each of these codes on copies of the pyramid example
              "PYRAMID_BASE_SIZE", "PYRAMID_URI", "PYRAMID_TILE_MISSING", "PYRAMID_TILE_SIZE", "PYRAMID_TILE_FORMAT",
              "PYRAMID_LEVEL_MISMATCH", "PYRAMID_OVERLAP_MISMATCH"}
    assert semantic - exempt <= reported, sorted(semantic - exempt - reported)


HOSTILE_URIS = ["../../../etc/passwd", "/etc/passwd", "file:///etc/passwd", "http://127.0.0.1:1/x.png", "//host/share/x.png",
                "data:;base64,@@@", "data:image/png;base64," + "A" * 5000, "%2e%2e/%2e%2e/x.png", "x" * 5000, "C:\\\\Windows\\\\x.png"]


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(st.sampled_from(HOSTILE_URIS), min_size=1, max_size=4), st.permutations(list(range(6))), st.integers(0, 5))
def test_hostile_uris_and_swapped_indices_never_crash_or_escape(tmp_path, uris, permutation, which):
    folder = tmp_path / "hostile"
    if not folder.exists():
        shutil.copytree(EXAMPLES / "lambertian", folder)
    document = json.loads((EXAMPLES / "lambertian" / "lambertian.gltf").read_text())
    for index, uri in enumerate(uris):
        document["images"][index % len(document["images"])]["uri"] = uri
    document["textures"] = [document["textures"][i % len(document["textures"])] for i in permutation]
    document["materials"][0]["extensions"]["EXT_scml"]["maps"][which % 4]["texture"]["index"] = permutation[which]
    path = folder / "hostile.gltf"
    path.write_text(json.dumps(document))
    opened = []
    real_read, real_open = Path.read_bytes, Path.open

    def read_bytes(self):
        opened.append(self.resolve())
        return real_read(self)

    def open_(self, *args, **kwargs):
        opened.append(self.resolve())
        return real_open(self, *args, **kwargs)

    from unittest import mock
    from scml_validator import schema_registry
    schema_registry.registry()  # the schemas are read once, before the file under test
    with mock.patch.object(Path, "read_bytes", read_bytes), mock.patch.object(Path, "open", open_):
        report = validate_file(path)
    assert {m["code"] for m in report["issues"]["messages"]} <= set(BY_CODE)
    assert all(p.is_relative_to(folder.resolve()) for p in opened), [str(p) for p in opened if not p.is_relative_to(folder.resolve())]


def test_configuration_file_has_the_khronos_semantics(tmp_path, capsys):
    bad = make_case(CASES[0], tmp_path)
    config = tmp_path / "config.json"
    config.write_text(json.dumps({"severityOverrides": {"EXTENSION_REQUIRED": 1}, "maxIssues": 5}))
    assert main([str(bad), "--config", str(config)]) == 0  # the only error became a warning
    assert "1 warnings" in capsys.readouterr().out
    config.write_text(json.dumps({"ignoredIssues": ["EXTENSION_REQUIRED"]}))
    assert main([str(bad), "--config", str(config)]) == 0
    config.write_text(json.dumps({"ignoredIssues": ["NOT_A_CODE"]}))
    assert main([str(bad), "--config", str(config)]) == 2
    assert "unknown issue code 'NOT_A_CODE'" in capsys.readouterr().err


@pytest.mark.parametrize("subsampling, named", [(2, "4:2:0"), (1, "4:2:2")])
def test_a_jfif_plane_subsampled_4_2_0_or_4_2_2_is_valid_and_other_factors_are_not(tmp_path, subsampling, named):
    """SCML-QUANT-14: a carried JFIF plane may be 4:2:2 or 4:2:0; a 4:1:1 header of the same plane is refused."""
    import base64
    import io

    import numpy as np
    from PIL import Image
    document = json.loads((EXAMPLES / "hsh1_8bit" / "hsh1_8bit.gltf").read_text())
    folder = tmp_path / "case"
    shutil.copytree(EXAMPLES / "hsh1_8bit", folder)
    plane_image = document["textures"][document["materials"][0]["extensions"]["EXT_scml"]["models"][0]["planes"][0]
                                       ["texture"]["index"]]["source"]
    with Image.open(folder / document["images"][plane_image]["uri"]) as image:
        texels = np.asarray(image.convert("RGB"))
    buffer = io.BytesIO()
    Image.fromarray(texels).save(buffer, format="JPEG", quality=95, subsampling=subsampling)
    data = buffer.getvalue()
    with Image.open(io.BytesIO(data)) as image:
        assert [layer[1:3] for layer in image.layer][0] == ((2, 2) if named == "4:2:0" else (2, 1))
    document["images"][plane_image] = {"uri": "data:image/jpeg;base64," + base64.b64encode(data).decode()}
    # carried from a legacy source: the import step SCML-QUANT-14 asks for (without it, a warning: the next check)
    fitted = list(document["extensions"]["EXT_scml"]["processing"])
    document["extensions"]["EXT_scml"]["processing"] = fitted + [
        {"software": "test", "operation": "import", "source": "plane_0.jpg (Relight)", "parameters": {"planes": 1}}]
    path = folder / "hsh1_8bit.gltf"
    path.write_text(json.dumps(document))
    report = validate_file(path)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    document["extensions"]["EXT_scml"]["processing"] = fitted
    path.write_text(json.dumps(document))
    messages = validate_file(path)["issues"]["messages"]
    assert [(m["code"], m["severity"]) for m in messages if m["severity"] < 2] == [("JPEG_SUBSAMPLED_NOT_IMPORTED", 1)]
    at = data.index(b"\xff\xc0") if b"\xff\xc0" in data else data.index(b"\xff\xc2")
    four_one_one = bytearray(data)
    four_one_one[at + 11] = 0x41
    document["images"][plane_image] = {"uri": "data:image/jpeg;base64," + base64.b64encode(bytes(four_one_one)).decode()}
    path.write_text(json.dumps(document))
    messages = validate_file(path)["issues"]["messages"]
    assert [m["code"] for m in errors({"issues": {"messages": messages}})] == ["IMAGE_FORMAT"], messages
    assert "4x1,1x1,1x1" in messages[0]["message"]
