"""Maps derived from an imported model: normal (the model's own method), ambient and albedo.

Legacy files seldom carry normals or albedo; deriving them on import lets
every imported file use the photometric-stereo viewing styles too.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..bases import linear_to_srgb, srgb_to_linear_table
from ..gltf.encode import MapData
from ..models import BilinearModel, HSHModel, PTMModel, RBFModel

NORMAL_METHODS = {PTMModel: "ptmMaximum", HSHModel: "hshThreeLight", RBFModel: "rbfPhotometricStereo",
                  BilinearModel: "rbfPhotometricStereo"}
ROW_BLOCK = 256


def virtual_lights() -> np.ndarray:
    """17 unit directions: the zenith and two rings of 8 at 30° and 60° elevation (azimuths offset by 22.5°)."""
    lights = [[0.0, 0.0, 1.0]]
    for elevation, start in ((math.radians(30), 0.0), (math.radians(60), math.pi / 8)):
        for k in range(8):
            azimuth = start + k * math.pi / 4
            lights.append([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                           math.sin(elevation)])
    return np.array(lights)


def _rows(model, start: int, stop: int):
    """The model restricted to image rows start:stop (the coefficients are a view, not a copy)."""
    return replace(model, coefficients=model.coefficients[start:stop])


def ambient_and_albedo(model, lights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(ambient in display values, linear albedo), both H×W×C in [0, 1] (C = 1 for a grey PTM, else 3).

    Ambient: the lz-weighted mean of the model's output over ``lights``
    (method ``lightAverage``).  Albedo: least-squares photometric stereo on
    the model's linearised outputs at the same lights, ρ_c = |G⁻¹ Σ_i l_i I_ic|
    (method ``photometricStereo``).  Rows are processed in blocks so that
    memory stays at a few images.
    """
    lights = virtual_lights() if lights is None else lights
    weights = lights[:, 2] / lights[:, 2].sum()
    inverse_gram = np.linalg.inv(lights.T @ lights).astype(np.float32)
    height, width = model.coefficients.shape[:2]
    channels = model.coefficients.shape[2] if model.coefficients.ndim == 4 else 3
    ambient = np.empty((height, width, channels), np.float32)
    albedo = np.empty((height, width, channels), np.float32)
    for start in range(0, height, ROW_BLOCK):
        part = _rows(model, start, min(start + ROW_BLOCK, height))
        mean = 0.0
        moments = 0.0
        for light, weight in zip(lights, weights):
            values = part.relight(light).astype(np.float32)
            mean = mean + weight * values
            linear = srgb_to_linear_table(values) if part.signal == "srgb" else values
            moments = moments + linear[..., None, :] * light.astype(np.float32)[:, None]  # rows×W×3(xyz)×3(channel)
        ambient[start:start + len(mean)] = mean if part.signal == "srgb" else linear_to_srgb(np.clip(mean, 0, 1))
        scaled = np.einsum("ij,hwjc->hwic", inverse_gram, moments)
        albedo[start:start + len(mean)] = np.linalg.norm(scaled, axis=2)
    return np.clip(ambient, 0, 1), np.clip(albedo, 0, 1)


def derived_maps(model, processing: int) -> list[MapData]:
    """Normal, albedo and ambient maps of ``model``, each citing processing step ``processing``."""
    ambient, albedo = ambient_and_albedo(model)
    method = NORMAL_METHODS[type(model)]
    return [MapData("normal", method, model.normals(), processing=processing),
            MapData("albedo", "photometricStereo", albedo, processing=processing),
            MapData("ambient", "lightAverage", ambient, processing=processing)]


def derivation_step(model) -> dict:
    """Parameters of the derivation, for the processing step that the maps cite."""
    return {"normal": NORMAL_METHODS[type(model)],
            "albedo": "least-squares photometric stereo on the model's linearised output at 17 virtual lights "
                      "(zenith, 8 at 30°, 8 at 60° elevation)",
            "ambient": "lz-weighted mean of the model's output at the same 17 lights"}

