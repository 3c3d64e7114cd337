"""Write the golden cases of ``validator/tests/golden/``: self-contained inputs (data URIs) next to their reports.

Each case is an example of the specification with at most one edit. Run
``python validator/tests/make_golden.py`` to write inputs; with ``--reports``
it also (re)writes the expected reports, which must then be reviewed by hand
before committing: the test compares reports whole.
"""
from __future__ import annotations

import base64
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parents[1] / "spec" / "EXT_scml" / "examples"
GOLDEN = HERE / "golden"
CASES = {
    "valid-lambertian": ("lambertian", []),
    "valid-hsh2-16bit": ("hsh2_16bit", []),
    "extension-required": ("lambertian", [("/extensionsRequired", ["EXT_scml"])]),
    "hsh-order-mismatch": ("hsh1_8bit", [("/materials/0/extensions/EXT_scml/models/0/order", 3)]),
    "selector-outside-view": ("annotations", [("/extensions/EXT_scml/annotations/items/0/target/selector/value", "xywh=pixel:7,3,4,4")]),
    "unexpected-property-and-unknown-model": ("lambertian", [("/extensions/EXT_scml/futureProperty", {"a": 1}),
                                                             ("/materials/0/extensions/EXT_scml/models/0/type", "neuralRti")]),
}


def inline(example: str) -> dict:
    folder = EXAMPLES / example
    document = json.loads((folder / f"{example}.gltf").read_text())
    for image in document.get("images", []):
        image["uri"] = "data:image/png;base64," + base64.b64encode((folder / image["uri"]).read_bytes()).decode()
    for buffer in document.get("buffers", []):
        buffer["uri"] = "data:application/octet-stream;base64," + base64.b64encode((folder / buffer["uri"]).read_bytes()).decode()
    annotations = document.get("extensions", {}).get("EXT_scml", {}).get("annotations")
    if annotations and "uri" in annotations:
        annotations.pop("uri")  # keep the case self-contained
    return document


def patch(document: dict, pointer: str, value) -> None:
    parts = pointer.strip("/").split("/")
    target = document
    for part in parts[:-1]:
        target = target[int(part)] if isinstance(target, list) else target[part]
    target[int(parts[-1]) if isinstance(target, list) else parts[-1]] = value


def main() -> int:
    sys.path.insert(0, str(HERE.parents[0]))
    GOLDEN.mkdir(exist_ok=True)
    for name, (example, edits) in CASES.items():
        document = inline(example)
        for pointer, value in edits:
            patch(document, pointer, value)
        path = GOLDEN / f"{name}.gltf"
        path.write_text(json.dumps(document, indent=1) + "\n")
        if "--reports" in sys.argv:
            from scml_validator import validate_file
            report = validate_file(path)
            report.pop("validatorVersion")
            (GOLDEN / f"{name}.report.json").write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
