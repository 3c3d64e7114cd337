"""Benchmark: opening EXT_scml files in the web viewer (headless Chromium, SwiftShader WebGL 2, no GPU).

Files, each as ``.glb`` and as ``.gltf`` with external images:

* ``tablet-ptm``: the real LRGB tablet (../shared/data/ptm/tablet1.ptm) tiled to 2310×2310, the 48 MB-class PTM
  of ``bench/import_speed.py``, through ``scml import``;
* ``hsh-rti``: a 64 MB-class HSH RTI (16 terms, 1155×1155): the real capture realrti/item1 fitted with HSH order 3,
  exported with ``scml export --to rti`` and tiled, through ``scml import``;
* ``capture-every-model``: realrti/item1 encoded with every model (``scml encode --models
  ptm,ptm-lrgb,hsh1,hsh2,hsh3,rbf,rbf-ycc,ps``);
* ``tablet-ptm-pyramid``: the tablet PTM through ``scml import --pyramid always`` (``.gltf`` only: a pyramid's tiles
  are files beside it), whose first frame needs only its base level (1155², SCML-PYR-3).

``bench/viewer_load.mjs`` measures, per file, ``first_frame_ms`` (navigation start to the first relit frame, median
of 5 cold loads; drawn from browser-resized previews when the view is larger than the screen), ``exact_frame_ms``
(the first frame from the exact full-resolution textures), ``first_frame_bytes`` (the file's bytes fetched by the
first frame), ``relight_ms_per_mp`` (median frame time after a light change, per megapixel) and the floor in the
same run (fetching the file and decoding its images in the page).  Writes ``bench/results/viewer_load.json`` (or
``--output``).
pixel+'s published times for the same classes of file: 42.4 s (48 MB LRGB PTM) and 56.9 s (64 MB HSH RTI).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from viewer_bench import add_output_argument, run_browser_half, write_record

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
CAPTURE = DATA / "realrti" / "item1"
RTI_SIDE = 1155  # 1155² px × 16 terms × 3 bytes ≈ 64 MB
PIXEL_PLUS_SECONDS = {"tablet-ptm": 42.4, "hsh-rti": 56.9}
sys.path.insert(0, str(ROOT / "bench"))


def scml(*arguments: str) -> None:
    subprocess.run([sys.executable, "-m", "scml.cli", *arguments], check=True, capture_output=True)


def mirrored_tile(array: np.ndarray, side: int) -> np.ndarray:
    """Tile an H×W×… array mirrored (so tiles meet smoothly) and crop it to side×side."""
    row = np.concatenate([array, array[:, ::-1]] * (side // (2 * array.shape[1]) + 1), axis=1)
    return np.concatenate([row, row[::-1]] * (side // (2 * array.shape[0]) + 1), axis=0)[:side, :side]


def hsh_rti(every_model: Path, path: Path) -> None:
    """The capture's HSH order-3 model as an .rti, tiled to RTI_SIDE² pixels."""
    from scml.legacy.rti import RTIFile, read_rti, write_rti
    small = path.with_name("small.rti")
    scml("export", str(every_model), "--to", "rti", "--model", "hsh3", "-o", str(small))
    rti = read_rti(small)
    texels = mirrored_tile(rti.texels, RTI_SIDE)  # H×W×3×terms
    write_rti(path, RTIFile(rti.rti_type, RTI_SIDE, RTI_SIDE, rti.scale, rti.bias, np.ascontiguousarray(texels), rti.basis_type))
    small.unlink()


