"""Build the conformance suite's files and manifest from their definitions.

File cases come from the specification's examples (valid) and from
``conformance/file_cases.json`` (one defect each); decoder cases are small
files with known coefficient patterns, built with ``tools/gltf_builder.py``,
whose expected images are computed by ``reference_decoder.py`` from the
specification's formulas.  Everything is self-contained (data URIs).

Usage: ``python conformance/tools/build_cases.py``.
"""
from __future__ import annotations

import base64
import copy
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SUITE = HERE.parent
ROOT = SUITE.parent
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(HERE))
from gltf_builder import Builder, png_bytes  # noqa: E402
import reference_decoder  # noqa: E402

SUITE_VERSION = "0.1"
WIDTH, HEIGHT = 8, 4
LIGHTS = [[0.3, 0.2, 0.932738], [-0.6, 0.1, 0.793725], [math.sin(1.56), 0.0, math.cos(1.56)], [0.0, -0.5, 0.866025]]
DECODER_TOLERANCE = 1 / 1024  # SCML-CONF-3
CODE_REQUIREMENTS = None


def inline(document: dict, folder: Path) -> dict:
    """Replace every external uri by a data URI so that a case is one file."""
    for image in document.get("images", []):
        if "uri" in image and not image["uri"].startswith("data:"):
            mime = "image/jpeg" if image["uri"].endswith(".jpg") else "image/png"
            image["uri"] = f"data:{mime};base64," + base64.b64encode((folder / image["uri"]).read_bytes()).decode()
    for buffer in document.get("buffers", []):
        if "uri" in buffer and not buffer["uri"].startswith("data:"):
            buffer["uri"] = "data:application/octet-stream;base64," + base64.b64encode((folder / buffer["uri"]).read_bytes()).decode()
    annotations = document.get("extensions", {}).get("EXT_scml", {}).get("annotations")
    if annotations and "uri" in annotations:
        external = json.loads((folder / annotations.pop("uri")).read_text())
        annotations.setdefault("items", []).extend(external)
    return document


def _walk(document, pointer):
    parts = [p.replace("~1", "/").replace("~0", "~") for p in pointer.strip("/").split("/")]
    parent = document
    for part in parts[:-1]:
        parent = parent[int(part)] if isinstance(parent, list) else parent[part]
    return parent, (int(parts[-1]) if isinstance(parent, list) else parts[-1])


def apply(document: dict, case: dict) -> dict:
    for pointer, value in case.get("set", []):
        parent, key = _walk(document, pointer)
        parent[key] = copy.deepcopy(value)
    for pointer in case.get("delete", []):
        parent, key = _walk(document, pointer)
        del parent[key]
    if "truncate" in case:
        parent, key = _walk(document, case["truncate"][0])
        parent[key] = parent[key][:case["truncate"][1]]
    if "append" in case:
        parent, key = _walk(document, case["append"][0])
        parent[key].append(copy.deepcopy(case["append"][1]))
    if "png_chunk" in case:
        image, tag = case["png_chunk"]
        document["images"][image]["uri"] = _with_chunk(document["images"][image]["uri"], tag.encode())
    return document


def _with_chunk(uri: str, tag: bytes) -> str:
    """A PNG data URI with an ancillary chunk (for example gAMA) inserted after IHDR."""
    import struct
    import zlib
    data = base64.b64decode(uri.split(",", 1)[1])
    payload = {b"gAMA": struct.pack(">I", 45455), b"sRGB": b"\x00"}.get(tag, b"")
    chunk = struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload) & 0xFFFFFFFF)
    data = data[:33] + chunk + data[33:]
    return "data:image/png;base64," + base64.b64encode(data).decode()


def example_document(name: str) -> dict:
    folder = EXAMPLES / name
    return inline(json.loads((folder / f"{name}.gltf").read_text()), folder)


def _write(path: Path, document: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1) + "\n")


