"""Exchange between particles and continuum fields on a dolfinx mesh.

Particle → continuum (:func:`cg_to_functions`, :func:`error_norms`): the coarse-grained fields of
:mod:`coupling.cg` (the kernel evaluated at the degrees of freedom of a P1 or DG0 space: the mesh
vertices or the cell midpoints) written into Functions, so that particle and continuum fields are
compared on one mesh, with L2 and max norms per field.

Continuum → particles (:func:`sample_at_particles`, :func:`particles_from_continuum`,
:func:`drive_walls`): FE fields evaluated at particle positions (parallel-safe point evaluation,
:func:`continuum.fields.eval_at_points`); a particle start drawn from a continuum state (positions from ν,
velocities Maxwellian around u with temperature T); wall velocities taken from the FE velocity at
the wall.

Continuum fields are the kinetic theory's (validation case 24): volume fraction ν [-], velocity
u [L/T], granular temperature T **per unit mass** [L²/T²], T = ⟨|v − u|²⟩/D. The particle side's
T of the same definition is tr σ^k/(D ρ) (``coupling.cg``'s ``temperature`` field is the energy
m⟨v'²⟩/D; divide by m for equal masses).

Coordinates. A mesh of geometric dimension g describes g of the particle box's axes, ``axes``
(default ``"xyz"[:g]``): mesh coordinate k is the particle coordinate along ``axes[k]``. A 1D mesh
on [0, H] with ``axes="z"`` holds z-profiles of a box that is averaged over x and y.

The FE side goes through the public :mod:`continuum.fields` (meshes, spaces, Functions as numpy,
point evaluation, integrals): this module calls no dolfinx, UFL or PETSc itself, but needs
FEniCSx installed; :mod:`dem` and :mod:`coupling.cg` do not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from continuum import fields as _fields
from coupling.cg import coarse_grain_points, frame_from_arrays

#: Continuum field names and what they are made of on the particle side.
PARTICLE_FIELDS = {
    "nu": "volume fraction ν = Σ V_i φ [-]",
    "rho": "mass density ρ = Σ m_i φ [M/L^3]",
    "u_x": "velocity V_x = Σ m_i v_i,x φ / ρ [L/T]",
    "u_y": "velocity V_y [L/T]",
    "u_z": "velocity V_z [L/T]",
    "T": "granular temperature per unit mass tr σ^k/(D ρ) [L^2/T^2]",
}

_AXIS = {"x": 0, "y": 1, "z": 2}


def mesh_axes(mesh, axes: Optional[Sequence[str]] = None) -> tuple:
    """The particle axes of the mesh coordinates (validated)."""
    g = _fields.geometric_dimension(mesh)
    ax = tuple("xyz"[:g]) if axes is None else tuple(axes)
    if len(ax) != g or any(a not in _AXIS for a in ax) or len(set(ax)) != len(ax):
        raise ValueError(f"axes = {axes!r}: need {g} distinct names from x, y, z (one per mesh coordinate)")
    return ax


def _to_particle(mesh_pts: np.ndarray, ax: tuple) -> np.ndarray:
    return np.asarray(mesh_pts)[:, : len(ax)]


def _to_mesh(x: np.ndarray, ax: tuple) -> np.ndarray:
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    return np.stack([x[:, _AXIS[a]] for a in ax], axis=1) if x.size else np.zeros((0, len(ax)))


# ------------------------------------------------------------------------------------------------
# particles → continuum
# ------------------------------------------------------------------------------------------------

def cg_at_points(inputs, mesh_points, axes, fields=("nu", "u_x", "T"), kernel: str = "gaussian",
                 width: Optional[float] = None) -> dict:
    """The continuum fields ``fields`` (names of :data:`PARTICLE_FIELDS`) of the particle data
    ``inputs`` (anything :func:`coupling.cg.coarse_grain` takes) at mesh points (P, len(axes)),
    time-averaged over the inputs: {name: (P,) array}."""
    fields = list(fields)
    for f in fields:
        if f not in PARTICLE_FIELDS:
            raise ValueError(f"field {f!r} unknown; allowed: {', '.join(PARTICLE_FIELDS)}")
    need = set()
    if "nu" in fields:
        need.add("volume_fraction")
    if "rho" in fields:
        need.add("density")
    if any(f.startswith("u_") for f in fields):
        need.add("velocity")
    if "T" in fields:
        need |= {"kinetic_stress", "density"}
    pts = np.atleast_2d(np.asarray(mesh_points, dtype=np.float64))[:, : len(axes)]
    res = coarse_grain_points(inputs, sorted(need), pts, tuple(axes), kernel=kernel, width=width)
    out = {}
    for f in fields:
        if f == "nu":
            out[f] = res["volume_fraction"]
        elif f == "rho":
            out[f] = res["density"]
        elif f.startswith("u_"):
            out[f] = res["velocity"][:, _AXIS[f[2]]]
        else:
            sk = res["kinetic_stress"]
            dim = _dimension_of(inputs)
            tr = sum(sk[:, a, a] for a in range(dim))
            with np.errstate(invalid="ignore", divide="ignore"):
                out[f] = np.where(res["density"] > 0, tr / (dim * res["density"]), np.nan)
    return out


def _dimension_of(inputs) -> int:
    fr = inputs[0] if isinstance(inputs, (list, tuple)) else inputs
    return int(getattr(fr, "dimension", None) or getattr(getattr(fr, "scene", None), "dimension", 3))


def cg_to_functions(inputs, V, fields=("nu", "u_x", "T"), kernel: str = "gaussian",
                    width: Optional[float] = None, axes: Optional[Sequence[str]] = None) -> dict:
    """Coarse-grained fields of the particle data evaluated at the degrees of freedom of the
    scalar space V (P1: vertices, DG0: cell midpoints) as Functions {name: Function}.

    NaN (no particle within reach: velocity and T undefined) is an error naming the field."""
    if _fields.block_size(V) != 1:
        raise ValueError(f"V has block size {_fields.block_size(V)}: pass a scalar space (one Function per component)")
    ax = mesh_axes(_fields.mesh_of(V), axes)
    xyz = _fields.dof_coordinates(V)
    vals = cg_at_points(inputs, _to_particle(xyz, ax), ax, fields, kernel, width)
    out = {}
    for name, v in vals.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ValueError(f"field {name!r} is undefined at {bad.size} degrees of freedom (first at "
                             f"{xyz[bad[0], :len(ax)]}): no particle within the kernel's reach "
                             f"(width {width}); widen the kernel or restrict the mesh")
        out[name] = _fields.function(V, v, name=name)
    return out


def error_norms(particle, continuum, region: Optional[Mapping[int, tuple]] = None) -> dict:
    """Differences between two Functions of one mesh (or a Function and a UFL expression):

        L2 = (∫_Ω' (a − b)² dx)^½,  L2_rel = L2 / (∫_Ω' b² dx)^½,
        max = max over the DOFs of |a − b| in Ω',  max_rel = max / max |b|

    Ω' the whole mesh or the box ``region`` = {mesh coordinate index: (lo, hi)} (e.g. the bulk
    {0: (3, 7)} of a 1D profile). ``max`` needs a and b on the same space."""
    a, b = particle, continuum
    mesh = _fields.mesh_of(a)
    l2 = math.sqrt(max(_fields.integrate((a - b) ** 2, mesh, region=region), 0.0))
    nb = math.sqrt(max(_fields.integrate(b ** 2, mesh, region=region), 0.0))
    out = {"L2": l2, "L2_rel": l2 / nb if nb > 0 else math.inf}
    if _fields.same_space(a, b):
        from mpi4py import MPI
        V = _fields.space_of(a)
        xyz = _fields.dof_coordinates(V)
        n_own = _fields.num_owned_nodes(V)
        keep = np.ones(n_own, dtype=bool)
        for k, (lo, hi) in (region or {}).items():
            keep &= (xyz[:n_own, k] >= lo) & (xyz[:n_own, k] <= hi)
        va, vb = _fields.owned_values(a), _fields.owned_values(b)
        da = np.abs(va - vb)[keep]
        mb = np.abs(vb)[keep]
        mx = mesh.comm.allreduce(float(da.max()) if da.size else 0.0, op=MPI.MAX)
        mbx = mesh.comm.allreduce(float(mb.max()) if mb.size else 0.0, op=MPI.MAX)
        out["max"] = mx
        out["max_rel"] = mx / mbx if mbx > 0 else math.inf
    return out


# ------------------------------------------------------------------------------------------------
# continuum → particles
# ------------------------------------------------------------------------------------------------

def sample_at_particles(f, x, axes: Optional[Sequence[str]] = None, replicated: bool = True,
                        periodic_box: Optional[tuple] = None) -> np.ndarray:
    """Values (N,) (or (N, value_size)) of the FE field f at particle positions x (N, 3) [L].

    Parallel-safe: collective over the mesh's communicator. ``replicated`` (default): every rank
    passes the same particles; ``False``: each rank passes its own. ``periodic_box`` =
    (lower, upper, periodic) folds positions into the box along periodic axes first. NaN for
    particles outside the mesh."""
    ax = mesh_axes(_fields.mesh_of(f), axes)
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    if periodic_box is not None:
        x = _fold(x, *periodic_box)
    vals = _fields.eval_at_points(f, _to_mesh(x, ax), replicated=replicated)
    return vals[:, 0] if vals.shape[1] == 1 else vals


def _fold(x, lower, upper, periodic):
    x = np.array(x, dtype=np.float64, copy=True)
    for a, per in enumerate(periodic):
        if per and a < x.shape[1]:
            L = upper[a] - lower[a]
            x[:, a] = lower[a] + np.mod(x[:, a] - lower[a], L)
    return x


@dataclass
class ParticleStart:
    """A particle population drawn from a continuum state: positions x (N, D) [L], velocities
    v (N, D) [L/T], equal diameters d [L], in the box (lower, upper, periodic)."""
    x: np.ndarray
    v: np.ndarray
    diameter: float
    lower: tuple
    upper: tuple
    periodic: tuple
    seed: int
    expected_counts: np.ndarray      # ∫_bin ν dV / V_p per bin (before rounding)
    bin_edges: dict                  # resolved particle axis -> bin edges

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def write_csv(self, path) -> Path:
        """The scene format's particle file (id, x, y[, z], vx, vy[, vz], diameter), atomically."""
        from dem.io import atomic_write_text
        dim = self.x.shape[1]
        ax = "xyz"[:dim]
        cols = ["id"] + list(ax) + ["v" + a for a in ax] + ["diameter"]
        lines = [f"# drawn from a continuum state by coupling.exchange.particles_from_continuum, seed {self.seed}",
                 ",".join(cols)]
        for k in range(self.n):
            row = [str(k + 1)] + [repr(float(c)) for c in self.x[k]] + [repr(float(c)) for c in self.v[k]]
            lines.append(",".join(row + [repr(float(self.diameter))]))
        atomic_write_text(path, "\n".join(lines) + "\n")
        return Path(path)


