"""``scml-validate``: validate EXT_scml files and print a report per file.

Exit status: 0 when no file has errors, 1 when some file has errors, 2 on
usage or I/O failure (as the Khronos glTF-Validator's command line); 2 wins.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import threading
from pathlib import Path

from . import __version__
from .registry import BY_CODE
from .report import Options
from .validate import validate_file

SEVERITY_NAMES = {0: "error", 1: "warning", 2: "info", 3: "hint"}
COLOURS = {0: "\033[31m", 1: "\033[33m", 2: "\033[36m", 3: "\033[37m"}
SUFFIXES = (".gltf", ".glb")
EXIT_OK, EXIT_ERRORS, EXIT_USAGE = 0, 1, 2
DEFAULT_TIMEOUT = 600.0  # seconds per file, far above any measured valid file (the 250 MB benchmark file: 0.14 s)


class UsageError(Exception):
    """A wrong option, value or configuration file (exit 2)."""


def _scan(folder: Path) -> tuple[list[Path], list[str]]:
    """.gltf and .glb entries under ``folder`` (iteratively: any depth; symlinked folders are not followed)."""
    found, problems, pending = [], [], [folder]
    while pending:
        current = pending.pop()
        try:
            with os.scandir(current) as entries:
                for entry in entries:
                    try:
                        if entry.is_dir(follow_symlinks=False):
                            pending.append(Path(entry.path))
                        elif entry.name.lower().endswith(SUFFIXES):
                            found.append(Path(entry.path))
                    except OSError as error:
                        problems.append(f"{entry.path}: {error.strerror or error}")
        except OSError as error:
            problems.append(f"{current}: {error.strerror or error}")
    return sorted(found), problems


def _files(paths: list[Path]) -> tuple[list[tuple[Path, Path]], list[str]]:
    """(file, the folder its report name is relative to) for every input, and the inputs that cannot be used."""
    found, problems = [], []
    for path in paths:
        if path.is_dir():
            files, errors = _scan(path)
            found += [(file, path) for file in files]
            problems += errors
        elif os.path.lexists(path):
            found.append((path, path.parent))
        else:
            problems.append(f"{path}: no such file")
    return found, problems


def _report_names(files: list[tuple[Path, Path]]) -> list[str]:
    """Unique report file names: the input's path below its folder, '/' as '__'; a repeat gets -2, -3, ..."""
    names, taken = [], set()
    for file, base in files:
        try:
            relative = file.relative_to(base)
        except ValueError:
            relative = Path(file.name)
        stem = "__".join(relative.parts)
        name, count = f"{stem}.report.json", 1
        while name in taken:
            count += 1
            name = f"{stem}-{count}.report.json"
        taken.add(name)
        names.append(name)
    return names


def _level(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, str)) or str(value).strip() not in ("0", "1", "2", "3"):
        raise UsageError(f"{where}: the severity must be 0 (error), 1 (warning), 2 (info) or 3 (hint), not {value!r}")
    return int(value)


def _check_code(code, where: str) -> str:
    if not isinstance(code, str) or not (code in BY_CODE or (code.startswith("KHRONOS_") and len(code) > 8)):
        raise UsageError(f"{where}: unknown issue code {code!r}")
    return code


