"""PLD CUN/ZUN files to EXT_scml and back: sides become views, spectral bands become bands, nothing is refitted.

Import: each side is a view on its cube-net cell (pixel+'s side order); its
normal codes become a 16-bit normal map (every PLD code is recovered
exactly from it), its albedo and ambient texels are stored unchanged as
maps, and normal + albedo of a band form a Lambertian model.  The CFD
fields become Dublin Core metadata, and the import step records every
header value, so that an export writes the same file again.
"""
from __future__ import annotations

import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .. import __version__
from ..bases import linear_to_srgb
from ..dublin_core import dublin_core_packet
from ..errors import ScmlError, ScmlWarning
from .pld import (COLOUR_TAGS, NORMAL_TAGS, SIDE_NAMES, ColourBlock, PLDFile, Side, decode_normals, encode_normals,
                  read_pld, write_pld)

# Multispectral PLD: the normals NORZ, NOZ2..NOZ5 are the bands in this order (../shared/design/legacy-formats.md);
# ALBZ/AMBZ pack R, G, B and ALZ2/AMZ2 pack IR and UV in their first two channels (an assumption: pixel+ only
# passes these textures on, docs/legacy.md).
SPECTRAL_BANDS = ("IR", "R", "G", "B", "UV")
PACKED = {0: (1, 2, 3), 1: (0, 4)}  # colour block index (ALBZ 0, ALZ2 1) -> the bands of its channels
NORMAL_TAG_OF_BAND = {"zlib": ("NORZ", "NOZ2", "NOZ3", "NOZ4", "NOZ5"), "bzip2": ("NORC",)}
COLOUR_TAG = {("albedo", "zlib"): ("ALBZ", "ALZ2"), ("ambient", "zlib"): ("AMBZ", "AMZ2"),
              ("albedo", "bzip2"): ("ALBC",), ("ambient", "bzip2"): ("AMBC",)}
FIELD_TO_DC = {"description": "description", "creator": "creator", "creationDate": "date", "copyright": "rights",
               "siteProvenance": "source", "relativeDate": "coverage", "publicationInfo": "relation"}


def _is_multispectral(pld: PLDFile) -> bool:
    return any(NORMAL_TAGS[t][1] > 0 for s in pld.sides for t in s.normals) or \
        any(COLOUR_TAGS[t][2] > 0 for s in pld.sides for t in s.colours)


_TEXEL_TABLE: tuple | None = None


def _texel_table() -> tuple[np.ndarray, np.ndarray]:
    """(65536 × 3 uint16 normal-map texels of every PLD code, which codes face away from the camera).

    Codes facing away (z < 0) cannot be held by a normal map (SCML-MAP-1): their texels are those of the
    normal laid on the horizon (z = 0).
    """
    global _TEXEL_TABLE
    if _TEXEL_TABLE is None:
        normals = decode_normals(np.arange(1 << 16, dtype=np.uint16)).astype(np.float64)
        away = normals[:, 2] < 0
        normals[away, 2] = 0
        length = np.linalg.norm(normals, axis=-1, keepdims=True)
        normals = np.where(length > 0, normals / np.maximum(length, 1e-12), [0.0, 0.0, 1.0])
        _TEXEL_TABLE = (np.rint((normals + 1) * 32767.5).astype(np.uint16), away)
    return _TEXEL_TABLE


def _normal_texels(codes: np.ndarray) -> tuple[np.ndarray, int]:
    """(16-bit normal-map texels H×W×3 (offset −1, scale 2) of PLD codes, how many codes face away from the camera).

    One table look-up per pixel; ``np.take`` gathers whole table rows, three times faster than fancy indexing.
    """
    table, away = _texel_table()
    return np.take(table, codes, axis=0), int(np.count_nonzero(np.take(away, codes)))


