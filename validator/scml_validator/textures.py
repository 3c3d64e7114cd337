"""Image rules of the textures an EXT_scml material uses (SCML-VIEW-1, -QUANT-4, -6, -9, -MAP-2, -7, -ANNO-7)."""
from __future__ import annotations

from .asset import Asset, as_dict

PLANE, MAP, DISPLAY_MAP, LAYER, CORE = "plane", "map", "display map", "annotation layer", "core"
JPEG_FRAMES_ALLOWED = ("baseline", "progressive")


def check_image(asset: Asset, texture_info, at: str, size: tuple[int, int], role: str,
                channels_allowed: tuple = (), bits: int = 8) -> dict | None:
    """Check the image behind ``texture_info`` (a textureInfo object at ``at``) for ``role``; returns its header.

    ``size`` is (width, height) in pixels of the view or tile; ``bits`` the declared bitDepth (8 or 16).
    """
    report = asset.report
    # The core material's fallback slots may sample with mipmaps (SCML-FALLBACK-2); SCML data textures may not.
    header = asset.texture(as_dict(texture_info).get("index"), f"{at}/index", data_sampler=role != CORE)
    if header is None:
        return None
    if (header["width"], header["height"]) != tuple(size):
        found, expected = f"{header['width']}x{header['height']}", f"{size[0]}x{size[1]}"
        if hasattr(size, "level"):  # a pyramid view's material holds its base level (SCML-PYR-2)
            report.add("PYRAMID_BASE_SIZE", at, where="The texture", reason=f"it is {found}; base level {size.level} is {expected}")
        else:
            report.add("IMAGE_SIZE_MISMATCH", at, found=found, expected=expected)
    if role == CORE:
        return header
    jpeg = header["mimeType"] == "image/jpeg"
    if role == LAYER:
        if jpeg or header.get("colourType") != 6 or header["bits"] != 8:
            report.add("IMAGE_FORMAT", at, reason="an annotation layer must be an 8-bit RGBA PNG")
        return header
    bits_at = at.rsplit("/", 1)[0] + "/bitDepth"
    if jpeg and bits != 8:
        report.add("IMAGE_FORMAT", bits_at, reason="a JPEG image holds 8-bit texels only")
    elif jpeg and (header["bits"] != 8 or header["frame"] not in JPEG_FRAMES_ALLOWED):
        report.add("IMAGE_FORMAT", at, reason=f"the JPEG is {header['bits']}-bit {header['frame']}; "
                                              "only 8-bit baseline or progressive JPEG is allowed")
    elif not jpeg and header["bits"] != bits:
        report.add("IMAGE_FORMAT", bits_at, reason=f"the PNG is {header['bits']}-bit, bitDepth says {bits}")
    if header["channels"] not in channels_allowed or header.get("colourType") == 3:
        report.add("IMAGE_FORMAT", at, reason=f"the image has {header['channels']} channel(s); "
                                              f"{' or '.join(map(str, channels_allowed))} expected, without alpha or palette")
    if role == PLANE and jpeg and header["channels"] == 3:
        refusal = plane_sampling_refusal(header)
        if refusal:
            report.add("IMAGE_FORMAT", at, reason=refusal)
    for chunk in header["colourChunks"]:
        if not (role == DISPLAY_MAP and chunk == "sRGB"):
            report.add("IMAGE_COLOR_CHUNK", at, chunk=f"PNG {chunk} chunk")
    if jpeg and header["icc"] and role != DISPLAY_MAP:
        report.add("IMAGE_COLOR_CHUNK", at, chunk="JPEG ICC profile")
    return header


def plane_sampling_refusal(header: dict) -> str | None:
    """Why a 3-component JPEG plane's chroma sampling is not allowed (SCML-QUANT-14), or None: 4:4:4 always,
    4:2:2 and 4:2:0 for JFIF YCbCr, never for R, G and B stored as such (Adobe APP14 transform 0)."""
    sampling = header["sampling"]
    if sampling == "4:4:4":
        return None
    if sampling not in ("4:2:2", "4:2:0"):
        return (f"a 3-component JPEG plane has 4:4:4, 4:2:2 or 4:2:0 sampling; its sampling factors are {sampling}")
    if header.get("adobeTransform") == 0:
        return f"a JPEG plane of R, G and B (Adobe transform 0) must not be subsampled; it is {sampling}"
    return None


def imported(asset: Asset) -> bool:
    """Whether a processing step of the file is an import (SCML-PROV-2), the only way a plane may be subsampled."""
    root = as_dict(as_dict(asset.gltf.get("extensions")).get("EXT_scml"))
    steps = root.get("processing")
    return isinstance(steps, list) and any(as_dict(step).get("operation") == "import" for step in steps)


def check_subsampled_origin(asset: Asset, header: dict | None, at: str, where: str) -> None:
    """SCML-QUANT-9/-14: a 4:2:2 or 4:2:0 plane in a file that records no import step was not carried from a
    legacy source, so an encoder compressed it subsampled itself."""
    if (header and header.get("sampling") in ("4:2:2", "4:2:0") and header.get("channels") == 3
            and plane_sampling_refusal(header) is None and not imported(asset)):
        asset.report.add("JPEG_SUBSAMPLED_NOT_IMPORTED", at, where=where, sampling=header["sampling"])
