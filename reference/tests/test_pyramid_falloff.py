"""``--light-falloff plane`` in a pyramid encode: the falloff planes, estimated from the pre-pass's stack, are divided
out of every band before robust photometric stereo, as the flat encode divides them out of the whole view."""
import json
from dataclasses import replace

import numpy as np
import pytest

from scml.acquisition import ArrayAcquisition
from scml.errors import ScmlError
from scml.gltf.decode import read_view
from scml.metrics import angular_error
from scml.pipeline import encode_acquisition
from scml.pyramid import PyramidOptions
from scml.pyramid.stream import MiB, bytes_per_pixel, fixed_bytes

from test_light_falloff import near_light_stack


def normals_of(path, level=None):
    view = read_view(path, 0, level).views[0]
    return next(m for m in view.maps if m.semantic == "normal").values


def test_a_pyramid_encode_divides_the_falloff_out_like_the_flat_encode(tmp_path, monkeypatch):
    size = 128
    scene, directions, images, truth = near_light_stack(size=size)
    acquisition = ArrayAcquisition(directions, images, "linear")
    # a budget of about 40 rows a band, so that the gains of several bands are placed by their top row
    sizing = PyramidOptions("always", tile_size=40, overlap=1)
    reserve = fixed_bytes(len(directions), size, 3, 4, sizing)
    per_pixel = bytes_per_pixel(len(directions), 3, 4, 3 * 3 + 9)
    # the budget bounds the whole process: counting none of it as held, the budget sizes the band alone
    monkeypatch.setattr("scml.pyramid.stream.resident_bytes", lambda: 0)
    options = replace(sizing, budget_mib=-(-(reserve + 40 * size * per_pixel) // MiB))
    encode_acquisition(acquisition, tmp_path / "plain.gltf", ["ps"], maps=("normal", "albedo"), pyramid=options)
    report = encode_acquisition(acquisition, tmp_path / "tiled.gltf", ["ps"], maps=("normal", "albedo"),
                                pyramid=options, light_falloff="plane")
    assert report.pyramid["bandRows"] < size // 2  # several bands, each placed by its top row
    encode_acquisition(acquisition, tmp_path / "flat.gltf", ["ps"], maps=("normal", "albedo"),
                       pyramid=PyramidOptions("never"), light_falloff="plane")
    before = angular_error(normals_of(tmp_path / "plain.gltf", 7), scene.normals)
    after = angular_error(normals_of(tmp_path / "tiled.gltf", 7), scene.normals)
    flat = angular_error(normals_of(tmp_path / "flat.gltf"), scene.normals)
    assert before > 5.0 and after < before / 10 and after < flat + 0.5, (before, after, flat)
    document = json.loads((tmp_path / "tiled.gltf").read_text())
    step = next(s for s in document["extensions"]["EXT_scml"]["processing"] if s["operation"] == "fit")
    slopes = np.array(step["parameters"]["lightFalloff"]["slopes"])
    assert np.abs(slopes - (truth.slopes - truth.slopes.mean(axis=0))).max() < 0.05


def test_least_squares_ps_with_falloff_is_refused_in_a_pyramid_encode(tmp_path):
    _, directions, images, _ = near_light_stack(size=32)
    with pytest.raises(ScmlError, match="ps-ls"):
        encode_acquisition(ArrayAcquisition(directions, images, "linear"), tmp_path / "x.gltf", ["ps-ls"],
                           maps=("normal", "albedo"), pyramid=PyramidOptions("always", tile_size=16), light_falloff="plane")
    assert not list(tmp_path.iterdir())
