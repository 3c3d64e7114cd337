"""DiLiGenT-style folders and classic photometric-stereo sets."""
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from scml.acquisition import open_acquisition, open_ps_set
from scml.errors import AcquisitionError
from scml.fit import fit_lambertian
from scml.metrics import angular_error

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def make_diligent(folder: Path, intensities=True):
    folder.mkdir()
    directions = np.array([[0, 0, 1], [0.5, 0, 0.866], [0, 0.5, 0.866], [-0.5, -0.1, 0.86]])
    names = []
    for i in range(4):
        pixels = np.full((4, 5, 3), 1000 * (i + 1), np.uint16)
        Image.fromarray(pixels[..., 0]).save(folder / f"{i:03d}.png")
        names.append(f"{i:03d}.png")
    (folder / "filenames.txt").write_text("\n".join(names) + "\n")
    np.savetxt(folder / "light_directions.txt", directions)
    if intensities:
        np.savetxt(folder / "light_intensities.txt", np.full((4, 3), 2.0))
    Image.fromarray(np.full((4, 5), 255, np.uint8)).save(folder / "mask.png")
    return folder


def test_diligent_folder_reads_lights_intensities_mask_and_16_bit_linear_images(tmp_path):
    acquisition = open_acquisition(make_diligent(tmp_path / "obj"))
    assert len(acquisition) == 4 and acquisition.signal == "linear"
    assert acquisition.mask.shape == (4, 5) and acquisition.mask.all()
    first = next(acquisition.iter_images())
    assert first[0, 0, 0] == pytest.approx(1000 / 65535 / 2.0, rel=1e-6)  # divided by the light's intensity
    np.testing.assert_allclose(np.linalg.norm(acquisition.directions, axis=1), 1)


def test_diligent_count_mismatch_is_an_error(tmp_path):
    folder = make_diligent(tmp_path / "obj")
    (folder / "filenames.txt").write_text("000.png\n")
    with pytest.raises(AcquisitionError, match="1 file names but 4 light directions"):
        open_acquisition(folder)


def test_missing_acquisition_path_is_an_error(tmp_path):
    with pytest.raises(AcquisitionError, match="no such file"):
        open_acquisition(tmp_path / "nothing")


@pytest.mark.realdata
def test_classic_ps_set_convention_on_the_matte_ball():
    folder = DATA / "psm" / "psmImages"
    if not folder.exists():
        pytest.skip(f"classic PS data not present at {folder} (see ../shared/data/MANIFEST.md)")
    acquisition = open_ps_set(folder / "gray.txt", folder / "lights.txt")
    assert acquisition.signal == "linear" and len(acquisition) == 12 and acquisition.mask is not None
    rows, cols = np.nonzero(acquisition.mask)
    cx, cy = (cols.max() + cols.min() + 1) / 2, (rows.max() + rows.min() + 1) / 2
    radius = (cols.max() - cols.min() + rows.max() - rows.min() + 2) / 4
    h, w = acquisition.mask.shape
    x, y = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    nx, ny = (x - cx) / radius, -(y - cy) / radius  # +y is up in the view frame
    truth = np.stack([nx, ny, np.sqrt(np.clip(1 - nx ** 2 - ny ** 2, 0, None))], -1)
    inner = acquisition.mask & (nx ** 2 + ny ** 2 < 0.8)
    normals = fit_lambertian(acquisition, "robust").normals()
    error = angular_error(normals, truth, inner)
    flipped = angular_error(normals * np.array([1, -1, 1]), truth, inner)
    assert error < 6.0 and flipped > 30.0
