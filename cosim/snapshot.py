"""Generic capture and in-place restore of a component's Python and numpy state (issue 18).

A component's state is everything reachable from its ``__dict__``: numpy arrays, numpy random
generators, Python containers and nested cosim objects. :func:`capture` walks it depth first
and returns a plain tree (picklable: checkpoints write it to disk); :func:`restore` walks the
same tree over the *current* objects and puts the captured values back **in place**:

- an array is copied into the array object that is there now (same shape and dtype), so every
  other holder of that array (the fused kernels' argument tuples, views such as the driver's
  ``pedal = f[F_PEDAL]``) sees the restored values; when the object there now has another shape
  (a growable buffer that was reallocated since) a fresh copy is set instead;
- a random generator gets its ``bit_generator.state`` back (generators are shared between
  components: the same object everywhere, restored once);
- lists, dicts and sets are refilled in place; a cosim object gets its attributes back;
- aliasing is kept: an object reachable along several paths is captured once, at the first
  path met, and the others are references to that path (one CrashEvent held by the engine and
  by the aftermath stays one object after a restore);
- immutable values (numbers, strings, frozen dataclasses such as the scenario) are kept as
  they are; callables, modules, classes and SimPy objects are left alone (functions bound to
  restored objects stay valid because the objects are the same); so is every attribute named
  in the owner class's ``_snapshot_exclude`` (API handles, static tables).

A snapshot can be restored any number of times (restore never hands out the snapshot's own
arrays) and into a freshly constructed component of the same configuration (a resumed run).
Anything of an unknown kind is deep-copied; what cannot be raises :class:`SnapshotError`
naming its path.
"""

from __future__ import annotations

import copy
import dataclasses
import types
from typing import Any

import numpy as np

_IMMUTABLE = (int, float, complex, str, bytes, bool, type(None), np.generic, range, frozenset)
_PLAIN = frozenset((int, float, str, bool, type(None)))
_KEEP_TYPES = (types.FunctionType, types.BuiltinFunctionType, types.MethodType,
               types.ModuleType, type, types.BuiltinMethodType, np.ufunc)


class SnapshotError(TypeError):
    """Something in a component's state cannot be captured."""


def _excluded(obj) -> frozenset:
    ex = getattr(type(obj), "_snapshot_exclude", ())
    return frozenset(ex)


def _is_frozen_dataclass(obj) -> bool:
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type) and \
        obj.__dataclass_params__.frozen


def _is_cosim_object(obj) -> bool:
    """Walked attribute by attribute (restored in place): cosim's own classes, any
    :class:`Snapshottable` and mutable dataclasses."""
    if not hasattr(obj, "__dict__"):
        return False
    mod = type(obj).__module__ or ""
    return (mod == "cosim" or mod.startswith("cosim.") or isinstance(obj, Snapshottable)
            or dataclasses.is_dataclass(obj))


def _keep(obj) -> bool:
    if isinstance(obj, _KEEP_TYPES) or callable(obj) and not hasattr(obj, "__dict__"):
        return True
    mod = type(obj).__module__ or ""
    # SimPy (environment, processes: re-created from plain state by their owners), numba's
    # dispatchers, libsumo / traci handles
    return mod.split(".")[0] in ("simpy", "numba", "libsumo", "traci")


class _Capture:
    def __init__(self):
        self.paths: dict[int, str] = {}
        self.alive: list[Any] = []  # the captured objects stay alive: their ids stay unique

    def node(self, obj, path: str):
        if isinstance(obj, _IMMUTABLE):
            return ("val", obj)
        if isinstance(obj, tuple) and all(isinstance(x, _IMMUTABLE) for x in obj):
            return ("val", obj)
        if _is_frozen_dataclass(obj):
            return ("val", obj)
        if _keep(obj):
            return ("keep",)
        seen = self.paths.get(id(obj))
        if seen is not None:
            return ("ref", seen)
        if isinstance(obj, tuple):  # a tuple holding mutable things (e.g. kernel arguments)
            elems = [self.node(x, f"{path}[{i}]") for i, x in enumerate(obj)]
            return ("tuple", type(obj), elems)
        self.paths[id(obj)] = path
        self.alive.append(obj)
        if isinstance(obj, np.ndarray):
            if obj.dtype == object:
                return ("deep", copy.deepcopy(obj))
            return ("arr", obj.copy())
        if isinstance(obj, np.random.Generator):
            bg = obj.bit_generator
            return ("gen", type(bg), copy.deepcopy(bg.state))
        if isinstance(obj, np.random.BitGenerator):
            return ("bitgen", type(obj), copy.deepcopy(obj.state))
        if isinstance(obj, list):
            if all(type(x) in _PLAIN for x in obj):  # e.g. a route's edge ids: no walk
                return ("vlist", list(obj))
            return ("list", [self.node(x, f"{path}[{i}]") for i, x in enumerate(obj)])
        if isinstance(obj, dict):
            for k in obj:
                if not isinstance(k, _IMMUTABLE + (tuple,)):
                    raise SnapshotError(f"{path}: dict key {k!r} is not a plain value")
            return ("dict", [(k, self.node(v, f"{path}[{k!r}]")) for k, v in obj.items()])
        if isinstance(obj, set):
            if all(isinstance(x, _IMMUTABLE) for x in obj):
                return ("set", set(obj))
            raise SnapshotError(f"{path}: a set of mutable objects")
        if _is_cosim_object(obj):
            return ("obj", type(obj), self.attrs(obj, path))
        try:
            return ("deep", copy.deepcopy(obj))
        except Exception as err:  # pragma: no cover - an unknown kind of state
            raise SnapshotError(f"{path}: {type(obj).__name__} cannot be captured ({err})") \
                from err

    def attrs(self, obj, path: str) -> dict:
        ex = _excluded(obj)
        return {k: self.node(v, f"{path}.{k}") for k, v in vars(obj).items() if k not in ex}


