"""``scml demo`` runs end to end and prints the table."""
from scml.cli import main


def test_demo_prints_a_row_per_model(capsys):
    assert main(["demo", "--size", "32"]) == 0
    out = capsys.readouterr().out
    for name in ("PTM RGB", "PTM LRGB", "HSH order 1", "HSH order 2", "HSH order 3", "PS least squares", "PS robust"):
        assert name in out
    assert "held-out PSNR" in out
