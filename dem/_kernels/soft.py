"""Soft-sphere DEM: contact forces and the time-step loop (velocity Verlet with rotation).

One step, in the order it runs (``run_steps`` / ``run_steps_parallel``)::

    v_half  = v + dt/2 a           ω_half = ω + dt/2 α          (first half-kick)
    x      += dt v_half                                         (drift; positions stay unwrapped)
    v_pred  = v_half + dt/2 a      ω_pred = ω_half + dt/2 α     (velocity predicted at t + dt)
    if max |x − x_ref| > skin/2:  rebuild the Verlet list, carry the contact history over
    f, τ    = Σ pair contacts + Σ wall contacts (dashpots with v_pred, ω_pred)
    a       = f/m + g              α = τ/I
    v       = v_half + dt/2 a      ω = ω_half + dt/2 α          (second half-kick)

The dashpots use the velocity predicted at the full step; LAMMPS ``gran/hooke`` uses the half-step
velocity, half a step behind, which for strong damping (r = 0.1) is an O(dt) restitution error.

Pair forces are scattered (``pair_forces_scatter``; linear laws by the staged SIMD loop of
:mod:`.staged`) into a force buffer, then every particle adds its walls and is kicked and drifted
(``gather_walls_kick``). On several threads the rows are cut into one block per thread (shares
of the listed pairs, rebalanced from the threads' measured times, ``_rebalance``), and each
thread computes every force on the particles of its block: first its ghost pairs (the pairs from
rows below the block into it, computed a second time, as LAMMPS does across subdomains with
newton off), then its own rows, writing only its own particles, into a buffer of its own; then
it kicks them (in 8 chunks). Every particle so receives its contributions in the order of the
one-thread loop: with no atomics and no merging, a run gives the same bits on any number of
threads. The threads run the steps between two list rebuilds (at most ``REBALANCE_EVERY`` of
them) as one team in one parallel region, meeting at a spin barrier after each phase
(:mod:`.sync`; opening a region per phase cost a thread wake-up per phase).

Contact parameters come as tables indexed by species: ``pp[s_i, s_j]`` for pairs and
``wp[w, s_i]`` for walls, each a row PARAM_* below; the normal law is f = k δ + γ δ̇ with
k = k_abs + k_per·m_eff and γ = γ_abs + γ_per·m_eff (constants, or (r, t_c) resolved per m_eff).
Tangential: LAMMPS ``gran/hooke/history`` — spring ξ kept in the tangent plane (rotated, so |ξ| is
preserved: objective), f_t = −k_t ξ − γ_t v_t, capped at μ|f_n| with ξ reset to −(f_t + γ_t v_t)/k_t.

When ``tang`` is None (no tangential law in the scene) Numba prunes every tangential and
rotational branch at compile time: a frictionless scene compiles and computes none of it.
"""
import numpy as np

from ..jit import FORCE_INLINE, INLINE, JIT, JIT_PARALLEL, njit, prange
from .cells import build_list, build_list_parallel, pair_rows, transfer_history
from .hgrid import build_list_hgrid, build_list_hgrid_parallel
from .staged import lin_pairs_staged, new_stage, owns_i, owns_j
from .sync import BAR_SIZE, barrier, join, monotonic

from .forces import _apart, _clear_row, _clear_wall_row, _pair_force_ext, _wall_apart, _wall_force_ext
from .laws import _width
from .laws import (G_ABS, G_PER, GO, GR, GT, GT_HM, HZ_D, HZ_K, HZ_KR, K_ABS, K_PER, KO, KR, KT,  # noqa: F401
                   KT_HM, LU_DSF, LU_G, LU_K1, LU_K2, LU_KC, LU_PHI, MU, MU_S, MUO, MUO_S, MUR, MUR_S,
                   NPARAM, OUTW, _elastic_energy, _spring_energy)


@njit(**FORCE_INLINE)
def _pair_force(i, j, s0, s1, s2, pk, wp, species, pp, tang, hist, p, dt, out, op):
    """Force on i from j into out[op, 0:3], the torque factor q = −n × f_t into out[op, 3:6] and
    δ/2 into out[op, 6] (torque on i: (a_i − δ/2) q, on j: (a_j − δ/2) q: the lever arms reach
    the contact point). Returns True when the pair touches; a pair that does not
    touch leaves out alone and clears its history. pk rows are (x, y, z, v_pred x, y, z, radius,
    mass): one cache line per particle."""
    d0 = pk[i, 0] - pk[j, 0] + s0
    d1 = pk[i, 1] - pk[j, 1] + s1
    d2 = pk[i, 2] - pk[j, 2] + s2
    ai = pk[i, 6]
    aj = pk[j, 6]
    R = ai + aj
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    if r2 >= R * R:
        if tang is not None:
            hist[p, 0] = 0.0
            hist[p, 1] = 0.0
            hist[p, 2] = 0.0
        return False
    r = np.sqrt(r2)
    rinv = 1.0 / r
    n0 = d0 * rinv
    n1 = d1 * rinv
    n2 = d2 * rinv
    delta = R - r
    vr0 = pk[i, 3] - pk[j, 3]
    vr1 = pk[i, 4] - pk[j, 4]
    vr2 = pk[i, 5] - pk[j, 5]
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2
    mi = pk[i, 7]
    mj = pk[j, 7]
    meff = mi * mj / (mi + mj)
    if pp.shape[0] == 1:
        prm = pp[0, 0]
    else:
        prm = pp[species[i], species[j]]
    k = prm[K_ABS] + prm[K_PER] * meff
    g = prm[G_ABS] + prm[G_PER] * meff
    fn = k * delta - g * vn
    out[op, 0] = fn * n0
    out[op, 1] = fn * n1
    out[op, 2] = fn * n2
    out[op, 3] = 0.0
    out[op, 4] = 0.0
    out[op, 5] = 0.0
    out[op, 6] = 0.5 * delta
    if tang is not None:
        # relative velocity of the contact points, with the lever arms a − δ/2 from the centres
        # to the contact point (their sum is |r_i − r_j|, so a rigid rotation of the pair gives
        # exactly zero): v_i − v_j − (a'_i ω_i + a'_j ω_j) × n
        li = ai - 0.5 * delta
        lj = aj - 0.5 * delta
        w0 = li * wp[i, 0] + lj * wp[j, 0]
        w1 = li * wp[i, 1] + lj * wp[j, 1]
        w2 = li * wp[i, 2] + lj * wp[j, 2]
        vt0 = vr0 - vn * n0 - (w1 * n2 - w2 * n1)
        vt1 = vr1 - vn * n1 - (w2 * n0 - w0 * n2)
        vt2 = vr2 - vn * n2 - (w0 * n1 - w1 * n0)
        spin = 0.5 * dt * ((wp[i, 0] + wp[j, 0]) * n0 + (wp[i, 1] + wp[j, 1]) * n1
                           + (wp[i, 2] + wp[j, 2]) * n2)
        x0, x1, x2, ft0, ft1, ft2 = _tangential(hist[p, 0], hist[p, 1], hist[p, 2], n0, n1, n2,
                                                vt0, vt1, vt2, spin, prm[KT], prm[GT], prm[MU], fn, dt)
        hist[p, 0] = x0
        hist[p, 1] = x1
        hist[p, 2] = x2
        out[op, 0] += ft0
        out[op, 1] += ft1
        out[op, 2] += ft2
        out[op, 3] = -(n1 * ft2 - n2 * ft1)
        out[op, 4] = -(n2 * ft0 - n0 * ft2)
        out[op, 5] = -(n0 * ft1 - n1 * ft0)
    return True


