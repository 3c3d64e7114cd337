"""The streaming pyramid encode: photos decoded once, band of rows by band of rows, fitted and tiled as they pass.

Order of work:

1. a cheap pre-pass fits every model to a reduced-size copy of the stack
   (JPEGs decoded DCT-scaled) and chooses each plane's quantisation from it
   (quantiles widened by a margin), since tiles are written before the full
   range is known; values outside are clipped and the clipped fraction is
   reported (SCML-QUANT-8);
2. one pass over the photos, a band of rows at a time: every per-pixel fit
   (PTM, HSH, least-squares and robust photometric stereo, PCA-RBF's
   projection with the pre-pass's basis), the normal, albedo and ambient
   maps and the fit PSNR run on the band; the band's texels go to one
   :class:`~scml.pyramid.tiler.PyramidWriter` per plane and map, which
   writes the full level's tiles and every coarser level's as rows arrive;
3. the base level (kept by the writers) becomes the material's textures.

Memory: the band (sized from the budget), the fits' per-band arrays, a few
tiles in flight, the pre-pass's reduced stack and the base level; not the
image size.  Everything is written into a temporary folder beside the output
that the file writer renames into place at the very end.
"""
from __future__ import annotations

import shutil
import time
import urllib.parse
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..acquisition import Acquisition
from ..atomic_write import temporary_output_folder
from ..bases import linear_to_srgb
from ..errors import ScmlError
from ..fit._fold_kernel import load_compiled
from ..fit._streaming import FitPlan, LinearFold, run_pass, solve_operator
from ..fit.linear import hsh_plan, ptm_plan
from ..fit.photometric_stereo import _from_scaled_normals, _light_scale, _texel_table
from ..fit.bilinear import bilinear_plan
from ..fit.rbf import rbf_plan
from ..fit_quality import _photo, _relight, psnr_lights, psnr_row_step
from ..gltf.encode import MapData, StoredPlane, _channels, channel_groups, model_vector, terms_per_channel
from ..horizon import raise_to_horizon
from ..imageio import encode_png
from ..maps import ambient_fold, ambient_values
from ..memory import resident_bytes
from ..models import LambertianModel
from ..progress import progress_bar
from .bands import READ_ROWS, BandReader, reduced_stack
from .derive import halve_normals, halve_srgb, halve_texels
from .geometry import BASE_LIMIT, PyramidOptions, base_level, level_size
from .tiler import IN_FLIGHT_TILES, PyramidWriter, TileSink

MiB = 1 << 20
RANGE_QUANTILE = 1e-4  # per channel: the [q, 1 - q] quantile range of the reduced-size coefficients ...
RANGE_MARGIN = 0.1  # ... widened by this fraction of its width on each side (full-size values spread wider)
PREPASS_SHARE = 0.5  # of the working budget, for the reduced stack and its fit

PLAN_FACTORIES = {
    "ptm": lambda a: ptm_plan(a, "rgb"),
    "ptm-lrgb": lambda a: ptm_plan(a, "lrgb"),
    "hsh1": lambda a: hsh_plan(a, 1),
    "hsh2": lambda a: hsh_plan(a, 2),
    "hsh3": lambda a: hsh_plan(a, 3),
    "rbf": lambda a: rbf_plan(a, 27, linear=None),
    "rbf-ycc": lambda a: rbf_plan(a, 18, color_model="ycc", linear=None),
    "bilinear": lambda a: bilinear_plan(a, 27, linear=None),
}
PHOTOMETRIC_STEREO = {"ps": "robust", "ps-ls": "ls"}


class TexelAcquisition(Acquisition):
    """The lights of ``source`` with the given L x H x W x C texels as photos (a band, or the reduced stack)."""

    def __init__(self, source: Acquisition, texels: np.ndarray):
        super().__init__(source.directions, list(source.images), signal=source.signal,
                         intensities=source.intensities, shape=tuple(texels.shape[1:]))
        self.texels = texels

    def image_bytes(self) -> int:
        return int(self.texels[0].nbytes)

    def iter_pixels(self, prefetch: int = 0, hold: int | None = None, reduce: int = 1):
        yield from self.texels


