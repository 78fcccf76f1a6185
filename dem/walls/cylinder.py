"""Cylinder walls: the surface at distance R from an axis through ``point`` along ``axis``, with
the particles ``inside`` or ``outside`` it (in 2D a circle about an axis along z).

For a particle of radius a at x: with r = x − p, the radial vector d = r − (r·e) e of length ρ,

    outside:  centre distance from the surface D = ρ − R,  normal n = d/ρ
    inside:   D = R − ρ,                                   n = −d/ρ

overlap δ = a − D, contact point x − D n. As a contact partner the wall is a body of infinite
mass whose surface is flat at the contact (R* = a, a' = a12 = 2a, m_eff = m, as for a plane;
the wall's curvature is not in the contact law, as in LAMMPS' and MercuryDPM's cylinder walls).
A cylinder spinning about its axis (``angular_velocity`` along ``axis``) moves its surface at
Ω × (x − c) and stays in place: the split-bottom and ring shear cells' walls.

Keys: ``point`` [length], ``axis`` (3D, non-zero; normalised), ``radius`` R > 0 [length],
``side`` ("inside" or "outside"), and the motion keys of :mod:`dem.walls.motion`. A periodic
axis must be parallel to the cylinder's axis (2D: no periodic axis). The event engine predicts a
collision in closed form when gravity is parallel to the axis (or zero): the radial motion is
then free, |d + u τ| = R ∓ a is a quadratic in τ. LAMMPS: a cylinder along x, y or z is a ``region
cylinder`` (side in or out, INF ends; ``move``/``rotate`` as the wall) for ``fix wall/gran/region``;
LAMMPS puts the surface's curvature into the contact's effective radius, we do not (R* = a): an
approximation of relative size a/(2R) where R* enters the law (Hertz, rolling, torsion).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import choice, fmt, positive, require, vector

from .geometry import CYLINDER, G_D, G_P, G_R, G_SIDE, NG
from .motion import Motion, Moving

NAME = "cylinder"
KIND = CYLINDER
KEYS = ("point", "axis", "radius", "side")
SIDES = ("inside", "outside")
_AXES = "xyz"


@dataclass(frozen=True)
class Cylinder(Moving):
    """A cylinder wall (``kind = "cylinder"``)."""
    point: tuple              # a point on the axis at t = 0 (dimension entries)
    axis: tuple               # unit axis (3 entries; (0, 0, 1) in 2D)
    radius: float             # R [length]
    side: str                 # "inside" or "outside": where the particles are
    species: str
    motion: Motion = Motion()
    kind: str = NAME

    @classmethod
    def parse(cls, t: dict, key: str, dim: int, periodic: tuple, species: str, motion: Motion) -> "Cylinder":
        point = vector(require(t, key, "point", f"a point on the axis, an array of {dim} numbers"), f"{key}.point",
                       dim)
        if dim == 3:
            axis = vector(require(t, key, "axis", "the direction of the axis, an array of 3 numbers"),
                          f"{key}.axis", 3)
            norm = math.sqrt(sum(c * c for c in axis))
            if norm == 0.0:
                raise SceneError(f"{key}.axis = {fmt(axis)} is the zero vector; a cylinder needs an axis direction")
            if abs(norm - 1.0) > 4.0 * np.finfo(float).eps:
                axis = tuple(c / norm for c in axis)
        else:
            if "axis" in t:
                raise SceneError(f"{key}.axis = {fmt(t['axis'])}: in 2D a cylinder wall is a circle in the x-y "
                                 f"plane (its axis is z); remove {key}.axis")
            axis = (0.0, 0.0, 1.0)
        radius = positive(require(t, key, "radius", "a number > 0"), f"{key}.radius")
        side = choice(require(t, key, "side", '"inside" or "outside" (where the particles are)'), f"{key}.side",
                      SIDES)
        for a in range(dim):
            if periodic[a] and (dim == 2 or abs(abs(axis[a]) - 1.0) > 1e-12):
                raise SceneError(f"{key}: a cylinder wall {'(a circle in 2D) ' if dim == 2 else ''}crosses the "
                                 f"periodic axis {_AXES[a]} (domain.periodic[{a}] = true); allowed: periodic axes "
                                 f"parallel to the cylinder's axis ({key}.axis = {fmt(list(axis))}) only")
        motion.check_for(key, NAME, axis, periodic, dim)
        return cls(point, axis, radius, side, species, motion)

    def to_dict(self) -> dict:
        d = {"kind": NAME, "point": list(self.point)}
        if len(self.point) == 3:
            d["axis"] = list(self.axis)
        d.update(radius=self.radius, side=self.side, species=self.species)
        d.update(self.motion.to_dict())
        return d

    def geometry_row(self, pad3) -> np.ndarray:
        g = np.zeros(NG)
        g[G_P:G_P + 3] = pad3(self.point)
        g[G_D:G_D + 3] = self.axis
        g[G_R] = self.radius
        g[G_SIDE] = 1.0 if self.side == "outside" else -1.0
        return g

    def distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance of centres x (N, dimension) from the surface, positive on the particle side."""
        dim = x.shape[1]
        r = x - np.asarray(self.point)[:dim]
        e = np.asarray(self.axis)[:dim]
        d = r - np.outer(r @ e, e)
        rho = np.sqrt(np.einsum("ij,ij->i", d, d))
        return rho - self.radius if self.side == "outside" else self.radius - rho

    def describe_distance(self) -> str:
        return "distance of its centre from the cylinder's surface"

    def lammps(self, label: str, periodic, num) -> str:
        """``zcylinder R`` of ``fix wall/gran``: a fixed cylinder along z through x = y = 0 with the
        particles inside (the only cylinder the gran wall has); ValueError naming why otherwise."""
        if self.motion.kind != "fixed":
            raise ValueError(f"{label}: a {self.motion.kind} cylinder cannot be exported; fix wall/gran's "
                             f"zcylinder does not move")
        if self.side != "inside":
            raise ValueError(f"{label}: side = \"outside\" cannot be exported; fix wall/gran's zcylinder "
                             f"holds the particles inside it")
        if tuple(self.axis) != (0.0, 0.0, 1.0) and tuple(self.axis) != (0.0, 0.0, -1.0):
            raise ValueError(f"{label}: axis {list(self.axis)} is not along z; fix wall/gran has zcylinder only")
        if self.point[0] != 0.0 or self.point[1] != 0.0:
            raise ValueError(f"{label}: the axis passes through x = {fmt(self.point[0])}, y = {fmt(self.point[1])}; "
                             f"fix wall/gran's zcylinder is centred on x = y = 0 (move the scene's origin)")
        return f"zcylinder {num(self.radius)}"

    def lammps_region(self, label: str, rid: str, periodic, num) -> tuple:
        """(lines, approximations): a ``region cylinder`` for ``fix wall/gran/region``."""
        ax = [abs(c) for c in self.axis]
        k = int(np.argmax(ax))
        if abs(ax[k] - 1.0) > 1e-12:
            raise ValueError(f"{label}: axis {list(self.axis)} is not along x, y or z; LAMMPS' region cylinder "
                             f"(for fix wall/gran/region) has axis-aligned axes only")
        lines, words = self.lammps_motion(label, rid, self.point, num)
        p = [0.0, 0.0, 0.0]
        p[:len(self.point)] = self.point
        c1, c2 = (p[a] for a in range(3) if a != k)
        side = "in" if self.side == "inside" else "out"
        lines.append(f"region          {rid} cylinder {_AXES[k]} {num(c1)} {num(c2)} {num(self.radius)} INF INF "
                     f"side {side} units box" + (f" {words}" if words else ""))
        approx = [f"{label}: LAMMPS takes the cylinder's curvature into the contact's effective radius "
                  f"(grainbridge: R* = a, a flat wall at the contact), a relative difference of about a/(2R) "
                  f"= a/{num(2.0 * self.radius)} where R* enters the law (hertz, rolling, torsion)"]
        return lines, approx

    def servo_area(self, lower, upper) -> Optional[float]:
        return None


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def _radial(g, w, u0, u1, u2, origin):
    """The part of u (less the axis point when origin) perpendicular to cylinder w's axis."""
    e0 = g[w, G_D]
    e1 = g[w, G_D + 1]
    e2 = g[w, G_D + 2]
    if origin:
        u0 -= g[w, G_P]
        u1 -= g[w, G_P + 1]
        u2 -= g[w, G_P + 2]
    ax = u0 * e0 + u1 * e1 + u2 * e2
    return u0 - ax * e0, u1 - ax * e1, u2 - ax * e2


