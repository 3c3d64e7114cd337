"""Write an imported legacy view as a pyramid view: its planes' texels and derived maps, band of rows by band.

The legacy readers decode the whole file (PTM, RTI and Relight planes are
stored whole or must be reassembled), so the planes' texels are in memory
already; what this module bounds is everything else: the derived maps are
computed a band of rows at a time, and each plane's and map's pyramid is
written by a :class:`~scml.pyramid.tiler.PyramidWriter`, which keeps a few
rows per level (on disk) and the base level.  Texels go into the tiles
unchanged (8-bit PNG), so the full level of a pyramid import is texel for
texel the flat import's planes.
"""
from __future__ import annotations

import shutil
import time
import urllib.parse
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..atomic_write import temporary_output_folder
from ..bases import linear_to_srgb
from ..errors import ScmlError
from ..gltf.encode import MapData, StoredPlane, _channels, channel_groups, terms_per_channel
from ..imageio import encode_jpeg, encode_png
from ..progress import progress_bar
from ..pyramid.derive import halve_normals, halve_srgb, halve_texels
from ..pyramid.geometry import BASE_LIMIT, PyramidOptions, base_level
from ..pyramid.stream import MiB, StreamedView, discard_partial_pyramid, pyramid_folder_name
from ..pyramid.tiler import IN_FLIGHT_TILES, PyramidWriter, TileSink
from .relight_pyramid import DERIVED_JPEG_QUALITY, CarriedImage, carry_equal_png_tiles, carry_jpeg_plane

# Working bytes per pixel of a band besides the planes' texels: the derived maps' pass (9 virtual relightings
# with their linearised copies, the normals' solve, the three float32 maps) peaked at 459 bytes per pixel on an
# RGB PTM band (tracemalloc), and each map's texels follow.
DERIVE_BYTES_PER_PIXEL = 480 + 3 * 3


@dataclass
class PlaneTexels:
    """One coefficient plane of an import: H x W x C uint8 texels (C = 1 or 3) and what its channels hold."""

    texels: np.ndarray
    coefficients: list
    offset: list
    scale: list
    source: tuple | None = None  # (TiledPlanes, texture index): the Relight tiles this plane's texels came from


def exact_plane_texels(texels: np.ndarray, offsets: list, scales: list, model) -> list[PlaneTexels]:
    """The planes of an exact transfer (PTM, RTI: H x W x K texels), grouped as the flat writer groups them."""
    groups = channel_groups(texels.shape[-1], terms_per_channel(model))
    # _channels: a strided view for evenly spaced groups (PTM rgb, HSH), no copy of the planes
    return [PlaneTexels(_channels(texels, group) if len(group) == 3 else texels[..., group[0]:group[0] + 1], list(group),
                        [float(offsets[i]) for i in group], [float(scales[i]) for i in group]) for group in groups]


def band_rows(width: int, planes: list[PlaneTexels], options: PyramidOptions) -> int:
    """Rows per band so that a band's working memory stays within the budget (at least 2 rows)."""
    # the tiles in flight (4 channels at most, 2 bytes each) with their compressed copies, as the encoder reserves
    reserve = 3 * IN_FLIGHT_TILES * (options.tile_size + 2 * options.overlap) ** 2 * 4 * 2
    per_pixel = DERIVE_BYTES_PER_PIXEL + sum(p.texels.shape[-1] for p in planes) + 16
    usable = options.budget_mib * MiB - reserve
    if usable < 2 * width * per_pixel:
        raise ScmlError(f"--memory-budget {options.budget_mib} MiB is too small for an import {width} px wide: give "
                        f"at least {-(-(reserve + 2 * width * per_pixel) // MiB)} MiB")
    rows = usable // (width * per_pixel)
    return int(max(2, rows - rows % 2))


def check_options(options: PyramidOptions) -> None:
    """One-line refusal of unusable tile geometry or budget (the encoder's own checks)."""
    if options.tile_size < 1 or not 0 <= options.overlap < options.tile_size:
        raise ScmlError(f"--tile-size must be >= 1 and --overlap in [0, tile size), not {options.tile_size} "
                        f"and {options.overlap}")
    if not 1 <= options.base_target <= BASE_LIMIT:
        raise ScmlError(f"the base level's larger side must be 1-{BASE_LIMIT} px, not {options.base_target}")
    if options.budget_mib < 16:
        raise ScmlError(f"--memory-budget must be at least 16 MiB, not {options.budget_mib}")


def _map_band(semantic: str, derived: list[MapData]) -> np.ndarray:
    """A band's 8-bit texels of a derived map, encoded exactly as the flat writer encodes the same values."""
    entry = next(m for m in derived if m.semantic == semantic)
    values = np.asarray(entry.values, np.float32)
    if semantic == "normal":
        return np.rint((np.clip(values, -1, 1) + 1) * np.float32(127.5)).astype(np.uint8)
    display = values if semantic == "ambient" else linear_to_srgb(values)
    return np.rint(np.clip(display, 0, 1) * np.float32(255)).astype(np.uint8)


