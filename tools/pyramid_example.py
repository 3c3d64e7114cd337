"""The pyramid example of ``spec/EXT_scml/examples/``: a 600 x 400 PTM view with DeepZoom levels.

The full level is the least-squares fit of the analytic scene; every coarser
level is derived from the next finer one exactly as the spec's
"Multiresolution views" section says (SCML-PYR-7, -8), and the material's
textures are the base level assembled (SCML-PYR-9).  Tiles are written with
the reference's PNG writer; ``tools/make_examples.py`` calls
:func:`example_pyramid` among the other examples.
"""
from __future__ import annotations

import math

import numpy as np
from scml.imageio import encode_png

from gltf_builder import Builder, quantize

WIDTH, HEIGHT = 600, 400
TILE_SIZE, OVERLAP = 254, 1
BASE_LEVEL_LIMIT = 256  # the example keeps its fallback small; encoders aim at 2048 (SCML-PYR-2)


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """(width, height) of every level 0..maxLevel, DeepZoom numbering (SCML-PYR-1)."""
    max_level = math.ceil(math.log2(max(width, height))) if max(width, height) > 1 else 0
    return [(-(-width // 2 ** (max_level - level)), -(-height // 2 ** (max_level - level)))
            for level in range(max_level + 1)]


def tile_rectangles(width: int, height: int, tile_size: int, overlap: int):
    """(column, row, x0, y0, x1, y1) of each tile of a level of ``width`` x ``height`` pixels (SCML-PYR-3)."""
    for row in range(-(-height // tile_size)):
        for column in range(-(-width // tile_size)):
            yield (column, row, max(0, column * tile_size - overlap), max(0, row * tile_size - overlap),
                   min(width, (column + 1) * tile_size + overlap), min(height, (row + 1) * tile_size + overlap))


def _two_by_two(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums (float64) and counts of the 1, 2 or 4 finer pixels under each coarser pixel."""
    height, width = values.shape[:2]
    shape = (-(-height // 2), -(-width // 2))
    sums = np.zeros(shape + values.shape[2:])
    counts = np.zeros(shape + (1,) * (values.ndim - 2))
    for dy in (0, 1):
        for dx in (0, 1):
            part = values[dy::2, dx::2]
            sums[:part.shape[0], :part.shape[1]] += part
            counts[:part.shape[0], :part.shape[1]] += 1
    return sums, counts


def _nearest_texel(normalised: np.ndarray, bits: int) -> np.ndarray:
    """Texels nearest to values in [0, 1] of the texel range, ties upwards, clamped."""
    levels = (1 << bits) - 1
    texels = np.floor(normalised * levels + 0.5).clip(0, levels)
    return texels.astype(np.uint16 if bits == 16 else np.uint8)


def halve_linear(texels: np.ndarray, bits: int) -> np.ndarray:
    """Coarser texels of a coefficient plane or a linear map: the mean texel, ties upwards (SCML-PYR-7)."""
    sums, counts = _two_by_two(texels.astype(np.int64))
    return _nearest_texel(sums / counts / ((1 << bits) - 1), bits)


def halve_normals(texels: np.ndarray, offset=(-1.0, -1.0, -1.0), scale=(2.0, 2.0, 2.0), bits: int = 8) -> np.ndarray:
    """Coarser texels of a normal map: the mean unit normal, renormalised, re-encoded (SCML-PYR-8)."""
    offset, scale = np.asarray(offset), np.asarray(scale)
    normals = offset + scale * texels / ((1 << bits) - 1)
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-300)
    sums, _ = _two_by_two(normals)
    length = np.linalg.norm(sums, axis=-1, keepdims=True)
    mean = np.where(length > 0, sums / np.where(length > 0, length, 1), np.array([0.0, 0.0, 1.0]))
    return _nearest_texel((mean - offset) / scale, bits)


def _srgb_decode(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _srgb_encode(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.clip(v, 0, 1) ** (1 / 2.4) - 0.055)


def halve_srgb(texels: np.ndarray, bits: int = 8) -> np.ndarray:
    """Coarser texels of an sRGB albedo or ambient map (offset 0, scale 1): the mean linear value (SCML-PYR-8)."""
    linear = _srgb_decode(texels / ((1 << bits) - 1))
    sums, counts = _two_by_two(linear)
    return _nearest_texel(_srgb_encode(sums / counts), bits)


def levels_of(full: np.ndarray, halve) -> list[np.ndarray]:
    """Texels of every level, coarsest first, from the full level's texels."""
    levels = [full]
    while max(levels[0].shape[:2]) > 1:
        levels.insert(0, halve(levels[0]))
    return levels


def dzi(width: int, height: int, tile_size: int, overlap: int, fmt: str) -> bytes:
    """The DeepZoom descriptor of one pyramid image."""
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<Image xmlns="http://schemas.microsoft.com/deepzoom/2008" Format="{fmt}" Overlap="{overlap}" '
            f'TileSize="{tile_size}">\n  <Size Width="{width}" Height="{height}"/>\n</Image>\n').encode()


def add_pyramid_image(builder: Builder, uri: str, levels: list[np.ndarray], tile_size: int, overlap: int) -> None:
    """Put every tile of every level and the .dzi of one pyramid image into ``builder.files``."""
    height, width = levels[-1].shape[:2]
    builder.files[f"{uri}.dzi"] = dzi(width, height, tile_size, overlap, "png")
    for level, texels in enumerate(levels):
        for column, row, x0, y0, x1, y1 in tile_rectangles(texels.shape[1], texels.shape[0], tile_size, overlap):
            builder.files[f"{uri}_files/{level}/{column}_{row}.png"] = encode_png(texels[y0:y1, x0:x1])


def example_pyramid(scene, samples, fit, ptm_basis, srgb_encode, base_builder) -> Builder:
    """A PTM ``lrgb`` view of 600 x 400 pixels, tiles of 254 + 1 overlap, base level 8 (150 x 100 pixels).

    The scene helpers come from ``make_examples`` so that this example shares its analytic scene.
    """
    builder, directions, _, _ = base_builder("pyramid")
    normals, albedo = scene(WIDTH, HEIGHT)
    sizes = level_sizes(WIDTH, HEIGHT)
    base_level = max(level for level, (w, h) in enumerate(sizes) if max(w, h) <= BASE_LEVEL_LIMIT)
    data = samples(normals, albedo, directions)
    luminance = fit(ptm_basis(directions), data.mean(axis=-1, keepdims=True) / albedo.mean(-1)[:, :, None, None])
    coefficients = np.concatenate([luminance.reshape(HEIGHT, WIDTH, 6), albedo], -1)

    def pyramid_texture(uri: str, full: np.ndarray, halve) -> int:
        levels = levels_of(full, halve)
        add_pyramid_image(builder, uri, levels, TILE_SIZE, OVERLAP)
        base = levels[base_level]
        return builder.image(base[..., 0] if base.shape[-1] == 1 else base)

    planes = []
    for index, start in enumerate(range(0, 9, 3)):
        indices = [start, start + 1, start + 2]
        texels, offset, scale = quantize(coefficients[..., indices], 8)
        uri = f"pyramid/v0-ptm-{index}"
        planes.append({"texture": {"index": pyramid_texture(uri, texels, lambda t: halve_linear(t, 8))},
                       "coefficients": indices, "offset": offset, "scale": scale, "pyramid": {"uri": uri}})
    albedo_texels = np.rint(srgb_encode(albedo) * 255).astype(np.uint8)
    normal_texels = np.rint((normals + 1) / 2 * 255).clip(0, 255).astype(np.uint8)
    base_color = pyramid_texture("pyramid/v0-map-0", albedo_texels, halve_srgb)
    normal = pyramid_texture("pyramid/v0-map-1", normal_texels, halve_normals)
    maps = [{"semantic": "albedo", "method": "photometricStereo", "texture": {"index": base_color},
             "pyramid": {"uri": "pyramid/v0-map-0"}},
            {"semantic": "normal", "method": "photometricStereo", "texture": {"index": normal},
             "pyramid": {"uri": "pyramid/v0-map-1"}}]
    model = {"id": "ptm", "type": "ptm", "colorModel": "lrgb", "signal": "linear", "processing": 0, "planes": planes}
    builder.add_view(WIDTH, HEIGHT, {"models": [model], "maps": maps}, base_color=base_color, normal=normal,
                     acquisition=0, pyramid={"tileSize": TILE_SIZE, "overlap": OVERLAP, "baseLevel": base_level})
    return builder
