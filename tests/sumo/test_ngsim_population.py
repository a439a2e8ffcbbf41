"""A scenario using the NGSIM-derived population runs in both modes (issue 7)."""


import numpy as np
import pytest

from cosim.engine import run
from cosim.ngsim import analyze
from cosim.ngsim.data import data_dir
from cosim.scenario import load_scenario

pytestmark = pytest.mark.sumo

DATA = data_dir()


@pytest.fixture(scope="module")
def derived(tmp_path_factory):
    out = tmp_path_factory.mktemp("ngsim")
    res = analyze(DATA / "i80_0400-0415_coifman_li_2017_reextracted.csv.gz", out,
                  bootstrap=20, figures=False)
    scen = out / "scenario.toml"
    scen.write_text('population_file = "population.toml"\nduration = 60.0\n')
    return res, scen


@pytest.mark.parametrize("mode", ["cfm", "dil"])
def test_derived_population_runs(derived, mode):
    res, scen = derived
    sc = load_scenario(scen, overrides={"mode": mode})
    pop = res.population
    assert sc.population.tau_shape == pytest.approx(pop.tau_shape)
    out = run(sc)
    assert out.complete and out.summary["vehicles"] == 150
    v = out.vehicles
    # the drivers were drawn from the derived table, not the paper's
    for name in ("aggressive", "normal", "conservative"):
        cp = getattr(pop, name)
        rows = v[v["class"].astype(str) == name]
        assert len(rows) > 0
        assert (rows["alpha"] >= cp.alpha[0] - 1e-12).all()
        assert (rows["alpha"] <= cp.alpha[1] + 1e-12).all()
    assert np.mean(v["tau"]) == pytest.approx(pop.tau_shape * pop.tau_scale, rel=0.15)