@njit(**INLINE)
def _tangential(x0, x1, x2, n0, n1, n2, vt0, vt1, vt2, spin, kt, gt, mu, fn, dt):
    """One update of a tangential spring ξ = (x0, x1, x2); returns (ξ', f_t).

    ξ turns with the contact — into the new tangent plane, and about n by the angle
    spin = ½(ω_i + ω_j)·n dt (to second order) — keeping |ξ| (objective: a rigid rotation of the
    pair leaves |ξ| and |f_t| unchanged); then ξ += v_t dt; f_t = −k_t ξ − γ_t v_t with the
    Coulomb cap |f_t| ≤ μ|f_n| (ξ reset to −(f_t + γ_t v_t)/k_t when sliding). Scalars only, so
    the call costs no array reference counting and LLVM inlines it."""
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
    fmax = mu * abs(fn)
    if ft2m > fmax * fmax:
        sc = fmax / np.sqrt(ft2m)
        ft0 *= sc
        ft1 *= sc
        ft2 *= sc
        if kt > 0.0:
            x0 = -(ft0 + gt * vt0) / kt
            x1 = -(ft1 + gt * vt1) / kt
            x2 = -(ft2 + gt * vt2) / kt
    return x0, x1, x2, ft0, ft1, ft2


@njit(**FORCE_INLINE)
def _wall_force(i, w, pk, wp, species, wpt, wnrm, wvel, wtab, tang, whist, dt, out):
    """Force, torque factor and δ/2 on particle i from plane w (normal pointing into the particle
    side) into out[0, 0:7] (lever arm a − δ/2, as for pairs); returns True when they touch."""
    nx = wnrm[w, 0]
    ny = wnrm[w, 1]
    nz = wnrm[w, 2]
    dist = (pk[i, 0] - wpt[w, 0]) * nx + (pk[i, 1] - wpt[w, 1]) * ny + (pk[i, 2] - wpt[w, 2]) * nz
    ai = pk[i, 6]
    delta = ai - dist
    if delta <= 0.0:
        if tang is not None:
            whist[w, i, 0] = 0.0
            whist[w, i, 1] = 0.0
            whist[w, i, 2] = 0.0
        return False
    vr0 = pk[i, 3] - wvel[w, 0]
    vr1 = pk[i, 4] - wvel[w, 1]
    vr2 = pk[i, 5] - wvel[w, 2]
    vn = vr0 * nx + vr1 * ny + vr2 * nz
    meff = pk[i, 7]
    prm = wtab[w, species[i]]
    k = prm[K_ABS] + prm[K_PER] * meff
    g = prm[G_ABS] + prm[G_PER] * meff
    fn = k * delta - g * vn
    out[0, 0] = fn * nx
    out[0, 1] = fn * ny
    out[0, 2] = fn * nz
    out[0, 3] = 0.0
    out[0, 4] = 0.0
    out[0, 5] = 0.0
    out[0, 6] = 0.5 * delta
    if tang is not None:
        li = ai - 0.5 * delta
        w0 = li * wp[i, 0]
        w1 = li * wp[i, 1]
        w2 = li * wp[i, 2]
        vt0 = vr0 - vn * nx - (w1 * nz - w2 * ny)
        vt1 = vr1 - vn * ny - (w2 * nx - w0 * nz)
        vt2 = vr2 - vn * nz - (w0 * ny - w1 * nx)
        spin = 0.5 * dt * (wp[i, 0] * nx + wp[i, 1] * ny + wp[i, 2] * nz)
        x0, x1, x2, ft0, ft1, ft2 = _tangential(whist[w, i, 0], whist[w, i, 1], whist[w, i, 2], nx, ny,
                                                nz, vt0, vt1, vt2, spin, prm[KT], prm[GT], prm[MU], fn, dt)
        whist[w, i, 0] = x0
        whist[w, i, 1] = x1
        whist[w, i, 2] = x2
        out[0, 0] += ft0
        out[0, 1] += ft1
        out[0, 2] += ft2
        out[0, 3] = -(ny * ft2 - nz * ft1)
        out[0, 4] = -(nz * ft0 - nx * ft2)
        out[0, 5] = -(nx * ft1 - ny * ft0)
    return True


@njit(**INLINE)
def pair_forces(lo, hi, ptr, nbr, shift, pk, wp, species, pp, tang, hz, lu, roll, tors, mind, stat, hist,
                dt, pf, touch):
    """Pair forces of the rows lo ≤ i < hi into pf[p] (and touch[p])."""
    for i in range(lo, hi):
        for p in range(ptr[i], ptr[i + 1]):
            if hz is None and lu is None and roll is None and tors is None and mind is None and stat is None:
                touch[p] = _pair_force(i, nbr[p], shift[p, 0], shift[p, 1], shift[p, 2], pk, wp, species,
                                       pp, tang, hist, p, dt, pf, p)
            elif _apart(i, nbr[p], shift[p, 0], shift[p, 1], shift[p, 2], pk):
                if tang is not None or lu is not None:
                    _clear_row(hist, p, _width(tang, lu, roll, tors, stat))
                touch[p] = False
            else:
                touch[p] = _pair_force_ext(i, nbr[p], shift[p, 0], shift[p, 1], shift[p, 2], pk, wp, species,
                                           pp, tang, hz, lu, roll, tors, mind, stat, hist, p, dt, pf, p)


