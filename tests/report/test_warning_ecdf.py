"""The TTC-at-warning ECDF (issue 14 item 7): drawn on the range where warnings are issued,
the share beyond stated, the 90th percentiles marked (made-up data, no SUMO)."""

import numpy as np
import pandas as pd

from cosim.report import figures as F

PNG = b"\x89PNG\r\n\x1a\n"


def _warnings(rng):
    # most warnings at a few seconds, a tail of near-stationary closings up to 2e6 s (as the
    # non-closing limit gives), some without a finite TTC
    camp = np.concatenate([rng.uniform(0.5, 8.0, 180), rng.uniform(25, 2e6, 20), [np.inf] * 5])
    nh = rng.uniform(1.0, 4.0, 100)
    return pd.DataFrame({"algorithm": ["camp"] * camp.size + ["nhtsa"] * nh.size,
                         "ttc_v2v": np.concatenate([camp, nh])})


def _axes():
    fig = F._figure()
    return fig, fig.subplots()


def test_ttc_ecdf_spans_the_warning_range_and_states_the_share_beyond(tmp_path):
    w = _warnings(np.random.default_rng(3))
    fig, ax = _axes()
    assert F.draw_warning_ecdf(ax, w, "ttc_v2v", "TTC at warning") == 2
    assert ax.get_xlim() == (0.0, 20.0)  # not 0 .. 2e6 s
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    camp = next(t for t in texts if t.startswith("camp"))
    # 20 of the 200 finite values lie beyond 20 s: 10.0 %; the 5 infinite ones are counted
    assert "10.0 % > 20 s" in camp and "5 not finite" in camp and "n=200" in camp
    nh = next(t for t in texts if t.startswith("nhtsa"))
    assert "0.0 % > 20 s" in nh
    # the drawn steps end at the axis end, nothing is drawn beyond it
    for line in ax.get_lines():
        assert np.nanmax(line.get_xdata()) <= 20.0 + 1e-9
    # each P90 marked where the ECDF crosses 0.9 (a dotted line from 0.9 down to the axis)
    p90 = float(np.percentile(w.loc[w.algorithm == "nhtsa", "ttc_v2v"], 90))
    assert f"P90 {p90:.2f} s" in nh
    marks = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert any(np.allclose(ln.get_xdata(), [p90, p90]) and np.allclose(ln.get_ydata(), [0, 0.9])
               for ln in marks)
    assert F.warning_ecdf(w, "ttc_v2v", tmp_path / "ttc.png", "TTC").read_bytes()[:8] == PNG


def test_p90_beyond_the_range_is_an_arrow_at_the_edge():
    # 30 % of the warnings beyond 20 s: the P90 is off the axis
    x = np.concatenate([np.linspace(1, 10, 70), np.linspace(30, 100, 30)])
    fig, ax = _axes()
    F.draw_warning_ecdf(ax, pd.DataFrame({"algorithm": "a", "ttc_v2v": x}), "ttc_v2v", "TTC")
    assert not [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    arrows = [c for c in ax.get_children() if type(c).__name__ == "Annotation"]
    assert len(arrows) == 1 and arrows[0].xy == (20.0, 0.9)
    assert "30.0 % > 20 s" in ax.get_legend().get_texts()[0].get_text()


def test_headway_ecdf_keeps_the_data_range_and_xmax_can_be_given():
    w = pd.DataFrame({"algorithm": "a", "thw_v2v": np.linspace(0.2, 3.0, 50),
                      "ttc_v2v": np.linspace(1, 50, 50)})
    fig, ax = _axes()
    F.draw_warning_ecdf(ax, w, "thw_v2v", "headway")
    assert ax.get_xlim()[1] < 4.0
    assert "%" not in ax.get_legend().get_texts()[0].get_text()
    fig, ax = _axes()
    F.draw_warning_ecdf(ax, w, "ttc_v2v", "TTC", xmax=10.0)
    assert ax.get_xlim() == (0.0, 10.0)
