"""docs/check_offline.py --render: pages opened in headless Chromium, every image shown, or the check fails."""

import importlib.util
import shutil
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from adaptive_of.sim.plotkit import png_bytes

CHECK = Path(__file__).resolve().parents[1] / "docs" / "check_offline.py"
pytestmark = pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed (.ci/run does)")


def _check():
    spec = importlib.util.spec_from_file_location("check_offline", CHECK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_page_renders_with_its_images_and_a_broken_one_fails(tmp_path, capsys):
    fig = Figure(figsize=(2, 1))
    fig.subplots().plot([0, 1], [0, 1])
    (tmp_path / "figure.png").write_bytes(png_bytes(fig, dpi=50))
    (tmp_path / "good.html").write_text('<html><body><img src="figure.png"></body></html>')
    (tmp_path / "bad.html").write_text('<html><body><img src="figure.png"><img src="missing.png"></body></html>')
    check = _check()
    assert check.main(["check_offline", str(tmp_path), "--render", "good.html"]) == 0
    out = capsys.readouterr().out
    assert "rendered good.html: 1 of 1 images shown" in out
    assert (tmp_path / "_render" / "good.html.png").read_bytes().startswith(b"\x89PNG")
    assert check.main(["check_offline", str(tmp_path), "--render", "bad.html"]) == 1
    assert "bad.html: <img> missing.png did not load" in capsys.readouterr().out
