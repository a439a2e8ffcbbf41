"""cosim.rundir and cosim.stop without SUMO: locks (with real processes), states, the move into
place, the checks before work, the stop request."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from cosim import stop
from cosim.config import ConfigError
from cosim.rundir import (
    Lock,
    OutputExists,
    OutputLocked,
    RunDir,
    check_out_path,
    holder,
    inspect_run,
    lock_path,
    move_into_place,
    private_dirs,
)


def _fake_run(d, complete=True, status="complete"):
    d.mkdir(parents=True, exist_ok=True)
    (d / "metadata.json").write_text(json.dumps({"complete": complete, "status": status,
                                                 "simulated_time_s": 5.0}))
    (d / "summary.json").write_text("{}")


def _hold_lock_in_child(path):
    code = textwrap.dedent(f"""
        import sys, time
        from cosim.rundir import Lock
        Lock({str(path)!r}).acquire("--out", "x")
        print("held", flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_lock_refuses_a_second_writer_until_its_holder_dies(tmp_path):
    lp = tmp_path / ".run.lock"
    child = _hold_lock_in_child(lp)
    try:
        assert holder(lp)["pid"] == child.pid
        with pytest.raises(OutputLocked, match=f"pid {child.pid}"):
            Lock(lp).acquire("--out", "run", attempts=2)
        assert inspect_run(tmp_path / "run").status == "running"
    finally:
        child.kill()  # SIGKILL: the kernel releases the flock
        child.wait()
    assert holder(lp) is None  # the file is still there, but nobody holds it
    lk = Lock(lp)
    lk.acquire("--out", "run")
    assert holder(lp)["pid"] == os.getpid()
    lk.release()
    assert not lp.exists()


def test_states(tmp_path):
    assert inspect_run(tmp_path / "none").status == "missing"
    _fake_run(tmp_path / "a")
    assert inspect_run(tmp_path / "a").status == "complete"
    _fake_run(tmp_path / "b", False, "interrupted")
    assert inspect_run(tmp_path / "b").status == "interrupted"
    _fake_run(tmp_path / "c", False, "failed: RuntimeError('x')")
    assert inspect_run(tmp_path / "c").status == "failed"
    _fake_run(tmp_path / "d", False, "running")  # from a writer that is gone (old layout)
    assert inspect_run(tmp_path / "d").status == "abandoned"
    (tmp_path / ".e.cosim-4242-abcd").mkdir()  # a private directory nobody holds
    st = inspect_run(tmp_path / "e")
    assert st.status == "abandoned" and "4242" in st.detail


def test_rundir_commit_abort_and_replacing(tmp_path):
    final = tmp_path / "run"
    rd = RunDir(final).open()
    assert rd.work.parent == tmp_path and rd.work.name.startswith(".run.cosim-")
    _fake_run(rd.work)
    assert rd.commit(produced=True)
    assert inspect_run(final).status == "complete" and not lock_path(final).exists()
    with pytest.raises(OutputExists):  # finished: only with overwrite
        RunDir(final).open()
    rd = RunDir(final, overwrite=True).open()
    (rd.work / "metadata.json").write_text("{}")
    assert rd.commit(produced=False) is False and rd.kept_previous  # nothing simulated
    assert json.loads((final / "metadata.json").read_text())["complete"] is True
    rd = RunDir(final, overwrite=True).open()
    rd.abort()
    assert inspect_run(final).status == "complete" and private_dirs(final) == []
    rd = RunDir(final, overwrite=True).open()
    _fake_run(rd.work, False, "interrupted")
    assert rd.commit(produced=True)
    assert inspect_run(final).status == "interrupted"
    assert private_dirs(final) == [] and not lock_path(final).exists()


def test_open_removes_what_a_dead_writer_left(tmp_path):
    final = tmp_path / "run"
    dead = tmp_path / ".run.cosim-99999-dead"
    dead.mkdir()
    (dead / "scenario.toml").write_text("x")
    rd = RunDir(final).open()
    assert rd.abandoned and "99999" in rd.abandoned[0] and not dead.exists()
    assert rd.previous == "abandoned"
    rd.abort()


def test_move_into_place_swaps_an_old_run(tmp_path):
    old, new = tmp_path / "run", tmp_path / ".new"
    _fake_run(old)
    (old / "old_only.txt").write_text("old")
    _fake_run(new, False, "interrupted")
    move_into_place(new, old)
    assert not (old / "old_only.txt").exists()  # never two runs mixed
    assert inspect_run(old).status == "interrupted" and not new.exists()


def test_check_out_path(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    for p, msg in ((f, "is a file"), (f / "a" / "b", "which is a file")):
        with pytest.raises(ConfigError, match=msg) as err:
            check_out_path(p)
        assert err.value.field == "--out"
    d = tmp_path / "notes"
    d.mkdir()
    (d / "x.txt").write_text("mine")
    with pytest.raises(ConfigError, match="does not hold a cosim run"):
        check_out_path(d)
    check_out_path(d, run=False)  # a study directory may hold anything
    check_out_path(tmp_path / "new" / "deep")
    (tmp_path / "empty").mkdir()
    check_out_path(tmp_path / "empty")
    assert list(tmp_path.glob(".cosim-probe-*")) == []


def test_stop_request_and_worker_tokens():
    stop.reset()
    try:
        stop.check()
        assert stop.begin_task("sweep-a")
        assert stop.stop_token("sweep-b") == os.getpid()
        assert stop.requested() is None  # another sweep's stop
        stop.stop_token("sweep-a", "SIGTERM")
        assert stop.requested() == "SIGTERM"
        with pytest.raises(stop.Interrupted, match="SIGTERM"):
            stop.check()
        stop.end_task()
        assert stop.requested() is None
        assert not stop.begin_task("sweep-a")  # queued runs of a stopped sweep do not start
    finally:
        stop.end_task()
        stop.reset()


def test_handling_signals_first_requests_second_raises():
    stop.reset()
    try:
        with stop.handling_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            assert stop.requested() == "SIGTERM"
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.5)
    finally:
        stop.reset()
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_cosim_status_lists_the_runs_of_a_study(tmp_path, capsys):
    from cosim.cli.app import main

    runs = tmp_path / "study" / "runs"
    _fake_run(runs / "none-seed1")
    _fake_run(runs / "camp-seed1", False, "interrupted")
    (runs / ".camp-seed2.cosim-4242-abcd").mkdir()  # killed before its first move into place
    assert main(["status", str(tmp_path / "study")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [ln.split(": ")[1].split()[0] for ln in out] == ["interrupted", "abandoned",
                                                           "complete"]  # sorted by name
    assert out[1].startswith(str(runs / "camp-seed2"))
