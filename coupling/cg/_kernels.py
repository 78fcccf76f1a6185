"""Coarse-graining kernels: plain functions of arrays (Numba), each beside its NumPy reference.

Everything here works in the *resolved* coordinates of a coarse-graining: the D_k ≤ 3 axes that
are not averaged over (x, z for an x–z field; r, z for a cylindrical one), padded to three
components with zeros. The Python layer of :mod:`coupling.cg` chooses the coordinates (``grid``),
builds the per-particle and per-contact quantities (``sums``), normalises and derives the fields
(``fields``); the kernels only sum.

Kernel profiles f(s) of the distance s = |r − r_i| (unnormalised; the prefactor ``norm`` is
passed in, see ``coupling.cg.kernel.kernel_norm``), with cutoff radius c:

    kind 0  Gaussian   f = exp(−s²/(2w²))              for s < c = 3w   (MercuryDPM ``Gauss``)
    kind 1  Lucy       f = (1 + 3x)(1 − x)³, x = s/c   for s < c        (MercuryDPM ``Lucy``)
    kind 2  Heaviside  f = 1                           for s < c        (binning)

Two sums, each over a linked-cell list of the sources (searched within the reach of a source):

``particle_sums``   out[p, k] = Σ_i Q[i, k] norm f(|x_p − x_i|)            (density, momentum, ...)
                    and optionally the first and second moments of the offsets d = x_i − x_p
                    m1[p, k, a] = Σ_i Q[i, k] φ d_a,  m2[p, a, b] = Σ_i Q[i, 0] φ d_a d_b
``contact_sums``    out[p, k] = Σ_c G[c, k] norm ∫_0^1 f(|x_p − A_c − s B_c|) ds  (stress, ...)

The contact weight is the line integral of the kernel along the segment from A_c (particle i)
to A_c + B_c (particle j, or the contact point of a wall) — Goldhirsch, Granular Matter 12
(2010) 239; Weinhart et al., Granular Matter 14 (2012) 289 — computed in closed form for every
kernel, with the segment clipped at the cutoff sphere (exact, also for the truncated Gaussian):
with the segment a + t e (|e| = 1, t ∈ [u, u + L] after shifting), h the distance of x_p from
the segment's line and t_c = √(c² − h²),

    ∫_0^1 f ds = (F(min(u + L, t_c)) − F(max(u, −t_c))) / L,   F(t) = ∫_0^t f(√(h² + τ²)) dτ

    Gaussian   F = √(π/2) w exp(−h²/(2w²)) erf(t/(√2 w))
    Lucy       F = t − 6 I2/c² + 8 I3/c³ − 3 I4/c⁴,   I2 = h² t + t³/3,
               I3 = t (h² + t²)^{3/2}/4 + 3h² t √(h² + t²)/8 + 3h⁴ asinh(t/h)/8,
               I4 = h⁴ t + 2h² t³/3 + t⁵/5
    Heaviside  F = t

Segments shorter than 1e-9 c (e.g. a branch vector normal to every resolved axis) take the
kernel at their midpoint, the limit of the line integral.

Periodic axes use minimum images: for a contact, of the segment's midpoint (the caller checks
that a periodic length is at least 2c + the longest segment, so the image is unique).

No defaults, no I/O; the JIT flags are grainbridge's one configuration, :mod:`dem.jit` (cache on
disk; no reassociation, so results do not depend on the compiled variant).
"""
from __future__ import annotations

import math

from pathlib import Path

import numpy as np

import dem.jit as _jit
from dem.jit import JIT, njit

# the cached kernels here compile this file and the JIT configuration
_jit.guard_cache(Path(__file__).parent, [Path(__file__), Path(_jit.__file__)])

GAUSSIAN, LUCY, HEAVISIDE = 0, 1, 2
#: segments shorter than this fraction of the cutoff use the kernel at their midpoint
SHORT_SEGMENT = 1e-9
_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)
_SQRT2 = math.sqrt(2.0)


# ------------------------------------------------------------------------------------------------
# profiles and line-integral primitives (scalar; inlined by LLVM)
# ------------------------------------------------------------------------------------------------
@njit(**JIT)
def profile(kind, q2, w, c):
    """Unnormalised kernel f at squared distance q2 [length²]; 0 at and beyond the cutoff c."""
    if q2 >= c * c:
        return 0.0
    if kind == GAUSSIAN:
        return math.exp(-0.5 * q2 / (w * w))
    if kind == LUCY:
        x = math.sqrt(q2) / c
        y = 1.0 - x
        return (1.0 + 3.0 * x) * y * y * y
    return 1.0


