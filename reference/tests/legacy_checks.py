"""Checks shared by the tests of pixel+'s files (the single-file .scml zip, the glTF-like JSON) and of PLD files.

The importer is run as the CLI runs it; a refusal must be one line on stderr, exit 1, no output file and bounded
memory; a fuzzed file may only raise a one-line ``ScmlError`` within bounded memory and CPU time.  pixel+'s shader
formulas are written out here from its sources, not taken from the importer.
"""
from __future__ import annotations

import math
import time
import tracemalloc
from pathlib import Path
from typing import Callable

import numpy as np

from scml.cli import main
from scml.errors import ScmlError
from scml.gltf import read_file


def imported(source: Path, output: Path, capsys):
    """``scml import source -o output``, which must succeed; returns the decoded output."""
    assert main(["import", str(source), "-o", str(output)]) == 0, capsys.readouterr().err
    return read_file(output)


def assert_import_refused(source: Path, folder: Path, capsys, message: str, peak_limit: int) -> None:
    """``scml import source`` into ``folder`` exits 1 with one stderr line containing ``message``, leaves no output
    (not even a temporary file) and allocates at most ``peak_limit`` bytes of Python memory at its peak."""
    tracemalloc.start()
    try:
        code = main(["import", str(source), "-o", str(folder / "out.glb")])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    error = capsys.readouterr().err
    assert code == 1 and error.count("\n") == 1 and message in error, error
    assert not any(p.name.startswith(("out", ".out")) for p in folder.iterdir())
    assert peak < peak_limit, peak


def mutated(data: bytes, cuts: int, flips: list[tuple[int, int]]) -> bytes:
    """``data`` with its last ``cuts`` bytes cut off, then byte ``position % length`` set to ``value`` for each flip."""
    damaged = bytearray(data[:len(data) - cuts] if cuts else data)
    for position, value in flips:
        if damaged:
            damaged[position % len(damaged)] = value
    return bytes(damaged)


def assert_only_one_line_errors(read: Callable[[], object], peak_limit: int, cpu_seconds: float) -> None:
    """``read()`` returns or raises a one-line ``ScmlError`` (anything else fails the test), allocating at most
    ``peak_limit`` bytes of Python memory and spending less than ``cpu_seconds`` of CPU (a hang bound)."""
    tracemalloc.start()
    started = time.process_time()
    try:
        read()
    except ScmlError as error:
        assert "\n" not in str(error)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < peak_limit, f"{peak} bytes at the peak"
    assert time.process_time() - started < cpu_seconds


def pixelplus_normals(texels: np.ndarray) -> np.ndarray:
    """The unit normals pixel+'s shaders read from 8-bit normal texels: 2 (t / 255 - 0.5), normalised."""
    normals = 2 * (texels / 255 - 0.5)
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def pixelplus_hsh_weights(light) -> list[float]:
    """pixel+'s first-order HSH weights H0..H3 at a unit light (x, y, z), z the cosine of the zenith angle."""
    theta, phi = math.acos(light[2]), math.atan2(light[1], light[0]) % (2 * math.pi)
    root = math.sqrt(max(math.cos(theta) - math.cos(theta) ** 2, 0))
    return [1 / math.sqrt(2 * math.pi), math.sqrt(6 / math.pi) * math.cos(phi) * root,
            math.sqrt(3 / (2 * math.pi)) * (2 * math.cos(theta) - 1), math.sqrt(6 / math.pi) * math.sin(phi) * root]
