"""Contact-law parts for the soft-sphere kernels: parameter-table columns and small scalar
functions (normal laws, springs, history layout, elastic energies), each compiled only when a
scene's force loop calls it (the calls sit in branches pruned for the laws a scene does not use).

The force functions that call them (``forces._pair_force``, ``forces._wall_force``) are inlined at
the Numba IR level into every pair and wall loop; they live in their own short file because
Numba's IR inlining copies each statement's source location together with the lines of its
file, so the inlining cost grows with the length of that file.
"""
import numpy as np

from ..jit import INLINE, njit

# rows of the parameter tables. Linear normal law and linear sliding spring:
K_ABS, K_PER, G_ABS, G_PER, KT, GT, MU = 0, 1, 2, 3, 4, 5, 6
#: static sliding friction (read only when the scene declares static ≠ dynamic somewhere)
MU_S = 7
#: rolling and torsion springs: stiffness, dashpot, dynamic and static Coulomb coefficients
KR, GR, MUR, MUR_S = 8, 9, 10, 11
KO, GO, MUO, MUO_S = 12, 13, 14, 15
#: Hertz: f = K δ^{3/2} + D √(m_eff K √δ) δ̇ with K = HZ_K + HZ_KR √R* (R* = a_i a_j/(a_i + a_j))
HZ_K, HZ_KR, HZ_D = 16, 17, 18
#: Luding: k1, k̂2, kc, φ_f, γ and δ*/a12 = k̂2/(k̂2 − k1) φ_f (a12 = 2 a_i a_j/(a_i + a_j))
LU_K1, LU_K2, LU_KC, LU_PHI, LU_G, LU_DSF = 19, 20, 21, 22, 23, 24
#: Hertz–Mindlin sliding spring: k_t = KT_HM √(R* δ) (= 8 G* √(R* δ)), γ_t = GT_HM √(m_eff k_t)
KT_HM, GT_HM = 25, 26
NPARAM = 27
#: width of a force buffer row: force (3), torque factor (3), δ/2, pair torque on i (3)
OUTW = 10


@njit(**INLINE)
def _hertz(k0, kr, dmp, delta, vn, meff, rs):
    """Hertz normal force f = K δ^{3/2} + D √(m_eff K √δ) δ̇, K = k0 + kr √R* (validation cases 5–6:
    with D = √5 |β|, β = ln r/√(ln² r + π²), the restitution is r at every impact speed)."""
    kk = k0 + kr * np.sqrt(rs)
    sd = np.sqrt(delta)
    return kk * delta * sd - dmp * np.sqrt(meff * kk * sd) * vn


@njit(**INLINE)
def _luding(k1, k2h, kc, phi, dsf, delta, a12, dm):
    """Luding's hysteretic elasto-plastic adhesive force f_hys (no dashpot) and the new δ_max.

    δ* = dsf·a12 = k̂2/(k̂2 − k1) φ_f a12; k2(δ_max) = k1 + (k̂2 − k1) δ_max/δ* (k̂2 for
    δ_max ≥ δ*); δ0 = (1 − k1/k2) δ_max. Branches (validation case 11, MercuryDPM's reading):
    plastic loading f = k1 δ while δ ≥ δ_max (δ_max follows δ); above δ* the contact stays on the
    k̂2 line f = k̂2 (δ − φ_f a12) (δ_max capped at δ*); un/reloading f = k2 (δ − δ0); adhesive
    f = −kc δ where the k2 line falls below −kc δ, δ_max then reset so that the k2(δ_max) line
    passes through (δ, −kc δ) exactly (the root of a quadratic, as k2 itself depends on δ_max)."""
    dstar = dsf * a12
    if delta >= dm:
        if delta <= dstar:
            return k1 * delta, delta
        return k2h * (delta - phi * a12), dstar
    if dm >= dstar:
        k2 = k2h
        d0 = phi * a12
    else:
        k2 = k1 + (k2h - k1) * dm / dstar
        d0 = (1.0 - k1 / k2) * dm
    f = k2 * (delta - d0)
    if f > -kc * delta:
        return f, dm
    # c dm² − c δ dm − (k1 + kc) δ = 0 with c = (k̂2 − k1)/δ*
    c = (k2h - k1) / dstar
    dmn = 0.5 * delta + np.sqrt(0.25 * delta * delta + (k1 + kc) * delta / c)
    if dmn > dstar:
        dmn = dstar
    return -kc * delta, dmn


