"""The ``scml`` command line: a thin layer over the library functions.

Every failure caused by the input is one line on stderr and a non-zero exit
status (1 for bad input, 2 for bad usage); outputs are written atomically.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .errors import ScmlError, ScmlWarning

# numpy and everything heavier are imported by the commands that use them: `scml --version`, `--help` and argument
# errors then start in a tenth of the time (tests/test_startup_imports.py checks what each command loads).
if TYPE_CHECKING:
    import numpy as np

EXAMPLES = {
    "encode": """examples:
  scml encode photos/dirs.lp -o object.glb --models hsh2,ps
  scml encode photos/ -o object.gltf --models auto --bits 16 --metadata dc.json
  scml encode diligent/ballPNG -o ball.glb --models ps,rbf --jpeg 92""",
    "relight": """examples:
  scml relight object.glb --light 0.5,0.3,0.81 -o relit.png
  scml relight object.gltf --light 0,0,1 --model hsh2 --bits 16 -o front.png""",
    "maps": "example:\n  scml maps object.glb -o maps/",
    "info": "example:\n  scml info object.glb",
    "demo": "example:\n  scml demo --size 96",
    "validate": "example:\n  scml validate object.glb --format json",
    "refit": """examples:
  scml refit object.gltf -o object_v2.gltf
  scml refit object.glb -o object_rbf.glb --models rbf,ps""",
}
DIRECTION_OPTIONS = ("--light", "--view-light")


def _light(text: str) -> np.ndarray:
    import numpy as np
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z numbers, got {text!r}") from None
    if values.shape != (3,) or values[2] <= 0 or np.linalg.norm(values) < 1e-9:
        raise argparse.ArgumentTypeError(f"a light is three numbers X,Y,Z with Z > 0, got {text!r}")
    return values / np.linalg.norm(values)


def join_direction_values(argv: list[str]) -> list[str]:
    """``--light -0.7,0.2,0.7`` as ``--light=-0.7,0.2,0.7``: argparse reads a value starting with ``-`` as an option.

    Only a value made of numbers and commas is joined, so ``--light --help`` still means help.
    """
    joined, index = [], 0
    while index < len(argv):
        token = argv[index]
        following = argv[index + 1] if index + 1 < len(argv) else None
        if token in DIRECTION_OPTIONS and following is not None and following.startswith("-") and _numbers(following):
            joined.append(f"{token}={following}")
            index += 2
            continue
        joined.append(token)
        index += 1
    return joined


def _numbers(text: str) -> bool:
    try:
        return all(part.strip() and float(part) == float(part) for part in text.split(","))
    except ValueError:
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scml", description="EXT_scml reference tools: fit, encode, relight, inspect.")
    parser.add_argument("--version", action="version", version=f"scml {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    formatter = argparse.RawDescriptionHelpFormatter

    encode = sub.add_parser("encode", help="fit models to an acquisition and write an EXT_scml file",
                            epilog=EXAMPLES["encode"], formatter_class=formatter)
    encode.add_argument("acquisition", type=Path, help="a .lp file, a folder holding one, or a DiLiGenT-style folder")
    encode.add_argument("-o", "--output", type=Path, required=True, help="output .gltf (external files) or .glb")
    encode.add_argument("--models", default="hsh2,ps",
                        help="comma-separated: ptm, ptm-lrgb, hsh1, hsh2, hsh3, rbf, rbf-ycc, bilinear, ps, ps-ls, "
                             "auto (default: hsh2,ps)")
    encode.add_argument("--budget", type=float, metavar="BYTES_PER_PIXEL",
                        help="with --models auto: the most values per pixel the chosen model may store (bytes per "
                             "pixel at 8-bit planes: ps 6, hsh1 12, ptm 18, hsh2 27, bilinear 27, rbf 27, hsh3 48)")
    encode.add_argument("--bits", type=int, choices=(8, 16), default=8, help="bits per coefficient texel (default 8)")
    encode.add_argument("--light-falloff", choices=("none", "plane"), default="none",
                        help="photometric stereo: divide out each light's brightness falloff across the image, "
                             "estimated from the photos as a plane in log brightness (near lights; flattens "
                             "curved objects; default none)")
    encode.add_argument("--jpeg", type=int, metavar="QUALITY", help="store coefficient planes as JPEG of this quality (1-100)")
    encode.add_argument("--signal", choices=("srgb", "linear"), help="signal space of the input images (default: from the file type)")
    encode.add_argument("--metadata", type=Path, help="JSON of Dublin Core fields (title, creator, rights, ...)")
    encode.add_argument("--annotations", type=Path, help="W3C Web Annotation JSON (one, a list or a collection)")
    encode.add_argument("--maps", default="normal,albedo,ambient",
                        help="maps to store: normal, albedo, ambient, depth, or none (default: normal,albedo,ambient)")
    sources = encode.add_mutually_exclusive_group()
    sources.add_argument("--keep-sources", action="store_true",
                         help="copy the photographs and the light file, bytes unchanged, into the asset (a sources/ "
                              "folder beside a .gltf, the binary buffer of a .glb) so that 'scml refit' can re-process "
                              "them; by default only their file names and SHA-256 are recorded")
    sources.add_argument("--no-sources", action="store_true",
                         help="record nothing about the source files (not even names and SHA-256)")
    encode.add_argument("--style", help="viewer style: color, shaded, shadedExaggerated, sketch, specularEnhancement, normals, albedo, ambient, depth")
    encode.add_argument("--view-light", type=_light, metavar="X,Y,Z", help="initial viewer light direction")
    _pyramid_arguments(encode)

    relight = sub.add_parser("relight", help="render a model of a file at a light direction",
                             epilog=EXAMPLES["relight"], formatter_class=formatter)
    relight.add_argument("file", type=Path)
    relight.add_argument("--light", type=_light, required=True, metavar="X,Y,Z", help="light direction, Z > 0")
    relight.add_argument("--model", help="model id (default: the viewer's model, else the first supported)")
    relight.add_argument("--view", type=int, default=0, help="view index (default 0)")
    relight.add_argument("--level", type=int, metavar="L",
                         help="pyramid views only: the level to evaluate, 0 (1 x 1 pixel) to maxLevel = ceil(log2(max(width, "
                              "height))) (default maxLevel, the full view assembled from its tiles)")
    relight.add_argument("--region", type=_region, metavar="X,Y,W,H",
                         help="pyramid views only: the rectangle of the level to output, in level pixels, row 0 at the top "
                              "(default the whole level); only the tiles it meets are read")
    relight.add_argument("--bits", type=int, choices=(8, 16), default=8, help="bits per channel of the PNG (default 8)")
    relight.add_argument("--raw", action="store_true",
                         help="write the model output in its own signal space (no sRGB encoding of linear models)")
    relight.add_argument("-o", "--output", type=Path, required=True, help="output PNG (sRGB display values)")

    maps = sub.add_parser("maps", help="export normal, albedo, ambient and depth maps as PNG",
                          epilog=EXAMPLES["maps"], formatter_class=formatter)
    maps.add_argument("file", type=Path)
    maps.add_argument("-o", "--output", type=Path, required=True, help="output folder (created if missing)")
    maps.add_argument("--view", type=int, default=0, help="view index (default 0)")

    info = sub.add_parser("info", help="print what a file holds", epilog=EXAMPLES["info"], formatter_class=formatter)
    info.add_argument("file", type=Path)

    demo = sub.add_parser("demo", help="synthesise an acquisition, encode every model, validate, relight, compare",
                          epilog=EXAMPLES["demo"], formatter_class=formatter)
    demo.add_argument("--size", type=int, default=128, help="side of the synthetic image in pixels (default 128)")
    demo.add_argument("--seed", type=int, default=1, help="random seed of the scene (default 1)")
    demo.add_argument("--keep", type=Path, help="keep the demo's files in this folder")

    importer = sub.add_parser("import", help="convert a legacy PTM, RTI, Relight, WebRTIViewer or PLD file to EXT_scml without refitting",
                              epilog="examples:\n  scml import tablet.ptm -o tablet.glb\n  scml import coin.rti -o coin.glb\n"
                                     "  scml import tablet.zun -o tablet.glb\n  scml import object.scml -o object.glb\n"
                                     "  scml import relight_output/ -o coin.glb\n  scml import webrti/info.xml -o tablet.glb",
                              formatter_class=formatter)
    importer.add_argument("source", type=Path,
                          help="a .ptm (PTM 1.1/1.2: RGB, LUM, LRGB, JPEG_RGB, JPEG_LRGB), an .rti (HSH 4/9/16 terms, PTM), "
                               "a Relight web folder or its info.json (ptm, lptm, hsh, rbf, ycc; plain, DeepZoom or "
                               "tarzoom planes), a WebRTIViewer folder or its info.xml, a PLD .cun/.zun "
                               "(up to six sides, one or five spectral bands), a pixel+ glTF-like .gltf JSON or a pixel+ "
                               "single-file .scml zip")
    importer.add_argument("-o", "--output", type=Path, required=True, help="output .gltf or .glb")
    importer.add_argument("--no-maps", action="store_true",
                          help="do not derive normal, albedo and ambient maps (faster; generic viewers then show grey); "
                               "PLD files hold these maps, so nothing is derived for them either way")
    _pyramid_arguments(importer, "import")

    export = sub.add_parser("export", help="write an EXT_scml model back as a PTM, RTI, Relight web folder or PLD file",
                            epilog="examples:\n  scml export tablet.glb --to ptm -o tablet.ptm\n"
                                   "  scml export coin.glb --to rti -o coin.rti\n  scml export coin.glb --to relight -o coin_web/\n"
                                   "  scml export tablet.glb --to zun -o tablet.zun",
                            formatter_class=formatter)
    export.add_argument("file", type=Path)
    export.add_argument("--to", choices=("ptm", "rti", "relight", "zun", "cun"), required=True,
                        help="ptm: PTM 1.2 RGB/LRGB; rti: HSH (type 3) or rgb PTM (type 1); relight: a folder with "
                             "info.json and plane images for OpenLIME; zun/cun: a PLD file (zlib/bzip2) of the normal, "
                             "albedo and ambient maps of every view, for pixel+ and PLD tools")
    export.add_argument("--model", help="model id (default: the first model the target format can hold)")
    export.add_argument("--jpeg-quality", type=int, metavar="Q",
                        help="relight only: quality of the JPEG planes, 1-100 (default 95; the file's own JPEG planes "
                             "are copied unchanged unless Q is given). OpenLIME opens the folder with its 'image' layout")
    export.add_argument("--lossless", action="store_true",
                        help="relight only: exact 8-bit planes as PNG DeepZoom pyramids (plane_j.dzi), which OpenLIME "
                             "opens with its 'deepzoom' layout (its 'image' layout reads only plane_j.jpg)")
    export.add_argument("-o", "--output", type=Path, required=True, help="output file (ptm, rti, zun, cun) or folder (relight)")

    refit = sub.add_parser("refit", help="re-fit a file from the source photographs it keeps (see encode --keep-sources)",
                           epilog=EXAMPLES["refit"], formatter_class=formatter)
    refit.add_argument("file", type=Path, help="a .gltf or .glb written with --keep-sources")
    refit.add_argument("-o", "--output", type=Path, required=True,
                       help="output .gltf or .glb (it keeps the sources too; metadata, annotations and viewer settings are carried over)")
    refit.add_argument("--models", help="comma-separated models as for encode (default: the models the file holds)")
    refit.add_argument("--bits", type=int, choices=(8, 16), help="bits per coefficient texel (default: as in the file)")
    refit.add_argument("--jpeg", type=int, metavar="QUALITY", help="store coefficient planes as JPEG of this quality (1-100)")
    refit.add_argument("--maps", help="maps to store, as for encode (default: the maps the file holds)")

    bench = sub.add_parser("bench", help="speed against accuracy for every method, with charts and a failure-mode study",
                           epilog="examples:\n  scml bench --quick\n  scml bench -o bench/results", formatter_class=formatter)
    bench.add_argument("--quick", action="store_true", help="a run of about a minute (fewer settings and scenes)")
    bench.add_argument("-o", "--output", type=Path, default=Path("bench/results"), help="folder for results.json and charts")
    bench.add_argument("--size", type=int, default=96, help="side of the synthetic scene in pixels (default 96)")

    batch = sub.add_parser("batch", help="convert and validate a whole collection on Dask (resumable)",
                           epilog="examples:\n  scml batch scans/ -o converted/\n"
                                  "  scml batch scans/ -o converted/ --models hsh2 --workers 4\n"
                                  "  scml batch /shared/scans -o /shared/out --scheduler tcp://10.0.0.5:8786\n"
                                  "Rerunning skips the items whose inputs and options are unchanged; see report.json.",
                           formatter_class=formatter)
    batch.add_argument("source", type=Path, help="folder searched for .lp acquisitions, DiLiGenT-style folders and legacy files")
    batch.add_argument("-o", "--output", type=Path, required=True,
                       help="output folder: the mirrored .glb files, manifest (.scml-batch/) and report.json")
    batch.add_argument("--models", default="hsh2,ps", help="models fitted to acquisitions, as in scml encode (default: hsh2,ps)")
    batch.add_argument("--bits", type=int, choices=(8, 16), default=8, help="bits per coefficient texel (default 8)")
    batch.add_argument("--jpeg", type=int, metavar="QUALITY", help="JPEG coefficient planes of this quality (1-100)")
    batch.add_argument("--maps", default="normal,albedo,ambient", help="maps of encoded acquisitions, as in scml encode")
    batch.add_argument("--no-maps", action="store_true", help="legacy imports: do not derive normal, albedo and ambient maps")
    batch.add_argument("--workers", type=int, help="local worker processes (default: one per CPU core)")
    batch.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of a running Dask scheduler (tcp://host:8786) whose workers see the same paths")
    batch.add_argument("--retries", type=int, default=2,
                       help="attempts after a worker dies or a task fails unexpectedly (default 2)")

    validate = sub.add_parser("validate", help="run the independent validator (scml-validate)",
                              epilog=EXAMPLES["validate"], formatter_class=formatter, add_help=False)
    validate.add_argument("arguments", nargs=argparse.REMAINDER)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_direction_values(sys.argv[1:] if argv is None else list(argv)))
    warnings.simplefilter("default", ScmlWarning)
    warnings.showwarning = lambda message, *rest, **kw: print(f"scml: warning: {message}", file=sys.stderr)
    try:
        return COMMANDS[args.command](args)
    except BrokenPipeError:
        return _closed_pipe()
    except ScmlError as error:
        print(f"scml: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("scml: interrupted", file=sys.stderr)
        return 130
    except OSError as error:
        print(f"scml: error: {error.filename or ''}: {error.strerror or error}", file=sys.stderr)
        return 1
    except MemoryError:
        print("scml: error: out of memory (try a smaller image or a lower --models complexity)", file=sys.stderr)
        return 1
    except Exception as error:  # noqa: BLE001 - a bug must still end in one line, not a traceback
        if os.environ.get("SCML_TRACEBACK"):
            raise
        print(f"scml: internal error: {type(error).__name__}: {error} (set SCML_TRACEBACK=1 for details and report it)",
              file=sys.stderr)
        return 70


def _closed_pipe() -> int:
    """End quietly when the reader of stdout has gone (``scml info f | head``), as Unix tools do.

    Python would report the closed pipe again when it flushes stdout at exit,
    so stdout is pointed at /dev/null first; 141 is the status a shell shows
    for a process ended by SIGPIPE.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 141


