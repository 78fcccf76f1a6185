"""Event-driven hard spheres (and disks): predictions, the event queue, collision rules.

Every particle carries its own time t_i (lazy update): its row of ``P`` holds the position and
velocity *at t_i*, and between events it flies freely,

    x_i(t) = x_i + v_i (t − t_i) + g (t − t_i)²/2,     v_i(t) = v_i + g (t − t_i),

so a particle's row changes only when it takes part in an event. The events are pair collisions,
wall collisions and cell crossings. Each particle has exactly one entry in a 4-ary heap (Marín,
Risso & Cordero, J. Comput. Phys. 109 (1993) 306, with one entry per particle): its earliest
predicted event, kept as a collision candidate (time ``colt``, partner ``colp``, the partner's
event counter ``colc`` at prediction) and its next cell crossing (``crt``). The heap key is
min(colt, crt); ties are broken by the particle index, so the order of events is a total order
and does not depend on the heap's layout. A candidate is never removed when its partner changes
course: the counters tell, when it comes up, that it is stale (lazy invalidation).

Arrays (N particles, in the engine's internal order, sorted by cell at the start):

========  ===============  ======================================================================
``P``     (N, 8) float64   x, y, z, v_x, v_y, v_z, t_i, a_i (one 64-byte row per particle)
``W``     (N, 3) float64   ω (changes only at collisions)
``EF``    (N, 4) float64   colt, crt, t_last (the TC model's and the collapse check's clock), –
``EI``    (N, 8) int64     colp, colc, crossing code, event counter cnt, consecutive rapid
                           collisions, cell coordinates g_x, g_y, g_z
``img``   (N, 3) int64     periodic images crossed (unwrapped x = x + img · L)
``head``  (cells) int32    first particle of each cell; ``link`` (N, 2) int32 next / previous
``H``     (N, 2) float64   heap rows (key, particle); ``hpos`` (N) int64 row of each particle
``CN``    int64 counters   events, collisions, wall collisions, crossings, stale entries, TC-elastic
                           collisions, status, collapsing particle
``AC``    float64          clock, collision virial Σ Δp·r_ij, largest overlap at a collision,
                           collapse time, energy dissipated
========  ===============  ======================================================================

The event loop (``run_events``), in the order it runs::

    loop:
        i, t = top of the heap
        if t > t_stop or events == max_events: stop
        if colt[i] <= crt[i]:                               # a collision is i's next event
            j = colp[i]
            if j is a particle and cnt[j] != colc[i]:        # j changed course since: stale
                predict(i, t) from scratch; continue         # (lazy invalidation)
            bring i (and j) to time t;  apply the collision rule (r, β; TC model)
            cnt[i] += 1 (cnt[j] += 1)
            predict(i, t) (predict(j, t)) from scratch        # 3^D cells + walls + crossing
        else:                                                # i leaves its cell
            move i to the neighbour cell (wrap x by L on a periodic axis)
            if its collision candidate is stale: predict(i, t) from scratch
            else: scan only the newly adjacent layer of 3^(D−1) cells; new crossing time
        collapse check (many consecutive collisions of one particle within t_rapid)

Cells have edges ≥ the largest contact distance σ_max = 2 a_max, so a particle can only collide
with particles of its own and the 3^D − 1 adjacent cells before one of the two leaves its cell: no
neighbour list is ever built. Positions are kept wrapped into the box on periodic axes, with
image counters ``img`` for the unwrapped positions of the public state.

Collision time of a pair (validation case 14; the stable form of Bannerman, Strobl, Formella &
Pöschel, arXiv:1211.6718): with Δr = r_i − r_j, Δv = v_i − v_j at the same time t (gravity drops
out of the relative motion), b = Δr·Δv, c = Δr² − σ², D = b² − Δv² c:

    no event if b ≥ 0 (receding) or D < 0 (missing);  dt = 0 if c ≤ 0 (touching, approaching);
    else dt = c / (−b + √D)        ( = (−b − √D)/Δv², without the cancellation )

Collision rule (validation case 15; Luding, Huthmann, McNamara & Zippelius, PRE 58 (1998) 3416),
with n the unit normal from j to i, the contact velocity v_c = v_i − v_j − (a_i ω_i + a_j ω_j) × n,
m_eff = m_i m_j/(m_i + m_j) (a wall: m_i) and 1/m_t = 1/m_i + 1/m_j + a_i²/I_i + a_j²/I_j
(equal spheres: m_t = m_eff q/(1 + q), q = I/(m a²)), the impulse on i is

    Δp = −m_eff (1 + r) (v_c·n) n − m_t (1 + β) v_c^t,      v_c^t = v_c − (v_c·n) n
    v_i' = v_i + Δp/m_i,  v_j' = v_j − Δp/m_j,  ω_i' = ω_i − (a_i/I_i) n × Δp,  ω_j' = ω_j − (a_j/I_j) n × Δp

so that v_c'·n = −r v_c·n and v_c'^t = −β v_c^t (β = −1 smooth, +1 perfectly rough), and
ΔE = −(m_eff/2)(1 − r²)(v_c·n)² − (m_t/2)(1 − β²)|v_c^t|². The TC model (Luding & McNamara,
Granular Matter 1 (1998) 113) sets r = 1 and β = −1 when either partner collided less than t_c
before.

JIT flags come from :mod:`dem.jit`. Every kernel takes arrays and scalars only (no
optional arguments), so one compiled variant serves 2D and 3D, with and without gravity and walls.
"""
import numpy as np

