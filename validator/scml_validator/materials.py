"""Material and model checks: ownership, the fallback, models and their coefficient planes (SCML-MAT-*, -MODEL-*, -FALLBACK-*)."""
from __future__ import annotations

from .asset import Asset, as_dict, as_index
from .maps import check_maps
from .textures import CORE, PLANE, check_image, check_subsampled_origin

KNOWN_TYPES = ("ptm", "hsh", "rbf", "bilinear", "lambertian")
GROUPED_COLOR_MODELS = {"rgb": 1, "ycc": 3, "ycocg": 3}
MAX_COEFFICIENTS = 1 << 20  # no model has more coefficients than a plane can hold; larger counts are not enumerated


def check_ownership(asset: Asset, material_extensions: dict, owners: dict) -> None:
    """SCML-ROOT-3, -MAT-2: each SCML material is shown by exactly one view or tile, the one it names."""
    for material_index, extension in material_extensions.items():
        at = f"/materials/{material_index}/extensions/EXT_scml"
        owner = owners.get(material_index, [])
        if len(owner) != 1:
            asset.report.add("MATERIAL_VIEW_MISMATCH", at, reason=f"the material is shown by {len(owner)} views or tiles, not exactly one")
        elif isinstance(extension, dict) and (extension.get("view") != owner[0][0] or extension.get("tile") != owner[0][1]):
            asset.report.add("MATERIAL_VIEW_MISMATCH", f"{at}/view",
                             reason=f"the material names view {extension.get('view')!r} tile {extension.get('tile')!r}, "
                                    f"but view {owner[0][0]} tile {owner[0][1]} shows it")


def check_material(asset: Asset, root: dict, view: dict, material_index: int, extension: dict, size: tuple[int, int]) -> None:
    """One schema-valid SCML material shown by ``view`` (or one of its tiles) of ``size`` pixels."""
    at = f"/materials/{material_index}/extensions/EXT_scml"
    material = asset.item("materials", material_index)
    _fallback_material(asset, material, material_index, size)
    maps = extension.get("maps", [])
    _fallback_textures(asset, material, material_index, maps)
    check_maps(asset, root, maps, at, size)
    _models(asset, root, view, extension, at, size, maps)


def _fallback_material(asset: Asset, material: dict, material_index: int, size) -> None:
    """SCML-FALLBACK-1, -5 and the core textures' size (SCML-VIEW-1)."""
    report, at = asset.report, f"/materials/{material_index}"
    pbr = material.get("pbrMetallicRoughness", {})
    if not isinstance(pbr, dict):
        report.add("FALLBACK_MATERIAL", f"{at}/pbrMetallicRoughness", reason="pbrMetallicRoughness is not an object")
        pbr = {}
    if pbr.get("metallicFactor", 1) != 0 or pbr.get("roughnessFactor", 1) != 1:
        report.add("FALLBACK_MATERIAL", f"{at}/pbrMetallicRoughness", reason="metallicFactor must be 0 and roughnessFactor 1")
    for forbidden in ("emissiveTexture", "occlusionTexture"):
        if forbidden in material:
            report.add("FALLBACK_MATERIAL", f"{at}/{forbidden}", reason=f"{forbidden} is not used for SCML data")
    if "metallicRoughnessTexture" in pbr:
        report.add("FALLBACK_MATERIAL", f"{at}/pbrMetallicRoughness/metallicRoughnessTexture",
                   reason="metallicRoughnessTexture is not used for SCML data")
    for info, suffix in ((pbr.get("baseColorTexture"), "/pbrMetallicRoughness/baseColorTexture"),
                         (material.get("normalTexture"), "/normalTexture")):
        if isinstance(info, dict):
            check_image(asset, info, at + suffix, size, CORE)


