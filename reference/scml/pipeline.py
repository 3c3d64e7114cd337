"""The encode pipeline: acquisition folder -> fitted models and maps -> EXT_scml file."""
from __future__ import annotations

import json
import os
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import __version__
from .acquisition import Acquisition
from .bases import linear_to_srgb
from .dublin_core import DUBLIN_CORE, dublin_core_packet  # noqa: F401 - re-exported
from .errors import ScmlError
from .fit import fit_bilinear, fit_hsh, fit_lambertian, fit_ptm, fit_rbf
from .fit._streaming import DEFAULT_BLOCK_BYTES, ImageSpool, block_images_for, run_pass
from .fit.auto import choose_model
from .fit.bilinear import bilinear_plan
from .fit.linear import hsh_plan, ptm_plan
from .fit.rbf import rbf_plan, sample_reduction
from .fit_quality import fit_psnrs, psnr_lights, psnr_row_step
from .gltf.encode import (MapData, ViewContent, check_kept_sources, check_output_path, file_sha256,
                          start_planes, write_file)
from .horizon import fit_record, raise_to_horizon
from .maps import ambient_fold, ambient_values, depth_from_normals
from .models import LambertianModel
from .progress import progress_bar
from .pyramid.layout import view_size, wants_pyramid
from .pyramid.stream import stream_encode

MODEL_FITTERS = {
    "ptm": ("ptm", lambda a: fit_ptm(a, "rgb")),
    "ptm-lrgb": ("ptm", lambda a: fit_ptm(a, "lrgb")),
    "hsh1": ("hsh", lambda a: fit_hsh(a, 1)),
    "hsh2": ("hsh", lambda a: fit_hsh(a, 2)),
    "hsh3": ("hsh", lambda a: fit_hsh(a, 3)),
    "rbf": ("rbf", lambda a: fit_rbf(a, 27, linear=None)),
    "rbf-ycc": ("rbf", lambda a: fit_rbf(a, 18, color_model="ycc", linear=None)),
    "bilinear": ("bilinear", lambda a: fit_bilinear(a, 27, linear=None)),
    "ps": ("lambertian", lambda a: fit_lambertian(a, "robust")),
    "ps-ls": ("lambertian", lambda a: fit_lambertian(a, "ls")),
}
# Models whose fit is a consumer of the encode's one shared pass over the photos.  The others (photometric
# stereo) run their own fitter afterwards on the photos the pass spooled: read back, never decoded again.
MODEL_PLANS = {
    "ptm": lambda a, bar: ptm_plan(a, "rgb"),
    "ptm-lrgb": lambda a, bar: ptm_plan(a, "lrgb"),
    "hsh1": lambda a, bar: hsh_plan(a, 1),
    "hsh2": lambda a, bar: hsh_plan(a, 2),
    "hsh3": lambda a, bar: hsh_plan(a, 3),
    "rbf": lambda a, bar: rbf_plan(a, 27, linear=None, progress=bar),
    "rbf-ycc": lambda a, bar: rbf_plan(a, 18, color_model="ycc", linear=None, progress=bar),
    "bilinear": lambda a, bar: bilinear_plan(a, 27, linear=None, progress=bar),
}
PS_METHODS = {"ps": "robust", "ps-ls": "ls"}
AUTO_NAMES = {"ps": "ps", "hsh1": "hsh1", "ptm": "ptm", "hsh2": "hsh2", "hsh3": "hsh3", "rbf": "rbf",
              "bilinear": "bilinear"}
NORMAL_METHODS = {"ptm": "ptmMaximum", "hsh": "hshThreeLight", "rbf": "rbfPhotometricStereo",
                  "bilinear": "rbfPhotometricStereo"}
MAP_NAMES = ("normal", "albedo", "ambient", "depth")
DEFAULT_MAPS = ("normal", "albedo", "ambient")


@dataclass
class EncodeReport:
    """What an encode did: per model, fit seconds and fit-light PSNR; the files written."""

    files: list = field(default_factory=list)
    models: dict = field(default_factory=dict)
    auto: dict | None = None
    pyramid: dict | None = None  # tile files, bytes, folder of a pyramid encode