from dem.jit import JIT, INLINE, njit
from dem.walls import cylinder, plane
from dem.walls.geometry import CYLINDER
from dem.walls.motion import M_U, surface_velocity

#: "never": a finite sentinel time (the JIT flags let the compiler assume no infinities)
INF = 1.0e300

#: collision-candidate partner when there is none
NONE = -(1 << 40)

# rows of the per-particle float event data EF and int event data EI
COLT, CRT, TLAST = 0, 1, 2
COLP, COLC, CRC, CNT, NRAPID, GX, GY, GZ = 0, 1, 2, 3, 4, 5, 6, 7
# rows of the collision tables: mode (0: constant r; 1: r of the linear law (k, γ) per m_eff),
# r, β, k, γ
T_MODE, T_R, T_BETA, T_K, T_GAMMA = 0, 1, 2, 3, 4
NTAB = 5

# counters (int64 array CN) and accumulators (float64 array AC)
N_EVENTS, N_COLL, N_WALL, N_CROSS, N_STALE, N_TC, STATUS, COLLAPSE_I = 0, 1, 2, 3, 4, 5, 6, 7
NCOUNT = 8
A_CLOCK, A_VIRIAL, A_MAXOVERLAP, A_COLLAPSE_T, A_DISSIPATED = 0, 1, 2, 3, 4
NACC = 5

# status of run_events
ST_TIME, ST_COUNT, ST_COLLAPSE, ST_EMPTY = 0, 1, 2, 3


# ----------------------------------------------------------------------------------------- heap
# A 4-ary heap of one entry per particle: row k of H is (key, particle index); hpos[i] is the row
# of particle i. Four children share a cache line of keys, and the tree is half as deep as a
# binary one (the sift after every event is the queue's whole cost).
HEAP_ARITY = 4


@njit(**INLINE)
def _less(ka, ia, kb, ib):
    return ka < kb or (ka == kb and ia < ib)


@njit(**INLINE)
def _sift_up(H, hpos, k):
    key = H[k, 0]
    idx = H[k, 1]
    while k > 0:
        parent = (k - 1) >> 2
        if _less(key, idx, H[parent, 0], H[parent, 1]):
            H[k, 0] = H[parent, 0]
            H[k, 1] = H[parent, 1]
            hpos[int(H[k, 1])] = k
            k = parent
        else:
            break
    H[k, 0] = key
    H[k, 1] = idx
    hpos[int(idx)] = k


@njit(**INLINE)
def _sift_down(H, hpos, k):
    n = H.shape[0]
    key = H[k, 0]
    idx = H[k, 1]
    while True:
        c = 4 * k + 1
        if c >= n:
            break
        best = c
        bk = H[c, 0]
        bi = H[c, 1]
        last = c + 4 if c + 4 <= n else n
        for m in range(c + 1, last):
            if _less(H[m, 0], H[m, 1], bk, bi):
                best = m
                bk = H[m, 0]
                bi = H[m, 1]
        if _less(bk, bi, key, idx):
            H[k, 0] = bk
            H[k, 1] = bi
            hpos[int(bi)] = k
            k = best
        else:
            break
    H[k, 0] = key
    H[k, 1] = idx
    hpos[int(idx)] = k


@njit(**INLINE)
def _heap_set(H, hpos, i, key):
    """Change particle i's key and restore the heap order."""
    k = hpos[i]
    old = H[k, 0]
    H[k, 0] = key
    if _less(key, float(i), old, float(i)):
        _sift_up(H, hpos, k)
    else:
        _sift_down(H, hpos, k)


# ----------------------------------------------------------------------------------- predictions
@njit(**INLINE)
def _exit_time(C, v, A):
    """Time until a coordinate y(τ) = y0 + v τ + A τ² first reaches a boundary ahead of it while
    moving forward (velocity > 0 at the crossing); C = y0 − boundary (≤ 0 when behind it).

    Roots of A τ² + v τ + C = 0; the forward crossing is the root where 2Aτ + v = +√D,
    τ = (−v + √D)/(2A) = −2C/(v + √D), each form used where it has no cancellation. A particle
    already beyond the boundary (C ≥ 0, round-off) and moving forward crosses now (τ = 0).
    Returns INF (never) when the boundary is never crossed forward.
    """
    if A == 0.0:
        if v > 0.0:
            tau = -C / v
            return tau if tau > 0.0 else 0.0
        return INF
    D = v * v - 4.0 * A * C
    if D < 0.0:
        if A > 0.0:
            D = 0.0        # accelerating forward: it gets there (C > 0 by round-off)
        else:
            return INF     # decelerating: turns back before the boundary
    sq = np.sqrt(D)
    if v >= 0.0:
        den = v + sq
        if den == 0.0:
            # at rest (v = 0, D = 0, so C = 0 on the boundary): crossing now if pushed forward
            return 0.0 if A > 0.0 else INF
        tau = -2.0 * C / den
    elif A > 0.0:
        tau = (sq - v) / (2.0 * A)
    else:
        return INF
    return tau if tau > 0.0 else 0.0


