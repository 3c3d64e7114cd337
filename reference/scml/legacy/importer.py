"""Import legacy files into EXT_scml: coefficients transferred exactly, maps derived where the source has none.

Sources: PTM (.ptm), RTI (.rti), Relight web folders (info.json),
WebRTIViewer multiresolution folders (info.xml), PLD files (.cun, .zun:
see :mod:`scml.legacy.pld_convert`, which writes several views), the
pixel+ viewer's glTF-like JSON (:mod:`scml.legacy.pixelplus`) and its
single-file ``.scml`` zip (:mod:`scml.legacy.pixelplus_zip`).  Each reader yields an
:class:`Imported`: the model in the spec's conventions plus the planes that
hold its bytes unchanged, with offsets and scales converted exactly.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import ScmlError

# The writer, the models and the image codecs are imported where they are used: a PLD import starts reading and
# inflating its file while they load on another thread (scml.legacy.pld_convert).

# Relight's PTM term j is 1, lx, ly, lx², lx·ly, ly²; the spec's order is lu², lv², lu·lv, lu, lv, 1.
RELIGHT_PTM_TO_SPEC = (5, 3, 4, 0, 2, 1)


@dataclass
class Imported:
    """A legacy file in the spec's terms: one model, the planes that hold its bytes, and what the source said."""

    width: int
    height: int
    model_id: str
    model: object
    source_format: str
    parameters: dict
    stored: list = field(default_factory=list)
    exact: tuple | None = None
    lights: np.ndarray | None = None
    pixel_size: float | None = None
    maps: list = field(default_factory=list)  # maps the source itself holds (a Relight DEM's depth)
    plane_texels: list | None = None  # [PlaneTexels] of ``stored`` when it was made from decoded texels (Relight)
    source_pyramid: object = None  # a Relight DeepZoom or tarzoom source whose tiles a pyramid import carries

    @property
    def channels(self) -> int:
        """Colour channels of the model's output (1 for a PTM_FORMAT_LUM source)."""
        if self.model is None:
            return 3
        coefficients = self.model.coefficients
        return coefficients.shape[2] if coefficients.ndim == 4 else 3


def detect(source: Path) -> str:
    """'ptm', 'rti', 'relight', 'webrti', 'pld', 'pixelplus' or 'pixelplus-zip' from the path; a one-line error otherwise."""
    source = Path(source)
    if not source.exists():
        raise ScmlError(f"{source}: no such file or folder")
    if source.is_dir():
        if (source / "info.json").is_file():
            return "relight"
        if (source / "info.xml").is_file():
            return "webrti"
        raise ScmlError(f"{source}: a folder to import needs info.json (Relight) or info.xml (WebRTIViewer)")
    name = source.name.lower()
    if name.endswith(".ptm"):
        return "ptm"
    if name.endswith(".rti") or name.endswith(".hsh"):
        return "rti"
    if name.endswith(".cun") or name.endswith(".zun"):
        return "pld"
    if name.endswith(".scml"):
        from .pixelplus_zip import is_pixelplus_zip
        if is_pixelplus_zip(source):
            return "pixelplus-zip"
        raise ScmlError(f"{source}: a .scml that is not a zip archive (pixel+'s single-file .scml is one); "
                        f"pixel+'s multi-file info.scml folders are not read")
    if name.endswith(".gltf"):
        from .pixelplus import is_pixelplus
        if is_pixelplus(source):
            return "pixelplus"
        raise ScmlError(f"{source}: a glTF file, not a legacy one (pixel+'s glTF-like JSON has pld, hsh or ptm and no asset)")
    if name == "info.json":
        return "relight"
    if name == "info.xml":
        return "webrti"
    raise ScmlError(f"{source}: unknown legacy format (import .ptm, .rti, .cun, .zun, a pixel+ .gltf or .scml, a Relight folder or info.json, "
                    f"or a WebRTIViewer folder or info.xml)")


def _texels_plane(texels: np.ndarray, coefficients: list, offsets: list, scales: list):
    from ..gltf.encode import StoredPlane
    from ..imageio import encode_png
    return StoredPlane(encode_png(np.ascontiguousarray(texels)), "image/png", coefficients, offsets, scales)


def _jpeg_keepable(data: bytes | None) -> bool:
    """True for JPEG bytes an importer may carry unchanged as a 3-coefficient plane: 3 components, 4:4:4 or JFIF
    4:2:2 / 4:2:0 sampling, no ICC profile (SCML-QUANT-4, -6, -14; the import step records the source)."""
    if not data or data[:2] != b"\xff\xd8":
        return False
    from .relight_pyramid import jpeg_refusal
    try:
        return jpeg_refusal(data) is None
    except ScmlError:
        return False