@njit(**INLINE)
def _torsion(xo, vo, ko, go, mu_lim, mu, fy, dt):
    """Torsion spring (a scalar along n, objective by construction): ξ += v_o dt,
    f = −k_o ξ − γ_o v_o capped at μ|f_y| (ξ reset when sliding). Returns (ξ', f, sliding)."""
    xo += vo * dt
    fo = -ko * xo - go * vo
    if abs(fo) > mu_lim * abs(fy):
        fo = mu * abs(fy) if fo > 0.0 else -mu * abs(fy)
        if ko > 0.0:
            xo = -(fo + go * vo) / ko
        return xo, fo, True
    return xo, fo, False


@njit(**INLINE)
def _layout(tang, roll, tors, stat):
    """History columns (as dem.contact.history_layout): starts of ξ_r, ξ_o, the sliding flags of
    the tangential, rolling and torsion springs, and δ_max."""
    o_r = 3 if tang is not None else 0
    o_o = o_r + (3 if roll is not None else 0)
    o_f = o_o + (1 if tors is not None else 0)
    f_r = o_f + (1 if tang is not None else 0)
    f_o = f_r + (1 if roll is not None else 0)
    o_l = (f_o + (1 if tors is not None else 0)) if stat is not None else o_f
    return o_r, o_o, o_f, f_r, f_o, o_l


@njit(**INLINE)
def _width(tang, lu, roll, tors, stat):
    """Width of a history row (a compile-time constant for a given set of markers)."""
    return _layout(tang, roll, tors, stat)[5] + (1 if lu is not None else 0)


@njit(**INLINE)
def _resistance(h, tang, roll, tors, stat, prm, n0, n1, n2, dw0, dw1, dw2, ap, spin, fy, dt):
    """Rolling and torsion springs of one contact (history row h); returns the torque M on i.

    v_r = a' (ω_i − ω_j) × n: the rolling spring ξ_r, kept in the tangent plane like ξ_t, gives
    f_r = −k_r ξ_r − γ_r v_r (|f_r| ≤ μ_r |f_y|) and the torque a' n × f_r; v_o = a' n·(ω_i − ω_j):
    the torsion spring ξ_o gives f_o (|f_o| ≤ μ_o |f_y|) and the torque a' f_o n (on j: −M)."""
    o_r, o_o, o_f, f_r, f_o, o_l = _layout(tang, roll, tors, stat)
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    if roll is not None:
        mlim = prm[MUR]
        if stat is not None:
            if h[f_r] < 0.5:
                mlim = prm[MUR_S]
        y0, y1, y2, fr0, fr1, fr2, sl = _tangential_s(
            h[o_r], h[o_r + 1], h[o_r + 2], n0, n1, n2,
            ap * (dw1 * n2 - dw2 * n1), ap * (dw2 * n0 - dw0 * n2), ap * (dw0 * n1 - dw1 * n0),
            spin, prm[KR], prm[GR], mlim, prm[MUR], fy, dt)
        h[o_r] = y0
        h[o_r + 1] = y1
        h[o_r + 2] = y2
        if stat is not None:
            h[f_r] = 1.0 if sl else 0.0
        m0 += ap * (n1 * fr2 - n2 * fr1)
        m1 += ap * (n2 * fr0 - n0 * fr2)
        m2 += ap * (n0 * fr1 - n1 * fr0)
    if tors is not None:
        mlim = prm[MUO]
        if stat is not None:
            if h[f_o] < 0.5:
                mlim = prm[MUO_S]
        xo, fo, sl = _torsion(h[o_o], ap * (dw0 * n0 + dw1 * n1 + dw2 * n2), prm[KO], prm[GO], mlim,
                              prm[MUO], fy, dt)
        h[o_o] = xo
        if stat is not None:
            h[f_o] = 1.0 if sl else 0.0
        m0 += ap * fo * n0
        m1 += ap * fo * n1
        m2 += ap * fo * n2
    return m0, m1, m2


@njit(**INLINE)
def _sliding_limit(h, tang, roll, tors, stat, prm):
    """μ that a contact must exceed to slide: μ_s after a sticking step, μ_d while sliding."""
    o_f = _layout(tang, roll, tors, stat)[2]
    return prm[MU] if h[o_f] >= 0.5 else prm[MU_S]


@njit(**INLINE)
def _set_flag(h, tang, roll, tors, stat, sliding):
    h[_layout(tang, roll, tors, stat)[2]] = 1.0 if sliding else 0.0


@njit(**INLINE)
def _mindlin(k_hm, g_hm, delta, rs, meff):
    """Hertz–Mindlin sliding spring k_t = 8 G* √(R* δ), γ_t = 2√(5/6)|β| √(m_eff k_t) (case 7)."""
    kt = k_hm * np.sqrt(delta * rs)
    return kt, g_hm * np.sqrt(meff * kt)


