"""Whether cosim's compiled kernels are in numba's cache yet (the first run compiles them).

Every hot-loop kernel is ``numba.njit(cache=True)``: the first process that calls it compiles
it (about 10-15 s for all of them) and writes the machine code next to its module
(``__pycache__/<module>.<function>-<line>.py311.nbi`` and ``.nbc``); later processes load it in
well under a second. A run that starts before the cache exists looks hung for those seconds, so
the command line says what is happening (:func:`compile_notice`).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent

_IMPORTS_NUMBA = re.compile(r"^\s*(import numba|from numba)", re.M)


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


def kernels_cached(root: Path = PACKAGE) -> bool:
    """True when every kernel module has a numba cache index at least as new as its source (a
    module edited after its cache was written is compiled again). With ``$NUMBA_CACHE_DIR`` set
    the cache lives elsewhere: True (unknown)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    for mod in kernel_modules(root):
        cache = mod.parent / "__pycache__"
        src = mod.stat().st_mtime
        if not cache.is_dir() or not any(
                p.name.startswith(mod.stem + ".") and p.suffix == ".nbi"
                and p.stat().st_mtime >= src for p in cache.iterdir()):
            return False
    return True


def compile_notice(file=None) -> bool:
    """Print one line on stderr when the kernels are not cached yet; returns whether it did."""
    if kernels_cached():
        return False
    print("cosim: compiling the simulation kernels (numba) once for this installation, about "
          "10-15 s; later runs load them from the cache", file=file or sys.stderr, flush=True)
    return True
