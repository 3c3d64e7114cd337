"""Atomic file output: a temporary file in the target folder, then a rename, so no partial file is ever left.

Also the checks of an output path made before any work; this module imports nothing heavy, so commands run
them before loading numpy or the glTF writer.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import ScmlError


def write_bytes_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` with the usual permissions (0666 less the umask); one-line ScmlError on failure."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as error:
        raise ScmlError(f"{folder}: cannot write there ({error.strerror})") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, path)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise ScmlError(f"{path}: cannot write ({error.strerror})") from None


def temporary_output_folder(parent: Path, prefix: str, suffix: str = "") -> Path:
    """A new empty folder in ``parent`` to be renamed into place once complete, with the usual permissions.

    mkdtemp creates folders 0700, which a web server running as another user
    cannot read once the folder is renamed to its final name; this gives it
    0777 less the umask, as a plain ``mkdir`` would.
    """
    folder = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=parent))
    os.chmod(folder, 0o777 & ~current_umask())
    return folder


def current_umask() -> int:
    """The process umask (mkstemp creates files 0600; outputs get the usual permissions instead)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_path(path: Path, suffixes: tuple = (".gltf", ".glb")) -> Path:
    """Raise :class:`ScmlError` unless ``path`` ends in one of ``suffixes`` and its folder exists and is writable.

    Called before any work, so that a typo in the output path costs nothing.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise ScmlError(f"{path}: the output must end in {' or '.join(suffixes)}")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ScmlError(f"{folder}: output folder does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScmlError(f"{folder}: output folder is not writable")
    if path.is_dir():
        raise ScmlError(f"{path}: is a folder, not a file")
    return path