@njit(**INLINE)
def _crossing(P, EI, i, t, lo, cs, nc, per, g, dim):
    """(time, code) of particle i's next cell crossing; code = 2·axis + (1 upward, 0 downward)."""
    tau = t - P[i, 6]
    best = INF
    code = -1
    for a in range(dim):
        n = nc[a]
        if n == 1:
            continue
        c = EI[i, GX + a]
        xa = P[i, a] + P[i, 3 + a] * tau + 0.5 * g[a] * tau * tau
        va = P[i, 3 + a] + g[a] * tau
        A = 0.5 * g[a]
        if per[a] or c < n - 1:
            up = lo[a] + (c + 1) * cs[a]
            dt = _exit_time(xa - up, va, A)
            if dt < best:
                best = dt
                code = 2 * a + 1
        if per[a] or c > 0:
            down = lo[a] + c * cs[a]
            dt = _exit_time(down - xa, -va, -A)
            if dt < best:
                best = dt
                code = 2 * a
    return t + best, code


@njit(**INLINE)
def _pair_dt(d0, d1, d2, w0, w1, w2, sigma):
    """Collision time of a pair from Δr = (d0, d1, d2), Δv = (w0, w1, w2) (case 14, stable form)."""
    b = d0 * w0 + d1 * w1 + d2 * w2
    if b >= 0.0:
        return INF
    c = d0 * d0 + d1 * d1 + d2 * d2 - sigma * sigma
    if c <= 0.0:
        return 0.0
    v2 = w0 * w0 + w1 * w1 + w2 * w2
    D = b * b - v2 * c
    if D < 0.0:
        return INF
    return c / (np.sqrt(D) - b)


@njit(**INLINE)
def _axis_cell(c, nc, per, L):
    """Grid coordinate of the neighbour cell c (may be −1 or nc) and the shift of Δr = x_i − x_j
    for the periodic image of its particles; −1 when c lies outside an open axis."""
    if c < 0:
        if per:
            return c + nc, L
        return -1, 0.0
    if c >= nc:
        if per:
            return c - nc, -L
        return -1, 0.0
    return c, 0.0


@njit(**INLINE)
def _scan(P, head, link, i, t, xi0, xi1, xi2, vi0, vi1, vi2, ai, nb, ns, g, has_g):
    """Earliest collision of i (at x_i, v_i given at time t) with the particles of the cells
    listed in nb (linear cell indices) with the shifts ns of Δr for their periodic images;
    returns (absolute time, partner)."""
    best = INF
    partner = NONE
    g0 = g[0]
    g1 = g[1]
    g2 = g[2]
    for k in range(nb.shape[0]):
        c = nb[k]
        if c < 0:
            break
        s0 = ns[k, 0]
        s1 = ns[k, 1]
        s2 = ns[k, 2]
        j = head[c]
        while j >= 0:
            if j != i:
                tau = t - P[j, 6]
                if has_g:
                    h = 0.5 * tau * tau
                    d0 = xi0 - (P[j, 0] + P[j, 3] * tau + g0 * h) + s0
                    d1 = xi1 - (P[j, 1] + P[j, 4] * tau + g1 * h) + s1
                    d2 = xi2 - (P[j, 2] + P[j, 5] * tau + g2 * h) + s2
                    w0 = vi0 - (P[j, 3] + g0 * tau)
                    w1 = vi1 - (P[j, 4] + g1 * tau)
                    w2 = vi2 - (P[j, 5] + g2 * tau)
                else:
                    w0 = vi0 - P[j, 3]
                    w1 = vi1 - P[j, 4]
                    w2 = vi2 - P[j, 5]
                    d0 = xi0 - (P[j, 0] + P[j, 3] * tau) + s0
                    d1 = xi1 - (P[j, 1] + P[j, 4] * tau) + s1
                    d2 = xi2 - (P[j, 2] + P[j, 5] * tau) + s2
                dt = _pair_dt(d0, d1, d2, w0, w1, w2, ai + P[j, 7])
                if dt < INF:
                    tc = t + dt
                    if tc < best:
                        best = tc
                        partner = j
            j = link[j, 0]
    return best, partner


