"""Factories for small scenes built in code (HOOMD-style snapshot factories)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

RHO_UNIT_MASS = 6.0 / math.pi  # sphere of d = 1 has m = 1
ROOT = Path(__file__).resolve().parents[1]


def run_mpi(script: Path, nproc: int, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run a Python script on `nproc` MPI ranks with this interpreter and the checkout on
    PYTHONPATH; asserts it exits 0.
    The set-up (Makefile: openmpi-bin) provides mpirun: without it this is a broken install, not a
    case to skip."""
    assert subprocess.run(["which", "mpirun"], capture_output=True).returncode == 0, \
        "mpirun not found: `make test` installs it (Debian package openmpi-bin)"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-n", str(nproc), sys.executable, str(script)]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def serial_and_two_ranks(tmp_path: Path, script: str, **names) -> dict:
    """Run the Python source ``script`` on 1 and on 2 MPI ranks; it finds the path of the .npz
    it must save in ``OUT`` (and any ``names`` as string variables) at its top. Returns
    ``{1: npz, 2: npz}``."""
    res = {}
    for nproc in (1, 2):
        out = tmp_path / f"r{nproc}.npz"
        path = tmp_path / f"run{nproc}.py"
        head = "".join(f"{k} = {str(v)!r}\n" for k, v in dict(OUT=out, **names).items())
        path.write_text(head + script)
        run_mpi(path, nproc)
        res[nproc] = np.load(out)
    return res


def write_particles(path: Path, x, v=None, omega=None, diameter=None, species=None) -> Path:
    """A particle CSV file (the scene format's columns) from arrays."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n, dim = x.shape
    axes = "xyz"[:dim]
    cols = ["id"] + list(axes)
    data = [np.arange(1, n + 1)] + [x[:, k] for k in range(dim)]
    if v is not None:
        v = np.atleast_2d(np.asarray(v, dtype=float))
        cols += ["v" + a for a in axes]
        data += [v[:, k] for k in range(dim)]
    if omega is not None:
        omega = np.atleast_2d(np.asarray(omega, dtype=float))
        names = ["wx", "wy", "wz"] if dim == 3 else ["wz"]
        cols += names
        data += [omega[:, k] for k in range(omega.shape[1])]
    if diameter is not None:
        cols.append("diameter")
        data.append(np.broadcast_to(np.asarray(diameter, dtype=float), (n,)))
    lines = [",".join(cols)]
    for k in range(n):
        row = []
        for c, col in zip(cols, data):
            row.append(str(int(col[k])) if c == "id" else repr(float(col[k])))
        if species is not None:
            row.append(species[k])
        lines.append(",".join(row))
    if species is not None:
        lines[0] += ",species"
    path.write_text("\n".join(lines) + "\n")
    return path


def scene_dict(dimension=3, lower=None, upper=None, periodic=None, gravity=None, dt=1e-4, steps=100,
               skin=0.1, normal=None, tangential=None, series_every=1, particles=None, walls=(),
               species=("grain",), density=RHO_UNIT_MASS, wall_normal=None, wall_tangential=None,
               seed=1):
    """A minimal valid scene dict (one grain species, optional floor species 'floor')."""
    d = dimension
    sc = {
        "scene": {"name": "test", "dimension": d, "engine": "soft", "seed": seed},
        "domain": {
            "lower": list(lower if lower is not None else [-5.0] * d),
            "upper": list(upper if upper is not None else [5.0] * d),
            "periodic": list(periodic if periodic is not None else [False] * d),
            "gravity": list(gravity if gravity is not None else [0.0] * d),
        },
        "species": [{"name": s, "density": density} for s in species],
        "particles": particles if particles is not None else {"count": 2},
        "interactions": [],
        "run": {"dt": dt, "steps": steps, "skin": skin},
        "output": {"series_every": series_every, "snapshots_every": 0, "checkpoint_every": 0},
    }
    it = {"species": ["grain", "grain"], "normal": normal or {"law": "linear", "stiffness": 1e5, "damping": 0.0}}
    if tangential:
        it["tangential"] = tangential
    sc["interactions"].append(it)
    if walls:
        sc["species"].append({"name": "floor", "density": 1.0})
        sc["walls"] = [dict(w) for w in walls]
        wi = {"species": ["grain", "floor"], "normal": wall_normal or it["normal"]}
        if wall_tangential or tangential:
            wi["tangential"] = wall_tangential or tangential
        sc["interactions"].append(wi)
    return sc


def linear_pair(r, tc, m_eff):
    """(k, γ) of validation case 2."""
    eta = -math.log(r) / tc
    return m_eff * (math.pi ** 2 / tc ** 2 + eta ** 2), 2.0 * m_eff * eta


@pytest.fixture
def tmp_scene(tmp_path):
    """Build a Scene from a dict and particle arrays written to a CSV in tmp_path."""
    from dem import scene_from_dict

    def make(d, x=None, v=None, omega=None, diameter=1.0):
        d = dict(d)
        if x is not None:
            write_particles(tmp_path / "p.csv", x, v, omega)
            d["particles"] = {"file": "p.csv", "species": "grain", "diameter": diameter}
        return scene_from_dict(d, base_dir=tmp_path)

    return make