def _header(pld: PLDFile, compressions: set) -> dict:
    """Every header value of the file, for the import step's parameters (SCML-PROV-2) and for a faithful export."""
    sides = []
    for side in pld.sides:
        blocks = []
        for tag in side.order:
            block = {"tag": tag, "blockSize": side.block_sizes[tag]}
            if tag in side.colours:
                colour = side.colours[tag]
                block.update({"bits": colour.bits, "min": colour.minimum, "max": colour.maximum})
            blocks.append(block)
        entry = {"version": side.version, "width": side.width, "height": side.height, "offsetX": side.offset_x,
                 "offsetY": side.offset_y, "blocks": blocks}
        if side.version in ("CSP13", "CSP41"):
            entry["mmPerPixel"] = side.mm_per_pixel if np.isfinite(side.mm_per_pixel) else None
        if side.info is not None:
            entry["info"] = {"side": side.info[0], "text": bytes(side.info[1]).decode("latin-1")}
        sides.append(entry)
    fields = {k: v for k, v in pld.fields.items()}
    return {"magic": "CUN01", "compression": "/".join(sorted(compressions)), "hasCfd": pld.has_cfd,
            "cfdVersion": pld.cfd_version, "fields": fields, "unknownTextFields": dict(pld.unknown_text_fields),
            "sides": sides}


def _metadata(fields: dict) -> dict | None:
    """A Dublin Core packet of the CFD fields (all of them also stay in the import step's parameters)."""
    dc = {FIELD_TO_DC[k]: v for k, v in fields.items() if k in FIELD_TO_DC and isinstance(v, str) and v.strip()}
    if isinstance(fields.get("notes"), str) and fields["notes"].strip():
        dc["description"] = (dc.get("description", "") + "\n\n" if dc.get("description") else "") + fields["notes"]
    identifiers = [fields[k] for k in ("databaseNumber", "collectionNumber", "publicationNumber")
                   if isinstance(fields.get(k), str) and fields[k].strip()]
    if identifiers:
        dc["identifier"] = identifiers
        dc["title"] = identifiers[0]
    return dublin_core_packet(dc) if dc else None


def _load_writer() -> None:
    try:
        from ..gltf import encode  # noqa: F401 - imported for import_pld, see there
        from .. import models  # noqa: F401
    except Exception:  # noqa: BLE001 - the main thread imports them again and reports any failure itself
        pass


def import_pld(source: Path, output: Path) -> list[Path]:
    """Convert a CUN or ZUN file to ``output`` (.gltf or .glb); returns the files written."""
    source = Path(source)
    # The writer's modules (pygltflib, the models) take about as long to import as the streams take to inflate,
    # and inflating releases the GIL: importing them on a second thread meanwhile shortens the wall time.
    loader = threading.Thread(target=_load_writer, daemon=True)
    loader.start()
    try:
        pld = read_pld(source)
    finally:
        loader.join()
    from ..gltf.encode import MapData, ViewContent, write_file
    from ..models import LambertianModel
    multispectral = _is_multispectral(pld)
    normal_blocks = [(index, tag) for index, side in enumerate(pld.sides) for tag in side.normals]
    _texel_table()  # once, before the threads share it
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:  # numpy's gather releases the GIL
        converted = dict(zip(normal_blocks, pool.map(lambda block: _normal_texels(pld.sides[block[0]].normals[block[1]]),
                                                      normal_blocks)))
    compressions = set()
    views = []
    for index, side in enumerate(pld.sides):
        maps, models, bands_of_models = [], {}, {}
        for tag in side.normals:
            compressions.add(NORMAL_TAGS[tag][0])
            band = NORMAL_TAGS[tag][1]
            texels, away = converted[index, tag]
            if away:
                warnings.warn(f"{source.name}: side {index} has {away} normals facing away from the camera; "
                              f"they are stored on the horizon (z = 0)", ScmlWarning, stacklevel=2)
            maps.append(MapData("normal", "photometricStereo", None, band=band, processing=0, texels=texels))
        for tag, block in side.colours.items():
            semantic, compression, packed = COLOUR_TAGS[tag]
            compressions.add(compression)
            method = "photometricStereo" if semantic == "albedo" else "imported"
            if not multispectral:
                maps.append(MapData(semantic, method, None, processing=0, texels=block.texels))
                continue
            for channel, band in enumerate(PACKED[packed]):
                maps.append(MapData(semantic, method, None, band=band, processing=0,
                                    texels=np.ascontiguousarray(block.texels[..., channel:channel + 1])))
            if packed == 1 and np.any(block.texels[..., 2]):
                warnings.warn(f"{source.name}: side {index} {tag} has data in its third channel, which holds no band; "
                              f"it is not imported", ScmlWarning, stacklevel=2)
        maps.sort(key=lambda m: (m.band, ("normal", "albedo", "ambient").index(m.semantic)))
        for band in sorted({m.band for m in maps}):
            semantics = {m.semantic for m in maps if m.band == band}
            if {"normal", "albedo"} <= semantics:
                model_id = f"ps_{SPECTRAL_BANDS[band]}" if multispectral else "ps"
                # The encoder needs only the model's kind: its normal and albedo are the maps above.
                models[model_id] = LambertianModel(None, None)
                bands_of_models[model_id] = band
        pixel = side.mm_per_pixel / 1000.0 if np.isfinite(side.mm_per_pixel) and side.mm_per_pixel > 0 else None
        views.append(ViewContent(side.width, side.height, models=models, maps=maps, side=SIDE_NAMES[index],
                                 pixel_size=pixel, processing={m: 0 for m in models}, model_bands=bands_of_models))
    kind = "ZUN" if compressions <= {"zlib"} else "CUN" if compressions == {"bzip2"} else "CUN/ZUN (mixed compression)"
    header = _header(pld, compressions)
    processing = [{"software": "scml", "version": __version__, "operation": "import",
                   "source": f"{source.name} (PLD {kind}, {len(pld.sides)} side{'s' if len(pld.sides) > 1 else ''}"
                             f"{', multispectral' if multispectral else ''})", "parameters": header}]
    bands = [{"name": name, "channels": 1} for name in SPECTRAL_BANDS] if multispectral else None
    return write_file(Path(output), views, processing=processing, bands=bands, metadata=_metadata(pld.fields))


