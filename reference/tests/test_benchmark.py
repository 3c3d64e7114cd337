"""``scml bench`` end to end on a tiny configuration; the failure-mode study degrades gracefully."""
import json

import numpy as np

from scml.benchmark import pareto, run, ssim


def test_a_tiny_benchmark_writes_results_and_charts(tmp_path):
    results = run(tmp_path, quick=True, size=24, failure_size=24, real_data=False)
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["machine"]["python"] and saved["date"]
    methods = {r["method"] for r in saved["methods"]}
    assert {"ptm", "ptm-lrgb", "hsh1", "hsh2", "hsh3", "ps-ls", "ps-robust", "rbf18-s0.6"} <= methods
    for row in saved["methods"]:
        assert np.isfinite(row["psnr"]) and 0 < row["ssim"] <= 1 and row["fit_seconds"] >= 0
        assert row["bytes_per_pixel_png8"] > 0 and row["relight_seconds_per_mp"] > 0
        assert row["encode_peak_bytes"] >= row["fit_peak_bytes"] > 0
        if not row["method"].startswith("ps"):
            # Every plane option is decoded from its file and scored: 16-bit planes keep the fitted accuracy.
            assert abs(row["psnr_from_png16_file"] - row["psnr"]) < 0.1
            assert row["bytes_per_pixel_png16"] > row["bytes_per_pixel_png8"]
            assert np.isfinite(row["psnr_from_jpeg90_file"]) and row["psnr_from_jpeg90_file"] <= row["psnr_from_png16_file"] + 0.5
    for name in ("psnr-vs-time", "psnr-vs-size", "normal-error", "failure-modes", "failure-modes-normals"):
        for suffix in ("png", "svg"):
            assert (tmp_path / f"{name}.{suffix}").stat().st_size > 1000
    # Graceful degradation: finite output everywhere, refusals and warnings where the layout cannot support a model.
    modes = saved["failure_modes"]
    assert all(r.get("finite", True) for r in modes)
    refused = [r for r in modes if "refused" in r]
    assert any(r["method"] == "hsh3" and r["study"] == "light count" and "needs at least 16 lights" in r["refused"] for r in refused)
    assert any(r["method"] == "hsh3" and r["study"] == "layout" and r.get("warnings", 0) > 0 for r in modes)
    assert results["charts"]


def test_pareto_front_and_ssim():
    assert pareto([(1, 10), (2, 12), (3, 11), (0.5, 5)]) == [0, 1, 3]
    image = np.random.default_rng(0).random((16, 16, 3))
    assert ssim(image, image) == 1.0
    assert ssim(image, np.clip(image + 0.2, 0, 1)) < 1.0


def test_a_redrawn_chart_is_byte_identical(tmp_path):
    """Charts are committed: drawing the same data twice must not differ (matplotlib's SVG ids are random unless salted)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scml.benchmark import _save
    drawn = []
    for attempt in range(2):
        figure, axis = plt.subplots()
        axis.plot([0, 1], [1, 0])
        axis.set_xlim(0, 0.5)  # clipped lines give the SVG clip paths whose ids were random
        folder = tmp_path / str(attempt)
        folder.mkdir()
        drawn.append([path.read_bytes() for path in _save(figure, folder, "chart")])
    assert drawn[0][1] == drawn[1][1]
