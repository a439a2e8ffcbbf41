"""sumo-gui on a cosim run: the engine over TraCI, paced to real time, vehicles coloured by state.

:class:`GuiEngine` is :class:`cosim.engine.Engine` with the bridge switched to TraCI and SUMO
started as ``sumo-gui``; everything else (seeds, models, the order of every SUMO call that moves
a vehicle) is the engine's own, so a GUI run gives the same results as a libsumo run. The only
extra calls are ``vehicle.setColor`` and ``gui.screenshot``, which change nothing in the
simulation.

Modelling choices (not in the spec):

- Colour of a vehicle, first match wins (RGBA, see :data:`COLOURS` and the README legend):
  wreck blocking the lane (red) > warned within the last :attr:`GuiOptions.warn_flash` s
  (yellow) > emergency braking (magenta) > distracted (cyan) > driver class (aggressive orange,
  normal blue, conservative green). cfm runs have no driver model: class colours, warnings and
  wrecks only.
- Colours are sent only when a vehicle's colour code changes (or it is a new SUMO vehicle), to
  keep TraCI traffic low; they are computed before each SUMO step from the state the engine left.
- Pacing: before step k the engine sleeps until ``wall0 + t_k / realtime``; ``realtime = 0``
  runs as fast as possible. Pacing never skips or repeats a step.
- Vehicles are drawn 3x their size (``vehicle_exaggeration``) so that the 2 km ring's cars
  are visible in a whole-network view.
- A screenshot requested at time T is taken of the state after the step that reaches T; SUMO
  writes it during the next step, and the run waits (up to 10 s) for the file before going on.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.config import check, check_range
from cosim.engine import Engine, Results
from cosim.gui.display import display
from cosim.scenario import Scenario

VIEW = "View #0"
"""sumo-gui's first (only) view"""

# colour codes, in priority order (higher wins)
CODE_NAMES = ("aggressive", "normal", "conservative", "distracted", "emergency", "warned", "wreck")
COLOURS: dict[str, tuple[int, int, int, int]] = {
    "aggressive": (255, 140, 0, 255),
    "normal": (30, 110, 255, 255),
    "conservative": (40, 170, 60, 255),
    "distracted": (0, 220, 240, 255),
    "emergency": (230, 0, 230, 255),
    "warned": (255, 225, 0, 255),
    "wreck": (220, 0, 0, 255),
}
DISTRACTED, EMERGENCY, WARNED, WRECK = 3, 4, 5, 6

GUI_SETTINGS = """<viewsettings>
    <scheme name="cosim">
        <background backgroundColor="white" showGrid="0"/>
        <vehicles vehicleMode="0" vehicleQuality="2" vehicle_exaggeration="{exaggeration}"
                  vehicle_minSize="1" vehicle_constantSize="0"/>
    </scheme>
    <delay value="0"/>
</viewsettings>
"""


@dataclass(frozen=True)
class GuiOptions:
    """How sumo-gui shows a run."""

    realtime: float = 1.0
    """x real time (simulated s per wall s); 0 = as fast as possible"""
    window: tuple[int, int] = (900, 900)
    """px, sumo-gui window width, height (screenshots are the view inside it)"""
    warn_flash: float = 1.0
    """s a vehicle stays yellow after it received a warning"""
    exaggeration: float = 3.0
    """drawn size / real size of vehicles"""
    allow_xvfb: bool = True
    """start a private Xvfb when $DISPLAY is unset"""

    def __post_init__(self) -> None:
        check_range("realtime", self.realtime, 0.0, 1e6)
        check(len(self.window) == 2 and min(self.window) >= 100, "window", self.window,
              "two sizes >= 100 px")
        check_range("warn_flash", self.warn_flash, 0.0, 60.0)
        check_range("exaggeration", self.exaggeration, 1.0, 100.0)