@njit(**INLINE)
def _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat):
    """The row of each listed pair where the pair loop reads it (the linear law's loops over the
    pairs alone, with or without the sliding spring: :func:`.staged._direct`,
    :func:`.staged._stage`); an empty array for every other law."""
    if hz is None and lu is None and roll is None and tors is None and mind is None and stat is None:
        return pair_rows(ptr)
    return np.empty(0, dtype=np.int64)


@njit(**INLINE)
def pair_forces_scatter(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, mono, tang, hz, lu, roll, tors, mind, stat,
                        hist, dt, f, tq, buf, stage, own):
    """Pair loop over the rows lo ≤ i < hi adding each pair's force to f[i] and −f to f[j] (and
    the torques to tq): contributions reach every particle in increasing pair order. own: None
    (one thread: every particle), or the threaded step's block (lo, hi) as unsigned integers,
    the only particles this call writes (:func:`.staged.owns_i`, :func:`_thread_pairs`).

    The force function is chosen before Numba inlines it (the branch on the laws' markers is
    pruned first): linear scenes, with or without the linear sliding spring, run the staged SIMD
    loop :func:`.staged.lin_pairs_staged` (the arithmetic of :func:`_pair_force` in IEEE order:
    the same bits without friction; with friction it agrees to rounding, see :mod:`.staged`);
    any other law :func:`forces._pair_force_ext`, one pair at a time."""
    if hz is None and lu is None and roll is None and tors is None and mind is None and stat is None:
        lin_pairs_staged(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, mono, tang, hist, dt, f, tq, stage, own)
        return
    for i in range(lo, hi):
        for p in range(ptr[i], ptr[i + 1]):
            j = nbr[p]
            if _apart(i, j, shift[p, 0], shift[p, 1], shift[p, 2], pk):
                if tang is not None or lu is not None:
                    _clear_row(hist, p, _width(tang, lu, roll, tors, stat))
                touching = False
            else:
                touching = _pair_force_ext(i, j, shift[p, 0], shift[p, 1], shift[p, 2], pk, wp, species, pp,
                                           tang, hz, lu, roll, tors, mind, stat, hist, p, dt, buf, 0)
            if touching:
                if owns_i(np.uint64(i), own):
                    f[i, 0] += buf[0, 0]
                    f[i, 1] += buf[0, 1]
                    f[i, 2] += buf[0, 2]
                    if tang is not None:
                        for c in range(3):
                            tq[i, c] += (pk[i, 6] - buf[0, 6]) * buf[0, 3 + c]
                        if roll is not None or tors is not None:
                            for c in range(3):
                                tq[i, c] += buf[0, 7 + c]
                if owns_j(np.uint64(j), own):
                    f[j, 0] -= buf[0, 0]
                    f[j, 1] -= buf[0, 1]
                    f[j, 2] -= buf[0, 2]
                    if tang is not None:
                        for c in range(3):
                            tq[j, c] += (pk[j, 6] - buf[0, 6]) * buf[0, 3 + c]
                        if roll is not None or tors is not None:
                            for c in range(3):
                                tq[j, c] -= buf[0, 7 + c]


@njit(**INLINE)
def gather_walls_kick(lo, hi, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, species,
                      gravity, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist, dt, last, wbuf,
                      mono):
    """For lo ≤ i < hi: f = fbuf[0, i] + the wall forces, τ = tbuf[0, i] + the wall torques (the
    pair forces, scattered into the buffer; cleared here); a = f/m + g, α = τ/I and the second
    half-kick; unless this is the chunk's last step, the next step's first half-kick, drift and
    prediction too (a, α are stored only on the last step, the only time they are needed).
    Returns max |v_half|² of the next step (0 on the last step).

    Each wall is added to the buffer in its own pass over the rows (:func:`_add_wall`; the sums
    of the per-particle wall loop, in the same order: the same bits), so the kick runs the
    wall-free loop :func:`_gather_kick`: with the wall loop and its contact law in the body, the
    compiled particle loop reloaded its array pointers from the stack at every particle."""
    for wl in range(wpt.shape[0]):
        _add_wall(lo, hi, wl, fbuf, tbuf, pk, wp, species, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind,
                  stat, whist, dt, wbuf)
    return _gather_kick(lo, hi, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, gravity, tang, dt, last, mono)


@njit(**INLINE)
def _add_wall(lo, hi, wl, fbuf, tbuf, pk, wp, species, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat,
              whist, dt, wbuf):
    """The force (torque) of plane wl on each particle lo ≤ i < hi added to fbuf[0, i] (tbuf[0, i]);
    the wall's contact history updated, or cleared where the particle does not touch it."""
    for i in range(lo, hi):
        if hz is None and lu is None and roll is None and tors is None and mind is None and stat is None:
            touching = _wall_force(i, wl, pk, wp, species, wpt, wnrm, wvel, wtab, tang, whist, dt, wbuf)
        elif _wall_apart(i, wl, pk, wpt, wnrm):
            if tang is not None or lu is not None:
                _clear_wall_row(whist, wl, i, _width(tang, lu, roll, tors, stat))
            touching = False
        else:
            touching = _wall_force_ext(i, wl, pk, wp, species, wpt, wnrm, wvel, wtab, tang, hz, lu, roll,
                                       tors, mind, stat, whist, dt, wbuf)
        if touching:
            fbuf[0, i, 0] += wbuf[0, 0]
            fbuf[0, i, 1] += wbuf[0, 1]
            fbuf[0, i, 2] += wbuf[0, 2]
            if tang is not None:
                tbuf[0, i, 0] += (pk[i, 6] - wbuf[0, 6]) * wbuf[0, 3]
                tbuf[0, i, 1] += (pk[i, 6] - wbuf[0, 6]) * wbuf[0, 4]
                tbuf[0, i, 2] += (pk[i, 6] - wbuf[0, 6]) * wbuf[0, 5]
                if roll is not None or tors is not None:
                    tbuf[0, i, 0] += wbuf[0, 7]
                    tbuf[0, i, 1] += wbuf[0, 8]
                    tbuf[0, i, 2] += wbuf[0, 9]


