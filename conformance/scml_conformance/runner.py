"""``scml-conformance``: run the suite's cases against any validator and decoder.

Implementations are given as command templates:

* ``--validator "CMD {file}"`` prints a Khronos-shaped JSON report (one
  object, or a list whose first element is the report) on standard output;
* ``--validator-deep "CMD {file}"`` is the same validator in the mode that
  decodes every pixel (``scml-validate --deep``), for the cases marked
  ``deep``;
* ``--decoder "CMD {file} {light} {out}"`` writes to ``{out}`` a 16-bit PNG
  of the model SCML-COMPAT-4 selects in view 0 at light ``{light}``
  (``X,Y,Z``, not necessarily unit length), in the model's signal space,
  clamped to [0, 1], texel = round(65535 · value); RGB without alpha, or
  greyscale for a model of a one-channel band (SCML-CONF-10).  For the
  cases of a pyramid view, ``{level}`` and ``{region}`` (``X,Y,W,H``) name
  the level and the rectangle of it to output; a template argument holding
  either is passed only to the cases that name a level.

Prints a pass/fail table, writes JUnit XML with ``--junit``, and exits 1
when a required case fails (2 on usage errors).  ``--coverage`` runs the
suite's deliberately wrong decoders and validators (scml_conformance.mutants)
and prints, per requirement, the cases and the wrong implementations they catch.
"""
from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Callable

import numpy as np
import png

SUITE = Path(__file__).resolve().parents[1]
RENDERING_STEP = 1 / 65535


def read_png(path: Path) -> np.ndarray:
    """H×W×C values in [0, 1] of a PNG of any bit depth."""
    width, height, rows, info = png.Reader(filename=str(path)).read_flat()
    scale = (1 << info["bitdepth"]) - 1
    return np.asarray(rows, np.float64).reshape(height, width, info["planes"]) / scale


def describe_shape(shape: tuple) -> str:
    """'width × height × channels' of an H×W×C shape."""
    height, width, channels = shape
    return f"{width} × {height} × {channels}"


OPTIONAL_PLACEHOLDERS = ("{level}", "{region}")


def _run(template: str, timeout: float, **values) -> subprocess.CompletedProcess:
    """Run the template with {file}, {light}, {out}, {level}, {region} substituted (other braces are left alone).

    An argument that holds ``{level}`` or ``{region}`` is dropped when ``values`` has no such key, so that one template
    serves the cases of pyramid views and the others.
    """
    command = []
    for part in shlex.split(template):
        if any(p in part and p[1:-1] not in values for p in OPTIONAL_PLACEHOLDERS):
            continue
        for key, value in values.items():
            part = part.replace("{" + key + "}", value)
        command.append(part)
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def level_values(case: dict) -> dict[str, str]:
    """The {level} and {region} values of a decoder case of a pyramid view (empty for other cases)."""
    if "level" not in case:
        return {}
    return {"level": str(case["level"]), "region": ",".join(str(v) for v in case["region"])}


def parse_report(stdout: str) -> list | None:
    """The messages of a Khronos-shaped report, or None when ``stdout`` holds none."""
    try:
        report = json.loads(stdout)
        report = report[0] if isinstance(report, list) else report
        messages = report["issues"]["messages"]
    except (ValueError, KeyError, IndexError, TypeError):
        return None
    return messages if isinstance(messages, list) else None


def judge_report(case: dict, messages: list) -> tuple[bool, str]:
    """Whether a validator's messages pass a file case, and why."""
    messages = [m for m in messages if isinstance(m, dict)]
    errors = [m for m in messages if m.get("severity") == 0]
    if case["valid"] and not case["errors"]:
        return (not errors, "valid" if not errors else f"unexpected errors: {sorted({str(m.get('code')) for m in errors})}")
    for expected in case["errors"]:
        if not any(m.get("code") == expected["code"] and m.get("pointer") == expected["pointer"]
                   and m.get("severity") == expected.get("severity", 0) for m in messages):
            return False, f"missing {expected['code']} at {expected['pointer']}"
    allowed = {e["code"] for e in case["errors"]} | set(case.get("alsoAllowed", []))
    extra = sorted({str(m.get("code")) for m in errors} - allowed)
    return (not extra, "reported as expected" if not extra else f"other errors too: {extra}")


