"""Write ``docs/examples.md``: every example of the specification with what it holds and links to its files.

Generated from the example files themselves (``spec/EXT_scml/examples/``);
run ``python tools/examples_page.py`` (``make generated`` does) after the
examples change; ``--check`` exits 1 when the committed page is stale.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
PAGE = ROOT / "docs" / "examples.md"
WHAT = {
    "annotations": "W3C annotations (fragment and SVG selectors) and a raster annotation layer",
    "bilinear": "a bilinear PCA model (Relight's octahedral light grid)",
    "hsh1_8bit": "a first-order HSH model, 8-bit planes",
    "hsh2_16bit": "a second-order HSH model, 16-bit planes",
    "hsh3_8bit": "a third-order HSH model, 8-bit planes",
    "lambertian": "photometric stereo: normal and albedo maps as a Lambertian model",
    "metadata": "descriptive metadata (Dublin Core in KHR_xmp_json_ld)",
    "multispectral": "several spectral bands, one-channel models",
    "ptm_lrgb": "a PTM with luminance coefficients and one colour per pixel",
    "ptm_rgb": "a PTM with six coefficients per colour channel",
    "rbf_rgb": "a PCA-RBF model in RGB",
    "rbf_ycc": "a PCA-RBF model in YCbCr with fewer chroma components",
    "six_views": "six sides of an object on a cube net",
    "tiles": "one view split into tiles",
    "pyramid": "a 600 x 400 PTM view with DeepZoom levels (tiles of 254 + 1 overlap)",
}


def summary(gltf: dict) -> str:
    root = gltf.get("extensions", {}).get("EXT_scml", {})
    models = [m for material in gltf.get("materials", []) for m in material.get("extensions", {}).get("EXT_scml", {}).get("models", [])]
    kinds = sorted({m.get("type", "?") for m in models})
    parts = [f"{len(root.get('views', []))} view(s)", "models: " + (", ".join(kinds) or "none")]
    if root.get("bands"):
        parts.append(f"{len(root['bands'])} band(s)")
    return "; ".join(parts)


def render() -> str:
    lines = ["# Examples", "", "Generated from `spec/EXT_scml/examples/` by `tools/examples_page.py`; do not edit by hand.", "",
             "One small valid file per model and feature. Each `.gltf` has its `.bin` and PNG files beside it; every one passes "
             "the Khronos glTF-Validator and `scml-validate`, and any glTF viewer shows its fallback material.", "",
             "| example | what it shows | contents | files |", "|---|---|---|---|"]
    for folder in sorted(p for p in EXAMPLES.iterdir() if p.is_dir()):
        main = folder / f"{folder.name}.gltf"
        if not main.is_file():
            continue
        gltf = json.loads(main.read_text(encoding="utf-8"))
        files = sorted(p.name for p in folder.iterdir() if p.is_file())
        size = sum((folder / name).stat().st_size for name in files)
        link = f"spec/EXT_scml/examples/{folder.name}/{main.name}"
        lines.append(f"| [{folder.name}]({link}) | {WHAT.get(folder.name, '')} | {summary(gltf)} | "
                     f"{len(files)} files, {size / 1024:.1f} KiB |")
    lines += ["", "The JSON Schemas behind them are listed in the [schema reference](reference/index.md).", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when docs/examples.md is stale, writing nothing")
    args = parser.parse_args(argv)
    text = render()
    if PAGE.exists() and PAGE.read_text(encoding="utf-8") == text:
        return 0
    if args.check:
        print("stale: docs/examples.md (run python tools/examples_page.py)", file=sys.stderr)
        return 1
    PAGE.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
