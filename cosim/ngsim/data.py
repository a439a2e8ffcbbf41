"""Where the NGSIM I-80 extractions cosim ships live: ``cosim/data/ngsim/`` (package data, with
its README: provenance and what to cite); ``$COSIM_NGSIM_DIR`` points elsewhere."""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path


def data_dir() -> Path:
    """The NGSIM data directory: ``$COSIM_NGSIM_DIR``, else the package's ``data/ngsim``."""
    env = os.environ.get("COSIM_NGSIM_DIR")
    return (Path(env) if env else Path(str(files("cosim") / "data" / "ngsim"))).resolve()
