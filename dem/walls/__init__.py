"""Walls as geometry: one module per kind, a registry that lists them, and their motions.

====================  ====================================================================
``kind = "plane"``    :mod:`dem.walls.plane` — an infinite plane (point, normal)
``kind = "cylinder"`` :mod:`dem.walls.cylinder` — particles inside or outside a cylinder
                      (point, axis, radius, side; in 2D a circle)
====================  ====================================================================

A wall kind gives, for a particle, the overlap, the contact normal and the contact point
(``gap``, an njit function of its geometry row), and for the event engine the time to contact
(``time_to_contact``); its module also parses and checks its keys (``parse``), measures the
start state's overlaps (``distance``), and states its LAMMPS equivalent. How it moves — fixed,
translating, rotating about an axis, servo-controlled to a force or stress target — is the same
for every kind (:mod:`dem.walls.motion`). The contact laws act on a wall contact through the
same law code as on a particle pair (:mod:`dem._kernels.walls`): the wall is a body of infinite
radius and mass, moving with its surface velocity at the contact point.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from dem.errors import SceneError
from dem.state import pad3
from dem.validate import as_tables, check_keys, choice, require, species_name

from . import cylinder, geometry, motion, plane
from .geometry import NG
from .motion import NM, NS, Motion

#: kind name -> its class
KINDS = {"plane": plane.Plane, "cylinder": cylinder.Cylinder}
_MODULES = {"plane": plane, "cylinder": cylinder}
#: keys every wall takes
COMMON_KEYS = ("kind", "species") + motion.KEYS


def keys_of(kind: str) -> tuple:
    return ("kind",) + _MODULES[kind].KEYS + ("species",) + motion.KEYS


def parse_walls(v, dim: int, periodic: tuple, names: list, lower, upper) -> tuple:
    """The ``[[walls]]`` tables: one wall object per table (its kind's class)."""
    out = []
    for i, t in enumerate(as_tables(v, "walls")):
        key = f"walls[{i}]"
        kind = choice(t.get("kind", "plane"), f"{key}.kind", tuple(KINDS))
        check_keys(t, key, keys_of(kind), context=f' with kind = "{kind}"')
        species = species_name(require(t, key, "species", "a species name"), f"{key}.species", names)
        mot = Motion.parse(t, key, dim)
        wall = KINDS[kind].parse(t, key, dim, periodic, species, mot)
        if mot.servo is not None:
            wall = dataclasses.replace(wall, motion=mot.resolved(wall.servo_area(lower, upper), key))
        out.append(wall)
    motion.check_spans(out)
    return tuple(out)


def check_event_walls(walls, gravity, dim: int) -> None:
    """What the event engine's closed-form predictions allow: no servo; spinning only about the
    wall's own direction; cylinders fixed in place, with gravity along the axis (or none)."""
    g = np.zeros(3)
    g[:dim] = gravity
    for i, w in enumerate(walls):
        key = f"walls[{i}]"
        if w.kind == "cylinder":
            if any(c != 0.0 for c in w.velocity):
                raise SceneError(f"{key}.velocity = {list(w.velocity)}: the event engine takes cylinder walls "
                                 f"fixed in place (they may spin about their axis)")
            e = np.asarray(w.axis, float)
            if np.linalg.norm(g - (g @ e) * e) > 1e-12 * max(1.0, float(np.linalg.norm(g))):
                raise SceneError(f"{key}: the event engine needs gravity (domain.gravity = {list(gravity)}) "
                                 f"parallel to a cylinder wall's axis ({list(w.axis)}) or zero: the collision "
                                 f"time with a curved wall under a transverse pull has no closed form")
            w.motion.check_event(key, w.kind, w.axis, 3)
        else:
            w.motion.check_event(key, w.kind, w.normal, dim)


def kernel_walls(walls) -> tuple:
    """The kernels' wall arrays: kind ids (nw,), geometry rows at t = 0 (nw, NG), motion rows
    (nw, NM)."""
    nw = len(walls)
    kind = np.array([_MODULES[w.kind].KIND for w in walls], dtype=np.int64).reshape(nw)
    geo = np.array([w.geometry_row(pad3) for w in walls]).reshape(nw, NG)
    mot = np.array([w.motion.kernel_row(w.point, pad3) for w in walls]).reshape(nw, NM)
    return kind, geo, mot


def servo_state(nw: int) -> np.ndarray:
    """The servo state rows (offset, normal speed, load) of nw walls at rest."""
    return np.zeros((nw, NS))


def check_overlaps(state, walls, tolerance: float, rule: str) -> None:
    """No particle overlaps a wall by more than ``tolerance`` of its diameter at the start."""
    dim = state.dimension
    for w, wall in enumerate(walls):
        dist = wall.distance(state.x[:, :dim])
        overlap = state.radius - dist
        bad = np.flatnonzero(overlap > tolerance * 2.0 * state.radius)
        if bad.size:
            i = bad[np.argmax(overlap[bad])]
            raise SceneError(f"particles: particle id {state.ids[i]} overlaps walls[{w}] by "
                             f"{overlap[i]:.6g} ({wall.describe_distance()} {dist[i]:.6g}, "
                             f"radius {float(state.radius[i])!r}); allowed: {rule}, "
                             f"{tolerance * 2.0 * state.radius[i]:.6g}; {bad.size} particle(s) "
                             f"overlap this wall")


__all__ = ["KINDS", "Motion", "check_event_walls", "check_overlaps", "geometry", "kernel_walls", "keys_of",
           "parse_walls", "servo_state"]