def planes_from_textures(textures: list, sources: list, mapping: list, offsets, scales) -> tuple[list, int]:
    """Stored planes for textures of 3 channels, channel c of texture j holding position 3j + c.

    ``mapping[p]`` is the spec coefficient index of source position p;
    ``offsets``/``scales`` are per position.  The source bytes are kept when
    a texture is a usable JPEG with all three channels in use; otherwise its
    texels go into a lossless PNG.  Returns (planes, number kept as JPEG).
    """
    from ..gltf.encode import StoredPlane
    planes, kept = [], 0
    count = len(mapping)
    for j, texels in enumerate(textures):
        positions = [p for p in range(3 * j, 3 * j + 3) if p < count]
        coefficients = [mapping[p] for p in positions]
        plane_offsets = [float(offsets[p]) for p in positions]
        plane_scales = [float(scales[p]) for p in positions]
        if len(positions) == 3:
            if _jpeg_keepable(sources[j]):
                planes.append(StoredPlane(sources[j], "image/jpeg", coefficients, plane_offsets, plane_scales))
                kept += 1
            else:
                planes.append(_texels_plane(texels, coefficients, plane_offsets, plane_scales))
        else:
            for c, p in enumerate(positions):
                planes.append(_texels_plane(texels[..., c], [mapping[p]], [plane_offsets[c]], [plane_scales[c]]))
    return planes, kept


def relight_plane_texels(textures: list, mapping: list, offsets, scales, tiles=None) -> list:
    """:class:`~scml.legacy.pyramid_import.PlaneTexels` of Relight textures, grouped as :func:`planes_from_textures`
    groups them (texture j holds positions 3j..3j+2; a texture with fewer in use becomes grey planes).
    ``tiles`` (a :class:`~scml.legacy.relight.TiledPlanes`) is where a 3-coefficient texture's tiles are."""
    from .pyramid_import import PlaneTexels
    planes, count = [], len(mapping)
    for j, texels in enumerate(textures):
        positions = [p for p in range(3 * j, 3 * j + 3) if p < count]
        if len(positions) == 3:
            planes.append(PlaneTexels(texels, [mapping[p] for p in positions], [float(offsets[p]) for p in positions],
                                      [float(scales[p]) for p in positions], None if tiles is None else (tiles, j)))
        else:
            planes.extend(PlaneTexels(texels[..., c:c + 1], [mapping[p]], [float(offsets[p])], [float(scales[p])])
                          for c, p in enumerate(positions))
    return planes