@njit(**INLINE)
def _neighbour_cells(EI, i, nc, nbt, nbs, full, axis, direction, nb, ns):
    """The cells to scan for particle i: the 3^D block around its cell (full) or only the layer
    at ``direction`` along ``axis`` (after a crossing), as linear indices in nb (−1 ends the
    list) and the shifts of Δr = x_i − x_j for their periodic images in ns.

    nbt[a, c, k] is the grid coordinate of the neighbour k − 1 of coordinate c along axis a
    (−1: none, beyond an open end or on an axis of one cell), nbs[a, c, k] the shift of Δr for
    its periodic image (± L or 0)."""
    m = 0
    lo0 = 0
    lo1 = 0
    lo2 = 0
    hi0 = 2
    hi1 = 2
    hi2 = 2
    if not full:
        if axis == 0:
            lo0 = direction + 1
            hi0 = lo0
        elif axis == 1:
            lo1 = direction + 1
            hi1 = lo1
        else:
            lo2 = direction + 1
            hi2 = lo2
    n1 = nc[1]
    n2 = nc[2]
    g0 = EI[i, GX]
    g1 = EI[i, GY]
    g2 = EI[i, GZ]
    for k0 in range(lo0, hi0 + 1):
        c0 = nbt[0, g0, k0]
        if c0 < 0:
            continue
        s0 = nbs[0, g0, k0]
        for k1 in range(lo1, hi1 + 1):
            c1 = nbt[1, g1, k1]
            if c1 < 0:
                continue
            s1 = nbs[1, g1, k1]
            base = (c0 * n1 + c1) * n2
            for k2 in range(lo2, hi2 + 1):
                c2 = nbt[2, g2, k2]
                if c2 < 0:
                    continue
                nb[m] = base + c2
                ns[m, 0] = s0
                ns[m, 1] = s1
                ns[m, 2] = nbs[2, g2, k2]
                m += 1
    if m < nb.shape[0]:
        nb[m] = -1


@njit(**JIT)
def neighbour_tables(nc, per, L, dim):
    """nbt, nbs of :func:`_neighbour_cells` for a grid of nc cells per axis."""
    ncm = max(nc[0], max(nc[1], nc[2]))
    nbt = np.full((3, ncm, 3), -1, dtype=np.int64)
    nbs = np.zeros((3, ncm, 3))
    for a in range(3):
        for c in range(nc[a]):
            for k in range(3):
                o = k - 1
                if a >= dim or nc[a] == 1:
                    if o == 0:
                        nbt[a, c, k] = c
                    continue
                cc, sh = _axis_cell(c + o, nc[a], per[a], L[a])
                nbt[a, c, k] = cc
                nbs[a, c, k] = sh
    return nbt, nbs


@njit(**INLINE)
def _at(P, i, t, g):
    """Position and velocity of particle i at time t (free flight from its own time)."""
    tau = t - P[i, 6]
    h = 0.5 * tau * tau
    return (P[i, 0] + P[i, 3] * tau + g[0] * h, P[i, 1] + P[i, 4] * tau + g[1] * h,
            P[i, 2] + P[i, 5] * tau + g[2] * h,
            P[i, 3] + g[0] * tau, P[i, 4] + g[1] * tau, P[i, 5] + g[2] * tau)


@njit(**INLINE)
def _walls_first(P, i, t, wkind, wgeo0, wmot, g):
    """Earliest wall collision of particle i after t: (absolute time, −1 − wall index); each wall
    kind's own prediction (:func:`dem.walls.plane.time_to_contact`,
    :func:`dem.walls.cylinder.time_to_contact`)."""
    best = INF
    partner = NONE
    if wkind.shape[0] == 0:
        return best, partner
    x0, x1, x2, v0, v1, v2 = _at(P, i, t, g)
    for w in range(wkind.shape[0]):
        if wkind[w] == CYLINDER:
            dt = cylinder.time_to_contact(wgeo0, w, t, x0, x1, x2, v0, v1, v2, P[i, 7], wmot[w, M_U],
                                          wmot[w, M_U + 1], wmot[w, M_U + 2], g, INF)
        else:
            dt = plane.time_to_contact(wgeo0, w, t, x0, x1, x2, v0, v1, v2, P[i, 7], wmot[w, M_U],
                                       wmot[w, M_U + 1], wmot[w, M_U + 2], g, INF)
        if t + dt < best:
            best = t + dt
            partner = -1 - w
    return best, partner


@njit(**INLINE)
def _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g, has_g, dim,
             wkind, wgeo0, wmot, full, axis, direction, nb, ns, nbt, nbs):
    """Particle i's next event after t, and its heap entry.

    full: scan the 3^D block of cells around i and the walls. Otherwise (after i crossed into a
    new cell along ``axis`` in ``direction``) only the new layer of the block, keeping the
    collision candidate found before (i's flight has not changed, so it is still valid unless
    its partner changed course, in which case the scan is full).
    """
    if not full:
        j = EI[i, COLP]
        if j >= 0 and EI[j, CNT] != EI[i, COLC]:
            full = True
    _neighbour_cells(EI, i, nc, nbt, nbs, full, axis, direction, nb, ns)
    x0, x1, x2, v0, v1, v2 = _at(P, i, t, g)
    tb, pb = _scan(P, head, link, i, t, x0, x1, x2, v0, v1, v2, P[i, 7], nb, ns, g, has_g)
    if full:
        tw, pw = _walls_first(P, i, t, wkind, wgeo0, wmot, g)
        if tw < tb:
            tb = tw
            pb = pw
        EF[i, COLT] = tb
        EI[i, COLP] = pb
        if pb >= 0:
            EI[i, COLC] = EI[pb, CNT]
    elif tb < EF[i, COLT]:
        EF[i, COLT] = tb
        EI[i, COLP] = pb
        EI[i, COLC] = EI[pb, CNT]
    tcr, code = _crossing(P, EI, i, t, lo, cs, nc, per, g, dim)
    EF[i, CRT] = tcr
    EI[i, CRC] = code
    key = EF[i, COLT] if EF[i, COLT] <= tcr else tcr
    _heap_set(H, hpos, i, key)


