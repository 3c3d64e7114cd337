"""The property tables and the schema reference are generated from the schemas."""
from pathlib import Path

import schema_docs

ROOT = Path(__file__).resolve().parents[2]


def test_property_tables_and_reference_pages_are_fresh():
    stale = [str(path.relative_to(ROOT)) for path, text in schema_docs.generated_files().items()
             if not path.exists() or path.read_text(encoding="utf-8") != text]
    assert not stale, f"stale generated files {stale}: run python tools/schema_docs.py"


def test_every_schema_has_a_table_in_the_spec():
    spec = (ROOT / "spec" / "EXT_scml" / "README.md").read_text(encoding="utf-8")
    for name in schema_docs.load_schemas():
        assert f"<!-- BEGIN PROPERTIES {name} -->" in spec, f"{name} has no properties table in the spec"


def test_a_table_lists_required_properties_and_defaults():
    schemas = schema_docs.load_schemas()
    table = schema_docs.properties_table(schemas["model.hsh.schema.json"], schemas)
    assert "| **order** | `integer` |" in table and "| Yes |" in table
    table = schema_docs.properties_table(schemas["plane.schema.json"], schemas)
    assert 'No, default: `8`' in table