@dataclass
class StreamedView:
    """What the streaming encode produced for one view: base-level content for the glTF, tiles in ``folder``."""

    fitted: dict  # model name -> (base-level model, seconds, fit PSNR dB, warnings)
    clipped: dict  # model name -> fraction of its coefficient values clipped by quantisation
    stored: dict  # model name -> [StoredPlane] of the base level
    maps: list  # [MapData] of the base level (texels)
    pyramid: dict  # the view's "pyramid" object
    plane_uris: dict  # model name -> [uri of each plane]
    map_uris: list  # uri of each map, in the order of ``maps``
    folder: Path  # the temporary folder holding the tile folders
    final_name: str  # the folder's name once renamed beside the output
    files: int = 0
    bytes: int = 0
    band_rows: int = 0
    psnr_sample: dict = field(default_factory=dict)  # the fit PSNR's scored lights and row step
    seconds: dict = field(default_factory=dict)

    def cleanup(self) -> None:
        """Remove the temporary folder if it is still there (after a failure)."""
        shutil.rmtree(self.folder, ignore_errors=True)


def discard_partial_pyramid(writers: list, sink: TileSink, folder: Path) -> None:
    """After a failure: close the open pyramid writers and the tile sink and remove the temporary ``folder``,
    so that no partial output stays; a second failure while closing gives way to the first."""
    for made in writers:
        made.close()
    try:
        sink.close()
    except Exception:  # noqa: BLE001 - the first failure is the one to report
        pass
    shutil.rmtree(folder, ignore_errors=True)


def pyramid_folder_name(output: Path) -> str:
    """The folder beside ``output`` that holds its tiles: ``{stem}_pyramid``."""
    return f"{Path(output).stem}_pyramid"


def bytes_per_pixel(lights: int, channels: int, itemsize: int, coefficients: int) -> int:
    """Working bytes per pixel of a band: the band twice (the next is decoded meanwhile), the fits' float32
    results with their copies, and the maps', PSNR's and derivation's temporaries."""
    return 2 * lights * channels * itemsize + 12 * coefficients + 400


def fixed_bytes(lights: int, width: int, channels: int, itemsize: int, options: PyramidOptions) -> int:
    """Working memory besides the band: the decoders' row buffers (up to two crops of READ_ROWS rows per photo),
    the tiles in flight with their compressed copies, and each open decoder's own state (eight JPEG decoders
    took 9-10 MiB once opened: 1.5 MiB a photo is reserved)."""
    tile = (options.tile_size + 2 * options.overlap) ** 2 * 4 * 2
    return 2 * READ_ROWS * lights * width * channels * itemsize + 3 * IN_FLIGHT_TILES * tile + lights * 3 * MiB // 2