def pyramid_import(width: int, height: int, model_id: str, model, planes: list[PlaneTexels], derive_maps: bool,
                   output: Path, options: PyramidOptions, map_processing: int = 1) -> StreamedView:
    """Write the pyramid of every plane (``planes``, full-resolution texels) and, with ``derive_maps``, of the
    normal, albedo and ambient maps derived from ``model`` a band at a time.

    Returns a :class:`~scml.pyramid.stream.StreamedView` whose base-level planes and maps become the
    material's textures; the tiles are in a temporary folder beside ``output`` that
    :func:`scml.gltf.encode.write_file` renames into place (or :meth:`StreamedView.cleanup` removes).
    """
    from .derive import derived_maps

    check_options(options)
    output = Path(output)
    parent = output.parent if str(output.parent) else Path(".")
    folder = temporary_output_folder(parent, f".{output.stem}_pyramid.", ".tmp")
    final_name = pyramid_folder_name(output)
    level = base_level(width, height, options.base_target)
    sink = TileSink()
    writers: list[PyramidWriter] = []
    started = time.perf_counter()
    try:
        def writer(name: str, channels: int, halve, srgb: bool = False) -> PyramidWriter:
            made = PyramidWriter(folder, name, width, height, channels, np.uint8, tile_size=options.tile_size,
                                 overlap=options.overlap, base_level=level, halve=halve, sink=sink, srgb=srgb)
            writers.append(made)
            return made

        names = [f"v0-{model_id}-{i}" for i in range(len(planes))]
        carried, refusals = {}, []
        for i, plane in enumerate(planes):
            if plane.source is not None and plane.source[0].suffix == "jpg" and plane.texels.shape[-1] == 3:
                result = carry_jpeg_plane(*plane.source, folder, names[i], width, height, level, plane.texels)
                if isinstance(result, CarriedImage):
                    carried[i] = result
                else:
                    refusals.append(f"plane {plane.source[1]}: {result}")
        plane_writers = {i: writer(names[i], plane.texels.shape[-1], halve_texels)
                         for i, plane in enumerate(planes) if i not in carried}
        map_kinds = ("normal", "albedo", "ambient") if derive_maps and model is not None else ()
        map_writers = {m: writer(f"v0-{m}", 3 if m == "normal" else model_channels(model),
                                 halve_normals if m == "normal" else halve_srgb, srgb=m != "normal")
                       for m in map_kinds}
        rows = band_rows(width, planes, options)
        with progress_bar(height, "tile (rows)") as bar:
            for top in range(0, height, rows):
                bottom = min(height, top + rows)
                for i, made in plane_writers.items():
                    made.add_rows(np.ascontiguousarray(planes[i].texels[top:bottom]))
                if map_kinds:
                    derived = derived_maps(replace(model, coefficients=model.coefficients[top:bottom]), map_processing)
                    for semantic, made in map_writers.items():
                        made.add_rows(_map_band(semantic, derived))
                bar.update(bottom - top)
        for made in writers:
            made.finish()
        sink.close()
        png_carried = sum(carry_equal_png_tiles(*planes[i].source, folder, names[i], width, height)
                          for i in plane_writers if planes[i].source is not None and planes[i].source[0].suffix == "png")
        stored = {model_id: [StoredPlane(encode_jpeg(carried[i].base, DERIVED_JPEG_QUALITY), "image/jpeg",
                                         plane.coefficients, plane.offset, plane.scale) if i in carried else
                             StoredPlane(encode_png(plane_writers[i].base), "image/png", plane.coefficients,
                                         plane.offset, plane.scale) for i, plane in enumerate(planes)]}
        methods = {"normal": None, "albedo": "photometricStereo", "ambient": "lightAverage"}
        if map_kinds:
            from .derive import NORMAL_METHODS
            methods["normal"] = NORMAL_METHODS[type(model)]
        maps = [MapData(m, methods[m], None, processing=map_processing, texels=map_writers[m].base) for m in map_kinds]
        quoted = urllib.parse.quote(final_name)
        streamed = StreamedView(
            fitted={}, clipped={}, stored=stored, maps=maps,
            pyramid={"tileSize": options.tile_size, "overlap": options.overlap, "baseLevel": level},
            plane_uris={model_id: [f"{quoted}/{name}" for name in names]},
            map_uris=[f"{quoted}/{map_writers[m].name}" for m in map_kinds], folder=folder, final_name=final_name,
            files=sink.files + len(writers) + sum(c.files for c in carried.values()),
            bytes=sink.bytes + sum(c.bytes for c in carried.values()), band_rows=rows,
            seconds={"tiles": time.perf_counter() - started})
        # what became of a Relight source's tiles, for the import's processing step
        streamed.carry = {"tilesCarried": sum(c.carried for c in carried.values()) + png_carried,
                          "tilesDerived": sum(c.derived for c in carried.values()),
                          **({"reencoded": refusals} if refusals else {}),
                          **({"derivedLevels": notes} if (notes := [f"plane {planes[i].source[1]}: {c.note}"
                                                                      for i, c in carried.items() if c.note]) else {})}
        return streamed
    except BaseException:
        discard_partial_pyramid(writers, sink, folder)
        raise


def model_channels(model) -> int:
    """Colour channels of a model's output (1 for a luminance PTM, else 3)."""
    coefficients = model.coefficients
    return coefficients.shape[2] if coefficients.ndim == 4 else 3
