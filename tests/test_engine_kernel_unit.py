"""The fused kernels stay cacheable across processes (no SUMO needed)."""

from cosim import engine_kernel as ek


def test_fused_kernels_close_over_the_digest_only():
    # numba's cache key hashes a closure's cells: a dispatcher in a cell carries a per-process
    # id, so every process would recompile (~1 s); only the sources' digest may be a cell
    for k in (ek.dil_step, ek.fcw_prepare, ek.fcw_finish, ek.fcw_step):
        assert k.py_func.__code__.co_freevars == ("digest",), k.py_func.__name__
        assert k.py_func.__closure__[0].cell_contents == ek._DIGEST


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


def test_builtin_alert_is_each_algorithms_compiled_twin():
    """fcw_step's algorithm switch gives what the evaluator's compiled twin gives, for every
    built-in algorithm with its default parameters, on random states (NaN rows included)."""
    import numpy as np

    from cosim.fcw import evaluator
    from cosim.fcw.params import FcwParams

    rng = np.random.default_rng(7)
    m = 4000
    R = rng.uniform(0.0, 120.0, m)
    vF, vL = rng.uniform(0.0, 35.0, m), rng.uniform(0.0, 35.0, m)
    aF, aL = rng.uniform(-9.0, 3.0, m), rng.uniform(-9.0, 3.0, m)
    R[::97] = np.nan
    seen = set()
    for name in ("camp", "camp-alt", "nhtsa", "nhtsa-early", "nhtsa-intermediate",
                 "nhtsa-imminent", "knipling", "honda", "mazda"):
        g = evaluator(FcwParams(algorithm=name)).bound
        code = ek.BUILTIN[g.kernel]
        seen.add(code)
        par = np.array([float(x) for x in g.scalars])
        got = ek._builtin_alert(code, par, R, vF, aF, vL, aL)
        want = np.asarray(g(R, vF, aF, vL, aL)) > 0
        np.testing.assert_array_equal(got, want, err_msg=name)
        assert 0 < want.sum() < m, name  # the states exercise both outcomes
    assert seen == set(ek.BUILTIN.values())