def run_file_case(case: dict, template: str, timeout: float) -> tuple[bool, str]:
    result = _run(template, timeout, file=str(SUITE / case["path"]))
    messages = parse_report(result.stdout)
    if messages is None:
        return False, f"no Khronos-shaped JSON report on stdout (exit {result.returncode}): {result.stderr.strip()[:200]}"
    return judge_report(case, messages)


def light_argument(light) -> str:
    return ",".join(repr(float(v)) for v in light)


def judge_output(case: dict, index: int, produced: np.ndarray, state: dict) -> str | None:
    """Compare the output at light ``index`` with the expected image; a failure message, or None."""
    expected = case["expected"][index]
    reference = read_png(SUITE / expected["image"])
    if produced.shape != reference.shape:
        return (f"output at light {index} is {describe_shape(produced.shape)} (width × height × channels), "
                f"expected {describe_shape(reference.shape)}")
    error = float(np.abs(produced - reference).max())
    tolerance = expected.get("tolerance", case["tolerance"]) + RENDERING_STEP
    state["worst"] = max(state.get("worst", 0.0), error)
    state["ratio"] = max(state.get("ratio", 0.0), error / tolerance)
    return None


def verdict(state: dict) -> tuple[bool, str]:
    ratio = state.get("ratio", 0.0)
    return ratio <= 1.0, f"max error {state.get('worst', 0.0):.2e} ({ratio:.0%} of the tolerance)"


def run_decoder_case(case: dict, template: str, timeout: float) -> tuple[bool, str]:
    state: dict = {}
    if "level" in case and not all(p in template for p in OPTIONAL_PLACEHOLDERS):
        return False, "the case evaluates a level and region of a pyramid view: the decoder template needs {level} and {region}"
    with tempfile.TemporaryDirectory(prefix="scml-conformance-") as folder:
        for index, expected in enumerate(case["expected"]):
            out = Path(folder) / f"out_{index}.png"
            result = _run(template, timeout, file=str(SUITE / case["path"]), light=light_argument(expected["light"]),
                          out=str(out), **level_values(case))
            if expected.get("reject"):
                if result.returncode == 0 or out.exists():
                    return False, (f"light {index} {expected['light']} has lz <= 0 and must be rejected, but the decoder "
                                   f"exited {result.returncode}{' and wrote {out}' if out.exists() else ''}")
                continue
            if result.returncode != 0:
                return False, f"decoder failed at light {index} (exit {result.returncode}): {result.stderr.strip()[:200]}"
            if not out.exists():
                return False, f"no output file at light {index}: the decoder exited 0 without writing {{out}}"
            try:
                produced = read_png(out)
            except Exception as error:  # noqa: BLE001 - any unreadable output is a failure of the decoder
                return False, f"output at light {index} is not a PNG: {error}"
            failure = judge_output(case, index, produced, state)
            if failure:
                return False, failure
    return verdict(state)


def judge_decoder_in_process(case: dict, evaluate: Callable) -> tuple[bool, str]:
    """Run a decoder case with ``evaluate(path, light, level, region) -> H×W×C`` instead of a command (what the
    contract's PNG holds)."""
    state: dict = {}
    for index, expected in enumerate(case["expected"]):
        try:
            with np.errstate(all="ignore"):
                values = evaluate(SUITE / case["path"], expected["light"], case.get("level"), case.get("region"))
        except Exception as error:  # noqa: BLE001 - a wrong decoder that crashes fails the case
            if expected.get("reject"):
                continue
            return False, f"decoder failed at light {index}: {type(error).__name__}: {error}"
        if expected.get("reject"):
            return False, f"light {index} {expected['light']} has lz <= 0 and must be rejected, but the decoder evaluated it"
        produced = np.rint(np.clip(np.nan_to_num(values, nan=0.0), 0, 1) * 65535) / 65535
        failure = judge_output(case, index, produced, state)
        if failure:
            return False, failure
    return verdict(state)


# --- coverage ----------------------------------------------------------------------
def registry_requirements() -> dict[str, list[str]]:
    """Issue code -> requirement IDs, from validator/ISSUES.md."""
    table = {}
    registry = SUITE.parent / "validator" / "ISSUES.md"
    if registry.exists():
        for line in registry.read_text().splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == 4 and cells[0] and cells[0].replace("_", "").isupper() and cells[0] != "Code":
                table[cells[0]] = [r.strip() for r in cells[3].split(",") if r.strip()]
    return table


