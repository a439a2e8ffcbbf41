"""Snapshot and restore of the whole co-simulation on the real SUMO (issue 18).

Run to t, snapshot, run to t + 60 s, restore, run to t + 60 s again: the same collisions,
warnings, traces, vehicles and summary, bit for bit. dil with CAMP and 3 % distraction on the
ring; seed 2 with the free-flow glances has a crash at 105 s and both its drivers re-inserted
before 150 s, so the window [90, 150] s holds a crash, its aftermath and re-insertions.
"""

import pickle

import pandas as pd
import pytest

from cosim.engine import Engine
from cosim.scenario import load_scenario

pytestmark = pytest.mark.sumo

T0 = 90.0


def scenario():
    return load_scenario(overrides={
        "mode": "dil", "fcw.algorithm": "camp", "seed": 2, "duration": T0 + 60.0,
        "driver.distracted_fraction": 0.03, "driver.glance_model": "free_flow",
        "driver.glance_duration": "exponential"})


def same(r1, r2):
    for name in ("collisions", "warnings", "traces", "vehicles"):
        pd.testing.assert_frame_equal(getattr(r1, name), getattr(r2, name), check_exact=True,
                                      obj=name)
    drop = ("wall_time_s", "real_time_factor")
    assert {k: v for k, v in r1.summary.items() if k not in drop} == \
        {k: v for k, v in r2.summary.items() if k not in drop}


def test_run_snapshot_run_restore_run_is_identical():
    e = Engine(scenario(), progress=False, trace_rows=list(range(0, 150, 10)))
    e.start()
    try:
        e.advance(T0)
        snap = e.snapshot()
        e.advance(T0 + 60.0)
        r1 = e.peek_results()
        e.restore(snap)
        e.advance(T0 + 60.0)
        r2 = e.peek_results()
    finally:
        e.close()
    c = r1.collisions
    assert ((c["time"] > T0) & (c["time"] <= T0 + 60)).sum() >= 1  # a crash in the window
    assert r1.summary["reinserted"] >= 1  # and a re-insertion
    assert (r1.warnings["time"] > T0).sum() > 10
    same(r1, r2)


def test_a_pickled_snapshot_resumes_in_a_fresh_engine():
    a = Engine(scenario(), progress=False)
    a.start()
    try:
        a.advance(T0)
        blob = pickle.dumps(a.snapshot())
        a.advance(T0 + 60.0)
        ra = a.peek_results()
    finally:
        a.close()
    b = Engine(scenario(), progress=False)
    b.start()
    try:
        b.restore(pickle.loads(blob))
        assert b.t == T0
        b.advance(T0 + 60.0)
        rb = b.peek_results()
    finally:
        b.close()
    same(ra, rb)


def test_restore_refuses_what_is_not_a_snapshot():
    from cosim.snapshot import SnapshotError

    e = Engine(scenario(), progress=False)
    with pytest.raises(RuntimeError, match="started simulation"):
        e.snapshot()
    e.start()
    try:
        with pytest.raises(SnapshotError, match="not a snapshot"):
            e.restore({"t": 1.0})
    finally:
        e.close()
