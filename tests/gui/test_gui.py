"""sumo-gui under Xvfb: the screenshot is a picture of the ring, the GUI run equals the libsumo
run, and no display gives a clear error."""

from __future__ import annotations

import os
import shutil
import zlib

import numpy as np
import pandas as pd
import pytest

from cosim.engine import Engine
from cosim.gui import COLOURS, DisplayError, GuiEngine, GuiOptions, display
from cosim.gui.cli import add_parsers
from cosim.scenario import load_scenario

T = 60.0
HAVE_X = bool(os.environ.get("DISPLAY")) or shutil.which("Xvfb") is not None
needs_x = pytest.mark.skipif(not HAVE_X and not os.environ.get("CI"),
                             reason="no $DISPLAY and no Xvfb (make install puts Xvfb in)")


def read_png(path) -> np.ndarray:
    """(h, w, channels) uint8 of an 8-bit RGB/RGBA PNG (what sumo-gui writes), stdlib only."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, hdr = 8, b"", None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            hdr = body
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = int.from_bytes(hdr[:4], "big"), int.from_bytes(hdr[4:8], "big")
    depth, ctype = hdr[8], hdr[9]
    assert depth == 8 and ctype in (2, 6), (depth, ctype)
    ch = 3 if ctype == 2 else 4
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + w * ch)
    out = np.zeros((h, w * ch), np.int32)
    prev = np.zeros(w * ch, np.int32)
    for y in range(h):  # undo the PNG row filters
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        cur = np.zeros(w * ch, np.int32)
        for x in range(w * ch):
            a = cur[x - ch] if x >= ch else 0
            b = prev[x]
            c = prev[x - ch] if x >= ch else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + p) & 255
        out[y], prev = cur, cur
    return out.reshape(h, w, ch)[..., :3].astype(np.uint8)


def scenario():
    # Knipling warns and still lets crashes happen: the equality test below then covers
    # collisions, their aftermath and warnings alike. The old free-flow glance (December 2026)
    # keeps crashes frequent enough for 60 s; with the default glances there are none so early
    return load_scenario(overrides={"mode": "dil", "duration": T + 0.3,
                                    "fcw.algorithm": "knipling", "output.progress": False,
                                    "driver.glance_model": "free_flow",
                                    "driver.glance_duration": "exponential"})


@pytest.fixture(scope="module")
def gui_run(tmp_path_factory):
    shot = tmp_path_factory.mktemp("gui") / "ring.png"
    eng = GuiEngine(scenario(), progress=False, options=GuiOptions(realtime=0.0),
                    screenshot=(T, shot))
    return eng, eng.run(), shot


@pytest.mark.gui
@needs_x
def test_snapshot_is_a_picture_of_the_ring(gui_run):
    eng, _, shot = gui_run
    assert eng.screenshot_done == shot.resolve() and shot.stat().st_size > 5000
    img = read_png(shot)
    h, w, _ = img.shape
    assert (w, h) == (900, 900) or min(w, h) >= 400  # the view inside the 900 x 900 window
    grey = img.mean(axis=2)
    assert grey.std() > 20, "blank image"
    dark = grey < 80  # the road
    # the ring: dark pixels on a circle around the centre, none in the middle
    ys, xs = np.nonzero(dark)
    r = np.hypot(xs - w / 2, ys - h / 2)
    ring = r > 0.3 * min(w, h)
    assert ring.mean() > 0.9 and dark.mean() > 0.01
    c = img[h // 2 - 50:h // 2 + 50, w // 2 - 50:w // 2 + 50]
    assert (c.mean(axis=2) > 200).all(), "the ring's inside is background"
    # vehicles drawn in their colours (at least two driver-class colours visible)
    seen = [k for k, rgb in COLOURS.items()
            if (np.abs(img.astype(int) - np.array(rgb[:3])).sum(axis=2) < 60).sum() > 20]
    assert len({"aggressive", "normal", "conservative"} & set(seen)) >= 2, seen
    assert eng.color_calls >= eng.pop.n


@pytest.mark.gui
@needs_x
def test_gui_run_equals_libsumo_run(gui_run):
    _, g, _ = gui_run
    ref = Engine(scenario(), progress=False).run()
    assert len(ref.collisions) > 0 and len(ref.warnings) > 0
    pd.testing.assert_frame_equal(ref.collisions, g.collisions)
    pd.testing.assert_frame_equal(ref.warnings, g.warnings)
    pd.testing.assert_frame_equal(ref.vehicles, g.vehicles)
    skip = {"wall_time_s", "real_time_factor"}
    assert {k: v for k, v in ref.summary.items() if k not in skip} == \
        {k: v for k, v in g.summary.items() if k not in skip}
    assert g.summary["warnings"] > 0  # the comparison covers FCW, not only free driving


def test_no_display_and_no_xvfb_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(DisplayError, match=r"no display.*DISPLAY.*Xvfb"), display(allow_xvfb=False):
        pass
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(DisplayError, match="no Xvfb on PATH"), display():
        pass
    # the engine fails before starting SUMO, with the same error
    eng = GuiEngine(scenario(), progress=False, options=GuiOptions(allow_xvfb=False))
    with pytest.raises(DisplayError):
        eng.run()


def test_cli_no_display_exit_code(monkeypatch, capsys, tmp_path):
    import argparse

    from cosim.cli.app import build_parser

    monkeypatch.delenv("DISPLAY", raising=False)
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if "snapshot" not in sub.choices:
        add_parsers(sub)
    args = parser.parse_args(["snapshot", "--at", "1", "--out", str(tmp_path / "x.png"),
                              "--vehicles", "10", "--no-xvfb"])
    assert args.func(args) == 2
    assert "no display" in capsys.readouterr().err
    args = parser.parse_args(["run", "--gui", "--realtime", "0", "--no-xvfb", "--duration", "1",
                              "--out", str(tmp_path / "r")])
    assert args.func(args) == 2


def test_colour_priority():
    eng = GuiEngine(scenario(), progress=False)
    n = eng.pop.n
    code = eng.colour_codes()
    assert np.array_equal(code, eng.pop.cls)  # nobody distracted, warned or wrecked yet
    eng.driver.distracted[0] = True
    eng.driver.distracted[1] = eng.driver.emergency[1] = True
    eng._warned_at[2] = eng.t
    eng.driver.emergency[2] = True
    eng.bridge.state.wrecked[3] = True
    eng._warned_at[3] = eng.t
    code = eng.colour_codes()
    assert code[:4].tolist() == [3, 4, 5, 6]
    eng.t += 2.0  # the warning flash is over
    assert eng.colour_codes()[2] == 4 and n > 4


def test_options_validated():
    from cosim.config import ConfigError

    with pytest.raises(ConfigError, match="realtime"):
        GuiOptions(realtime=-1)
    with pytest.raises(ConfigError, match="window"):
        GuiOptions(window=(10, 10))