def parse_models(text: str) -> list[str]:
    """Model names from a comma-separated list; raises :class:`ScmlError` naming an unknown one."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    for name in names:
        if name not in MODEL_FITTERS and name != "auto":
            raise ScmlError(f"unknown model {name!r}; choose from {', '.join([*MODEL_FITTERS, 'auto'])}")
    if not names:
        raise ScmlError("no model given")
    return list(dict.fromkeys(names))


def fit_psnr(model, acquisition: Acquisition, limit: int = 16) -> float:
    """Mean PSNR (dB, display values) of the model on up to ``limit`` of its fitting lights, decoding them here.

    An encode measures the same from its shared pass instead (see :func:`fit_models`).
    """
    spool = ImageSpool(psnr_lights(len(acquisition), limit), row_step=psnr_row_step)
    try:
        run_pass(acquisition, spool=spool)
        return fit_psnrs([model], acquisition, spool)[0]
    finally:
        spool.close()


def fit_models(acquisition: Acquisition, names: list[str], ambient: bool = False,
               light_falloff: str = "none", on_fitted=None) -> tuple[dict, np.ndarray | None]:
    """Fit every model of ``names`` with each photo decoded once; returns ({name: (model, seconds, fit PSNR,
    warnings)}, the ambient map or None).

    One pass over the photos feeds every consumer at once: the least-squares
    folds (PTM, HSH), PCA-RBF's projection (its basis comes from a sampling
    pass at reduced size before), the ambient map when ``ambient``, and a
    spool of the photos that need a second look: the fit-PSNR lights, and
    every photo when a photometric-stereo model is asked for (its fitter then
    reads the spooled texels back; the robust one needs all lights of a
    pixel at once).  PCA-RBF's sampling pass decodes large JPEGs at a
    quarter or half of their size (a seventh of a full decode, see
    :func:`~scml.fit.rbf.sample_reduction`), while the shared pass's decoder
    already decodes the full photos on the other core; on photos too small
    for that both its passes read the spool instead.  ``seconds`` is the shared pass
    plus the model's own work.  ``light_falloff`` is the photometric-stereo
    fits' falloff correction (see :func:`~scml.fit.fit_lambertian`).
    ``on_fitted``, when given, is called with {name: model} as soon as every
    model is fitted, before the fit PSNR is scored (an encoder starts
    compressing the planes there).
    """
    if any(_samples_a_basis(name) for name in names) and sample_reduction(acquisition) > 1:
        # The shared pass's decoding starts now, on the other core, beside the PCA fits' reduced-size sampling pass.
        acquisition.start_decoding(*[block_images_for(acquisition, DEFAULT_BLOCK_BYTES)] * 2)
    try:
        return _fit_models(acquisition, names, ambient, light_falloff, on_fitted)
    finally:
        acquisition.stop_decoding()  # when a fit failed before the pass took the decoding over


def _samples_a_basis(name: str) -> bool:
    """Whether model ``name`` is a PCA model (PCA-RBF, bilinear) whose basis comes from a sampling pass of its own."""
    return name in MODEL_FITTERS and MODEL_FITTERS[name][0] in ("rbf", "bilinear")


def _fit_models(acquisition, names, ambient, light_falloff, on_fitted):
    """The rest of :func:`fit_models`, once the decoding may have started."""
    caught, plans, others, seconds = {}, {}, [], {}
    with progress_bar(len(acquisition), "read and fit") as bar:
        for name in names:
            start = time.perf_counter()
            with warnings.catch_warnings(record=True) as recorded:
                warnings.simplefilter("always")
                if name in MODEL_PLANS and not (_samples_a_basis(name) and sample_reduction(acquisition) == 1):
                    plans[name] = MODEL_PLANS[name](acquisition, bar)
                else:
                    others.append(name)
            caught[name] = [str(w.message) for w in recorded]
            seconds[name] = time.perf_counter() - start
        # Photometric stereo reads every light and row back; the fit PSNR only its lights' sampled rows.
        spool = ImageSpool(range(len(acquisition)), 1) if others else ImageSpool(psnr_lights(len(acquisition)),
                                                                                  psnr_row_step)
        loader = None
        if any(PS_METHODS.get(name) == "robust" for name in others):
            # The robust kernel loads from numba's cache during the pass rather than after it.
            from .fit._robust_kernel import load_in_background
            loader = load_in_background()
        try:
            folds = [f for p in plans.values() for f in p.folds]
            ambient_consumer = ambient_fold(acquisition) if ambient else None
            start = time.perf_counter()
            run_pass(acquisition, folds + ([ambient_consumer] if ambient_consumer else []),
                     [f for p in plans.values() for f in p.mixed], spool, bar)
            shared = time.perf_counter() - start
            if loader is not None:
                loader.join()  # numba's workqueue threading layer takes one parallel call at a time
            fitted_models = {}
            for name in [*plans, *others]:
                start = time.perf_counter()
                with warnings.catch_warnings(record=True) as recorded:
                    warnings.simplefilter("always")
                    if name in plans:
                        fitted_models[name] = plans[name].finish()
                    else:
                        spooled = spool.acquisition(acquisition)
                        if name in PS_METHODS:
                            fitted_models[name] = fit_lambertian(spooled, PS_METHODS[name], light_falloff=light_falloff)
                        else:
                            fitted_models[name] = MODEL_FITTERS[name][1](spooled)
                caught[name] += [str(w.message) for w in recorded]
                seconds[name] += time.perf_counter() - start + (shared if name in plans else 0.0)
            models = {name: fitted_models[name] for name in names}
            if on_fitted is not None:
                on_fitted(models)
            scores = fit_psnrs([models[name] for name in names], acquisition, spool)
        finally:
            spool.close()
    fitted = {name: (models[name], seconds[name], score, caught[name]) for name, score in zip(names, scores)}
    return fitted, ambient_values(ambient_consumer) if ambient_consumer else None


def load_annotations(path: Path) -> dict:
    """Embedded annotations from a W3C Web Annotation JSON file (one, a list, or an AnnotationCollection)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ScmlError(f"{path}: cannot read annotations ({error})") from None
    if isinstance(data, dict) and data.get("type") == "AnnotationCollection":
        data = data.get("first", {}).get("items", [])
    items = data if isinstance(data, list) else [data]
    for item in items:
        if not isinstance(item, dict) or "target" not in item:
            raise ScmlError(f"{path}: every annotation needs a target")
        targets = item["target"] if isinstance(item["target"], list) else [item["target"]]
        for target in targets:
            if isinstance(target, dict) and "source" not in target:
                target["source"] = "#/extensions/EXT_scml/views/0"
            elif isinstance(target, str):
                item["target"] = {"source": "#/extensions/EXT_scml/views/0"}
    return {"items": items}


