"""An X display for sumo-gui: the one in ``$DISPLAY``, else a private Xvfb started for the run.

Modelling choice (not in the spec): when ``$DISPLAY`` is unset and ``Xvfb`` is on PATH, a virtual
screen (1280x1024x24) is started for the run and stopped after it; ``allow_xvfb=False`` forbids
that (then no display is a :class:`DisplayError`). The display number is chosen by Xvfb itself
(``-displayfd``), so parallel runs do not collide.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator


class DisplayError(RuntimeError):
    """No X display for sumo-gui, and none could be started."""


XVFB_SCREEN = "1280x1024x24"


@contextlib.contextmanager
def display(allow_xvfb: bool = True, timeout: float = 10.0) -> Iterator[str]:
    """Context: ``$DISPLAY`` set for sumo-gui (children inherit it); yields its name.

    Raises
    ------
    DisplayError
        ``$DISPLAY`` unset and Xvfb not allowed, not installed, or failing to start.
    """
    current = os.environ.get("DISPLAY")
    if current:
        yield current
        return
    hint = ("set DISPLAY to an X server, or install Xvfb (Debian: apt-get install xvfb) "
            "to run sumo-gui on a virtual screen")
    if not allow_xvfb:
        raise DisplayError(f"cosim --gui: no display ($DISPLAY is unset) and Xvfb is not allowed; {hint}")
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise DisplayError(f"cosim --gui: no display ($DISPLAY is unset) and no Xvfb on PATH; {hint}")
    with tempfile.TemporaryFile() as log:
        r, w = os.pipe()
        proc = subprocess.Popen(
            [xvfb, "-displayfd", str(w), "-screen", "0", XVFB_SCREEN, "-nolisten", "tcp"],
            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=log)
        os.close(w)
        try:
            name = _read_display(r, proc, timeout)
            if name is None:
                log.seek(0)
                err = log.read().decode(errors="replace").strip().splitlines()[-3:]
                raise DisplayError(f"cosim --gui: no display and Xvfb failed to start: "
                                   f"{' | '.join(err) or 'no output'}")
            os.environ["DISPLAY"] = name
            try:
                yield name
            finally:
                os.environ.pop("DISPLAY", None)
        finally:
            os.close(r)
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _read_display(fd: int, proc: subprocess.Popen, timeout: float) -> str | None:
    import select

    buf = b""
    while not buf.endswith(b"\n"):
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return None
        chunk = os.read(fd, 64)
        if not chunk:  # Xvfb exited
            return None
        buf += chunk
    if proc.poll() is not None:
        return None
    return ":" + buf.decode().strip()
