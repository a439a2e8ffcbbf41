"""Neighbour search of the radio: who is close enough to hear whom.

- :class:`VerletList` (eager reception): the pairs within ``comm_range + skin``, rebuilt when
  any vehicle has moved more than skin / 2 since the last build or the set of active vehicles
  changed; per batch only the listed pairs are range-tested, so the cost is linear in the
  number of pairs within range. Compiled build: a cell list
  (:func:`cosim.network._kernels.build_pairs`, which also does the check in
  :func:`cosim.network._kernels.set_truth`); numpy reference: a dense distance matrix for small
  fleets, a k-d tree for larger ones (``DENSE_MAX_N``).
- :func:`pairs_in_range` (the numpy lazy reference's sampled metrics batches): every active pair
  within ``comm_range`` now.

Pairs are (a, b) with a < b. The Verlet list is in canonical (lexicographic) order, so the
loss draws given to the links do not depend on the search method, the skin or when the list
was rebuilt.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from cosim.network import _kernels

DENSE_MAX_N = 16
"""Fleets up to this size build the neighbour list from a dense distance matrix, larger ones with
a k-d tree (``benchmarks/bench_radio.py``: the k-d tree wins from 50 vehicles on)."""

SEARCHES = ("auto", "kdtree", "dense")


def candidate_pairs(x: np.ndarray, y: np.ndarray, rows: np.ndarray, reach: float,
                    method: str) -> tuple[np.ndarray, np.ndarray]:
    """The pairs of ``rows`` within ``reach`` (m) of each other, (p,) int64 twice, a < b
    (numpy: a dense distance matrix or a k-d tree; ``method`` "auto" picks by fleet size)."""
    if method == "auto":
        method = "dense" if rows.size <= DENSE_MAX_N else "kdtree"
    if rows.size < 2:
        pairs = np.zeros((0, 2), dtype=np.intp)
    elif method == "dense":
        xr, yr = x[rows], y[rows]
        dx = xr[:, None] - xr[None, :]
        dy = yr[:, None] - yr[None, :]
        close = dx * dx + dy * dy <= reach * reach
        pairs = np.argwhere(np.triu(close, 1))
    else:
        tree = cKDTree(np.column_stack((x[rows], y[rows])))
        pairs = tree.query_pairs(reach, output_type="ndarray")
    pa = rows[pairs[:, 0]].astype(np.int64)
    pb = rows[pairs[:, 1]].astype(np.int64)
    return np.minimum(pa, pb), np.maximum(pa, pb)


def pairs_in_range(truth: np.ndarray, active: np.ndarray, comm_range: float,
                   method: str) -> tuple[np.ndarray, np.ndarray]:
    """All active pairs (a < b) within ``comm_range`` of the truth's positions, (p,) twice; the
    range test is exactly the kernels' (squared distance <= comm_range^2)."""
    x, y = truth[0], truth[1]
    pa, pb = candidate_pairs(x, y, np.flatnonzero(active), comm_range * (1.0 + 1e-9) + 1e-9,
                             method)
    dx = x[pa] - x[pb]
    dy = y[pa] - y[pb]
    keep = dx * dx + dy * dy <= comm_range * comm_range
    return pa[keep], pb[keep]


class VerletList:
    """The Verlet list of an ``n``-row fleet (see the module docstring).

    ``pa``, ``pb``: the listed pairs; ``flat_ab`` / ``flat_ba``: their flat indices into an
    (n, n) [host, sender] matrix, a -> b (host b) and b -> a (numpy build only); ``xb``, ``yb``,
    ``active_b``: the positions and activity at the last build; ``rebuild``: a build is due
    whatever the positions (a row was reset).
    """

    def __init__(self, n: int, skin: float, method: str):
        self.n = n
        self.skin = float(skin)
        self.method = method
        self.half2 = (0.5 * self.skin) ** 2
        self.pa = np.zeros(0, dtype=np.int64)
        self.pb = np.zeros(0, dtype=np.int64)
        self.flat_ab = np.zeros(0, dtype=np.intp)
        self.flat_ba = np.zeros(0, dtype=np.intp)
        self.xb = np.zeros(n)
        self.yb = np.zeros(n)
        self.active_b = np.zeros(n, dtype=bool)
        self.rebuild = True

    def current(self, truth: np.ndarray, active: np.ndarray) -> bool:
        """Whether the list still holds every pair within range (numpy check)."""
        if self.rebuild or not np.array_equal(active, self.active_b):
            return False
        dx = truth[0] - self.xb
        dy = truth[1] - self.yb
        dx *= dx
        dy *= dy
        dx += dy
        half = 0.5 * self.skin
        return bool(dx.max() <= half * half)

    def build(self, truth: np.ndarray, active: np.ndarray, comm_range: float) -> None:
        """Rebuild with numpy (dense or k-d tree), in canonical order, with the flat indices."""
        pa, pb = candidate_pairs(truth[0], truth[1], np.flatnonzero(active),
                                 comm_range + self.skin, self.method)
        # canonical order (a < b, lexicographic): the loss draws do not depend on the search
        order = np.argsort(pa * self.n + pb, kind="stable")
        pa, pb = pa[order], pb[order]
        self.pa, self.pb = pa, pb
        # flat index into last_rx[host, sender]: row 0 = a -> b (host b), row 1 = b -> a
        self.flat_ab = pb * self.n + pa
        self.flat_ba = pa * self.n + pb
        self._built(truth, active)

    def build_compiled(self, truth: np.ndarray, active: np.ndarray, comm_range: float) -> None:
        """Rebuild with the compiled cell list (canonical order; no flat indices)."""
        self.pa, self.pb = _kernels.build_pairs(truth[0], truth[1], active,
                                                comm_range + self.skin)
        self._built(truth, active)

    def _built(self, truth: np.ndarray, active: np.ndarray) -> None:
        np.copyto(self.xb, truth[0])
        np.copyto(self.yb, truth[1])
        np.copyto(self.active_b, active)
        self.rebuild = False
