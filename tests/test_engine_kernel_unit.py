"""The fused kernels stay cacheable across processes (no SUMO needed)."""

import numpy as np

from cosim import engine_kernel as ek
from cosim.fcw._kernels import row_loop


def _rows():
    from cosim.fcw import registry

    return {a.row.row for a in map(registry.get, registry.names()) if a.row is not None}


def test_fused_kernels_close_over_the_digest_only():
    # numba's cache key hashes a closure's cells: a dispatcher in a cell carries a per-process
    # id, so every process would recompile (~1 s); only the sources' digest may be a cell
    for k in (ek.dil_step, ek.fcw_prepare, ek.fcw_finish):
        assert k.py_func.__code__.co_freevars == ("digest",), k.py_func.__name__
        assert k.py_func.__closure__[0].cell_contents == ek._DIGEST
    rows = _rows()
    assert len(rows) >= 7  # none, camp, nhtsa, nhtsa_level, knipling, honda, mazda
    for row in rows:
        step = ek.fcw_step_for(row)
        assert step is ek.fcw_step_for(row)  # memoised
        assert step.py_func.__code__.co_freevars == ("digest",)
        assert step.py_func.__closure__[0].cell_contents == ek.fcw_digest(row)
        # its own cache file per row function, its row loop a global (frozen at compile time)
        assert step.py_func.__qualname__.endswith(row.py_func.__name__)
        assert step.py_func.__globals__["_ALERTS"] is row_loop(row, np.bool_)
    assert ek.fcw_step_for(None) is None


def test_row_digests_follow_the_row_source(tmp_path):
    from cosim.fcw import _kernels as fk

    src = tmp_path / "myrow.py"
    src.write_text("def r(R, vF, aF, vL, aL):\n    return R < 1.0\n")
    ns: dict = {}
    exec(compile(src.read_text(), str(src), "exec"), ns)
    d1 = fk.row_digest(ns["r"])
    src.write_text(src.read_text() + "# edited\n")
    assert fk.row_digest(ns["r"]) != d1


def test_digest_follows_the_kernel_sources(tmp_path, monkeypatch):
    d0 = ek._sources_digest()
    assert d0 == ek._DIGEST and 0 <= d0 < 2**56
    src = tmp_path / "k.py"
    src.write_text("x = 1\n")

    class Mod:
        __file__ = str(src)

    monkeypatch.setattr(ek, "_nk", Mod)
    d1 = ek._sources_digest()
    src.write_text("x = 2\n")
    assert ek._sources_digest() != d1 != d0


def test_fused_step_alerts_are_each_algorithms_loop():
    """The fused FCW step's algorithm (its row loop) gives what the evaluator gives, for every
    registered algorithm with its default parameters, on random states (NaN rows included)."""
    from cosim.fcw import evaluator, registry
    from cosim.fcw.params import FcwParams

    rng = np.random.default_rng(7)
    m = 4000
    R = rng.uniform(0.0, 120.0, m)
    vF, vL = rng.uniform(0.0, 35.0, m), rng.uniform(0.0, 35.0, m)
    aF, aL = rng.uniform(-9.0, 3.0, m), rng.uniform(-9.0, 3.0, m)
    R[::97] = np.nan
    for name in registry.names():
        g = evaluator(FcwParams(algorithm=name)).bound
        assert g.row is not None, name  # every built-in runs fused
        alerts = ek.fcw_step_for(g.row).py_func.__globals__["_ALERTS"]
        got = alerts(R, vF, aF, vL, aL, g.scalars)
        want = np.asarray(g(R, vF, aF, vL, aL)) > 0
        assert got.dtype == bool
        np.testing.assert_array_equal(got, want, err_msg=name)
        if name != "none":
            assert 0 < want.sum() < m, name  # the states exercise both outcomes