def processing_date(acquisition: Acquisition | None) -> str:
    """A reproducible date: ``SOURCE_DATE_EPOCH`` when set, else the newest input image's modification time
    (the current time when ``acquisition`` is None)."""
    if "SOURCE_DATE_EPOCH" in os.environ:
        stamp = float(os.environ["SOURCE_DATE_EPOCH"])
    elif acquisition is None:
        stamp = time.time()
    else:
        stamps = [p.stat().st_mtime for p in acquisition.images if p.exists()]
        stamp = max(stamps) if stamps else 0.0
    return datetime.fromtimestamp(int(stamp), timezone.utc).isoformat().replace("+00:00", "Z")


def encode_acquisition(acquisition: Acquisition, output: Path, model_names: list[str], *, bits: int = 8,
                       jpeg_quality: int | None = None, metadata: dict | None = None,
                       annotations: dict | None = None, viewer: dict | None = None,
                       maps: tuple = DEFAULT_MAPS, record_sources: bool = True, keep_sources: bool = False,
                       earlier_processing: list | None = None,
                       acquisition_properties: dict | None = None, pyramid=None,
                       light_falloff: str = "none", auto_budget: float | None = None) -> EncodeReport:
    """Fit ``model_names`` to ``acquisition`` and write ``output`` with ``maps``, provenance and metadata.

    ``maps`` is a subset of ("normal", "albedo", "ambient", "depth"); albedo
    exists only when a photometric-stereo model is fitted.  Each source file
    (photographs, light file) is recorded by name and SHA-256 unless
    ``record_sources`` is false; ``keep_sources`` also stores it unchanged in
    the asset (SCML-ACQ-5).  ``earlier_processing`` (a refit) are the steps
    of the file refitted: they are kept, and each new fit step names the
    earlier step of its model in ``previous``; ``acquisition_properties``
    (dome, camera, name) are written with the lights.  ``pyramid`` (a
    :class:`~scml.pyramid.PyramidOptions`) streams the encode into a pyramid
    view when it applies to the view's size (see :mod:`scml.pyramid.stream`).
    ``light_falloff``
    (``"none"`` or ``"plane"``) corrects the photometric-stereo fits for each
    light's brightness falloff across the image, and their fit steps record
    the estimate (``parameters.lightFalloff``).  ``auto_budget`` bounds the
    bytes per pixel of the model ``auto`` chooses (see
    :func:`~scml.fit.auto.choose_model`).
    """
    unknown = [m for m in maps if m not in MAP_NAMES]
    if unknown:
        raise ScmlError(f"unknown map {unknown[0]!r}; choose from {', '.join(MAP_NAMES)}")
    check_output_path(output)
    image_records, file_records = source_records(acquisition) if record_sources or keep_sources else ([], [])
    kept = [(r, Path(p)) for r, p in (*image_records, *file_records)] if keep_sources else []
    if keep_sources:
        if len(image_records) != len(acquisition):
            raise ScmlError("--keep-sources needs the photographs as files")
        check_kept_sources(output, [r for r, _ in kept])
    report = EncodeReport()
    names = list(model_names)
    if "auto" in names:
        choice = choose_model(acquisition, budget=auto_budget)
        report.auto = {"chosen": AUTO_NAMES[choice.model], "scores": choice.scores, "toleranceDb": choice.tolerance_db}
        if auto_budget is not None:
            report.auto["budgetBytesPerPixel"] = auto_budget
        names = [AUTO_NAMES[choice.model] if n == "auto" else n for n in names]
        names = list(dict.fromkeys(names))
    date = processing_date(acquisition) if earlier_processing is None else processing_date(None)
    processing, models, view_processing = [dict(step) for step in earlier_processing or []], {}, {}
    earlier = len(processing)
    streamed = None
    if wants_pyramid(acquisition, pyramid):
        if jpeg_quality:
            raise ScmlError("pyramid tiles are PNG: leave out --jpeg, or encode without a pyramid (--pyramid never)")
        streamed = stream_encode(acquisition, names, maps, output, pyramid, bits, light_falloff)
    try:
        return _encode_fitted(acquisition, output, names, report, streamed, bits, jpeg_quality, metadata, annotations,
                              viewer, maps, image_records, file_records, kept, date, processing, models,
                              view_processing, earlier, acquisition_properties, light_falloff)
    finally:
        if streamed is not None:
            streamed.cleanup()


