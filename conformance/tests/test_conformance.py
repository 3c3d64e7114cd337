"""The conformance suite: valid manifest, fresh cases, and it passes the right implementations and fails every wrong one."""
import functools
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator

from scml_conformance import runner
from scml_conformance.decoder import Decoder
from scml_conformance.mutants import DECODER_MUTANTS, drop_code

SUITE = Path(__file__).resolve().parents[1]
ROOT = SUITE.parent
BIN = Path(sys.executable).parent
MANIFEST = json.loads((SUITE / "manifest.json").read_text())
REQUIREMENTS = [r["id"] for r in json.loads((ROOT / "spec" / "requirements.json").read_text())["requirements"]]
UNTESTABLE = json.loads((SUITE / "untestable.json").read_text())
sys.path.insert(0, str(SUITE / "tools"))
VALIDATOR = f"{BIN / 'scml-validate'} --format json {{file}}"
DEEP_VALIDATOR = f"{BIN / 'scml-validate'} --deep --format json {{file}}"
DECODER = f"{BIN / 'scml'} relight {{file}} --light={{light}} --level={{level}} --region={{region}} --raw --bits 16 -o {{out}}"
DECODER_CASES = [case for case in MANIFEST["cases"] if case["kind"] == "decoder"]
FILE_CASES = [case for case in MANIFEST["cases"] if case["kind"] == "file"]
DEFAULT_MODE_CASES = [case for case in FILE_CASES if not case.get("deep")]
DEEP_CASES = [case for case in FILE_CASES if case.get("deep")]
CASE_TREES = ("files", "decoder")


def case_files(root: Path) -> dict[str, bytes]:
    """Every file of the suite's case trees (files/, decoder/) by path relative to ``root``."""
    return {str(path.relative_to(root)): path.read_bytes() for tree in CASE_TREES for path in sorted((root / tree).rglob("*"))
            if path.is_file()}


@functools.cache
def decoder_results() -> dict:
    """Wrong decoder -> the cases it fails, computed once for the tests of this module."""
    return runner.decoder_mutant_results(MANIFEST)


def test_manifest_follows_its_schema():
    schema = json.loads((SUITE / "manifest.schema.json").read_text())
    Draft202012Validator.check_schema(schema)
    errors = list(Draft202012Validator(schema).iter_errors(MANIFEST))
    assert not errors, [e.message for e in errors]
    ids = [case["id"] for case in MANIFEST["cases"]]
    assert len(ids) == len(set(ids))


@pytest.mark.hostile_uris  # the invalid cases include URIs outside the asset
def test_committed_cases_are_what_the_builder_writes(tmp_path):
    import build_cases
    manifest = build_cases.build(tmp_path)
    assert build_cases.render(manifest) == (SUITE / "manifest.json").read_text()
    built, committed = case_files(tmp_path), case_files(SUITE)
    assert sorted(set(built) - set(committed)) == [], "files the builder writes that are not committed"
    assert sorted(set(committed) - set(built)) == [], "committed files the builder no longer writes"
    stale = [relative for relative in built if built[relative] != committed[relative]]
    assert not stale, f"stale case files: {stale[:10]}"


def test_folder_cases_stay_small_and_every_case_kind_is_present():
    """Folder cases (a .gltf beside its files, a .glb), deep-mode cases and pyramid level cases exist, each small."""
    folders = {Path(case["path"]).parent for case in MANIFEST["cases"] if Path(case["path"]).parent.name == Path(case["path"]).stem}
    assert len(folders) >= 20
    for folder in folders:
        size = sum(path.stat().st_size for path in (SUITE / folder).rglob("*") if path.is_file())
        assert size < 400_000, f"{folder} holds {size} bytes"
    assert any(case["path"].endswith(".glb") and case["valid"] for case in FILE_CASES)
    assert any(case["path"].endswith(".glb") and not case["valid"] for case in FILE_CASES)
    assert len(DEEP_CASES) >= 8 and any(case["valid"] for case in DEEP_CASES)
    assert len([case for case in DECODER_CASES if "level" in case]) >= 3


def run_suite(*arguments, timeout=900):
    return subprocess.run([str(BIN / "scml-conformance"), *arguments], capture_output=True, text=True, timeout=timeout)