def capture(obj) -> tuple:
    """The state of ``obj`` (a component: an object with ``__dict__``) as a plain tree."""
    c = _Capture()
    return ("root", type(obj), c.attrs(obj, ""))


class _Restore:
    def __init__(self):
        self.made: dict[str, Any] = {}  # path -> the object now standing for it
        self.claimed: set[int] = set()  # ids of current objects already restored into

    def _claim(self, cur, path: str):
        self.claimed.add(id(cur))
        self.made[path] = cur
        return cur

    def value(self, cur, node, path: str):
        kind = node[0]
        if kind == "val":
            return node[1]
        if kind == "keep":
            return cur
        if kind == "ref":
            return self.made[node[1]]
        if kind == "tuple":
            _, typ, elems = node
            n = len(cur) if isinstance(cur, tuple) else 0
            vals = [self.value(cur[i] if i < n else None, e, f"{path}[{i}]")
                    for i, e in enumerate(elems)]
            if isinstance(cur, tuple) and len(cur) == len(vals) and all(
                    a is b for a, b in zip(cur, vals)):
                return cur
            return typ._make(vals) if hasattr(typ, "_make") else typ(vals)
        free = cur is not None and id(cur) not in self.claimed
        if kind == "arr":
            data = node[1]
            if (free and type(cur) is np.ndarray and cur.shape == data.shape
                    and cur.dtype == data.dtype):
                np.copyto(cur, data)
                return self._claim(cur, path)
            self.made[path] = out = data.copy()
            return out
        if kind == "deep":
            self.made[path] = out = copy.deepcopy(node[1])
            return out
        if kind in ("gen", "bitgen"):
            _, bg_type, state = node
            bg = (cur.bit_generator if isinstance(cur, np.random.Generator) else cur) \
                if free else None
            if bg is None or type(bg) is not bg_type:
                bg = bg_type()
                cur = np.random.Generator(bg) if kind == "gen" else bg
            bg.state = copy.deepcopy(state)
            return self._claim(cur, path)
        if kind == "list":
            elems = node[1]
            target = cur if free and type(cur) is list else []
            self._claim(target, path)
            n = len(target)
            vals = [self.value(target[i] if i < n else None, e, f"{path}[{i}]")
                    for i, e in enumerate(elems)]
            target[:] = vals
            return target
        if kind == "vlist":
            target = cur if free and type(cur) is list else []
            target[:] = node[1]
            return self._claim(target, path)
        if kind == "dict":
            items = node[1]
            target = cur if free and type(cur) is dict else {}
            self._claim(target, path)
            vals = {k: self.value(target.get(k), v, f"{path}[{k!r}]") for k, v in items}
            target.clear()
            target.update(vals)
            return target
        if kind == "set":
            target = cur if free and type(cur) is set else set()
            target.clear()
            target.update(node[1])
            return self._claim(target, path)
        if kind == "obj":
            _, typ, attrs = node
            target = cur if free and type(cur) is typ else object.__new__(typ)
            self._claim(target, path)
            self.attrs(target, attrs, path)
            return target
        raise SnapshotError(f"{path}: unknown snapshot node {kind!r}")

    def attrs(self, obj, attrs: dict, path: str) -> None:
        d = vars(obj)
        for k, node in attrs.items():
            if node[0] == "keep":
                continue  # left as it is (a fresh object: unset)
            object.__setattr__(obj, k, self.value(d.get(k), node, f"{path}.{k}"))


def restore(obj, snap: tuple) -> None:
    """Put the state captured by :func:`capture` back into ``obj`` (in place)."""
    if not (isinstance(snap, tuple) and snap and snap[0] == "root"):
        raise SnapshotError("not a snapshot made by cosim.snapshot.capture")
    _, typ, attrs = snap
    if type(obj) is not typ:
        raise SnapshotError(f"a snapshot of a {typ.__name__} cannot restore a {type(obj).__name__}")
    r = _Restore()
    r.claimed.add(id(obj))
    r.attrs(obj, attrs, "")


class Snapshottable:
    """Mixin: ``snapshot()`` / ``restore(snap)`` of the object's own state (module docstring);
    subclasses name what is not state in ``_snapshot_exclude``."""

    _snapshot_exclude: tuple[str, ...] = ()

    def snapshot(self) -> tuple:
        return capture(self)

    def restore(self, snap: tuple) -> None:
        restore(self, snap)
