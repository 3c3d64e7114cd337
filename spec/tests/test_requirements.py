"""The requirement IDs of the specification and the files generated from them."""
import json
import re
from pathlib import Path

import pytest
import requirements_index
import requirements_page

ROOT = Path(__file__).resolve().parents[2]


def spec_text():
    return (ROOT / "spec" / "EXT_scml" / "README.md").read_text(encoding="utf-8")


def test_committed_requirements_json_is_fresh():
    committed = (ROOT / "spec" / "requirements.json").read_text(encoding="utf-8")
    assert committed == requirements_index.render(requirements_index.extract(spec_text())), \
        "spec/requirements.json is stale: run python tools/requirements_index.py"


def test_requirement_index_page_is_fresh():
    requirements = json.loads((ROOT / "spec" / "requirements.json").read_text(encoding="utf-8"))["requirements"]
    assert (ROOT / "docs" / "requirements.md").read_text(encoding="utf-8") == requirements_page.render(requirements)


def test_every_requirement_is_listed_once_with_a_unique_id():
    requirements = requirements_index.extract(spec_text())
    ids = [r["id"] for r in requirements]
    assert len(ids) == len(set(ids))
    assert len(ids) > 60
    tags_in_text = set(re.findall(r"\[(SCML-[A-Z]+-[0-9]+)\]", spec_text()))
    assert tags_in_text == set(ids)
    for requirement in requirements:
        assert requirement["level"] in requirements_index.LEVELS
        assert requirement["section"]
        assert requirement["level"] in requirement["sentence"]


def test_extractor_rejects_untagged_normative_text():
    with pytest.raises(ValueError, match="untagged"):
        requirements_index.extract("## A\n\nA decoder **MUST** do this.\n")


def test_extractor_rejects_a_repeated_id():
    with pytest.raises(ValueError, match="twice"):
        requirements_index.extract("## A\n\n[SCML-X-1] One **MUST** a.\n\n[SCML-X-1] Two **MUST** b.\n")


def test_extractor_reads_level_section_and_sentence():
    text = "## Sec\n\n[SCML-X-1] A file **SHOULD NOT** be large.\n- [SCML-X-2] A list item **MAY** say so.\n"
    assert requirements_index.extract(text) == [
        {"id": "SCML-X-1", "level": "SHOULD NOT", "section": "Sec", "sentence": "A file SHOULD NOT be large."},
        {"id": "SCML-X-2", "level": "MAY", "section": "Sec", "sentence": "A list item MAY say so."},
    ]
