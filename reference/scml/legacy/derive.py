"""Maps derived from an imported model: normal (the model's own method), ambient and albedo.

Legacy files seldom carry normals or albedo; deriving them on import lets
every imported file use the photometric-stereo viewing styles too.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from ..bases import linear_to_srgb, srgb_to_linear_table
from ..gltf.encode import MapData
from ..models import BilinearModel, HSHModel, PTMModel, RBFModel

NORMAL_METHODS = {PTMModel: "ptmMaximum", HSHModel: "hshThreeLight", RBFModel: "rbfPhotometricStereo",
                  BilinearModel: "rbfPhotometricStereo"}
ROW_BLOCK = 64


def virtual_lights() -> np.ndarray:
    """9 unit directions: the zenith and a ring of 8 at 45° elevation (azimuths 0°, 45°, … 315°)."""
    lights = [[0.0, 0.0, 1.0]]
    elevation = math.radians(45)
    for k in range(8):
        azimuth = k * math.pi / 4
        lights.append([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                       math.sin(elevation)])
    return np.array(lights)


def _rows(model, start: int, stop: int):
    """The model restricted to image rows start:stop (the coefficients are a view, not a copy)."""
    return replace(model, coefficients=model.coefficients[start:stop])


def ambient_and_albedo(model, lights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ambient in display values, linear albedo, photometric-stereo normals): H×W×C, H×W×C in [0, 1], H×W×3.

    Ambient: the lz-weighted mean of the model's output over ``lights``
    (method ``lightAverage``).  Albedo: least-squares photometric stereo on
    the model's linearised outputs at the same lights, ρ_c = |G⁻¹ Σ_i l_i I_ic|
    (method ``photometricStereo``); the normals are the direction of Σ_c G⁻¹ Σ_i l_i I_ic.  Blocks of rows run on all cores, so that
    memory stays at a few images per core.
    """
    lights = virtual_lights() if lights is None else lights
    weights = lights[:, 2] / lights[:, 2].sum()
    # One GEMM gives both: column 0 the ambient weights, columns 1-3 the least-squares operator G⁻¹ lᵢ.
    operator = np.concatenate([weights[:, None], lights @ np.linalg.inv(lights.T @ lights)], axis=1).astype(np.float32)
    height, width = model.coefficients.shape[:2]
    channels = model.coefficients.shape[2] if model.coefficients.ndim == 4 else 3
    ambient = np.empty((height, width, channels), np.float32)
    albedo = np.empty((height, width, channels), np.float32)
    normals = np.empty((height, width, 3), np.float32)

    def block(start: int) -> None:
        part = _rows(model, start, min(start + ROW_BLOCK, height))
        rows = part.coefficients.shape[0]
        stack = np.empty((len(lights), rows * width * channels), np.float32)
        linear = np.empty_like(stack) if part.signal == "srgb" else stack
        for i, light in enumerate(lights):
            stack[i] = part.relight(light).reshape(-1)
            if part.signal == "srgb":  # while the relit block is still in cache
                linear[i] = srgb_to_linear_table(stack[i])
        mean = (operator[:, :1].T @ stack).reshape(rows, width, channels)
        scaled = operator[:, 1:].T @ linear  # 3 × values: G⁻¹ Σ_i l_i I_i per pixel and channel
        ambient[start:start + rows] = mean if part.signal == "srgb" else linear_to_srgb(np.clip(mean, 0, 1))
        albedo[start:start + rows] = np.sqrt(np.einsum("ij,ij->j", scaled, scaled)).reshape(rows, width, channels)
        normals[start:start + rows] = scaled.reshape(3, rows, width, channels).sum(axis=-1).transpose(1, 2, 0)

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        list(pool.map(block, range(0, height, ROW_BLOCK)))
    np.clip(ambient, 0, 1, out=ambient)
    np.clip(albedo, 0, 1, out=albedo)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = np.where(length > 1e-12, normals / np.maximum(length, 1e-12), np.float32([0, 0, 1])).astype(np.float32)
    return ambient, albedo, normals


def derived_maps(model, processing: int) -> list[MapData]:
    """Normal, albedo and ambient maps of ``model``, each citing processing step ``processing``.

    PTM and HSH normals come from the model's closed forms; PCA models (RBF,
    bilinear) take the photometric-stereo normals of the same virtual-light pass
    that gives albedo and ambient.
    """
    closed_form = isinstance(model, (PTMModel, HSHModel))
    with ThreadPoolExecutor(max_workers=1) as pool:
        # numpy releases the GIL: the closed-form normals overlap the relightings
        closed = pool.submit(model.normals) if closed_form else None
        ambient, albedo, ps_normals = ambient_and_albedo(model)
        normals = closed.result() if closed_form else ps_normals
    return [MapData("normal", NORMAL_METHODS[type(model)], normals, processing=processing),
            MapData("albedo", "photometricStereo", albedo, processing=processing),
            MapData("ambient", "lightAverage", ambient, processing=processing)]


def derivation_step(model) -> dict:
    """Parameters of the derivation, for the processing step that the maps cite."""
    lights = "9 virtual lights (zenith and 8 at 45° elevation)"
    normal = NORMAL_METHODS[type(model)]
    if not isinstance(model, (PTMModel, HSHModel)):
        normal += f" (least-squares photometric stereo on the model's linearised output at the {lights})"
    return {"normal": normal,
            "albedo": f"least-squares photometric stereo on the model's linearised output at {lights}",
            "ambient": "lz-weighted mean of the model's output at the same 9 lights"}
