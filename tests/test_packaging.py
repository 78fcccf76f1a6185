"""A wheel built from the tree works away from the checkout.

The tree is copied without its build artefacts, built with ``pip wheel --no-deps
--no-build-isolation``, installed (``--no-deps``) into a fresh venv made from the interpreter
behind this one with ``--system-site-packages`` (Debian's numpy/numba, as the Makefile does;
``--no-index`` everywhere: nothing is downloaded), and
run from a folder outside the checkout with no PYTHONPATH: ``grainbridge run`` on a bundled
reference scene by name and ``grainbridge demo cooling --quick``. Nothing is skipped: a package, a
scene or a particle file missing from the wheel fails here.

Cost, measured on the 2-core development machine: about 65 s in all. Copy, build and install take
5 s; the rest is Numba compiling the installed kernels afresh (their cache is the new venv's):
30 s for the run (the soft-sphere kernels), 25 s more for the cooling demo (the event-driven
kernels; the soft ones are cached by then; alone the demo takes about 55 s).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BASE_PYTHON = Path(sys.base_prefix) / "bin" / "python3"     # /usr/bin/python3 on Debian


def _artefacts(folder, names):
    """What a build, a run or the venv leaves in the tree (.gitignore): not copied."""
    rel = Path(folder).relative_to(ROOT).as_posix()
    skip = {n for n in names if n in ("__pycache__", ".pytest_cache")
            or n.endswith((".egg-info", ".whl", ".pyc", ".nbi", ".nbc"))}
    top = {".": {".git", ".venv", ".debian13", "build", "dist", "out"}, "benchmarks": {"work"}}.get(rel, set())
    return skip | (top & set(names))


def _run(cmd, cwd, timeout=900):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r.stdout


@pytest.mark.slow      # builds and installs a wheel in a fresh venv: 96 s in CI (make test-slow, CI)
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=_artefacts)
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index",
          "-w", dist, src], cwd=tmp_path)
    wheel, = dist.glob("grainbridge-*.whl")

    # every package and every scene file of the tree is in the wheel
    names = set(zipfile.ZipFile(wheel).namelist())
    for top in ("dem", "continuum", "coupling"):
        for init in (ROOT / top).rglob("__init__.py"):
            assert init.relative_to(ROOT).as_posix() in names, f"{init.parent.relative_to(ROOT)} not in the wheel"
    scenes = ROOT / "dem" / "data" / "scenes"
    data = [p.relative_to(ROOT).as_posix() for p in scenes.rglob("*") if p.is_file()]
    assert any(d.endswith(".toml") for d in data) and any(d.endswith(".csv") for d in data)
    assert not set(data) - names, f"not in the wheel: {sorted(set(data) - names)}"
    configs = [p.relative_to(ROOT).as_posix() for p in (ROOT / "coupling" / "calibrate" / "configs").glob("*.toml")]
    assert configs and not set(configs) - names, f"calibrate's example configs not all in the wheel: {configs}"

    venv = tmp_path / "venv"
    _run([BASE_PYTHON, "-m", "venv", "--system-site-packages", venv], cwd=tmp_path)
    _run([venv / "bin" / "python", "-m", "pip", "install", "-q", "--no-deps", "--no-index", wheel], cwd=tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([venv / "bin" / "python", "-c", "import coupling, dem; print(dem.__file__, coupling.__file__)"],
                 cwd=work)
    assert all(Path(p).is_relative_to(venv) for p in where.split()), where    # not the checkout's

    gb = venv / "bin" / "grainbridge"
    assert "collision_r09" in _run([gb, "run", "--help"], cwd=work)
    out = _run([gb, "run", "collision_r09", "--steps", "50", "--out", work / "run", "--quiet"], cwd=work)
    assert "50 steps" in out
    assert (work / "run" / "series.csv").is_file() and (work / "run" / "checkpoint.h5").is_file()

    out = _run([gb, "demo", "cooling", "--quick", "--out", work / "cooling", "--quiet"], cwd=work)
    assert f"picture: {work / 'cooling' / 'cooling.png'}" in out
    assert (work / "cooling" / "cooling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