def _options(args) -> Options:
    config = {}
    if args.config:
        try:
            config = json.loads(Path(args.config).read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise UsageError(f"cannot read config {args.config}: {getattr(error, 'strerror', None) or error}") from None
        if not isinstance(config, dict):
            raise UsageError(f"config {args.config}: the top level must be an object")
    for key, kind in (("ignoredIssues", list), ("onlyIssues", list), ("severityOverrides", dict), ("maxIssues", int)):
        if key in config and (not isinstance(config[key], kind) or isinstance(config[key], bool)):
            raise UsageError(f"config {args.config}: {key} must be {'an array' if kind is list else 'an object' if kind is dict else 'an integer'}")
    ignored = {_check_code(c, "ignoredIssues") for c in config.get("ignoredIssues", [])} | {_check_code(c, "--ignore") for c in args.ignore or []}
    only = {_check_code(c, "onlyIssues") for c in config.get("onlyIssues", [])} | {_check_code(c, "--only") for c in args.only or []}
    if ignored and only:
        raise UsageError("--ignore and --only cannot be used together")
    overrides = {_check_code(code, "severityOverrides"): _level(level, f"severityOverrides.{code}")
                 for code, level in config.get("severityOverrides", {}).items()}
    for item in args.severity or []:
        code, equals, level = item.partition("=")
        if not equals:
            raise UsageError(f"--severity {item}: expected CODE=LEVEL")
        overrides[_check_code(code, "--severity")] = _level(level, f"--severity {item}")
    max_issues = args.max_issues if args.max_issues is not None else config.get("maxIssues", 0)
    if max_issues < 0:
        raise UsageError(f"the maximum number of issues must be 0 (no limit) or more, not {max_issues}")
    return Options(max_issues=max_issues, ignored=frozenset(ignored), only=frozenset(only), severity_overrides=overrides,
                   deep=args.deep, khronos=args.khronos)


def _human(report: dict, colour: bool) -> str:
    issues = report["issues"]
    lines = [f"{report['uri']}: {issues['numErrors']} errors, {issues['numWarnings']} warnings, "
             f"{issues['numInfos']} infos, {issues['numHints']} hints" + (" (truncated)" if issues.get("truncated") else "")]
    for message in issues["messages"]:
        name = SEVERITY_NAMES.get(message["severity"], str(message["severity"]))
        if colour:
            name = f"{COLOURS.get(message['severity'], '')}{name}\033[0m"
        lines.append(f"  {name:<7} {message['code']} at {message['pointer'] or '/'}: {message['message']}")
    return "\n".join(lines)


def _write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, then rename (never a partial report)."""
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="scml-validate", description="Validate EXT_scml glTF files (.gltf, .glb).",
        epilog="examples:\n  scml-validate object.glb\n  scml-validate scans/ --format json -o reports/\n"
               "  scml-validate object.gltf --khronos --ignore KHRONOS_UNSUPPORTED_EXTENSION\n\n"
               "exit status: 0 no errors, 1 some file has errors, 2 usage or I/O failure",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="+", type=Path, help="files or folders (searched recursively)")
    parser.add_argument("--format", choices=("human", "json"), default="human")
    parser.add_argument("-o", "--output", type=Path,
                        help="write one <name>.report.json per file into this folder (subfolders as '__', repeats numbered)")
    parser.add_argument("--max-issues", type=int, help="stop reporting after this many messages (0: no limit, the default)")
    parser.add_argument("--ignore", action="append", metavar="CODE", help="do not report this issue code (KHRONOS_* codes too)")
    parser.add_argument("--only", action="append", metavar="CODE", help="report only this issue code")
    parser.add_argument("--severity", action="append", metavar="CODE=LEVEL", help="override a code's severity (0-3)")
    parser.add_argument("--config", type=Path, help="JSON with maxIssues, ignoredIssues, onlyIssues, severityOverrides")
    parser.add_argument("--deep", action="store_true", help="also decode every image fully (normal lengths and signs, corruption)")
    parser.add_argument("--khronos", action="store_true",
                        help="also run the Khronos glTF-Validator (Node + npm gltf-validator) for the core glTF rules and merge its messages")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                        help=f"give up on a file after this many seconds, reporting VALIDATION_TIMEOUT "
                             f"(default {DEFAULT_TIMEOUT:g}; 0: no limit)")
    parser.add_argument("--version", action="version", version=f"scml-validate {__version__}")
    return parser


def _fault_report(path: Path, error: BaseException) -> dict:
    message = BY_CODE["VALIDATOR_FAULT"].message.format(area="the whole file", error=f"{type(error).__name__}: {str(error)[:160]}")
    return _one_error_report(path, "VALIDATOR_FAULT", message)


def _one_error_report(path: Path, code: str, message: str) -> dict:
    return {"uri": path.name, "mimeType": "model/gltf+json", "validatorVersion": __version__,
            "issues": {"numErrors": 1, "numWarnings": 0, "numInfos": 0, "numHints": 0, "truncated": False,
                       "messages": [{"code": code, "message": message, "severity": 0, "pointer": ""}]},
            "info": {}}


class _TimedOut(Exception):
    """Validation of one file ran past ``--timeout``; its worker thread is abandoned."""


def _validate_within(path: Path, options, khronos: bool, seconds: float) -> dict:
    """The report of one file, computed in a worker thread that is given up after ``seconds`` (0: never).

    Why a thread: a read from a stalled network file system blocks in the
    kernel and no check inside the validator could interrupt it; the report
    of a file that times out says so, and the run goes on with the others.
    """
    outcome = {}

    def work() -> None:
        try:
            report = validate_file(path, options)
            if khronos:
                from .khronos import merge_khronos
                merge_khronos(report, path, options=options)
            outcome["report"] = report
        except Exception as error:  # noqa: BLE001 - one file's fault must not end the run over the others
            outcome["report"] = _fault_report(path, error)

    worker = threading.Thread(target=work, name=f"validate {path.name}", daemon=True)
    worker.start()
    worker.join(seconds if seconds > 0 else None)
    if worker.is_alive():
        raise _TimedOut()
    return outcome["report"]


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")  # a file name that is not valid text still prints
    try:
        args = _parser().parse_args(argv)
        if not math.isfinite(args.timeout) or args.timeout < 0:
            raise UsageError(f"the timeout must be 0 (no limit) or a positive number of seconds, not {args.timeout:g}")
        options = _options(args)
    except UsageError as error:
        print(f"scml-validate: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    files, problems = _files(args.paths)
    status = EXIT_OK
    for problem in problems:
        print(f"scml-validate: error: {problem}", file=sys.stderr)
        status = EXIT_USAGE
    if not files:
        if not problems:
            print("scml-validate: error: no .gltf or .glb file found", file=sys.stderr)
        return EXIT_USAGE
    if args.output:
        try:
            args.output.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            print(f"scml-validate: error: cannot create {args.output}: {error.strerror}", file=sys.stderr)
            return EXIT_USAGE
    reports, abandoned = [], False
    for (path, _), name in zip(files, _report_names(files)):
        try:
            report = _validate_within(path, options, args.khronos, args.timeout)
        except _TimedOut:
            abandoned = True
            report = _one_error_report(path, "VALIDATION_TIMEOUT",
                                       BY_CODE["VALIDATION_TIMEOUT"].message.format(seconds=f"{args.timeout:g}"))
        codes = {m["code"] for m in report["issues"]["messages"]}
        if codes & {"IO_ERROR", "VALIDATION_TIMEOUT"}:
            status = EXIT_USAGE
        elif report["issues"]["numErrors"] and status == EXIT_OK:
            status = EXIT_ERRORS
        if args.output:
            try:
                _write_atomically(args.output / name, json.dumps(report, indent=2) + "\n")
            except OSError as error:
                print(f"scml-validate: error: cannot write report: {error.strerror}", file=sys.stderr)
                return EXIT_USAGE
        elif args.format == "human":
            print(_human(report, sys.stdout.isatty()))
        else:
            reports.append(report)
    if args.format == "json" and not args.output:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    if abandoned:
        # A worker stuck in a read would keep the interpreter from exiting: leave at once, output flushed.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


def run() -> int:
    """The console entry point: ``main`` with a closed pipe (``| head``) ending the run quietly."""
    try:
        return main()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_ERRORS


if __name__ == "__main__":
    sys.exit(run())
