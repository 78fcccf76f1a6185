"""The force of one touching contact with the scene's laws — the same code for a particle pair and
for a particle on a wall — and the pair force of the loops that go one pair at a time.

``contact_force`` takes the contact's geometry (overlap δ, normal n, relative velocity of the
contact points' bodies, spins, lever arms, R*, m_eff) and writes into a buffer row (OUTW
columns): the force on i (3), the torque factor q = −n × f_t (3; torque on i (a_i − δ/2) q, on j
(a_j − δ/2) q), δ/2, and the rolling + torsion torque M on i (3; on j −M). The laws come from the
one compile-time value ``law`` (:mod:`.laws`). A wall is a body of infinite radius and mass:
R* = a_i, m_eff = m_i, lever arm 0, moving with its surface velocity at the contact point
(:mod:`.walls`).

Linear scenes compute their pair forces in the staged SIMD loop of :mod:`.staged` instead
(the same formulas: :func:`dem.laws.linear.linear_force`, :func:`dem.laws.sliding.spring`); every
other law runs :func:`pair_force` for the listed pairs that touch.
"""
import numpy as np

from dem.jit import FORCE_INLINE, INLINE, njit

from .laws import clear_row, friction, history_width, normal_force, rotation


@njit(**FORCE_INLINE)
def contact_force(law, prm, h, delta, n0, n1, n2, vr0, vr1, vr2, wi0, wi1, wi2, wj0, wj1, wj2, li, lj, rs, meff,
                  dt, out, op):
    """Force, torque factor, δ/2 and rolling + torsion torque of one touching contact into out[op]
    (the module docstring). prm: its parameter row; h: its history row (updated); vr = v_i − v_j
    at the contact; ω_i, ω_j; lever arms li, lj (a − δ/2, 0 for a wall); R* = rs (a12 = a' = 2 R*)."""
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2
    fn, fy = normal_force(law, prm, h, delta, vn, meff, rs, 2.0 * rs)
    out[op, 0] = fn * n0
    out[op, 1] = fn * n1
    out[op, 2] = fn * n2
    out[op, 3] = 0.0
    out[op, 4] = 0.0
    out[op, 5] = 0.0
    out[op, 6] = 0.5 * delta
    if rotation(law):
        ft0, ft1, ft2, m0, m1, m2 = friction(law, prm, h, n0, n1, n2, vr0, vr1, vr2, vn, wi0, wi1, wi2, wj0, wj1,
                                             wj2, li, lj, 2.0 * rs, rs, meff, delta, fy, dt)
        out[op, 0] += ft0
        out[op, 1] += ft1
        out[op, 2] += ft2
        out[op, 3] = -(n1 * ft2 - n2 * ft1)
        out[op, 4] = -(n2 * ft0 - n0 * ft2)
        out[op, 5] = -(n0 * ft1 - n1 * ft0)
        out[op, 7] = m0
        out[op, 8] = m1
        out[op, 9] = m2


@njit(**INLINE)
def apart(i, j, s0, s1, s2, pk):
    """True when particles i and j (shift s) do not touch."""
    d0 = pk[i, 0] - pk[j, 0] + s0
    d1 = pk[i, 1] - pk[j, 1] + s1
    d2 = pk[i, 2] - pk[j, 2] + s2
    R = pk[i, 6] + pk[j, 6]
    return d0 * d0 + d1 * d1 + d2 * d2 >= R * R


@njit(**INLINE)
def pair_force(law, i, j, s0, s1, s2, pk, wp, species, pp, hist, p, dt, out, op):
    """The contact of listed pair p = (i, j) (shift s) into out[op]; True when it touches (else
    its history row is cleared and out is left alone). pk rows are (x, y, z, v x, y, z, radius,
    mass); wp the spins; pp the parameter table (one entry: every particle of one species)."""
    d0 = pk[i, 0] - pk[j, 0] + s0
    d1 = pk[i, 1] - pk[j, 1] + s1
    d2 = pk[i, 2] - pk[j, 2] + s2
    ai = pk[i, 6]
    aj = pk[j, 6]
    R = ai + aj
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    if r2 >= R * R:
        clear_row(hist, p, history_width(law))
        return False
    r = np.sqrt(r2)
    rinv = 1.0 / r
    n0 = d0 * rinv
    n1 = d1 * rinv
    n2 = d2 * rinv
    delta = R - r
    meff = pk[i, 7] * pk[j, 7] / (pk[i, 7] + pk[j, 7])
    prm = pp[0, 0] if pp.shape[0] == 1 else pp[species[i], species[j]]
    contact_force(law, prm, hist[p], delta, n0, n1, n2, pk[i, 3] - pk[j, 3], pk[i, 4] - pk[j, 4],
                  pk[i, 5] - pk[j, 5], wp[i, 0], wp[i, 1], wp[i, 2], wp[j, 0], wp[j, 1], wp[j, 2],
                  ai - 0.5 * delta, aj - 0.5 * delta, ai * aj / R, meff, dt, out, op)
    return True