def vector_from_planes(width: int, height: int, count: int, textures: list, mapping: list, offsets, scales) -> np.ndarray:
    """H×W×count float32 coefficient vector in the spec's order, value = offset + scale · t / 255 (SCML-QUANT-1)."""
    vector = np.empty((height, width, count), np.float32)
    for p, index in enumerate(mapping):
        texels = textures[p // 3][..., p % 3]
        vector[..., index] = np.float32(offsets[p]) + np.float32(scales[p]) * (texels.astype(np.float32) / 255.0)
    return vector


def _relight_dem(source: Path) -> Imported:
    from ..gltf.encode import MapData
    from .relight import read_dem
    dem = read_dem(source)
    # Elevation and cell size share Relight's (unstated) length unit, so depth in view pixels needs no unit.
    depth = MapData("depth", "imported", (dem.elevation / dem.cell_size)[..., None], unit="px", processing=0)
    return Imported(dem.width, dem.height, "", None, "Relight DEM (elevation.png, 16 bits in R and G)", dem.header,
                    maps=[depth])


def _relight(source: Path) -> Imported:
    from ..models import BilinearModel, HSHModel, PTMModel, RBFModel
    from .relight import is_dem, read_relight
    if is_dem(source):
        return _relight_dem(source)
    rf = read_relight(source)
    name = f"{rf.folder / 'info.json'}"
    count, kind, space = rf.nplanes, rf.kind, rf.colorspace
    scale, bias = rf.scale, rf.bias
    offsets = -bias * scale  # (t/255 − bias)·scale = −bias·scale + scale·t/255
    lights = rf.lights
    if kind in ("sh", "h"):
        raise ScmlError(f"{name}: Relight type {kind!r} has no EXT_scml model yet (the spec holds ptm, hsh, rbf and "
                        f"bilinear); nothing was written")
    if kind in ("ptm", "hsh") and space == "rgb":
        n = count // 3
        if count % 3 or (kind == "ptm" and n != 6) or (kind == "hsh" and n not in (4, 9, 16)):
            raise ScmlError(f"{name}: {kind} rgb with {count} planes is not a {kind} basis")
        term = RELIGHT_PTM_TO_SPEC if kind == "ptm" else range(n)
        mapping = [n * (p % 3) + term[p // 3] for p in range(count)]
    elif kind == "ptm" and space == "lrgb":
        if count != 9:
            raise ScmlError(f"{name}: ptm lrgb needs 9 planes, not {count}")
        mapping = [6, 7, 8] + [RELIGHT_PTM_TO_SPEC[p - 3] for p in range(3, 9)]
    elif kind in ("rbf", "bilinear") and space == "mrgb":
        mapping = list(range(count))
    elif kind in ("rbf", "bilinear") and space == "mycc":
        luma, chroma, _ = rf.info["yccplanes"]
        first = [0, luma, luma + chroma]
        mapping = [first[p % 3] + p // 3 if p < 3 * chroma else chroma + (p - 3 * chroma) for p in range(count)]
    else:
        raise ScmlError(f"{name}: Relight {kind} with colorspace {space!r} has no EXT_scml equivalent")
    vector = vector_from_planes(rf.width, rf.height, count, rf.planes, mapping, offsets, scale)
    if kind == "ptm":
        model = PTMModel(vector.reshape(rf.height, rf.width, 3, 6) if space == "rgb" else vector, space, "srgb")
    elif kind == "hsh":
        order = {4: 1, 9: 2, 16: 3}[count // 3]
        model = HSHModel(vector.reshape(rf.height, rf.width, 3, count // 3), order, "srgb")
    else:
        if kind == "rbf" and len(lights) == 0:
            raise ScmlError(f"{name}: an rbf model needs 'lights'")
        sigma = rf.info.get("sigma")
        if kind == "rbf" and (not isinstance(sigma, (int, float)) or not sigma > 0):
            raise ScmlError(f"{name}: an rbf model needs a positive 'sigma', not {sigma!r}")
        decoded = rf.decoded_basis()  # (count + 1) × N × 3, N lights or resolution² grid nodes
        if space == "mrgb":
            basis, components, color_model = decoded.reshape(-1), [count], "rgb"
        else:
            luma, chroma, _ = rf.info["yccplanes"]
            blocks = []
            for colour, k in enumerate((luma, chroma, chroma)):
                rows = [decoded[0, :, colour]]
                for index in range(k):
                    position = mapping.index([0, luma, luma + chroma][colour] + index)
                    rows.append(decoded[position + 1, :, colour])
                blocks.append(np.stack(rows).reshape(-1))
            basis, components, color_model = np.concatenate(blocks), [luma, chroma, chroma], "ycocg"
        if kind == "rbf":
            centres = lights / np.linalg.norm(lights, axis=1, keepdims=True)
            model = RBFModel(vector, basis, components, centres, float(sigma), 0.001, color_model, "srgb")
        else:
            model = BilinearModel(vector, basis, components, int(rf.info["resolution"]), color_model, "srgb")
    planes, kept = planes_from_textures(rf.planes, rf.jpegs, mapping, offsets, scale)
    texel_planes = relight_plane_texels(rf.planes, mapping, offsets, scale, rf.tiles)
    header = {key: value for key, value in rf.info.items() if key not in ("lights", "basis")}
    header["layout"] = rf.layout
    if rf.tiles is not None:
        header["tiles"] = rf.tiles.record()
    header["planesKeptAsJpeg"] = kept
    pixel = rf.info.get("pixelSizeInMM")
    return Imported(rf.width, rf.height, kind, model, f"Relight {kind}/{space}, {rf.layout} planes", header,
                    stored=planes, lights=lights if len(lights) else None, plane_texels=texel_planes,
                    source_pyramid=rf.tiles,
                    pixel_size=pixel / 1000.0 if isinstance(pixel, (int, float)) and pixel > 0 else None)


def _ptm(source: Path) -> Imported:
    from .ptm import read_ptm
    ptm = read_ptm(source)
    return Imported(ptm.width, ptm.height, "ptm", ptm.model(), ptm.format, dict(ptm.header), exact=ptm.texels())


def _rti(source: Path) -> Imported:
    from .rti import read_rti
    return read_rti(source).imported()


def _webrti(source: Path) -> Imported:
    from .webrti import read_webrti
    return read_webrti(source).imported()


READERS = {"ptm": _ptm, "rti": _rti, "relight": _relight, "webrti": _webrti}


def import_file(source: Path, output: Path, maps: bool = True, pyramid=None) -> list[Path]:
    """Convert a legacy file or folder ``source`` to ``output`` (.gltf or .glb); returns the files written.

    With ``maps`` (the default) normal, albedo and ambient maps are derived
    from the model, so generic glTF viewers show the albedo with the normal map.
    ``pyramid`` (a :class:`~scml.pyramid.PyramidOptions`) writes the view as a
    pyramid view when it applies to the view's size (see
    :mod:`scml.legacy.pyramid_import`); PLD and pixel+ sources are never
    written as pyramids.
    """
    return import_with_report(source, output, maps, pyramid)[0]


def import_with_report(source: Path, output: Path, maps: bool = True, pyramid=None) -> tuple[list[Path], dict | None]:
    """:func:`import_file`, and what the pyramid holds (``files``, ``bytes``, ``folder``) or None when flat."""
    source = Path(source)
    kind = detect(source)
    if kind in ("pld", "pixelplus", "pixelplus-zip") and pyramid is not None and pyramid.mode == "always":
        raise ScmlError(f"{source}: PLD and pixel+ imports are not written as pyramids yet; use --pyramid auto or never")
    if kind == "pld":  # its normals, albedo and ambient are the data: nothing to derive
        from .pld_convert import import_pld
        return import_pld(source, output), None
    if kind == "pixelplus":
        from .pixelplus import import_pixelplus
        return import_pixelplus(source, output), None
    if kind == "pixelplus-zip":
        from .pixelplus_zip import import_pixelplus_zip
        return import_pixelplus_zip(source, output), None
    from ..gltf.encode import ViewContent, write_file
    from .derive import derivation_step, derived_maps
    imported = READERS[kind](source)
    model = imported.model
    processing = [{"software": "scml", "version": __version__, "operation": "import",
                   "source": f"{source.name} ({imported.source_format})", "parameters": imported.parameters}]
    streamed = None
    if pyramid is not None and pyramid.applies(imported.width, imported.height) and \
            (model is not None or pyramid.mode == "always"):
        streamed = _pyramid(imported, source, output, maps, pyramid)
    derived = list(imported.maps)
    if maps and model is not None:
        processing.append({"software": "scml", "version": __version__, "operation": "derive",
                           "parameters": derivation_step(model)})
        derived = streamed.maps if streamed is not None else derived_maps(model, processing=1)
    acquisitions = None
    view_acquisition = None
    if imported.lights is not None:
        unit = imported.lights / np.linalg.norm(imported.lights, axis=1, keepdims=True)
        acquisitions = [{"lights": [{"direction": [float(v) for v in light]} for light in unit]}]
        view_acquisition = 0
    stored = streamed.stored if streamed is not None else {imported.model_id: imported.stored} if imported.stored else {}
    exact = {imported.model_id: imported.exact} if imported.exact is not None and streamed is None else {}
    view = ViewContent(imported.width, imported.height, models={imported.model_id: model} if model is not None else {},
                       maps=derived, processing={imported.model_id: 0}, acquisition=view_acquisition, pixel_size=imported.pixel_size,
                       stored=stored, exact=exact)
    bands = [{"name": "luminance", "channels": 1}] if imported.channels == 1 else None
    try:
        files = write_file(Path(output), [view], pyramid=streamed, processing=processing, acquisitions=acquisitions,
                           bands=bands)
    finally:
        if streamed is not None:
            streamed.cleanup()
    report = None if streamed is None else {"files": streamed.files, "bytes": streamed.bytes,
                                            "folder": streamed.final_name}
    return files, report


def _pyramid(imported: Imported, source: Path, output: Path, maps: bool, options):
    """The pyramid of an imported view (see :mod:`scml.legacy.pyramid_import`)."""
    from .pyramid_import import exact_plane_texels, pyramid_import
    if imported.model is None:
        raise ScmlError(f"{source}: a Relight DEM holds a depth map only, which is not written as a pyramid; "
                        f"use --pyramid never")
    if imported.exact is not None:
        planes = exact_plane_texels(*imported.exact, imported.model)
    elif imported.plane_texels is not None:
        planes = imported.plane_texels
    else:
        raise ScmlError(f"{source}: this import has no plane texels to tile (internal)")
    tiles = imported.source_pyramid
    if tiles is not None:  # a Relight pyramid keeps its own tile grid, so that its tiles can be carried
        from dataclasses import replace
        from .relight_pyramid import check_levels
        check_levels(tiles, imported.width, imported.height, str(source))
        options = replace(options, tile_size=tiles.tile_size, overlap=tiles.overlap)
    streamed = pyramid_import(imported.width, imported.height, imported.model_id, imported.model, planes, maps,
                              output, options)
    if tiles is not None:
        imported.parameters["pyramid"] = streamed.carry
    return streamed
