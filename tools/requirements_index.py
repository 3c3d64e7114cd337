"""Extract the requirement statements of the EXT_scml specification.

Every normative statement of ``spec/EXT_scml/README.md`` starts with an ID in
brackets, ``[SCML-AREA-N]``.  This module finds them, checks that no bold
RFC 2119 keyword stands outside a tagged statement, and writes
``spec/requirements.json``.

Usage: ``python tools/requirements_index.py [--check]``.  ``--check`` exits 1
when the committed file is stale instead of rewriting it.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "spec" / "EXT_scml" / "README.md"
OUTPUT = ROOT / "spec" / "requirements.json"

TAG = re.compile(r"\[(SCML-[A-Z]+-[0-9]+)\]")
# Longest keywords first, so that "MUST NOT" is not read as "MUST".
LEVELS = ("MUST NOT", "SHALL NOT", "SHOULD NOT", "NOT RECOMMENDED", "MUST", "SHALL",
          "REQUIRED", "SHOULD", "RECOMMENDED", "MAY", "OPTIONAL")
BOLD_KEYWORD = re.compile(r"\*\*(" + "|".join(LEVELS) + r")\*\*")
CONVENTIONS_HEADING = "Conventions"


def _blocks(text: str):
    """Yield (section heading, block text) for each paragraph or list item."""
    section = ""
    block: list[str] = []
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
            continue
        if in_code or line.startswith("    "):
            continue
        heading = re.match(r"^(#+)\s+(.*)$", line)
        if heading or not line.strip() or line.lstrip().startswith(("- ", "|")):
            if block:
                yield section, " ".join(block)
                block = []
            if heading:
                section = heading.group(2).strip()
                continue
            if not line.strip() or line.lstrip().startswith("|"):
                continue
        block.append(line.strip())
    if block:
        yield section, " ".join(block)


def _plain(text: str) -> str:
    text = re.sub(r"\*\*(.*?)\*\*", r"\1", text)
    text = re.sub(r"`([^`]*)`", r"\1", text)
    return re.sub(r"\s+", " ", text).strip()


def extract(spec_text: str) -> list[dict]:
    """Return the requirements of ``spec_text`` in document order.

    Raises ``ValueError`` when an ID repeats, a tagged statement has no bold
    keyword, or a bold keyword stands outside a tagged statement.
    """
    requirements: list[dict] = []
    seen: set[str] = set()
    problems: list[str] = []
    for section, block in _blocks(spec_text):
        if section == CONVENTIONS_HEADING:
            continue
        pieces = TAG.split(block)
        untagged_head = pieces[0]
        if BOLD_KEYWORD.search(untagged_head):
            problems.append(f"untagged normative text in '{section}': {_plain(untagged_head)[:80]}")
        for requirement_id, statement in zip(pieces[1::2], pieces[2::2]):
            keywords = BOLD_KEYWORD.findall(statement)
            if not keywords:
                problems.append(f"{requirement_id} has no bold RFC 2119 keyword")
                continue
            if requirement_id in seen:
                problems.append(f"{requirement_id} is used twice")
            seen.add(requirement_id)
            level = keywords[0]
            requirements.append({
                "id": requirement_id,
                "level": level,
                "section": section,
                "sentence": _plain(statement),
            })
    if problems:
        raise ValueError("; ".join(problems))
    return requirements


def render(requirements: list[dict]) -> str:
    """Serialise requirements as the committed JSON text."""
    return json.dumps({"spec": "spec/EXT_scml/README.md", "requirements": requirements},
                      indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if spec/requirements.json is stale")
    args = parser.parse_args(argv)
    try:
        text = render(extract(SPEC.read_text(encoding="utf-8")))
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    if args.check:
        if not OUTPUT.exists() or OUTPUT.read_text(encoding="utf-8") != text:
            print("spec/requirements.json is stale: run python tools/requirements_index.py", file=sys.stderr)
            return 1
        return 0
    OUTPUT.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