def test_our_validator_passes_every_required_file_case(tmp_path):
    junit = tmp_path / "junit.xml"
    result = run_suite("--validator", VALIDATOR, "--validator-deep", DEEP_VALIDATOR, "--junit", str(junit))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    required = sum(1 for case in FILE_CASES if case["required"])
    assert f"{required} passed, 0 failed" in result.stdout
    assert f"{len(DECODER_CASES)} decoder cases skipped: no --decoder" in result.stdout
    assert "<testsuite" in junit.read_text()


def test_deep_cases_need_the_deep_template_and_fail_in_default_mode(tmp_path):
    """Without --validator-deep the deep cases are skipped and said so; the default mode misses their defects."""
    deep_required = [case for case in DEEP_CASES if case["required"]]
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps({**MANIFEST, "cases": deep_required}))
    skipped = run_suite("--manifest", str(manifest), "--validator", VALIDATOR)
    assert f"{len(deep_required)} deep file cases skipped: no --validator-deep" in skipped.stdout, skipped.stdout
    shallow = run_suite("--manifest", str(manifest), "--validator-deep", VALIDATOR)
    invalid = [case for case in deep_required if not case["valid"]]
    assert shallow.returncode == 1 and all(f"FAIL  {case['id']}" in shallow.stdout for case in invalid), shallow.stdout


def test_the_reference_decoder_passes_every_decoder_case():
    result = run_suite("--decoder", DECODER)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert f"{len(DECODER_CASES)} passed, 0 failed" in result.stdout
    assert f"{sum(1 for case in DEFAULT_MODE_CASES if case['required'])} file cases skipped: no --validator\n" in result.stdout
    assert f"{sum(1 for case in DEEP_CASES if case['required'])} deep file cases skipped: no --validator-deep" in result.stdout


def test_the_optional_cases_pass_too(tmp_path):
    optional = [case for case in MANIFEST["cases"] if not case["required"]]
    assert optional
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps({**MANIFEST, "cases": optional}))
    result = run_suite("--manifest", str(manifest), "--validator", VALIDATOR, "--validator-deep", DEEP_VALIDATOR, "--optional")
    assert result.returncode == 0 and f"{len(optional)} passed, 0 failed" in result.stdout, result.stdout[-2000:]
    without = run_suite("--manifest", str(manifest), "--validator", VALIDATOR, "--validator-deep", DEEP_VALIDATOR)
    assert f"{len(optional)} optional cases skipped: no --optional" in without.stdout, without.stdout


def test_the_suites_own_decoder_passes_every_decoder_case_exactly():
    decoder = Decoder()
    for case in DECODER_CASES:
        passed, detail = runner.judge_decoder_in_process(case, decoder.evaluate)
        assert passed and detail.startswith("max error 0.00e+00"), (case["id"], detail)


def test_there_are_wrong_decoders_for_every_listed_mistake():
    assert len(DECODER_MUTANTS) >= 30
    for item in DECODER_MUTANTS.values():
        assert item.requirements and set(item.requirements) <= set(REQUIREMENTS), item.name
        assert item.mistake.strip()
        assert item.decoder is not Decoder and issubclass(item.decoder, Decoder)


def test_every_wrong_decoder_fails_at_least_one_case():
    results = decoder_results()
    escaped = sorted(name for name, cases in results.items() if not cases)
    assert not escaped, f"wrong decoders that pass the whole suite: {escaped}"


def _run_all_file_cases_once():
    """The real validator's messages for every file case, from one validator process per mode (its list-of-reports form)."""
    by_case = {}
    for cases, mode in ((DEFAULT_MODE_CASES, []), (DEEP_CASES, ["--deep"])):
        paths = [str(SUITE / case["path"]) for case in cases]
        result = subprocess.run([str(BIN / "scml-validate"), *mode, "--format", "json", *paths], capture_output=True,
                                text=True, timeout=600)
        reports = json.loads(result.stdout)
        assert len(reports) == len(cases)
        for case, report in zip(cases, reports):
            assert report["uri"] == Path(case["path"]).name, (report["uri"], case["path"])
            by_case[case["id"]] = report["issues"]["messages"]
    return by_case