# ----------------------------------------------------------------------------------- collisions
@njit(**INLINE)
def _advance(P, i, t, g):
    """Bring particle i's row to time t (free flight)."""
    tau = t - P[i, 6]
    if tau != 0.0:
        h = 0.5 * tau * tau
        for a in range(3):
            P[i, a] = P[i, a] + P[i, 3 + a] * tau + g[a] * h
            P[i, 3 + a] = P[i, 3 + a] + g[a] * tau
        P[i, 6] = t


@njit(**INLINE)
def _restitution(tab, m_eff):
    """Normal restitution of a collision: constant, or r = exp(−η π/ω) of the linear law
    f = kδ + γδ̇ at this reduced mass (η = γ/(2 m_eff), ω = √(k/m_eff − η²); case 1)."""
    if tab[T_MODE] == 0.0:
        return tab[T_R]
    eta = tab[T_GAMMA] / (2.0 * m_eff)
    w2 = tab[T_K] / m_eff - eta * eta
    if w2 <= 0.0:
        return 0.0
    return np.exp(-eta * np.pi / np.sqrt(w2))


@njit(**INLINE)
def _tangential_impulse(nv, vc, m_t, beta, dp):
    """The tangential part of the impulse on i, −m_t (1 + β) v_c^t, into dp (case 15)."""
    vn = vc[0] * nv[0] + vc[1] * nv[1] + vc[2] * nv[2]
    ft = -m_t * (1.0 + beta)
    for a in range(3):
        dp[a] = ft * (vc[a] - vn * nv[a])