@njit(**INLINE)
def gap(g, w, x0, x1, x2, a):
    """(δ, n, D) of a particle (centre x, radius a) and cylinder w of the geometry rows g."""
    e0 = g[w, G_D]
    e1 = g[w, G_D + 1]
    e2 = g[w, G_D + 2]
    d0, d1, d2 = _radial(g, w, x0, x1, x2, True)
    rho = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    side = g[w, G_SIDE]
    if rho > 0.0:
        s = side / rho
        n0 = d0 * s
        n1 = d1 * s
        n2 = d2 * s
    else:
        # on the axis: any radial direction (the one of the smallest axis component)
        if abs(e0) <= abs(e1) and abs(e0) <= abs(e2):
            n0, n1, n2 = 0.0, -e2, e1
        elif abs(e1) <= abs(e2):
            n0, n1, n2 = e2, 0.0, -e0
        else:
            n0, n1, n2 = -e1, e0, 0.0
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0 = side * n0 / nn
        n1 = side * n1 / nn
        n2 = side * n2 / nn
    dist = side * (rho - g[w, G_R])
    return a - dist, n0, n1, n2, dist


@njit(**INLINE)
def time_to_contact(g0, w, t, x0, x1, x2, v0, v1, v2, a, wv0, wv1, wv2, g, inf):
    """Event engine: time after t until the particle (centre x, velocity v at t, radius a) touches
    cylinder w (fixed axis; gravity parallel to it, so the radial motion is free) while
    approaching; ``inf`` when never. With d, u the radial parts of x − p and v, b = d·u,
    c = |d|² − ρ_c² (ρ_c = R + a outside, R − a inside): outside, the smaller root of
    |u|² τ² + 2bτ + c = 0 for b < 0 (the form without cancellation, c/(√(b² − |u|²c) − b));
    inside, the larger root, (−b + √D)/|u|² for b < 0 and −c/(b + √D) for b ≥ 0."""
    d0, d1, d2 = _radial(g0, w, x0, x1, x2, True)
    u0, u1, u2 = _radial(g0, w, v0, v1, v2, False)
    b = d0 * u0 + d1 * u1 + d2 * u2
    uu = u0 * u0 + u1 * u1 + u2 * u2
    if g0[w, G_SIDE] > 0.0:
        rc = g0[w, G_R] + a
        c = d0 * d0 + d1 * d1 + d2 * d2 - rc * rc
        if b >= 0.0:
            return inf
        if c <= 0.0:
            return 0.0
        D = b * b - uu * c
        if D < 0.0:
            return inf
        return c / (np.sqrt(D) - b)
    rc = g0[w, G_R] - a
    c = d0 * d0 + d1 * d1 + d2 * d2 - rc * rc
    if uu == 0.0:
        return inf
    if c >= 0.0 and b >= 0.0:
        # at the contact radius: moving out (touching, approaching), or exactly along it
        # (a measure-zero case; no collision is predicted rather than one that never applies)
        return 0.0 if b > 0.0 else inf
    D = b * b - uu * c
    if D < 0.0:
        D = 0.0
    sq = np.sqrt(D)
    if b < 0.0:
        return (sq - b) / uu
    return -c / (b + sq)


@njit(**INLINE)
def event_normal(g0, w, t, x0, x1, x2):
    """Event engine: the unit normal (wall → particle) of cylinder w at a contact with the
    particle centred at x."""
    delta, n0, n1, n2, dist = gap(g0, w, x0, x1, x2, 0.0)
    return n0, n1, n2