def test_every_wrong_validator_fails_at_least_one_case():
    reports = _run_all_file_cases_once()
    for case in FILE_CASES:
        assert runner.judge_report(case, reports[case["id"]])[0], f"the real validator fails {case['id']}"
    results = runner.validator_mutant_results(MANIFEST, reports)
    assert results == runner.validator_mutant_results(MANIFEST), "the static coverage of --coverage differs from the run"
    escaped = sorted(code for code, cases in results.items() if not cases)
    assert set(escaped) == set(UNTESTABLE["validatorCodes"]), \
        f"validators without one of these codes pass the whole suite: {sorted(set(escaped) - set(UNTESTABLE['validatorCodes']))}"
    assert all(reason.strip() for reason in UNTESTABLE["validatorCodes"].values())


def test_a_wrong_decoder_and_a_wrong_validator_fail_through_the_command_line(tmp_path):
    """The mutants' command line works as the runner's templates, on a small manifest (the first cases that catch them)."""
    results = decoder_results()
    wanted = {results["light-not-normalised"][0], results["fallback-linear"][0], "light-not-unit", "valid-lambertian"}
    small = {**MANIFEST, "cases": [case for case in MANIFEST["cases"] if case["id"] in wanted]}
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps(small))
    own = f"{sys.executable} -m scml_conformance.decoder {{file}} --light={{light}} -o {{out}}"
    correct = run_suite("--manifest", str(manifest), "--decoder", own, "--validator", VALIDATOR, timeout=300)
    assert correct.returncode == 0 and "4 passed, 0 failed" in correct.stdout, correct.stdout + correct.stderr
    for mutation in ("light-not-normalised", "fallback-linear"):
        template = f"{sys.executable} -m scml_conformance.mutants decoder --mutation {mutation} {{file}} --light={{light}} -o {{out}}"
        result = run_suite("--manifest", str(manifest), "--decoder", template, timeout=300)
        assert result.returncode == 1 and f"FAIL  {results[mutation][0]}" in result.stdout, result.stdout
    wrong_validator = f"{sys.executable} -m scml_conformance.mutants validator --drop LIGHT_NOT_UNIT {{file}}"
    result = run_suite("--manifest", str(manifest), "--validator", wrong_validator, timeout=300)
    assert result.returncode == 1 and "FAIL  light-not-unit" in result.stdout and "PASS  valid-lambertian" in result.stdout, \
        result.stdout


def test_level_and_region_reach_the_decoder_only_for_pyramid_cases(tmp_path):
    """{level} and {region} arguments are dropped for other cases; a template without them fails a level case, saying why."""
    record = tmp_path / "arguments.json"
    spy = (f"{sys.executable} -c \"import json, sys; open(sys.argv[1], 'a').write(json.dumps(sys.argv[2:]) + '\\n')\" "
           f"{record} {{file}} --level={{level}} --region={{region}} --light={{light}}")
    pyramid = next(case for case in DECODER_CASES if "level" in case)
    flat = next(case for case in DECODER_CASES if "level" not in case)
    for case in (pyramid, flat):
        runner.run_decoder_case({**case, "expected": case["expected"][:1]}, spy, 60)
    calls = [json.loads(line) for line in record.read_text().splitlines()]
    region = ",".join(map(str, pyramid["region"]))
    assert calls[0][1:3] == [f"--level={pyramid['level']}", f"--region={region}"], calls[0]
    assert len(calls[1]) == 2 and calls[1][1].startswith("--light="), calls[1]
    without = f"{sys.executable} -m scml_conformance.decoder {{file}} --light={{light}} -o {{out}}"
    passed, detail = runner.run_decoder_case(pyramid, without, 60)
    assert not passed and "needs {level} and {region}" in detail, detail


def test_a_decoder_that_writes_nothing_or_the_wrong_shape_is_told_so(tmp_path):
    case = next(c for c in DECODER_CASES if c["id"] == "decoder-band-grey-second-8")
    silent = f"{sys.executable} -c pass {{file}} {{light}} {{out}}"
    passed, detail = runner.run_decoder_case(case, silent, 60)
    assert not passed and detail.startswith("no output file at light 0"), detail
    rgb = f"{sys.executable} -m scml_conformance.mutants decoder --mutation one-channel-as-rgb {{file}} --light={{light}} -o {{out}}"
    passed, detail = runner.run_decoder_case(case, rgb, 60)
    assert not passed and "is 8 × 4 × 3 (width × height × channels), expected 8 × 4 × 1" in detail, detail


