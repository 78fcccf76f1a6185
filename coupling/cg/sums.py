"""The shared particle and contact sums of one frame — what every field is computed from.

Per frame, at every field point p, the kernel-weighted sums over particles i and contacts c
(φ_i = φ(r_p − r_i), ψ_c the line integral of φ along the contact's branch vector)::

    group    sums                                                    fields that read them
    base     Σ φ_i,  Σ m_i φ_i,  Σ V_i φ_i                            number_density, density, volume_fraction
    mom      Σ m_i v_i φ_i                                           momentum, velocity
    mvv      Σ m_i v_i ⊗ v_i φ_i (6 components)                      kinetic_stress, temperature
    spin     Σ I_i ω_i φ_i,  Σ V_i ω_i φ_i                           spin_density, eigen_rotation
    fabric   Σ V_i C_i φ_i,  Σ V_i φ_i Σ_(c∈i) n_c ⊗ n_c             coordination, fabric
    lsv      Σ m φ, Σ m v φ and their offset moments Σ m φ d, ...    velocity_gradient
    sigc     Σ_pairs f_c ⊗ b_c ψ_c (9)                               contact_stress, stress
    sigw     Σ_walls f_c ⊗ b_c ψ_c (9)                               wall_stress, stress
    lsc      Σ ψ_c Δv_c ⊗ l_c (9),  Σ ψ_c l_c ⊗ l_c (6)              contact_velocity_gradient, strain_rate
    (strain) Σ ψ_c Δu_c ⊗ l_c,  Σ ψ_c l_c ⊗ l_c between two frames    strain (:func:`_strain_sums`)

Vectors and tensors are in the grid's components (x y z, or each particle's and contact's local
r θ z). The particle groups a coarse-graining needs are summed in one pass of
:func:`coupling.cg._kernels.particle_sums`, the contact groups each in one pass of
``contact_sums``; cylindrical sums are divided by the circumference 2πr of the field point. The
sums are what is averaged in time (:mod:`coupling.cg.average`); the fields are formed from the
averages (:mod:`coupling.cg.fields`). A new field computed from these sums is one function in
``fields``; a field that needs a new per-particle or per-contact quantity adds a group here.
"""
from __future__ import annotations

import math

import numpy as np

from . import _kernels as K
from .frame import Frame
from .grid import _Plan, _basis, _resolved, _rot

__all__ = ["CELLS_PER_REACH", "SUM_GROUPS"]

#: every sum group :func:`_frame_sums` knows (see the table above)
SUM_GROUPS = ("base", "mom", "mvv", "spin", "fabric", "lsv", "sigc", "sigw", "lsc")