# ---------------------------------------------------------------- export

def _recorded(root: dict) -> dict:
    """The header a PLD import recorded, or {} when the file did not come from a PLD file."""
    for step in root.get("processing", []):
        parameters = step.get("parameters")
        if step.get("operation") == "import" and isinstance(parameters, dict) and parameters.get("magic") == "CUN01":
            return parameters
    return {}


def _colour_texels(entry, bits: int) -> np.ndarray:
    """Display texels (the values pixel+ shows) of a decoded albedo or ambient map, H×W×C."""
    values = entry.values if entry.transfer == "srgb" else linear_to_srgb(np.clip(entry.values, 0, 1))
    levels = (1 << bits) - 1
    return np.rint(np.clip(values, 0, 1) * levels).astype(np.uint16 if bits > 8 else np.uint8)


def _side_from_record(record: dict | None, width: int, height: int, pixel_size: float | None) -> Side:
    if record and record.get("width") == width and record.get("height") == height:
        side = Side(width, height, str(record.get("version", "CSP41")), int(record.get("offsetX", 0)),
                    int(record.get("offsetY", 0)), float(record.get("mmPerPixel") or 0.0))
        side.order = [b["tag"] for b in record.get("blocks", []) if isinstance(b, dict) and "tag" in b]
        side.block_sizes = {b["tag"]: int(b["blockSize"]) for b in record.get("blocks", [])
                            if isinstance(b, dict) and isinstance(b.get("blockSize"), int)}
        info = record.get("info")
        if isinstance(info, dict):
            side.info = (int(info.get("side", 0)), str(info.get("text", "")).encode("latin-1", "replace"))
        return side
    return Side(width, height, "CSP41", mm_per_pixel=(pixel_size or 0.0) * 1000.0)


def _recorded_block(record: dict | None, tag: str) -> dict:
    """The recorded albedo/ambient block of the same kind as ``tag`` (ALBC and ALBZ are both the first albedo)."""
    semantic, _, packed = COLOUR_TAGS[tag]
    for block in (record or {}).get("blocks", []):
        if isinstance(block, dict) and block.get("tag") in COLOUR_TAGS:
            kind = COLOUR_TAGS[block["tag"]]
            if (kind[0], kind[2]) == (semantic, packed):
                return block
    return {}


def _recorded_bits(record: dict | None, tag: str) -> int:
    return 16 if _recorded_block(record, tag).get("bits") == 16 else 8


def _colour_block(record: dict | None, tag: str, texels: np.ndarray, bits: int) -> ColourBlock:
    block = _recorded_block(record, tag)
    minimum, maximum = block.get("min", 0.0), block.get("max", 1.0)
    if block.get("bits") in range(1, 9) and bits == 8:
        bits = int(block["bits"])  # pixel+ reads 1-8 bit blocks as bytes alike; keep the recorded count
    return ColourBlock(texels, bits, float(minimum), float(maximum))