def _finish(builder: Builder) -> dict:
    """The builder's document with every resource inlined."""
    folder = Path(tempfile.mkdtemp(prefix="scml-case-"))
    builder.write(folder)
    document = inline(json.loads((folder / f"{builder.name}.gltf").read_text()), folder)
    for file in folder.iterdir():
        file.unlink()
    folder.rmdir()
    return document


def _planes(builder: Builder, rng, count: int, bits: int, constant_first: float | None = None, jpeg: bool = False,
            tile_width: int = WIDTH) -> list:
    """Random texels for ``count`` coefficients, 3 per RGB plane (remainder as grey planes)."""
    levels = (1 << bits) - 1
    dtype = np.uint16 if bits == 16 else np.uint8
    planes = []
    groups = [list(range(i, min(i + 3, count))) for i in range(0, count - count % 3, 3)] + \
             [[i] for i in range(count - count % 3, count)]
    for group in groups:
        texels = rng.integers(0, levels + 1, size=(HEIGHT, tile_width, len(group))).astype(dtype)
        offset = [round(float(rng.uniform(-0.1, 0.2)), 6) for _ in group]
        scale = [round(float(rng.uniform(0.05, 0.35)), 6) for _ in group]
        if constant_first is not None and 0 in group:
            offset[group.index(0)], scale[group.index(0)] = constant_first, 0.3
        if jpeg:
            # smooth texels, as real coefficient planes are: JPEG of noise would say nothing about decoders
            ramp = np.linspace(0, 1, WIDTH)[None, :, None] * np.linspace(0.3, 1, HEIGHT)[:, None, None]
            texels = np.rint(ramp * rng.uniform(100, 255, size=len(group))).astype(np.uint8)
            image = builder.jpeg_image(texels if len(group) == 3 else texels[..., 0])
        else:
            image = builder.image(texels if len(group) == 3 else texels[..., 0])
        plane = {"texture": {"index": image}, "coefficients": group, "offset": offset, "scale": scale}
        if bits == 16:
            plane["bitDepth"] = 16
        planes.append(plane)
    return planes


def _lights_acquisition(directions) -> dict:
    return {"lights": [{"direction": [round(float(v), 6) for v in d]} for d in directions]}


