"""Export EXT_scml models back to legacy formats (PTM so far), from the file's texels when they allow it."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ScmlError
from ..gltf import read_file
from ..gltf.decode import _load, _Resources
from ..gltf.encode import current_umask
from .ptm import PTMFile, write_ptm


def export_ptm(source: Path, output: Path, model_id: str | None = None) -> None:
    """Write the PTM model of ``source`` as an uncompressed PTM 1.2.

    When the model's planes are 8-bit with one scale per basis term shared by
    all channels and offsets of the form −scale · bias / 255 (as an import
    writes them), the bytes go out unchanged; otherwise the coefficients are
    requantised with per-term scale and bias.
    """
    decoded = read_file(source)
    gltf, blob = _load(Path(source))
    resources = _Resources(gltf, Path(source).parent, blob, False)
    view = decoded.root["views"][0]
    extension = gltf["materials"][view["material"]]["extensions"]["EXT_scml"]
    entries = [m for m in extension.get("models", []) if m.get("type") == "ptm" and (model_id is None or m["id"] == model_id)]
    if not entries:
        raise ScmlError(f"{source}: no PTM model{f' {model_id!r}' if model_id else ''} to export")
    entry = entries[0]
    model = decoded.views[0].models[entry["id"]]
    lrgb = entry["colorModel"] == "lrgb"
    count = 9 if lrgb else 18
    texels = np.zeros((view["height"], view["width"], count), np.uint8)
    offsets, scales, exact = [0.0] * count, [1.0] * count, True
    for plane in entry["planes"]:
        image = resources.texture(plane["texture"]["index"])
        if plane.get("bitDepth", 8) != 8 or image.dtype != np.uint8:
            exact = False
        for channel, index in enumerate(plane["coefficients"]):
            texels[..., index] = image[..., channel]
            offsets[index], scales[index] = plane["offset"][channel], plane["scale"][channel]
    per_term = [[k + 6 * c for c in range(1 if lrgb else 3)] for k in range(6)]
    scale6 = [scales[group[0]] for group in per_term]
    bias6 = [round(-offsets[group[0]] * 255 / scales[group[0]]) if scales[group[0]] else 0 for group in per_term]
    for k, group in enumerate(per_term):
        for index in group:
            if abs(scales[index] - scale6[k]) > 1e-6 * abs(scale6[k]) or abs(-scale6[k] * bias6[k] / 255 - offsets[index]) > 1e-6:
                exact = False
    if lrgb and any(abs(offsets[i]) > 1e-9 or abs(scales[i] - 1) > 1e-9 for i in (6, 7, 8)):
        exact = False
    if not exact:
        coefficients = model.luminance_coefficients() if lrgb else model.coefficients
        values = (coefficients * 255.0).astype(np.float64)  # a_k = 255 · (spec coefficient)
        flat = values.reshape(-1, 6)
        low, high = flat.min(axis=0), flat.max(axis=0)
        scale6 = [float(max(h - l, 1e-6) / 255) for l, h in zip(low, high)]
        bias6 = [int(round(-l / s)) for l, s in zip(low, scale6)]
        quantised = np.clip(np.rint(values / np.array(scale6) + np.array(bias6)), 0, 255).astype(np.uint8)
        luminance = quantised
        colour = np.clip(np.rint(model.coefficients[..., 6:9] * 255), 0, 255).astype(np.uint8) if lrgb else None
    else:
        luminance = texels[..., :6] if lrgb else np.stack([texels[..., 6 * c:6 * c + 6] for c in range(3)], axis=2)
        colour = texels[..., 6:9] if lrgb else None
    ptm = PTMFile("PTM_1.2", "PTM_FORMAT_LRGB" if lrgb else "PTM_FORMAT_RGB", view["width"], view["height"],
                  scale6, bias6, np.ascontiguousarray(luminance), None if colour is None else np.ascontiguousarray(colour))
    folder = Path(output).parent if str(Path(output).parent) else Path(".")
    handle, temporary = tempfile.mkstemp(prefix=f".{Path(output).name}.", dir=folder)
    os.close(handle)
    try:
        write_ptm(Path(temporary), ptm)
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, output)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise ScmlError(f"{output}: cannot write ({error.strerror})") from None
