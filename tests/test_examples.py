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