@njit(**INLINE)
def _collide_pair(P, W, mass, inertia, species, ptab, i, j, t, L, per, tc, EF, AC, CN, nv, vc, dp):
    """Collision of i and j at time t (both rows already at t), the rule of the module docstring
    (case 15). Returns True when it was applied (the pair approaches at contact),
    False for a round-off non-event.

    The normal part is applied along the unnormalised Δr = x_i − x_j with q = (v_i − v_j)·Δr/Δr²
    (v_c·n = q |Δr|; the spins have no normal part) and the mass fractions m_j/(m_i + m_j):

        v_i' = v_i − (1 + r) q (m_j/(m_i + m_j)) Δr,   v_j' = v_j + (1 + r) q (m_i/(m_i + m_j)) Δr

    so that an elastic collision conserves the energy up to one unbiased rounding. (Through the
    unit normal, the rounding of |n|² − 1, and of m_eff/m_i, is biased: the energy of an elastic
    gas drifted by ~1e-18 per collision, 1e-12 in 10^6 collisions.)"""
    d2 = 0.0
    for a in range(3):
        da = P[i, a] - P[j, a]
        if per[a]:
            da -= L[a] * np.floor(da / L[a] + 0.5)
        nv[a] = da
        d2 += da * da
    q = ((P[i, 3] - P[j, 3]) * nv[0] + (P[i, 4] - P[j, 4]) * nv[1] + (P[i, 5] - P[j, 5]) * nv[2]) / d2
    if q >= 0.0:
        return False
    d = np.sqrt(d2)
    ai = P[i, 7]
    aj = P[j, 7]
    sigma = ai + aj
    ov = (sigma - d) / sigma
    if ov > AC[A_MAXOVERLAP]:
        AC[A_MAXOVERLAP] = ov
    mi = mass[i]
    mj = mass[j]
    m_eff = mi * mj / (mi + mj)
    tab = ptab[species[i], species[j]]
    beta = tab[T_BETA]
    r = _restitution(tab, m_eff)
    if tc > 0.0 and (t - EF[i, TLAST] < tc or t - EF[j, TLAST] < tc):
        r = 1.0
        beta = -1.0
        CN[N_TC] += 1
    rough = beta > -1.0
    e0 = 0.5 * mi * (P[i, 3] ** 2 + P[i, 4] ** 2 + P[i, 5] ** 2) + 0.5 * mj * (
        P[j, 3] ** 2 + P[j, 4] ** 2 + P[j, 5] ** 2)
    if rough:
        # contact velocity v_c = v_i − v_j − (a_i ω_i + a_j ω_j) × n, before any change
        s0 = ai * W[i, 0] + aj * W[j, 0]
        s1 = ai * W[i, 1] + aj * W[j, 1]
        s2 = ai * W[i, 2] + aj * W[j, 2]
        n0 = nv[0] / d
        n1 = nv[1] / d
        n2 = nv[2] / d
        vc[0] = P[i, 3] - P[j, 3] - (s1 * n2 - s2 * n1)
        vc[1] = P[i, 4] - P[j, 4] - (s2 * n0 - s0 * n2)
        vc[2] = P[i, 5] - P[j, 5] - (s0 * n1 - s1 * n0)
    cn = (1.0 + r) * q
    fi = mj / (mi + mj)
    fj = mi / (mi + mj)
    for a in range(3):
        P[i, 3 + a] -= cn * fi * nv[a]
        P[j, 3 + a] += cn * fj * nv[a]
    if rough:
        e0 += 0.5 * (inertia[i] * (W[i, 0] ** 2 + W[i, 1] ** 2 + W[i, 2] ** 2)
                     + inertia[j] * (W[j, 0] ** 2 + W[j, 1] ** 2 + W[j, 2] ** 2))
        for a in range(3):
            nv[a] = nv[a] / d
        m_t = 1.0 / (1.0 / m_eff + ai * ai / inertia[i] + aj * aj / inertia[j])
        _tangential_impulse(nv, vc, m_t, beta, dp)
        for a in range(3):
            P[i, 3 + a] += dp[a] / mi
            P[j, 3 + a] -= dp[a] / mj
        # ω' = ω − (a/I) n × Δp for both (the normal part of Δp has no torque)
        q0 = nv[1] * dp[2] - nv[2] * dp[1]
        q1 = nv[2] * dp[0] - nv[0] * dp[2]
        q2 = nv[0] * dp[1] - nv[1] * dp[0]
        ci = ai / inertia[i]
        cj = aj / inertia[j]
        W[i, 0] -= ci * q0
        W[i, 1] -= ci * q1
        W[i, 2] -= ci * q2
        W[j, 0] -= cj * q0
        W[j, 1] -= cj * q1
        W[j, 2] -= cj * q2
        e0 -= 0.5 * (inertia[i] * (W[i, 0] ** 2 + W[i, 1] ** 2 + W[i, 2] ** 2)
                     + inertia[j] * (W[j, 0] ** 2 + W[j, 1] ** 2 + W[j, 2] ** 2))
    e1 = 0.5 * mi * (P[i, 3] ** 2 + P[i, 4] ** 2 + P[i, 5] ** 2) + 0.5 * mj * (
        P[j, 3] ** 2 + P[j, 4] ** 2 + P[j, 5] ** 2)
    AC[A_DISSIPATED] += e0 - e1
    # the collision virial Δp·Δr (the tangential part is perpendicular to Δr)
    AC[A_VIRIAL] -= m_eff * cn * d2
    return True


@njit(**INLINE)
def _collide_wall(P, W, mass, inertia, species, wtab, wkind, wgeo0, wmot, i, w, t, tc, EF, AC, CN, nv, vc,
                  dp):
    """Collision of i (row at t) with wall w (infinite mass: m_eff = m_i, 1/m_t = 1/m_i + a_i²/I_i),
    the rule of the module docstring in the frame of the wall: its normal n at the contact (the
    kind's ``event_normal``) and its surface velocity u_w there (translation, plus Ω × (c − c(t))
    for a wall spinning about its own normal or axis). The normal part is applied as
    v_i' = v_i − (1 + r) ((v_i − u_w)·n / n·n) n (unbiased rounding, as for pairs). Returns True
    when applied."""
    ai = P[i, 7]
    if wkind[w] == CYLINDER:
        e0, e1, e2 = cylinder.event_normal(wgeo0, w, t, P[i, 0], P[i, 1], P[i, 2])
    else:
        e0, e1, e2 = plane.event_normal(wgeo0, w, t, P[i, 0], P[i, 1], P[i, 2])
    nv[0] = e0
    nv[1] = e1
    nv[2] = e2
    nn = 0.0
    for a in range(3):
        nn += nv[a] * nv[a]
    u0, u1, u2 = surface_velocity(wmot, wmot[:, M_U:M_U + 3], w, t, P[i, 0] - ai * nv[0],
                                  P[i, 1] - ai * nv[1], P[i, 2] - ai * nv[2])
    q = ((P[i, 3] - u0) * nv[0] + (P[i, 4] - u1) * nv[1]
         + (P[i, 5] - u2) * nv[2]) / nn
    if q >= 0.0:
        return False
    tab = wtab[w, species[i]]
    beta = tab[T_BETA]
    mi = mass[i]
    r = _restitution(tab, mi)
    if tc > 0.0 and t - EF[i, TLAST] < tc:
        r = 1.0
        beta = -1.0
        CN[N_TC] += 1
    rough = beta > -1.0
    e0 = 0.5 * mi * (P[i, 3] ** 2 + P[i, 4] ** 2 + P[i, 5] ** 2)
    if rough:
        s0 = ai * W[i, 0]
        s1 = ai * W[i, 1]
        s2 = ai * W[i, 2]
        vc[0] = P[i, 3] - u0 - (s1 * nv[2] - s2 * nv[1])
        vc[1] = P[i, 4] - u1 - (s2 * nv[0] - s0 * nv[2])
        vc[2] = P[i, 5] - u2 - (s0 * nv[1] - s1 * nv[0])
    cn = (1.0 + r) * q
    for a in range(3):
        P[i, 3 + a] -= cn * nv[a]
    if rough:
        e0 += 0.5 * inertia[i] * (W[i, 0] ** 2 + W[i, 1] ** 2 + W[i, 2] ** 2)
        m_t = 1.0 / (1.0 / mi + ai * ai / inertia[i])
        _tangential_impulse(nv, vc, m_t, beta, dp)
        for a in range(3):
            P[i, 3 + a] += dp[a] / mi
        ci = ai / inertia[i]
        W[i, 0] -= ci * (nv[1] * dp[2] - nv[2] * dp[1])
        W[i, 1] -= ci * (nv[2] * dp[0] - nv[0] * dp[2])
        W[i, 2] -= ci * (nv[0] * dp[1] - nv[1] * dp[0])
        e0 -= 0.5 * inertia[i] * (W[i, 0] ** 2 + W[i, 1] ** 2 + W[i, 2] ** 2)
    e1 = 0.5 * mi * (P[i, 3] ** 2 + P[i, 4] ** 2 + P[i, 5] ** 2)
    AC[A_DISSIPATED] += e0 - e1
    return True


