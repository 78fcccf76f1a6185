"""The Frame: one snapshot of particles (and contacts) and its domain — what every reader returns
and every sum reads.

``Frame``                          positions, velocities, spins, radii, masses, ids, species,
                                   contacts (pairs and walls), box, periodic axes, dimension, time
``frame_from_arrays(x, ...)``      a Frame from plain arrays (data from anywhere)
``frame_from_simulation(sim)``     the current state of a live :class:`dem.Simulation`

Readers of files are one module per format beside it: :mod:`coupling.cg.from_vtu` (our
snapshots, run folders) and :mod:`coupling.cg.from_lammps` (LAMMPS/LIGGGHTS dumps);
:func:`coupling.cg.inputs.load_frames` picks the reader for each input.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np

from dem.state import pad3, wrapped_positions

__all__ = ["Frame", "frame_from_arrays", "frame_from_simulation", "INERTIA_FACTOR"]

#: moment of inertia factor I = q m a² (solid sphere, solid disk), as in dem.state
INERTIA_FACTOR = {3: 2.0 / 5.0, 2: 1.0 / 2.0}
#: what each quantity is read from (for error messages)
_QUANTITY_COLUMNS = {
    "mass": "mass (or a particle density: density=... / --density)",
    "velocity": "vx, vy, vz",
    "omega": "omegax, omegay, omegaz",
    "radius": "radius or diameter",
    "contacts": "contacts (force and branch vectors: grainbridge snapshots carry them; for a LAMMPS "
                "dump give a dump local file with patom1 patom2 fx fy fz)",
    "wall_contacts": "wall contacts (only grainbridge snapshots carry them)",
}


@dataclass
class Frame:
    """One snapshot: particles, their contacts and the domain.

    x (N, 3) positions [L] (any periodic image); v, omega (N, 3) [L/T], [1/T]; radius, mass (N,);
    ids (N,) int64; species (N,) int. Arrays the source does not have are None (``missing``
    names what would provide them). ``contacts``: dict ``ij`` (M, 2) particle indices, ``force``
    (M, 3) on the first from the second (normal + tangential), ``branch`` (M, 3) = x_i − x_j
    (minimum image) or x_i − contact point for wall contacts, ``kind`` (M,) 0 pair, 1 + w wall w;
    ``has_walls`` says whether wall contacts are recorded at all. lower, upper (3,), periodic (3,)
    bool, dimension 2 or 3 (2D: z unused, masses per unit thickness).
    """
    x: np.ndarray
    v: Optional[np.ndarray]
    omega: Optional[np.ndarray]
    radius: Optional[np.ndarray]
    mass: Optional[np.ndarray]
    ids: np.ndarray
    species: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    periodic: np.ndarray
    dimension: int = 3
    time: float = 0.0
    step: int = 0
    contacts: Optional[dict] = None
    has_walls: bool = False
    gravity: Optional[np.ndarray] = None
    source: str = "(memory)"
    columns: tuple = ()

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def has(self, quantity: str) -> bool:
        if quantity == "contacts":
            return self.contacts is not None
        if quantity == "wall_contacts":
            return self.contacts is not None and self.has_walls
        return getattr(self, {"velocity": "v"}.get(quantity, quantity)) is not None

    def require(self, quantity: str, field_name: str) -> None:
        """Raise ValueError naming the field, the missing columns and what the source has."""
        if self.has(quantity):
            return
        have = f" (it has the columns {' '.join(self.columns)})" if self.columns else ""
        raise ValueError(f"field {field_name!r} needs {_QUANTITY_COLUMNS[quantity]}: "
                         f"{self.source} has none{have}")

    @property
    def volume(self) -> np.ndarray:
        """Particle volumes 4/3 π a³ (3D) or areas π a² (2D) [L^D]."""
        a = self.radius
        return (4.0 / 3.0) * np.pi * a ** 3 if self.dimension == 3 else np.pi * a ** 2

    @property
    def inertia(self) -> np.ndarray:
        """Moments of inertia q m a² [M L²] (q = 2/5 spheres, 1/2 disks)."""
        return INERTIA_FACTOR[self.dimension] * self.mass * self.radius ** 2


def _pad3(v, fill=0.0) -> np.ndarray:
    return pad3(list(v), fill)


def _vec3(a, n) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    out = np.zeros((n, 3))
    out[:, : a.shape[1]] = a
    return out


def frame_from_arrays(x, lower, upper, periodic, radius=None, mass=None, v=None, omega=None,
                      contacts: Optional[Mapping] = None, dimension: int = 3, time: float = 0.0,
                      ids=None, has_walls: Optional[bool] = None, source: str = "(arrays)") -> Frame:
    """A :class:`Frame` from plain arrays (positions (N, D), box corners, periodic flags; radius,
    mass scalars or (N,); v, omega (N, D); contacts a dict ij, force, branch[, kind])."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    n = x.shape[0]
    if dimension not in (2, 3):
        raise ValueError(f"dimension = {dimension!r}: allowed 2 or 3")

    def per_particle(a, name):
        if a is None:
            return None
        a = np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()
        if np.any(~np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"{name} must be finite and >= 0")
        return a

    cont = None
    if contacts is not None:
        ij = np.asarray(contacts["ij"], dtype=np.int64).reshape(-1, 2)
        cont = dict(ij=ij, force=_vec3(np.reshape(contacts["force"], (len(ij), -1)), len(ij)),
                    branch=_vec3(np.reshape(contacts["branch"], (len(ij), -1)), len(ij)),
                    kind=np.asarray(contacts.get("kind", np.zeros(len(ij))), dtype=np.int64).reshape(-1))
        if ij.size and (ij.min() < 0 or ij.max() >= n):
            raise ValueError(f"contacts ij refer to particles {ij.min()}..{ij.max()}, allowed 0..{n - 1}")
    return Frame(x=_vec3(x, n), v=None if v is None else _vec3(np.atleast_2d(v), n),
                 omega=None if omega is None else _vec3(np.atleast_2d(omega), n),
                 radius=per_particle(radius, "radius"), mass=per_particle(mass, "mass"),
                 ids=np.arange(1, n + 1, dtype=np.int64) if ids is None else np.asarray(ids, np.int64),
                 species=np.zeros(n, np.int64), lower=_pad3(lower), upper=_pad3(upper, 1.0),
                 periodic=np.array(list(periodic) + [False] * (3 - len(periodic)), dtype=bool),
                 dimension=dimension, time=float(time), contacts=cont,
                 has_walls=(cont is not None) if has_walls is None else has_walls, source=source)


