"""The fused kernels stay cacheable across processes (no SUMO needed)."""

from cosim import engine_kernel as ek


def test_fused_kernels_close_over_the_digest_only():
    # numba's cache key hashes a closure's cells: a dispatcher in a cell carries a per-process
    # id, so every process would recompile (~1 s); only the sources' digest may be a cell
    for k in (ek.dil_step, ek.fcw_prepare, ek.fcw_finish):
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