@njit(**INLINE)
def _collapse_check(EF, EI, i, t, t_rapid, k_rapid, CN, AC):
    """Count i's consecutive collisions closer than t_rapid to the previous one; flag a collapse
    at k_rapid of them. Then record t as i's last collision (the TC model's clock)."""
    if t - EF[i, TLAST] < t_rapid:
        EI[i, NRAPID] += 1
        if EI[i, NRAPID] >= k_rapid and CN[STATUS] != ST_COLLAPSE:
            CN[STATUS] = ST_COLLAPSE
            CN[COLLAPSE_I] = i
            AC[A_COLLAPSE_T] = t
    else:
        EI[i, NRAPID] = 0
    EF[i, TLAST] = t


# ----------------------------------------------------------------------------------- cells
@njit(**INLINE)
def _cell_index(EI, i, nc):
    return (EI[i, GX] * nc[1] + EI[i, GY]) * nc[2] + EI[i, GZ]


@njit(**INLINE)
def _unlink(head, link, c, i):
    p = link[i, 1]
    q = link[i, 0]
    if p >= 0:
        link[p, 0] = q
    else:
        head[c] = q
    if q >= 0:
        link[q, 1] = p


@njit(**INLINE)
def _link(head, link, c, i):
    q = head[c]
    link[i, 0] = q
    link[i, 1] = -1
    if q >= 0:
        link[q, 1] = i
    head[c] = i


@njit(**JIT)
def setup(P, EF, EI, img, head, link, H, hpos, t, lo, L, cs, nc, per, g, dim, wkind, wgeo0,
          wmot, nbt, nbs):
    """Cells (wrapping positions into the box on periodic axes, counting images), and every
    particle's first prediction at time t; builds the heap."""
    n = P.shape[0]
    for c in range(head.shape[0]):
        head[c] = -1
    for i in range(n):
        for a in range(3):
            if a >= dim or nc[a] == 1:
                EI[i, GX + a] = 0
                continue
            c = int(np.floor((P[i, a] - lo[a]) / cs[a]))
            if per[a]:
                while c >= nc[a]:
                    c -= nc[a]
                    P[i, a] -= L[a]
                    img[i, a] += 1
                while c < 0:
                    c += nc[a]
                    P[i, a] += L[a]
                    img[i, a] -= 1
            elif c < 0:
                c = 0
            elif c >= nc[a]:
                c = nc[a] - 1
            EI[i, GX + a] = c
    for i in range(n - 1, -1, -1):
        _link(head, link, _cell_index(EI, i, nc), i)
    has_g = g[0] != 0.0 or g[1] != 0.0 or g[2] != 0.0
    nb = np.empty(27, dtype=np.int64)
    ns = np.empty((27, 3))
    # a heap of infinite keys is a heap; each prediction then keeps it one
    for i in range(n):
        H[i, 0] = INF
        H[i, 1] = float(i)
        hpos[i] = i
    for i in range(n):
        _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g, has_g, dim,
                 wkind, wgeo0, wmot, True, 0, 0, nb, ns, nbt, nbs)


