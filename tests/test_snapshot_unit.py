"""cosim.snapshot: generic capture and in-place restore (unit tests, no SUMO)."""

import pickle
from dataclasses import dataclass, field

import numpy as np
import pytest

from cosim.snapshot import SnapshotError, Snapshottable, capture, restore


@dataclass
class Event:  # a mutable record shared by two holders (as the aftermath's CrashEvent)
    t: float
    note: str = ""


class Part(Snapshottable):
    _snapshot_exclude = ("handle",)

    def __init__(self, rng):
        self.a = np.arange(5.0)
        self.view = self.a[1:3]  # a view of a
        self.rng = rng
        self.events: list[Event] = []
        self.by_row: dict[int, list[tuple[Event, str]]] = {}
        self.grow = np.zeros(2)
        self.handle = object()  # an API handle: left alone
        self.fn = np.sum  # a callable: left alone
        self.args = (self.a, 3)  # a kernel's argument tuple


class Whole(Snapshottable):
    def __init__(self):
        self.rng = np.random.default_rng(1)
        self.part = Part(self.rng)  # the same generator in two places
        self.count = 0


def _mutate(w: Whole) -> None:
    w.count += 1
    w.part.a[:] = -1
    ev = Event(float(w.rng.random()))
    w.part.events.append(ev)
    w.part.by_row.setdefault(0, []).append((ev, "collider"))
    w.part.grow = np.zeros(8)  # reallocated (a growable buffer)


def test_restore_in_place_keeps_aliases_views_and_generators():
    w = Whole()
    _mutate(w)
    snap = w.snapshot()
    a, args, handle = w.part.a, w.part.args, w.part.handle
    expect = [w.rng.random() for _ in range(3)]
    for _ in range(3):  # a snapshot restores any number of times
        _mutate(w)
        w.part.events[0].note = "changed later"
        w.restore(snap)
        assert w.count == 1 and w.part.a is a and (a == -1).all()
        assert w.part.args is args and w.part.args[0] is a  # tuple kept, array in place
        assert w.part.view.base is a and (w.part.view == -1).all()
        assert w.part.handle is handle
        assert w.part.rng is w.rng  # one generator, restored once
        assert [w.rng.random() for _ in range(3)] == expect
        w.restore(snap)
        assert len(w.part.events) == 1 and w.part.events[0].note == ""
        # the event in the list and the one in by_row are still one object
        assert w.part.by_row[0][0][0] is w.part.events[0]
        assert w.part.grow.shape == (8,)


def test_restore_into_a_fresh_object_from_a_pickled_snapshot():
    w = Whole()
    _mutate(w)
    snap = pickle.loads(pickle.dumps(capture(w)))
    fresh = Whole()
    restore(fresh, snap)
    assert fresh.count == 1 and (fresh.part.a == -1).all()
    assert fresh.rng.random() == w.rng.random()
    assert fresh.part.by_row[0][0][0] is fresh.part.events[0]


def test_bad_input_is_refused_with_a_clear_error():
    with pytest.raises(SnapshotError, match="not a snapshot"):
        restore(Whole(), {"x": 1})
    with pytest.raises(SnapshotError, match="cannot restore"):
        restore(Part(np.random.default_rng(0)), capture(Whole()))

    class Bad(Snapshottable):
        def __init__(self):
            self.d = {object(): 1}

    with pytest.raises(SnapshotError, match="dict key"):
        Bad().snapshot()


def test_frozen_and_immutable_values_are_kept():
    @dataclass(frozen=True)
    class Cfg:
        x: float = 1.0

    @dataclass
    class Holder(Snapshottable):
        cfg: Cfg = field(default_factory=Cfg)
        s: set = field(default_factory=set)

    h = Holder()
    h.s.add(3)
    snap = h.snapshot()
    cfg = h.cfg
    h.s.add(4)
    h.restore(snap)
    assert h.cfg is cfg and h.s == {3}
