"""A non-editable install outside the checkout runs on what it ships (issue 16).

A fresh virtual environment in a temporary directory (``python -m venv --without-pip``); the
running environment's pip builds cosim from a copy of what a source distribution needs
(``pyproject.toml``, ``README.md``, ``cosim/``: no ``sumo_nets/``, no top-level data; the build
leaves nothing in the checkout) and installs it there, non-editable (``pip --python NEW
install --no-deps --no-build-isolation SRC``: offline, the build backend is the running
environment's setuptools, a test dependency). The dependencies (SUMO, numpy,
numba, ...: about 1 GB) are not installed again: a ``.pth`` file in the new environment puts the
running environment's site-packages after its own, so cosim itself comes from the new
environment only (asserted), and nothing of the checkout is on its path (it runs in a
directory of its own, without ``$COSIM_NGSIM_DIR``).

There the ``cosim`` console script runs ``cosim run --duration 60`` (the packaged paper study
on the shipped ring, by name; being the installation's first run, it says that it compiles
the kernels) and ``cosim ngsim analyze`` on a shipped NGSIM extraction given by its bare name. The installed copy compiles its kernels afresh (its own numba cache): about a
minute in all.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.install

REPO = Path(__file__).resolve().parents[1]


def sh(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 600):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("fresh")
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    py = venv / "bin" / "python"
    new_site = Path(subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies from the running environment, after the new one's own site-packages
    (new_site / "zz_running_env.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "COSIM_NGSIM_DIR", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    work = base / "work"
    work.mkdir()
    src = base / "src"
    shutil.copytree(REPO / "cosim", src / "cosim",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, src / f)
    sh([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet", "--no-deps",
        "--no-build-isolation", "--no-cache-dir", str(src)], work, env)
    return venv, work, env


def test_installed_cosim_is_the_copy_in_the_new_environment(installed):
    venv, work, env = installed
    r = sh([str(venv / "bin" / "python"), "-c",
            "import cosim, cosim.scenario as s, cosim.ngsim.data as d; "
            "print(cosim.__file__); print(s.NETS_DIR); print(d.data_dir())"], work, env)
    mod, nets, ngsim = (Path(x) for x in r.stdout.split())
    for p in (mod, nets, ngsim):
        assert p.resolve().is_relative_to(venv.resolve()), p  # not the checkout's
    assert (nets / "ring_2km" / "ring_2km.net.xml").is_file()
    assert (ngsim / "README.md").is_file()


def test_cosim_run_60_s_on_the_shipped_ring(installed):
    venv, work, env = installed
    out = work / "run60"
    r = sh([str(venv / "bin" / "cosim"), "run", "--duration", "60", "--out", str(out),
            "--quiet"], work, env)
    assert "60.0 s simulated" in r.stdout
    # a fresh installation has no compiled kernels: the first run says it compiles them
    assert "compiling the simulation kernels (numba) once" in r.stderr
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] is True
    assert Path(meta["network"]).resolve().is_relative_to(venv.resolve())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["vehicles"] == 150 and summary["distance_total_km"] > 0


def test_cosim_ngsim_analyze_on_shipped_data(installed):
    venv, work, env = installed
    out = work / "ngsim"
    r = sh([str(venv / "bin" / "cosim"), "ngsim", "analyze",
            "i80_0400-0415_emd_cf_pairs_durraniu_metric.csv.gz", "--out", str(out),
            "--bootstrap", "20", "--no-figures"], work, env)
    assert "drivers: tau ~ Gamma" in r.stdout
    assert (out / "population.toml").is_file() and (out / "analysis.json").is_file()
