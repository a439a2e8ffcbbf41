"""cosim.compiled: the first run says it compiles the kernels (numba's disk cache absent)."""

from __future__ import annotations

import os
import time

from cosim import compiled
from cosim.scenario import load_scenario


def make_pkg(tmp_path):
    root = tmp_path / "pkg"
    root.mkdir()
    (root / "plain.py").write_text("x = 1  # mentions cache=True but has no numba\n")
    k = root / "kern.py"
    k.write_text("import numba\n\n\n@numba.njit(cache=True)\ndef f(x):\n    return x\n")
    return root, k


def test_kernels_cached_follows_numbas_index_files(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root, k = make_pkg(tmp_path)
    assert compiled.kernel_modules(root) == [k]
    assert not compiled.kernels_cached(root=root)  # nothing compiled yet
    cache = root / "__pycache__"
    cache.mkdir()
    (cache / "plain.f-5.py311.nbi").write_text("")  # another module's index does not count
    assert not compiled.kernels_cached(root=root)
    (cache / "kern.f-5.py311.nbi").write_text("")
    assert compiled.kernels_cached(root=root)
    assert compiled.kernels_cached(("kern.py",), root=root)
    later = time.time() + 10
    os.utime(k, (later, later))  # the module edited after its cache: numba compiles again
    assert not compiled.kernels_cached(root=root)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert compiled.kernels_cached(root=root)  # unknown: say nothing


def test_only_the_kernels_a_run_calls_are_asked_about():
    found = {p.relative_to(compiled.PACKAGE).as_posix() for p in compiled.kernel_modules()}
    named = set(compiled.EVERY_RUN + compiled.DIL + compiled.OBSERVERS)
    assert named <= found  # every module named is a kernel module (a rename fails here)
    assert "compiled.py" not in found
    cfm = load_scenario(None, {"mode": "cfm", "duration": 10.0})
    camp = load_scenario(None, {"fcw.algorithm": "camp", "duration": 10.0})
    assert compiled.needed_modules(cfm) == compiled.EVERY_RUN
    assert set(compiled.needed_modules(camp)) == named
    assert "sumo_bridge/_road.py" not in named  # the ring never calls the road kernels


def test_compile_notice_only_when_not_cached(monkeypatch, capsys):
    monkeypatch.setattr(compiled, "kernels_cached", lambda modules=None, root=None: False)
    assert compiled.compile_notice() is True
    assert "compiling the simulation kernels (numba) once" in capsys.readouterr().err
    monkeypatch.setattr(compiled, "kernels_cached", lambda modules=None, root=None: True)
    assert compiled.compile_notice() is False
    assert capsys.readouterr().err == ""