def _encode_fitted(acquisition, output, names, report, streamed, bits, jpeg_quality, metadata, annotations, viewer,
                   maps, image_records, file_records, kept, date, processing, models, view_processing, earlier,
                   acquisition_properties, light_falloff) -> EncodeReport:
    """The rest of :func:`encode_acquisition`: fit (unless ``streamed`` did), record the steps, write the file.

    The models' planes start quantising and compressing on every core as
    soon as the coefficients exist, while this thread scores the fit PSNR
    and derives the normals (which would otherwise leave a core idle); the
    file holds the same bytes as when they are encoded at the end.
    """
    if streamed:
        return _record_and_write(acquisition, output, names, report, streamed, bits, jpeg_quality, metadata,
                                 annotations, viewer, maps, image_records, file_records, kept, date, processing,
                                 models, view_processing, earlier, acquisition_properties, streamed.fitted, None)
    pool, pending = ThreadPoolExecutor(max_workers=os.cpu_count() or 1), {}

    def compress_planes(fitted_models: dict) -> None:
        for name, model in fitted_models.items():
            planes = start_planes(pool, model, bits, jpeg_quality)
            if planes is not None:
                pending[name] = planes
    try:
        fitted, ambient = fit_models(acquisition, names, "ambient" in maps, light_falloff, on_fitted=compress_planes)
        return _record_and_write(acquisition, output, names, report, streamed, bits, jpeg_quality, metadata,
                                 annotations, viewer, maps, image_records, file_records, kept, date, processing,
                                 models, view_processing, earlier, acquisition_properties, fitted, ambient, pending)
    finally:
        pool.shutdown(cancel_futures=True)  # after a failure: no plane is compressed in vain