def decoder_case(name: str, seed: int) -> tuple[dict, list]:
    rng = np.random.default_rng(seed)
    builder = Builder(name)
    kind, _, rest = name.partition("-")
    bits = 16 if name.endswith("16") else 8
    requirements = ["SCML-QUANT-1", "SCML-QUANT-5", "SCML-QUANT-10", "SCML-MODEL-1", "SCML-MODEL-3", "SCML-CONF-3",
                    "SCML-COMPAT-4"]
    directions = np.array([[math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]
                           for e in (math.radians(30), math.radians(60)) for a in np.linspace(0, 2 * math.pi, 6, endpoint=False)])
    builder.root["acquisitions"] = [_lights_acquisition(directions)]
    extension = {}
    if kind == "ptm":
        color_model = "rgb" if "rgb" in rest else "lrgb"
        count = 18 if color_model == "rgb" else 9
        model = {"id": "m", "type": "ptm", "colorModel": color_model, "planes": _planes(builder, rng, count, bits)}
        requirements += ["SCML-PTM-1", "SCML-PTM-2" if color_model == "rgb" else "SCML-PTM-3"]
    elif kind == "tiles":
        tiles = []
        for x in (0, WIDTH // 2):
            model = {"id": "m", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits, tile_width=WIDTH // 2)}
            tiles.append((x, 0, WIDTH // 2, HEIGHT, {"models": [model]}, None, None))
        builder.add_view(WIDTH, HEIGHT, {}, tiles=tiles, acquisition=0)
        return _finish(builder), requirements + ["SCML-HSH-1", "SCML-TILE-2", "SCML-TILE-3", "SCML-TILE-4"]
    elif kind == "compat":
        unsupported = {"id": "future", "type": "ptm", "colorModel": "spectral", "planes": _planes(builder, rng, 3, bits)}
        model = {"id": "m", "type": "hsh", "order": 1, "planes": _planes(builder, rng, 12, bits)}
        extension["models"] = [unsupported, model]
        builder.add_view(WIDTH, HEIGHT, extension, acquisition=0)
        return _finish(builder), requirements + ["SCML-COMPAT-1", "SCML-COMPAT-2", "SCML-HSH-1"]
    elif kind == "hsh":
        order = int(rest[0])
        jpeg = rest.endswith("jpeg")
        model = {"id": "m", "type": "hsh", "order": order,
                 "planes": _planes(builder, rng, 3 * (order + 1) ** 2, bits, jpeg=jpeg)}
        requirements += ["SCML-HSH-1", "SCML-HSH-2", "SCML-HSH-3"] + (["SCML-CONF-4"] if jpeg else [])
    elif kind == "rbf":
        ycc = "ycc" in rest or "ycocg" in rest
        fallback = "fallback" in rest
        if fallback:
            directions = reference_decoder_directions(1001)
            builder.root["acquisitions"] = [_lights_acquisition(directions)]
        components = [2, 1, 1] if ycc else [3]
        n = len(directions)
        size = sum((k + 1) * n for k in components) if ycc else (components[0] + 1) * n * 3
        basis = [round(float(v), 6) for v in rng.uniform(-0.3, 0.6, size)]
        model = {"id": "m", "type": "rbf", "colorModel": ("ycocg" if "ycocg" in rest else "ycc") if ycc else "rgb", "components": components,
                 "sigma": 100.0 if fallback else 0.5, "cutoff": 0.001, "basis": basis,
                 "planes": _planes(builder, rng, sum(components), bits)}
        requirements += ["SCML-RBF-1", "SCML-RBF-3", "SCML-RBF-4", "SCML-RBF-5"] + (["SCML-RBF-2"] if fallback else [])
    elif kind == "bilinear":
        resolution = 5
        components = [2, 1, 1] if "ycocg" in rest else [3]
        nodes = resolution * resolution
        size = sum((k + 1) * nodes for k in components) if len(components) == 3 else (components[0] + 1) * nodes * 3
        basis = [round(float(v), 6) for v in rng.uniform(-0.3, 0.6, size)]
        model = {"id": "m", "type": "bilinear", "colorModel": "ycocg" if len(components) == 3 else "rgb",
                 "components": components, "resolution": resolution, "basis": basis,
                 "planes": _planes(builder, rng, sum(components), bits)}
        requirements += ["SCML-BLN-1", "SCML-BLN-2"]
    elif kind == "lambertian":
        normals = rng.normal(size=(HEIGHT, WIDTH, 3))
        normals[..., 2] = np.abs(normals[..., 2]) + 0.5
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        albedo = rng.integers(0, 256, size=(HEIGHT, WIDTH, 3)).astype(np.uint8)
        base = builder.image(albedo)
        normal = builder.image(np.rint((normals + 1) / 2 * 255).astype(np.uint8))
        extension["maps"] = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": base}},
                             {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal}}]
        model = {"id": "m", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
        requirements += ["SCML-LAMB-1", "SCML-MAP-1", "SCML-MAP-3", "SCML-CONF-5"]
        builder.add_view(WIDTH, HEIGHT, {"models": [model], **extension}, base_color=base, normal=normal, acquisition=0)
        return _finish(builder), requirements
    extension["models"] = [model]
    builder.add_view(WIDTH, HEIGHT, extension, acquisition=0)
    return _finish(builder), requirements


def reference_decoder_directions(count: int) -> np.ndarray:
    """``count`` directions spread over the upper hemisphere (a Fibonacci spiral)."""
    i = np.arange(count) + 0.5
    z = 1 - i / count * 0.9
    azimuth = math.pi * (3 - math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(azimuth), r * np.sin(azimuth), z], -1)


DECODER_CASES = ["ptm-rgb-8", "ptm-lrgb-16", "hsh-1-8", "hsh-2-16", "hsh-3-16", "hsh-2-jpeg", "rbf-rgb-16",
                 "rbf-ycc-8", "rbf-fallback-8", "lambertian-8", "tiles-hsh1-8", "compat-unknown-colour-model-8",
                 "rbf-ycocg-8", "bilinear-rgb-16", "bilinear-ycocg-8"]


def jpeg_tolerance(document: dict, light) -> float:
    """SCML-CONF-4: 1/1024 plus one 8-bit level of every coefficient times its basis function."""
    model = document["materials"][0]["extensions"]["EXT_scml"]["models"][0]
    n = (model["order"] + 1) ** 2
    l = np.asarray(light) / np.linalg.norm(light)
    basis = np.abs(reference_decoder.hsh_terms(l, n))
    per_channel = [0.0, 0.0, 0.0]
    for plane in model["planes"]:
        for channel, index in enumerate(plane["coefficients"]):
            per_channel[index // n] += abs(plane["scale"][channel]) * basis[index % n] / 255
    return DECODER_TOLERANCE + max(per_channel)


def _requirements_of(codes: list[str]) -> list[str]:
    registry = ROOT / "validator" / "ISSUES.md"
    table = {}
    for line in registry.read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].isupper():
            table[cells[0]] = [r.strip() for r in cells[3].split(",")]
    return sorted({r for code in codes for r in table.get(code, [])})


def build(out: Path = SUITE) -> dict:
    """Write every case file under ``out`` and return the manifest."""
    cases = []
    for path in sorted(EXAMPLES.glob("*/*.gltf")):
        name = path.stem
        target = out / "files" / "valid" / f"{name}.gltf"
        _write(target, example_document(name))
        cases.append({"id": f"valid-{name}", "kind": "file", "path": str(target.relative_to(out)), "valid": True,
                      "required": True, "description": f"The specification's {name} example.",
                      "requirements": ["SCML-CONF-1"], "errors": []})
    definitions = json.loads((SUITE / "file_cases.json").read_text())["cases"]
    for case in definitions:
        document = apply(example_document(case["base"]), case)
        target = out / "files" / "invalid" / f"{case['name']}.gltf"
        _write(target, document)
        severity = case.get("severity", 0)
        entry = {"id": case["name"], "kind": "file", "path": str(target.relative_to(out)),
                 "valid": severity != 0 and not case.get("also"),
                 "required": severity == 0, "description": f"{case['base']} example with one defect: {case['name'].replace('-', ' ')}.",
                 "requirements": sorted(set(_requirements_of([case["code"]])) | set(case.get("requirements", []))),
                 "errors": [{"code": case["code"], "pointer": case["pointer"], "severity": severity}],
                 "alsoAllowed": case.get("also", [])}
        cases.append(entry)
    for index, name in enumerate(DECODER_CASES):
        document, requirements = decoder_case(name, seed=100 + index)
        folder = out / "decoder" / name
        _write(folder / f"{name}.gltf", document)
        expected = []
        for l_index, light in enumerate(LIGHTS):
            values = reference_decoder.evaluate(folder / f"{name}.gltf", light)
            image = folder / f"expected_{l_index}.png"
            image.write_bytes(png_bytes(np.rint(values * 65535).astype(np.uint16)))
            entry = {"light": light, "image": str(image.relative_to(out))}
            if name.endswith("jpeg"):
                entry["tolerance"] = round(jpeg_tolerance(document, light), 8)
            expected.append(entry)
        cases.append({"id": f"decoder-{name}", "kind": "decoder", "path": str((folder / f"{name}.gltf").relative_to(out)),
                      "valid": True, "required": True, "description": f"Decoder case {name}: known coefficient patterns, four lights "
                      "(one beyond the HSH clamp).", "requirements": sorted(set(requirements)),
                      "tolerance": DECODER_TOLERANCE, "expected": expected})
    return {"suite": "EXT_scml conformance", "version": SUITE_VERSION, "cases": cases}


def render(manifest: dict) -> str:
    return json.dumps(manifest, indent=1) + "\n"


def main() -> int:
    manifest = build()
    (SUITE / "manifest.json").write_text(render(manifest))
    print(f"{len(manifest['cases'])} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
