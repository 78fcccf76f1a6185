"""Any mix of inputs → Frames: the one place that picks a reader for each input.

=================================  ==========================================================
input                              reader
=================================  ==========================================================
a :class:`Frame`                   itself
a :class:`dem.Simulation`          :func:`coupling.cg.frame.frame_from_simulation`
a run folder                       :func:`coupling.cg.from_vtu.read_run`
``.pvd``                           :func:`coupling.cg.from_vtu.read_pvd` + ``read_snapshot``
``.vtu``                           :func:`coupling.cg.from_vtu.read_snapshot`
any other file                     :func:`coupling.cg.from_lammps.read_lammps` (text dumps)
=================================  ==========================================================

A new input format is a ``from_<format>.py`` module returning Frames (its file reader beside its
writer in :mod:`dem.io`) and one branch here.
"""
from __future__ import annotations

import os
from pathlib import Path

from .frame import Frame, frame_from_simulation
from .from_lammps import read_lammps
from .from_vtu import read_pvd, read_run, read_snapshot

__all__ = ["load_frames"]


def load_frames(inputs, **lammps_options) -> list[Frame]:
    """Frames from any mix of: run folders, ``.pvd``, ``.vtu``, LAMMPS dump files, :class:`Frame`
    and :class:`dem.Simulation` objects (a single one or a list). ``lammps_options`` go to
    :func:`read_lammps` (``contacts`` may be a list, one per dump file)."""
    if isinstance(inputs, (str, os.PathLike, Frame)) or hasattr(inputs, "contacts") and hasattr(inputs, "scene"):
        inputs = [inputs]
    inputs = list(inputs)
    if not inputs:
        raise ValueError("no input given: give run folders, snapshot files or dump files")
    contacts = lammps_options.pop("contacts", None)
    dumps = [i for i in inputs if isinstance(i, (str, os.PathLike)) and Path(i).is_file()
             and Path(i).suffix not in (".vtu", ".pvd")]
    if isinstance(contacts, (list, tuple)):
        if len(contacts) != len(dumps):
            raise ValueError(f"{len(contacts)} contact files for {len(dumps)} dump files: give one per dump")
        cmap = {id(d): c for d, c in zip(dumps, contacts)}
    else:
        if contacts is not None and len(dumps) > 1:
            raise ValueError("one contact file for several dump files: give one per dump")
        cmap = {id(d): contacts for d in dumps}
    frames: list[Frame] = []
    for item in inputs:
        if isinstance(item, Frame):
            frames.append(item)
        elif hasattr(item, "contacts") and hasattr(item, "scene"):
            frames.append(frame_from_simulation(item))
        else:
            p = Path(item)
            if p.is_dir():
                frames.extend(read_run(p))
            elif not p.exists():
                raise FileNotFoundError(f"input {p} not found (give run folders, .pvd, .vtu or LAMMPS dump files)")
            elif p.suffix == ".pvd":
                scene = p.parent / "scene.toml"
                frames.extend(read_snapshot(f, scene=scene if scene.exists() else None, time=t)
                              for t, f in read_pvd(p))
            elif p.suffix == ".vtu":
                frames.append(read_snapshot(p))
            else:
                try:
                    frames.extend(read_lammps(p, contacts=cmap.get(id(item)), **lammps_options))
                except UnicodeDecodeError:
                    raise ValueError(f"input {p} is not a text file: give run folders, .pvd, .vtu or "
                                     f"LAMMPS text dump files (.gz too)") from None
    return frames