def decoder_mutant_results(manifest: dict, optional: bool = True) -> dict[str, list[str]]:
    """Decoder mutant name -> the ids of the decoder cases it fails (run in-process)."""
    from .mutants import DECODER_MUTANTS
    cases = [c for c in manifest["cases"] if c["kind"] == "decoder" and (optional or c["required"])]
    caught = {}
    for name, item in DECODER_MUTANTS.items():
        decoder = item.make()
        caught[name] = [c["id"] for c in cases if not judge_decoder_in_process(c, decoder.evaluate)[0]]
    return caught


def validator_mutant_results(manifest: dict, reports: dict[str, list] | None = None) -> dict[str, list[str]]:
    """Issue code -> the ids of the file cases a validator without that code fails.

    With ``reports`` (case id -> the real validator's messages) the reports are
    filtered and judged; without them, a case catches the code it expects
    (which holds whenever the real validator passes the case).
    """
    from .mutants import drop_code
    codes = sorted(registry_requirements())
    caught = {code: [] for code in codes}
    for case in manifest["cases"]:
        if case["kind"] != "file":
            continue
        for code in codes:
            if reports is not None and case["id"] in reports:
                report = {"issues": {"messages": reports[case["id"]]}}
                failed = not judge_report(case, drop_code(report, code)["issues"]["messages"])[0]
            else:
                failed = any(e["code"] == code for e in case["errors"])
            if failed:
                caught[code].append(case["id"])
    return caught


def proof(manifest: dict, decoder_results: dict, validator_results: dict) -> dict[str, list[tuple[str, list[str]]]]:
    """Requirement ID -> [(wrong implementation, cases that catch it)] for every caught wrong implementation.

    A wrong decoder is credited with the requirements it names; a validator
    without code X only with the requirements that a case it fails
    ``violates`` (not every requirement X cites).
    """
    from .mutants import DECODER_MUTANTS
    proven: dict[str, list] = {}
    for name, cases in decoder_results.items():
        if cases:
            for requirement in DECODER_MUTANTS[name].requirements:
                proven.setdefault(requirement, []).append((f"decoder:{name}", cases))
    violated = {case["id"]: case.get("violates", []) for case in manifest["cases"]}
    for code, cases in validator_results.items():
        by_requirement: dict[str, list] = {}
        for case in cases:
            for requirement in violated.get(case, []):
                by_requirement.setdefault(requirement, []).append(case)
        for requirement, catching in by_requirement.items():
            proven.setdefault(requirement, []).append((f"validator-without:{code}", catching))
    return proven