def _fallback_textures(asset: Asset, material: dict, material_index: int, maps: list) -> None:
    """SCML-FALLBACK-2 and -3: the core textures are the albedo (else ambient) and normal maps when those qualify."""
    def plain(entry, offset, scale):
        channels = len(entry.get("offset", entry.get("scale", [0, 0, 0])))
        return (entry.get("bitDepth", 8) == 8 and entry.get("offset", [offset] * channels) == [offset] * channels
                and entry.get("scale", [scale] * channels) == [scale] * channels)
    colour = next((m for m in maps if m["semantic"] == "albedo" and m.get("transfer", "srgb") == "srgb" and plain(m, 0, 1)), None)
    if colour is None:
        colour = next((m for m in maps if m["semantic"] == "ambient" and m.get("transfer", "srgb") == "srgb" and plain(m, 0, 1)), None)
    normal = next((m for m in maps if m["semantic"] == "normal" and plain(m, -1, 2)), None)
    pbr = as_dict(material.get("pbrMetallicRoughness"))
    checks = (("baseColorTexture", colour, pbr.get("baseColorTexture"), "/pbrMetallicRoughness/baseColorTexture"),
              ("normalTexture", normal, material.get("normalTexture"), "/normalTexture"))
    for slot, entry, info, suffix in checks:
        if entry is None:
            continue
        found = as_dict(info).get("index")
        # The core slot may use a texture of its own (a mipmapped sampler for generic viewers) showing the same image.
        if found != entry["texture"]["index"] and not _same_image(asset, found, entry["texture"]["index"]):
            asset.report.add("FALLBACK_TEXTURE", f"/materials/{material_index}{suffix}", slot=slot, semantic=entry["semantic"],
                             expected=f"texture {entry['texture']['index']}", found="nothing" if found is None else f"texture {found!r}")


def _same_image(asset: Asset, first, second) -> bool:
    """True when textures ``first`` and ``second`` both exist and show the same image."""
    sources = [as_dict(asset.item("textures", index)).get("source") if as_index(index) is not None else None
               for index in (first, second)]
    return sources[0] is not None and as_index(sources[0]) is not None and sources[0] == sources[1]


def expected_count(model: dict, channels: int) -> int | None:
    """The length of the model's coefficient vector (SCML-MODEL-4), None when the model does not fix it."""
    kind = model["type"]
    if kind == "ptm":
        return {"rgb": 6 * channels, "lrgb": 9}.get(model["colorModel"])
    if kind == "hsh":
        return (model["order"] + 1) ** 2 * channels
    if kind in ("rbf", "bilinear"):
        return sum(model["components"])
    return None


def _models(asset: Asset, root: dict, view: dict, extension: dict, at: str, size, maps: list) -> None:
    report = asset.report
    bands = root.get("bands") or [{"name": "visible", "channels": 3}]
    several_bands = len(root.get("bands", [])) > 1
    ids = set()
    for index, model in enumerate(extension.get("models", [])):
        model_at = f"{at}/models/{index}"
        if model["id"] in ids:
            report.add("MODEL_ID_DUPLICATE", f"{model_at}/id", id=model["id"])
        ids.add(model["id"])
        if model["type"] not in KNOWN_TYPES:
            report.add("UNKNOWN_MODEL_TYPE", f"{model_at}/type", type=model["type"], version=root["version"])
            continue
        if several_bands and "band" not in model:
            report.add("BAND_NOT_STATED", model_at)
        band = model.get("band", 0)
        if "processing" in model:
            asset.check_index(model["processing"], "processing", f"{model_at}/processing", root.get("processing", []))
        if not asset.check_index(band, "bands", f"{model_at}/band", bands):
            continue
        channels = bands[band].get("channels", 3)
        if model["type"] == "lambertian":
            if "planes" in model:
                report.add("MODEL_PLANES", f"{model_at}/planes")
            _lambertian(asset, model, maps, model_at)
            continue
        if model["type"] == "ptm" and model["colorModel"] == "lrgb" and channels != 3:
            report.add("MODEL_BAND_CHANNELS", f"{model_at}/colorModel", model="ptm lrgb", needed=3, channels=channels)
            continue
        if model["type"] in ("rbf", "bilinear") and not _grouped(asset, root, view, model, model_at, channels):
            continue
        _planes(asset, model, model_at, size, expected_count(model, channels))


