"""Plane walls: an infinite plane through ``point`` with unit ``normal`` pointing to the side where
the particles are.

For a particle of radius a at x: distance of the centre d = (x − p)·n, overlap δ = a − d, contact
normal n (from the wall into the particle), contact point x − d n. As a contact partner the wall
is a body of infinite radius and mass: R* = a, a' = a12 = 2a, m_eff = m (the contact laws act on it
unchanged, :mod:`dem._kernels.walls`).

Keys: ``point`` [length], ``normal`` (non-zero; normalised), and the motion keys of
:mod:`dem.walls.motion`. The normal must have no component along a periodic axis. The event
engine predicts a wall collision from the gap h + B τ + A τ² (A = g·n/2; exact for free flight).
LAMMPS: an axis-aligned plane is ``fix wall/gran ... xplane/yplane/zplane`` (a tangential
velocity by ``shear``); any other plane, or one moving along its normal or rotating, a ``region
plane`` (side in: the side its normal points to) with ``move``/``rotate`` for ``fix
wall/gran/region``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import fmt, require, vector

from .geometry import G_D, G_P, NG, PLANE
from .motion import Motion, Moving

NAME = "plane"
KIND = PLANE
KEYS = ("point", "normal")
_AXES = "xyz"


@dataclass(frozen=True)
class Plane(Moving):
    """A plane wall (``kind = "plane"``)."""
    point: tuple              # a point of the plane at t = 0 (dimension entries)
    normal: tuple             # unit normal (normalised by the loader)
    species: str
    motion: Motion = Motion()
    kind: str = NAME

    @classmethod
    def parse(cls, t: dict, key: str, dim: int, periodic: tuple, species: str, motion: Motion) -> "Plane":
        vec = f"an array of {dim} numbers"
        point = vector(require(t, key, "point", vec), f"{key}.point", dim)
        normal = vector(require(t, key, "normal", vec), f"{key}.normal", dim)
        norm = math.sqrt(sum(c * c for c in normal))
        if norm == 0.0:
            raise SceneError(f"{key}.normal = {fmt(normal)} is the zero vector; a wall normal must "
                             f"be non-zero (it points to the side where the particles are)")
        for a in range(dim):
            if periodic[a] and normal[a] != 0.0:
                raise SceneError(f"{key}.normal = {fmt(normal)} has a non-zero component along the "
                                 f"periodic axis {_AXES[a]} (domain.periodic[{a}] = true): a wall across "
                                 f"a periodic axis is not allowed; make the axis non-periodic or the "
                                 f"normal perpendicular to it")
        if abs(norm - 1.0) > 4.0 * np.finfo(float).eps:
            normal = tuple(c / norm for c in normal)
        motion.check_for(key, NAME, normal, periodic, dim)
        return cls(point, normal, species, motion)

    def to_dict(self) -> dict:
        d = {"kind": NAME, "point": list(self.point), "normal": list(self.normal), "species": self.species}
        d.update(self.motion.to_dict())
        return d

    def geometry_row(self, pad3) -> np.ndarray:
        g = np.zeros(NG)
        g[G_P:G_P + 3] = pad3(self.point)
        g[G_D:G_D + 3] = pad3(self.normal)
        return g

    def distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance of centres x (N, dimension) from the plane, positive on the particle side."""
        n = np.asarray(self.normal)
        return (x - np.asarray(self.point)) @ n

    def describe_distance(self) -> str:
        return "distance of its centre from the plane"

    def lammps(self, label: str, periodic, num) -> str:
        """The wall arguments of ``fix wall/gran``: ``{x,y,z}plane lo|NULL NULL|hi [shear dim v]``
        for an axis-aligned plane, fixed or moving along one tangential axis; ValueError naming
        why for anything else."""
        if self.motion.kind in ("rotating", "servo", "cosine") or self.motion.cosine is not None:
            raise ValueError(f"{label}: a {self.motion.kind} wall cannot be exported; fix wall/gran moves a "
                             f"plane only by shear or wiggle")
        nrm = np.zeros(3)
        nrm[:len(self.normal)] = self.normal
        pnt = np.zeros(3)
        pnt[:len(self.point)] = self.point
        vel = np.zeros(3)
        vel[:len(self.velocity)] = self.velocity
        nrm = nrm / np.linalg.norm(nrm)
        axis = int(np.argmax(np.abs(nrm)))
        if not (abs(abs(nrm[axis]) - 1.0) <= 1e-12 and np.all(np.abs(np.delete(nrm, axis)) <= 1e-12)):
            raise ValueError(f"{label}: normal {tuple(self.normal)} is not along x, y or z; LAMMPS fix "
                             f"wall/gran only has axis-aligned planes (xplane, yplane, zplane)")
        if periodic[axis]:
            raise ValueError(f"{label}: plane normal to the periodic axis {_AXES[axis]}; LAMMPS fix wall/gran "
                             f"needs a non-periodic dimension")
        if vel[axis] != 0.0:
            raise ValueError(f"{label}: velocity {tuple(self.velocity)} moves the plane along its normal; "
                             f"fix wall/gran can only oscillate it (wiggle), not move it at constant speed")
        tang = [a for a in range(3) if a != axis and vel[a] != 0.0]
        if len(tang) > 1:
            raise ValueError(f"{label}: velocity {tuple(self.velocity)} has two tangential components; fix "
                             f"wall/gran's shear keyword moves the wall along one axis only")
        shear = f" shear {_AXES[tang[0]]} {num(vel[tang[0]])}" if tang else ""
        place = f"{num(pnt[axis])} NULL" if nrm[axis] > 0 else f"NULL {num(pnt[axis])}"
        return f"{_AXES[axis]}plane {place}{shear}"

    def lammps_region(self, label: str, rid: str, periodic, num) -> tuple:
        """(lines, approximations): a ``region plane`` for ``fix wall/gran/region`` (any normal,
        moving and rotating as the wall does)."""
        lines, words = self.lammps_motion(label, rid, self.point, num)
        p = [0.0, 0.0, 0.0]
        p[:len(self.point)] = self.point
        n = [0.0, 0.0, 0.0]
        n[:len(self.normal)] = self.normal
        lines.append(f"region          {rid} plane {' '.join(num(c) for c in p)} {' '.join(num(c) for c in n)} "
                     f"side in units box" + (f" {words}" if words else ""))
        return lines, []

    def servo_area(self, lower, upper) -> Optional[float]:
        """The domain's cross-section perpendicular to an axis-aligned normal (a length in 2D)."""
        n = np.abs(np.asarray(self.normal))
        axis = int(np.argmax(n))
        if n[axis] < 1.0 - 1e-12:
            return None
        return float(np.prod([upper[a] - lower[a] for a in range(len(lower)) if a != axis]))


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def gap(g, w, x0, x1, x2, a):
    """(δ, n, d) of a particle (centre x, radius a) and plane w of the geometry rows g: overlap
    δ = a − d, unit normal n into the particle side, centre distance d = (x − p)·n."""
    n0 = g[w, G_D]
    n1 = g[w, G_D + 1]
    n2 = g[w, G_D + 2]
    dist = (x0 - g[w, G_P]) * n0 + (x1 - g[w, G_P + 1]) * n1 + (x2 - g[w, G_P + 2]) * n2
    return a - dist, n0, n1, n2, dist


