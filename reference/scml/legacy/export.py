"""Export EXT_scml models back to legacy formats: PTM 1.2, RTI (.rti) and Relight web folders.

When a model's planes hold 8-bit texels whose offsets and scales the target
format can express (as an import writes them), the texels go out unchanged,
so legacy → EXT_scml → legacy reproduces the source's coefficient bytes.
Otherwise the coefficients are requantised to 8 bits with the target's own
scale/bias convention.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ScmlError
from ..gltf.decode import model_planes
from ..gltf.encode import current_umask
from ..gltf.quantize import short_float
from ..imageio import decode_image, encode_jpeg
from .deepzoom import pyramid_files
from .importer import RELIGHT_PTM_TO_SPEC
from .ptm import PTMFile, write_ptm
from .rti import RTIFile, write_rti

RELIGHT_JPEG_QUALITY = 95  # the export measures and prints what it loses (lowest plane PSNR); --lossless is exact


def _vector(planes: list, count: int, height: int, width: int):
    """(uint8 texels H×W×count or None when some plane is not 8-bit, offsets, scales), indexed by coefficient."""
    texels = np.zeros((height, width, count), np.uint8)
    offsets, scales, eight_bit = [0.0] * count, [1.0] * count, True
    for plane in planes:
        if plane.bit_depth != 8 or plane.texels.dtype != np.uint8:
            eight_bit = False
        for channel, index in enumerate(plane.coefficients):
            if plane.texels.dtype == np.uint8:
                texels[..., index] = plane.texels[..., channel]
            offsets[index], scales[index] = float(plane.offset[channel]), float(plane.scale[channel])
    return (texels if eight_bit else None), offsets, scales


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-6 * max(abs(a), abs(b), 1e-12)


def _write_atomically(path: Path, write) -> None:
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{Path(path).name}.", dir=folder)
    except OSError as error:
        raise ScmlError(f"{path}: cannot write ({error.strerror})") from None
    os.close(handle)
    try:
        write(Path(temporary))
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, path)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise ScmlError(f"{path}: cannot write ({error.strerror})") from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def export_ptm(source: Path, output: Path, model_id: str | None = None) -> None:
    """Write the PTM model of ``source`` as an uncompressed PTM 1.2 (RGB or LRGB)."""
    decoded, entry, view, planes = model_planes(source, ("ptm",), model_id)
    model = decoded.views[0].models[entry["id"]]
    lrgb = entry.get("colorModel") == "lrgb"
    channels = 1 if lrgb else model.coefficients.shape[2]
    count = 9 if lrgb else 6 * channels
    texels, offsets, scales = _vector(planes, count, view["height"], view["width"])
    per_term = [[k + 6 * c for c in range(channels)] for k in range(6)]
    scale6 = [scales[group[0]] for group in per_term]
    bias6 = [round(-offsets[group[0]] * 255 / scales[group[0]]) if scales[group[0]] else 0 for group in per_term]
    exact = texels is not None
    for k, group in enumerate(per_term):
        for index in group:
            if not _close(scales[index], scale6[k]) or abs(-scale6[k] * bias6[k] / 255 - offsets[index]) > 1e-6:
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
        luminance = np.clip(np.rint(values / np.array(scale6) + np.array(bias6)), 0, 255).astype(np.uint8)
        colour = np.clip(np.rint(model.coefficients[..., 6:9] * 255), 0, 255).astype(np.uint8) if lrgb else None
    else:
        luminance = texels[..., :6] if lrgb else np.stack([texels[..., 6 * c:6 * c + 6] for c in range(channels)], axis=2)
        colour = texels[..., 6:9] if lrgb else None
    name = "PTM_FORMAT_LRGB" if lrgb else "PTM_FORMAT_LUM" if channels == 1 else "PTM_FORMAT_RGB"
    ptm = PTMFile("PTM_1.2", name, view["width"], view["height"],
                  scale6, bias6, np.ascontiguousarray(luminance), None if colour is None else np.ascontiguousarray(colour))
    _write_atomically(Path(output), lambda path: write_ptm(path, ptm))


def export_rti(source: Path, output: Path, model_id: str | None = None) -> None:
    """Write an HSH model (type 3) or an rgb PTM model (type 1) of ``source`` as an .rti file."""
    decoded, entry, view, planes = model_planes(source, ("hsh", "ptm"), model_id)
    model = decoded.views[0].models[entry["id"]]
    if entry["type"] == "ptm" and entry.get("colorModel") != "rgb":
        raise ScmlError(f"{source}: an lrgb PTM has no .rti form; use --to ptm")
    if model.coefficients.shape[2] != 3:
        raise ScmlError(f"{source}: .rti files hold 3 colour channels; this model has {model.coefficients.shape[2]}")
    n = 6 if entry["type"] == "ptm" else (entry["order"] + 1) ** 2
    height, width = view["height"], view["width"]
    texels, offsets, scales = _vector(planes, 3 * n, height, width)
    exact = texels is not None and all(_close(scales[c * n + k], scales[k]) and _close(offsets[c * n + k], offsets[k])
                                       for k in range(n) for c in range(3))
    if exact:
        scale, bias, data = scales[:n], offsets[:n], texels.reshape(height, width, 3, n)
    else:
        values = model.coefficients.astype(np.float64)  # H×W×3×n
        low = values.min(axis=(0, 1, 2))
        high = values.max(axis=(0, 1, 2))
        scale = [float(max(h - l, 1e-9)) for l, h in zip(low, high)]
        bias = [float(v) for v in low]
        data = np.clip(np.rint((values - low) / np.array(scale) * 255), 0, 255).astype(np.uint8)
    rti_type = 1 if entry["type"] == "ptm" else 3
    source_header = _imported_parameters(decoded.root)
    comments = source_header.get("comments") if source_header.get("rtiType") == rti_type else None
    rti = RTIFile(rti_type, width, height, list(scale), list(bias), data,
                  basis_type=int(source_header.get("basisType", 2)) if comments is not None else 2,
                  comments=[str(c) for c in comments] if isinstance(comments, list) else [])
    write_rti(Path(output), rti)


def _relight_mapping(entry: dict) -> tuple[str, str, list, dict]:
    """(Relight type, colorspace, spec coefficient index per Relight position, extra info.json keys)."""
    kind = entry["type"]
    if kind == "ptm" and entry.get("colorModel") == "rgb":
        return "ptm", "rgb", [6 * (p % 3) + RELIGHT_PTM_TO_SPEC[p // 3] for p in range(18)], {"nplanes": 18}
    if kind == "ptm":
        return "ptm", "lrgb", [6, 7, 8] + [RELIGHT_PTM_TO_SPEC[p - 3] for p in range(3, 9)], {"nplanes": 9}
    if kind == "hsh":
        n = (entry["order"] + 1) ** 2
        return "hsh", "rgb", [n * (p % 3) + p // 3 for p in range(3 * n)], {"nplanes": 3 * n}
    color_model, components = entry.get("colorModel", "rgb"), entry["components"]
    if color_model == "rgb":
        return kind, "mrgb", list(range(components[0])), {"nplanes": components[0]}
    if color_model == "ycocg" and components[1] == components[2] and components[0] >= components[1]:
        luma, chroma = components[0], components[1]
        first = [0, luma, luma + chroma]
        count = luma + 2 * chroma
        mapping = [first[p % 3] + p // 3 if p < 3 * chroma else chroma + (p - 3 * chroma) for p in range(count)]
        return kind, "mycc", mapping, {"yccplanes": [luma, chroma, chroma]}
    raise ScmlError(f"an {kind} model with colorModel {color_model!r} and components {components} has no Relight form "
                    f"(Relight holds rgb, and ycocg with equal chroma counts)")


def _relight_basis(entry: dict, model, mapping: list, ranges: list | None) -> tuple[list, list]:
    """Relight's uint8 basis ((nplanes + 1) × N × 3, mean as byte/255, the rest 127 + range · value) and ranges."""
    n = model.dimensions
    count = len(mapping)
    decoded = np.zeros((count + 1, n, 3))
    basis = np.asarray(model.basis, np.float64)
    if model.color_model == "rgb":
        decoded[:] = basis.reshape(count + 1, n, 3)
    else:
        offset = 0
        firsts = [0, model.components[0], model.components[0] + model.components[1]]
        for colour, k in enumerate(model.components):
            rows = basis[offset:offset + (k + 1) * n].reshape(k + 1, n)
            offset += (k + 1) * n
            decoded[0, :, colour] = rows[0]
            for index in range(k):
                decoded[mapping.index(firsts[colour] + index) + 1, :, colour] = rows[index + 1]
    if ranges is None or len(ranges) != count:
        peak = np.abs(decoded[1:]).reshape(count, -1).max(axis=1)
        ranges = [float(126.0 / v) if v > 0 else 1.0 for v in peak]
    quantised = np.empty_like(decoded)
    quantised[0] = np.rint(decoded[0] * 255)
    quantised[1:] = np.rint(decoded[1:] * np.asarray(ranges)[:, None, None] + 127)
    return [int(v) for v in np.clip(quantised, 0, 255).reshape(-1)], [float(v) for v in ranges]