def _read_json(path: Path, what: str):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ScmlError(f"{path}: cannot read {what} ({error})") from None


def _pyramid_arguments(parser, command: str = "encode") -> None:
    """The pyramid options that ``scml encode`` and ``scml import`` share."""
    from .pyramid.geometry import AUTO_THRESHOLD, DEFAULT_BUDGET_MIB, DEFAULT_OVERLAP, DEFAULT_TILE_SIZE

    extra = ("; PTM, RTI, Relight and WebRTIViewer sources (PLD and pixel+ are always flat)" if command == "import" else "")
    parser.add_argument("--pyramid", choices=("auto", "always", "never"), default="auto",
                        help=f"write the view as a streamed DeepZoom pyramid: auto (default) when its larger side "
                             f"exceeds {AUTO_THRESHOLD} px, always, or never{extra}")
    parser.add_argument("--tile-size", type=int, default=DEFAULT_TILE_SIZE, metavar="PX",
                        help=f"pyramid tile size without overlap (default {DEFAULT_TILE_SIZE})")
    parser.add_argument("--overlap", type=int, default=DEFAULT_OVERLAP, metavar="PX",
                        help=f"pyramid tile overlap on each side (default {DEFAULT_OVERLAP})")
    parser.add_argument("--memory-budget", type=int, default=DEFAULT_BUDGET_MIB, metavar="MIB",
                        help=(f"peak memory of a pyramid encode, the whole process, in MiB (default {DEFAULT_BUDGET_MIB})"
                              if command == "encode" else
                              f"working memory of a pyramid import's tiling in MiB (default {DEFAULT_BUDGET_MIB}); "
                              "the decoded legacy planes and the interpreter come on top"))


