"""Where the NGSIM I-80 extractions the project ships live (``data/ngsim/`` of the repository,
with their README: provenance and what to cite); ``$COSIM_NGSIM_DIR`` points elsewhere."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def data_dir() -> Path:
    """The NGSIM data directory: ``$COSIM_NGSIM_DIR``, else ``data/ngsim`` of the repository."""
    env = os.environ.get("COSIM_NGSIM_DIR")
    return (Path(env) if env else REPO_ROOT / "data" / "ngsim").resolve()
