"""Stopping runs cleanly: SIGINT and SIGTERM end a run, a study or a sweep the same way.

One process-wide stop request (:func:`request`, :func:`requested`). The engine checks it before
SUMO starts and after every step (:func:`check` raises :class:`Interrupted`), so a run in flight
stops at the next step, writes what it did marked ``interrupted`` and returns. Nothing else
happens inside a signal handler: no I/O, no exception thrown into libsumo or into a write.

- :func:`handling_signals` (the ``cosim`` command, the main thread): the first SIGINT or SIGTERM
  requests the stop; a second one raises :class:`KeyboardInterrupt` at once (a hard stop: the
  run's private directory is removed, its previous results stay as they were).
- Dask workers: the client broadcasts the stop with ``client.run(stop_token, token)`` (every
  sweep or study has its own token); a run of that token in flight stops at its next step and
  a queued one does not start (:func:`begin_task`). Workers of the local cluster also get
  :func:`install_worker_handlers`: a Ctrl-C in the terminal reaches the whole process group, and
  those workers then stop their run the same way instead of dying with a traceback.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator

_STOP = threading.Event()
_REASON: list[str | None] = [None]
_LOCK = threading.Lock()
_TASK_TOKEN: list[str | None] = [None]
_STOPPED_TOKENS: set[str] = set()
_CANCELLED_TOKENS: set[str] = set()

is_set = _STOP.is_set
"""the cheap test the engine makes after every step"""


class Interrupted(Exception):  # noqa: N818 - it is what happened, not an error
    """The run was asked to stop (a signal, or the study/sweep it belongs to was stopped)."""

    def __init__(self, reason: str | None = None):
        self.reason = reason or "stop requested"
        super().__init__(self.reason)


def request(reason: str) -> None:
    """Ask every run of this process to stop at its next step."""
    with _LOCK:
        if _REASON[0] is None:
            _REASON[0] = reason
        _STOP.set()


def requested() -> str | None:
    """The reason of the stop request (e.g. ``"SIGTERM"``), None when none."""
    return _REASON[0] if _STOP.is_set() else None


def reset() -> None:
    with _LOCK:
        _REASON[0] = None
        _STOP.clear()


def check() -> None:
    """Raise :class:`Interrupted` when a stop was requested."""
    if _STOP.is_set():
        raise Interrupted(_REASON[0])


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


@contextlib.contextmanager
def handling_signals(restore: bool = True) -> Iterator[None]:
    """SIGINT/SIGTERM -> :func:`request` (first), :class:`KeyboardInterrupt` (second).

    Only in the main thread (elsewhere a no-op). On exit the previous handlers come back
    (``restore``), or, for the ``cosim`` command about to exit, SIGINT/SIGTERM are ignored
    (``SIG_IGN``, which Python's finalization keeps: a late signal while the interpreter shuts
    down, flushes stdout, unloads libsumo, does not turn a finished run into a killed process).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):  # noqa: ARG001
        if _STOP.is_set():
            raise KeyboardInterrupt(f"second {signal_name(signum)}")
        request(signal_name(signum))

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if restore else signal.SIG_IGN)


# ---------------------------------------------------------------------- Dask workers
def begin_task(token: str | None) -> bool:
    """A run of ``token`` starts in this worker; False when that token was stopped already."""
    with _LOCK:
        if token is not None and (token in _STOPPED_TOKENS or token in _CANCELLED_TOKENS):
            return False
        _TASK_TOKEN[0] = token
        _REASON[0] = None
        _STOP.clear()
        return True


def end_task() -> None:
    with _LOCK:
        _TASK_TOKEN[0] = None
        _REASON[0] = None
        _STOP.clear()


def stop_token(token: str, reason: str = "stopped by the client") -> int:
    """Run on every worker (``client.run``): stop the run of ``token`` in flight, refuse the
    queued ones. Returns this worker's pid (for the record)."""
    with _LOCK:
        _STOPPED_TOKENS.add(token)
        if _TASK_TOKEN[0] == token:
            if _REASON[0] is None:
                _REASON[0] = reason
            _STOP.set()
    return os.getpid()


def install_worker_handlers() -> int:
    """Run on the local cluster's workers (``client.run``, on the worker's main thread): a
    SIGINT or SIGTERM stops the run in flight like :func:`stop_token`; with no run in flight
    SIGINT is ignored (the client closes the cluster) and SIGTERM ends the process as usual."""
    if threading.current_thread() is not threading.main_thread():
        return -1

    def handler(signum, frame):  # noqa: ARG001
        with _LOCK:
            busy = _TASK_TOKEN[0] is not None
            if busy:
                if _REASON[0] is None:
                    _REASON[0] = signal_name(signum)
                _STOP.set()
        if not busy and signum == signal.SIGTERM:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return os.getpid()
