"""Linear contact law over the Verlet list in three stages, so that the arithmetic runs in SIMD.

The plain pair loop (one pair at a time: test, force, scatter) keeps the CPU's vector units idle:
the pairs' data sit at scattered rows, and each touching pair is a long chain of dependent
arithmetic with two square roots and up to five divisions. Here the pairs of a block of rows are

1. **staged** (scalar, :func:`lin_pairs_staged`): the touch test, and for every touching pair its
   inputs copied into one column each of a small buffer (branch-free in dense regions, where the
   touch test is unpredictable: every pair is written and the count advances only for touching
   ones);
2. **computed** (:func:`_lin_block`): one loop over the buffer's columns, which LLVM vectorises
   (4 pairs per instruction with AVX2 / AVX-512), the Coulomb cap as a select;
3. **scattered** (:func:`_lin_flush`): forces and torques added to both particles and the new
   tangential spring stored, in increasing pair order.

The laws are the linear law's own functions — :func:`dem.laws.linear.linear_force` and the one
spring update :func:`dem.laws.sliding.spring`, written without branches for this loop — with the
geometry of :func:`.forces.pair_force` operation by operation (no reassociation, no FMA
contraction), and forces reach every particle in the same order: without friction the result is
the same bits as the one-pair-at-a-time loop. With the sliding spring two steps differ from the
one-pair loop by rounding: a sliding contact's spring is reset with one reciprocal of k_t and
three products (``recip``; the loop is bound by its divider, the three divisions cost 5 % of the
packed step), and with equal radii the spin enters as l (ω_i + ω_j) from one staged sum, not
l ω_i + l ω_j.

Why the buffers are indexed with unsigned integers and built with :class:`_NoAliasCompiler`: a
signed index makes Numba emit a wrap-around select (i < 0 → i + n) at every access, which hides
the access pattern from LLVM's loop vectoriser, and without ``noalias`` on the array arguments
LLVM cannot prove that the stores to the output buffer leave the input buffer alone.
"""
import numpy as np
from numba.core.compiler import Compiler

from dem.jit import INLINE, njit
from dem.laws.linear import G_ABS, G_PER, K_ABS, K_PER, linear_force
from dem.laws.sliding import GT, KT, MU, spring

from .laws import rotation