def export_relight(source: Path, output: Path, model_id: str | None = None, jpeg_quality: int | None = None,
                   lossless: bool = False) -> dict:
    """Write a PTM, HSH, RBF or bilinear model of ``source`` as a Relight web folder that OpenLIME opens.

    By default the planes are ``plane_j.jpg`` (OpenLIME's ``image`` layout
    asks for that name whatever ``format`` says): the file's own JPEG planes
    in Relight's grouping are copied byte for byte, other planes are encoded
    as JPEG of ``jpeg_quality`` (default :data:`RELIGHT_JPEG_QUALITY`).
    ``lossless`` writes instead a DeepZoom pyramid per plane
    (``plane_j.dzi``, PNG tiles, open with OpenLIME's ``deepzoom`` layout)
    whose finest level holds the 8-bit texels exactly.  Returns what was
    written: ``layout``, ``format``, ``quality`` and ``planePsnr``, the
    lowest PSNR (dB, on 8-bit texels) of a JPEG plane against its exact
    texels (infinite when nothing was lossy).
    """
    if lossless and jpeg_quality is not None:
        raise ScmlError("--lossless writes PNG tiles; it does not take a JPEG quality")
    decoded, entry, view, planes = model_planes(source, ("ptm", "hsh", "rbf", "bilinear"), model_id)
    model = decoded.views[0].models[entry["id"]]
    if model.coefficients.ndim == 4 and model.coefficients.shape[2] != 3:
        raise ScmlError(f"{source}: Relight folders hold 3 colour channels; this model has {model.coefficients.shape[2]}")
    kind, space, mapping, extra = _relight_mapping(entry)
    if isinstance(view.get("pyramid"), dict) and not lossless and jpeg_quality is None:
        from .relight_tiles_export import export_relight_tiles
        layout, suffix, scale, bias, files = export_relight_tiles(source, decoded, entry, view, mapping)
        info = _relight_info(decoded, entry, view, model, kind, space, extra, mapping, scale, bias, suffix)
        _write_folder(Path(output), info, files)
        return {"layout": layout, "format": suffix, "quality": None, "planePsnr": math.inf, "copied": True,
                "detail": f"the pyramid's {suffix.upper()} tiles copied unchanged; OpenLIME layout {layout!r}"}
    height, width = view["height"], view["width"]
    if planes and planes[0].texels.shape[:2] != (height, width):
        raise ScmlError(f"{source}: a pyramid view whose material holds a reduced base level; export its tiles "
                        f"(leave out --lossless and --jpeg-quality)")
    count = len(mapping)
    texels, offsets, scales = _vector(planes, count, height, width)
    groups = [mapping[3 * j:3 * j + 3] for j in range((count + 2) // 3)]
    by_coefficients = {tuple(p.coefficients): p for p in planes}
    copy = (not lossless and jpeg_quality is None and texels is not None
            and all(tuple(g) in by_coefficients and by_coefficients[tuple(g)].is_jpeg for g in groups))
    quality = None if copy or lossless else (jpeg_quality or RELIGHT_JPEG_QUALITY)
    if texels is None or any(s == 0 for s in scales):
        vector = _coefficient_vector(model, entry, count)
        low, high = vector.reshape(-1, count).min(axis=0), vector.reshape(-1, count).max(axis=0)
        scales = [float(max(h - l, 1e-9)) for l, h in zip(low, high)]
        offsets = [float(v) for v in low]
        texels = np.clip(np.rint((vector - low) / np.array(scales) * 255), 0, 255).astype(np.uint8)
    scale = [scales[index] for index in mapping]
    bias = [short_float(-offsets[index] / scales[index]) for index in mapping]
    files, worst = {}, math.inf
    for j, group in enumerate(groups):
        if copy:
            files[f"plane_{j}.jpg"] = by_coefficients[tuple(group)].data
            continue
        pixels = np.zeros((height, width, 3), np.uint8)
        for c, index in enumerate(group):
            pixels[..., c] = texels[..., index]
        if lossless:
            files.update(pyramid_files(pixels, f"plane_{j}"))
        else:
            data = encode_jpeg(pixels, quality)
            worst = min(worst, _texel_psnr(pixels, decode_image(data)))
            files[f"plane_{j}.jpg"] = data
    suffix = "png" if lossless else "jpg"
    info = _relight_info(decoded, entry, view, model, kind, space, extra, mapping, scale, bias, suffix)
    _write_folder(Path(output), info, files)
    return {"layout": "deepzoom" if lossless else "image", "format": suffix, "quality": quality, "planePsnr": worst,
            "copied": copy}


def _relight_info(decoded, entry: dict, view: dict, model, kind: str, space: str, extra: dict, mapping: list,
                  scale: list, bias: list, suffix: str) -> dict:
    """Relight's info.json for a model: size, format, type, colour space, lights, materials and basis."""
    width, height = view["width"], view["height"]
    count = len(mapping)
    lights = decoded.root.get("acquisitions", [{}])[view.get("acquisition", 0)].get("lights", []) \
        if "acquisition" in view else []
    info = {"width": width, "height": height, "format": suffix, "type": kind, "colorspace": space, **extra}
    material = {"scale": scale, "bias": bias}
    if kind == "rbf":
        info["sigma"] = float(entry["sigma"])
        info["lights"] = [float(v) for v in np.asarray(model.centres).reshape(-1)]
    elif lights:
        info["lights"] = [float(v) for light in lights for v in light["direction"]]
    if kind == "bilinear":
        info["resolution"] = int(entry["resolution"])
    if kind in ("rbf", "bilinear"):
        source_ranges = _imported_ranges(decoded.root, count)
        info["basis"], material["range"] = _relight_basis(entry, model, mapping, source_ranges)
    info["materials"] = [material]
    if view.get("pixelSize"):
        info["pixelSizeInMM"] = view["pixelSize"] * 1000.0
    return info


def _texel_psnr(exact: np.ndarray, decoded: np.ndarray) -> float:
    """PSNR in dB of decoded 8-bit texels against the exact ones (infinite when equal)."""
    error = np.mean((exact.astype(np.float64) - decoded.reshape(exact.shape).astype(np.float64)) ** 2)
    return math.inf if error == 0 else float(10 * np.log10(255.0 ** 2 / error))


def _imported_parameters(root: dict) -> dict:
    """The header values a legacy import recorded (empty when the file was not imported)."""
    for step in root.get("processing", []):
        if step.get("operation") == "import" and isinstance(step.get("parameters"), dict):
            return step["parameters"]
    return {}


def _imported_ranges(root: dict, count: int) -> list | None:
    """The basis ranges of a Relight source recorded by the import step, so that the basis bytes round-trip."""
    materials = _imported_parameters(root).get("materials")
    if isinstance(materials, list) and materials and isinstance(materials[0], dict):
        ranges = materials[0].get("range")
        if isinstance(ranges, list) and len(ranges) == count and all(isinstance(v, (int, float)) for v in ranges):
            return [float(v) for v in ranges]
    return None


def _coefficient_vector(model, entry: dict, count: int) -> np.ndarray:
    coefficients = np.asarray(model.coefficients, np.float64)
    return coefficients.reshape(coefficients.shape[0], coefficients.shape[1], count)


def _write_folder(output: Path, info: dict, files: dict) -> None:
    """Write info.json and ``files`` ({relative path: bytes}) into a temporary folder, then rename it to ``output``."""
    if output.exists() and (not output.is_dir() or any(output.iterdir())):
        raise ScmlError(f"{output}: already exists and is not an empty folder")
    parent = output.parent if str(output.parent) else Path(".")
    try:
        temporary = Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=parent))
    except OSError as error:
        raise ScmlError(f"{output}: cannot write ({error.strerror})") from None
    try:
        (temporary / "info.json").write_text(json.dumps(info, separators=(", ", ": ")))
        for name, data in files.items():
            (temporary / name).parent.mkdir(parents=True, exist_ok=True)
            (temporary / name).write_bytes(data)
        mode = 0o777 & ~current_umask()
        for child in temporary.rglob("*"):
            os.chmod(child, mode if child.is_dir() else 0o666 & ~current_umask())
        os.chmod(temporary, mode)
        os.replace(temporary, output)
    except OSError as error:
        shutil.rmtree(temporary, ignore_errors=True)
        raise ScmlError(f"{output}: cannot write ({error.strerror})") from None
