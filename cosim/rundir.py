"""Output directories as transactions: a lock, a private directory, a move into place.

A run whose outputs go to ``DIR`` (= ``PARENT/NAME``) uses, in ``PARENT``:

- ``.NAME.lock``: the lock, ``flock``-ed by the one writer for as long as it runs (JSON: pid,
  host, start time, command). A second writer is refused with :class:`OutputLocked` (one line,
  exit 2). The kernel releases a ``flock`` when its process dies, however it dies, so "held"
  means "its holder is alive" (on one machine; over NFS only as far as its locks work).
- ``.NAME.cosim-<pid>-<random>/``: the private directory the run writes into (SUMO's own
  temporary files in it as well). Hidden names: ``PARENT/*`` globs and Parquet datasets skip them.
- ``NAME/``: the run, moved into place when it ends (complete, or marked incomplete) with one
  rename (``renameat2(RENAME_EXCHANGE)`` when an old run is replaced, then the old one is
  deleted). So ``DIR`` only ever holds a whole run: never two runs mixed, never half written.

Replacing: a finished (complete) run in ``DIR`` is replaced only with ``overwrite`` (``--force``)
and then only when the new run has simulated at least one step; a new run that fails before
that is discarded and the old one stays. An incomplete run (interrupted, failed, abandoned) is
replaced by the next one. ``DIR`` must be new, empty, or a cosim run: a directory with other
content is refused (it would be replaced).

States (:func:`inspect_run`, ``cosim status``): ``missing`` (nothing there), ``complete``,
``interrupted`` (stopped by a signal, outputs readable), ``failed`` (an error stopped it,
outputs readable), ``running`` (the lock is held: a live writer), ``abandoned`` (a writer died
without a word, e.g. SIGKILL or a power cut: its private directory or a ``running`` metadata file
is there and nobody holds the lock). The next writer of ``DIR`` removes an abandoned private
directory (and says so); ``study`` and ``sweep`` redo every run that is not ``complete``.

:func:`check_out_path` and :func:`check_scenario` are the checks made before any work (one
line, exit 2, nothing written): the path is a file, under a file or not writable; the duration
is shorter than one step; the network (:func:`cosim.scenario.validate_network`, where every
network check lives).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import secrets
import shutil
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.config import ConfigError

PRIVATE_TAG = ".cosim-"
STATES = ("missing", "complete", "interrupted", "failed", "running", "abandoned", "unknown")


class OutputLocked(ConfigError):
    """Another live process writes into this directory."""


class OutputExists(ConfigError):
    """The directory holds a finished run and replacing it was not asked for."""


# ---------------------------------------------------------------------- paths
def lock_path(final: str | Path) -> Path:
    p = Path(final).absolute()
    return p.parent / f".{p.name}.lock"


def private_dirs(final: str | Path) -> list[Path]:
    """The private directories of writers of ``final`` (live or dead)."""
    p = Path(final).absolute()
    if not p.parent.is_dir():
        return []
    prefix = f".{p.name}{PRIVATE_TAG}"
    return sorted(q for q in p.parent.iterdir() if q.name.startswith(prefix) and q.is_dir())


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# ---------------------------------------------------------------------- the lock
class Lock:
    """An exclusive ``flock`` on a file; the file is removed when released."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.fd: int | None = None

    @property
    def held(self) -> bool:
        return self.fd is not None

    def acquire(self, field_name: str, value: str, attempts: int = 5) -> None:
        """Take the lock or raise :class:`OutputLocked` naming the holder."""
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "argv": sys.argv[:8]}
        for attempt in range(attempts):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                if attempt + 1 < attempts:  # a reader may hold it for a moment (holder())
                    time.sleep(0.05)
                    continue
                h = holder(self.path) or {}
                who = f"pid {h.get('pid', '?')} on {h.get('host', '?')} since {h.get('started', '?')}"
                raise OutputLocked(field_name, value, f"is being written by another cosim "
                                   f"process ({who}); wait for it or choose another "
                                   "directory") from None
            try:  # the previous holder may have removed the file between open and flock
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, (json.dumps(info) + "\n").encode())
            self.fd = fd
            return
        raise OutputLocked(field_name, value, "its lock file keeps changing; another cosim "
                           "process is starting and stopping there")

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        os.close(self.fd)
        self.fd = None