def _component_functions(u, dim) -> list:
    """u as one entry per particle axis (Function or None = 0): dict {'x': f, ...} or sequence."""
    if u is None:
        return [None] * dim
    if isinstance(u, Mapping):
        for k in u:
            if k not in "xyz"[:dim]:
                raise ValueError(f"velocity component {k!r}: allowed {', '.join('xyz'[:dim])}")
        return [u.get(a) for a in "xyz"[:dim]]
    u = list(u)
    if len(u) != dim:
        raise ValueError(f"velocity has {len(u)} components, the particles {dim}")
    return u


def particles_from_continuum(nu, u, T, lower, upper, periodic, diameter: float = 1.0, seed: int = 1,
                             axes: Optional[Sequence[str]] = None, bin_width: Optional[float] = None,
                             nu_max: float = 0.3, max_trials: int = 400) -> ParticleStart:
    """Draw particles (spheres of one ``diameter``; 3D) from a continuum state (ν, u, T): FE
    Functions on a mesh whose coordinates are the particle ``axes``. u: {axis: Function} (missing
    components 0) or a sequence of 3; T: per unit mass [L²/T²].

    Positions: the box is cut into bins of ``bin_width`` (default d) along the resolved axes
    (whole box along the averaged ones); bin k receives N_k = ⌊λ_k⌋ or ⌊λ_k⌋ + 1 particles with
    P(+1) = λ_k − ⌊λ_k⌋, λ_k = ∫_bin ν dV / V_p (Gauss quadrature, 4 points per resolved axis),
    so E[N_k] = λ_k exactly. Within the bin, trials are uniform (centres at least d/2 from the box
    faces of non-periodic axes), accepted with probability ν(x)/max ν and if they overlap no
    particle placed before (random sequential addition, the trials of all bins in one random
    order). Velocities: v = u(x) + √T(x) ξ, ξ standard
    normal per component. u, T and ν are evaluated at the trial positions by FE point evaluation
    (collective: call on every rank; the same seed gives the same particles on every rank).

    One seed: ``SeedSequence(seed).spawn(3)`` → counts, positions, velocities.
    Refused: ν above ``nu_max`` (RSA does not reach dense packings) or below 0, T < 0."""
    from scipy.special import roots_legendre
    mesh = _fields.mesh_of(nu)
    ax = mesh_axes(mesh, axes)
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    periodic = tuple(bool(p) for p in periodic)
    dim = len(lower)
    if dim != 3:
        raise ValueError(f"particles_from_continuum draws spheres: a 3D box is needed (got {dim} axes)")
    if not (diameter > 0):
        raise ValueError(f"diameter = {diameter!r} must be > 0")
    a = 0.5 * diameter
    vp = math.pi * diameter ** 3 / 6.0
    bw = diameter if bin_width is None else float(bin_width)
    if not (bw > 0):
        raise ValueError(f"bin_width = {bin_width!r} must be > 0")
    rng_count, rng_pos, rng_vel = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    res = [_AXIS[c] for c in ax]
    edges = {}
    for k in range(3):
        if k in res:
            nb = max(1, int(round((upper[k] - lower[k]) / bw)))
            edges["xyz"[k]] = np.linspace(lower[k], upper[k], nb + 1)
        else:
            edges["xyz"[k]] = np.array([lower[k], upper[k]])
    shape = tuple(len(edges[c]) - 1 for c in "xyz")
    # λ_k by tensor Gauss quadrature over each bin, ν evaluated on the mesh
    gq, gw = roots_legendre(4)
    qpts, qwts, qbin = [], [], []
    grids = []
    for k, c in enumerate("xyz"):
        e = edges[c]
        if k in res:
            mid, half = 0.5 * (e[1:] + e[:-1]), 0.5 * (e[1:] - e[:-1])
            grids.append((mid[:, None] + half[:, None] * gq[None, :], half[:, None] * gw[None, :]))
        else:
            grids.append((np.full((1, 1), 0.5 * (e[0] + e[1])), np.full((1, 1), e[1] - e[0])))
    for idx in np.ndindex(shape):
        pts = np.stack(np.meshgrid(*[grids[k][0][idx[k]] for k in range(3)], indexing="ij"), -1).reshape(-1, 3)
        wts = np.prod(np.stack(np.meshgrid(*[grids[k][1][idx[k]] for k in range(3)], indexing="ij"), -1), -1).ravel()
        qpts.append(pts)
        qwts.append(wts)
        qbin.append(np.full(len(wts), np.ravel_multi_index(idx, shape)))
    qpts = np.concatenate(qpts)
    qwts = np.concatenate(qwts)
    qbin = np.concatenate(qbin)
    nu_q = sample_at_particles(nu, qpts, ax)
    _check_range(nu_q, "nu", 0.0, nu_max, qpts)
    lam = np.bincount(qbin, weights=qwts * nu_q, minlength=int(np.prod(shape))) / vp
    counts = np.floor(lam).astype(np.int64)
    counts += (rng_count.random(lam.size) < lam - counts).astype(np.int64)
    # placement bins: centres inside the bin ∩ the reachable region
    lo_ok = np.array([lower[k] if periodic[k] else lower[k] + a for k in range(3)])
    hi_ok = np.array([upper[k] if periodic[k] else upper[k] - a for k in range(3)])
    box = _Hash(lower, upper, periodic, diameter)
    placed = []
    nbins = int(np.prod(shape))
    need = counts.copy()
    trials = np.zeros(nbins, dtype=np.int64)
    numax = np.zeros(nbins)
    np.maximum.at(numax, qbin, nu_q)
    while need.sum() > 0:
        active = np.flatnonzero(need > 0)
        over = active[trials[active] > max_trials * np.maximum(counts[active], 1)]
        if over.size:
            k = over[0]
            idx = np.unravel_index(k, shape)
            raise ValueError(f"particles_from_continuum: bin {idx} (volume fraction {lam[k] * vp / _bin_volume(edges, idx):.3f}) "
                             f"could not take {counts[k]} particles of diameter {diameter} in "
                             f"{trials[k]} trials; allowed ν ≤ about {nu_max} (random sequential addition)")
        cand, cbin = [], []
        for k in active:
            idx = np.unravel_index(k, shape)
            m = int(4 * need[k] + 8)
            lo = np.array([max(edges[c][idx[j]], lo_ok[j]) for j, c in enumerate("xyz")])
            hi = np.array([min(edges[c][idx[j] + 1], hi_ok[j]) for j, c in enumerate("xyz")])
            if np.any(hi <= lo):
                raise ValueError(f"bin {idx} lies within d/2 of a wall but should hold {counts[k]} particles; "
                                 f"use bin_width ≥ d (got {bw})")
            cand.append(lo + (hi - lo) * rng_pos.random((m, 3)))
            cbin.append(np.full(m, k))
        cand = np.concatenate(cand)
        cbin = np.concatenate(cbin)
        nu_c = sample_at_particles(nu, cand, ax)
        _check_range(nu_c, "nu", 0.0, nu_max, cand)
        accept_u = rng_pos.random(len(cand))
        bound = 1.1 * np.maximum(numax[cbin], nu_c)
        np.maximum.at(numax, cbin, nu_c)
        # trials of all bins in one random order: filling bin after bin would push each bin's
        # particles away from the bins filled before it (a net shift of the profile)
        for p in rng_pos.permutation(len(cand)):
            k = cbin[p]
            if need[k] == 0:
                continue
            trials[k] += 1
            if bound[p] <= 0 or accept_u[p] * bound[p] > nu_c[p]:
                continue
            if box.overlaps(cand[p]):
                continue
            box.add(cand[p])
            placed.append(cand[p])
            need[k] -= 1
    x = np.array(placed).reshape(-1, 3)
    comps = _component_functions(u, 3)
    v = np.zeros_like(x)
    for j, f in enumerate(comps):
        if f is not None:
            v[:, j] = sample_at_particles(f, x, ax)
    Tx = sample_at_particles(T, x, ax)
    _check_range(Tx, "T", 0.0, math.inf, x)
    v += np.sqrt(Tx)[:, None] * rng_vel.standard_normal(x.shape)
    return ParticleStart(x=x, v=v, diameter=float(diameter), lower=tuple(lower), upper=tuple(upper),
                         periodic=periodic, seed=int(seed), expected_counts=lam.reshape(shape),
                         bin_edges=edges)


