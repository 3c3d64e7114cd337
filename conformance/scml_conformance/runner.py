"""``scml-conformance``: run the suite's cases against any validator and decoder.

Implementations are given as command templates:

* ``--validator "CMD {file}"`` prints a Khronos-shaped JSON report (one
  object, or a list whose first element is the report) on standard output;
* ``--decoder "CMD {file} {light} {out}"`` writes to ``{out}`` a 16-bit PNG
  of the first model of view 0 at light ``{light}`` (``X,Y,Z``), in the
  model's signal space, clamped to [0, 1], texel = round(65535 · value).

Prints a pass/fail table, writes JUnit XML with ``--junit``, and exits 1
when a required case fails (2 on usage errors).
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

import numpy as np
import png

SUITE = Path(__file__).resolve().parents[1]


def _read_png16(path: Path) -> np.ndarray:
    width, height, rows, info = png.Reader(filename=str(path)).read_flat()
    scale = (1 << info["bitdepth"]) - 1
    return np.asarray(rows, np.float64).reshape(height, width, info["planes"]) / scale


def _run(template: str, timeout: float, **values) -> subprocess.CompletedProcess:
    """Run the template with {file}, {light}, {out} substituted (other braces are left alone)."""
    command = []
    for part in shlex.split(template):
        for key, value in values.items():
            part = part.replace("{" + key + "}", value)
        command.append(part)
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


def run_file_case(case: dict, template: str, timeout: float) -> tuple[bool, str]:
    result = _run(template, timeout, file=str(SUITE / case["path"]))
    try:
        report = json.loads(result.stdout)
        report = report[0] if isinstance(report, list) else report
        messages = report["issues"]["messages"]
    except (ValueError, KeyError, IndexError, TypeError):
        return False, f"no Khronos-shaped JSON report on stdout (exit {result.returncode}): {result.stderr.strip()[:200]}"
    errors = [m for m in messages if m.get("severity") == 0]
    if case["valid"] and not case["errors"]:
        return (not errors, "valid" if not errors else f"unexpected errors: {sorted({m['code'] for m in errors})}")
    for expected in case["errors"]:
        if not any(m.get("code") == expected["code"] and m.get("pointer") == expected["pointer"]
                   and m.get("severity") == expected.get("severity", 0) for m in messages):
            return False, f"missing {expected['code']} at {expected['pointer']}"
    allowed = {e["code"] for e in case["errors"]} | set(case.get("alsoAllowed", []))
    extra = sorted({m["code"] for m in errors} - allowed)
    return (not extra, "reported as expected" if not extra else f"other errors too: {extra}")


def run_decoder_case(case: dict, template: str, timeout: float) -> tuple[bool, str]:
    worst, ratio = 0.0, 0.0
    with tempfile.TemporaryDirectory(prefix="scml-conformance-") as folder:
        for index, expected in enumerate(case["expected"]):
            out = Path(folder) / f"out_{index}.png"
            light = ",".join(repr(float(v)) for v in expected["light"])
            result = _run(template, timeout, file=str(SUITE / case["path"]), light=light, out=str(out))
            if result.returncode != 0 or not out.exists():
                return False, f"decoder failed at light {index} (exit {result.returncode}): {result.stderr.strip()[:200]}"
            try:
                produced = _read_png16(out)
            except Exception as error:  # noqa: BLE001 - any unreadable output is a failure of the decoder
                return False, f"output at light {index} is not a PNG: {error}"
            reference = _read_png16(SUITE / expected["image"])
            if produced.shape != reference.shape:
                return False, f"output is {produced.shape}, expected {reference.shape}"
            error = float(np.abs(produced - reference).max())
            tolerance = expected.get("tolerance", case["tolerance"]) + 1 / 65535  # plus the 16-bit rounding
            worst, ratio = max(worst, error), max(ratio, error / tolerance)
    return ratio <= 1.0, f"max error {worst:.2e} ({ratio:.0%} of the tolerance)"


def coverage(manifest: dict) -> dict:
    """Requirement ID -> the ids of the cases that cover it."""
    covered: dict[str, list] = {}
    for case in manifest["cases"]:
        for requirement in case["requirements"]:
            covered.setdefault(requirement, []).append(case["id"])
    return covered


def print_coverage(manifest: dict) -> int:
    covered = coverage(manifest)
    untestable = json.loads((SUITE / "untestable.json").read_text())["untestable"]
    requirements_path = SUITE.parent / "spec" / "requirements.json"
    ids = [r["id"] for r in json.loads(requirements_path.read_text())["requirements"]] if requirements_path.exists() \
        else sorted(set(covered) | set(untestable))
    missing = 0
    for requirement in ids:
        if requirement in covered:
            cases = covered[requirement]
            print(f"{requirement:<16} {len(cases):>3} case(s): {', '.join(cases[:4])}{' ...' if len(cases) > 4 else ''}")
        elif requirement in untestable:
            print(f"{requirement:<16} untestable: {untestable[requirement]}")
        else:
            print(f"{requirement:<16} NOT COVERED")
            missing += 1
    print(f"{len(ids) - missing - sum(1 for r in ids if r in untestable and r not in covered)} covered, "
          f"{sum(1 for r in ids if r in untestable and r not in covered)} untestable, {missing} not covered")
    return 1 if missing else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scml-conformance", description=__doc__.splitlines()[0],
                                     epilog='example:\n  scml-conformance --validator "scml-validate --format json {file}" '
                                            '--decoder "scml relight {file} --light={light} --raw --bits 16 -o {out}"',
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--validator", help='command template with {file}')
    parser.add_argument("--decoder", help='command template with {file} {light} {out}')
    parser.add_argument("--optional", action="store_true", help="also run the optional (SHOULD-level) cases")
    parser.add_argument("--junit", type=Path, help="write JUnit XML here")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per command (default 120)")
    parser.add_argument("--coverage", action="store_true",
                        help="print which cases cover each requirement (and why the rest cannot be tested), then exit")
    parser.add_argument("--manifest", type=Path, default=SUITE / "manifest.json", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    manifest = json.loads(args.manifest.read_text())
    if args.coverage:
        return print_coverage(manifest)
    if not args.validator and not args.decoder:
        parser.error("give --validator, --decoder or both")
    rows = []
    for case in manifest["cases"]:
        if not case["required"] and not args.optional:
            continue
        template = args.validator if case["kind"] == "file" else args.decoder
        if not template:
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
    if args.junit:
        suite = ET.Element("testsuite", name="EXT_scml conformance", tests=str(len(rows)),
                           failures=str(sum(not p for _, p, *_ in rows)))
        for case, passed, detail, seconds in rows:
            element = ET.SubElement(suite, "testcase", classname=case["kind"], name=case["id"], time=f"{seconds:.3f}")
            if not passed:
                ET.SubElement(element, "failure", message=detail)
        ET.ElementTree(suite).write(args.junit, encoding="utf-8", xml_declaration=True)
    return 1 if failed_required else 0


if __name__ == "__main__":
    sys.exit(main())
