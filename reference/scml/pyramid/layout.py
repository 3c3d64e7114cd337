"""The pyramid's JSON in a built glTF document, and moving its tile folder into place beside the output."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from PIL import Image

from ..acquisition import Acquisition
from ..errors import ScmlError
from .geometry import PyramidOptions


def view_size(acquisition: Acquisition) -> tuple[int, int]:
    """(width, height) of the acquisition's photos from the first one's header (no pixels decoded)."""
    stack = getattr(acquisition, "stack", None)
    if stack is not None:
        return int(stack.shape[2]), int(stack.shape[1])
    if not acquisition.images:
        raise ScmlError("the acquisition has no images")
    try:
        with Image.open(acquisition.images[0]) as image:
            return image.size
    except Image.DecompressionBombError:
        pass  # Pillow refuses to open very large images: libvips reads their header without decoding them
    except (OSError, ValueError) as error:
        raise ScmlError(f"{acquisition.images[0]}: cannot read the image header ({error})") from None
    from .bands import _open
    image = _open(acquisition.images[0])
    return image.width, image.height


def wants_pyramid(acquisition: Acquisition, options: PyramidOptions | None) -> bool:
    """Whether ``options`` ask for a pyramid for this acquisition's view."""
    return options is not None and options.applies(*view_size(acquisition))


def annotate(doc, streamed, view: int = 0) -> None:
    """Add the ``pyramid`` objects of ``streamed`` (a :class:`~scml.pyramid.stream.StreamedView`) to view ``view``
    of a built document: the view's, and one per coefficient plane and map of its material."""
    root = doc.extensions["EXT_scml"]["views"][view]
    root["pyramid"] = dict(streamed.pyramid)
    extension = doc.materials[root["material"]].extensions["EXT_scml"]
    for model in extension.get("models", []):
        uris = streamed.plane_uris.get(model["id"], [])
        for plane, uri in zip(model.get("planes", []), uris, strict=True):
            plane["pyramid"] = {"uri": uri}
    for entry, uri in zip(extension.get("maps", []), streamed.map_uris, strict=True):
        entry["pyramid"] = {"uri": uri}


def move_into_place(streamed, folder: Path) -> None:
    """Rename the streamed tile folder to its final name in ``folder``, replacing an older one of that name."""
    final = Path(folder) / streamed.final_name
    if final.is_symlink() or (final.exists() and not final.is_dir()):
        raise ScmlError(f"{final}: exists and is not a folder; the tiles go there")
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old.", dir=folder))
        os.replace(final, old / "tiles")
    os.replace(streamed.folder, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
