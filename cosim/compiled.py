"""Whether the compiled kernels a run needs are in numba's cache yet (the first run compiles them).

Every hot-loop kernel is ``numba.njit(cache=True)``: the first process that calls it compiles
it (about 10-15 s for all of them) and writes the machine code next to its module
(``__pycache__/<module>.<function>-<line>.py311.nbi`` and ``.nbc``); later processes load it in
well under a second. A run that starts before the cache exists looks hung for those seconds, so
``cosim run`` says what is happening (:func:`compile_notice`).

A module counts as cached when it has a cache index at least as new as its source (numba
compiles a module's kernels again after the module is edited). Only the modules the run will
call are asked about (:func:`needed_modules`): a kernel a run never calls is never cached (the
road kernels on the ring, the driver's in cfm mode).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent

_IMPORTS_NUMBA = re.compile(r"^\s*(import numba|from numba)", re.M)

EVERY_RUN = ("sumo_bridge/_kernels.py", "metrics/_kernels.py")
"""kernel modules every run calls: the bridge's bookkeeping, the streaming histograms"""
DIL = ("driver/_kernels.py", "dynamics/_kernels.py", "engine_kernel.py")
"""and in dil mode: the driver, the vehicle dynamics, the fused step"""
OBSERVERS = ("network/_kernels.py", "fcw/_kernels.py")
"""and with the radio or FCW on"""


def kernel_modules(root: Path = PACKAGE) -> list[Path]:
    """The modules of ``root`` with cached numba kernels: they import numba and compile with
    ``cache=True`` (cosim has no uncached kernels)."""
    out = []
    for p in sorted(root.rglob("*.py")):
        if "__pycache__" not in p.parts:
            text = p.read_text()
            if "cache=True" in text and _IMPORTS_NUMBA.search(text):
                out.append(p)
    return out


def needed_modules(scenario=None) -> tuple[str, ...]:
    """The kernel modules (paths relative to the package) a run of ``scenario`` calls for sure
    (None: every run's)."""
    if scenario is None:
        return EVERY_RUN
    mods = EVERY_RUN
    if scenario.mode == "dil":
        mods += DIL
    if scenario.fcw.algorithm != "none" or scenario.radio.always_on:
        mods += OBSERVERS
    return mods


def cached(module: Path) -> bool:
    """Whether ``module`` has a numba cache index at least as new as its source."""
    cache = module.parent / "__pycache__"
    if not cache.is_dir():
        return False
    src = module.stat().st_mtime
    return any(p.name.startswith(module.stem + ".") and p.suffix == ".nbi"
               and p.stat().st_mtime >= src for p in cache.iterdir())


def kernels_cached(modules: tuple[str, ...] | None = None, root: Path = PACKAGE) -> bool:
    """True when every one of ``modules`` (relative to ``root``; default: every kernel module)
    is cached. With ``$NUMBA_CACHE_DIR`` set the cache lives elsewhere: True (unknown)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    paths = kernel_modules(root) if modules is None else [root / m for m in modules]
    return all(cached(p) for p in paths)


def compile_notice(scenario=None, file=None) -> bool:
    """Print one line on stderr when the kernels a run of ``scenario`` needs are not cached
    yet; returns whether it did."""
    if kernels_cached(needed_modules(scenario)):
        return False
    print("cosim: compiling the simulation kernels (numba) once for this installation, about "
          "10-15 s; later runs load them from the cache", file=file or sys.stderr, flush=True)
    return True