# Models whose encode begins with the shared full-size pass over the photos (PCA-RBF samples at a reduced size
# first, auto cross-validates first): for these the decoding can start before the fitting code is imported.
# In interleaved A/B runs on the idle machine (8 MP x 60, fresh processes) ptm (7.64 against 7.97 s, 4 rounds) and
# hsh2 (12.65 against 13.85 s, 3 rounds) were faster in every round.  Robust photometric stereo was left out while
# it gained nothing (hsh2,ps medians 21.9 against 17.3 s in one series, 15.5 against 15.5 s in another); since the
# pass folds on the decoder's idle core, hsh2,ps took 12.30-12.61 against 12.89-13.04 s (3 rounds, same bytes).
EARLY_DECODE_MODELS = ("ptm", "ptm-lrgb", "hsh1", "hsh2", "hsh3", "ps")
EARLY_DECODING = True


def cmd_encode(args) -> int:
    from .acquisition import open_acquisition
    from .atomic_write import check_output_path

    check_output_path(args.output)
    acquisition = None
    if EARLY_DECODING and not args.annotations and _early_decodable(args.models):
        # Importing the writer, the fitters and their compiled kernels takes 1-2 s: the decoder starts first,
        # on the other core.
        acquisition = open_acquisition(args.acquisition, signal=args.signal)
        _start_decoding(acquisition, args)
    try:
        return _encode(args, acquisition)
    finally:
        if acquisition is not None:
            acquisition.stop_decoding()