class GuiEngine(Engine):
    """:class:`~cosim.engine.Engine` shown live in sumo-gui (TraCI). Same arguments, plus
    ``options`` (:class:`GuiOptions`) and ``screenshot`` ((time s, file.png) or None)."""

    def __init__(self, scenario: Scenario, out_dir=None, progress=None, placement=None,
                 trace_rows=None, *, options: GuiOptions | None = None,
                 screenshot: tuple[float, str | Path] | None = None):
        super().__init__(scenario, out_dir, progress, placement, trace_rows)
        self.options = options or GuiOptions()
        self.screenshot_at = screenshot
        self.screenshot_done: Path | None = None
        n = self.pop.n
        self._code_sent = np.full(n, -1, np.int8)
        self._id_sent: list[str | None] = [None] * n
        self._warned_at = np.full(n, -np.inf)
        self.color_calls = 0
        self._shot_pending: Path | None = None
        bridge = self.bridge
        bridge.use_traci = True  # same API as libsumo; sumo-gui speaks only TraCI
        self._real_start = bridge.start
        self._real_step = bridge.step
        bridge.start = self._start_gui
        bridge.step = self._step_gui
        real_add = self.warnings.add

        def add(t, hosts, *args, **kwargs):  # note who was just warned (the colour flashes)
            self._warned_at[np.asarray(hosts, np.int64)] = t
            return real_add(t, hosts, *args, **kwargs)

        self.warnings.add = add

    # ------------------------------------------------------------------ start
    def run(self) -> Results:
        with display(self.options.allow_xvfb), tempfile.TemporaryDirectory(prefix="cosim-gui-") as d:
            self._gui_dir = Path(d)
            return super().run()

    def _start_gui(self, types, workdir, gui: bool = False) -> None:
        o = self.options
        settings = self._gui_dir / "view.xml"
        settings.write_text(GUI_SETTINGS.format(exaggeration=o.exaggeration))
        self.bridge.extra_args += [
            "--start", "--quit-on-end", "--delay", "0",
            "--window-size", f"{o.window[0]},{o.window[1]}",
            "--gui-settings-file", str(settings),
        ]
        self._real_start(types, workdir, gui=True)
        self._wall0 = time.perf_counter()

    # ------------------------------------------------------------------ per step
    def _step_gui(self):
        bridge = self.bridge
        self._wait_for_shot()
        self._colour()
        if self.screenshot_at is not None and self.screenshot_done is None \
                and bridge.t + 1e-9 >= self.screenshot_at[0]:
            path = Path(self.screenshot_at[1]).resolve()
            path.parent.mkdir(parents=True, exist_ok=True)
            path.unlink(missing_ok=True)
            bridge.api.gui.screenshot(VIEW, str(path))
            self._shot_pending = self.screenshot_done = path
        rt = self.options.realtime
        if rt > 0:
            wait = self._wall0 + (bridge.t + bridge.dt) / rt - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        out = self._real_step()
        self._wait_for_shot()
        return out

    def _wait_for_shot(self, timeout: float = 10.0) -> None:
        """SUMO writes a screenshot during the step after the request; wait until it is on disk."""
        path = self._shot_pending
        if path is None:
            return
        end = time.perf_counter() + timeout
        last = -1
        while time.perf_counter() < end:
            size = path.stat().st_size if path.exists() else -1
            if size > 0 and size == last:
                break
            last = size
            time.sleep(0.05)
        self._shot_pending = None

    def colour_codes(self) -> np.ndarray:
        """(n,) int8 colour code of every row (index into :data:`CODE_NAMES`)."""
        st = self.bridge.state
        code = self.pop.cls.astype(np.int8).copy()
        if self.sc.mode == "dil":
            code[self.driver.distracted] = DISTRACTED
            code[self.driver.emergency] = EMERGENCY
        code[self.t - self._warned_at <= self.options.warn_flash] = WARNED
        code[st.wrecked] = WRECK
        return code

    def _colour(self) -> None:
        bridge = self.bridge
        code = self.colour_codes()
        ids = bridge.ids
        on = bridge.state.active | bridge.state.pending
        fresh = np.fromiter((ids[r] != self._id_sent[r] for r in range(self.pop.n)), bool,
                            self.pop.n)
        rows = np.flatnonzero(on & ((code != self._code_sent) | fresh))
        if rows.size == 0:
            return
        set_color = bridge.v.setColor
        err = bridge.api.TraCIException
        for r in rows.tolist():
            try:
                set_color(ids[r], COLOURS[CODE_NAMES[code[r]]])
            except err:  # not (yet) in SUMO: try again next step
                continue
            self.color_calls += 1
            self._code_sent[r] = code[r]
            self._id_sent[r] = ids[r]


def run_gui(scenario: Scenario, out_dir=None, progress: bool | None = False,
            options: GuiOptions | None = None) -> Results:
    """:func:`cosim.engine.run` shown in sumo-gui."""
    return GuiEngine(scenario, out_dir=out_dir, progress=progress, options=options).run()


def snapshot(scenario: Scenario, at: float, out: str | Path, out_dir=None,
             options: GuiOptions | None = None, progress: bool | None = False) -> Path:
    """Run ``scenario`` to time ``at`` (s), save sumo-gui's view as ``out`` (PNG); returns the path.

    Runs as fast as possible unless ``options.realtime`` says otherwise (default here: 0).
    """
    check_range("at", at, 0.0, 30 * 86400.0)
    options = options or GuiOptions(realtime=0.0)
    # a few steps past T: the screenshot is written during the step after the request
    sc = dataclasses.replace(scenario, duration=at + 3 * scenario.step_length)
    eng = GuiEngine(sc, out_dir=out_dir, progress=progress, options=options,
                    screenshot=(at, out))
    eng.run()
    path = eng.screenshot_done
    if path is None or not path.exists() or path.stat().st_size == 0:
        raise RuntimeError(f"sumo-gui wrote no screenshot to {out}")
    return path