@njit(**INLINE)
def _gather_kick(lo, hi, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, gravity, tang, dt, last, mono):
    """The kick of :func:`gather_walls_kick` once the walls are in the buffers.

    mono = (a, m, I) when every particle has radius a, mass m and moment of inertia I (else
    None): 1/m and 1/I are then computed once, not per particle (the same values: the same bits;
    a division per particle was a third of this loop's time)."""
    h = 0.5 * dt
    vmax2 = 0.0
    minv_mono = 1.0 / mono[1] if mono is not None else 0.0
    iinv_mono = 1.0 / mono[2] if mono is not None and tang is not None else 0.0
    g0 = gravity[0]
    g1 = gravity[1]
    g2 = gravity[2]
    for i in range(lo, hi):
        f0, f1, f2, t0, t1, t2 = _take_buffer(i, fbuf, tbuf, tang)
        minv = minv_mono if mono is not None else 1.0 / pk[i, 7]
        s2 = _kick(i, f0, f1, f2, t0, t1, t2, minv, iinv_mono, g0, g1, g2, v, w, a, alpha, pk, wp, inertia, tang,
                   h, dt, last, mono)
        if s2 > vmax2:
            vmax2 = s2
    return vmax2


@njit(**INLINE)
def _take_buffer(i, fbuf, tbuf, tang):
    """fbuf[0, i] and tbuf[0, i] (zeros without tang), each cleared after it is read."""
    f0, f1, f2 = _take_row(fbuf, i)
    t0 = t1 = t2 = 0.0
    if tang is not None:
        t0, t1, t2 = _take_row(tbuf, i)
    return f0, f1, f2, t0, t1, t2


@njit(**INLINE)
def _take_row(buf, i):
    """buf[0, i, 0:3], cleared after it is read."""
    b0 = buf[0, i, 0]
    b1 = buf[0, i, 1]
    b2 = buf[0, i, 2]
    buf[0, i, 0] = 0.0
    buf[0, i, 1] = 0.0
    buf[0, i, 2] = 0.0
    return b0, b1, b2


@njit(**INLINE)
def _half_kicks(i, acc, vel, pred, c0, a0, a1, a2, h, last):
    """vel[i] += h acc (acc = (a0, a1, a2) stored when last); else a second h acc (v_half of the
    next step, returned) and the prediction pred[i, c0:c0+3] = v_half + h acc. Written out per
    component: a loop over the components with selects of a0, a1, a2 compiled to slower code."""
    if last:
        acc[i, 0] = a0
        acc[i, 1] = a1
        acc[i, 2] = a2
        vel[i, 0] = vel[i, 0] + h * a0
        vel[i, 1] = vel[i, 1] + h * a1
        vel[i, 2] = vel[i, 2] + h * a2
        return 0.0, 0.0, 0.0
    vh0 = (vel[i, 0] + h * a0) + h * a0
    vh1 = (vel[i, 1] + h * a1) + h * a1
    vh2 = (vel[i, 2] + h * a2) + h * a2
    vel[i, 0] = vh0
    vel[i, 1] = vh1
    vel[i, 2] = vh2
    pred[i, c0] = vh0 + h * a0
    pred[i, c0 + 1] = vh1 + h * a1
    pred[i, c0 + 2] = vh2 + h * a2
    return vh0, vh1, vh2


@njit(**INLINE)
def _kick(i, f0, f1, f2, t0, t1, t2, minv, iinv_mono, g0, g1, g2, v, w, a, alpha, pk, wp, inertia, tang, h, dt,
          last, mono):
    """Particle i with force f and torque t: a = f/m + g (minv = 1/m), α = τ/I (1/I = iinv_mono
    when mono), the second half-kick; unless last, the next step's first half-kick, drift and
    prediction too (a, α stored only when last). Returns |v_half|² (0 when last)."""
    vh0, vh1, vh2 = _half_kicks(i, a, v, pk, 3, f0 * minv + g0, f1 * minv + g1, f2 * minv + g2, h, last)
    s2 = 0.0
    if not last:
        pk[i, 0] += dt * vh0
        pk[i, 1] += dt * vh1
        pk[i, 2] += dt * vh2
        s2 = vh0 * vh0 + vh1 * vh1 + vh2 * vh2
    if tang is not None:
        iinv = iinv_mono if mono is not None else 1.0 / inertia[i]
        _half_kicks(i, alpha, w, wp, 0, t0 * iinv, t1 * iinv, t2 * iinv, h, last)
    return s2


@njit(**INLINE)
def kick_drift(lo, hi, v, w, a, alpha, pk, wp, dt, tang):
    """First half-kick (v then holds v_half), drift of pk's positions, prediction of v and ω;
    returns max |v_half|² (for the displacement bound)."""
    h = 0.5 * dt
    vmax2 = 0.0
    for i in range(lo, hi):
        s2 = 0.0
        for c in range(3):
            vh = v[i, c] + h * a[i, c]
            v[i, c] = vh
            pk[i, c] += dt * vh
            pk[i, 3 + c] = vh + h * a[i, c]
            s2 += vh * vh
            if tang is not None:
                wh = w[i, c] + h * alpha[i, c]
                w[i, c] = wh
                wp[i, c] = wh + h * alpha[i, c]
        if s2 > vmax2:
            vmax2 = s2
    return vmax2


@njit(**JIT)
def pack(x, radius, mass, pk):
    """pk rows (x, ·, ·, ·, radius, mass); the predicted velocity is filled by the first kick."""
    for i in range(x.shape[0]):
        for c in range(3):
            pk[i, c] = x[i, c]
        pk[i, 6] = radius[i]
        pk[i, 7] = mass[i]


@njit(**JIT)
def unpack(pk, x):
    for i in range(x.shape[0]):
        for c in range(3):
            x[i, c] = pk[i, c]


@njit(**INLINE)
def _move_walls(wpt, wpt0, wvel, tnow):
    for wl in range(wpt.shape[0]):
        for c in range(3):
            wpt[wl, c] = wpt0[wl, c] + wvel[wl, c] * tnow


