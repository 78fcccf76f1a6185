"""Walls in the step kernels: each kind's geometry (:mod:`dem.walls.plane`,
:mod:`dem.walls.cylinder`) dispatched by its id, the wall's velocity at the contact point
(:mod:`dem.walls.motion`), and the contact through the same law code as a particle pair
(:func:`.forces.contact_force`).

Wall arrays: ``wkind`` (nw,) kind ids, ``wg`` (nw, NG) geometry rows now (moved each step by
:func:`dem.walls.motion.move` from the rows at t = 0), ``wv`` (nw, 3) their translation
velocities now, ``wmot`` (nw, NM) motion rows, ``wtab`` (nw, n_species, NPARAM) the law rows of
wall × particle species, ``whist`` (nw, N, width) each particle's history with each wall.
"""
from dem.jit import FORCE_INLINE, INLINE, njit
from dem.walls import cylinder, plane
from dem.walls.geometry import CYLINDER
from dem.walls.motion import M_OMEGA, M_ROT, surface_velocity

from .forces import contact_force
from .laws import history_width


@njit(**INLINE)
def wall_gap(wkind, wg, w, x0, x1, x2, a):
    """(δ, n, D) of a particle (centre x, radius a) and wall w: overlap, unit normal from the wall
    into the particle, distance of the centre from the surface (contact point x − D n)."""
    if wkind[w] == CYLINDER:
        return cylinder.gap(wg, w, x0, x1, x2, a)
    return plane.gap(wg, w, x0, x1, x2, a)


@njit(**FORCE_INLINE)
def wall_force(law, i, w, wkind, wg, wv, wmot, t, pk, wp, species, wtab, whist, dt, out):
    """The contact of particle i with wall w at time t into out[0] (as :func:`.forces.contact_force`);
    returns (touching, n): a particle that does not touch the wall has its history with it
    cleared. A rotating wall moves at u + Ω × (c − c(t)) at the contact point c and spins at Ω;
    any other at its translation velocity, without spin."""
    ai = pk[i, 6]
    delta, n0, n1, n2, dist = wall_gap(wkind, wg, w, pk[i, 0], pk[i, 1], pk[i, 2], ai)
    if delta <= 0.0:
        for c in range(history_width(law)):
            whist[w, i, c] = 0.0
        return False, n0, n1, n2
    if wmot[w, M_ROT] != 0.0:
        u0, u1, u2 = surface_velocity(wmot, wv, w, t, pk[i, 0] - dist * n0, pk[i, 1] - dist * n1,
                                      pk[i, 2] - dist * n2)
        o0 = wmot[w, M_OMEGA]
        o1 = wmot[w, M_OMEGA + 1]
        o2 = wmot[w, M_OMEGA + 2]
    else:
        u0 = wv[w, 0]
        u1 = wv[w, 1]
        u2 = wv[w, 2]
        o0 = o1 = o2 = 0.0
    contact_force(law, wtab[w, species[i]], whist[w, i], delta, n0, n1, n2, pk[i, 3] - u0, pk[i, 4] - u1,
                  pk[i, 5] - u2, wp[i, 0], wp[i, 1], wp[i, 2], o0, o1, o2, ai - 0.5 * delta, 0.0, ai, pk[i, 7],
                  dt, out, 0)
    return True, n0, n1, n2