_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _sym6(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 6) components (xx, xy, xz, yy, yz, zz) of the symmetric part of a ⊗ b (n, 3)."""
    return np.stack([0.5 * (a[:, i] * b[:, j] + a[:, j] * b[:, i]) for i, j in _SYM], axis=1)


def _outer9(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9)


def _from6(s: np.ndarray) -> np.ndarray:
    out = np.empty(s.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(_SYM):
        out[..., i, j] = s[..., k]
        out[..., j, i] = s[..., k]
    return out


#: linked cells have an edge of about reach / CELLS_PER_REACH (searched ± that many cells)
CELLS_PER_REACH = 2


def _cells(plan: _Plan, src: np.ndarray, reach: float):
    """Linked-cell parameters (lo, cell, ncell) for sources src (n, 3) with a given reach: edges
    of about reach/2 along the resolved axes (fewer candidates than edges of one reach), at most
    about 4 (sources + points) cells in all."""
    lo = np.zeros(3)
    cell = np.ones(3)
    ncell = np.ones(3, dtype=np.int64)
    npt = plan.points3.shape[0]
    budget = max(64, 4 * (src.shape[0] + npt))
    target = reach / CELLS_PER_REACH
    for k in range(plan.nres):
        if plan.periodic3[k]:
            L = plan.box3[k]
            nc = max(1, int(math.floor(L / target)))
            lo[k] = 0.0
            cell[k] = L / nc
        else:
            vals = np.concatenate([src[:, k], plan.points3[:, k]])
            lo[k] = float(vals.min())
            ext = float(vals.max()) - lo[k]
            nc = max(1, min(int(ext / target), budget))
            cell[k] = max(ext / nc, target)
        ncell[k] = nc
    while int(np.prod(ncell)) > budget:       # keep the cell array small
        k = int(np.argmax(ncell))
        ncell[k] = max(1, ncell[k] // 2)
        cell[k] = plan.box3[k] / ncell[k] if plan.periodic3[k] else cell[k] * 2.0
    return lo, cell, ncell


def _particle_sums(plan: _Plan, pos: np.ndarray, q: np.ndarray, moments: bool):
    q = np.ascontiguousarray(q, dtype=np.float64)
    npt = plan.points3.shape[0]
    if plan.nres == 0:
        out = np.broadcast_to(plan.norm * q.sum(axis=0), (npt, q.shape[1])).copy()
        return out, None, None
    if pos.shape[0] == 0:
        return np.zeros((npt, q.shape[1])), np.zeros((npt, q.shape[1], 3)), np.zeros((npt, 3, 3))
    lo, cell, ncell = _cells(plan, pos, plan.cutoff)
    out, m1, m2 = K.particle_sums(plan.kid, plan.width, plan.cutoff, plan.norm, np.ascontiguousarray(pos), q,
                                  plan.points3, lo, cell, ncell, plan.periodic3, plan.box3, moments)
    return out, (m1 if moments else None), (m2 if moments else None)


def _contact_sums(plan: _Plan, start: np.ndarray, seg: np.ndarray, g: np.ndarray) -> np.ndarray:
    g = np.ascontiguousarray(g, dtype=np.float64)
    npt = plan.points3.shape[0]
    if plan.nres == 0:
        return np.broadcast_to(plan.norm * g.sum(axis=0), (npt, g.shape[1])).copy()
    if start.shape[0] == 0:
        return np.zeros((npt, g.shape[1]))
    smax = float(np.sqrt(np.einsum("ia,ia->i", seg, seg)).max())
    lo, cell, ncell = _cells(plan, start + 0.5 * seg, plan.cutoff + 0.5 * smax)
    return K.contact_sums(plan.kid, plan.width, plan.cutoff, plan.norm, np.ascontiguousarray(start),
                          np.ascontiguousarray(seg), g, plan.points3, lo, cell, ncell, plan.periodic3, plan.box3)


def _segments(plan: _Plan, x: np.ndarray, ij: np.ndarray, branch: np.ndarray):
    """Segment starts (particle i) and vectors (to x_i − branch) in resolved coordinates, and the
    local basis at the segment midpoints."""
    xi = x[ij[:, 0]]
    start = _resolved(plan, xi)
    if plan.cyl:
        seg = _resolved(plan, xi - branch, fold=False) - _resolved(plan, xi, fold=False)
    else:
        seg = np.zeros_like(start)
        for k, a in enumerate(plan.dims):
            seg[:, k] = -branch[:, a]
    return start, seg, _basis(plan, xi - 0.5 * branch)


def _per_particle_contacts(frame: Frame, plan: _Plan):
    """(C_p (N,), Σ_c n_c ⊗ n_c (N, 6) in local components) over pair and wall contacts."""
    n = frame.n
    c = frame.contacts
    ij, b = c["ij"], c["branch"]
    nrm = np.linalg.norm(b, axis=1)
    ok = nrm > 0
    u = np.zeros_like(b)
    u[ok] = b[ok] / nrm[ok, None]
    pair = c["kind"] == 0
    count = np.bincount(ij[:, 0], minlength=n).astype(np.float64) + np.bincount(ij[pair, 1], minlength=n)
    fab = np.zeros((n, 6))
    R = _basis(plan, frame.x)
    for col, (a, bb) in enumerate(_SYM):
        w = u[:, a] * u[:, bb]
        fab[:, col] = np.bincount(ij[:, 0], weights=w, minlength=n) + \
            np.bincount(ij[pair, 1], weights=w[pair], minlength=n)
    if R is not None:   # rotate each particle's fabric into its local basis: R F Rᵀ
        F = np.einsum("nab,nbc,ndc->nad", R, _from6(fab), R)
        fab = np.stack([F[:, i, j] for i, j in _SYM], axis=1)
    return count, fab


def _frame_sums(frame: Frame, plan: _Plan, groups: set) -> dict:
    """The kernel sums one frame contributes (keys by group; see :func:`_derive`)."""
    x = frame.x
    pos = _resolved(plan, x)
    R = _basis(plan, x)
    blocks = {"base": [np.ones(frame.n), frame.mass if frame.mass is not None else np.zeros(frame.n),
                       frame.volume if frame.radius is not None else np.zeros(frame.n)]}
    if groups & {"mom", "mvv"}:
        vl = _rot(R, frame.v)
        blocks["mom"] = [frame.mass[:, None] * vl]
        if "mvv" in groups:
            blocks["mvv"] = [frame.mass[:, None] * _sym6(vl, vl)]
    if "spin" in groups:
        wl = _rot(R, frame.omega)
        blocks["spin"] = [frame.inertia[:, None] * wl, frame.volume[:, None] * wl]
    if "fabric" in groups:
        cnt, fab = _per_particle_contacts(frame, plan)
        blocks["fabric"] = [frame.volume * cnt, frame.volume[:, None] * fab]
    cols, slices, k = [], {}, 0
    for name, parts in blocks.items():
        arrs = [p[:, None] if p.ndim == 1 else p for p in parts]
        w = sum(a.shape[1] for a in arrs)
        slices[name] = slice(k, k + w)
        k += w
        cols.extend(arrs)
    out, _, _ = _particle_sums(plan, pos, np.concatenate(cols, axis=1), moments=False)
    S = {name: out[:, sl] for name, sl in slices.items()}
    if "lsv" in groups:
        vl = _rot(R, frame.v)
        q = np.concatenate([frame.mass[:, None], frame.mass[:, None] * vl], axis=1)
        s0, m1, m2 = _particle_sums(plan, pos, q, moments=True)
        S["lsv_s"] = s0                      # Σ m φ, Σ m v φ
        S["lsv_m1"] = m1.reshape(m1.shape[0], -1)   # Σ m φ d, Σ m v d φ
        S["lsv_m2"] = m2.reshape(m2.shape[0], -1)   # Σ m φ d d
    if groups & {"sigc", "sigw", "lsc"}:
        c = frame.contacts
        pair = c["kind"] == 0
        for key, sel in (("sigc", pair), ("sigw", ~pair)):
            if key not in groups:
                continue
            start, seg, Rc = _segments(plan, x, c["ij"][sel], c["branch"][sel])
            g = _outer9(_rot(Rc, c["force"][sel]), _rot(Rc, c["branch"][sel]))
            S[key] = _contact_sums(plan, start, seg, g)
        if "lsc" in groups:
            ij = c["ij"][pair]
            b = c["branch"][pair]
            start, seg, Rc = _segments(plan, x, ij, b)
            dv = _rot(Rc, frame.v[ij[:, 0]] - frame.v[ij[:, 1]])
            bl = _rot(Rc, b)
            S["lsc"] = _contact_sums(plan, start, seg, np.concatenate([_outer9(dv, bl), _sym6(bl, bl)], axis=1))
    if plan.cyl:   # the angle average: divide by the circumference 2πr of the field point
        with np.errstate(divide="ignore"):
            f = np.where(plan.r_points > 0, 1.0 / (2.0 * np.pi * plan.r_points), np.nan)
        S = {k: v * f[:, None] for k, v in S.items()}
    return S


def _strain_sums(ref: Frame, cur: Frame, plan: _Plan) -> np.ndarray:
    """Σ ψ Δu ⊗ l (9) and Σ ψ l ⊗ l (6) over the pair contacts of ``ref``, with the partners'
    displacements Δu = u_i − u_j from ``ref`` to ``cur`` (matched by id; minimum image on
    periodic axes), at the field points of ``plan``."""
    c = ref.contacts
    pair = c["kind"] == 0
    ij, b = c["ij"][pair], c["branch"][pair]
    index = {int(k): i for i, k in enumerate(cur.ids)}
    try:
        where = np.array([index[int(k)] for k in ref.ids], dtype=np.int64)
    except KeyError as exc:
        raise ValueError(f"field 'strain': particle id {exc} of {ref.source} is missing in {cur.source}") from None
    u = cur.x[where] - ref.x
    L = ref.upper - ref.lower
    for a in range(3):
        if ref.periodic[a]:
            u[:, a] -= L[a] * np.round(u[:, a] / L[a])
    start, seg, Rc = _segments(plan, ref.x, ij, b)
    du = _rot(Rc, u[ij[:, 0]] - u[ij[:, 1]])
    bl = _rot(Rc, b)
    s = _contact_sums(plan, start, seg, np.concatenate([_outer9(du, bl), _sym6(bl, bl)], axis=1))
    if plan.cyl:
        s = s / (2.0 * np.pi * np.where(plan.r_points > 0, plan.r_points, np.nan))[:, None]
    return s