@njit(**JIT)
def run_steps(nsteps, dt, t0, x, v, w, a, alpha, radius, mass, inertia, species, gravity,
              lo, L, periodic, skin, cutoff, hgrid, dimension, pp, mono,
              wpt0, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist,
              nlist, ptr, nbr, shift, hist, pk, wp):
    """Advance nsteps on one thread. Returns the (possibly rebuilt) list (ptr, nbr, shift, hist)
    and the number of rebuilds; t0 is the time at the start.

    nlist[0] bounds the displacement of any particle since the last rebuild (Σ dt·max|v_half|);
    the list is rebuilt when it exceeds skin/2, by linked cells of edge cutoff when hgrid is None
    (Numba then compiles no hierarchical grid) or on the hierarchical grid of level sizes hgrid
    (:mod:`.hgrid`; the same list). The second half-kick of a step and the first of
    the next run in one loop with the same arithmetic as two, so chunking changes no bit."""
    n = x.shape[0]
    rebuilds = 0
    wpt = wpt0.copy()
    wbuf = np.empty((1, OUTW))
    sbi, sbo, srow, spair = new_stage(1)
    fbuf = np.zeros((1, n, 3))
    tbuf = np.zeros((1, n if tang is not None else 0, 3))
    pack(x, radius, mass, pk)
    prow = _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat)
    vmax2 = kick_drift(0, n, v, w, a, alpha, pk, wp, dt, tang)
    for s in range(nsteps):
        nlist[0] += dt * np.sqrt(vmax2)
        _move_walls(wpt, wpt0, wvel, t0 + (s + 1) * dt)
        if nlist[0] > 0.5 * skin:
            if hgrid is None:
                nptr, nnbr, nshift = build_list(pk, radius, skin, lo, L, periodic, cutoff, dimension)
            else:
                nptr, nnbr, nshift = build_list_hgrid(pk, radius, skin, lo, L, periodic, hgrid,
                                                      dimension)
            if tang is not None or lu is not None:
                hist = transfer_history(ptr, nbr, hist, nptr, nnbr, hist.shape[1])
            ptr = nptr
            nbr = nnbr
            shift = nshift
            prow = _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat)
            nlist[0] = 0.0
            rebuilds += 1
        pair_forces_scatter(0, n, ptr, nbr, prow, shift, pk, wp, species, pp, mono, tang, hz, lu, roll, tors, mind, stat, hist, dt, fbuf[0],
                            tbuf[0], wbuf, (sbi[0], sbo[0], srow[0], spair[0]), None)
        vmax2 = gather_walls_kick(0, n, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, species, gravity,
                                  wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist, dt, s == nsteps - 1, wbuf,
                                  mono)
    unpack(pk, x)
    return ptr, nbr, shift, hist, rebuilds


