"""EXT_scml files: encode models and maps into glTF 2.0, decode them back."""
from __future__ import annotations

import importlib

__all__ = ["MapData", "ViewContent", "write_file", "read_file", "DecodedFile"]

# Loaded on first use: the writer and the reader each pull in pygltflib, Pillow or the models, and a command
# needs one of them at most (``from scml.gltf.encode import X`` then loads the writer alone).
_HOME = {"MapData": "encode", "ViewContent": "encode", "write_file": "encode", "read_file": "decode",
         "DecodedFile": "decode"}


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
