"""Contact forces of one pair and of one particle–wall contact for scenes with laws beyond the
linear spring–dashpot and linear sliding spring (Hertz, Luding, static friction, Hertz–Mindlin,
rolling, torsion); ``soft._pair_force`` / ``soft._wall_force`` serve the linear scenes.

The pair and wall loops test the overlap themselves (``_apart``; a pair that does not touch only
has its history row cleared) and call ``_pair_force_ext`` / ``_wall_force_ext`` for touching
contacts only. These are ordinary functions, not inlined at the Numba IR level: IR inlining copies
the function's IR once per statement with its whole variable scope (a cost ~ size², paid for
every loop it is inlined into), and inlined here it also cost every non-touching pair ~70 ns of
reference counting. The laws' parts are small scalar functions in ``laws``, compiled only for the
laws a scene uses (their calls sit in branches that Numba prunes for the markers that are None).
"""
import numpy as np

from ..jit import INLINE, njit
from .laws import (G_ABS, G_PER, GT, GT_HM, HZ_D, HZ_K, HZ_KR, K_ABS, K_PER, KT, KT_HM, LU_DSF, LU_G,
                   LU_K1, LU_K2, LU_KC, LU_PHI, MU, _hertz, _width, _layout, _luding, _mindlin,
                   _resistance, _set_flag, _sliding_limit, _tangential_s)


@njit(**INLINE)
def _normal_ext(hz, lu, tang, roll, tors, stat, prm, h, delta, vn, meff, rs, a12):
    """(f_n, f_y): the normal force of the scene's law and the force the Coulomb limits use
    (f_n, or for Luding the adhesion-shifted f_n + kc δ, Luding 2008); updates δ_max in h."""
    if hz is not None:
        fn = _hertz(prm[HZ_K], prm[HZ_KR], prm[HZ_D], delta, vn, meff, rs)
        return fn, fn
    if lu is not None:
        o_l = _layout(tang, roll, tors, stat)[5]
        fh, dm = _luding(prm[LU_K1], prm[LU_K2], prm[LU_KC], prm[LU_PHI], prm[LU_DSF], delta, a12, h[o_l])
        h[o_l] = dm
        fn = fh - prm[LU_G] * vn
        return fn, fn + prm[LU_KC] * delta
    k = prm[K_ABS] + prm[K_PER] * meff
    g = prm[G_ABS] + prm[G_PER] * meff
    fn = k * delta - g * vn
    return fn, fn


@njit(**INLINE)
def _friction_ext(tang, roll, tors, mind, stat, prm, h, n0, n1, n2, vr0, vr1, vr2, vn, wi0, wi1, wi2,
                  wj0, wj1, wj2, li, lj, ap, rs, meff, delta, fy, dt):
    """Sliding spring (linear or Hertz–Mindlin, static/dynamic Coulomb) and the rolling and
    torsion springs of one contact (history row h); returns (f_t, M): the sliding force on i and
    the rolling + torsion torque on i. Lever arms li, lj = a − δ/2 to the contact point, so a
    rigid rotation of the pair gives exactly zero relative velocities (objectivity)."""
    w0 = li * wi0 + lj * wj0
    w1 = li * wi1 + lj * wj1
    w2 = li * wi2 + lj * wj2
    vt0 = vr0 - vn * n0 - (w1 * n2 - w2 * n1)
    vt1 = vr1 - vn * n1 - (w2 * n0 - w0 * n2)
    vt2 = vr2 - vn * n2 - (w0 * n1 - w1 * n0)
    spin = 0.5 * dt * ((wi0 + wj0) * n0 + (wi1 + wj1) * n1 + (wi2 + wj2) * n2)
    if mind is not None:
        kt, gt = _mindlin(prm[KT_HM], prm[GT_HM], delta, rs, meff)
    else:
        kt = prm[KT]
        gt = prm[GT]
    mlim = prm[MU]
    if stat is not None:
        mlim = _sliding_limit(h, tang, roll, tors, stat, prm)
    x0, x1, x2, ft0, ft1, ft2, sl = _tangential_s(h[0], h[1], h[2], n0, n1, n2, vt0, vt1, vt2, spin, kt, gt,
                                                  mlim, prm[MU], fy, dt)
    h[0] = x0
    h[1] = x1
    h[2] = x2
    if stat is not None:
        _set_flag(h, tang, roll, tors, stat, sl)
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    if roll is not None or tors is not None:
        m0, m1, m2 = _resistance(h, tang, roll, tors, stat, prm, n0, n1, n2, wi0 - wj0, wi1 - wj1,
                                 wi2 - wj2, ap, spin, fy, dt)
    return ft0, ft1, ft2, m0, m1, m2


@njit(**INLINE)
def _apart(i, j, s0, s1, s2, pk):
    """True when particles i and j (shift s) do not touch."""
    d0 = pk[i, 0] - pk[j, 0] + s0
    d1 = pk[i, 1] - pk[j, 1] + s1
    d2 = pk[i, 2] - pk[j, 2] + s2
    R = pk[i, 6] + pk[j, 6]
    return d0 * d0 + d1 * d1 + d2 * d2 >= R * R


@njit(**INLINE)
def _clear_row(h, p, width):
    for c in range(width):
        h[p, c] = 0.0


@njit(**INLINE)
def _wall_apart(i, w, pk, wpt, wnrm):
    """True when particle i does not touch plane w."""
    return pk[i, 6] - ((pk[i, 0] - wpt[w, 0]) * wnrm[w, 0] + (pk[i, 1] - wpt[w, 1]) * wnrm[w, 1]
                       + (pk[i, 2] - wpt[w, 2]) * wnrm[w, 2]) <= 0.0