def test_drop_code_removes_one_code_and_recounts():
    report = [{"issues": {"numErrors": 2, "numWarnings": 1, "messages": [
        {"code": "A", "severity": 0, "pointer": "/a"}, {"code": "B", "severity": 0, "pointer": "/b"},
        {"code": "A", "severity": 1, "pointer": "/c"}]}}]
    dropped = drop_code(report, "A")[0]["issues"]
    assert dropped["messages"] == [{"code": "B", "severity": 0, "pointer": "/b"}]
    assert dropped["numErrors"] == 1 and dropped["numWarnings"] == 0


def test_every_requirement_is_proven_by_a_wrong_implementation_or_explained():
    proven = runner.proof(MANIFEST, decoder_results(), runner.validator_mutant_results(MANIFEST))
    untestable = UNTESTABLE["untestable"]
    assert set(untestable) <= set(REQUIREMENTS)
    assert not set(proven) & set(untestable), f"listed as untestable but proven: {set(proven) & set(untestable)}"
    not_proven = set(REQUIREMENTS) - set(proven) - set(untestable)
    assert not_proven == set(UNTESTABLE["notYetProven"]), \
        f"newly unproven: {sorted(not_proven - set(UNTESTABLE['notYetProven']))}; " \
        f"proven now, drop from notYetProven: {sorted(set(UNTESTABLE['notYetProven']) - not_proven)}"
    assert all(reason.strip() for reason in UNTESTABLE["notYetProven"].values())
    decoder_only = {r for r in REQUIREMENTS if r.split("-")[1] in ("MODEL", "PTM", "HSH", "RBF", "BLN", "LAMB")} - set(untestable)
    assert decoder_only <= set(proven), f"model requirements without a wrong decoder that fails: {sorted(decoder_only - set(proven))}"
    assert all(reason.strip() for reason in untestable.values())
    covered = {r for case in MANIFEST["cases"] for r in case["requirements"]}
    assert covered <= set(REQUIREMENTS), covered - set(REQUIREMENTS)


def test_coverage_report_names_the_wrong_implementations_per_requirement():
    result = run_suite("--coverage", timeout=300)
    assert result.returncode == 0, result.stdout[-2000:]
    lines = {line.split()[0]: line for line in result.stdout.splitlines() if line.startswith("SCML-")}
    assert set(lines) == set(REQUIREMENTS)
    assert "decoder:rbf-centres-not-normalised by decoder-rbf-nonunit-centres-16" in lines["SCML-RBF-8"]
    assert "decoder:ptm-lrgb-colour-ignored by decoder-ptm-lrgb-16" in lines["SCML-PTM-3"]
    assert "validator-without:LIGHT_NOT_UNIT by light-not-unit" in lines["SCML-ACQ-1"]
    for requirement, reason in UNTESTABLE["notYetProven"].items():
        assert "NOT PROVEN" in lines[requirement] and reason in lines[requirement]
    assert f" {len(UNTESTABLE['notYetProven'])} not proven" in result.stdout
    assert f"{len(DECODER_MUTANTS)} of {len(DECODER_MUTANTS)} wrong decoders" in result.stdout


def test_a_validator_that_finds_nothing_fails():
    result = run_suite("--validator", f"{sys.executable} -c \"import json; print(json.dumps({{'issues': {{'messages': []}}}}))\" {{file}}")
    assert result.returncode == 1 and "FAIL" in result.stdout


def test_every_valid_case_passes_the_khronos_validator():
    node = shutil.which("node")
    assert node and (ROOT / "node_modules" / "gltf-validator").is_dir(), "make test installs Node's gltf-validator"
    paths = sorted({str(SUITE / case["path"]) for case in MANIFEST["cases"] if case["valid"] and not case.get("errors")})
    assert any(path.endswith(".glb") for path in paths) and any("pyramid" in path for path in paths)
    result = subprocess.run([node, str(ROOT / "tools" / "khronos_validate.js"), *paths], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    for path, report in zip(paths, json.loads(result.stdout)):
        issues = report["issues"]
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (path, issues["messages"][:5])
