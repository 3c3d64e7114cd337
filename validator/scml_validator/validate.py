"""Validation of one EXT_scml file: the input layer, then each area's checks in turn.

Never raises on bad input: every problem becomes a message in the report.
Resources are read only inside the asset's folder, never from the network.
The areas (scene, acquisition, materials and maps, annotations, viewer) are
modules of their own; each runs behind a guard so that a defect of this
validator on some input costs that area's checks, reported as
VALIDATOR_FAULT, never the whole report.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from . import acquisition, annotations, deep, jsonio, materials, pyramid, scene, schema, viewer
from .asset import Asset, as_dict, as_list
from .report import Options, Report
from .resources import MAX_FILE_BYTES

KNOWN_MAJOR = "0"


def _read_input(path: Path, report: Report) -> bytes | None:
    """The file's bytes if it is a regular file within the size limit (never blocks on a FIFO)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except (OSError, ValueError) as error:
        report.add("IO_ERROR", "", reason=getattr(error, "strerror", None) or str(error))
        return None
    with os.fdopen(descriptor, "rb") as stream:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            report.add("IO_ERROR", "", reason="it is not a regular file")
            return None
        if status.st_size > MAX_FILE_BYTES:
            report.add("INPUT_TOO_LARGE", "", what=path.name, limit=f"{MAX_FILE_BYTES >> 20} MiB")
            return None
        try:
            return stream.read(MAX_FILE_BYTES + 1)
        except OSError as error:
            report.add("IO_ERROR", "", reason=error.strerror or str(error))
            return None


def _load(path: Path, report: Report) -> tuple[dict | None, bytes | None, bool]:
    data = _read_input(path, report)
    if data is None:
        return None, None, False
    blob, glb = None, data[:4] == jsonio.GLB_MAGIC
    text = data
    if glb:
        report.mime_type = "model/gltf-binary"
        try:
            text, blob, problems = jsonio.split_glb(data)
        except jsonio.JsonError as error:
            report.add("GLB_INVALID", "", reason=str(error))
            return None, None, True
        for problem in problems:
            report.add("GLB_INVALID", "", reason=problem)
    try:
        gltf = jsonio.parse(text)
    except jsonio.JsonError as error:
        too_large = str(error).startswith(("the JSON is ", "the JSON nests"))
        if too_large:
            report.add("INPUT_TOO_LARGE", "", what="the JSON", limit=str(error))
        else:
            report.add("INVALID_JSON", "", reason=str(error))
        return None, None, glb
    if not isinstance(gltf, dict):
        report.add("INVALID_JSON", "", reason="the top level is not an object")
        return None, None, glb
    return gltf, blob, glb


def validate_file(path, options: Options | None = None) -> dict:
    """Validate one .gltf or .glb file; returns the Khronos-shaped report (never raises on bad input)."""
    path = Path(path)
    options = options or Options()
    report = Report(path.name, "model/gltf+json", options)
    gltf, blob, glb = _load(path, report)
    if gltf is not None:
        asset = Asset(path, gltf, blob, report, glb)
        _guarded(asset, "the checks", _validate, asset)
        if options.deep:
            _guarded(asset, "the deep decode", deep.check_all_decode, asset)
    if not options.khronos:
        report.add("CORE_NOT_CHECKED", "")
    return report.to_dict()


def _guarded(asset: Asset, area: str, function, *args):
    """Run one area's checks; a fault of this validator becomes a report message, never a traceback."""
    try:
        return function(*args)
    except MemoryError:
        asset.report.add("INPUT_TOO_LARGE", "", what=f"the input of {area}", limit="the memory available")
    except RecursionError:
        asset.report.add("INPUT_TOO_LARGE", "", what=f"the nesting in {area}", limit="the recursion limit")
    except Exception as error:  # noqa: BLE001 - the report must survive any defect of the validator itself
        asset.report.add("VALIDATOR_FAULT", "", area=area, error=f"{type(error).__name__}: {str(error)[:160]}")
    return None


