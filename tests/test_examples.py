"""The examples run (a user FCW algorithm registered through the CLI's --plugin)."""

import json

import pytest

from cosim.cli.app import main
from cosim.fcw import registry


@pytest.mark.sumo
def test_user_fcw_plugin_runs(tmp_path):
    ex = __import__("pathlib").Path(__file__).resolve().parent.parent / "examples" / "ttc_fcw.py"
    try:
        rc = main(["--plugin", str(ex), "run", "--fcw", "ttc-3s", "--duration", "60",
                   "--quiet", "--out", str(tmp_path)])
        assert rc == 0
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["mode"] == "dil" and "radio" in summary
        meta = json.loads((tmp_path / "metadata.json").read_text())
        assert meta["complete"] is True
        assert (tmp_path / "warnings.parquet").is_file()
    finally:
        if "ttc-3s" in registry.names():
            registry.unregister("ttc-3s")


def test_missing_plugin_is_a_clear_error(capsys):
    assert main(["--plugin", "nowhere.py", "run"]) == 2
    assert "--plugin = 'nowhere.py'" in capsys.readouterr().err


@pytest.mark.sumo
def test_reaction_time_networks_writes_its_table(tmp_path):
    """examples/reaction_time_networks.py (the issue-15 collision matrix) runs a small matrix
    and writes the table it prints: one row per network, cfm and one dil column per reaction
    time, counts per seed that add up to the total, and the causes."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    ex = Path(__file__).resolve().parent.parent / "examples" / "reaction_time_networks.py"
    out = tmp_path / "table.md"
    proc = subprocess.run([sys.executable, str(ex), "--duration", "20", "--seeds", "1,2",
                           "--reaction-times", "1.0,1.4", "--nets", "urban_grid",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = out.read_text()
    assert "| network | cfm | dil 1 s | dil 1.4 s |" in text
    (row,) = [ln for ln in text.splitlines() if ln.startswith("| urban_grid |")]
    cells = re.findall(r"(\d+) \((\d+), (\d+)\)", row)
    assert len(cells) == 3 and all(int(t) == int(a) + int(b) for t, a, b in cells)
    assert "- cfm: " in text and "- dil 1.4 s: " in text


@pytest.mark.sumo
def test_reaction_time_summary_tabulates_a_sweep(tmp_path):
    """examples/reaction_time_summary.py on a real (small) sweep of the ring, 1.4 s against
    1.0 s, 900 s, one seed: one row per configuration whose figures are those of the runs'
    own outputs (crashes, causes, the at-fault drivers' tau against the reaction time)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    import pandas as pd

    f = tmp_path / "s.toml"
    f.write_text('name = "rt"\nseeds = [1]\n[set]\n"fcw.algorithm" = "none"\nduration = 900.0\n'
                 '[[runs]]\nname = "rt-1.4s"\n[[runs]]\nname = "rt-1.0s"\n'
                 '"driver.reaction_time" = 1.0\n')
    out = tmp_path / "sweep"
    assert main(["sweep", str(f), "--out", str(out), "--scheduler", "serial", "--quiet"]) == 0
    ex = Path(__file__).resolve().parent.parent / "examples" / "reaction_time_summary.py"
    table = tmp_path / "t.md"
    proc = subprocess.run([sys.executable, str(ex), str(out), "--out", str(table)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {ln.split(" | ")[0].strip("| "): ln.strip("|").split(" | ")
            for ln in table.read_text().splitlines() if ln.startswith("| rt-")}
    assert set(rows) == {"rt-1.4s", "rt-1.0s"}
    crashed = 0
    for name, rt in (("rt-1.4s", 1.4), ("rt-1.0s", 1.0)):
        d = out / "runs" / f"{name}-seed1"
        s = json.loads((d / "summary.json").read_text())
        cells = [c.strip() for c in rows[name]]
        assert float(cells[1]) == rt
        assert int(cells[2]) == s["collisions"]
        tau = pd.read_parquet(d / "vehicles.parquet").set_index("driver")["tau"]
        assert int(cells[8]) == int((tau < rt).sum())
        c = pd.read_parquet(d / "collisions.parquet")
        lhb = c[c["cause"] == "leader-hard-braking"]["at_fault"] if len(c) else []
        if len(lhb):
            crashed += 1
            t = lhb.map(tau)
            q = t.quantile([0.1, 0.5, 0.9]).round(2).tolist()
            assert cells[5] == " / ".join(map(str, q))
            assert cells[6] == f"{100 * (t < rt).mean():.0f} %"
        for cause, n in s["collisions_by_cause"].items():
            assert f"{cause} {n}" in cells[4]
    assert crashed  # the 1.4 s run has rear-end crashes to tabulate
