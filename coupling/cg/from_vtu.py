"""Frames from our own snapshots: ``particles_*.vtu`` files, their ``particles.pvd`` series and
run folders. The file format — read and written by meshio — is :mod:`dem.io.vtk`; this module adds
what a Frame needs beyond the file: the box, periodic axes, dimension and gravity from the run
folder's resolved ``scene.toml``, and the times from the ``.pvd``.

``read_snapshot(path, scene=None, time=None) -> Frame``   one ``.vtu``
``read_pvd(path) -> [(time, Path)]``                      the series, paths resolved
``read_run(folder) -> [Frame]``                           every snapshot of a run folder
"""
from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path
from typing import Optional

import numpy as np

from dem.io import read_pvd as _read_pvd_entries
from dem.io import read_vtu

from .frame import Frame, _pad3, _vec3

__all__ = ["read_snapshot", "read_pvd", "read_run"]


def _find_scene_toml(p: Path) -> Optional[Path]:
    for folder in (p.parent, p.parent.parent):
        cand = folder / "scene.toml"
        if cand.exists():
            return cand
    return None


def _domain_from_scene(scene_path: Path) -> dict:
    """lower, upper, periodic, dimension, gravity, dt of a resolved scene.toml."""
    with open(scene_path, "rb") as f:
        t = tomllib.load(f)
    try:
        dim = int(t["scene"]["dimension"])
        dom = t["domain"]
        return dict(dimension=dim, lower=_pad3(dom["lower"]), upper=_pad3(dom["upper"], 1.0),
                    periodic=np.array(list(dom["periodic"]) + [False] * (3 - dim), dtype=bool),
                    gravity=_pad3(dom.get("gravity", [0.0] * dim)),
                    dt=float(t.get("run", {}).get("dt") or 0.0))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{scene_path}: not a resolved scene (missing or bad key {exc})") from None


def read_snapshot(path, scene=None, time: Optional[float] = None) -> Frame:
    """Read one of our ``particles_*.vtu`` snapshots (:func:`dem.io.read_vtu`).

    The domain (box, periodic axes, dimension, gravity) comes from ``scene`` (a path to a
    scene.toml or a :class:`dem.Scene`), else from the run folder's ``scene.toml`` (beside the
    file or one folder up). Point data id, radius, mass, velocity, angular_velocity, species;
    the line cells are the contacts (force on the first point from the second, branch,
    contact_kind; wall contacts are lines (i, i)). ``time`` defaults to step × dt.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"snapshot {p} not found")
    if scene is None:
        sp = _find_scene_toml(p)
        if sp is None:
            raise FileNotFoundError(f"{p}: no scene.toml beside it or one folder up (the run folder's "
                                    f"resolved scene gives the box); pass scene=...")
        dom = _domain_from_scene(sp)
    elif isinstance(scene, (str, os.PathLike)):
        dom = _domain_from_scene(Path(scene))
    else:
        d = scene.dimension
        dom = dict(dimension=d, lower=_pad3(scene.lower), upper=_pad3(scene.upper, 1.0),
                   periodic=np.array(list(scene.periodic) + [False] * (3 - d), dtype=bool),
                   gravity=_pad3(scene.gravity), dt=float(scene.run.dt or 0.0))
    points, pdata, lines, cdata = read_vtu(p)
    n = points.shape[0]
    for key in ("id", "radius", "mass", "velocity"):
        if key not in pdata:
            raise ValueError(f"{p}: point data {key!r} missing (a grainbridge snapshot has id, radius, "
                             f"mass, velocity, angular_velocity, species)")
    contacts = None
    if "force" in cdata and "branch" in cdata:
        m = lines.shape[0]
        kind = (cdata["contact_kind"].astype(np.int64) if "contact_kind" in cdata
                else np.zeros(m, np.int64))
        contacts = dict(ij=lines.astype(np.int64), force=np.asarray(cdata["force"], np.float64).reshape(-1, 3),
                        branch=np.asarray(cdata["branch"], np.float64).reshape(-1, 3), kind=kind)
    step_m = re.search(r"_(\d+)\.vtu$", p.name)
    step = int(step_m.group(1)) if step_m else 0
    if time is None:
        time = step * dom["dt"]
    vel = np.asarray(pdata["velocity"], np.float64).reshape(n, -1)
    om = pdata.get("angular_velocity")
    return Frame(x=points, v=_vec3(vel, n), omega=None if om is None else _vec3(np.reshape(om, (n, -1)), n),
                 radius=np.asarray(pdata["radius"], np.float64), mass=np.asarray(pdata["mass"], np.float64),
                 ids=np.asarray(pdata["id"], np.int64),
                 species=np.asarray(pdata.get("species", np.zeros(n)), np.int64),
                 lower=dom["lower"], upper=dom["upper"], periodic=dom["periodic"],
                 dimension=dom["dimension"], time=float(time), step=step, contacts=contacts,
                 has_walls=contacts is not None, gravity=dom["gravity"], source=str(p),
                 columns=tuple(pdata))


def read_pvd(path) -> list[tuple[float, Path]]:
    """(time, .vtu path) entries of a ParaView collection, in file order; the paths resolved
    against the .pvd's folder (:func:`dem.io.read_pvd` gives them as written)."""
    p = Path(path)
    return [(t, p.parent / f) for t, f in _read_pvd_entries(p)]


def read_run(folder) -> list[Frame]:
    """Every snapshot of a run folder (``particles.pvd`` + ``snapshots/*.vtu`` + ``scene.toml``)."""
    d = Path(folder)
    pvd = d / "particles.pvd"
    if not pvd.exists():
        raise FileNotFoundError(f"{d} has no particles.pvd: run the scene with output.snapshots_every > 0 "
                                f"(or give .vtu files)")
    scene = d / "scene.toml"
    if not scene.exists():
        raise FileNotFoundError(f"{d} has no scene.toml (the resolved scene gives the box)")
    entries = read_pvd(pvd)
    if not entries:
        raise ValueError(f"{pvd} lists no snapshots")
    return [read_snapshot(f, scene=scene, time=t) for t, f in entries]
