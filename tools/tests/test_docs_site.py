"""The documentation site builds with ``mkdocs build --strict``."""
# Never add --quiet to mkdocs build: it hides the warnings that --strict turns into failures.
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def mkdocs_command():
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent)) or shutil.which("mkdocs")
    assert mkdocs, "mkdocs is not installed in this environment (make test installs it)"
    return mkdocs


def test_mkdocs_build_strict(tmp_path):
    result = subprocess.run([mkdocs_command(), "build", "--strict", "--site-dir", str(tmp_path / "site")],
                            cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "site" / "reference" / "model.hsh.html").is_file()
    spec_page = (tmp_path / "site" / "spec" / "EXT_scml" / "index.html").read_text(encoding="utf-8")
    assert "SCML-HSH-2" in spec_page
    assert "SCML-HSH-2" in (tmp_path / "site" / "requirements.html").read_text(encoding="utf-8")


def test_strict_build_fails_on_a_broken_link(tmp_path):
    project = tmp_path / "project"
    shutil.copytree(ROOT / "docs", project / "docs")
    (project / "spec").mkdir()
    shutil.copytree(ROOT / "spec" / "EXT_scml", project / "spec" / "EXT_scml")
    shutil.copytree(ROOT / "schemas", project / "schemas")
    shutil.copy(ROOT / "mkdocs.yml", project / "mkdocs.yml")
    (project / "docs" / "getting-started.md").write_text("[missing](nowhere.md)\n")
    result = subprocess.run([mkdocs_command(), "build", "--strict", "--site-dir", str(tmp_path / "site")],
                            cwd=project, capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
