"""Fixed particles: particles whose motion is prescribed (at rest, translating, or turning rigidly
about an axis), which take part in contacts but are not integrated.

``fixed = (idx, ref, mot, flag)``: the fixed particles' indices ``idx`` (nf,), their positions at
t = 0 ``ref`` (nf, 3), the motion row of each (nf, NM; :mod:`dem.walls.motion`: u, Ω, c0, the
rotating flag) and ``flag`` (n,) = 1 for a fixed particle, 0 for a free one. A scene without fixed
particles passes ``fixed = None`` and the step loops compile none of this.

The motion is exact in t, never accumulated (the walls' rule, :func:`dem.walls.motion.move`)::

    c(t) = c0 + u t,   x(t) = c(t) + R(t) (x(0) − c0),   v(t) = u + Ω × (x(t) − c(t)),   ω(t) = Ω

(a fixed particle at rest: x(t) = x(0), v = ω = 0). After each integration phase the fixed
particles' rows are overwritten with it (:func:`place`): the integrator's own update of them,
from their forces, is discarded, so their forces are computed (a wall made of fixed particles
reports its load) but never act on them. A fixed particle's mass in the kernels is
:data:`FIXED_MASS` (1e150, "infinite"): in a contact with a free particle of mass m the reduced
mass m m_f/(m + m_f) rounds to m, as for a wall, so a (restitution, contact_time) law gives the
free particle that restitution and contact time. Pairs of two fixed particles are taken out of
the Verlet list (:func:`drop_fixed_pairs`): glued wall particles may overlap each other.
"""
import numpy as np

from dem.jit import INLINE, JIT, njit
from dem.walls.motion import M_CENTER, M_OMEGA, M_ROT, M_U, turn

#: the kernels' mass of a fixed particle: m·FIXED_MASS/(m + FIXED_MASS) == m for any m < 1e134
FIXED_MASS = 1.0e150


@njit(**INLINE)
def _at(mot, k, ref, t):
    """Position x(t) of fixed particle k and its velocity u + Ω × (x − c(t))."""
    c0 = mot[k, M_CENTER] + mot[k, M_U] * t
    c1 = mot[k, M_CENTER + 1] + mot[k, M_U + 1] * t
    c2 = mot[k, M_CENTER + 2] + mot[k, M_U + 2] * t
    if mot[k, M_ROT] == 0.0:
        return (ref[k, 0] + mot[k, M_U] * t, ref[k, 1] + mot[k, M_U + 1] * t, ref[k, 2] + mot[k, M_U + 2] * t,
                mot[k, M_U], mot[k, M_U + 1], mot[k, M_U + 2])
    o0 = mot[k, M_OMEGA]
    o1 = mot[k, M_OMEGA + 1]
    o2 = mot[k, M_OMEGA + 2]
    om = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    r0, r1, r2 = turn(o0 / om, o1 / om, o2 / om, np.cos(om * t), np.sin(om * t),
                       ref[k, 0] - mot[k, M_CENTER], ref[k, 1] - mot[k, M_CENTER + 1], ref[k, 2] - mot[k, M_CENTER + 2])
    return (c0 + r0, c1 + r1, c2 + r2,
            mot[k, M_U] + o1 * r2 - o2 * r1, mot[k, M_U + 1] + o2 * r0 - o0 * r2, mot[k, M_U + 2] + o0 * r1 - o1 * r0)


@njit(**INLINE)
def place(fixed, lo, hi, tpos, tvel, pk, v, w, wp, a, alpha, rot):
    """The fixed particles lo ≤ i < hi at their prescribed motion: positions (pk[:, 0:3]) and
    predicted velocities (pk[:, 3:6], the dashpots' velocity) at tpos, v at tvel (the half step
    the integrator holds in v, or tpos itself at the end of a chunk), ω = ω_pred = Ω when rot,
    a = α = 0. Returns max |v|² over them (for the displacement bound of the Verlet list)."""
    idx, ref, mot, flag = fixed
    vmax2 = 0.0
    for k in range(idx.shape[0]):
        i = idx[k]
        if i < lo or i >= hi:
            continue
        x0, x1, x2, u0, u1, u2 = _at(mot, k, ref, tpos)
        pk[i, 0] = x0
        pk[i, 1] = x1
        pk[i, 2] = x2
        pk[i, 3] = u0
        pk[i, 4] = u1
        pk[i, 5] = u2
        if tvel != tpos:
            y0, y1, y2, u0, u1, u2 = _at(mot, k, ref, tvel)
        v[i, 0] = u0
        v[i, 1] = u1
        v[i, 2] = u2
        s2 = u0 * u0 + u1 * u1 + u2 * u2
        if s2 > vmax2:
            vmax2 = s2
        for c in range(3):
            a[i, c] = 0.0
            if rot:
                w[i, c] = mot[k, M_OMEGA + c]
                wp[i, c] = mot[k, M_OMEGA + c]
                alpha[i, c] = 0.0
    return vmax2


@njit(**JIT)
def drop_fixed_pairs(ptr, nbr, shift, flag):
    """The Verlet list (CSR rows ptr, neighbours nbr, image shifts shift) without the pairs of two
    fixed particles (flag[i] = flag[j] = 1); the order of the other pairs is kept."""
    n = ptr.shape[0] - 1
    keep = 0
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            if not (flag[i] != 0 and flag[nbr[p]] != 0):
                keep += 1
    nptr = np.empty_like(ptr)
    nnbr = np.empty(keep, dtype=nbr.dtype)
    nshift = np.empty((keep, shift.shape[1]), dtype=shift.dtype)
    q = 0
    nptr[0] = 0
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            if not (flag[i] != 0 and flag[nbr[p]] != 0):
                nnbr[q] = nbr[p]
                for c in range(shift.shape[1]):
                    nshift[q, c] = shift[p, c]
                q += 1
        nptr[i + 1] = q
    return nptr, nnbr, nshift


@njit(**JIT)
def place_rows(fixed, t, pk, v, w, wp, a, alpha):
    """Every fixed particle at time t (positions in pk, v and ω at t): the start of a run."""
    place(fixed, 0, v.shape[0], t, t, pk, v, w, wp, a, alpha, True)