class _NoAliasCompiler(Compiler):
    """Numba's pipeline with ``noalias`` on every pointer argument (the arrays passed to
    :func:`_lin_block` are distinct buffers, so the promise holds)."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return super().define_pipelines()


#: SIMD kernel: INLINE plus the noalias pipeline (LLVM still inlines it into the step loop)
_VEC = dict(INLINE, pipeline_class=_NoAliasCompiler)

#: pairs per block. Column stride BLK·8 bytes = 960: not a multiple of 4096, so a column's
#: loads never 4K-alias another column's stores; the buffers (~40 kB) stay in L1/L2
BLK = 120
#: unused words after each thread's buffers (two cache lines): the last column of one thread's
#: buffer and the first of the next never share a line
_GAP = 16
_B = np.uint64(BLK)
# input columns: branch d (3), r², a_i, a_j, v_i − v_j (3), m_i, m_j, ω_i (3), ω_j (3) (with equal
# radii ω_i + ω_j in the ω_i columns), spring ξ (3), then the parameters (only when the species
# table has more than one entry)
I_D, I_R2, I_AI, I_AJ, I_V, I_MI, I_MJ, I_WI, I_WJ, I_X, I_P = 0, 3, 4, 5, 6, 9, 10, 11, 14, 17, 20
NI = 27
# output columns: force on i (3), torques on i and on j, (a_i − δ/2) q and (a_j − δ/2) q with
# q = −n × f_t (3 + 3), new spring ξ (3)
O_F, O_TI, O_TJ, O_X = 0, 3, 6, 9
NO = 12


@njit(**INLINE)
def _u(c):
    """Unsigned offset of column c (a constant once inlined)."""
    return np.uint64(c * BLK)


@njit(**INLINE)
def _normal(d0, d1, d2, r2, ai, aj, vr0, vr1, vr2, mi, mj, kna, knp, gna, gnp):
    """Linear spring-dashpot of one touching pair (branch d, |d|² = r2 < (a_i + a_j)², relative
    velocity vr): unit normal n, overlap δ, normal velocity v_n and f_n = k δ − γ v_n with
    k, γ = abs + per·m_eff (:func:`dem.laws.linear.linear_force`). The arithmetic of
    :func:`.forces.pair_force`."""
    R = ai + aj
    r = np.sqrt(r2)
    rinv = 1.0 / r
    n0 = d0 * rinv
    n1 = d1 * rinv
    n2 = d2 * rinv
    delta = R - r
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2
    meff = mi * mj / (mi + mj)
    fn = linear_force(kna, knp, gna, gnp, delta, vn, meff)
    return n0, n1, n2, delta, vn, fn


@njit(**_VEC)
def _lin_block(nb, bi, bo, prm, mono, law, dt):
    """Forces of the nb staged pairs (columns of bi) into the columns of bo: with the parameter
    row prm for all pairs, or (prm None) each pair's row from bi's parameter columns. None is a
    type to Numba: each case compiles its own loop without the other's branch (the vectoriser
    gives up on a loop with a run-time branch around loads). mono = (a, m, I): every particle has
    radius a and mass m (bi then has no radius and mass columns; I is the kick's)."""
    kna = knp = gna = gnp = kt = gt = mu = 0.0
    if prm is not None:
        kna = prm[K_ABS]
        knp = prm[K_PER]
        gna = prm[G_ABS]
        gnp = prm[G_PER]
        kt = prm[KT]
        gt = prm[GT]
        mu = prm[MU]
    am = mm = 0.0
    if mono is not None:
        am = mono[0]
        mm = mono[1]
    for k in range(np.uint64(0), np.uint64(nb)):
        if prm is None:
            kna = bi[k + _u(I_P + K_ABS)]
            knp = bi[k + _u(I_P + K_PER)]
            gna = bi[k + _u(I_P + G_ABS)]
            gnp = bi[k + _u(I_P + G_PER)]
            if rotation(law):
                kt = bi[k + _u(I_P + KT)]
                gt = bi[k + _u(I_P + GT)]
                mu = bi[k + _u(I_P + MU)]
        d0 = bi[k + _u(I_D)]
        d1 = bi[k + _u(I_D + 1)]
        d2 = bi[k + _u(I_D + 2)]
        r2 = bi[k + _u(I_R2)]
        ai = aj = am
        mi = mj = mm
        if mono is None:
            ai = bi[k + _u(I_AI)]
            aj = bi[k + _u(I_AJ)]
            mi = bi[k + _u(I_MI)]
            mj = bi[k + _u(I_MJ)]
        vr0 = bi[k + _u(I_V)]
        vr1 = bi[k + _u(I_V + 1)]
        vr2 = bi[k + _u(I_V + 2)]
        n0, n1, n2, delta, vn, fn = _normal(d0, d1, d2, r2, ai, aj, vr0, vr1, vr2, mi, mj, kna, knp, gna, gnp)
        f0 = fn * n0
        f1 = fn * n1
        f2 = fn * n2
        if rotation(law):
            x0 = bi[k + _u(I_X)]
            x1 = bi[k + _u(I_X + 1)]
            x2 = bi[k + _u(I_X + 2)]
            li = ai - 0.5 * delta
            lj = aj - 0.5 * delta
            if mono is None:
                wi0 = bi[k + _u(I_WI)]
                wi1 = bi[k + _u(I_WI + 1)]
                wi2 = bi[k + _u(I_WI + 2)]
                wj0 = bi[k + _u(I_WJ)]
                wj1 = bi[k + _u(I_WJ + 1)]
                wj2 = bi[k + _u(I_WJ + 2)]
                w0 = li * wi0 + lj * wj0
                w1 = li * wi1 + lj * wj1
                w2 = li * wi2 + lj * wj2
                ws0 = wi0 + wj0
                ws1 = wi1 + wj1
                ws2 = wi2 + wj2
            else:
                ws0 = bi[k + _u(I_WI)]
                ws1 = bi[k + _u(I_WI + 1)]
                ws2 = bi[k + _u(I_WI + 2)]
                w0 = li * ws0
                w1 = li * ws1
                w2 = li * ws2
            vt0 = vr0 - vn * n0 - (w1 * n2 - w2 * n1)
            vt1 = vr1 - vn * n1 - (w2 * n0 - w0 * n2)
            vt2 = vr2 - vn * n2 - (w0 * n1 - w1 * n0)
            spin = 0.5 * dt * (ws0 * n0 + ws1 * n1 + ws2 * n2)
            # the one spring update, resetting a sliding spring with one reciprocal of k_t and
            # three products (the vector loop is bound by its divider)
            x0, x1, x2, ft0, ft1, ft2, slide = spring(x0, x1, x2, n0, n1, n2, vt0, vt1, vt2, spin, kt, gt, mu, mu,
                                                      fn, dt, True)
            f0 += ft0
            f1 += ft1
            f2 += ft2
            q0 = -(n1 * ft2 - n2 * ft1)
            q1 = -(n2 * ft0 - n0 * ft2)
            q2 = -(n0 * ft1 - n1 * ft0)
            bo[k + _u(O_TI)] = li * q0
            bo[k + _u(O_TI + 1)] = li * q1
            bo[k + _u(O_TI + 2)] = li * q2
            bo[k + _u(O_TJ)] = lj * q0
            bo[k + _u(O_TJ + 1)] = lj * q1
            bo[k + _u(O_TJ + 2)] = lj * q2
            bo[k + _u(O_X)] = x0
            bo[k + _u(O_X + 1)] = x1
            bo[k + _u(O_X + 2)] = x2
        bo[k + _u(O_F)] = f0
        bo[k + _u(O_F + 1)] = f1
        bo[k + _u(O_F + 2)] = f2


@njit(**INLINE)
def owns_i(i, own):
    """Whether this pass writes to particle i as the first particle of a pair: always when own is
    None (one thread), else when own = (lo, hi) (unsigned; the threaded step's block of rows) has
    lo ≤ i (the rows of a pass are below hi; a ghost pass's rows are below lo)."""
    if own is None:
        return True
    return i >= own[0]


@njit(**INLINE)
def owns_j(j, own):
    """Whether this pass writes to particle j as the second particle of a pair: always when own is
    None, else when j < hi (j > i ≥ lo in the block's own rows; ≥ lo in its ghost pass)."""
    if own is None:
        return True
    return j < own[1]


@njit(**INLINE)
def _add_pair(f, i, j, F0, F1, F2, own):
    """f_i += F, f_j −= F (each only where own lets this pass write: :func:`owns_i`)."""
    if owns_i(i, own):
        f[i, 0] += F0
        f[i, 1] += F1
        f[i, 2] += F2
    if owns_j(j, own):
        f[j, 0] -= F0
        f[j, 1] -= F1
        f[j, 2] -= F2


@njit(**INLINE)
def _lin_flush(nb, brow, bpair, nbr, bi, bo, prm, mono, law, hist, dt, f, tq, own):
    """Compute the staged block and scatter it: f_i += F, f_j −= F, τ_i += (a_i − δ/2) q,
    τ_j += (a_j − δ/2) q (each where own lets this pass write), ξ stored (pairs in staging order
    = increasing pair index)."""
    _lin_block(nb, bi, bo, prm, mono, law, dt)
    for k in range(np.uint64(0), np.uint64(nb)):
        i = np.uint64(brow[k])
        p = np.uint64(bpair[k])
        j = np.uint64(nbr[p])
        _add_pair(f, i, j, bo[k + _u(O_F)], bo[k + _u(O_F + 1)], bo[k + _u(O_F + 2)], own)
        if rotation(law):
            if owns_i(i, own):
                tq[i, 0] += bo[k + _u(O_TI)]
                tq[i, 1] += bo[k + _u(O_TI + 1)]
                tq[i, 2] += bo[k + _u(O_TI + 2)]
            if owns_j(j, own):
                tq[j, 0] += bo[k + _u(O_TJ)]
                tq[j, 1] += bo[k + _u(O_TJ + 1)]
                tq[j, 2] += bo[k + _u(O_TJ + 2)]
            hist[p, 0] = bo[k + _u(O_X)]
            hist[p, 1] = bo[k + _u(O_X + 1)]
            hist[p, 2] = bo[k + _u(O_X + 2)]


@njit(**INLINE)
def new_stage(nt):
    """Staging buffers for nt threads: input and output columns, rows and pair indices."""
    g = _GAP
    return (np.empty((nt, NI * BLK + g)), np.empty((nt, NO * BLK + g)), np.empty((nt, BLK + g), dtype=np.int64),
            np.empty((nt, BLK + g), dtype=np.int64))


@njit(**INLINE)
def lin_pairs_staged(law, lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, mono, hist, dt, f, tq, stage, own):
    """Linear pair forces (with the linear sliding spring when the laws have rotation) of the rows
    lo ≤ i < hi added to f (and τ to tq); apart pairs get their spring cleared. A table of one
    entry (every particle of one species) runs the loops with one parameter row; mono = (a, m, I)
    (or None) when every particle also has radius a, mass m (and inertia I, read by the kick). stage: the buffers of
    :func:`new_stage` (one set per thread, allocated once per run: fresh ones each step cost
    their page faults, 16 µs per step). prow: the row of each listed pair
    (:func:`.cells.pair_rows`; read by the loops over the pairs alone). own: None, or the
    threaded step's block (:func:`owns_i`)."""
    bi, bo, brow, bpair = stage
    if not rotation(law):
        # frictionless: one pair at a time while the pairs are sparse (staging pays only where
        # many touch), the rest staged once a stretch of the list is dense
        if mono is not None:
            i, dense = _direct(lo, hi, ptr, nbr, prow, shift, pk, species, pp, pp[0, 0], mono, f, own)
        elif pp.shape[0] == 1:
            i, dense = _direct(lo, hi, ptr, nbr, prow, shift, pk, species, pp, pp[0, 0], None, f, own)
        else:
            i, dense = _direct(lo, hi, ptr, nbr, prow, shift, pk, species, pp, None, None, f, own)
        if i == hi:
            return
        lo = i
    if mono is not None:
        # (Simulation passes mono only with a one-entry table)
        _lin_pairs(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, pp[0, 0], mono, law, hist, dt, f, tq,
                   bi, bo, brow, bpair, own)
    elif pp.shape[0] == 1:
        _lin_pairs(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, pp[0, 0], None, law, hist, dt, f, tq,
                   bi, bo, brow, bpair, own)
    else:
        _lin_pairs(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, None, None, law, hist, dt, f, tq,
                   bi, bo, brow, bpair, own)


@njit(**INLINE)
def _lin_pairs(lo, hi, ptr, nbr, prow, shift, pk, wp, species, pp, prm, mono, law, hist, dt, f, tq, bi, bo, brow,
               bpair, own):
    i = lo
    p = ptr[lo]
    dense = not rotation(law)  # frictionless scenes get here only in a dense stretch
    while i < hi:
        if not rotation(law) and not dense:
            i, dense = _direct(i, hi, ptr, nbr, prow, shift, pk, species, pp, prm, mono, f, own)
            if i < hi:
                p = ptr[i]
            continue
        nb, i, p, dense = _stage(i, p, hi, dense, ptr, nbr, prow, shift, pk, wp, species, pp, prm, mono, law, hist,
                                 bi, brow, bpair)
        if nb > np.uint64(0):
            _lin_flush(nb, brow, bpair, nbr, bi, bo, prm, mono, law, hist, dt, f, tq, own)


@njit(**INLINE)
def _put(nb, i, j, p, d0, d1, d2, r2, ai, aj, pk, wp, species, pp, prm, mono, law, hist, bi, brow, bpair):
    """One pair's inputs into column slot nb."""
    bi[nb + _u(I_D)] = d0
    bi[nb + _u(I_D + 1)] = d1
    bi[nb + _u(I_D + 2)] = d2
    bi[nb + _u(I_R2)] = r2
    if mono is None:
        bi[nb + _u(I_AI)] = ai
        bi[nb + _u(I_AJ)] = aj
        bi[nb + _u(I_MI)] = pk[i, 7]
        bi[nb + _u(I_MJ)] = pk[j, 7]
    bi[nb + _u(I_V)] = pk[i, 3] - pk[j, 3]
    bi[nb + _u(I_V + 1)] = pk[i, 4] - pk[j, 4]
    bi[nb + _u(I_V + 2)] = pk[i, 5] - pk[j, 5]
    if rotation(law):
        if mono is None:
            bi[nb + _u(I_WI)] = wp[i, 0]
            bi[nb + _u(I_WI + 1)] = wp[i, 1]
            bi[nb + _u(I_WI + 2)] = wp[i, 2]
            bi[nb + _u(I_WJ)] = wp[j, 0]
            bi[nb + _u(I_WJ + 1)] = wp[j, 1]
            bi[nb + _u(I_WJ + 2)] = wp[j, 2]
        else:
            # equal radii: the lever arms are equal, and only ω_i + ω_j enters
            bi[nb + _u(I_WI)] = wp[i, 0] + wp[j, 0]
            bi[nb + _u(I_WI + 1)] = wp[i, 1] + wp[j, 1]
            bi[nb + _u(I_WI + 2)] = wp[i, 2] + wp[j, 2]
        bi[nb + _u(I_X)] = hist[p, 0]
        bi[nb + _u(I_X + 1)] = hist[p, 1]
        bi[nb + _u(I_X + 2)] = hist[p, 2]
        # cleared here; a touching pair gets its new spring at the flush
        hist[p, 0] = 0.0
        hist[p, 1] = 0.0
        hist[p, 2] = 0.0
    if prm is None:
        row = pp[species[i], species[j]]
        for c in range(7):
            bi[nb + _u(I_P + c)] = row[c]
    brow[nb] = i
    bpair[nb] = p


@njit(**INLINE)
def _one_normal(i, j, d0, d1, d2, r2, ai, aj, pk, species, pp, prm, mono, f, own):
    """The linear normal force of one touching pair scattered to f (frictionless scenes)."""
    if prm is None:
        row = pp[species[i], species[j]]
    else:
        row = prm
    mi = mj = 0.0
    if mono is None:
        mi = pk[i, 7]
        mj = pk[j, 7]
    else:
        mi = mj = mono[1]
    n0, n1, n2, delta, vn, fn = _normal(d0, d1, d2, r2, ai, aj, pk[i, 3] - pk[j, 3], pk[i, 4] - pk[j, 4],
                                        pk[i, 5] - pk[j, 5], mi, mj, row[K_ABS], row[K_PER], row[G_ABS],
                                        row[G_PER])
    _add_pair(f, i, j, fn * n0, fn * n1, fn * n2, own)


@njit(**INLINE)
def _pair_test(xi0, xi1, xi2, ai, j, p, pk, shift, mono):
    """Listed pair p = (i, j) with x_i = (xi0, xi1, xi2): branch d = x_i − x_j + shift, a_j, |d|²
    and whether the pair touches (|d|² < (a_i + a_j)²)."""
    d0 = xi0 - pk[j, 0] + shift[p, 0]
    d1 = xi1 - pk[j, 1] + shift[p, 1]
    d2 = xi2 - pk[j, 2] + shift[p, 2]
    aj = pk[j, 6] if mono is None else mono[0]
    R = ai + aj
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    return d0, d1, d2, aj, r2, r2 < R * R


@njit(**INLINE)
def _one_listed(i, p, nbr, shift, pk, species, pp, prm, mono, f, own):
    """Listed pair p of row i (unsigned indices): its frictionless force scattered to f if it
    touches; returns 1 if it did, else 0."""
    j = np.uint64(nbr[p])
    ai = pk[i, 6] if mono is None else mono[0]
    d0, d1, d2, aj, r2, keep = _pair_test(pk[i, 0], pk[i, 1], pk[i, 2], ai, j, p, pk, shift, mono)
    if keep:
        _one_normal(i, j, d0, d1, d2, r2, ai, aj, pk, species, pp, prm, mono, f, own)
        return 1
    return 0


@njit(**INLINE)
def _direct(i, hi, ptr, nbr, prow, shift, pk, species, pp, prm, mono, f, own):
    """Frictionless pairs of rows i, i+1, … one at a time (the same arithmetic as the block:
    the same bits), until row hi or until a window of 3·BLK listed pairs was more than a third
    touching (the rest of that window's last row is then finished here); returns (next row,
    dense). One flat loop over the listed pairs, the row of each from prow (:func:`.cells.pair_rows`):
    in a dilute gas most rows hold 0, 1 or 2 pairs, and a loop over rows mispredicted its row
    and pair-count branches at nearly every row. Indices are unsigned (no wrap-around select,
    index < 0 → + n, at every access)."""
    one = np.uint64(1)
    q = np.uint64(ptr[i])
    qend = np.uint64(ptr[hi])
    win = np.uint64(3 * BLK)
    while q < qend:
        w1 = min(q + win, qend)
        touched = 0
        for p in range(q, w1):
            touched += _one_listed(np.uint64(prow[p]), p, nbr, shift, pk, species, pp, prm, mono, f, own)
        q = w1
        if q < qend and touched > BLK:
            # more than a third of the window touches (dense): finish the row of the window's
            # last pair, hand the next row to the block loop
            ii = np.uint64(prow[q - one])
            for p in range(q, np.uint64(ptr[ii + one])):
                _one_listed(ii, p, nbr, shift, pk, species, pp, prm, mono, f, own)
            return np.int64(ii) + 1, True
    return hi, False


@njit(**_VEC)
def _stage(i, p, hi, dense, ptr, nbr, prow, shift, pk, wp, species, pp, prm, mono, law, hist, bi, brow, bpair):
    """Stage the touching pairs from pair p of row i on until the buffer is full or row hi is
    reached; returns (staged count, row and pair to resume at, dense). Dense (the pairs of the
    last full buffer were more than a third touching: the touch test then mispredicts often):
    every pair is written and the count advances only for touching ones, no branch on the test;
    else only touching pairs are written. Compiled with noalias (the buffers are distinct from the
    particle data, which is only read; prm is a row of pp, both read-only), so the row's data
    stay in registers across the stores.

    The dense loop runs over the pairs alone, the row of each from prow (:func:`.cells.pair_rows`),
    like :func:`_direct`: a loop over rows (3.8 pairs each in a settled pile) mispredicted its exit
    at most rows, and staging is half of the pair phase (settled pile of 10⁴ frictional spheres,
    frozen state: the pair phase 13 % faster, the same bits). Indices are unsigned (no
    wrap-around select, index < 0 → + n, at every access: 4 % of the pair phase)."""
    nb = np.uint64(0)
    p0 = p
    am = mono[0] if mono is not None else 0.0
    if dense and prow.shape[0] > 0:
        pall = ptr[hi]
        while p < pall:
            up = np.uint64(p)
            ii = np.uint64(prow[up])
            ai = pk[ii, 6] if mono is None else am
            j = np.uint64(nbr[up])
            d0, d1, d2, aj, r2, keep = _pair_test(pk[ii, 0], pk[ii, 1], pk[ii, 2], ai, j, up, pk, shift, mono)
            _put(nb, ii, j, up, d0, d1, d2, r2, ai, aj, pk, wp, species, pp, prm, mono, law, hist, bi, brow, bpair)
            nb += np.uint64(keep)
            p += 1
            if nb == _B:
                return nb, np.int64(ii), p, 3 * BLK > p - p0
            if p - p0 > 6 * BLK and (p == pall or prow[p] != prow[p - 1]):
                # fewer than one pair in six touches since the start: sparse from the next row
                return nb, np.int64(ii) + 1, p, False
        return nb, hi, p, dense
    while i < hi:
        pend = ptr[i + 1]
        if p == pend:
            # an empty row (most rows of a dilute system)
            i += 1
            continue
        ui = np.uint64(i)
        xi0 = pk[ui, 0]
        xi1 = pk[ui, 1]
        xi2 = pk[ui, 2]
        ai = pk[ui, 6] if mono is None else am
        for q in range(p, pend):
            uq = np.uint64(q)
            j = np.uint64(nbr[uq])
            d0, d1, d2, aj, r2, keep = _pair_test(xi0, xi1, xi2, ai, j, uq, pk, shift, mono)
            if keep:
                _put(nb, ui, j, uq, d0, d1, d2, r2, ai, aj, pk, wp, species, pp, prm, mono, law, hist, bi, brow,
                     bpair)
                nb += np.uint64(1)
                if nb == _B:
                    return nb, i, q + 1, 3 * BLK > q + 1 - p0
            elif rotation(law):
                hist[uq, 0] = 0.0
                hist[uq, 1] = 0.0
                hist[uq, 2] = 0.0
        p = pend
        i += 1
    return nb, i, p, dense