def holder(path: str | Path) -> dict[str, Any] | None:
    """The lock file's content when a live process holds it, else None."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                data = json.loads(os.read(fd, 65536).decode() or "{}")
            except ValueError:
                data = {}
            return data if isinstance(data, dict) else {}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- states
@dataclass
class RunState:
    status: str
    """one of :data:`STATES`"""
    path: Path
    detail: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        return f"{self.path}: {self.status}" + (f" ({self.detail})" if self.detail else "")


def _final_state(p: Path) -> RunState:
    if not p.exists():
        return RunState("missing", p)
    if not p.is_dir():
        return RunState("unknown", p, "not a directory")
    meta = _read_json(p / "metadata.json")
    if meta is None:
        if not any(p.iterdir()):
            return RunState("missing", p, "empty directory")
        return RunState("unknown", p, "no metadata.json: not a cosim run")
    status = str(meta.get("status", ""))
    sim = meta.get("simulated_time_s")
    at = f"stopped at t = {sim} s" if sim is not None else ""
    if meta.get("complete") is True:
        return RunState("complete", p, f"{sim} s simulated", meta)
    if status == "interrupted":
        why = meta.get("stop_reason")
        return RunState("interrupted", p, ", ".join(x for x in (at, why) if x), meta)
    if status.startswith("failed"):
        return RunState("failed", p, ", ".join(x for x in (at, status[len("failed"):].lstrip(": "))
                                               if x), meta)
    if status == "running":  # written by a writer that is gone (no private directory then)
        return RunState("abandoned", p, "metadata says running but no process holds its lock",
                        meta)
    return RunState("unknown", p, f"status {status!r}", meta)


def inspect_run(final: str | Path) -> RunState:
    """What ``final`` holds now (see the module docstring for the states)."""
    p = Path(final).absolute()
    h = holder(lock_path(p))
    if h is not None:
        return RunState("running", p, f"pid {h.get('pid', '?')} on {h.get('host', '?')} since "
                                      f"{h.get('started', '?')}")
    stale = private_dirs(p)
    state = _final_state(p)
    if stale:
        meta = _read_json(stale[-1] / "metadata.json") or {}
        prev = f"; {p.name} itself: {state.status}" if state.status != "missing" else ""
        return RunState("abandoned", p, f"a writer died without finishing ({stale[-1].name}, "
                        f"started as pid {_pid_of(stale[-1])}){prev}", meta)
    return state


def _pid_of(private: Path) -> str:
    rest = private.name.split(PRIVATE_TAG, 1)[-1]
    return rest.split("-", 1)[0]


# ---------------------------------------------------------------------- checks before work
def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists():
        if q.parent == q:
            break
        q = q.parent
    return q


def _probe_writable(d: Path) -> str | None:
    try:
        fd, name = tempfile.mkstemp(prefix=".cosim-probe-", dir=d)
    except OSError as err:
        return err.strerror or str(err)
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return None


def check_out_path(path: str | Path, field_name: str = "--out", run: bool = True) -> None:
    """The output path is usable: not a file, not under a file, writable; for a run directory
    (``run``) also new, empty or a cosim run. Raises :class:`ConfigError`; writes nothing."""
    raw = str(path)
    p = Path(path).expanduser().absolute()
    if p.exists() and not p.is_dir():
        raise ConfigError(field_name, raw, "is a file; give a directory (new or a cosim run)")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ConfigError(field_name, raw, f"is under {base}, which is a file, not a directory")
    # a run directory is replaced through its parent; a study writes inside its directory
    where = base if (not run or base != p) else p.parent
    why = _probe_writable(where)
    if why is not None:
        raise ConfigError(field_name, raw, f"is not writable ({where}: {why})")
    if run and p.is_dir() and _final_state(p).status == "unknown" and any(p.iterdir()):
        raise ConfigError(field_name, raw, "is a directory that does not hold a cosim run "
                          "(no metadata.json); give a new or empty directory, it would be "
                          "replaced")


def check_scenario(sc) -> None:
    """Checks of a validated scenario that need more than its own fields: the duration covers
    at least one step; the network (every check of :func:`cosim.scenario.validate_network`)."""
    from cosim.scenario import validate_network

    if sc.duration < sc.step_length * (1 - 1e-9):
        raise ConfigError("duration", sc.duration, f"must be at least one step "
                          f"(step_length = {sc.step_length:g} s)")
    validate_network(sc)


def preflight(sc, out: str | Path | None, overwrite: bool = False,
              field_name: str = "--out") -> None:
    """Every check before a run starts (scenario, network, output directory); writes nothing.
    A finished run in ``out`` without ``overwrite`` is refused (:class:`OutputExists`)."""
    check_scenario(sc)
    if out is None:
        return
    check_out_path(out, field_name)
    if not overwrite:
        _refuse_finished(Path(out).expanduser().absolute(), field_name, str(out))
    h = holder(lock_path(Path(out).expanduser().absolute()))
    if h is not None:
        raise OutputLocked(field_name, str(out), f"is being written by another cosim process "
                           f"(pid {h.get('pid', '?')} on {h.get('host', '?')} since "
                           f"{h.get('started', '?')}); wait for it or choose another directory")


def _refuse_finished(p: Path, field_name: str, raw: str) -> None:
    if _final_state(p).status == "complete":
        raise OutputExists(field_name, raw, "holds a finished run; give --force to replace it "
                           "(it is replaced only once the new run has results) or choose "
                           "another directory")


# ---------------------------------------------------------------------- moving into place
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False when not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    r = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if r == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def move_into_place(src: Path, dst: Path) -> None:
    """``src`` becomes ``dst``; an old ``dst`` is swapped out atomically and deleted."""
    if not dst.exists() or (dst.is_dir() and not any(dst.iterdir())):
        os.replace(src, dst)  # a directory replaces an empty directory in one rename
        return
    if _exchange(src, dst):
        shutil.rmtree(src, ignore_errors=True)  # src now holds the old run
        return
    old = dst.with_name(f".{dst.name}{PRIVATE_TAG}old-{os.getpid()}")
    os.replace(dst, old)
    os.replace(src, dst)
    shutil.rmtree(old, ignore_errors=True)


# ---------------------------------------------------------------------- the transaction
class RunDir:
    """One writer's transaction on a run directory (see the module docstring).

    ``open()`` checks the path, takes the lock, removes abandoned private directories, refuses
    a finished run unless ``overwrite`` and creates :attr:`work`; the run writes into
    :attr:`work`; then ``commit(produced)`` moves it into place or ``abort()`` throws it away.
    """

    def __init__(self, final: str | Path, overwrite: bool = False, field_name: str = "--out"):
        self.raw = str(final)
        self.final = Path(final).expanduser().absolute()
        self.overwrite = overwrite
        self.field_name = field_name
        self.lock = Lock(lock_path(self.final))
        self.work: Path | None = None
        self.abandoned: list[str] = []
        """what the previous writers that died left (removed by :meth:`open`)"""
        self.previous = "missing"
        """the state of ``final`` when opened"""
        self.kept_previous = False
        """True when commit kept a finished run (the new one produced nothing)"""
        self.committed = False

    def open(self) -> RunDir:
        if self.work is not None:
            return self
        check_out_path(self.final, self.field_name)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.lock.acquire(self.field_name, self.raw)
        try:
            for d in private_dirs(self.final):  # under our lock nobody else writes: dead writers
                self.abandoned.append(f"{d.name} (pid {_pid_of(d)})")
                shutil.rmtree(d, ignore_errors=True)
            state = _final_state(self.final)
            self.previous = "abandoned" if self.abandoned and state.status == "missing" \
                else state.status
            if state.status == "complete" and not self.overwrite:
                _refuse_finished(self.final, self.field_name, self.raw)
            if state.status == "unknown" and self.final.is_dir() and any(self.final.iterdir()):
                check_out_path(self.final, self.field_name)  # raises: not a cosim run
            # os.mkdir, not mkdtemp: the run directory gets the usual permissions (umask)
            work = self.final.parent / (f".{self.final.name}{PRIVATE_TAG}{os.getpid()}-"
                                        f"{secrets.token_hex(4)}")
            os.mkdir(work)
            self.work = work
        except BaseException:
            self.lock.release()
            raise
        return self

    def commit(self, produced: bool = True) -> bool:
        """Move :attr:`work` into place (True), or keep a finished run when the new one
        ``produced`` nothing (False). Releases the lock."""
        assert self.work is not None, "RunDir.commit before open"
        try:
            if not produced and _final_state(self.final).status == "complete":
                shutil.rmtree(self.work, ignore_errors=True)
                self.kept_previous = True
                return False
            move_into_place(self.work, self.final)
            self.committed = True
            return True
        except BaseException:
            shutil.rmtree(self.work, ignore_errors=True)
            raise
        finally:
            self.work = None
            self.lock.release()

    def abort(self) -> None:
        """Throw the private directory away (``final`` untouched); release the lock."""
        try:
            if self.work is not None:
                shutil.rmtree(self.work, ignore_errors=True)
        finally:
            self.work = None
            self.lock.release()

    def __enter__(self) -> RunDir:
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.work is not None:
            if exc_type is None:
                self.commit()
            else:
                self.abort()


class DirLock:
    """The lock of a study, compare or sweep directory (``PARENT/.NAME.lock``), a context
    manager: a second study into the same directory is refused while the first runs."""

    def __init__(self, out: str | Path, field_name: str = "--out"):
        self.raw = str(out)
        self.field_name = field_name
        self.lock = Lock(lock_path(Path(out).expanduser().absolute()))

    def __enter__(self) -> DirLock:
        Path(self.raw).expanduser().absolute().parent.mkdir(parents=True, exist_ok=True)
        self.lock.acquire(self.field_name, self.raw)
        return self

    def __exit__(self, *exc) -> None:
        self.lock.release()
