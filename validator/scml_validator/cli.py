"""``scml-validate``: validate EXT_scml files and print a report per file.

Exit status: 0 when no file has errors, 1 when some file has errors, 2 on
usage or I/O failure (as the Khronos glTF-Validator's command line).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import __version__
from .registry import BY_CODE
from .report import Options
from .validate import validate_file

SEVERITY_NAMES = {0: "error", 1: "warning", 2: "info", 3: "hint"}
COLOURS = {0: "\033[31m", 1: "\033[33m", 2: "\033[36m", 3: "\033[37m"}


def _files(paths: list[Path]) -> list[Path]:
    found = []
    for path in paths:
        if path.is_dir():
            found += sorted(p for p in path.rglob("*") if p.suffix.lower() in (".gltf", ".glb"))
        else:
            found.append(path)
    return found


def _config(args) -> Options:
    config = {}
    if args.config:
        try:
            config = json.loads(Path(args.config).read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise SystemExit(f"scml-validate: error: cannot read config {args.config}: {error}")
    ignored = set(config.get("ignoredIssues", [])) | set(args.ignore or [])
    only = set(config.get("onlyIssues", [])) | set(args.only or [])
    if ignored and only:
        raise SystemExit("scml-validate: error: --ignore and --only cannot be used together")
    overrides = {code: int(level) for code, level in config.get("severityOverrides", {}).items()}
    for item in args.severity or []:
        code, _, level = item.partition("=")
        overrides[code] = int(level)
    unknown = [code for code in ignored | only | set(overrides) if code not in BY_CODE]
    if unknown:
        raise SystemExit(f"scml-validate: error: unknown issue code {unknown[0]}")
    return Options(max_issues=args.max_issues if args.max_issues is not None else int(config.get("maxIssues", 0)),
                   ignored=frozenset(ignored), only=frozenset(only), severity_overrides=overrides, deep=args.deep)


def _human(report: dict, colour: bool) -> str:
    issues = report["issues"]
    lines = [f"{report['uri']}: {issues['numErrors']} errors, {issues['numWarnings']} warnings, "
             f"{issues['numInfos']} infos, {issues['numHints']} hints"]
    for message in issues["messages"]:
        name = SEVERITY_NAMES[message["severity"]]
        if colour:
            name = f"{COLOURS[message['severity']]}{name}\033[0m"
        lines.append(f"  {name:<7} {message['code']} at {message['pointer'] or '/'}: {message['message']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scml-validate", description="Validate EXT_scml glTF files (.gltf, .glb).",
                                     epilog="examples:\n  scml-validate object.glb\n  scml-validate scans/ --format json -o reports/",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="+", type=Path, help="files or folders (searched recursively)")
    parser.add_argument("--format", choices=("human", "json"), default="human")
    parser.add_argument("-o", "--output", type=Path, help="write one <name>.report.json per file into this folder")
    parser.add_argument("--max-issues", type=int, help="stop reporting after this many messages (0: no limit)")
    parser.add_argument("--ignore", action="append", metavar="CODE", help="do not report this issue code")
    parser.add_argument("--only", action="append", metavar="CODE", help="report only this issue code")
    parser.add_argument("--severity", action="append", metavar="CODE=LEVEL", help="override a code's severity (0-3)")
    parser.add_argument("--config", type=Path, help="JSON with maxIssues, ignoredIssues, onlyIssues, severityOverrides")
    parser.add_argument("--deep", action="store_true", help="also decode pixels (normal lengths)")
    parser.add_argument("--khronos", action="store_true",
                        help="also run the Khronos glTF-Validator (Node + npm gltf-validator) and merge its messages")
    parser.add_argument("--version", action="version", version=f"scml-validate {__version__}")
    args = parser.parse_args(argv)
    options = _config(args)
    files = _files(args.paths)
    if not files:
        print("scml-validate: error: no .gltf or .glb file found", file=sys.stderr)
        return 2
    status = 0
    reports = []
    for path in files:
        if not path.exists():
            print(f"scml-validate: error: {path}: no such file", file=sys.stderr)
            status = 2
            continue
        report = validate_file(path, options)
        if args.khronos:
            from .khronos import merge_khronos
            merge_khronos(report, path)
        reports.append(report)
        if report["issues"]["numErrors"] and status == 0:
            status = 1
        if args.output:
            try:
                args.output.mkdir(parents=True, exist_ok=True)
                (args.output / f"{path.name}.report.json").write_text(json.dumps(report, indent=2) + "\n")
            except OSError as error:
                print(f"scml-validate: error: cannot write report: {error.strerror}", file=sys.stderr)
                return 2
        elif args.format == "human":
            print(_human(report, sys.stdout.isatty()))
    if args.format == "json" and not args.output:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    return status


if __name__ == "__main__":
    sys.exit(main())