def _bin_volume(edges, idx):
    return float(np.prod([edges[c][idx[j] + 1] - edges[c][idx[j]] for j, c in enumerate("xyz")]))


def _check_range(vals, name, lo, hi, pts):
    bad = np.flatnonzero(~np.isfinite(vals) | (vals < lo) | (vals > hi))
    if bad.size:
        k = bad[0]
        what = "outside the mesh" if not np.isfinite(vals[k]) else f"{name} = {vals[k]:.6g}"
        raise ValueError(f"{name} at {pts[k]}: {what}; allowed {lo} ≤ {name} ≤ {hi} on the mesh")


class _Hash:
    """Cells of edge ≥ d for overlap checks of equal spheres (periodic minimum images)."""

    def __init__(self, lower, upper, periodic, d):
        self.lower = np.asarray(lower, float)
        self.L = np.asarray(upper, float) - self.lower
        self.per = np.asarray(periodic, bool)
        self.nc = np.maximum(1, np.floor(self.L / d).astype(int))
        self.cs = self.L / self.nc
        self.d2 = d * d
        self.cells: dict = {}

    def _cell(self, p):
        c = np.floor((p - self.lower) / self.cs).astype(int)
        return tuple(np.clip(c, 0, self.nc - 1))

    def overlaps(self, p) -> bool:
        c = self._cell(p)
        for off in np.ndindex(3, 3, 3):
            q = [c[k] + off[k] - 1 for k in range(3)]
            ok = True
            for k in range(3):
                if self.per[k]:
                    q[k] %= self.nc[k]
                elif not 0 <= q[k] < self.nc[k]:
                    ok = False
            if not ok:
                continue
            for o in self.cells.get(tuple(q), ()):
                dx = p - o
                dx = np.where(self.per, dx - self.L * np.round(dx / self.L), dx)
                if dx @ dx < self.d2:
                    return True
        return False

    def add(self, p):
        self.cells.setdefault(self._cell(p), []).append(np.array(p))


