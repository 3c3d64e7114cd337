"""The issue registry, declared once as data: code, severity, message template, requirement IDs.

Severities follow the Khronos glTF-Validator: 0 error, 1 warning, 2 information, 3 hint.
``validator/ISSUES.md`` and the docs page are generated from this table.
"""
from __future__ import annotations

from dataclasses import dataclass

ERROR, WARNING, INFO, HINT = 0, 1, 2, 3


@dataclass(frozen=True)
class Issue:
    code: str
    severity: int
    message: str
    requirements: tuple
    group: str


ISSUES = [
    # IO
    Issue("IO_ERROR", ERROR, "The file cannot be read: {reason}.", ("SCML-CONF-8",), "IO"),
    Issue("INVALID_JSON", ERROR, "The JSON is not valid: {reason}.", ("SCML-CONF-1",), "IO"),
    Issue("GLB_INVALID", ERROR, "The GLB container is malformed: {reason}.", ("SCML-CONF-1",), "IO"),
    Issue("RESOURCE_MISSING", ERROR, "The resource {uri} cannot be read: {reason}.", ("SCML-CONF-1",), "IO"),
    Issue("URI_OUTSIDE_ASSET", ERROR, "The URI {uri} resolves outside the asset's folder; it was not read.",
          ("SCML-ACQ-2", "SCML-ANNO-5", "SCML-CONF-8"), "IO"),
    Issue("SOURCE_OUTSIDE_ASSET", ERROR, "The source file URI {uri} does not resolve inside the asset's folder; "
          "a source is recorded by name and SHA-256 only, or kept inside the asset.",
          ("SCML-ACQ-6", "SCML-ACQ-2"), "Link"),
    Issue("URI_REMOTE", WARNING, "The URI {uri} is remote; it was not fetched.", ("SCML-ACQ-2", "SCML-CONF-8"), "IO"),
    Issue("DATA_URI_INVALID", ERROR, "The data URI has no valid media type or payload.", ("SCML-CONF-1",), "IO"),
    Issue("CORE_NOT_CHECKED", INFO, "The core glTF 2.0 rules (asset, accessors and their bounds, buffers, indices, the node "
          "hierarchy, ...) were not checked; run scml-validate --khronos to check them with the Khronos glTF-Validator.",
          ("SCML-CONF-1",), "IO"),
    Issue("VALIDATOR_FAULT", ERROR, "The validator failed in {area} on this input ({error}); those checks are incomplete. "
          "Please report this defect of the validator.", ("SCML-CONF-8",), "IO"),
    Issue("VALIDATION_TIMEOUT", ERROR, "Validation did not finish within {seconds} s (a read from a stalled file system "
          "blocks, or the input is too costly); the file was not fully checked.", ("SCML-CONF-8",), "IO"),
    Issue("INPUT_TOO_LARGE", ERROR, "{what} exceeds the validator's limit ({limit}); it was not processed.",
          ("SCML-CONF-8",), "IO"),
    # Schema
    Issue("SCHEMA_REQUIRED", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1", "SCML-MAP-4"), "Schema"),
    Issue("SCHEMA_TYPE", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    Issue("SCHEMA_RANGE", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    Issue("SCHEMA_PATTERN", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    Issue("SCHEMA_ARRAY_LENGTH", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    Issue("SCHEMA_VALUE", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    Issue("SCHEMA_COMBINATION", ERROR, "{message}.", ("SCML-CONF-1", "SCML-ANNO-1"), "Schema"),
    # Structure
    Issue("EXTENSION_NOT_USED", ERROR, "EXT_scml data is present but EXT_scml is not in extensionsUsed.",
          ("SCML-SCENE-1",), "Structure"),
    Issue("NO_SCML_DATA", WARNING, "{file} holds no EXT_scml data: no root or material extension and EXT_scml is not "
          "in extensionsUsed (a generic glTF tool may have dropped it); there is nothing to relight.",
          ("SCML-SCENE-1", "SCML-ROOT-1"), "Structure"),
    Issue("EXTENSION_REQUIRED", ERROR, "EXT_scml must not be listed in extensionsRequired.", ("SCML-SCENE-1",), "Structure"),
    Issue("ROOT_MISSING", ERROR, "EXT_scml is used but the root EXT_scml object is missing.", ("SCML-ROOT-1",), "Structure"),
    Issue("VERSION_UNSUPPORTED", ERROR, "EXT_scml version {version} has a MAJOR number this validator does not know.",
          ("SCML-COMPAT-5",), "Structure"),
    Issue("INDEX_OUT_OF_RANGE", ERROR, "Index {index} does not refer to an element of {array}.", ("SCML-ROOT-2", "SCML-BAND-4"), "Link"),
    Issue("MATERIAL_VIEW_MISMATCH", ERROR, "{reason}.", ("SCML-ROOT-3", "SCML-MAT-2"), "Link"),
    Issue("VIEW_SIDE_DUPLICATE", ERROR, "Two views share the side {side}.", ("SCML-SCENE-11",), "Semantic"),
    Issue("QUAD_INVALID", ERROR, "The view's node does not hold a valid quad: {reason}.",
          ("SCML-SCENE-2", "SCML-SCENE-3", "SCML-SCENE-4", "SCML-SCENE-9"), "Semantic"),
    Issue("QUAD_GEOMETRY", ERROR, "The quad's {what} does not match the view: {reason}.",
          ("SCML-SCENE-5", "SCML-SCENE-6", "SCML-TILE-2"), "Data"),
    Issue("VIEW_PLACEMENT", ERROR, "The node is at {found}; its cube-net cell (or tile offset) puts it at {expected}.",
          ("SCML-SCENE-10", "SCML-TILE-2"), "Semantic"),
    Issue("SCENE_CAMERA", ERROR, "The scene has {count} orthographic camera node(s); exactly one is required.", ("SCML-SCENE-7",), "Semantic"),
    Issue("CAMERA_FRAMING", ERROR, "The orthographic camera does not frame the views as required: {reason}.",
          ("SCML-SCENE-7",), "Semantic"),
    Issue("SCENE_EXTRA_CONTENT", ERROR, "The file holds {what}, which an EXT_scml scene must not contain.", ("SCML-SCENE-8",), "Semantic"),
    Issue("VIEW_TOO_LARGE", ERROR, "The untiled view is {width}x{height}; views wider or taller than 16384 pixels must be tiled.",
          ("SCML-VIEW-2",), "Semantic"),
    Issue("VIEW_LARGE", WARNING, "The untiled view is {width}x{height}; views wider or taller than 8192 pixels should be tiled.",
          ("SCML-VIEW-2",), "Semantic"),
    Issue("TILE_MODELS_DIFFER", ERROR, "The tiles of the view hold different models: {reason}.", ("SCML-TILE-3",), "Semantic"),
    Issue("FALLBACK_TEXTURE", ERROR, "The material's {slot} must show the image of its {semantic} map ({expected}), not {found}.",
          ("SCML-FALLBACK-2", "SCML-FALLBACK-3"), "Semantic"),
    Issue("LIGHT_POSITION_MISMATCH", ERROR, "The light's position points {angle} degrees away from its direction.", ("SCML-ACQ-4",), "Semantic"),
    Issue("PROVENANCE_IMPORT", ERROR, "An import step must name its source file and hold the source header values in parameters.",
          ("SCML-PROV-2",), "Semantic"),
    Issue("SOURCE_HASH_MISMATCH", ERROR, "The kept source file {name} does not match its SHA-256 (deep mode).",
          ("SCML-ACQ-5", "SCML-ACQ-7"), "Data"),
    Issue("PROVENANCE_PREVIOUS", ERROR, "Processing step {index} names step {previous} as the one it re-does; "
          "it must name an earlier step.", ("SCML-PROV-4",), "Semantic"),
    Issue("FALLBACK_MATERIAL", ERROR, "The view's material is not a valid fallback: {reason}.",
          ("SCML-FALLBACK-1", "SCML-FALLBACK-5"), "Semantic"),
    Issue("TILES_COVERAGE", ERROR, "The tiles do not cover the view exactly: {reason}.", ("SCML-TILE-1",), "Semantic"),
    Issue("BAND_NAME_DUPLICATE", ERROR, "The band name {name} is used twice.", ("SCML-BAND-1",), "Semantic"),
    Issue("BAND_RANGE_ORDER", ERROR, "The wavelength range is reversed.", ("SCML-BAND-2",), "Semantic"),
    Issue("BAND_NOT_STATED", ERROR, "The file has several bands but this object does not state its band.",
          ("SCML-BAND-3",), "Semantic"),
    Issue("LIGHT_NOT_UNIT", ERROR, "The light direction has length {length}, not 1 within 1e-3.",
          ("SCML-ACQ-1", "SCML-FRAME-1", "SCML-VIEWER-4"), "Semantic"),
    Issue("LIGHT_BELOW_HORIZON", ERROR, "The light direction has Z = {z}; it must be positive.",
          ("SCML-FRAME-2", "SCML-VIEWER-4"), "Semantic"),
    Issue("MODEL_ID_DUPLICATE", ERROR, "The model id {id} is used twice in this material.", ("SCML-MAT-1",), "Semantic"),
    Issue("MODEL_PLANES", ERROR, "A lambertian model takes its data from maps and must not have planes.", ("SCML-MODEL-5",), "Semantic"),
    Issue("PLANE_ARRAY_LENGTH", ERROR, "offset, scale and coefficients have {lengths} entries; they must match the image's {channels} channel(s).",
          ("SCML-QUANT-2",), "Semantic"),
    Issue("COEFFICIENT_COVERAGE", ERROR, "Coefficient {index} of the model is {problem}.", ("SCML-QUANT-3",), "Semantic"),
    Issue("COEFFICIENT_COUNT", ERROR, "The planes hold {found} coefficients; this model needs {expected}.",
          ("SCML-MODEL-4", "SCML-PTM-2", "SCML-PTM-3", "SCML-HSH-3", "SCML-RBF-4"), "Semantic"),
    Issue("RBF_BASIS_SIZE", ERROR, "The basis has {found} numbers; {expected} are needed.", ("SCML-RBF-3",), "Semantic"),
    Issue("RBF_COMPONENTS", ERROR, "{reason}.", ("SCML-RBF-4", "SCML-RBF-5", "SCML-RBF-6"), "Semantic"),
    Issue("BILINEAR_BASIS_SIZE", ERROR, "The basis has {found} numbers; {expected} are needed for the grid.", ("SCML-BLN-2",), "Semantic"),
    Issue("BILINEAR_COMPONENTS", ERROR, "{reason}.", ("SCML-BLN-2", "SCML-BLN-3"), "Semantic"),
    Issue("LAMBERTIAN_MAPS", ERROR, "{reason}.", ("SCML-LAMB-2", "SCML-LAMB-3"), "Semantic"),
    Issue("MAP_DUPLICATE", ERROR, "Two maps share semantic, band and method.", ("SCML-MAP-6",), "Semantic"),
    Issue("MAP_ARRAY_LENGTH", ERROR, "offset and scale have {found} entries; the image has {channels} channel(s).",
          ("SCML-MAP-5",), "Semantic"),
    Issue("IMAGE_SIZE_MISMATCH", ERROR, "The image is {found}; the view (or tile) is {expected}.", ("SCML-VIEW-1",), "Data"),
    Issue("IMAGE_FORMAT", ERROR, "{reason}.", ("SCML-QUANT-4", "SCML-QUANT-14", "SCML-MAP-2", "SCML-MAP-7", "SCML-ANNO-7"), "Data"),
    Issue("JPEG_SUBSAMPLED_NOT_IMPORTED", WARNING, "{where} has {sampling} chroma, but no processing step is an "
          "import: an encoder writes its own JPEG planes 4:4:4, only planes carried from a legacy source may be subsampled.",
          ("SCML-QUANT-9", "SCML-QUANT-14", "SCML-PROV-2"), "Data"),
    Issue("IMAGE_COLOR_CHUNK", ERROR, "The image carries a {chunk}; SCML data images hold numbers, not colours.", ("SCML-QUANT-6", "SCML-MAP-7"), "Data"),
    Issue("PYRAMID_BASE_SIZE", ERROR, "{where}: {reason}.", ("SCML-PYR-2", "SCML-PYR-3"), "Data"),
    Issue("PYRAMID_URI", ERROR, "{where}: {reason}.", ("SCML-PYR-6", "SCML-PYR-7"), "Link"),
    Issue("PYRAMID_TILE_MISSING", ERROR, "{where} is missing: {reason}.", ("SCML-PYR-8", "SCML-PYR-1"), "Data"),
    Issue("PYRAMID_TILE_SIZE", ERROR, "{where}: {reason}.", ("SCML-PYR-5", "SCML-PYR-4"), "Data"),
    Issue("PYRAMID_TILE_FORMAT", ERROR, "{where}: {reason}; every tile follows its plane's or map's image rules.",
          ("SCML-PYR-10", "SCML-PYR-7", "SCML-QUANT-14"), "Data"),
    Issue("PYRAMID_LEVEL_MISMATCH", ERROR, "{where}: {reason} (deep mode).", ("SCML-PYR-11", "SCML-PYR-12", "SCML-PYR-13"), "Data"),
    Issue("PYRAMID_OVERLAP_MISMATCH", ERROR, "{where}: {reason} (deep mode).", ("SCML-PYR-15",), "Data"),
    Issue("IMAGE_UNREADABLE", ERROR, "The image header cannot be read: {reason}.", ("SCML-CONF-1",), "Data"),
    Issue("SAMPLER_FILTER", ERROR, "The sampler of an SCML texture must use NEAREST or LINEAR filters and CLAMP_TO_EDGE wrapping{detail}.",
          ("SCML-QUANT-7",), "Semantic"),
    Issue("NORMAL_NOT_UNIT", WARNING, "{fraction} of the normals are not unit length within 0.05 (deep mode).",
          ("SCML-MAP-1",), "Data"),
    Issue("NORMAL_BELOW_HORIZON", ERROR, "{fraction} of the normals have Z < 0 (deep mode); normals must face the camera.",
          ("SCML-MAP-1",), "Data"),
    Issue("MODEL_BAND_CHANNELS", ERROR, "A {model} model needs a {needed}-channel band; its band has {channels} channel(s).",
          ("SCML-PTM-3",), "Semantic"),
    Issue("ANNOTATION_URI", ERROR, "The annotation file {uri} must be a relative URI inside the asset's folder: {reason}.",
          ("SCML-ANNO-5",), "Semantic"),
    Issue("ANNOTATION_PAGE_EXTERNAL", WARNING, "The AnnotationCollection of {uri} does not embed its first page; "
          "its annotations were not checked.", ("SCML-ANNO-5",), "Semantic"),
    Issue("ANNOTATION_TARGET", ERROR, "The annotation target {source} does not name an existing view.",
          ("SCML-ANNO-2",), "Semantic"),
    Issue("SELECTOR_OUTSIDE_VIEW", ERROR, "The selected region {region} is not inside the {width}x{height} view.",
          ("SCML-ANNO-4", "SCML-ANNO-3"), "Semantic"),
    Issue("ANNOTATION_ID_DUPLICATE", ERROR, "The annotation id {id} is used twice.", ("SCML-ANNO-6", "SCML-ANNO-7"), "Semantic"),
    Issue("VIEWER_REFERENCE", ERROR, "{reason}.", ("SCML-VIEWER-3",), "Semantic"),
    Issue("UNKNOWN_MODEL_TYPE", INFO, "The model type {type} is not defined by EXT_scml {version}; decoders ignore it.",
          ("SCML-COMPAT-1", "SCML-COMPAT-6"), "Semantic"),
    Issue("UNKNOWN_ENUM_VALUE", WARNING, "The value {value} is not one that EXT_scml defines here; decoders ignore what they "
          "do not know.", ("SCML-COMPAT-6",), "Schema"),
    Issue("KHRONOS_UNAVAILABLE", INFO, "The Khronos glTF-Validator was not run: {reason}.", ("SCML-CONF-1",), "IO"),
    Issue("XMP_PACKET", ERROR, "The KHR_xmp_json_ld packet is invalid: {reason}.", ("SCML-META-1",), "Semantic"),
]

BY_CODE = {issue.code: issue for issue in ISSUES}