def export_pld(source: Path, output: Path, compression: str) -> None:
    """Write the normal, albedo and ambient maps of every view of ``source`` as a ZUN (zlib) or CUN (bzip2) file.

    One side per view in pixel+'s side order; a file with 1-channel bands
    named IR, R, G, B and UV is written as multispectral PLD (ZUN only).
    Header values recorded by a PLD import are written back unchanged.
    """
    from ..gltf import read_file
    if compression not in ("zlib", "bzip2"):
        raise ScmlError(f"unknown PLD compression {compression!r}")
    decoded = read_file(Path(source))
    root = decoded.root
    recorded = _recorded(root)
    bands = root.get("bands") or [{"name": "visible", "channels": 3}]
    spectral = {b["name"]: i for i, b in enumerate(bands) if b.get("name") in SPECTRAL_BANDS and b.get("channels", 3) == 1}
    multispectral = bool(spectral)
    if multispectral and compression == "bzip2":
        raise ScmlError(f"{source}: CUN files hold one band (NORC, ALBC, AMBC); write this multispectral file with --to zun")
    visible = next((i for i, b in enumerate(bands) if b.get("channels", 3) == 3), None)
    if not multispectral and visible is None:
        raise ScmlError(f"{source}: PLD holds RGB maps or the bands IR, R, G, B, UV; this file has neither")
    order = sorted(range(len(decoded.views)), key=lambda i: SIDE_NAMES.index(decoded.views[i].side)
                   if decoded.views[i].side in SIDE_NAMES else len(SIDE_NAMES))
    names = [decoded.views[i].side for i in order]
    if names != list(SIDE_NAMES[:len(names)]):
        warnings.warn(f"pixel+ places sides by their order in the file ({', '.join(SIDE_NAMES)}); the sides "
                      f"{', '.join(names)} will be shown as {', '.join(SIDE_NAMES[:len(names)])}", ScmlWarning, stacklevel=2)
    records = {SIDE_NAMES[i]: s for i, s in enumerate(recorded.get("sides", [])) if i < len(SIDE_NAMES)}
    sides = []
    for index in order:
        view, raw = decoded.views[index], root["views"][index]
        record = records.get(view.side)
        side = _side_from_record(record, view.width, view.height, raw.get("pixelSize"))
        if multispectral:
            tags = NORMAL_TAG_OF_BAND["zlib"]
            for position, name in enumerate(SPECTRAL_BANDS):
                entry = view.map("normal", spectral[name]) if name in spectral else None
                if entry is not None:
                    side.normals[tags[position]] = encode_normals(entry.values)
            for semantic in ("albedo", "ambient"):
                for packed, channel_bands in PACKED.items():
                    tag = COLOUR_TAG[(semantic, "zlib")][packed]
                    entries = [view.map(semantic, spectral[SPECTRAL_BANDS[b]]) if SPECTRAL_BANDS[b] in spectral else None
                               for b in channel_bands]
                    if all(e is None for e in entries):
                        continue
                    bits = _recorded_bits(record, tag)
                    planes = np.zeros((view.height, view.width, 3), np.uint16 if bits > 8 else np.uint8)
                    for channel, entry in enumerate(entries):
                        if entry is not None:
                            planes[..., channel] = _colour_texels(entry, bits)[..., 0]
                    side.colours[tag] = _colour_block(record, tag, planes, bits)
        else:
            normal = view.map("normal", visible)
            if normal is not None:
                side.normals[NORMAL_TAG_OF_BAND[compression][0]] = encode_normals(normal.values)
            for semantic in ("albedo", "ambient"):
                entry = view.map(semantic, visible)
                if entry is None:
                    continue
                tag = COLOUR_TAG[(semantic, compression)][0]
                bits = _recorded_bits(record, tag)
                side.colours[tag] = _colour_block(record, tag, _colour_texels(entry, bits), bits)
        if not side.normals and not side.colours:
            raise ScmlError(f"{source}: view {index} ({view.side}) has no normal, albedo or ambient map to write to PLD")
        sides.append(side)
    pld = PLDFile(sides, float(recorded.get("cfdVersion", 1.0)) if recorded else 1.0,
                  dict(recorded.get("fields", {})) if recorded else {},
                  dict(recorded.get("unknownTextFields", {})) if recorded else {},
                  has_cfd=bool(recorded.get("hasCfd", True)))  # pixel+'s worker starts after the CFD fields
    write_pld(Path(output), pld)