def frame_from_start(start: ParticleStart, density: float):
    """The start as a :class:`coupling.cg.Frame` (mass = density · V_p)."""
    vp = math.pi * start.diameter ** 3 / 6.0
    return frame_from_arrays(start.x, start.lower, start.upper, start.periodic, radius=0.5 * start.diameter,
                             mass=density * vp, v=start.v, dimension=3)


def wall_velocity(u, point, normal, axes: Optional[Sequence[str]] = None) -> list:
    """The tangential part of the FE velocity u ({axis: Function} or 3 Functions) at a wall's
    point [L/T]: u(p) − (u(p)·n̂) n̂ (a plane wall moves within its plane; a normal velocity would
    move the wall). Collective."""
    comps = _component_functions(u, 3)
    p = np.asarray(point, dtype=np.float64).reshape(1, 3)
    vel = np.zeros(3)
    for j, f in enumerate(comps):
        if f is not None:
            vel[j] = sample_at_particles(f, p, axes)[0]
            if not np.isfinite(vel[j]):
                raise ValueError(f"wall point {list(point)} lies outside the mesh of the velocity component {'xyz'[j]}")
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    return list(vel - (vel @ n) * n)


def drive_walls(scene: dict, u, axes: Optional[Sequence[str]] = None, walls: Optional[Sequence[int]] = None) -> dict:
    """A copy of the scene dict with each wall's (or only ``walls``') ``velocity`` set from the
    FE velocity u at its point (:func:`wall_velocity`)."""
    import copy
    out = copy.deepcopy(scene)
    ws = out.get("walls", [])
    for k in (range(len(ws)) if walls is None else walls):
        if not 0 <= k < len(ws):
            raise ValueError(f"walls[{k}]: the scene has {len(ws)} walls")
        ws[k]["velocity"] = [float(c) for c in wall_velocity(u, ws[k]["point"], ws[k]["normal"], axes)]
    return out