@njit(**INLINE)
def _clear_wall_row(wh, w, i, width):
    for c in range(width):
        wh[w, i, c] = 0.0


@njit(**INLINE)
def _pair_force_ext(i, j, s0, s1, s2, pk, wp, species, pp, tang, hz, lu, roll, tors, mind, stat, hist, p,
                    dt, out, op):
    """As ``soft._pair_force`` (out[op, 0:7]), with the scene's laws; with rolling or torsion also
    their torque M on i in out[op, 7:10] (on j: −M). hz, lu, roll, tors, mind, stat: None or a
    marker (dem.contact.kernel_laws). History row hist[p]: ξ_t (3) with tang, ξ_r (3) with
    rolling, ξ_o (1) with torsion, sliding flags with static friction, δ_max with luding
    (dem.contact.history_layout). R* = a_i a_j/(a_i + a_j), a12 = a' = 2 R*."""
    d0 = pk[i, 0] - pk[j, 0] + s0
    d1 = pk[i, 1] - pk[j, 1] + s1
    d2 = pk[i, 2] - pk[j, 2] + s2
    ai = pk[i, 6]
    aj = pk[j, 6]
    R = ai + aj
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    if r2 >= R * R:
        if tang is not None or lu is not None:
            for c in range(_width(tang, lu, roll, tors, stat)):     # a constant: unrolled
                hist[p, c] = 0.0
        return False
    r = np.sqrt(r2)
    n0 = d0 / r
    n1 = d1 / r
    n2 = d2 / r
    delta = R - r
    vr0 = pk[i, 3] - pk[j, 3]
    vr1 = pk[i, 4] - pk[j, 4]
    vr2 = pk[i, 5] - pk[j, 5]
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2
    meff = pk[i, 7] * pk[j, 7] / (pk[i, 7] + pk[j, 7])
    rs = ai * aj / R
    prm = pp[0, 0] if pp.shape[0] == 1 else pp[species[i], species[j]]
    fn, fy = _normal_ext(hz, lu, tang, roll, tors, stat, prm, hist[p], delta, vn, meff, rs, 2.0 * rs)
    out[op, 0] = fn * n0
    out[op, 1] = fn * n1
    out[op, 2] = fn * n2
    out[op, 3] = 0.0
    out[op, 4] = 0.0
    out[op, 5] = 0.0
    out[op, 6] = 0.5 * delta
    if tang is not None:
        ft0, ft1, ft2, m0, m1, m2 = _friction_ext(
            tang, roll, tors, mind, stat, prm, hist[p], n0, n1, n2, vr0, vr1, vr2, vn, wp[i, 0], wp[i, 1],
            wp[i, 2], wp[j, 0], wp[j, 1], wp[j, 2], ai - 0.5 * delta, aj - 0.5 * delta, 2.0 * rs, rs, meff,
            delta, fy, dt)
        out[op, 0] += ft0
        out[op, 1] += ft1
        out[op, 2] += ft2
        out[op, 3] = -(n1 * ft2 - n2 * ft1)
        out[op, 4] = -(n2 * ft0 - n0 * ft2)
        out[op, 5] = -(n0 * ft1 - n1 * ft0)
        out[op, 7] = m0
        out[op, 8] = m1
        out[op, 9] = m2
    return True


@njit(**INLINE)
def _wall_force_ext(i, w, pk, wp, species, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat,
                    whist, dt, out):
    """As ``soft._wall_force`` (out[0, 0:7]) with the scene's laws and the rolling/torsion torque
    in out[0, 7:10]; the wall is a sphere of infinite radius and mass: R* = a_i, a12 = a' = 2 a_i,
    m_eff = m_i."""
    nx = wnrm[w, 0]
    ny = wnrm[w, 1]
    nz = wnrm[w, 2]
    ai = pk[i, 6]
    delta = ai - ((pk[i, 0] - wpt[w, 0]) * nx + (pk[i, 1] - wpt[w, 1]) * ny + (pk[i, 2] - wpt[w, 2]) * nz)
    if delta <= 0.0:
        if tang is not None or lu is not None:
            for c in range(_width(tang, lu, roll, tors, stat)):
                whist[w, i, c] = 0.0
        return False
    vr0 = pk[i, 3] - wvel[w, 0]
    vr1 = pk[i, 4] - wvel[w, 1]
    vr2 = pk[i, 5] - wvel[w, 2]
    vn = vr0 * nx + vr1 * ny + vr2 * nz
    prm = wtab[w, species[i]]
    fn, fy = _normal_ext(hz, lu, tang, roll, tors, stat, prm, whist[w, i], delta, vn, pk[i, 7], ai, 2.0 * ai)
    out[0, 0] = fn * nx
    out[0, 1] = fn * ny
    out[0, 2] = fn * nz
    out[0, 3] = 0.0
    out[0, 4] = 0.0
    out[0, 5] = 0.0
    out[0, 6] = 0.5 * delta
    if tang is not None:
        ft0, ft1, ft2, m0, m1, m2 = _friction_ext(
            tang, roll, tors, mind, stat, prm, whist[w, i], nx, ny, nz, vr0, vr1, vr2, vn, wp[i, 0], wp[i, 1],
            wp[i, 2], 0.0, 0.0, 0.0, ai - 0.5 * delta, 0.0, 2.0 * ai, ai, pk[i, 7], delta, fy, dt)
        out[0, 0] += ft0
        out[0, 1] += ft1
        out[0, 2] += ft2
        out[0, 3] = -(ny * ft2 - nz * ft1)
        out[0, 4] = -(nz * ft0 - nx * ft2)
        out[0, 5] = -(nx * ft1 - ny * ft0)
        out[0, 7] = m0
        out[0, 8] = m1
        out[0, 9] = m2
    return True