def print_coverage(manifest: dict) -> int:
    """Per requirement: the wrong implementations that prove it and the cases that catch them; exit 1 when a wrong decoder passes."""
    decoder_results = decoder_mutant_results(manifest)
    validator_results = validator_mutant_results(manifest)
    proven = proof(manifest, decoder_results, validator_results)
    explained = json.loads((SUITE / "untestable.json").read_text())
    untestable, missing = explained["untestable"], explained.get("notYetProven", {})
    requirements_path = SUITE.parent / "spec" / "requirements.json"
    ids = [r["id"] for r in json.loads(requirements_path.read_text())["requirements"]] if requirements_path.exists() \
        else sorted(set(proven) | set(untestable))
    counts = {"proven": 0, "untestable": 0, "not proven": 0}
    for requirement in ids:
        if requirement in proven:
            counts["proven"] += 1
            parts = [f"{name} by {', '.join(cases[:3])}{' ...' if len(cases) > 3 else ''}" for name, cases in proven[requirement]]
            print(f"{requirement:<16} proven: {'; '.join(parts)}")
        elif requirement in untestable:
            counts["untestable"] += 1
            print(f"{requirement:<16} untestable: {untestable[requirement]}")
        else:
            counts["not proven"] += 1
            reason = missing.get(requirement, "no reason recorded in untestable.json")
            print(f"{requirement:<16} NOT PROVEN: no wrong implementation of it fails a case ({reason})")
    escaped = [name for name, cases in decoder_results.items() if not cases]
    for name in escaped:
        print(f"wrong decoder {name} passes every case")
    print(f"{counts['proven']} proven by a wrong implementation, {counts['untestable']} untestable, "
          f"{counts['not proven']} not proven; {len(decoder_results) - len(escaped)} of {len(decoder_results)} wrong decoders "
          f"and {sum(1 for c in validator_results.values() if c)} of {len(validator_results)} wrong validators caught")
    return 1 if escaped else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scml-conformance", description=__doc__.splitlines()[0],
                                     epilog='example:\n  scml-conformance --validator "scml-validate --format json {file}" '
                                            '--validator-deep "scml-validate --deep --format json {file}" '
                                            '--decoder "scml relight {file} --light={light} --level={level} '
                                            '--region={region} --raw --bits 16 -o {out}"',
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--validator", help='command template with {file}')
    parser.add_argument("--validator-deep", help="command template with {file}: the validator in the mode that decodes "
                                                 "every pixel, for the cases marked deep")
    parser.add_argument("--decoder", help='command template with {file} {light} {out}, and {level} {region} for the '
                                          'cases of pyramid views')
    parser.add_argument("--optional", action="store_true", help="also run the optional (SHOULD-level) cases")
    parser.add_argument("--junit", type=Path, help="write JUnit XML here")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per command (default 120)")
    parser.add_argument("--coverage", action="store_true",
                        help="run the suite's wrong decoders and validators and print, per requirement, the cases that "
                             "catch them (and why the rest cannot be tested), then exit")
    parser.add_argument("--manifest", type=Path, default=SUITE / "manifest.json", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    manifest = json.loads(args.manifest.read_text())
    if args.coverage:
        try:
            return print_coverage(manifest)
        except BrokenPipeError:  # the reader (head, less) went away: not an error of the suite
            sys.stderr.close()
            return 0
    if not args.validator and not args.validator_deep and not args.decoder:
        parser.error("give --validator, --validator-deep, --decoder or any of them")
    rows, skipped = [], {"file": 0, "deep": 0, "decoder": 0, "optional": 0}
    for case in manifest["cases"]:
        if not case["required"] and not args.optional:
            skipped["optional"] += 1
            continue
        kind = "deep" if case.get("deep") else case["kind"]
        template = {"file": args.validator, "deep": args.validator_deep, "decoder": args.decoder}[kind]
        if not template:
            skipped[kind] += 1
            continue
        start = time.perf_counter()
        try:
            runner = run_file_case if case["kind"] == "file" else run_decoder_case
            passed, detail = runner(case, template, args.timeout)
        except subprocess.TimeoutExpired:
            passed, detail = False, f"timed out after {args.timeout} s"
        except (OSError, ValueError) as error:
            passed, detail = False, f"cannot run the command: {error}"
        rows.append((case, passed, detail, time.perf_counter() - start))
    width = max((len(c["id"]) for c, *_ in rows), default=10)
    for case, passed, detail, _ in rows:
        print(f"{'PASS' if passed else 'FAIL'}  {case['id']:<{width}}  {'' if case['required'] else '(optional) '}{detail}")
    failed_required = [c for c, p, *_ in rows if not p and c["required"]]
    print(f"{sum(p for _, p, *_ in rows)} passed, {len(rows) - sum(p for _, p, *_ in rows)} failed")
    reasons = {"file": "file cases skipped: no --validator", "deep": "deep file cases skipped: no --validator-deep",
               "decoder": "decoder cases skipped: no --decoder",
               "optional": "optional cases skipped: no --optional"}
    for kind, count in skipped.items():
        if count:
            print(f"{count} {reasons[kind]}")
    if args.junit:
        suite = ET.Element("testsuite", name="EXT_scml conformance", tests=str(len(rows)),
                           failures=str(sum(not p for _, p, *_ in rows)), skipped=str(sum(skipped.values())))
        for case, passed, detail, seconds in rows:
            element = ET.SubElement(suite, "testcase", classname=case["kind"], name=case["id"], time=f"{seconds:.3f}")
            if not passed:
                ET.SubElement(element, "failure", message=detail)
        ET.ElementTree(suite).write(args.junit, encoding="utf-8", xml_declaration=True)
    return 1 if failed_required else 0


if __name__ == "__main__":
    sys.exit(main())