def _planes(asset: Asset, model: dict, at: str, size, expected: int | None) -> None:
    """SCML-QUANT-2, -3, -MODEL-4: plane arrays match their images; the planes hold each coefficient once."""
    report = asset.report
    holders: dict[int, int] = {}
    for p_index, plane in enumerate(model.get("planes", [])):
        plane_at = f"{at}/planes/{p_index}"
        header = check_image(asset, plane["texture"], f"{plane_at}/texture", size, PLANE, (1, 3), plane.get("bitDepth", 8))
        check_subsampled_origin(asset, header, f"{plane_at}/texture", "The plane's JPEG")
        lengths = {len(plane["coefficients"]), len(plane["offset"]), len(plane["scale"])}
        if len(lengths) > 1 or (header and header["channels"] not in lengths):
            report.add("PLANE_ARRAY_LENGTH", plane_at, lengths="/".join(str(len(plane[k])) for k in ("coefficients", "offset", "scale")),
                       channels=header["channels"] if header else "?")
        for coefficient in plane["coefficients"]:
            holders[coefficient] = holders.get(coefficient, 0) + 1
    if expected is None:
        return
    for coefficient, count in sorted(holders.items()):
        if coefficient >= expected:
            report.add("COEFFICIENT_COVERAGE", f"{at}/planes", index=coefficient, problem=f"outside the {expected}-entry vector")
        elif count > 1:
            report.add("COEFFICIENT_COVERAGE", f"{at}/planes", index=coefficient, problem=f"held by {count} channels")
    held = sum(1 for c in holders if c < expected)
    if held < expected:  # counted, never enumerated: a declared count of 10^9 costs nothing
        report.add("COEFFICIENT_COUNT", f"{at}/planes", found=held, expected=expected)


def _lambertian(asset: Asset, model: dict, maps: list, at: str) -> None:
    for key, semantic in (("normalMap", "normal"), ("albedoMap", "albedo")):
        index = model[key]
        if not asset.check_index(index, "maps", f"{at}/{key}", maps):
            continue
        if maps[index]["semantic"] != semantic or maps[index].get("band", 0) != model.get("band", 0):
            asset.report.add("LAMBERTIAN_MAPS", f"{at}/{key}", reason=f"{key} must name a {semantic} map of the model's band")
    if model.get("signal", "srgb") != "linear":
        asset.report.add("LAMBERTIAN_MAPS", f"{at}/signal", reason="a lambertian model's signal must be linear")


def _grouped(asset: Asset, root: dict, view: dict, model: dict, at: str, channels: int) -> bool:
    """SCML-RBF-3..6 and -BLN-2, -3: component counts and basis size; False when the planes cannot be counted."""
    rbf = model["type"] == "rbf"
    components_code, basis_code = ("RBF_COMPONENTS", "RBF_BASIS_SIZE") if rbf else ("BILINEAR_COMPONENTS", "BILINEAR_BASIS_SIZE")
    color_model = model.get("colorModel", "rgb")
    components = model["components"]
    if color_model not in GROUPED_COLOR_MODELS:
        return False
    if len(components) != GROUPED_COLOR_MODELS[color_model]:
        asset.report.add(components_code, f"{at}/components",
                         reason=f"{color_model} needs {GROUPED_COLOR_MODELS[color_model]} component counts")
        return False
    if channels != 3:
        asset.report.add(components_code, f"{at}/band", reason=f"a{'n rbf' if rbf else ' bilinear'} model needs a 3-channel band")
    if sum(components) > MAX_COEFFICIENTS:
        asset.report.add(components_code, f"{at}/components", reason=f"{sum(components)} components exceed any plane count")
        return False
    if rbf:
        acquisition = view.get("acquisition")
        acquisitions = root.get("acquisitions", [])
        if not isinstance(acquisition, int) or not 0 <= acquisition < len(acquisitions):
            asset.report.add("RBF_COMPONENTS", at, reason="the view of an rbf model must refer to an acquisition")
            return False
        lights = acquisitions[acquisition]["lights"]
        centres = model.get("lights", range(len(lights)))
        for index, light in enumerate(model.get("lights", [])):
            asset.check_index(light, "lights", f"{at}/lights/{index}", lights)
        nodes = len(centres)
    else:
        nodes = model["resolution"] ** 2
    expected = (components[0] + 1) * nodes * 3 if color_model == "rgb" else sum((k + 1) * nodes for k in components)
    if len(model["basis"]) != expected:
        asset.report.add(basis_code, f"{at}/basis", found=len(model["basis"]), expected=expected)
    return True