def build(folder: Path) -> list[str]:
    """Make every benchmark file under ``folder``; returns their paths relative to it."""
    from import_speed import tablet_source
    sources = {}
    if tablet_source(folder / "tablet.ptm"):
        sources["tablet-ptm"] = folder / "tablet.ptm"
    else:
        print(f"note: {DATA / 'ptm' / 'tablet1.ptm'} absent; no PTM file", file=sys.stderr)
    files = []
    if (CAPTURE / "dirs.lp").exists():
        every = folder / "capture-every-model.glb"
        scml("encode", str(CAPTURE), "-o", str(every), "--models", "ptm,ptm-lrgb,hsh1,hsh2,hsh3,rbf,rbf-ycc,ps")
        files.append(every.name)
        (folder / "capture-every-model").mkdir(exist_ok=True)
        scml("encode", str(CAPTURE), "-o", str(folder / "capture-every-model" / "capture-every-model.gltf"),
             "--models", "ptm,ptm-lrgb,hsh1,hsh2,hsh3,rbf,rbf-ycc,ps")
        files.append("capture-every-model/capture-every-model.gltf")
        hsh_rti(every, folder / "hsh.rti")
        sources["hsh-rti"] = folder / "hsh.rti"
    else:
        print(f"note: {CAPTURE} absent; no real-capture or HSH RTI file", file=sys.stderr)
    for name, source in sources.items():
        scml("import", str(source), "-o", str(folder / f"{name}.glb"))
        files.append(f"{name}.glb")
        (folder / name).mkdir(exist_ok=True)
        scml("import", str(source), "-o", str(folder / name / f"{name}.gltf"))
        files.append(f"{name}/{name}.gltf")
    if "tablet-ptm" in sources:
        pyramid = folder / "tablet-ptm-pyramid" / "tablet-ptm-pyramid.gltf"
        pyramid.parent.mkdir(exist_ok=True)
        scml("import", str(sources["tablet-ptm"]), "--pyramid", "always", "-o", str(pyramid))
        files.append(f"{pyramid.parent.name}/{pyramid.name}")
    return sorted(files, key=lambda f: (Path(f).stem, f.endswith(".gltf")))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="build the files in DIR and keep them (a later run reuses them) instead of a temporary folder")
    add_output_argument(parser, "viewer_load")
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="scml-viewer-bench-") as temporary:
        folder = arguments.keep.resolve() if arguments.keep else Path(temporary)
        listing = folder / "files.json"
        if arguments.keep and listing.exists():
            files = json.loads(listing.read_text())
        else:
            folder.mkdir(parents=True, exist_ok=True)
            files = build(folder)
            listing.write_text(json.dumps(files))
        sources = {"tablet-ptm": folder / "tablet.ptm", "hsh-rti": folder / "hsh.rti"}  # legacy bytes beside each
        source_bytes = {name: path.stat().st_size for name, path in sources.items() if path.exists()}
        records = run_browser_half("viewer_load.mjs", str(folder), *files)
    for record in records:
        name = Path(record["file"]).stem.removesuffix("-pyramid")
        if name in PIXEL_PLUS_SECONDS:
            record["legacy_source_bytes"] = source_bytes.get(name)
            record["pixel_plus_published_s"] = PIXEL_PLUS_SECONDS[name]
            record["speedup_vs_pixel_plus"] = round(PIXEL_PLUS_SECONDS[name] * 1000 / record["first_frame_ms"], 1)
        record["ratio_to_floor"] = round(record["first_frame_ms"] / max(1, record["floor_ms"]), 2)
    write_record("viewer_load", arguments.output, records=records)
    print(f"{'file':48s} {'MB':>7s} {'1st MB':>7s} {'first frame':>12s} {'exact':>8s} {'floor':>8s} {'relight':>11s}  pixel+")
    for record in records:
        legacy = f"{record['pixel_plus_published_s']} s" if "pixel_plus_published_s" in record else ""
        print(f"{record['file']:48s} {record['bytes'] / 1e6:7.1f} {record['first_frame_bytes'] / 1e6:7.1f} "
              f"{record['first_frame_ms']:9d} ms {record['exact_frame_ms']:5d} ms {record['floor_ms']:5d} ms "
              f"{record['relight_ms_per_mp']:7.1f} ms/MP  {legacy}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
