"""What a fresh ``scml`` process loads: commands import only the libraries they use.

Start-up is most of a small command's time (numpy alone is a fifth of a
second on the project's machines, pygltflib with dataclasses-json and
marshmallow as much again, numba, scipy and dask far more), so each command
is run in a subprocess and its ``sys.modules`` inspected after it finished.
"""
import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scml.legacy.pld import ColourBlock, PLDFile, Side, encode_normals, write_pld

# Heavy libraries no import of a legacy file needs (fitting, pyramids, the validator, image reading).
NOT_FOR_IMPORTS = {"numba", "llvmlite", "scipy", "dask", "distributed", "pyvips", "tifffile", "tqdm", "jsonschema",
                   "scml_validator", "png", "scml.gltf.decode", "scml.fit", "scml.pyramid.stream", "scml.pipeline"}
RUN = """
import json, sys
from scml.cli import main
try:
    status = main(sys.argv[1:])
except SystemExit as stop:  # --version and --help end through argparse
    status = stop.code
print(json.dumps({"status": status, "modules": sorted(sys.modules)}))
"""


def loaded(*arguments: str) -> tuple[int, set]:
    """(exit status, every module name in sys.modules at the end) of ``scml ARGUMENTS`` in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", RUN, *arguments], capture_output=True, text=True, timeout=120)
    report = json.loads(done.stdout.strip().splitlines()[-1])
    return report["status"], set(report["modules"])


def roots(modules: set) -> set:
    """The modules and their top-level packages, so that ``numba`` matches ``numba.core`` too."""
    return modules | {name.split(".")[0] for name in modules}


def rgb_ptm(path: Path, width: int = 8, height: int = 6) -> None:
    """An uncompressed PTM_FORMAT_RGB file (no JPEG streams: Pillow is not needed to read it)."""
    header = f"PTM_1.2\nPTM_FORMAT_RGB\n{width}\n{height}\n1 1 1 1 1 1\n0 0 0 0 0 0\n".encode()
    body = np.random.default_rng(3).integers(0, 256, (3, height, width, 6), dtype=np.uint8).tobytes()
    path.write_bytes(header + body)


def small_zun(path: Path) -> None:
    side = Side(12, 9, "CSP41", mm_per_pixel=0.05)
    normals = np.dstack([np.full((9, 12), 0.2), np.full((9, 12), -0.1), np.ones((9, 12))])
    side.normals["NORZ"] = encode_normals(normals)
    side.colours["ALBZ"] = ColourBlock(np.full((9, 12, 3), 120, np.uint8), 8, 0.0, 1.0)
    write_pld(path, PLDFile([side]))


def test_version_and_help_load_neither_numpy_nor_the_writer():
    for arguments in (["--version"], ["import", "--help"]):
        status, modules = loaded(*arguments)
        assert status == 0
        heavy = roots(modules) & {"numpy", "pygltflib", "PIL", "scml.gltf", "scml.legacy"}
        assert not heavy, f"scml {' '.join(arguments)} loaded {sorted(heavy)}"


def test_a_bad_output_path_is_refused_before_the_writer_loads(tmp_path):
    source = tmp_path / "small.ptm"
    rgb_ptm(source)
    status, modules = loaded("import", str(source), "-o", str(tmp_path / "missing" / "out.glb"))
    assert status == 1
    assert not roots(modules) & {"pygltflib", "PIL", "scml.gltf.encode"}


@pytest.mark.parametrize("no_maps", [False, True])
def test_importing_a_ptm_loads_only_what_it_uses(tmp_path, no_maps):
    source, output = tmp_path / "small.ptm", tmp_path / "small.glb"
    rgb_ptm(source)
    status, modules = loaded("import", str(source), "-o", str(output), *(["--no-maps"] if no_maps else []))
    assert status == 0 and output.is_file()
    assert "scml.gltf.encode" in modules  # the probe sees what the command really did
    unneeded = roots(modules) & (NOT_FOR_IMPORTS | {"PIL"})
    assert not unneeded, f"a PTM import loaded {sorted(unneeded)}"


def test_importing_a_zun_loads_only_what_it_uses(tmp_path):
    source, output = tmp_path / "small.zun", tmp_path / "small.glb"
    small_zun(source)
    status, modules = loaded("import", str(source), "-o", str(output), "--no-maps")
    assert status == 0 and output.is_file()
    assert {"scml.legacy.pld", "zlib_ng"} <= modules
    unneeded = roots(modules) & (NOT_FOR_IMPORTS | {"PIL"})
    assert not unneeded, f"a ZUN import loaded {sorted(unneeded)}"


def test_a_jpeg_ptm_still_finds_pillow(tmp_path):
    """The lazily imported Pillow is there when a JPEG PTM needs it (the real tablet is one)."""
    import io

    from PIL import Image
    width, height = 8, 6
    streams = []
    for plane in np.random.default_rng(4).integers(0, 256, (9, height, width), dtype=np.uint8):
        buffer = io.BytesIO()
        Image.fromarray(plane).save(buffer, format="JPEG", quality=95)
        streams.append(buffer.getvalue())
    text = (f"PTM_1.2\nPTM_FORMAT_JPEG_LRGB\n{width}\n{height}\n1 1 1 1 1 1\n0 0 0 0 0 0\n95\n" + "0 " * 9 + "\n"
            + "0 " * 9 + "\n" + "0 " * 9 + "\n" + " ".join(map(str, range(9))) + "\n" + "-1 " * 9 + "\n"
            + " ".join(str(len(s)) for s in streams) + "\n" + "0 " * 9 + "\n").encode()
    source, output = tmp_path / "jpeg.ptm", tmp_path / "jpeg.glb"
    source.write_bytes(text + b"".join(streams))
    status, modules = loaded("import", str(source), "-o", str(output), "--no-maps")
    assert status == 0 and output.is_file()
    assert "PIL" in modules
    assert struct.unpack("<I", output.read_bytes()[:4])[0] == 0x46546C67  # a GLB


def test_a_ptm_encode_loads_neither_scipy_special_nor_the_rbf_smoothing(tmp_path):
    """scipy.special (the RBF smoothing's Legendre functions) is a large part of an encode's start-up."""
    from scml.scenes import sphere, synthrti_dome, write_acquisition
    write_acquisition(sphere(size=16, seed=1), synthrti_dome(), tmp_path, fmt="png")
    status, modules = loaded("encode", str(tmp_path / "dirs.lp"), "-o", str(tmp_path / "p.glb"), "--models", "ptm")
    assert status == 0 and (tmp_path / "p.glb").is_file()
    assert "scml.fit._streaming" in modules  # the probe sees the fit really ran
    assert "scipy.special" not in modules