def _early_decodable(models: str) -> bool:
    names = [name.strip() for name in models.split(",") if name.strip()]
    return bool(names) and all(name in EARLY_DECODE_MODELS for name in names)


def _start_decoding(acquisition, args) -> None:
    """Start the shared pass's decoding (same prefetch and hold as :func:`~scml.fit._streaming.run_pass`)
    unless the encode will be a pyramid, whose bands decode differently."""
    from .memory import DEFAULT_BLOCK_BYTES, block_images
    from .pyramid import PyramidOptions
    from .pyramid.layout import wants_pyramid

    if wants_pyramid(acquisition, PyramidOptions(args.pyramid, args.tile_size, args.overlap, args.memory_budget)):
        return
    hold = block_images(DEFAULT_BLOCK_BYTES, acquisition.image_bytes(), len(acquisition))
    acquisition.start_decoding(hold, hold)


def _encode(args, acquisition) -> int:
    from .acquisition import open_acquisition
    from .pipeline import dublin_core_packet, encode_acquisition, load_annotations, parse_models

    names = parse_models(args.models)
    if args.budget is not None and (args.budget <= 0 or "auto" not in names):
        raise ScmlError("--budget needs --models auto and a positive number of bytes per pixel")
    if args.jpeg is not None and not 1 <= args.jpeg <= 100:
        raise ScmlError(f"--jpeg quality must be 1-100, not {args.jpeg}")
    metadata = dublin_core_packet(_read_json(args.metadata, "metadata")) if args.metadata else None
    annotations = load_annotations(args.annotations) if args.annotations else None
    viewer = {}
    if args.style:
        viewer["style"] = args.style
    if args.view_light is not None:
        viewer["lights"] = [[round(float(v), 6) for v in args.view_light]]
    if acquisition is None:
        acquisition = open_acquisition(args.acquisition, signal=args.signal)
    maps = () if args.maps.strip() == "none" else tuple(m.strip() for m in args.maps.split(",") if m.strip())
    from .pyramid import PyramidOptions
    pyramid = PyramidOptions(args.pyramid, args.tile_size, args.overlap, args.memory_budget)
    report = encode_acquisition(acquisition, args.output, names, bits=args.bits, jpeg_quality=args.jpeg,
                                metadata=metadata, annotations=annotations, viewer=viewer or None, maps=maps,
                                record_sources=not args.no_sources, keep_sources=args.keep_sources, pyramid=pyramid,
                                light_falloff=args.light_falloff, auto_budget=args.budget)
    if report.auto:
        scores = ", ".join(f"{k} {v:.2f}" for k, v in report.auto["scores"].items())
        print(f"auto: chose {report.auto['chosen']} (leave-one-light-out PSNR dB: {scores})")
    for name, row in report.models.items():
        print(f"{name:<10} fit {row['seconds']:6.2f} s   PSNR on fitting lights {row['fitPsnr']:6.2f} dB")
    size = sum(path.stat().st_size for path in report.files)
    print(f"wrote {args.output} ({len(report.files)} file{'s' if len(report.files) > 1 else ''}, {size / 1024:.1f} KiB)")
    if report.pyramid:
        print(f"wrote {report.pyramid['folder']}/ ({report.pyramid['files']} tile and descriptor files, "
              f"{report.pyramid['bytes'] / 1024:.1f} KiB of tiles)")
    return 0


