"""Synthetic ground truth: height-field scenes rendered under chosen light layouts.

A scene is a height field z(x, y) over the unit square (view frame), with a
Lambertian albedo texture and an optional Blinn-Phong specular lobe.  The
renders, the ``.lp`` file and the ground-truth normals, albedo and depth let
every fitter be scored exactly.  The same seed gives the same scene.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from .acquisition import Acquisition
from .bases import linear_to_srgb


def ring_layout(rings: list[tuple[float, int]], zenith: bool = False, offset_deg: float = 0.0) -> np.ndarray:
    """Unit directions on rings of (elevation in degrees, count), optionally plus the zenith."""
    directions = []
    for elevation, count in rings:
        e = math.radians(elevation)
        for i in range(count):
            azimuth = math.radians(offset_deg) + 2 * math.pi * i / count
            directions.append([math.cos(e) * math.cos(azimuth), math.cos(e) * math.sin(azimuth), math.sin(e)])
    if zenith:
        directions.append([0.0, 0.0, 1.0])
    return np.array(directions)


def synthrti_dome() -> np.ndarray:
    """49 lights as SynthRTI's dome: rings at 10° (18), 30° (12), 50° (10), 70° (8) and the zenith."""
    return ring_layout([(10, 18), (30, 12), (50, 10), (70, 8)], zenith=True)


def synthrti_test() -> np.ndarray:
    """20 held-out lights as SynthRTI's test set: rings at 20° (8), 40° (4), 60° (4), 80° (4)."""
    return ring_layout([(20, 8), (40, 4), (60, 4), (80, 4)], offset_deg=11.0)


@dataclass
class Scene:
    """Ground truth of a synthetic scene (all arrays H×W×…, float64)."""

    normals: np.ndarray
    albedo: np.ndarray
    depth: np.ndarray
    specular: float = 0.0
    shininess: float = 40.0

    def render(self, directions: np.ndarray) -> np.ndarray:
        """Linear radiance N×H×W×3 (clipped to [0, 1]) under unit ``directions``."""
        out = []
        view = np.array([0.0, 0.0, 1.0])
        for light in directions:
            shading = np.clip(self.normals @ light, 0, None)
            image = self.albedo * shading[..., None]
            if self.specular > 0:
                half = (light + view) / np.linalg.norm(light + view)
                lobe = np.clip(self.normals @ half, 0, None) ** self.shininess * (shading > 0)
                image = image + self.specular * lobe[..., None]
            out.append(np.clip(image, 0, 1))
        return np.stack(out)


def sphere(size: int = 128, seed: int = 0, specular: float = 0.0) -> Scene:
    """A hemisphere filling most of the frame on a flat background, with a smooth albedo texture."""
    rng = np.random.default_rng(seed)
    coordinates = (np.arange(size) + 0.5) / size * 2 - 1
    x, y = np.meshgrid(coordinates, -coordinates)
    radius = 0.8
    r2 = x * x + y * y
    inside = r2 < radius * radius
    height = np.where(inside, np.sqrt(np.clip(radius * radius - r2, 0, None)), 0.0)
    gx = np.where(inside, -x / np.maximum(height, 1e-3), 0.0)
    gy = np.where(inside, -y / np.maximum(height, 1e-3), 0.0)
    normals = np.stack([-gx, -gy, np.ones_like(x)], -1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    base = rng.uniform(0.35, 0.75, size=3)
    pattern = 0.15 * np.sin(6 * x + rng.uniform(0, 6)) * np.cos(5 * y + rng.uniform(0, 6))
    albedo = np.clip(base[None, None, :] + pattern[..., None], 0.05, 0.95)
    return Scene(normals, albedo, height * size / 2, specular=specular)


def write_acquisition(scene: Scene, directions: np.ndarray, folder: Path, fmt: str = "png") -> Acquisition:
    """Render ``scene`` under ``directions`` into ``folder`` as sRGB 8-bit images plus ``dirs.lp``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for index, image in enumerate(scene.render(directions)):
        name = f"light{index + 1:03d}.{fmt}"
        pixels = np.rint(linear_to_srgb(image) * 255).astype(np.uint8)
        options = {"quality": 95, "subsampling": 0} if fmt == "jpg" else {}
        Image.fromarray(pixels).save(folder / name, **options)
        names.append(name)
    lines = [str(len(names))] + [f"{n} {d[0]:.6f} {d[1]:.6f} {d[2]:.6f}" for n, d in zip(names, directions)]
    (folder / "dirs.lp").write_text("\n".join(lines) + "\n")
    return Acquisition(np.asarray(directions, dtype=np.float64), [folder / n for n in names], signal="srgb")