@njit(**JIT_PARALLEL)
def _par_kick_drift(n, v, w, a, alpha, pk, wp, dt, tang, cmax):
    nchunk = cmax.shape[0]
    for ch in prange(nchunk):
        cmax[ch] = kick_drift(ch * n // nchunk, (ch + 1) * n // nchunk, v, w, a, alpha, pk, wp, dt, tang)


@njit(**INLINE)
def _pair_blocks(ptr, n, share):
    """Row boundaries of one block per thread, block t holding about the fraction share[t] of the
    listed pairs (rows[0] = 0, rows[nt] = n)."""
    nt = share.shape[0]
    rows = np.empty(nt + 1, dtype=np.int64)
    m = ptr[n]
    r = 0
    rows[0] = 0
    acc = 0.0
    for t in range(1, nt):
        acc += share[t - 1]
        target = int(acc * m)
        while r < n and ptr[r] < target:
            r += 1
        rows[t] = r
    rows[nt] = n
    return rows


#: the threads' work shares move at most this far from equal (a fraction of 1/nt)
SHARE_SPREAD = 0.5
#: the team stops to rebalance its blocks at least every this many steps (also at every list rebuild)
REBALANCE_EVERY = 100


@njit(**INLINE)
def _rebalance(share, busy):
    """New work shares from the busy time busy[t] (s) thread t took for its share[t] of the pairs
    over the last list interval: halfway to the shares that would have made the busy times equal,
    each kept within (1 ± SHARE_SPREAD)/nt. The blocks so follow the ghosts' extra work, the gather's
    unequal particle counts, and cores that run at different speeds (on the 2-vCPU test guest the
    threads' pair phases differed by up to 40 %). The cut of the blocks changes no bit
    (:func:`_thread_pairs`), so measured times may steer it."""
    nt = share.shape[0]
    tot = 0.0
    for t in range(nt):
        if not busy[t] > 0.0:
            return
        tot += share[t] / busy[t]
    lo = (1.0 - SHARE_SPREAD) / nt
    hi = (1.0 + SHARE_SPREAD) / nt
    norm = 0.0
    for t in range(nt):
        share[t] = min(max(0.5 * share[t] + 0.5 * (share[t] / busy[t]) / tot, lo), hi)
        norm += share[t]
    for t in range(nt):
        share[t] /= norm


@njit(**INLINE)
def _gather_chunks(rows, per):
    """Row boundaries of the gather's chunks: per chunks of equal size in each thread's block
    [rows[t], rows[t+1]) (chunk c lies in thread c // per's block)."""
    nt = rows.shape[0] - 1
    gch = np.empty(nt * per + 1, dtype=np.int64)
    for t in range(nt):
        lo = rows[t]
        hi = rows[t + 1]
        for r in range(per):
            gch[t * per + r] = lo + r * (hi - lo) // per
    gch[nt * per] = rows[nt]
    return gch


@njit(**INLINE)
def _ghosts(ptr, nbr, shift, hist, rows):
    """The ghost pairs of every thread's block [lo, hi) = [rows[t], rows[t+1]): the listed pairs
    (i, j) with i < lo and lo ≤ j < hi, whose force on j that thread computes again (as LAMMPS
    does with newton off across subdomains) instead of receiving it from the thread of i.
    Returns (gptr, gnbr, gprow, gshift, ghist, gfirst): per thread t a list over the rows
    0..n-1 (gptr[t], offsets into the shared gnbr, gprow (the row of each), gshift), each ghost's
    own copy of its pair's contact history (ghist: the ghost is computed with the arithmetic of
    the pair itself, so the copy stays equal to hist[p], bit for bit, until the next rebuild), and
    the first row holding a ghost of t (gfirst[t]; rows[t] when none)."""
    nt = rows.shape[0] - 1
    n = ptr.shape[0] - 1
    gptr = np.zeros((nt, n + 1), dtype=np.int64)
    gfirst = np.empty(nt, dtype=np.int64)
    tot = 0
    for t in range(nt):
        lo = rows[t]
        hi = rows[t + 1]
        gfirst[t] = lo
        gptr[t, 0] = tot
        for i in range(lo):
            for p in range(ptr[i], ptr[i + 1]):
                if lo <= nbr[p] < hi:
                    if gfirst[t] == lo:
                        gfirst[t] = i
                    tot += 1
            gptr[t, i + 1] = tot
        for i in range(lo, n):
            gptr[t, i + 1] = tot
    gnbr = np.empty(tot, dtype=np.int64)
    gprow = np.empty(tot, dtype=np.int64)
    gshift = np.empty((tot, 3))
    ghist = np.empty((tot, hist.shape[1]))
    for t in range(nt):
        lo = rows[t]
        hi = rows[t + 1]
        for i in range(lo):
            q = gptr[t, i]
            for p in range(ptr[i], ptr[i + 1]):
                j = nbr[p]
                if lo <= j < hi:
                    gnbr[q] = j
                    gprow[q] = i
                    for c in range(3):
                        gshift[q, c] = shift[p, c]
                    for c in range(hist.shape[1]):
                        ghist[q, c] = hist[p, c]
                    q += 1
    return gptr, gnbr, gprow, gshift, ghist, gfirst


@njit(**INLINE)
def _thread_pairs(t, rows, ptr, nbr, prow, shift, ghosts, pk, wp, species, pp, mono, tang, hz, lu, roll, tors, mind,
                  stat, hist, dt, fbuf, tbuf, buf, sbi, sbo, srow, spair):
    """Thread t's pair phase into fbuf[t], written only for the particles of its block
    [rows[t], rows[t+1]) (:func:`_pair_blocks`): first its ghost pairs (:func:`_ghosts`; rows
    below the block, forces on j only), then the rows of the block (forces on j only where j
    lies in the block). Every particle's contributions so arrive in increasing pair order, the
    order of the one-thread loop: the same sums, the same bits, for any number of threads and
    any blocks. One call site for both passes (the same compiled arithmetic for a pair and its
    ghost)."""
    gptr, gnbr, gprow, gshift, ghist, gfirst = ghosts
    own = (np.uint64(rows[t]), np.uint64(rows[t + 1]))
    for part in range(2):
        if part == 0:
            lo = gfirst[t]
            hi = rows[t]
            lptr = gptr[t]
            lnbr = gnbr
            lrow = gprow
            lshift = gshift
            lhist = ghist
        else:
            lo = rows[t]
            hi = rows[t + 1]
            lptr = ptr
            lnbr = nbr
            lrow = prow
            lshift = shift
            lhist = hist
        pair_forces_scatter(lo, hi, lptr, lnbr, lrow, lshift, pk, wp, species, pp, mono, tang, hz, lu, roll, tors,
                            mind, stat, lhist, dt, fbuf[t], tbuf[t], buf, (sbi[t], sbo[t], srow[t], spair[t]), own)


@njit(**INLINE)
def _thread_gather(t, gch, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, species, gravity, wpt, wnrm, wvel,
                   wtab, tang, hz, lu, roll, tors, mind, stat, whist, dt, last, wbuf, mono, cmax):
    """Thread t's gather phase: the chunks c of its block (rows [gch[c], gch[c+1]), whose pair
    forces are all in fbuf[t]); cmax[c] = the chunk's max |v_half|²."""
    per = cmax.shape[0] // fbuf.shape[0]
    for ch in range(t * per, (t + 1) * per):
        cmax[ch] = gather_walls_kick(gch[ch], gch[ch + 1], fbuf[t:t + 1], tbuf[t:t + 1], v, w, a, alpha, pk, wp,
                                     inertia, species, gravity, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors,
                                     mind, stat, whist, dt, last, wbuf, mono)


@njit(**JIT_PARALLEL)
def _team_steps(s0, nsteps, stop, check, acc0, dt, t0, skin, rows, gch, ghosts, ptr, nbr, prow, shift, pk, wp, v, w,
                a, alpha, inertia, species, gravity, pp, mono, wpt0, wnrm, wvel, wtab, tang, hz, lu, roll, tors,
                mind, stat, hist, whist, fbuf, tbuf, sbi, sbo, srow, spair, cmax, bar, out, busy):
    """Steps s0, s0 + 1, ... in one parallel region: thread t computes the pairs of its block
    (:func:`_thread_pairs`), meets the team at a barrier, gathers and kicks its block's chunks
    (the same two calls as the serial fallback of run_steps_parallel), and meets it again. Every
    thread adds the displacement bound itself (the same sum in the same order) and so stops at
    the same step: the first whose Verlet list is due for a rebuild (not checked at s0 unless
    check), or stop ≤ nsteps (the caller then cuts the blocks anew, :data:`REBALANCE_EVERY`;
    nsteps only marks the run's last step). out = (bound, that step, 1.0); out[2] = 0.0 when the
    team could not run at once (:func:`.sync.join`) and no step was taken. busy[t] = the seconds
    thread t spent in its two phases, barriers excluded (:func:`_rebalance`)."""
    nt = fbuf.shape[0]
    for t in prange(nt):
        if not join(bar, nt):
            out[2] = 0.0
            continue
        buf = np.empty((1, OUTW))
        wbuf = np.empty((1, OUTW))
        wpt = wpt0.copy()
        acc = acc0
        s = s0
        spent = 0.0
        while s < stop:
            if check or s > s0:
                acc += dt * np.sqrt(cmax.max())
                if acc > 0.5 * skin:
                    break
            _move_walls(wpt, wpt0, wvel, t0 + (s + 1) * dt)
            c0 = monotonic()
            _thread_pairs(t, rows, ptr, nbr, prow, shift, ghosts, pk, wp, species, pp, mono, tang, hz, lu, roll,
                          tors, mind, stat, hist, dt, fbuf, tbuf, buf, sbi, sbo, srow, spair)
            spent += monotonic() - c0
            barrier(bar, nt)
            c0 = monotonic()
            _thread_gather(t, gch, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, species, gravity, wpt, wnrm,
                           wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist, dt, s == nsteps - 1, wbuf, mono,
                           cmax)
            spent += monotonic() - c0
            barrier(bar, nt)
            s += 1
        busy[t] = spent
        if t == 0:
            out[0] = acc
            out[1] = s
            out[2] = 1.0


@njit(**JIT)
def run_steps_parallel(nsteps, dt, t0, x, v, w, a, alpha, radius, mass, inertia, species, gravity,
                       lo, L, periodic, skin, cutoff, hgrid, dimension, pp, mono,
                       wpt0, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist,
                       nlist, ptr, nbr, shift, hist, pk, wp, team, share):
    """:func:`run_steps` on nthreads threads: the rows are cut into one block per thread, and
    thread t computes every force on the particles of its block, the pairs that cross into it
    from the rows below a second time (:func:`_ghosts`), into its own force buffer, then
    integrates them. No atomics, no races, no merging of buffers, and every particle sums its
    contributions in the one-thread order: the result is that of :func:`run_steps`, bit for bit,
    on any number of threads.

    With team, the steps between two list rebuilds run in one parallel region
    (:func:`_team_steps`, a spin barrier between the phases). Else, or once the threads could not
    run as a team (a threading layer that queued them on one thread), the threads' shares run one
    after another on this thread: the same bits, at the speed of one thread. Returns (ptr, nbr,
    shift, hist, rebuilds, whether the team ran).

    share: the threads' fractions of the listed pairs (nthreads = its length), updated from the
    team's measured busy times after each list interval, and at least every
    :data:`REBALANCE_EVERY` steps within one (a settled packing can go 10⁴ steps without a
    rebuild; the blocks and their ghosts are then cut anew from the same list) (:func:`_rebalance`;
    the caller keeps it from one call to the next)."""
    n = x.shape[0]
    nthreads = share.shape[0]
    rebuilds = 0
    wpt = wpt0.copy()
    pack(x, radius, mass, pk)
    prow = _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat)
    fbuf = np.zeros((nthreads, n, 3))
    tbuf = np.zeros((nthreads, n if tang is not None else 0, 3))
    sbi, sbo, srow, spair = new_stage(nthreads)
    per = 8  # gather chunks per thread (measured: faster than one)
    cmax = np.zeros(nthreads * per)
    rows = _pair_blocks(ptr, n, share)
    gch = _gather_chunks(rows, per)
    ghosts = _ghosts(ptr, nbr, shift, hist, rows)
    bar = np.zeros(BAR_SIZE, dtype=np.int64)
    out = np.zeros(3)
    busy = np.zeros(nthreads)
    buf = np.empty((1, OUTW))
    _par_kick_drift(n, v, w, a, alpha, pk, wp, dt, tang, cmax)
    s = 0
    check = True  # the list bound is added at step s (False: the list was just rebuilt for s)
    while s < nsteps:
        if team:
            bar[:] = 0
            stop = min(nsteps, s + REBALANCE_EVERY)
            _team_steps(s, nsteps, stop, check, nlist[0], dt, t0, skin, rows, gch, ghosts, ptr, nbr, prow, shift,
                        pk, wp, v, w, a, alpha, inertia, species, gravity, pp, mono, wpt0, wnrm, wvel, wtab, tang,
                        hz, lu, roll, tors, mind, stat, hist, whist, fbuf, tbuf, sbi, sbo, srow, spair, cmax, bar,
                        out, busy)
            if out[2] == 0.0:
                team = False
                continue
            nlist[0] = out[0]
            if int(out[1]) - s >= 10:
                _rebalance(share, busy)
            s = int(out[1])
            if s == stop and s < nsteps:  # not due for a rebuild: cut the blocks anew and go on
                nrows = _pair_blocks(ptr, n, share)
                if not np.array_equal(nrows, rows):
                    rows = nrows
                    gch = _gather_chunks(rows, per)
                    ghosts = _ghosts(ptr, nbr, shift, hist, rows)
                check = True
                continue
        else:
            if check:
                nlist[0] += dt * np.sqrt(cmax.max())
            if not check or nlist[0] <= 0.5 * skin:
                _move_walls(wpt, wpt0, wvel, t0 + (s + 1) * dt)
                for t in range(nthreads):
                    _thread_pairs(t, rows, ptr, nbr, prow, shift, ghosts, pk, wp, species, pp, mono, tang, hz, lu,
                                  roll, tors, mind, stat, hist, dt, fbuf, tbuf, buf, sbi, sbo, srow, spair)
                for t in range(nthreads):
                    _thread_gather(t, gch, fbuf, tbuf, v, w, a, alpha, pk, wp, inertia, species, gravity,
                                   wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist, dt,
                                   s == nsteps - 1, buf, mono, cmax)
                s += 1
                check = True
                continue
        if s < nsteps:  # the list is due at step s
            if hgrid is None:
                nptr, nnbr, nshift = build_list_parallel(pk, radius, skin, lo, L, periodic, cutoff, dimension)
            else:
                nptr, nnbr, nshift = build_list_hgrid_parallel(pk, radius, skin, lo, L, periodic,
                                                               hgrid, dimension)
            if tang is not None or lu is not None:
                hist = transfer_history(ptr, nbr, hist, nptr, nnbr, hist.shape[1])
            ptr = nptr
            nbr = nnbr
            shift = nshift
            prow = _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat)
            nlist[0] = 0.0
            rebuilds += 1
            rows = _pair_blocks(ptr, n, share)
            gch = _gather_chunks(rows, per)
            ghosts = _ghosts(ptr, nbr, shift, hist, rows)
            check = False
    unpack(pk, x)
    return ptr, nbr, shift, hist, rebuilds, team