@njit(**JIT)
def run_events(P, W, mass, inertia, species, EF, EI, img, head, link, H, hpos, lo, L, cs,
               nc, per, g, dim, wkind, wgeo0, wmot, ptab, wtab, tc, t_rapid, k_rapid, t_stop,
               max_events, CN, AC, nbt, nbs):
    """Process events in time order while the next one is at t ≤ t_stop, at most max_events of
    them (stale queue entries are not events). Returns the status: ST_TIME (the next event is
    after t_stop), ST_COUNT (max_events done), ST_COLLAPSE (a particle had k_rapid consecutive
    collisions closer than t_rapid: inelastic collapse), ST_EMPTY (no event will ever happen).
    The loop is the pseudocode of the module docstring."""
    has_g = g[0] != 0.0 or g[1] != 0.0 or g[2] != 0.0
    nb = np.empty(27, dtype=np.int64)
    ns = np.empty((27, 3))
    nv = np.empty(3)
    vc = np.empty(3)
    dp = np.empty(3)
    done = 0
    CN[STATUS] = ST_TIME
    while True:
        i = int(H[0, 1])
        t = H[0, 0]
        if t >= INF:
            CN[STATUS] = ST_EMPTY
            break
        if t > t_stop:
            CN[STATUS] = ST_TIME
            break
        if done >= max_events:
            CN[STATUS] = ST_COUNT
            break
        if EF[i, COLT] <= EF[i, CRT]:
            j = EI[i, COLP]
            if j >= 0:
                if EI[j, CNT] != EI[i, COLC]:
                    CN[N_STALE] += 1
                    _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g,
                             has_g, dim, wkind, wgeo0, wmot, True, 0, 0, nb, ns, nbt, nbs)
                    continue
                _advance(P, i, t, g)
                _advance(P, j, t, g)
                if _collide_pair(P, W, mass, inertia, species, ptab, i, j, t, L, per, tc, EF, AC,
                                 CN, nv, vc, dp):
                    CN[N_COLL] += 1
                # a contact that is not approaching (round-off) counts for the collapse check too:
                # a particle resting on another or on a wall meets such contacts at no time apart
                _collapse_check(EF, EI, i, t, t_rapid, k_rapid, CN, AC)
                _collapse_check(EF, EI, j, t, t_rapid, k_rapid, CN, AC)
                EI[i, CNT] += 1
                EI[j, CNT] += 1
                _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g,
                         has_g, dim, wkind, wgeo0, wmot, True, 0, 0, nb, ns, nbt, nbs)
                _predict(P, EF, EI, head, link, H, hpos, j, t, lo, cs, nc, per, L, g,
                         has_g, dim, wkind, wgeo0, wmot, True, 0, 0, nb, ns, nbt, nbs)
            else:
                w = -1 - j
                _advance(P, i, t, g)
                if _collide_wall(P, W, mass, inertia, species, wtab, wkind, wgeo0, wmot, i, w, t, tc, EF,
                                 AC, CN, nv, vc, dp):
                    CN[N_WALL] += 1
                _collapse_check(EF, EI, i, t, t_rapid, k_rapid, CN, AC)
                EI[i, CNT] += 1
                _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g,
                         has_g, dim, wkind, wgeo0, wmot, True, 0, 0, nb, ns, nbt, nbs)
        else:
            code = EI[i, CRC]
            a = code >> 1
            s = 1 if (code & 1) else -1
            c_old = _cell_index(EI, i, nc)
            ca = EI[i, GX + a] + s
            if ca >= nc[a]:
                ca -= nc[a]
                P[i, a] -= L[a]
                img[i, a] += 1
            elif ca < 0:
                ca += nc[a]
                P[i, a] += L[a]
                img[i, a] -= 1
            EI[i, GX + a] = ca
            _unlink(head, link, c_old, i)
            _link(head, link, _cell_index(EI, i, nc), i)
            CN[N_CROSS] += 1
            _predict(P, EF, EI, head, link, H, hpos, i, t, lo, cs, nc, per, L, g, has_g,
                     dim, wkind, wgeo0, wmot, False, a, s, nb, ns, nbt, nbs)
        done += 1
        CN[N_EVENTS] += 1
        AC[A_CLOCK] = t
        if CN[STATUS] == ST_COLLAPSE:
            break
    return CN[STATUS]


# ----------------------------------------------------------------------------------- diagnostics
@njit(**JIT)
def sync_state(P, img, L, t, g, x, v):
    """Unwrapped positions and velocities of every particle at time t (rows unchanged)."""
    for i in range(P.shape[0]):
        tau = t - P[i, 6]
        h = 0.5 * tau * tau
        for a in range(3):
            x[i, a] = P[i, a] + P[i, 3 + a] * tau + g[a] * h + img[i, a] * L[a]
            v[i, a] = P[i, 3 + a] + g[a] * tau


@njit(**JIT)
def energies_at(P, W, mass, inertia, t, g):
    """(E_trans, E_rot) = (½ Σ m |v(t)|², ½ Σ I |ω|²) [energy]."""
    et = 0.0
    er = 0.0
    for i in range(P.shape[0]):
        tau = t - P[i, 6]
        s = 0.0
        for a in range(3):
            va = P[i, 3 + a] + g[a] * tau
            s += va * va
        et += mass[i] * s
        er += inertia[i] * (W[i, 0] * W[i, 0] + W[i, 1] * W[i, 1] + W[i, 2] * W[i, 2])
    return 0.5 * et, 0.5 * er