@njit(**JIT)
def primitive(kind, h2, t, w, c):
    """F(t) = ∫_0^t f(√(h2 + τ²)) dτ for |t| ≤ √(c² − h2) [length] (formulas in the module doc)."""
    if kind == GAUSSIAN:
        return _SQRT_HALF_PI * w * math.exp(-0.5 * h2 / (w * w)) * math.erf(t / (_SQRT2 * w))
    if kind == LUCY:
        t2 = t * t
        r2 = h2 + t2
        r = math.sqrt(r2)
        i2 = h2 * t + t2 * t / 3.0
        i3 = 0.25 * t * r2 * r + 0.375 * h2 * t * r
        if h2 > 1e-24 * c * c:
            h = math.sqrt(h2)
            i3 += 0.375 * h2 * h2 * math.asinh(t / h)
        i4 = h2 * h2 * t + 2.0 * h2 * t2 * t / 3.0 + 0.2 * t2 * t2 * t
        c2 = c * c
        return t - 6.0 * i2 / c2 + 8.0 * i3 / (c2 * c) - 3.0 * i4 / (c2 * c2)
    return t


@njit(**JIT)
def segment_weight(kind, h2, u, length, w, c):
    """(1/L) ∫_u^{u+L} f(√(h2 + t²)) dt, the integral clipped to the cutoff sphere [-]."""
    c2 = c * c
    if h2 >= c2:
        return 0.0
    tc = math.sqrt(c2 - h2)
    t0 = u if u > -tc else -tc
    t1 = u + length
    if t1 > tc:
        t1 = tc
    if t1 <= t0:
        return 0.0
    return (primitive(kind, h2, t1, w, c) - primitive(kind, h2, t0, w, c)) / length


# NumPy versions of the scalar functions (vectorised), the references of the Numba ones
def profile_numpy(kind, q2, w, c):
    """Vectorised :func:`profile`."""
    q2 = np.asarray(q2, dtype=np.float64)
    inside = q2 < c * c
    if kind == GAUSSIAN:
        f = np.exp(-0.5 * q2 / (w * w))
    elif kind == LUCY:
        x = np.sqrt(q2) / c
        f = (1.0 + 3.0 * x) * (1.0 - x) ** 3
    else:
        f = np.ones_like(q2)
    return np.where(inside, f, 0.0)


