"""Generate ``validator/ISSUES.md`` and ``docs/validator-issues.md`` from the issue registry.

Usage: ``python -m scml_validator.docs [--check]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .registry import ISSUES

SEVERITY = {0: "Error", 1: "Warning", 2: "Information", 3: "Hint"}
REPOSITORY = Path(__file__).resolve().parents[2]
TARGETS = {REPOSITORY / "validator" / "ISSUES.md": "../spec/EXT_scml/README.md",
           REPOSITORY / "docs" / "validator-issues.md": "spec/EXT_scml/README.md"}


def render(spec_link: str) -> str:
    """The markdown table of every issue code, grouped as the registry groups them."""
    lines = ["# scml-validate issue codes", "",
             f"Generated from `validator/scml_validator/registry.py`; do not edit by hand. {len(ISSUES)} codes. "
             f"Requirement IDs refer to the [specification]({spec_link}).", ""]
    group = None
    for issue in ISSUES:
        if issue.group != group:
            group = issue.group
            lines += ["", f"## {group}", "", "| Code | Severity | Message | Requirements |", "|---|---|---|---|"]
        message = issue.message.replace("|", "\\|")
        lines.append(f"| {issue.code} | {SEVERITY[issue.severity]} | {message} | {', '.join(issue.requirements)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if a generated file is stale")
    args = parser.parse_args(argv)
    stale = []
    for path, link in TARGETS.items():
        text = render(link)
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            stale.append(str(path.relative_to(REPOSITORY)))
            if not args.check:
                path.write_text(text, encoding="utf-8")
    if args.check and stale:
        print(f"stale: {', '.join(stale)} (run python -m scml_validator.docs)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