@njit(**JIT)
def _state_pack(x, v, radius, mass):
    """pk rows with the current velocity as the dashpot velocity (diagnostics, start-up)."""
    n = x.shape[0]
    pk = np.empty((n, 8))
    pack(x, radius, mass, pk)
    for i in range(n):
        for c in range(3):
            pk[i, 3 + c] = v[i, c]
    return pk


@njit(**JIT)
def compute_forces(x, v, w, a, alpha, radius, mass, inertia, species, gravity, pp, mono,
                   wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist, ptr, nbr, shift, hist):
    """a = f/m + g and α = τ/I at the current state (v itself as the dashpot velocity), for the
    start of a run; the contact history is read, not changed."""
    n = x.shape[0]
    pk = _state_pack(x, v, radius, mass)
    fbuf = np.zeros((1, n, 3))
    tbuf = np.zeros((1, n if tang is not None else 0, 3))
    wbuf = np.empty((1, OUTW))
    sbi, sbo, srow, spair = new_stage(1)
    prow = _pair_rows_for(ptr, tang, hz, lu, roll, tors, mind, stat)
    pair_forces_scatter(0, n, ptr, nbr, prow, shift, pk, w, species, pp, mono, tang, hz, lu, roll, tors, mind, stat, hist.copy(), 0.0,
                        fbuf[0], tbuf[0], wbuf, (sbi[0], sbo[0], srow[0], spair[0]), None)
    # with dt = 0 the kick leaves v, ω and positions as they are and stores a, α
    gather_walls_kick(0, n, fbuf, tbuf, v.copy(), w.copy(), a, alpha, pk, w.copy(), inertia, species,
                      gravity, wpt, wnrm, wvel, wtab, tang, hz, lu, roll, tors, mind, stat, whist.copy(), 0.0, True, wbuf,
                      mono)