def primitive_numpy(kind, h2, t, w, c):
    """Vectorised :func:`primitive`."""
    from scipy.special import erf
    h2 = np.asarray(h2, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if kind == GAUSSIAN:
        return _SQRT_HALF_PI * w * np.exp(-0.5 * h2 / (w * w)) * erf(t / (_SQRT2 * w))
    if kind == LUCY:
        r2 = h2 + t * t
        r = np.sqrt(r2)
        i2 = h2 * t + t ** 3 / 3.0
        i3 = 0.25 * t * r2 * r + 0.375 * h2 * t * r
        big = h2 > 1e-24 * c * c
        h = np.sqrt(np.where(big, h2, 1.0))
        i3 = i3 + np.where(big, 0.375 * h2 * h2 * np.arcsinh(t / h), 0.0)
        i4 = h2 * h2 * t + 2.0 * h2 * t ** 3 / 3.0 + 0.2 * t ** 5
        return t - 6.0 * i2 / c ** 2 + 8.0 * i3 / c ** 3 - 3.0 * i4 / c ** 4
    return t + 0.0 * h2


def segment_weight_numpy(kind, h2, u, length, w, c):
    """Vectorised :func:`segment_weight`."""
    h2 = np.asarray(h2, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    tc = np.sqrt(np.maximum(c * c - h2, 0.0))
    t0 = np.maximum(u, -tc)
    t1 = np.minimum(u + length, tc)
    ok = (h2 < c * c) & (t1 > t0)
    val = (primitive_numpy(kind, h2, t1, w, c) - primitive_numpy(kind, h2, t0, w, c)) / np.where(ok, length, 1.0)
    return np.where(ok, val, 0.0)


# ------------------------------------------------------------------------------------------------
# linked cells over the resolved coordinates
# ------------------------------------------------------------------------------------------------
@njit(**JIT)
def _cell_of(x, lo, cell, ncell, periodic):
    """Cell index along one axis: modulo on periodic axes, clamped on open ones."""
    k = int(math.floor((x - lo) / cell))
    if periodic:
        k = k % ncell
    elif k < 0:
        k = 0
    elif k >= ncell:
        k = ncell - 1
    return k


@njit(**JIT)
def build_cells(pos, lo, cell, ncell, periodic):
    """CSR linked cells of the points ``pos`` (n, 3): returns (start (ncells + 1,), order (n,)).

    Cell (a, b, c) has the flat index (a·ncell[1] + b)·ncell[2] + c; the members of cell k are
    order[start[k]:start[k+1]], in increasing index order. lo, cell (3,) [length], ncell (3,)
    int64, periodic (3,) bool.
    """
    n = pos.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    key = np.empty(n, dtype=np.int64)
    count = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        k0 = _cell_of(pos[i, 0], lo[0], cell[0], ncell[0], periodic[0])
        k1 = _cell_of(pos[i, 1], lo[1], cell[1], ncell[1], periodic[1])
        k2 = _cell_of(pos[i, 2], lo[2], cell[2], ncell[2], periodic[2])
        k = (k0 * ncell[1] + k1) * ncell[2] + k2
        key[i] = k
        count[k + 1] += 1
    for k in range(nc):
        count[k + 1] += count[k]
    fill = count[:nc].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        k = key[i]
        order[fill[k]] = i
        fill[k] += 1
    return count, order


@njit(**JIT)
def _cell_range(k, n, span, periodic):
    """First and last neighbour cell (unwrapped) along one axis within ``span`` cells of cell k;
    the whole axis when the span covers it (no cell is visited twice)."""
    if periodic:
        if 2 * span + 1 >= n:
            return 0, n - 1
        return k - span, k + span
    lo = k - span if k - span > 0 else 0
    hi = k + span if k + span < n - 1 else n - 1
    return lo, hi


@njit(**JIT)
def _span(reach, cell):
    s = int(math.ceil(reach / cell - 1e-12))
    return s if s > 0 else 1


@njit(**JIT)
def _min_image(d, box, periodic):
    """Minimum image of a separation d along an axis of period box (|d| < 1.5 box)."""
    if periodic:
        half = 0.5 * box
        if d > half:
            d -= box
        elif d < -half:
            d += box
    return d


# ------------------------------------------------------------------------------------------------
# particle sums
# ------------------------------------------------------------------------------------------------
@njit(**JIT)
def particle_sums(kind, w, c, norm, pos, q, points, lo, cell, ncell, periodic, box, moments):
    """Kernel-weighted sums of per-particle quantities at field points.

    kind : 0 Gaussian, 1 Lucy, 2 Heaviside; w, c : width and cutoff [length];
    norm : kernel prefactor [1/length^D_k, divided by the averaged lengths];
    pos : (n, 3) particle positions in resolved coordinates (unused axes 0) [length];
    q : (n, K) per-particle quantities; points : (P, 3) field points;
    lo, cell, ncell, periodic, box : linked cells (any edge; the search spans ⌈c/cell⌉ cells)
        and the periodic lengths (3,), each ≥ 2c (positions within 1.5 box of the points);
    moments : also return the offset moments (else m1, m2 have zero size).

    Returns out (P, K) = Σ_i q_ik φ_i(p), m1 (P, K, 3) = Σ_i q_ik φ_i d_i,
    m2 (P, 3, 3) = Σ_i q_i0 φ_i d_i ⊗ d_i, with φ_i(p) = norm·f(|d_i|), d_i = x_i − x_p (min image).
    """
    npt = points.shape[0]
    nq = q.shape[1]
    out = np.zeros((npt, nq))
    if moments:
        m1 = np.zeros((npt, nq, 3))
        m2 = np.zeros((npt, 3, 3))
    else:
        m1 = np.zeros((0, nq, 3))
        m2 = np.zeros((0, 3, 3))
    start, order = build_cells(pos, lo, cell, ncell, periodic)
    ps = np.empty((pos.shape[0], 3))            # sources in cell order: contiguous reads
    qs = np.empty((pos.shape[0], nq))
    for s in range(pos.shape[0]):
        for a in range(3):
            ps[s, a] = pos[order[s], a]
        for k in range(nq):
            qs[s, k] = q[order[s], k]
    sp0 = _span(c, cell[0])
    sp1 = _span(c, cell[1])
    sp2 = _span(c, cell[2])
    c2 = c * c
    d = np.zeros(3)
    for p in range(npt):
        k0 = _cell_of(points[p, 0], lo[0], cell[0], ncell[0], periodic[0])
        k1 = _cell_of(points[p, 1], lo[1], cell[1], ncell[1], periodic[1])
        k2 = _cell_of(points[p, 2], lo[2], cell[2], ncell[2], periodic[2])
        a0, b0 = _cell_range(k0, ncell[0], sp0, periodic[0])
        a1, b1 = _cell_range(k1, ncell[1], sp1, periodic[1])
        a2, b2 = _cell_range(k2, ncell[2], sp2, periodic[2])
        for o0 in range(a0, b0 + 1):
            j0 = o0 % ncell[0]
            for o1 in range(a1, b1 + 1):
                j1 = o1 % ncell[1]
                for o2 in range(a2, b2 + 1):
                    j2 = o2 % ncell[2]
                    cj = (j0 * ncell[1] + j1) * ncell[2] + j2
                    for s in range(start[cj], start[cj + 1]):
                        r2 = 0.0
                        for a in range(3):
                            da = _min_image(ps[s, a] - points[p, a], box[a], periodic[a])
                            d[a] = da
                            r2 += da * da
                        if r2 >= c2:
                            continue
                        phi = norm * profile(kind, r2, w, c)
                        for k in range(nq):
                            out[p, k] += qs[s, k] * phi
                        if moments:
                            for k in range(nq):
                                qp = qs[s, k] * phi
                                for a in range(3):
                                    m1[p, k, a] += qp * d[a]
                            q0 = qs[s, 0] * phi
                            for a in range(3):
                                for b in range(3):
                                    m2[p, a, b] += q0 * d[a] * d[b]
    return out, m1, m2


def particle_sums_numpy(kind, w, c, norm, pos, q, points, periodic, box, moments):
    """NumPy reference of :func:`particle_sums`: all point–particle pairs, no cells."""
    pos = np.asarray(pos, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    d = pos[None, :, :] - points[:, None, :]
    for a in range(3):
        if periodic[a] and box[a] > 0:
            d[..., a] -= box[a] * np.floor(d[..., a] / box[a] + 0.5)
    r2 = np.einsum("pia,pia->pi", d, d)
    phi = norm * profile_numpy(kind, r2, w, c)
    out = phi @ q
    if not moments:
        return out, np.zeros((0, q.shape[1], 3)), np.zeros((0, 3, 3))
    m1 = np.einsum("pi,ik,pia->pka", phi, q, d)
    m2 = np.einsum("pi,i,pia,pib->pab", phi, q[:, 0], d, d)
    return out, m1, m2


# ------------------------------------------------------------------------------------------------
# contact (line-integral) sums
# ------------------------------------------------------------------------------------------------
@njit(**JIT)
def contact_sums(kind, w, c, norm, start_pos, seg, g, points, lo, cell, ncell, periodic, box):
    """Line-integral-weighted sums of per-contact quantities at field points.

    start_pos : (m, 3) segment start A_c (particle i) [length]; seg : (m, 3) segment vector B_c
    (to particle j, or to the wall contact point) [length]; g : (m, K) per-contact quantities;
    the cells are built on the segment midpoints; the search spans ⌈(c + max|B_c|/2)/cell⌉ cells.
    Other arguments as in :func:`particle_sums`.

    Returns out (P, K) = Σ_c g_ck ψ_c(p), ψ_c(p) = norm ∫_0^1 f(|A_c + s B_c − x_p|) ds.
    """
    npt = points.shape[0]
    m = start_pos.shape[0]
    nq = g.shape[1]
    out = np.zeros((npt, nq))
    mid = np.empty((m, 3))
    seglen = np.empty(m)
    for i in range(m):
        s2 = 0.0
        for a in range(3):
            mid[i, a] = start_pos[i, a] + 0.5 * seg[i, a]
            s2 += seg[i, a] * seg[i, a]
        seglen[i] = math.sqrt(s2)
    start, order = build_cells(mid, lo, cell, ncell, periodic)
    ms = np.empty((m, 3))                       # contacts in cell order: contiguous reads
    ss = np.empty((m, 3))
    gs = np.empty((m, nq))
    ls = np.empty(m)
    smax = 0.0
    for s in range(m):
        i = order[s]
        for a in range(3):
            ms[s, a] = mid[i, a]
            ss[s, a] = seg[i, a]
        for k in range(nq):
            gs[s, k] = g[i, k]
        ls[s] = seglen[i]
        if seglen[i] > smax:
            smax = seglen[i]
    reach_max = c + 0.5 * smax
    sp0 = _span(reach_max, cell[0])
    sp1 = _span(reach_max, cell[1])
    sp2 = _span(reach_max, cell[2])
    e = np.zeros(3)
    d0 = np.zeros(3)
    for p in range(npt):
        k0 = _cell_of(points[p, 0], lo[0], cell[0], ncell[0], periodic[0])
        k1 = _cell_of(points[p, 1], lo[1], cell[1], ncell[1], periodic[1])
        k2 = _cell_of(points[p, 2], lo[2], cell[2], ncell[2], periodic[2])
        a0, b0 = _cell_range(k0, ncell[0], sp0, periodic[0])
        a1, b1 = _cell_range(k1, ncell[1], sp1, periodic[1])
        a2, b2 = _cell_range(k2, ncell[2], sp2, periodic[2])
        for o0 in range(a0, b0 + 1):
            j0 = o0 % ncell[0]
            for o1 in range(a1, b1 + 1):
                j1 = o1 % ncell[1]
                for o2 in range(a2, b2 + 1):
                    j2 = o2 % ncell[2]
                    cj = (j0 * ncell[1] + j1) * ncell[2] + j2
                    for s in range(start[cj], start[cj + 1]):
                        length = ls[s]
                        reach = c + 0.5 * length
                        rm2 = 0.0
                        for a in range(3):
                            da = _min_image(ms[s, a] - points[p, a], box[a], periodic[a])
                            d0[a] = da          # midpoint − field point
                            rm2 += da * da
                        if rm2 >= reach * reach:
                            continue
                        if length < SHORT_SEGMENT * c:
                            wgt = profile(kind, rm2, w, c)
                        else:
                            u = 0.0
                            for a in range(3):
                                e[a] = ss[s, a] / length
                                d0[a] -= 0.5 * ss[s, a]   # start − field point
                                u += d0[a] * e[a]
                            h2 = 0.0
                            for a in range(3):
                                pa = d0[a] - u * e[a]
                                h2 += pa * pa
                            wgt = segment_weight(kind, h2, u, length, w, c)
                        if wgt == 0.0:
                            continue
                        wgt *= norm
                        for k in range(nq):
                            out[p, k] += gs[s, k] * wgt
    return out


def contact_sums_numpy(kind, w, c, norm, start_pos, seg, g, points, periodic, box):
    """NumPy reference of :func:`contact_sums`: all point–contact pairs, no cells."""
    start_pos = np.asarray(start_pos, dtype=np.float64)
    seg = np.asarray(seg, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    mid = start_pos + 0.5 * seg
    dm = mid[None, :, :] - points[:, None, :]
    for a in range(3):
        if periodic[a] and box[a] > 0:
            dm[..., a] -= box[a] * np.floor(dm[..., a] / box[a] + 0.5)
    length = np.sqrt(np.einsum("ia,ia->i", seg, seg))
    short = length < SHORT_SEGMENT * c
    safe = np.where(short, 1.0, length)
    e = seg / safe[:, None]
    d0 = dm - 0.5 * seg[None, :, :]
    u = np.einsum("pia,ia->pi", d0, e)
    perp = d0 - u[..., None] * e[None, :, :]
    h2 = np.einsum("pia,pia->pi", perp, perp)
    wl = segment_weight_numpy(kind, h2, u, np.broadcast_to(safe, u.shape), w, c)
    wp = profile_numpy(kind, np.einsum("pia,pia->pi", dm, dm), w, c)
    wgt = norm * np.where(short[None, :], wp, wl)
    return wgt @ g
