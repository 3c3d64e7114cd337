"""Write the example files of ``spec/EXT_scml/examples/``.

Each example is a small, complete, valid EXT_scml file built from an
analytic scene (a spherical cap under a hemisphere of lights) with
``tools/gltf_builder.py``.  Run ``python tools/make_examples.py [--output
FOLDER]``; the test suite checks that the committed examples are what this
script writes.

The fits behind the examples run through OpenBLAS, whose kernels are chosen
for the CPU at start-up: on a CPU with AVX-512 (OpenBLAS's SkylakeX
kernels) 19 of the example files came out different from those written
with its Haswell (AVX2) kernels, in the last digits of float64 values and
in a few plane texels.  So the script runs with ``OPENBLAS_CORETYPE`` set to
:data:`BLAS_CORE` (re-running itself with it when it is not set), and the
committed examples are the same bytes on every x86-64 CPU with AVX2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gltf_builder import Builder, quantize  # noqa: E402
import pyramid_example  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "spec" / "EXT_scml" / "examples"
BLAS_CORE = "Haswell"
WIDTH, HEIGHT = 8, 4


def lights() -> np.ndarray:
    """Twelve unit directions: rings at 30 and 60 degrees elevation."""
    out = []
    for elevation, count in ((math.radians(30), 6), (math.radians(60), 6)):
        for i in range(count):
            azimuth = 2 * math.pi * (i + 0.5 * (elevation > 0.6)) / count
            out.append([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    return np.array(out)


def scene(width: int = WIDTH, height: int = HEIGHT):
    """Normals (H×W×3, unit, view frame) and linear albedo (H×W×3) of a spherical cap."""
    x = (np.arange(width) + 0.5) / width * 2 - 1
    y = 1 - (np.arange(height) + 0.5) / height * 2
    xx, yy = np.meshgrid(x * 0.7, y * 0.7)
    zz = np.sqrt(np.clip(1 - xx ** 2 - yy ** 2, 0.05, None))
    normals = np.stack([xx, yy, zz], -1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    albedo = np.stack([0.6 + 0.2 * xx, 0.5 + 0.1 * yy, 0.4 + 0.0 * xx], -1)
    return normals, albedo


def srgb_encode(v: np.ndarray) -> np.ndarray:
    v = np.clip(v, 0, 1)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def ptm_basis(l: np.ndarray) -> np.ndarray:
    lu, lv = l[..., 0], l[..., 1]
    return np.stack([lu * lu, lv * lv, lu * lv, lu, lv, np.ones_like(lu)], -1)


def hsh_basis(l: np.ndarray, order: int) -> np.ndarray:
    c = np.maximum(l[..., 2], math.cos(1.52))
    phi = np.mod(np.arctan2(l[..., 1], l[..., 0]), 2 * math.pi)
    s = np.sqrt(c - c * c)
    pi = math.pi
    terms = [
        np.full_like(c, 1 / math.sqrt(2 * pi)),
        math.sqrt(6 / pi) * np.cos(phi) * s,
        math.sqrt(3 / (2 * pi)) * (2 * c - 1),
        math.sqrt(6 / pi) * s * np.sin(phi),
        math.sqrt(30 / pi) * np.cos(2 * phi) * (c * c - c),
        math.sqrt(30 / pi) * np.cos(phi) * (2 * c - 1) * s,
        math.sqrt(5 / (2 * pi)) * (6 * c * c - 6 * c + 1),
        math.sqrt(30 / pi) * (2 * c - 1) * s * np.sin(phi),
        math.sqrt(30 / pi) * (c * c - c) * np.sin(2 * phi),
        2 * math.sqrt(35 / pi) * np.cos(3 * phi) * (c - c * c) ** 1.5,
        math.sqrt(210 / pi) * np.cos(2 * phi) * (2 * c - 1) * (c * c - c),
        2 * math.sqrt(21 / pi) * np.cos(phi) * s * (5 * c * c - 5 * c + 1),
        math.sqrt(7 / (2 * pi)) * (20 * c ** 3 - 30 * c * c + 12 * c - 1),
        2 * math.sqrt(21 / pi) * s * (5 * c * c - 5 * c + 1) * np.sin(phi),
        math.sqrt(210 / pi) * (2 * c - 1) * (c * c - c) * np.sin(2 * phi),
        2 * math.sqrt(35 / pi) * (c - c * c) ** 1.5 * np.sin(3 * phi),
    ]
    return np.stack(terms[:(order + 1) ** 2], -1)


def samples(normals, albedo, directions):
    """Linear Lambertian samples, H×W×N×3."""
    shading = np.clip(np.einsum("hwc,nc->hwn", normals, directions), 0, None)
    return albedo[:, :, None, :] * shading[..., None]


def planes_for(builder: Builder, coefficients: np.ndarray, bits: int = 8, terms_per_channel: int | None = None) -> list[dict]:
    """Pack an H×W×M coefficient array into 3-channel (and a last 1-channel) planes.

    With ``terms_per_channel`` n (PTM rgb, HSH: entry n·c + k) each plane holds
    one basis term of R, G and B, [k, n + k, 2n + k] (SCML-QUANT-13).
    """
    planes = []
    m = coefficients.shape[-1]
    if terms_per_channel and m == 3 * terms_per_channel:
        n = terms_per_channel
        for k in range(n):
            indices = [k, n + k, 2 * n + k]
            texels, offset, scale = quantize(coefficients[..., indices], bits)
            plane = {"texture": {"index": builder.image(texels)}, "coefficients": indices, "offset": offset, "scale": scale}
            if bits != 8:
                plane["bitDepth"] = bits
            planes.append(plane)
        return planes
    for start in range(0, m, 3):
        indices = list(range(start, min(start + 3, m)))
        if len(indices) == 2:
            indices = [start]
        values = coefficients[..., indices]
        texels, offset, scale = quantize(values, bits)
        plane = {"texture": {"index": builder.image(texels if len(indices) == 3 else texels[..., 0])},
                 "coefficients": indices, "offset": offset, "scale": scale}
        if bits != 8:
            plane["bitDepth"] = bits
        planes.append(plane)
        if len(indices) == 1 and start + 1 < m and m - start == 2:
            rest, offset, scale = quantize(coefficients[..., [start + 1]], bits)
            planes.append({"texture": {"index": builder.image(rest[..., 0])}, "coefficients": [start + 1],
                           "offset": offset, "scale": scale})
            break
    return planes


def fallback_maps(builder: Builder, normals, albedo, method="photometricStereo", band=None):
    """Albedo (sRGB 8-bit) and normal (8-bit) maps that also serve the core material."""
    albedo_texels = np.rint(srgb_encode(albedo) * 255).astype(np.uint8)
    normal_texels = np.rint((normals + 1) / 2 * 255).clip(0, 255).astype(np.uint8)
    base = builder.image(albedo_texels)
    normal = builder.image(normal_texels)
    maps = [{"semantic": "albedo", "method": method, "texture": {"index": base}},
            {"semantic": "normal", "method": method, "texture": {"index": normal}}]
    if band is not None:
        for entry in maps:
            entry["band"] = band
    return maps, base, normal


def fit(basis: np.ndarray, data: np.ndarray) -> np.ndarray:
    """Least-squares coefficients: basis N×M, data H×W×N×C -> H×W×C×M."""
    solution, *_ = np.linalg.lstsq(basis, data.reshape(-1, data.shape[2], data.shape[3]).transpose(1, 0, 2).reshape(basis.shape[0], -1), rcond=None)
    m = basis.shape[1]
    return solution.reshape(m, data.shape[0], data.shape[1], data.shape[3]).transpose(1, 2, 3, 0)


def acquisition(directions) -> dict:
    return {"lights": [{"direction": [round(float(v), 6) for v in d]} for d in directions]}


def base_builder(name: str) -> tuple[Builder, np.ndarray, np.ndarray, np.ndarray]:
    builder = Builder(name)
    directions = lights()
    builder.root["acquisitions"] = [acquisition(directions)]
    builder.root["processing"] = [{"software": "tools/make_examples.py", "version": "0.1", "operation": "fit",
                                   "parameters": {"scene": "spherical cap", "lights": len(directions)}}]
    normals, albedo = scene()
    return builder, directions, normals, albedo


def example_ptm(color_model: str) -> Builder:
    builder, directions, normals, albedo = base_builder(f"ptm_{color_model}")
    data = samples(normals, albedo, directions)
    if color_model == "rgb":
        coefficients = fit(ptm_basis(directions), data).reshape(HEIGHT, WIDTH, 18)
    else:
        luminance = fit(ptm_basis(directions), data.mean(axis=-1, keepdims=True) / albedo.mean(-1)[:, :, None, None])
        coefficients = np.concatenate([luminance.reshape(HEIGHT, WIDTH, 6), albedo], -1)
    maps, base, normal = fallback_maps(builder, normals, albedo)
    model = {"id": "ptm", "type": "ptm", "colorModel": color_model, "signal": "linear", "processing": 0,
             "planes": planes_for(builder, coefficients, terms_per_channel=6 if color_model == "rgb" else None)}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
    return builder


def example_hsh(order: int, bits: int) -> Builder:
    builder, directions, normals, albedo = base_builder(f"hsh{order}_{bits}bit")
    coefficients = fit(hsh_basis(directions, order), samples(normals, albedo, directions))
    coefficients = coefficients.reshape(HEIGHT, WIDTH, -1)
    maps, base, normal = fallback_maps(builder, normals, albedo)
    model = {"id": f"hsh{order}", "type": "hsh", "order": order, "signal": "linear", "processing": 0,
             "planes": planes_for(builder, coefficients, bits, terms_per_channel=(order + 1) ** 2)}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
    return builder


def _pca(vectors: np.ndarray, k: int):
    mean = vectors.mean(axis=0)
    _, _, vt = np.linalg.svd(vectors - mean, full_matrices=False)
    components = vt[:k]
    return mean, components, (vectors - mean) @ components.T


def example_rbf(color_model: str) -> Builder:
    builder, directions, normals, albedo = base_builder(f"rbf_{color_model}")
    data = samples(normals, albedo, directions)
    n = len(directions)
    if color_model == "rgb":
        k = 3
        mean, components, coefficients = _pca(data.reshape(-1, n * 3), k)
        basis = np.concatenate([mean[None], components]).reshape(-1)
        components_field = [k]
    else:
        ycc = np.stack([
            0.299 * data[..., 0] + 0.587 * data[..., 1] + 0.114 * data[..., 2],
            -0.168736 * data[..., 0] - 0.331264 * data[..., 1] + 0.5 * data[..., 2],
            0.5 * data[..., 0] - 0.418688 * data[..., 1] - 0.081312 * data[..., 2]], -1)
        counts = [2, 1, 1]
        blocks, coefficient_blocks = [], []
        for channel, k in enumerate(counts):
            mean, components, coefficients = _pca(ycc[..., channel].reshape(-1, n), k)
            blocks.append(np.concatenate([mean[None], components]).reshape(-1))
            coefficient_blocks.append(coefficients)
        basis = np.concatenate(blocks)
        coefficients = np.concatenate(coefficient_blocks, axis=1)
        components_field = counts
    coefficients = coefficients.reshape(HEIGHT, WIDTH, -1)
    maps, base, normal = fallback_maps(builder, normals, albedo)
    model = {"id": "rbf", "type": "rbf", "colorModel": color_model, "signal": "linear", "processing": 0,
             "components": components_field, "sigma": 0.5, "cutoff": 0.001,
             "basis": [float(np.float32(v)) for v in basis],
             "planes": planes_for(builder, coefficients)}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
    return builder


def grid_directions(resolution: int) -> np.ndarray:
    """Directions of the bilinear grid nodes (the octahedral map inverted; nodes below the horizon lifted to lz = 0.05)."""
    out = []
    for j in range(resolution):
        for i in range(resolution):
            u, v = i / (resolution - 1) * 2 - 1, j / (resolution - 1) * 2 - 1
            lx, ly = (u - v) / 2, (u + v) / 2
            lz = max(1 - abs(lx) - abs(ly), 0.05)
            out.append(np.array([lx, ly, lz]) / np.sqrt(lx * lx + ly * ly + lz * lz))
    return np.array(out)


def example_bilinear() -> Builder:
    builder, _, normals, albedo = base_builder("bilinear")
    resolution, k = 4, 3
    nodes = grid_directions(resolution)
    data = samples(normals, albedo, nodes)
    mean, components, coefficients = _pca(data.reshape(-1, len(nodes) * 3), k)
    basis = np.concatenate([mean[None], components]).reshape(-1)
    maps, base, normal = fallback_maps(builder, normals, albedo)
    model = {"id": "bln", "type": "bilinear", "colorModel": "rgb", "signal": "linear", "processing": 0,
             "components": [k], "resolution": resolution, "basis": [float(np.float32(v)) for v in basis],
             "planes": planes_for(builder, coefficients.reshape(HEIGHT, WIDTH, -1))}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
    return builder


def example_lambertian() -> Builder:
    builder, _, normals, albedo = base_builder("lambertian")
    maps, base, normal = fallback_maps(builder, normals, albedo)
    ambient = builder.image(np.rint(srgb_encode(albedo * normals[..., 2:3]) * 255).astype(np.uint8))
    height = normals[..., 2] - normals[..., 2].min()
    depth_texels, offset, scale = quantize(height[..., None], 16)
    depth = builder.image(depth_texels[..., 0])
    maps += [{"semantic": "ambient", "method": "lightAverage", "texture": {"index": ambient}},
             {"semantic": "depth", "method": "normalIntegration", "unit": "px", "bitDepth": 16,
              "texture": {"index": depth}, "offset": offset, "scale": scale}]
    model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0, "processing": 0}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal, acquisition=0)
    builder.root["viewer"] = {"style": "shaded", "lights": [[0.5, 0.5, 0.707107]], "model": "ps",
                              "normalSource": {"band": 0, "method": "photometricStereo"}}
    return builder


def example_metadata() -> Builder:
    builder = example_lambertian()
    builder.name = "metadata"
    builder.gltf["extensionsUsed"].append("KHR_xmp_json_ld")
    builder.gltf["asset"]["extensions"] = {"KHR_xmp_json_ld": {"packet": 0}}
    builder.gltf["extensions"]["KHR_xmp_json_ld"] = {"packets": [{
        "@context": {"dc": "http://purl.org/dc/elements/1.1/", "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#"},
        "@id": "",
        "dc:title": {"@type": "rdf:Alt", "rdf:_1": {"@language": "en", "@value": "Synthetic spherical cap"}},
        "dc:creator": {"@list": ["EXT_scml project"]},
        "dc:date": {"@set": ["2026-12-12"]},
        "dc:rights": {"@type": "rdf:Alt", "rdf:_1": {"@language": "x-default", "@value": "CC0 1.0"}},
        "dc:description": {"@type": "rdf:Alt", "rdf:_1": {"@language": "en", "@value": "Example of descriptive metadata in an EXT_scml file."}},
    }]}
    return builder


def example_annotations() -> Builder:
    builder, _, normals, albedo = base_builder("annotations")
    maps, base, normal = fallback_maps(builder, normals, albedo)
    layer = np.zeros((HEIGHT, WIDTH, 4), np.uint8)
    layer[1:3, 2:5] = [255, 0, 0, 160]
    layer_texture = builder.image(layer, alpha=True)
    model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps, "annotationLayers": [
        {"name": "damage", "texture": {"index": layer_texture}, "annotation": "urn:example:annotation:1"}]},
        base_color=base, normal=normal, acquisition=0)
    target = "#/extensions/EXT_scml/views/0"
    builder.root["annotations"] = {"items": [
        {"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:example:annotation:1", "type": "Annotation",
         "motivation": "commenting",
         "body": {"type": "TextualBody", "value": "Flaked paint", "format": "text/plain", "language": "en"},
         "target": {"source": target, "selector": {"type": "FragmentSelector",
                                                   "conformsTo": "http://www.w3.org/TR/media-frags/",
                                                   "value": "xywh=pixel:2,1,3,2"}}},
        {"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:example:annotation:2", "type": "Annotation",
         "motivation": "describing",
         "body": {"type": "TextualBody", "value": "Outline of the cap", "format": "text/plain"},
         "target": {"source": target, "selector": {"type": "SvgSelector",
                                                   "value": "<svg xmlns='http://www.w3.org/2000/svg'><circle cx='4' cy='2' r='1.5'/></svg>"}}},
    ], "uri": "annotations_external.json"}
    external = [{"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:example:annotation:3", "type": "Annotation",
                 "body": {"type": "TextualBody", "value": "Whole view"}, "target": {"source": target}}]
    builder.files["annotations_external.json"] = (json.dumps(external, indent=2) + "\n").encode()
    return builder


def example_multispectral() -> Builder:
    builder, directions, normals, albedo = base_builder("multispectral")
    builder.root["bands"] = [{"name": "NIR", "wavelengthRange": [850, 870], "channels": 1},
                             {"name": "visible", "wavelengthRange": [400, 700]}]
    nir_albedo = albedo.mean(-1, keepdims=True) * 1.2
    visible_maps, base, normal = fallback_maps(builder, normals, albedo, band=1)
    nir_texels = np.rint(srgb_encode(nir_albedo[..., 0]) * 255).astype(np.uint8)
    nir_albedo_map = {"semantic": "albedo", "method": "photometricStereo", "band": 0, "texture": {"index": builder.image(nir_texels)}}
    nir_normals = normals * np.array([1.0, 1.0, 1.0])
    nir_normal_map = {"semantic": "normal", "method": "robustPhotometricStereo", "band": 0,
                      "texture": {"index": builder.image(np.rint((nir_normals + 1) / 2 * 255).astype(np.uint8))}}
    nir_hsh = fit(hsh_basis(directions, 1), samples(normals, nir_albedo, directions)).reshape(HEIGHT, WIDTH, 4)
    maps = visible_maps + [nir_albedo_map, nir_normal_map]
    models = [{"id": "visible", "type": "lambertian", "signal": "linear", "band": 1, "normalMap": 1, "albedoMap": 0},
              {"id": "nir", "type": "lambertian", "signal": "linear", "band": 0, "normalMap": 3, "albedoMap": 2},
              {"id": "nir_hsh1", "type": "hsh", "order": 1, "signal": "linear", "band": 0,
               "planes": planes_for(builder, nir_hsh)}]
    builder.add_view(WIDTH, HEIGHT, {"models": models, "maps": maps}, base_color=base, normal=normal, acquisition=0)
    return builder


def example_six_views() -> Builder:
    builder, _, normals, albedo = base_builder("six_views")
    for side in ("front", "back", "left", "right", "top", "bottom"):
        maps, base, normal = fallback_maps(builder, normals, albedo)
        model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
        builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base, normal=normal,
                         side=side, acquisition=0, name=side, pixelSize=0.0005)
    return builder


def example_tiles() -> Builder:
    builder, _, normals, albedo = base_builder("tiles")
    tiles = []
    for x, width in ((0, 4), (4, 4)):
        maps, base, normal = fallback_maps(builder, normals[:, x:x + width], albedo[:, x:x + width])
        model = {"id": "ps", "type": "lambertian", "signal": "linear", "normalMap": 1, "albedoMap": 0}
        tiles.append((x, 0, width, HEIGHT, {"models": [model], "maps": maps}, base, normal))
    builder.add_view(WIDTH, HEIGHT, {}, tiles=tiles, acquisition=0)
    return builder


def example_pyramid() -> Builder:
    return pyramid_example.example_pyramid(scene, samples, fit, ptm_basis, srgb_encode, base_builder)


def all_examples() -> list[Builder]:
    """Every example, in a fixed order."""
    return [example_ptm("rgb"), example_ptm("lrgb"), example_hsh(1, 8), example_hsh(2, 16), example_hsh(3, 8),
            example_rbf("rgb"), example_rbf("ycc"), example_lambertian(), example_metadata(),
            example_annotations(), example_multispectral(), example_six_views(), example_tiles(), example_bilinear(),
            example_pyramid()]


def write_all(folder: Path = EXAMPLES) -> list[Path]:
    """Write every example into its own sub-folder of ``folder``; return the .gltf paths."""
    return [builder.write(folder / builder.name) for builder in all_examples()]


def _has_avx2() -> bool:
    try:
        return any(line.startswith("flags") and " avx2" in line for line in open("/proc/cpuinfo"))
    except OSError:
        return False


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=EXAMPLES, help=f"the folder to write into (default {EXAMPLES})")
    args = parser.parse_args(argv)
    if os.environ.get("OPENBLAS_CORETYPE") != BLAS_CORE and _has_avx2():
        # OpenBLAS reads the variable when it loads, so the process starts again with it.
        script = str(Path(__file__).resolve())
        os.execve(sys.executable, [sys.executable, script, *sys.argv[1:]],
                  {**os.environ, "OPENBLAS_CORETYPE": BLAS_CORE})
    for path in write_all(args.output):
        print(path.relative_to(args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
