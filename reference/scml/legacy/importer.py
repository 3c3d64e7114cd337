"""Import legacy files into EXT_scml: coefficients transferred exactly, maps derived where the source has none."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import __version__
from ..bases import ptm_basis
from ..errors import ScmlError
from ..gltf.encode import MapData, ViewContent, write_file
from ..scenes import synthrti_dome
from .ptm import read_ptm


def import_file(source: Path, output: Path) -> list[Path]:
    """Convert ``source`` (a .ptm file) to ``output`` (.gltf or .glb); returns the files written."""
    source = Path(source)
    if source.suffix.lower() != ".ptm":
        raise ScmlError(f"{source}: only PTM files can be imported so far (RTI and Relight are planned)")
    ptm = read_ptm(source)
    model = ptm.model()
    texels, offsets, scales = ptm.texels()
    header = {k: v for k, v in ptm.header.items()}
    processing = [{"software": "scml", "version": __version__, "operation": "import",
                   "source": f"{source.name} ({ptm.format})", "parameters": header},
                  {"software": "scml", "version": __version__, "operation": "derive",
                   "parameters": {"normal": "ptmMaximum (closed form, rim fallback)",
                                  "ambient": "lz-weighted mean of the model over a 49-light virtual dome"}}]
    virtual = synthrti_dome()
    weights = virtual[:, 2] / virtual[:, 2].sum()
    # The model is linear in its basis: the weighted mean of relit images is one evaluation with the mean basis
    # (before the [0, 1] clamp, which the mean of in-range relightings does not need).
    mean_basis = (weights[:, None] * ptm_basis(virtual)).sum(axis=0).astype(np.float32)
    if model.color_model == "lrgb":
        ambient = model.coefficients[..., 6:9] * (model.coefficients[..., :6] @ mean_basis)[..., None]
    else:
        ambient = model.coefficients @ mean_basis
    ambient = np.clip(ambient, 0, 1)
    maps = [MapData("normal", "ptmMaximum", model.normals(), processing=1),
            MapData("ambient", "lightAverage", ambient, processing=1)]
    view = ViewContent(ptm.width, ptm.height, models={"ptm": model}, maps=maps, processing={"ptm": 0},
                       exact={"ptm": (texels, offsets, scales)})
    return write_file(Path(output), [view], processing=processing)