def _record_and_write(acquisition, output, names, report, streamed, bits, jpeg_quality, metadata, annotations, viewer,
                      maps, image_records, file_records, kept, date, processing, models, view_processing, earlier,
                      acquisition_properties, fitted, ambient, pending=None) -> EncodeReport:
    """Record the fit steps and maps of the ``fitted`` models and write the file (see :func:`_encode_fitted`).

    ``pending`` are planes already being encoded (see :func:`~scml.gltf.encode.start_planes`), per model name.
    """
    for name in names:
        model, seconds, quality, caught = fitted[name]
        parameters = {"model": name, "lights": len(acquisition), "inputSignal": acquisition.signal}
        if np.isfinite(model.condition):
            parameters["conditionNumber"] = round(float(model.condition), 6)
        if name.startswith("rbf"):
            parameters.update({"components": model.components, "sigma": round(model.sigma, 6), **model.fit_record})
        elif name == "bilinear":
            parameters.update({"components": model.components, "resolution": model.resolution, **model.fit_record})
        parameters.update(fit_record(acquisition.directions, MODEL_FITTERS[name][0]))
        if getattr(model, "falloff", None) is not None:
            parameters["lightFalloff"] = model.falloff.record()
        if caught:
            parameters["warnings"] = caught
        if report.auto:
            parameters["autoScores"] = {k: round(v, 3) for k, v in report.auto["scores"].items()}
        if acquisition.skipped:
            parameters["skippedLightEntries"] = list(acquisition.skipped)
        step = {"software": "scml", "version": __version__, "date": date, "operation": "fit",
                "parameters": parameters, "residuals": {"psnr": round(quality, 3)}}
        step["residuals"].update(streamed.psnr_sample if streamed is not None else
                                 {"scoredLights": len(psnr_lights(len(acquisition))),
                                  "scoredRowStep": psnr_row_step(acquisition.shape)})
        if streamed is not None and name in streamed.clipped:
            step["residuals"]["clippedFraction"] = float(f"{streamed.clipped[name]:.3g}")
        previous = _earlier_step(processing[:earlier], name)
        if previous is not None:
            step["previous"] = previous
        processing.append(step)
        models[name] = model
        view_processing[name] = len(processing) - 1
        report.models[name] = {"seconds": seconds, "fitPsnr": quality}
    if streamed is not None:
        map_data = streamed.maps
        for data in map_data:
            if data.method in ("robustPhotometricStereo", "photometricStereo"):
                data.processing = next(view_processing[n] for n, m in models.items() if isinstance(m, LambertianModel))
    else:
        map_data = [m for m in _maps(acquisition, models, processing, date, ambient, "depth" in maps,
                                     "normal" in maps) if m.semantic in maps]
    lights = [{"direction": [round(float(v), 6) for v in d]} for d in raise_to_horizon(acquisition.directions)]
    for light, (record, _) in zip(lights, image_records):
        light["image"] = record
    acquisition_entry = {**(acquisition_properties or {}), "lights": lights}
    if file_records:
        acquisition_entry["sourceFiles"] = [record for record, _ in file_records]
    height, width = acquisition.shape[:2]
    if any(isinstance(m, LambertianModel) for m in models.values()):
        for needed in ("normal", "albedo"):
            if needed not in maps:
                raise ScmlError(f"a photometric-stereo model needs the {needed} map; add it to --maps")
    if streamed is not None:
        width, height = view_size(acquisition)
        report.pyramid = {"files": streamed.files, "bytes": streamed.bytes, "folder": streamed.final_name,
                          "bandRows": streamed.band_rows}
    view = ViewContent(width, height, models=models, maps=map_data, acquisition=0, processing=view_processing,
                       stored=streamed.stored if streamed else {}, pending=pending or {})
    report.files = write_file(Path(output), [view], pyramid=streamed, bits=bits, jpeg_quality=jpeg_quality,
                              acquisitions=[acquisition_entry], processing=processing,
                              metadata=metadata, annotations=annotations, viewer=viewer, kept_sources=kept)
    return report


