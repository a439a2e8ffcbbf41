"""cosim.compiled: the first run says it compiles the kernels (numba's disk cache absent)."""

from __future__ import annotations

import os
import time

from cosim import compiled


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
    assert not compiled.kernels_cached(root)  # nothing compiled yet
    cache = root / "__pycache__"
    cache.mkdir()
    (cache / "plain.f-5.py311.nbi").write_text("")  # another module's index does not count
    assert not compiled.kernels_cached(root)
    (cache / "kern.f-5.py311.nbi").write_text("")
    assert compiled.kernels_cached(root)
    later = time.time() + 10
    os.utime(k, (later, later))  # the module edited after its cache: numba compiles again
    assert not compiled.kernels_cached(root)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert compiled.kernels_cached(root)  # unknown: say nothing


def test_cosims_own_kernel_modules_are_found():
    names = {p.relative_to(compiled.PACKAGE).as_posix() for p in compiled.kernel_modules()}
    assert {"driver/_kernels.py", "dynamics/_kernels.py", "engine_kernel.py", "fcw/_kernels.py",
            "network/_kernels.py", "metrics/_kernels.py", "sumo_bridge/_kernels.py"} <= names
    assert "compiled.py" not in names


def test_compile_notice_only_when_not_cached(monkeypatch, capsys):
    monkeypatch.setattr(compiled, "kernels_cached", lambda root=None: False)
    assert compiled.compile_notice() is True
    assert "compiling the simulation kernels (numba) once" in capsys.readouterr().err
    monkeypatch.setattr(compiled, "kernels_cached", lambda root=None: True)
    assert compiled.compile_notice() is False
    assert capsys.readouterr().err == ""
