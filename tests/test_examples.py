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