MIME_TYPES = {".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".png": "image/png", ".tif": "image/tiff",
              ".tiff": "image/tiff", ".tga": "image/x-tga", ".dng": "image/x-adobe-dng", ".lp": "text/plain",
              ".txt": "text/plain"}


def source_record(path: Path) -> dict:
    """A source file's record: its file name, media type (when known) and SHA-256; never its location.

    Where the file lay on the encoding machine is not recorded: a URI outside
    the asset's folder cannot be read by a decoder (SCML-ACQ-2) and reveals
    that machine's layout (SCML-ACQ-3).
    """
    path = Path(path)
    record = {"name": path.name}
    if path.suffix.lower() in MIME_TYPES:
        record["mimeType"] = MIME_TYPES[path.suffix.lower()]
    try:
        record["sha256"] = file_sha256(path)
    except OSError as error:
        raise ScmlError(f"{path}: cannot read the source file ({error.strerror})") from None
    return record


def source_records(acquisition: Acquisition) -> tuple[list, list]:
    """([(record, path)] of the photographs, [(record, path)] of the light file and other capture files).

    Images that are not files (an in-memory stack) have no record.
    """
    images = [(source_record(p), p) for p in acquisition.images if Path(p).is_file()]
    files = [(source_record(p), p) for p in acquisition.source_files if Path(p).is_file()]
    return images, files


def _earlier_step(steps: list, model_name: str) -> int | None:
    """Index of the last of ``steps`` that fitted ``model_name``, else of the last step (None when there is none)."""
    for index in range(len(steps) - 1, -1, -1):
        parameters = steps[index].get("parameters")
        if isinstance(parameters, dict) and parameters.get("model") == model_name:
            return index
    return len(steps) - 1 if steps else None


def _maps(acquisition, models, processing, date, ambient, depth: bool, normal: bool = True) -> list[MapData]:
    """Albedo and normal (from photometric stereo when fitted, else the first model), ambient and depth.

    Without a photometric-stereo model the first model's normals are computed
    only when the normal map or depth is asked for.
    """
    maps = []
    lambertian = next((m for m in models.values() if hasattr(m, "albedo")), None)
    if lambertian is not None:
        name = next(n for n, m in models.items() if m is lambertian)
        method = "robustPhotometricStereo" if name == "ps" else "photometricStereo"
        normals = lambertian.normal
        step = max(i for i, p in enumerate(processing)
                   if isinstance(p.get("parameters"), dict) and p["parameters"].get("model") == name)
        maps += [MapData("albedo", method, lambertian.albedo, processing=step),
                 MapData("normal", method, normals, processing=step)]
    elif normal or depth:
        name, model = next(iter(models.items()))
        normals = model.normals()
        kind = MODEL_FITTERS[name][0]
        maps.append(MapData("normal", NORMAL_METHODS[kind], normals))
    if ambient is not None:
        maps.append(MapData("ambient", "lightAverage", ambient if acquisition.signal == "srgb" else linear_to_srgb(ambient)))
    if not depth:
        return maps
    processing.append({"software": "scml", "version": __version__, "date": date, "operation": "integrate",
                       "parameters": {"method": "DCT Poisson (Simchony)", "from": next(m.method for m in maps if m.semantic == "normal")}})
    maps.append(MapData("depth", "normalIntegration", depth_from_normals(normals, acquisition.mask), unit="px",
                        processing=len(processing) - 1))
    return maps