def frame_from_simulation(sim) -> Frame:
    """The current state of a :class:`dem.Simulation` (positions folded into the box, contacts
    from ``sim.contacts()``)."""
    sc = sim.scene
    p = sim.state
    d = sc.dimension
    lower = _pad3(sc.lower)
    upper = _pad3(sc.upper, 1.0)
    periodic = np.array(list(sc.periodic) + [False] * (3 - d), dtype=bool)
    c = sim.contacts()
    contacts = dict(ij=np.asarray(c["ij"], dtype=np.int64).reshape(-1, 2),
                    force=np.asarray(c["force"], dtype=np.float64).reshape(-1, 3),
                    branch=np.asarray(c["branch"], dtype=np.float64).reshape(-1, 3),
                    kind=np.asarray(c["kind"], dtype=np.int64).reshape(-1))
    return Frame(x=wrapped_positions(p.x, lower, upper, periodic), v=p.v.copy(), omega=p.omega.copy(),
                 radius=p.radius.copy(), mass=p.mass.copy(), ids=p.ids.copy(),
                 species=p.species.copy(), lower=lower, upper=upper, periodic=periodic, dimension=d,
                 time=float(sim.time), step=int(sim.step_count), contacts=contacts, has_walls=True,
                 gravity=_pad3(sc.gravity), source=f"Simulation({sc.name!r}) at step {sim.step_count}")