def _validate(asset: Asset) -> None:
    gltf, report = asset.gltf, asset.report
    used, required = gltf.get("extensionsUsed", []), gltf.get("extensionsRequired", [])
    extensions = as_dict(gltf.get("extensions"))
    root = extensions.get("EXT_scml")
    material_extensions = {index: m["extensions"]["EXT_scml"] for index, m in enumerate(asset.array("materials"))
                           if isinstance(m, dict) and "EXT_scml" in as_dict(m.get("extensions"))}
    if (root is not None or material_extensions) and "EXT_scml" not in as_list(used):
        report.add("EXTENSION_NOT_USED", "/extensionsUsed")
    if "EXT_scml" in as_list(required):
        report.add("EXTENSION_REQUIRED", f"/extensionsRequired/{required.index('EXT_scml')}")
    if root is None:
        if "EXT_scml" in as_list(used):
            report.add("ROOT_MISSING", "/extensions")
        elif not material_extensions:  # a generic tool may have dropped the extension: say there is nothing to relight
            report.add("NO_SCML_DATA", "", file=asset.path.name)
        return
    if not schema.check(report, "glTF.EXT_scml.schema.json", root, "/extensions/EXT_scml"):
        return
    if root["version"].split(".")[0] != KNOWN_MAJOR:
        report.add("VERSION_UNSUPPORTED", "/extensions/EXT_scml/version", version=root["version"])
        return
    valid_materials = {index: extension for index, extension in material_extensions.items()
                       if schema.check(report, "material.EXT_scml.schema.json", extension, f"/materials/{index}/extensions/EXT_scml")}
    _guarded(asset, "the acquisition checks", _acquisition, asset, root)
    owners = _guarded(asset, "the view checks", scene.check_views, asset, root) or {}
    _guarded(asset, "the scene checks", _scene, asset, root)
    _guarded(asset, "the material checks", _materials, asset, root, material_extensions, valid_materials, owners)
    _guarded(asset, "the annotation checks", annotations.check_annotations, asset, root)
    _guarded(asset, "the viewer checks", viewer.check_viewer, asset, root, material_extensions)
    _guarded(asset, "the metadata checks", viewer.check_xmp, asset, extensions)
    report.info = _summary(asset, root, valid_materials)


def _acquisition(asset: Asset, root: dict) -> None:
    acquisition.check_bands(asset, root)
    acquisition.check_acquisitions(asset, root)


def _scene(asset: Asset, root: dict) -> None:
    quads = sum(len(view["tiles"]) if "tiles" in view else 1 for view in root["views"])
    scene.check_extra_content(asset, root, quads)
    scene.check_camera(asset, root)
    scene.check_quad_geometry(asset, root)


def _materials(asset: Asset, root: dict, material_extensions: dict, valid_materials: dict, owners: dict) -> None:
    materials.check_ownership(asset, material_extensions, owners)
    for material_index, extension in valid_materials.items():
        owner = owners.get(material_index)
        if not owner:
            continue
        view_index, tile_index = owner[0]
        view = root["views"][view_index]
        shown = view["tiles"][tile_index] if tile_index is not None else view
        size = pyramid.material_size(shown) if tile_index is None else (shown["width"], shown["height"])
        materials.check_material(asset, root, view, material_index, extension, size)
        if tile_index is None:
            _guarded(asset, "the pyramid checks", pyramid.check_pyramid, asset, view,
                     f"/extensions/EXT_scml/views/{view_index}", material_index, extension)
        annotations.check_layers(asset, extension, f"/materials/{material_index}/extensions/EXT_scml", size)


def _summary(asset: Asset, root: dict, valid_materials: dict) -> dict:
    models, maps = [], []
    for extension in valid_materials.values():
        models += [{"id": m["id"], "type": m["type"]} for m in extension.get("models", [])]
        maps += [{"semantic": m["semantic"], "method": m["method"], "band": m.get("band", 0)} for m in extension.get("maps", [])]
    resources = []
    for index, header in sorted(asset._textures.items()):
        if header:
            resources.append({"pointer": f"/textures/{index}", "mimeType": header["mimeType"], "width": header["width"],
                              "height": header["height"], "bits": header["bits"], "channels": header["channels"]})
    return {"version": root["version"], "views": [{"width": v["width"], "height": v["height"], "side": v.get("side", "front"),
                                                   "tiles": len(v.get("tiles", []))} for v in root["views"]],
            "bands": [b["name"] for b in root.get("bands", [])] or ["visible"], "models": models, "maps": maps,
            "resources": resources}
