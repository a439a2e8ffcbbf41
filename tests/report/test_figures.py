"""Figures from made-up data (no SUMO) and the self-contained report."""

import base64

import numpy as np
import pandas as pd
import pytest

from cosim.driver.params import DriverParams
from cosim.metrics import HeadwayHistogram
from cosim.report import figures as F
from cosim.report.report import Section, _md_to_html, write_report

PNG = b"\x89PNG\r\n\x1a\n"


def _trace() -> pd.DataFrame:
    t = np.arange(0, 30, 0.1)
    parts = []
    for mode in ("dil", "cfm"):
        speed = 15 + np.sin(t / 3)
        parts.append(pd.DataFrame({
            "time": t, "speed": speed, "accel": np.gradient(speed, t),
            "pedal": np.clip(np.cos(t / 3), -1, 1) if mode == "dil" else np.nan,
            "state": np.where(t < 10, 0, np.where(t < 25, 1, 2)) if mode == "dil" else np.nan,
            "leader_speed": 15.0, "mode": mode, "class": "normal"}))
    return pd.concat(parts, ignore_index=True)


def test_kinematic_response_from_a_dataframe(tmp_path):
    p = F.kinematic_response(_trace(), tmp_path / "k" / "kin.png")
    assert p.read_bytes()[:8] == PNG
    # without the optional columns too
    tr = _trace()[["time", "speed", "accel", "pedal", "mode"]]
    assert F.kinematic_response(tr, tmp_path / "k2.png").is_file()


def test_figures_with_data(tmp_path):
    rng = np.random.default_rng(0)
    h = HeadwayHistogram()
    h.add(rng.gamma(9, 0.3, 3000), rng.integers(0, 3, 3000))
    w = pd.DataFrame({"algorithm": np.repeat(["camp", "nhtsa-early"], 50),
                      "ttc_v2v": rng.uniform(0.5, 8, 100), "thw_v2v": rng.uniform(0.3, 3, 100)})
    causes = pd.DataFrame({"algorithm": ["none", "camp"], "distraction_mean": [2.0, 1.0],
                           "distraction_ci_low": [1.0, np.nan],
                           "distraction_ci_high": [3.0, np.nan],
                           "pile-up_mean": [0.5, 0.0], "pile-up_ci_low": [0.0, 0.0],
                           "pile-up_ci_high": [1.0, 0.0]})
    files = [
        F.headway_density({"none": h, "camp": None}, tmp_path / "h.png"),
        F.warning_ecdf(w, "ttc_v2v", tmp_path / "ttc.png", "TTC at warning"),
        F.fuzzy_membership(DriverParams(), tmp_path / "mf.png"),
        F.control_curves(DriverParams(), tmp_path / "cc.png"),
        F.collision_causes(causes, tmp_path / "causes.png"),
        F.headway_vs_reference({"dil": h}, rng.gamma(9, 0.2, 500), tmp_path / "ref.png"),
    ]
    for f in files:
        assert f.read_bytes()[:8] == PNG


@pytest.mark.parametrize("empty", [pd.DataFrame(), None])
def test_figures_without_data_still_write(tmp_path, empty):
    assert F.warning_ecdf(empty, "ttc_v2v", tmp_path / "a.png", "TTC").is_file()
    assert F.kinematic_response(empty, tmp_path / "b.png").is_file()
    assert F.collision_causes(empty, tmp_path / "c.png").is_file()
    assert F.headway_density({}, tmp_path / "d.png").is_file()
    assert F.headway_vs_reference({"x": None}, None, tmp_path / "e.png").is_file()


def test_report_is_self_contained(tmp_path):
    png = F.control_curves(DriverParams(), tmp_path / "figs" / "cc.png")
    text = "### FCW: camp\n\n| class | collisions |\n|---|---|\n| normal | 1.00 ± 0.50 |\n\nplain <b>"
    path = write_report(tmp_path / "rep", "A & B", [Section("One", text, [png])], {"seed": 1})
    html = path.read_text()
    assert html.startswith("<!DOCTYPE html>")
    b64 = html.split("data:image/png;base64,")[1].split('"')[0]
    assert base64.b64decode(b64) == png.read_bytes()
    assert "<td>1.00 ± 0.50</td>" in html
    assert "<h3>FCW: camp</h3>" in html
    assert "plain &lt;b&gt;" in html
    assert "A &amp; B" in html
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "](../figs/cc.png)" in md


def test_markdown_subset():
    assert _md_to_html("```\na|b\n```") == "<pre>a|b</pre>"
    assert "<th>x</th>" in _md_to_html("| x | y |\n|---|---|\n| 1 | 2 |")
