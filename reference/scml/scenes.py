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


def pld_dome(count: int = 260) -> np.ndarray:
    """``count`` lights spread evenly over the upper hemisphere (Fibonacci spiral), like the PLD minidome."""
    i = np.arange(count) + 0.5
    z = 1 - i / count * (1 - math.sin(math.radians(8)))
    azimuth = math.pi * (3 - math.sqrt(5)) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(azimuth), r * np.sin(azimuth), z], -1)


def sparse_twelve() -> np.ndarray:
    """12 lights as classic photometric-stereo sets: two rings of 6 at 35° and 60° elevation."""
    return ring_layout([(35, 6), (60, 6)])


def quadrant() -> np.ndarray:
    """16 lights all in one azimuth quadrant (0-90°), rings at 20-80° elevation: a degenerate layout."""
    out = []
    for elevation in (20, 40, 60, 80):
        for azimuth in (10, 35, 60, 85):
            e, a = math.radians(elevation), math.radians(azimuth)
            out.append([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return np.array(out)


def high_elevation() -> np.ndarray:
    """19 lights at elevation ≥ 50° only (SynthRTI's 50° and 70° rings and the zenith)."""
    return ring_layout([(50, 10), (70, 8)], zenith=True)


LAYOUTS = {"synthrti": synthrti_dome, "synthrti-test": synthrti_test, "pld": pld_dome, "sparse12": sparse_twelve,
           "quadrant": quadrant, "high-elevation": high_elevation}


@dataclass
class Scene:
    """Ground truth of a synthetic scene: unit normals H×W×3, linear albedo H×W×3, height H×W in pixels."""

    normals: np.ndarray
    albedo: np.ndarray
    depth: np.ndarray
    specular: float = 0.0
    shininess: float = 40.0
    shadows: bool = False
    noise: float = 0.0
    seed: int = 0

    def render(self, directions: np.ndarray) -> np.ndarray:
        """Linear radiance N×H×W×3 under unit ``directions``, clipped to [0, 1] (which saturates highlights).

        Adds the specular lobe (Blinn-Phong), cast shadows from the height
        field and Gaussian noise of standard deviation ``noise`` when set.
        """
        rng = np.random.default_rng(self.seed)
        out = []
        view = np.array([0.0, 0.0, 1.0])
        for light in np.asarray(directions, dtype=np.float64):
            shading = np.clip(self.normals @ light, 0, None)
            if self.shadows:
                shading = shading * ~cast_shadow(self.depth, light)
            image = self.albedo * shading[..., None]
            if self.specular > 0:
                half = (light + view) / np.linalg.norm(light + view)
                lobe = np.clip(self.normals @ half, 0, None) ** self.shininess * (shading > 0)
                image = image + self.specular * lobe[..., None]
            if self.noise > 0:
                image = image + rng.normal(scale=self.noise, size=image.shape)
            out.append(np.clip(image, 0, 1))
        return np.stack(out)


def cast_shadow(height: np.ndarray, light: np.ndarray, max_steps: int = 256) -> np.ndarray:
    """Boolean H×W: True where the height field (in pixels) blocks ``light`` (marching toward the light)."""
    horizontal = math.hypot(light[0], light[1])
    if horizontal < 1e-6:
        return np.zeros(height.shape, bool)
    step_x, step_y = light[0] / horizontal, -light[1] / horizontal  # image rows grow downward
    rise = light[2] / horizontal
    h, w = height.shape
    rows, cols = np.mgrid[0:h, 0:w]
    shadowed = np.zeros((h, w), bool)
    limit = min(max_steps, int(math.ceil((height.max() - height.min()) / max(rise, 1e-6))) + 1)
    for k in range(1, limit + 1):
        r = np.rint(rows + k * step_y).astype(int)
        c = np.rint(cols + k * step_x).astype(int)
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        blocker = np.where(inside, height[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)], -np.inf)
        shadowed |= blocker > height + k * rise + 1e-9
    return shadowed


def from_height(height: np.ndarray, albedo: np.ndarray, **options) -> Scene:
    """A scene from a height field in pixels (H×W) and a linear albedo (H×W×3)."""
    gy, gx = np.gradient(height)
    normals = np.stack([-gx, gy, np.ones_like(height)], -1)  # +y is up: rows run downward
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    return Scene(normals, albedo, height, **options)


def _texture(size: int, rng: np.random.Generator) -> np.ndarray:
    coordinates = (np.arange(size) + 0.5) / size * 2 - 1
    x, y = np.meshgrid(coordinates, -coordinates)
    base = rng.uniform(0.35, 0.75, size=3)
    pattern = 0.15 * np.sin(6 * x + rng.uniform(0, 6)) * np.cos(5 * y + rng.uniform(0, 6))
    return np.clip(base[None, None, :] + pattern[..., None], 0.05, 0.95)


def relief(size: int = 128, seed: int = 0, **options) -> Scene:
    """Random smooth bumps (sum of Gaussians), heights up to about size/10 pixels."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    height = np.zeros((size, size))
    for _ in range(12):
        r0, c0 = rng.uniform(0, size, 2)
        width = rng.uniform(size / 20, size / 6)
        height += rng.uniform(-1, 1) * size / 12 * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / (2 * width ** 2))
    return from_height(height, _texture(size, rng), seed=seed, **options)


def tablet(size: int = 128, seed: int = 0, **options) -> Scene:
    """A flat slab with incised wedge-shaped marks, like cuneiform signs (depth about size/40 pixels)."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float64)
    height = np.zeros((size, size))
    for _ in range(18):
        r0, c0 = rng.uniform(size * 0.1, size * 0.9, 2)
        angle = rng.uniform(0, math.pi)
        along = (cols - c0) * math.cos(angle) + (rows - r0) * math.sin(angle)
        across = -(cols - c0) * math.sin(angle) + (rows - r0) * math.cos(angle)
        length = rng.uniform(size / 16, size / 6)
        wedge = np.clip(1 - np.abs(across) / (1.5 + 3 * np.clip(along / length, 0, 1)), 0, None) * (along > 0) * (along < length)
        height = np.minimum(height, -wedge * size / 40)
    albedo = np.full((size, size, 3), 0.6) * np.array([1.0, 0.85, 0.7])
    return from_height(height, albedo, seed=seed, **options)


def coin(size: int = 128, seed: int = 0, **options) -> Scene:
    """A raised disc with a rim and a low-relief motif, metallic-looking when given a specular lobe."""
    rng = np.random.default_rng(seed)
    coordinates = (np.arange(size) + 0.5) / size * 2 - 1
    x, y = np.meshgrid(coordinates, -coordinates)
    r = np.hypot(x, y)
    disc = np.clip((0.85 - r) * size / 4, 0, size / 30)
    rim = np.exp(-((r - 0.8) ** 2) / 0.001) * size / 60
    motif = size / 50 * np.exp(-((x - 0.1) ** 2 + (y + 0.05) ** 2) / 0.08) * (np.sin(8 * x + rng.uniform(0, 6)) + 1)
    height = disc + (rim + motif) * (r < 0.85)
    albedo = np.where((r < 0.85)[..., None], np.array([0.75, 0.6, 0.3]), np.array([0.2, 0.2, 0.22]))
    return from_height(height, albedo, seed=seed, **options)


SCENES = {"sphere": None, "relief": relief, "tablet": tablet, "coin": coin}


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
    return Scene(normals, albedo, height * size / 2, specular=specular, seed=seed)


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


SCENES["sphere"] = sphere
