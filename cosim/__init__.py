"""cosim: human drivers, vehicle dynamics, V2V and forward collision warning on Eclipse SUMO."""

__version__ = "0.1.0"


def run(scenario, out_dir=None, progress=False):
    """Run a scenario (a :class:`cosim.scenario.Scenario` or a TOML path) -> Results."""
    from cosim.engine import run as _run
    from cosim.scenario import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return _run(sc, out_dir=out_dir, progress=progress)


__all__ = ["__version__", "run"]