def cmd_refit(args) -> int:
    from .atomic_write import check_output_path
    from .refit import refit_file

    check_output_path(args.output)
    if args.jpeg is not None and not 1 <= args.jpeg <= 100:
        raise ScmlError(f"--jpeg quality must be 1-100, not {args.jpeg}")
    report = refit_file(args.file, args.output, models=args.models, bits=args.bits, jpeg_quality=args.jpeg,
                        maps=args.maps)
    for name, row in report.models.items():
        print(f"{name:<10} fit {row['seconds']:6.2f} s   PSNR on fitting lights {row['fitPsnr']:6.2f} dB")
    size = sum(path.stat().st_size for path in report.files)
    print(f"wrote {args.output} ({len(report.files)} file{'s' if len(report.files) > 1 else ''}, {size / 1024:.1f} KiB)"
          f" from the sources kept in {args.file}")
    return 0


def _choose(decoded, view_index: int, model_id: str | None):
    if not 0 <= view_index < len(decoded.views):
        raise ScmlError(f"view {view_index} does not exist (the file has {len(decoded.views)})")
    view = decoded.views[view_index]
    if model_id is not None:
        if model_id not in view.models:
            known = ", ".join(view.models) or "none"
            raise ScmlError(f"model {model_id!r} is not in view {view_index} (supported models: {known})")
        return model_id, view.models[model_id]
    preferred = decoded.root.get("viewer", {}).get("model")
    if preferred in view.models:
        return preferred, view.models[preferred]
    if not view.models:
        # SCML-COMPAT-4: the core material is the last choice (its sRGB base colour, SCML-COMPAT-7)
        return "core material", view.fallback
    return next(iter(view.models.items()))


