"""The JSON Schemas: valid draft 2020-12, Khronos conventions, positive and negative cases."""
import json
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator
from scml_validator import schema_registry

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "schemas"
EXAMPLES = sorted((ROOT / "spec" / "EXT_scml" / "examples").glob("*/*.gltf"))
NEGATIVE = json.loads((Path(__file__).parent / "schema_negative_cases.json").read_text(encoding="utf-8"))["cases"]
EXT_SCHEMAS = sorted(path.name for path in SCHEMAS.glob("*.schema.json"))


@pytest.mark.parametrize("path", sorted(SCHEMAS.rglob("*.schema.json")), ids=lambda p: p.name)
def test_schema_is_valid_draft_2020_12_with_its_file_name_as_id(path):
    schema = json.loads(path.read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$id"] == path.name


@pytest.mark.parametrize("name", EXT_SCHEMAS)
def test_extension_schemas_follow_khronos_conventions(name):
    schema = json.loads((SCHEMAS / name).read_text(encoding="utf-8"))
    assert schema.get("additionalProperties") is not False, "additional properties are allowed, as in core glTF"
    assert schema.get("title") and schema.get("description")
    for prop_name, prop in schema.get("properties", {}).items():
        if prop_name != "type" or "const" not in prop:
            assert prop.get("description"), f"{name}: {prop_name} has no description"
        enum_entries = prop.get("anyOf", [])
        # The W3C annotation subset fixes the W3C vocabulary ("Annotation"); only EXT_scml enums are open.
        if name != "annotation.schema.json" and any("const" in entry for entry in enum_entries) and all(isinstance(e.get("const", ""), str) for e in enum_entries):
            assert {"type": "string"} in enum_entries, f"{name}: {prop_name} is a closed enum; Khronos enums are open"
    # A W3C annotation is JSON-LD, not a glTF object; the model type schemas only refine model.schema.json.
    if name != "annotation.schema.json" and (not name.startswith("model.") or name == "model.schema.json"):
        bases = [entry.get("$ref") for entry in schema.get("allOf", [])]
        assert bases and bases[0] in ("glTFProperty.schema.json", "glTFChildOfRootProperty.schema.json")


@pytest.mark.parametrize("name", EXT_SCHEMAS)
def test_every_schema_has_a_negative_case(name):
    assert any(case["schema"] == name for case in NEGATIVE)


@pytest.mark.parametrize("case", NEGATIVE, ids=lambda c: f"{c['schema']}: {c['description']}")
def test_negative_case_fails_for_the_intended_keyword(case):
    errors = list(schema_registry.validator_for(case["schema"]).iter_errors(case["data"]))
    assert errors, "the case validates but should not"
    assert case["keyword"] in {error.validator for error in errors}, [e.message for e in errors]


def test_an_unknown_model_type_and_property_are_allowed():
    model = {"id": "n", "type": "neuralRti", "network": {"layers": 3}}
    assert not list(schema_registry.validator_for("model.schema.json").iter_errors(model))


def extension_objects(gltf):
    yield "glTF.EXT_scml.schema.json", gltf["extensions"]["EXT_scml"]
    for material in gltf.get("materials", []):
        if "EXT_scml" in material.get("extensions", {}):
            yield "material.EXT_scml.schema.json", material["extensions"]["EXT_scml"]


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_validates_against_the_schemas(path):
    gltf = json.loads(path.read_text(encoding="utf-8"))
    checked = 0
    for schema_name, instance in extension_objects(gltf):
        errors = list(schema_registry.validator_for(schema_name).iter_errors(instance))
        assert not errors, [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in errors]
        checked += 1
    assert checked >= 2


def test_examples_cover_every_model_type_and_feature():
    names = {path.stem for path in EXAMPLES}
    assert {"ptm_rgb", "ptm_lrgb", "hsh1_8bit", "hsh2_16bit", "hsh3_8bit", "rbf_rgb", "rbf_ycc", "lambertian",
            "metadata", "annotations", "multispectral", "six_views", "tiles"} <= names
