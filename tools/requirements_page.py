"""Write ``docs/requirements.md``, the requirement index, from ``spec/requirements.json``.

Usage: ``python tools/requirements_page.py [--check]``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "spec" / "requirements.json"
PAGE = ROOT / "docs" / "requirements.md"


def render(requirements: list[dict]) -> str:
    """The markdown page: one table row per requirement, grouped by section."""
    lines = ["# Requirement index", "",
             f"The {len(requirements)} normative statements of the [specification](spec/EXT_scml/README.md), "
             "generated from `spec/requirements.json`. Validator issue codes and conformance cases cite these IDs.", ""]
    section = None
    for requirement in requirements:
        if requirement["section"] != section:
            section = requirement["section"]
            lines += ["", f"## {section}", "", "| ID | Level | Statement |", "|---|---|---|"]
        sentence = requirement["sentence"].replace("|", "\\|")
        lines.append(f"| {requirement['id']} | {requirement['level']} | {sentence} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if docs/requirements.md is stale")
    args = parser.parse_args(argv)
    text = render(json.loads(SOURCE.read_text(encoding="utf-8"))["requirements"])
    if args.check:
        if not PAGE.exists() or PAGE.read_text(encoding="utf-8") != text:
            print("docs/requirements.md is stale: run python tools/requirements_page.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