@njit(**INLINE)
def time_to_contact(g0, w, t, x0, x1, x2, v0, v1, v2, a, wv0, wv1, wv2, g, inf):
    """Event engine: time after t until the particle (centre x, velocity v at t, radius a, free
    flight under gravity g) touches plane w (geometry g0 at time 0, translating at wv) while
    approaching; ``inf`` when never. The gap h(τ) = h + B τ + A τ² with A = g·n/2 closes at the
    approaching root, taken in the form without cancellation, τ = (−B − √D)/(2A) =
    2h/(−B + √D), D = B² − 4 A h; h ≤ 0 with B < 0 (touching, approaching) gives 0."""
    n0 = g0[w, G_D]
    n1 = g0[w, G_D + 1]
    n2 = g0[w, G_D + 2]
    h = ((x0 - g0[w, G_P] - wv0 * t) * n0 + (x1 - g0[w, G_P + 1] - wv1 * t) * n1
         + (x2 - g0[w, G_P + 2] - wv2 * t) * n2 - a)
    B = (v0 - wv0) * n0 + (v1 - wv1) * n1 + (v2 - wv2) * n2
    A = 0.5 * (g[0] * n0 + g[1] * n1 + g[2] * n2)
    if h <= 0.0 and B < 0.0:
        return 0.0
    if A < 0.0:
        D = B * B - 4.0 * A * h
        if D < 0.0:
            D = 0.0
        sq = np.sqrt(D)
        if B < 0.0:
            return 2.0 * h / (sq - B)
        return (B + sq) / (-2.0 * A)
    if A == 0.0:
        if B < 0.0:
            return h / (-B)
        return inf
    if B >= 0.0:
        return inf
    D = B * B - 4.0 * A * h
    if D < 0.0:
        return inf
    return 2.0 * h / (np.sqrt(D) - B)


@njit(**INLINE)
def event_normal(g0, w, t, x0, x1, x2):
    """Event engine: the unit normal of plane w at a contact (the plane's own)."""
    return g0[w, G_D], g0[w, G_D + 1], g0[w, G_D + 2]