@njit(**JIT)
def contact_diagnostics(x, radius, species, pp, wpt, wnrm, wtab, ptr, nbr, shift, mass,
                        tang, hz, lu, roll, tors, mind, stat, hist, whist):
    """(touching pairs incl. wall contacts, max δ/min(a_i, a_j), elastic energy of the normal
    springs + ½k_t|ξ|² (+ rolling and torsion springs))."""
    n = x.shape[0]
    count = 0
    omax = 0.0
    eel = 0.0
    nh = hist.shape[1]
    # δ_max is the last history column when the scene has the Luding law
    ol = nh - 1
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            j = nbr[p]
            d0 = x[i, 0] - x[j, 0] + shift[p, 0]
            d1 = x[i, 1] - x[j, 1] + shift[p, 1]
            d2 = x[i, 2] - x[j, 2] + shift[p, 2]
            R = radius[i] + radius[j]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 < R * R:
                count += 1
                delta = R - np.sqrt(r2)
                o = delta / min(radius[i], radius[j])
                if o > omax:
                    omax = o
                meff = mass[i] * mass[j] / (mass[i] + mass[j])
                prm = pp[species[i], species[j]]
                rs = radius[i] * radius[j] / R
                dm = hist[p, ol] if lu is not None else 0.0
                eel += _elastic_energy(hz, lu, prm, delta, meff, rs, 2.0 * rs, dm)
                if tang is not None:
                    eel += _spring_energy(roll, tors, mind, prm, hist[p], delta, rs, nh)
        for wl in range(wpt.shape[0]):
            dist = ((x[i, 0] - wpt[wl, 0]) * wnrm[wl, 0] + (x[i, 1] - wpt[wl, 1]) * wnrm[wl, 1]
                    + (x[i, 2] - wpt[wl, 2]) * wnrm[wl, 2])
            delta = radius[i] - dist
            if delta > 0.0:
                count += 1
                o = delta / radius[i]
                if o > omax:
                    omax = o
                prm = wtab[wl, species[i]]
                dm = whist[wl, i, ol] if lu is not None else 0.0
                eel += _elastic_energy(hz, lu, prm, delta, mass[i], radius[i], 2.0 * radius[i], dm)
                if tang is not None:
                    eel += _spring_energy(roll, tors, mind, prm, whist[wl, i], delta, radius[i], nh)
    return count, omax, eel


_wall_force_call = njit(**INLINE)(_wall_force.py_func)
_wall_force_ext_call = _wall_force_ext


@njit(**JIT)
def contact_list(x, v, w, radius, mass, species, pp, ptr, nbr, shift, tang, hz, lu, roll, tors, mind, stat, hist,
                 wpt, wnrm, wvel, wtab, whist):
    """Every touching contact at the current state, for snapshots and coarse-graining:
    (ij (M, 2), force (M, 3), branch (M, 3), kind (M,)). Pair contacts (kind 0): ij = (i, j), the
    full contact force on i from j (normal + tangential, dashpots with the current velocities)
    and the branch vector x_i − x_j (minimum image). Wall contacts (kind 1 + wall index): ij =
    (i, i), the force on i from the wall and the branch vector x_i − c from the contact point c
    to the centre. The contact history is read, not changed."""
    n = x.shape[0]
    pk = _state_pack(x, v, radius, mass)
    pf = np.empty((nbr.shape[0], OUTW))
    touch = np.zeros(nbr.shape[0], dtype=np.bool_)
    pair_forces(0, n, ptr, nbr, shift, pk, w, species, pp, tang, hz, lu, roll, tors, mind, stat, hist.copy(), 0.0, pf, touch)
    wh = whist.copy()
    wbuf = np.empty((1, OUTW))
    nw = wpt.shape[0]
    wtouch = np.zeros((n, nw), dtype=np.bool_)
    wforce = np.zeros((n, nw, 3))
    for i in range(n):
        for wl in range(nw):
            if hz is None and lu is None and roll is None and tors is None and mind is None and stat is None:
                touching = _wall_force_call(i, wl, pk, w, species, wpt, wnrm, wvel, wtab, tang, wh, 0.0, wbuf)
            else:
                touching = _wall_force_ext_call(i, wl, pk, w, species, wpt, wnrm, wvel, wtab, tang, hz, lu, roll,
                                                tors, mind, stat, wh, 0.0, wbuf)
            if touching:
                wtouch[i, wl] = True
                for c in range(3):
                    wforce[i, wl, c] = wbuf[0, c]
    m = int(touch.sum()) + int(wtouch.sum())
    ij = np.empty((m, 2), dtype=np.int64)
    fo = np.empty((m, 3))
    br = np.empty((m, 3))
    kind = np.empty(m, dtype=np.int64)
    k = 0
    for i in range(n):
        for p in range(ptr[i], ptr[i + 1]):
            if touch[p]:
                j = nbr[p]
                ij[k, 0] = i
                ij[k, 1] = j
                kind[k] = 0
                for c in range(3):
                    fo[k, c] = pf[p, c]
                    br[k, c] = x[i, c] - x[j, c] + shift[p, c]
                k += 1
    for i in range(n):
        for wl in range(nw):
            if wtouch[i, wl]:
                dist = ((x[i, 0] - wpt[wl, 0]) * wnrm[wl, 0] + (x[i, 1] - wpt[wl, 1]) * wnrm[wl, 1]
                        + (x[i, 2] - wpt[wl, 2]) * wnrm[wl, 2])
                ij[k, 0] = i
                ij[k, 1] = i
                kind[k] = 1 + wl
                for c in range(3):
                    fo[k, c] = wforce[i, wl, c]
                    br[k, c] = dist * wnrm[wl, c]
                k += 1
    return ij, fo, br, kind
