"""Forward collision warning: the algorithms (FCW.md; one row function each in
:mod:`cosim.fcw.builtins`, numpy references in :mod:`cosim.fcw.algorithms`) behind a registry.

``registry.get(name)(R, vF, aF, vL, aL, params)`` evaluates an algorithm for all hosts;
``registry.evaluator(fcw_params)`` binds the scenario's selection; ``AlertEpisodes`` decides which
alerts are new warnings (hold-off).
"""

from cosim.fcw import algorithms, registry
from cosim.fcw.alerts import host_alerts, rear_range
from cosim.fcw.episodes import AlertEpisodes
from cosim.fcw.params import FcwParams, WarningRuleParams
from cosim.fcw.registry import evaluator, get, names, register

__all__ = [
    "AlertEpisodes",
    "FcwParams",
    "WarningRuleParams",
    "algorithms",
    "evaluator",
    "host_alerts",
    "rear_range",
    "get",
    "names",
    "register",
    "registry",
]