def stream_encode(acquisition: Acquisition, names: list[str], maps: tuple, output: Path, options: PyramidOptions,
                  bits: int = 8, light_falloff: str = "none") -> StreamedView:
    """Fit ``names`` to ``acquisition`` band by band and write every plane's and map's pyramid.

    ``maps`` is a subset of ("normal", "albedo", "ambient"); the depth map
    integrates the whole view at once and is refused.  ``bits`` (8 or 16)
    is the coefficient planes' texel depth.  The tiles are written into a
    temporary folder beside ``output``; the caller renames it (see
    :func:`scml.gltf.encode.write_file`) or calls :meth:`StreamedView.cleanup`.
    ``light_falloff`` ``"plane"`` divides each light's falloff out before
    robust photometric stereo (``ps``), the planes estimated from the
    pre-pass's reduced stack (see :mod:`scml.fit.ps_falloff`).
    """
    if "depth" in maps:
        raise ScmlError("the depth map integrates the whole view at once and is not streamed: "
                        "leave depth out of --maps for a pyramid encode")
    unknown = [n for n in names if n not in PLAN_FACTORIES and n not in PHOTOMETRIC_STEREO]
    if unknown:
        raise ScmlError(f"model {unknown[0]!r} cannot be streamed into a pyramid")
    if options.tile_size < 1 or not 0 <= options.overlap < options.tile_size:
        raise ScmlError(f"--tile-size must be >= 1 and --overlap in [0, tile size), not {options.tile_size} "
                        f"and {options.overlap}")
    if not 1 <= options.base_target <= BASE_LIMIT:
        raise ScmlError(f"the base level's larger side must be 1-{BASE_LIMIT} px, not {options.base_target}")
    if options.budget_mib < 16:
        raise ScmlError(f"--memory-budget must be at least 16 MiB, not {options.budget_mib}")
    if light_falloff == "plane" and "ps-ls" in names:
        raise ScmlError("--light-falloff plane in a pyramid encode applies to robust photometric stereo (ps), "
                        "not ps-ls: use --models ps, or --pyramid never")
    reader = BandReader(acquisition)
    height, width, channels = reader.shape
    lights = len(acquisition)
    # The budget bounds the whole process: what it holds already (interpreter, libraries, open decoders, the
    # compiled folding loop) is spent.
    load_compiled()
    held = resident_bytes()
    budget = options.budget_mib * MiB - held
    if budget < 16 * MiB:
        raise ScmlError(f"--memory-budget {options.budget_mib} MiB is too small: the process already holds "
                        f"{held / MiB:.0f} MiB (interpreter, libraries, decoders); give at least "
                        f"{-(-(held + 16 * MiB) // MiB)} MiB")
    started = time.perf_counter()
    prepass = _prepass(acquisition, reader, names, budget, bits, light_falloff == "plane" and "ps" in names)
    seconds = {"prepass": time.perf_counter() - started}
    coefficient_count = sum(sum(len(g) for g in groups) for groups, _ in prepass.ranges.values())
    per_pixel = bytes_per_pixel(lights, channels, reader.dtype.itemsize, coefficient_count + 3 * channels + 9)
    level = base_level(width, height, options.base_target)
    base_width, base_height = level_size(width, height, level)
    # Every plane's and map's base-level texels stay in memory until the file is written.
    base_bytes = base_width * base_height * (coefficient_count * (2 if bits == 16 else 1) + 3 + 2 * channels)
    reserve = fixed_bytes(lights, width, channels, reader.dtype.itemsize, options) + base_bytes
    if reserve + 2 * width * per_pixel > budget:
        raise ScmlError(f"--memory-budget {options.budget_mib} MiB is too small for {lights} photos {width} px wide: "
                        f"give at least {-(-(held + reserve + 2 * width * per_pixel) // MiB)} MiB")
    rows = max(2, min(height, (budget - reserve) // max(1, width * per_pixel)))
    rows -= rows % 2 if rows < height else 0

    output = Path(output)
    parent = output.parent if str(output.parent) else Path(".")
    folder = temporary_output_folder(parent, f".{output.stem}_pyramid.", ".tmp")
    final_name = pyramid_folder_name(output)
    view_pyramid = {"tileSize": options.tile_size, "overlap": options.overlap, "baseLevel": level}
    sink = TileSink()
    writers: list[PyramidWriter] = []
    try:
        def writer(name: str, count: int, dtype, halve, srgb: bool = False) -> PyramidWriter:
            made = PyramidWriter(folder, name, width, height, count, dtype, tile_size=options.tile_size,
                                 overlap=options.overlap, base_level=level, halve=halve, sink=sink, srgb=srgb)
            writers.append(made)
            return made

        plane_dtype = np.uint16 if bits == 16 else np.uint8
        plane_writers = {name: [writer(f"v0-{name}-{i}", len(group), plane_dtype, halve_texels)
                                for i, group in enumerate(groups)]
                         for name, (groups, _) in prepass.ranges.items()}
        lambertian = next((n for n in names if n in PHOTOMETRIC_STEREO), None)
        map_kinds = [m for m in ("albedo", "normal", "ambient") if m in maps and (m != "albedo" or lambertian)]
        map_writers = {m: writer(f"v0-{m}", 3 if m == "normal" else channels, np.uint8,
                                 halve_normals if m == "normal" else halve_srgb, srgb=m != "normal")
                       for m in map_kinds}
        errors = {name: np.zeros(len(prepass.psnr_lights)) for name in names}
        stride = psnr_row_step(reader.shape)
        clipped = {name: 0 for name in prepass.ranges}
        directions = raise_to_horizon(acquisition.directions)
        fit_seconds = 0.0
        with progress_bar(height, "fit and tile (rows)") as bar, ThreadPoolExecutor(max_workers=1) as decoder:
            upcoming = decoder.submit(reader.read, 0, rows)
            for top in range(0, height, rows):
                band = upcoming.result()
                if top + rows < height:
                    upcoming = decoder.submit(reader.read, top + rows, rows)
                start = time.perf_counter()
                band_acquisition = TexelAcquisition(acquisition, band)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the pre-pass reported the fits' warnings once
                    models, ambient = _fit_band(band_acquisition, names, prepass, "ambient" in map_kinds,
                                                gains=(top, height))
                sampled = np.arange(-top % stride, len(band[0]), stride)
                for name, model in models.items():
                    _add_errors(errors[name], model, band_acquisition, prepass.psnr_lights, directions, sampled)
                    if name in plane_writers:
                        groups, ranges = prepass.ranges[name]
                        _, vector = model_vector(model)
                        texels, count = quantize_fixed(vector, *prepass.vector_ranges[name], bits)
                        clipped[name] += count
                        for plane, group in zip(plane_writers[name], groups):
                            plane.add_rows(np.ascontiguousarray(texels[..., group]))
                for semantic, made in map_writers.items():
                    made.add_rows(_map_texels(semantic, models, names, lambertian, ambient, acquisition.signal))
                fit_seconds += time.perf_counter() - start
                bar.update(len(band[0]))
        for made in writers:
            made.finish()
        sink.close()
        stored, fitted = {}, {}
        for name, (groups, ranges) in prepass.ranges.items():
            stored[name] = [StoredPlane(encode_png(made.base), "image/png", group, list(offset), list(scale), bits)
                            for made, group, (offset, scale) in zip(plane_writers[name], groups, ranges)]
        total = len(range(0, height, stride)) * width * channels
        for name in names:
            with np.errstate(divide="ignore"):
                mse = errors[name] / total
                per_light = np.where(mse > 0, 10 * np.log10(1.0 / np.maximum(mse, 1e-300)), np.inf)
            score = float(np.mean(per_light)) if len(per_light) else float("nan")
            # the pre-pass's reduced-size model: its JSON properties (basis, sigma, ...) are the file's
            fitted[name] = (prepass.models[name], prepass.seconds[name] + fit_seconds, score, prepass.warnings[name])
        map_data = [MapData(m, _map_method(m, names, lambertian), None, texels=map_writers[m].base) for m in map_kinds]
        values = {name: height * width * sum(len(g) for g in groups) for name, (groups, _) in prepass.ranges.items()}
        quoted = urllib.parse.quote(final_name)
        seconds["bands"] = fit_seconds
        return StreamedView(
            fitted=fitted, clipped={n: clipped[n] / max(1, values[n]) for n in clipped}, stored=stored, maps=map_data,
            pyramid=view_pyramid,
            plane_uris={n: [f"{quoted}/{w.name}" for w in plane_writers[n]] for n in plane_writers},
            map_uris=[f"{quoted}/{map_writers[m].name}" for m in map_kinds], folder=folder, final_name=final_name,
            files=sink.files + len(writers), bytes=sink.bytes, band_rows=rows, seconds=seconds,
            psnr_sample={"scoredLights": len(prepass.psnr_lights), "scoredRowStep": stride})
    except BaseException:
        discard_partial_pyramid(writers, sink, folder)
        raise


@dataclass
class _Prepass:
    """What the reduced-size pre-pass decided: per model its plane groups and (offset, scale) per group, the
    plans whose basis the bands reuse, the warnings of the fits, their seconds, and the PSNR lights."""

    ranges: dict
    plans: dict
    warnings: dict
    seconds: dict
    psnr_lights: list
    condition: dict
    models: dict
    vector_ranges: dict = field(default_factory=dict)  # model name -> (offsets [K], scales [K]) over its vector
    falloff: object = None  # the LightFalloff divided out before robust PS, or None


def _reduction(height: int, width: int, per_pixel: int, budget: int) -> int:
    """The smallest power of two that brings the reduced stack and its fit within the pre-pass's share."""
    factor = 1
    while -(-height // factor) * -(-width // factor) * per_pixel > PREPASS_SHARE * budget and factor < min(height, width):
        factor *= 2
    return factor


class _ReducedStack:
    """The reduced stack (N x h x W x C texels) read as :func:`~scml.fit.ps_falloff.estimate_falloff` reads a
    texel stack: its shape and bands of rows."""

    def __init__(self, texels: np.ndarray):
        self.texels, self.shape, self.dtype = texels, texels.shape, texels.dtype

    def read_band(self, top: int, rows: int, buffer: np.ndarray) -> np.ndarray:
        return self.texels[:, top:top + rows]


def _reduced_falloff(reduced: TexelAcquisition, factor: int, mask: np.ndarray | None):
    """Each light's falloff plane estimated from the reduced stack: the plane is in image coordinates from -1 to 1,
    so the reduced image gives the full one's (to within a reduced pixel's offset of its centre)."""
    from ..fit.photometric_stereo import _light_scale, _texel_table
    from ..fit.ps_falloff import estimate_falloff
    texels = reduced.texels
    srgb = reduced.signal == "srgb"
    table = None if texels.dtype == np.float32 else _texel_table(texels.dtype, srgb)
    if mask is not None:
        mask = np.asarray(mask)[::factor, ::factor][:texels.shape[1], :texels.shape[2]]
    return estimate_falloff(_ReducedStack(texels), table, srgb, _light_scale(reduced, len(texels), texels.shape[3]),
                            mask)


def _prepass(acquisition: Acquisition, reader: BandReader, names: list[str], budget: int, bits: int,
             correct_falloff: bool = False) -> _Prepass:
    height, width, channels = reader.shape
    per_pixel = bytes_per_pixel(len(acquisition), channels, reader.dtype.itemsize, 40 * len(names)) // 2
    factor = _reduction(height, width, per_pixel, budget)
    reduced = TexelAcquisition(acquisition, reduced_stack(acquisition, factor))
    caught, seconds, plans = {}, {}, {}
    for name in names:
        start = time.perf_counter()
        with warnings.catch_warnings(record=True) as recorded:
            warnings.simplefilter("always")
            if name in PLAN_FACTORIES:
                plans[name] = PLAN_FACTORIES[name](reduced)
            else:
                solve_operator(acquisition.directions, "photometric stereo")
        caught[name] = list(dict.fromkeys(str(w.message) for w in recorded))
        seconds[name] = time.perf_counter() - start
    falloff = _reduced_falloff(reduced, factor, getattr(acquisition, "mask", None)) if correct_falloff else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models, _ = _fit_band(reduced, names, _Prepass({}, plans, caught, seconds, [], {}, {}, falloff=falloff), False,
                              first=True)
    for name, model in models.items():
        if PHOTOMETRIC_STEREO.get(name) == "robust":
            model.falloff = falloff  # the processing step records it
    ranges = {}
    for name, model in models.items():
        _, vector = model_vector(model)
        if vector is None:
            continue
        groups = channel_groups(vector.shape[-1], terms_per_channel(model))
        ranges[name] = (groups, [_range(_select(vector, group), exact=factor == 1) for group in groups])
    vector_ranges = {}
    for name, (groups, group_ranges) in ranges.items():
        count = sum(len(g) for g in groups)
        offsets, scales = np.zeros(count, np.float32), np.ones(count, np.float32)
        for group, (offset, scale) in zip(groups, group_ranges):
            offsets[group], scales[group] = offset, scale
        vector_ranges[name] = (offsets, scales)
    return _Prepass(ranges, plans, caught, seconds, psnr_lights(len(acquisition)),
                    {n: m.condition for n, m in models.items()}, models, vector_ranges, falloff)


def _range(values: np.ndarray, exact: bool) -> tuple[list, list]:
    """(offsets, scales) as float32-exact floats for H x W x k ``values``: the minimum and maximum when the
    pre-pass saw every pixel (the flat encoder's choice), else widened quantiles (see RANGE_QUANTILE)."""
    flat = values.reshape(-1, values.shape[-1]).astype(np.float64)
    finite = np.where(np.isfinite(flat), flat, 0.0)
    if exact:
        low, high = finite.min(axis=0), finite.max(axis=0)
    else:
        low = np.quantile(finite, RANGE_QUANTILE, axis=0)
        high = np.quantile(finite, 1 - RANGE_QUANTILE, axis=0)
        margin = RANGE_MARGIN * (high - low)
        low, high = low - margin, high + margin
    scale = np.where(high > low, high - low, 1.0)
    return [float(v) for v in low.astype(np.float32)], [float(v) for v in scale.astype(np.float32)]


def _select(vector: np.ndarray, group: list) -> np.ndarray:
    """The channels ``group`` of H x W x K ``vector``: a strided view when evenly spaced (PTM, HSH), no copy."""
    return _channels(vector, group)


CHUNK_VALUES = 1 << 17  # values quantised per step: the float64 buffer stays in the caches


def quantize_fixed(values: np.ndarray, offset, scale, bits: int) -> tuple[np.ndarray, int]:
    """(texels, number of values clipped) of H x W x K ``values`` with given per-channel float32 offsets and scales.

    The arithmetic is the flat encoder's (:func:`scml.gltf.quantize.quantize`): float64 (v - offset) / scale,
    clipped to [0, 1], times 2^bits - 1, rounded to nearest; a few rows at a time.
    """
    levels = (1 << bits) - 1
    half = 0.5 / levels
    offset64, scale64 = np.asarray(offset, np.float64), np.asarray(scale, np.float64)
    texels = np.empty(values.shape, np.uint16 if bits == 16 else np.uint8)
    rows = max(1, CHUNK_VALUES // max(1, int(np.prod(values.shape[1:]))))
    work = np.empty((min(rows, len(values)),) + values.shape[1:], np.float64)
    clipped = 0
    for top in range(0, len(values), rows):
        out = work[:len(values[top:top + rows])]
        np.subtract(values[top:top + rows], offset64, out=out)
        np.divide(out, scale64, out=out)
        # clipped: values farther outside the range than half a texel, whose error the clip enlarges
        clipped += int(np.count_nonzero((out < -half) | (out > 1 + half)))
        np.clip(out, 0, 1, out=out)
        np.multiply(out, levels, out=out)
        np.rint(out, out=out)
        texels[top:top + rows] = out
    return texels, clipped


def _fit_band(band: TexelAcquisition, names: list[str], prepass: _Prepass, ambient: bool,
              first: bool = False, gains: tuple | None = None) -> tuple[dict, np.ndarray | None]:
    """({name: model of the band's rows}, the band's ambient map or None): every fit in one pass over the band.

    ``first``: the pre-pass itself, whose plans were made for this very acquisition.  ``gains``: (top row,
    view height) of the band, for the falloff of ``prepass`` (the pre-pass's own stack is a whole image).
    """
    plans: dict[str, FitPlan] = {}
    for name in names:
        if name in PLAN_FACTORIES:
            plan = prepass.plans[name]
            plans[name] = plan if first else plan.rows(band) if plan.rows is not None else PLAN_FACTORIES[name](band)
    least_squares = {}
    for name in names:
        if PHOTOMETRIC_STEREO.get(name) == "ls":
            operator, condition = solve_operator(band.directions, "photometric stereo")
            least_squares[name] = (LinearFold(operator, True), condition)
    ambient_consumer = ambient_fold(band) if ambient else None
    folds = [f for p in plans.values() for f in p.folds] + [f for f, _ in least_squares.values()]
    folds += [ambient_consumer] if ambient_consumer is not None else []
    mixed = [f for p in plans.values() for f in p.mixed]
    if folds or mixed:
        run_pass(band, folds, mixed)
    models = {name: plan.finish() for name, plan in plans.items()}
    for name, (fold, condition) in least_squares.items():
        models[name] = _from_scaled_normals(fold.values(), condition)
    for name in names:
        if PHOTOMETRIC_STEREO.get(name) == "robust":
            models[name] = _robust_band(band, prepass.falloff, *(gains or (0, band.texels.shape[1])))
    return {name: models[name] for name in names}, ambient_values(ambient_consumer) if ambient_consumer else None


def _robust_band(band: TexelAcquisition, falloff=None, top: int = 0, height: int | None = None) -> LambertianModel:
    """Robust photometric stereo of a band's pixels (the kernel of :func:`~scml.fit.photometric_stereo.fit_lambertian`),
    with ``falloff`` (a :class:`~scml.fit.ps_falloff.LightFalloff` or None) divided out of rows ``top`` onwards of a
    view ``height`` rows high."""
    from ..bases import srgb_to_linear
    from ..fit._robust_kernel import light_table, robust_band, robust_band_values

    directions = np.ascontiguousarray(band.directions, dtype=np.float64)
    _, condition = solve_operator(directions, "photometric stereo")
    lights, rows, width, channels = band.texels.shape
    flat = np.ascontiguousarray(band.texels).reshape(lights, rows * width, channels)
    normal = np.zeros((rows, width, 3), np.float32)
    albedo = np.zeros((rows, width, channels), np.float32)
    scale = _light_scale(band, lights, channels)
    srgb = band.signal == "srgb"
    table = light_table(directions)
    row_gain, column_gain = falloff.gains(top, rows, height or rows, width) if falloff is not None else (None, None)
    if flat.dtype == np.float32:
        values = srgb_to_linear(flat).astype(np.float32) if srgb else flat
        robust_band_values(values, scale, row_gain, column_gain, table, normal.reshape(-1, 3),
                           albedo.reshape(-1, channels))
    else:
        robust_band(flat, _texel_table(flat.dtype, srgb), scale, row_gain, column_gain, table, normal.reshape(-1, 3),
                    albedo.reshape(-1, channels))
    return LambertianModel(normal, albedo, "linear", condition)


def _add_errors(errors: np.ndarray, model, band: TexelAcquisition, lights: list, directions: np.ndarray,
                rows: np.ndarray) -> None:
    """Add the squared errors of ``model`` on the band's ``rows`` at each of ``lights`` to ``errors``
    (as :func:`~scml.fit_quality.fit_psnrs` does for the whole view)."""
    if not len(rows):
        return
    model = _rows_of(model, rows)
    for column, light in enumerate(lights):
        photo = _photo(band, light, band.texels[light][rows])
        relit = _relight(model, directions[light])
        if model.signal == "linear" and band.signal == "srgb":
            relit = linear_to_srgb(relit).astype(np.float32)
        difference = np.subtract(relit, photo, dtype=np.float32).reshape(-1)
        errors[column] += float(np.dot(difference, difference))


def _rows_of(model, rows: np.ndarray):
    """``model`` restricted to the band rows ``rows`` (a copy of those rows of its per-pixel arrays)."""
    if isinstance(model, LambertianModel):
        return replace(model, normal=model.normal[rows], albedo=model.albedo[rows])
    return replace(model, coefficients=model.coefficients[rows])


NORMAL_METHODS = {"ptm": "ptmMaximum", "ptm-lrgb": "ptmMaximum", "hsh1": "hshThreeLight", "hsh2": "hshThreeLight",
                  "hsh3": "hshThreeLight", "rbf": "rbfPhotometricStereo", "rbf-ycc": "rbfPhotometricStereo",
                  "bilinear": "rbfPhotometricStereo"}


def _map_method(semantic: str, names: list[str], lambertian: str | None) -> str:
    """The map's ``method``, as the flat encoder names it."""
    if semantic == "ambient":
        return "lightAverage"
    if lambertian is not None:
        return "robustPhotometricStereo" if lambertian == "ps" else "photometricStereo"
    return NORMAL_METHODS[names[0]]


def _display_texels(values: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(values, 0, 1) * np.float32(255)).astype(np.uint8)


def _map_texels(semantic: str, models: dict, names: list[str], lambertian: str | None, ambient, signal: str) -> np.ndarray:
    """A band's 8-bit texels of a map, encoded as the flat encoder encodes that map."""
    if semantic == "normal":
        normals = models[lambertian].normal if lambertian else models[names[0]].normals()
        return np.rint((np.clip(np.asarray(normals, np.float32), -1, 1) + 1) * np.float32(127.5)).astype(np.uint8)
    if semantic == "albedo":
        return _display_texels(linear_to_srgb(models[lambertian].albedo))
    return _display_texels(ambient if signal == "srgb" else linear_to_srgb(ambient))
