"""bench/realrti.py: the held-out split, the 8-bit comparison and the summaries; one small real run."""
import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "realrti.py"
spec = importlib.util.spec_from_file_location("realrti", SCRIPT)
realrti = importlib.util.module_from_spec(spec)
spec.loader.exec_module(realrti)


def test_display_values_are_compared_at_8_bit_levels():
    values = np.array([-0.2, 0.0, 0.5, 1.0 / 255 * 0.49, 1.3])
    np.testing.assert_allclose(realrti.to_8bit(values), [0.0, 0.0, 128 / 255, 0.0, 1.0])


def test_summary_compares_sizes_fairly():
    rows = [{"setting": "hsh2", "psnr": 36.0, "coefficients_per_pixel": 27},
            {"setting": "hsh3", "psnr": 40.0, "coefficients_per_pixel": 48},
            {"setting": "rbf27", "psnr": 33.0, "coefficients_per_pixel": 27},
            {"setting": "auto", "psnr": 35.0, "coefficients_per_pixel": 27}]
    summary = realrti.summarise("item1", rows)
    # Relight's best on item1 is its 27-coefficient HSH: HSH3 is larger and does not count.
    assert summary["relight_best"] == {"model": "hsh", "psnr": 35.69, "coefficients_per_pixel": 27}
    assert summary["ours_best_no_larger"]["setting"] == "hsh2"
    assert summary["ours_best_no_larger"]["margin_db"] == pytest.approx(36.0 - 35.69)
    assert summary["rbf27_minus_relight_rbf27_db"] == pytest.approx(33.0 - 33.85)
    assert summary["auto_vs_best_no_larger"] == {"best": "hsh2", "gap_db": pytest.approx(-1.0)}


def test_absent_data_skips_with_a_message(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(realrti, "DATA", tmp_path / "nowhere")
    assert realrti.main(["--out", str(tmp_path)]) == 0
    assert "skipped: the RealRTI data is absent" in capsys.readouterr().err
    assert not (tmp_path / "realrti.json").exists()


def test_an_unknown_setting_is_a_clear_error(tmp_path, capsys):
    if not realrti.DATA.is_dir():
        pytest.skip(f"RealRTI data absent ({realrti.DATA})")
    assert realrti.main(["--settings", "nerf", "--out", str(tmp_path)]) == 2
    assert "unknown setting 'nerf'" in capsys.readouterr().err


@pytest.mark.realdata
def test_one_item_measures_like_relight_at_equal_model(tmp_path):
    if not (realrti.DATA / "item2").is_dir():
        pytest.skip(f"RealRTI data absent ({realrti.DATA})")
    assert realrti.main(["--items", "item2", "--settings", "hsh2,rbf27", "--out", str(tmp_path)]) == 0
    saved = json.loads((tmp_path / "realrti.json").read_text())
    entry = saved["items"]["item2"]
    lights = entry["held_out_lights"] + entry["fit_lights"]
    assert entry["held_out_lights"] == sum(1 for i in range(lights) if i % 6 == 3) > 0
    rows = {r["setting"]: r for r in entry["rows"]}
    # The same 9-term HSH as Relight's, on the same split and 8-bit comparison, must score what Relight's does.
    assert rows["hsh2"]["psnr"] == pytest.approx(realrti.RELIGHT_PSNR["item2"]["hsh"], abs=0.5)
    assert rows["hsh2"]["coefficients_per_pixel"] == 27 and rows["rbf27"]["coefficients_per_pixel"] == 27
    # Issue 21: our 27-component RBF no worse than Relight's, and here better than Relight's best model of its size.
    assert rows["rbf27"]["psnr"] > realrti.RELIGHT_PSNR["item2"]["rbf27"]
    assert rows["rbf27"]["psnr"] > max(realrti.RELIGHT_PSNR["item2"].values())
    assert rows["rbf27"]["fit_record"]["basisSmoothing"]["fitSpace"] in ("srgb", "linear")
    assert all(0 < r["ssim"] <= 1 and r["bytes_per_pixel"] > 0 for r in rows.values())
    for suffix in ("png", "svg"):
        assert (tmp_path / f"realrti.{suffix}").stat().st_size > 1000


@pytest.mark.realdata
def test_item2_bilinear_beats_relights_best_by_a_decibel(tmp_path):
    # Issue 21's acceptance on its closest item: Relight's best there is its 27-coefficient HSH (37.14 dB);
    # rbf27 reached 38.05, the bilinear grid of the same smoothed basis must reach 38.14.
    if not (realrti.DATA / "item2").is_dir():
        message = f"RealRTI data absent ({realrti.DATA})"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    assert realrti.main(["--items", "item2", "--settings", "bln27", "--out", str(tmp_path)]) == 0
    entry = json.loads((tmp_path / "realrti.json").read_text())["items"]["item2"]
    summary = entry["summary"]
    assert summary["relight_best"]["model"] == "hsh" and summary["relight_best"]["coefficients_per_pixel"] == 27
    assert summary["ours_best_no_larger"]["setting"] == "bln27"
    assert summary["ours_best_no_larger"]["margin_db"] >= 1.0
