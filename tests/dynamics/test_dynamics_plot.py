import numpy as np

from cosim.dynamics import VehicleParams
from cosim.report.dynamics_plot import full_throttle_and_brake, plot_full_throttle_and_brake


def test_plot_writes_a_png(tmp_path):
    out = plot_full_throttle_and_brake(VehicleParams(), tmp_path / "fig" / "dynamics.png",
                                       throttle_time=15.0, brake_time=6.0)
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert len(data) > 10_000


def test_profile_throttle_then_stop():
    rec = full_throttle_and_brake(VehicleParams(), throttle_time=15.0, brake_time=8.0)
    i_brake = 150
    assert np.all(np.diff(rec["speed"][: i_brake + 1]) > 0)
    assert rec["speed"][-1] == 0.0
    assert rec["pedal"][i_brake] == 1.0
    assert rec["pedal"][i_brake + 1] == -1.0
    assert rec["gear"][i_brake] > 1
