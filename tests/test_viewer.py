"""The HTML viewer: the page checked in a real headless browser (Chromium), and its data."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from cli import main

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(b)), None)
needs_browser = pytest.mark.skipif(
    BROWSER is None and not os.environ.get("FLEET_REQUIRE_BROWSER"),
    reason="no Chromium (apt-get install chromium; .ci/run installs it and requires it)")


def _probe(page, tmp_path):
    """What the page's self-test reports after it ran in headless Chromium."""
    assert BROWSER is not None, "FLEET_REQUIRE_BROWSER is set but no Chromium is installed"
    got = subprocess.run(
        [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
         f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", f"file://{page}#selftest"],
        capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="probe">([^<]*)</pre>', got.stdout)
    assert m, f"the page wrote no probe (exit {got.returncode}): {got.stderr[-500:]}"
    return json.loads(html.unescape(m.group(1)))


def _red(px):
    return px[0] > 180 and px[1] < 80 and px[2] < 80


@needs_browser
def test_the_case_study_viewer_in_a_browser(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--no-animation", "--out", str(out)]) == 0
    p = _probe(out / "viewer.html", tmp_path)
    assert p["robots"] == 30 and p["frames"] > 100
    assert p["mid"]["slider"] == p["mid"]["frame"] and p["mid"]["shown"]["robots"] > 0
    assert p["moved"] > 0  # moving the slider on moves robots
    (box,) = p["boxes"]  # the box on cell 54 at t = 60, drawn from then on and not before
    assert box["cell"] == 54 and box["fell"] == 60
    assert box["before"]["time"] < 60 <= box["after"]["time"]
    assert not _red(box["before"]["pixel"]) and _red(box["after"]["pixel"])
    assert 54 not in p["first"]["boxes"]


@needs_browser
def test_a_failed_robot_is_marked(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "robot_failure", "--no-animation", "--out", str(out)]) == 0
    p = _probe(out / "viewer.html", tmp_path)
    (fail,) = p["failures"]
    assert fail["robot"] == 3 and "centre" in fail and _red(fail["centre"])  # the red cross


def test_the_page_embeds_bounded_safe_data(monkeypatch):
    import analysis.viewer as v
    from fleet.models.layout import parse_ascii

    lay = parse_ascii(["...", "..."])
    times = np.arange(1000, dtype=float)
    pos = np.zeros((1000, 3, 2))
    pos[:, 1] = np.nan
    monkeypatch.setattr(v, "MAX_VALUES", 600)
    page = v.viewer_html(lay, times, pos, [1, 2, 3], title="</script><b>x</b>",
                         boxes=[{"cell": 2, "fell": 5.0}], failures=[{"robot": 1, "time": 3}])
    assert "</script><b>" not in page and "&lt;/script&gt;" in page
    data = json.loads(re.search(r'id="data">(.*?)</script>', page, re.S).group(1))
    assert len(data["frames"]) * 3 * 2 <= 600 and data["times"][0] == 0 and data["times"][-1] == 999
    assert data["frames"][0][2] is None  # robot 2 off the grid
    assert data["boxes"] == [{"cell": 2, "fell": 5.0, "cleared": None}]