@njit(**INLINE)
def _tangential_s(x0, x1, x2, n0, n1, n2, vt0, vt1, vt2, spin, kt, gt, mu_lim, mu, fn, dt):
    """One update of a tangential spring ξ = (x0, x1, x2); returns (ξ', f_t, sliding).

    ξ turns with the contact — into the new tangent plane, and about n by the angle
    spin = ½(ω_i + ω_j)·n dt (to second order) — keeping |ξ| (objective: a rigid rotation of the
    pair leaves |ξ| and |f_t| unchanged); then ξ += v_t dt; f_t = −k_t ξ − γ_t v_t. Coulomb: the
    contact slides when |f_t| > mu_lim |f_n| (mu_lim: the static coefficient after a sticking
    step, the dynamic one while sliding), and then |f_t| = mu |f_n| (dynamic) with ξ reset to
    −(f_t + γ_t v_t)/k_t. Scalars only, so the call costs no array reference counting and LLVM
    inlines it. The same update serves the rolling spring (v_t → v_r)."""
    xn = x0 * n0 + x1 * n1 + x2 * n2
    old2 = x0 * x0 + x1 * x1 + x2 * x2
    x0 -= xn * n0
    x1 -= xn * n1
    x2 -= xn * n2
    c0 = n1 * x2 - n2 * x1
    c1 = n2 * x0 - n0 * x2
    c2 = n0 * x1 - n1 * x0
    cs = 1.0 - 0.5 * spin * spin
    x0 = cs * x0 + spin * c0
    x1 = cs * x1 + spin * c1
    x2 = cs * x2 + spin * c2
    new2 = x0 * x0 + x1 * x1 + x2 * x2
    if new2 > 0.0:
        sc = np.sqrt(old2 / new2)
        x0 *= sc
        x1 *= sc
        x2 *= sc
    x0 += vt0 * dt
    x1 += vt1 * dt
    x2 += vt2 * dt
    ft0 = -kt * x0 - gt * vt0
    ft1 = -kt * x1 - gt * vt1
    ft2 = -kt * x2 - gt * vt2
    ft2m = ft0 * ft0 + ft1 * ft1 + ft2 * ft2
    flim = mu_lim * abs(fn)
    if ft2m > flim * flim:
        sc = mu * abs(fn) / np.sqrt(ft2m)
        ft0 *= sc
        ft1 *= sc
        ft2 *= sc
        if kt > 0.0:
            x0 = -(ft0 + gt * vt0) / kt
            x1 = -(ft1 + gt * vt1) / kt
            x2 = -(ft2 + gt * vt2) / kt
        return x0, x1, x2, ft0, ft1, ft2, True
    return x0, x1, x2, ft0, ft1, ft2, False


@njit(**INLINE)
def _elastic_energy(hz, lu, prm, delta, meff, rs, a12, dm):
    """Elastic energy of the normal spring: ½kδ² (linear), (2/5) K δ^{5/2} (Hertz), and for
    Luding the energy ½ k2 (δ − δ0)² that unloading along the current k2 line would give back."""
    if hz is not None:
        kk = prm[HZ_K] + prm[HZ_KR] * np.sqrt(rs)
        return 0.4 * kk * delta * delta * np.sqrt(delta)
    if lu is not None:
        k1 = prm[LU_K1]
        dstar = prm[LU_DSF] * a12
        if dm >= dstar:
            k2 = prm[LU_K2]
            d0 = prm[LU_PHI] * a12
        else:
            k2 = k1 + (prm[LU_K2] - k1) * dm / dstar
            d0 = (1.0 - k1 / k2) * dm
        return 0.5 * k2 * (delta - d0) ** 2
    k = prm[K_ABS] + prm[K_PER] * meff
    return 0.5 * k * delta * delta


@njit(**INLINE)
def _spring_energy(roll, tors, mind, prm, h, delta, rs, width):
    """½ k_t |ξ_t|² + ½ k_r |ξ_r|² + ½ k_o ξ_o² of one contact's history row h."""
    kt = prm[KT_HM] * np.sqrt(delta * rs) if mind is not None else prm[KT]
    e = 0.5 * kt * (h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
    o = 3
    if roll is not None:
        e += 0.5 * prm[KR] * (h[3] ** 2 + h[4] ** 2 + h[5] ** 2)
        o = 6
    if tors is not None:
        e += 0.5 * prm[KO] * h[o] ** 2
    return e