def _check_png_output(path: Path) -> Path:
    from .atomic_write import check_output_path
    return check_output_path(path, (".png",))


def _check_output_folder(folder: Path) -> Path:
    """An output folder (created later if missing): its parent must exist and be writable."""
    from .atomic_write import check_output_path
    folder = Path(folder)
    if folder.is_dir():
        if not os.access(folder, os.W_OK | os.X_OK):
            raise ScmlError(f"{folder}: output folder is not writable")
        return folder
    if folder.exists():
        raise ScmlError(f"{folder}: exists and is not a folder")
    check_output_path(folder, ())
    return folder


def _write_png_atomically(path: Path, pixels: np.ndarray, srgb: bool = False) -> None:
    from .atomic_write import write_bytes_atomically
    from .imageio import encode_png

    path = _check_png_output(path)
    write_bytes_atomically(path, encode_png(pixels, srgb=srgb))


def display(model, light) -> np.ndarray:
    """Display (sRGB) values of a model at ``light``."""
    from .bases import linear_to_srgb
    values = model.relight(light)
    return linear_to_srgb(values) if model.signal == "linear" else values


def _region(text: str) -> tuple[int, int, int, int]:
    from .gltf.pyramid import parse_region
    try:
        return parse_region(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def cmd_relight(args) -> int:
    import numpy as np

    from .gltf.decode import read_view

    _check_png_output(args.output)
    decoded = read_view(args.file, args.view, args.level, args.region)
    model_id, model = _choose(decoded, args.view, args.model)
    values = np.clip(model.relight(args.light), 0, 1) if args.raw else display(model, args.light)
    levels = 65535 if args.bits == 16 else 255
    texels = np.rint(np.clip(values, 0, 1) * levels).astype(np.uint16 if args.bits == 16 else np.uint8)
    _write_png_atomically(args.output, texels, srgb=not args.raw)
    print(f"wrote {args.output} ({model_id}, light {', '.join(f'{v:.4f}' for v in args.light)})")
    return 0


def cmd_maps(args) -> int:
    import numpy as np

    from .bases import linear_to_srgb
    from .gltf import read_file

    folder = _check_output_folder(args.output)
    decoded = read_file(args.file)
    if not 0 <= args.view < len(decoded.views):
        raise ScmlError(f"view {args.view} does not exist (the file has {len(decoded.views)})")
    view = decoded.views[args.view]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ScmlError(f"{folder}: cannot create output folder ({error.strerror})") from None
    written = []
    for entry in view.maps:
        name = f"{entry.semantic}" + (f"_band{entry.band}" if entry.band else "") + ".png"
        if any(w == name for w in written):
            name = name.replace(".png", f"_{entry.method}.png")
        if entry.semantic == "normal":
            texels = np.rint((entry.values + 1) / 2 * 65535).astype(np.uint16)
        elif entry.semantic == "depth":
            depth = entry.values[..., 0]
            span = float(depth.max() - depth.min()) or 1.0
            texels = np.rint((depth - depth.min()) / span * 65535).astype(np.uint16)
        else:
            texels = np.rint(np.clip(linear_to_srgb(entry.linear()), 0, 1) * 255).astype(np.uint8)
        _write_png_atomically(folder / name, texels, srgb=entry.semantic in ("albedo", "ambient"))
        written.append(name)
    if not written:
        raise ScmlError(f"view {args.view} has no maps")
    print(f"wrote {', '.join(written)} to {folder}")
    return 0


def cmd_info(args) -> int:
    from .gltf import read_file

    decoded = read_file(args.file)
    root = decoded.root
    size = Path(args.file).stat().st_size
    print(f"{args.file}  EXT_scml {root.get('version')}  ({size / 1024:.1f} KiB main file)")
    bands = root.get("bands") or [{"name": "visible (implicit)"}]
    print("bands:   " + ", ".join(f"{i}: {b['name']}" + (f" {b['wavelengthRange'][0]}-{b['wavelengthRange'][1]} nm"
                                                          if "wavelengthRange" in b else "") for i, b in enumerate(bands)))
    for index, acquisition in enumerate(root.get("acquisitions", [])):
        print(f"acquisition {index}: {len(acquisition.get('lights', []))} lights")
    print(f"{'view':<6}{'side':<8}{'size':<12}{'model':<12}{'type':<12}{'detail':<28}")
    for index, (view, raw) in enumerate(zip(decoded.views, root.get("views", []))):
        size_text = f"{raw.get('width')}x{raw.get('height')}"
        materials = [t["material"] for t in raw.get("tiles", [])] or [raw.get("material")]
        entries = decoded.gltf["materials"][materials[0]].get("extensions", {}).get("EXT_scml", {}).get("models", [])
        for entry in entries:
            detail = {"ptm": lambda e: e.get("colorModel", ""), "hsh": lambda e: f"order {e.get('order')}",
                      "rbf": lambda e: f"{e.get('colorModel', 'rgb')} k={e.get('components')} sigma={e.get('sigma', 0):.3g}",
                      "bilinear": lambda e: f"{e.get('colorModel', 'rgb')} k={e.get('components')} "
                                            f"grid {e.get('resolution')}",
                      "lambertian": lambda e: "normal + albedo"}.get(entry.get("type"), lambda e: "not supported")(entry)
            planes = entry.get("planes", [])
            bits = {p.get("bitDepth", 8) for p in planes}
            if planes:
                detail += f", {len(planes)} planes, {'/'.join(map(str, sorted(bits)))}-bit"
            print(f"{index:<6}{view.side:<8}{size_text:<12}{entry.get('id', ''):<12}{entry.get('type', ''):<12}{detail:<28}")
        for entry in view.maps:
            print(f"{index:<6}{view.side:<8}{size_text:<12}{'(map)':<12}{entry.semantic:<12}{entry.method:<28}")
        if len(raw.get("tiles", [])) > 1:
            print(f"{index:<6}{'':<8}{'':<12}{'(tiles)':<12}{len(raw['tiles'])}")
        pyramid = raw.get("pyramid")
        if isinstance(pyramid, dict):
            from .gltf.pyramid import max_level
            print(f"{index:<6}{'':<8}{'':<12}{'(pyramid)':<12}{'levels':<12}0..{max_level(raw['width'], raw['height'])}, "
                  f"tiles {pyramid.get('tileSize')} + overlap {pyramid.get('overlap')}, base level {pyramid.get('baseLevel')} "
                  f"({view.width}x{view.height}, what the material holds)")
    packets = decoded.gltf.get("extensions", {}).get("KHR_xmp_json_ld", {}).get("packets", [])
    for packet in packets[:1]:
        title = packet.get("dc:title", {}).get("rdf:_1", {}).get("@value")
        creators = packet.get("dc:creator", {}).get("@list", [])
        print(f"metadata: title {title!r}, creator {', '.join(creators) or '-'}")
    _print_sources(root)
    annotations = root.get("annotations", {})
    if annotations:
        print(f"annotations: {len(annotations.get('items', []))} embedded" + (f", external {annotations['uri']}" if "uri" in annotations else ""))
    if root.get("processing"):
        steps = ", ".join(f"{p.get('operation', '?')} ({p.get('parameters', {}).get('model', p.get('software'))})" for p in root["processing"])
        print(f"processing: {steps}")
    return 0


def _print_sources(root: dict) -> None:
    """One line on the source files: how many are recorded, how many kept in the asset."""
    records = [light.get("image") for a in root.get("acquisitions", []) for light in a.get("lights", [])]
    records += [r for a in root.get("acquisitions", []) for r in a.get("sourceFiles", [])]
    records = [r for r in records if isinstance(r, dict)]
    if records:
        kept = sum(1 for r in records if "uri" in r or "bufferView" in r)
        how = "all kept in the asset (scml refit can re-process them)" if kept == len(records) else \
            f"{kept} kept in the asset" if kept else "recorded by name and SHA-256, not kept"
        print(f"sources: {len(records)} files, {how}")


def cmd_demo(args) -> int:
    from .demo import run_demo
    return run_demo(size=args.size, seed=args.seed, keep=args.keep)


def cmd_import(args) -> int:
    from .atomic_write import check_output_path
    from .legacy.importer import import_with_report
    from .pyramid import PyramidOptions
    check_output_path(args.output)
    options = PyramidOptions(args.pyramid, args.tile_size, args.overlap, args.memory_budget)
    files, pyramid = import_with_report(args.source, args.output, maps=not args.no_maps, pyramid=options)
    size = sum(path.stat().st_size for path in files)
    print(f"wrote {args.output} ({len(files)} file{'s' if len(files) > 1 else ''}, {size / 1024:.1f} KiB) from {args.source}")
    if pyramid:
        print(f"wrote {pyramid['folder']}/ ({pyramid['files']} tile and descriptor files, "
              f"{pyramid['bytes'] / 1024:.1f} KiB of tiles)")
    return 0


def cmd_export(args) -> int:
    from .legacy import export
    if args.jpeg_quality is not None and (args.to != "relight" or not 1 <= args.jpeg_quality <= 100):
        raise ScmlError("--jpeg-quality takes 1-100 and applies to --to relight only")
    if args.lossless and (args.to != "relight" or args.jpeg_quality is not None):
        raise ScmlError("--lossless applies to --to relight only, without --jpeg-quality")
    if args.to == "relight":
        if args.output.exists() and (not args.output.is_dir() or any(args.output.iterdir())):
            raise ScmlError(f"{args.output}: already exists and is not an empty folder")
        _check_output_folder(args.output)
    else:
        from .atomic_write import check_output_path
        check_output_path(args.output, (f".{args.to}",))
    if args.to == "ptm":
        export.export_ptm(args.file, args.output, args.model)
    elif args.to == "rti":
        export.export_rti(args.file, args.output, args.model)
    elif args.to in ("zun", "cun"):
        from .legacy.pld_convert import export_pld
        export_pld(args.file, args.output, "zlib" if args.to == "zun" else "bzip2")
    else:
        written = export.export_relight(args.file, args.output, args.model, args.jpeg_quality, args.lossless)
        if written.get("detail"):
            detail = written["detail"]
        elif written["layout"] == "deepzoom":
            detail = "exact PNG DeepZoom planes; OpenLIME layout 'deepzoom'"
        elif written["copied"]:
            detail = "the file's JPEG planes copied unchanged; OpenLIME layout 'image'"
        else:
            detail = (f"JPEG planes of quality {written['quality']}, lowest plane PSNR {written['planePsnr']:.1f} dB "
                      f"against the exact texels (--lossless for exact planes); OpenLIME layout 'image'")
        print(f"wrote {args.output} ({detail})")
        return 0
    print(f"wrote {args.output}")
    return 0


def cmd_bench(args) -> int:
    from .benchmark import run, summary
    results = run(args.output, quick=args.quick, size=args.size)
    print(summary(results))
    print(f"wrote {args.output / 'results.json'} and {len(results['charts'])} chart files")
    return 0


def cmd_batch(args) -> int:
    from .batch import BatchOptions, run_batch
    from .batch.runner import format_table
    from .pipeline import parse_models

    parse_models(args.models)
    if args.jpeg is not None and not 1 <= args.jpeg <= 100:
        raise ScmlError(f"--jpeg quality must be 1-100, not {args.jpeg}")
    if args.workers is not None and args.workers < 1:
        raise ScmlError("--workers must be 1 or more")
    options = BatchOptions(models=args.models, bits=args.bits, jpeg=args.jpeg, maps=args.maps, legacy_maps=not args.no_maps)
    result = run_batch(args.source, args.output, options, scheduler=args.scheduler, workers=args.workers,
                       retries=args.retries, log=lambda text: print(text, flush=True))
    print(format_table(result))
    print(f"wrote {args.output / 'report.json'}")
    return 0 if result.ok else 1


def cmd_validate(args) -> int:
    try:
        from scml_validator.cli import main as validator_main
    except ImportError:
        raise ScmlError("the validator package (scml_validator) is not installed") from None
    return validator_main(args.arguments)


COMMANDS = {"encode": cmd_encode, "refit": cmd_refit, "relight": cmd_relight, "maps": cmd_maps, "info": cmd_info,
            "demo": cmd_demo, "import": cmd_import, "export": cmd_export, "bench": cmd_bench, "batch": cmd_batch,
            "validate": cmd_validate}


if __name__ == "__main__":
    sys.exit(main())
