"""Fields — MercuryCG's third choice: each coarse-grained field is one function over the shared
particle and contact sums (:mod:`coupling.cg.sums`).

A field function takes a :class:`FieldContext` — the sums of the frames, already averaged in
time, at every field point (``f.sums[group]``, (P, k) arrays), the plan (``f.plan``: dimension,
grid, coordinates) and the other fields (``f.field(name)``, computed once) — and returns its values
at the P field points: (P,) scalars, (P, 3) vectors, (P, 3, 3) tensors. It is registered with
:func:`cg_field`, which states its tensor kind, units, what it needs from the data (checked
before anything is summed, with an error naming the missing columns), the sum groups it reads and
the fields it builds on::

    @cg_field("scalar", "-", needs=("radius", "contacts"), sums=("fabric",), uses=("volume_fraction",))
    def coordination(f):
        \"\"\"C = Σ_p V_p C_p φ / ν: contacts per particle (walls included).\"\"\"
        return _divide(f.sums["fabric"][:, 0], f.field("volume_fraction"))

That is all a new field takes: the CLI, :func:`coupling.cg.coarse_grain`, the CSV/HDF5 writers and
the plots pick it up from :data:`FIELDS`. Fields are derived from time-averaged *sums* (V̄ = ⟨j⟩/⟨ρ⟩,
σ^k = ⟨Σ m v ⊗ v φ⟩ − ⟨ρ⟩ V̄ ⊗ V̄), so the averaged fields satisfy the averaged balances.

The definitions, units and sources of every field are in docs/cg.md (*Definitions*). Stress is
compression-positive (:data:`SIGN_CONVENTION`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from .frame import _QUANTITY_COLUMNS
from .grid import _Plan
from .sums import SUM_GROUPS, _from6

__all__ = ["FIELDS", "SIGN_CONVENTION", "FieldContext", "FieldSpec", "cg_field"]

SIGN_CONVENTION = "compression-positive"
#: tensor kinds: scalar (P,), vector (P, 3), sym (P, 3, 3) symmetric (6 stored components),
#: tensor (P, 3, 3) general (9)
KINDS = ("scalar", "vector", "sym", "tensor")


@dataclass(frozen=True)
class FieldSpec:
    """A registered field: ``compute(FieldContext) -> array`` and what it is and needs."""
    name: str
    kind: str
    units: str
    needs: tuple
    sums: frozenset
    uses: tuple
    compute: Callable


#: field name -> its FieldSpec, in registration order (the order of ``fields="all"``)
REGISTRY: dict[str, FieldSpec] = {}
#: field name -> (tensor kind, units, what it needs from the data): the public table
FIELDS: dict[str, tuple] = {}


def cg_field(kind: str, units: str, needs: Sequence[str] = (), sums: Sequence[str] = (),
             uses: Sequence[str] = (), name: Optional[str] = None):
    """Register the decorated function as the field ``name`` (default: the function's name).

    kind : one of :data:`KINDS`; units : e.g. "M/L^3" (L length, M mass, T time);
    needs : data the field requires (mass, velocity, omega, radius, contacts, wall_contacts);
    sums : sum groups it reads from ``f.sums`` (:data:`coupling.cg.sums.SUM_GROUPS`);
    uses : fields it reads with ``f.field(name)`` (registered before it).
    """
    def register(fn):
        nm = name or fn.__name__
        if nm in REGISTRY:
            raise ValueError(f"field {nm!r} is registered already")
        if kind not in KINDS:
            raise ValueError(f"field {nm!r}: kind = {kind!r}; allowed: {', '.join(KINDS)}")
        bad = [q for q in needs if q not in _QUANTITY_COLUMNS]
        if bad:
            raise ValueError(f"field {nm!r}: needs {bad} unknown; allowed: {', '.join(_QUANTITY_COLUMNS)}")
        bad = [g for g in sums if g not in SUM_GROUPS]
        if bad:
            raise ValueError(f"field {nm!r}: sums {bad} unknown; allowed: {', '.join(SUM_GROUPS)}")
        bad = [u for u in uses if u not in REGISTRY]
        if bad:
            raise ValueError(f"field {nm!r}: uses {bad}, which are not registered (register them first)")
        REGISTRY[nm] = FieldSpec(nm, kind, units, tuple(needs), frozenset(sums), tuple(uses), fn)
        FIELDS[nm] = (kind, units, tuple(needs))
        return fn
    return register


def field_closure(name: str) -> set:
    """The field and every field it builds on (transitively)."""
    out, todo = set(), [name]
    while todo:
        nm = todo.pop()
        if nm not in out:
            out.add(nm)
            todo.extend(REGISTRY[nm].uses)
    return out


def field_sums(name: str) -> set:
    """The sum groups a field needs, its own and those of the fields it builds on."""
    return set().union(*(REGISTRY[nm].sums for nm in field_closure(name)))


class FieldContext:
    """What a field function gets: the time-averaged sums ``sums`` {group: (P, k)}, the ``plan``,
    the strain sums (two frames) when asked for, and the other fields through :meth:`field`."""

    def __init__(self, sums: dict, plan: _Plan, strain_sums: Optional[np.ndarray] = None):
        self.sums = sums
        self.plan = plan
        self.strain_sums = strain_sums
        self._done: dict = {}

    @property
    def dimension(self) -> int:
        return self.plan.dimension

    def field(self, name: str) -> np.ndarray:
        """The field ``name`` at the field points (computed once per context)."""
        if name not in self._done:
            self._done[name] = REGISTRY[name].compute(self)
        return self._done[name]


def _derive(S: dict, plan: _Plan, names: Sequence[str], strain_sums: Optional[np.ndarray]) -> dict:
    """Fields (P, ...) from the (time-averaged) sums."""
    f = FieldContext(S, plan, strain_sums)
    return {name: f.field(name) for name in names}


# ================================================================================================
# helpers
# ================================================================================================
def _divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0, a / np.where(b != 0, b, 1.0), np.nan)


def _lstsq_gradient(num: np.ndarray, den: np.ndarray, nd: int) -> np.ndarray:
    """L = num · den⁻¹ for num (P, 3, 3) and symmetric den (P, 3, 3), solved in the first ``nd``
    coordinates (the others give zero columns); NaN where den is singular."""
    P = num.shape[0]
    out = np.full((P, 3, 3), np.nan)
    if nd == 0:
        return out
    A = den[:, :nd, :nd]
    B = num[:, :, :nd]
    ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    if ok.any():
        cond = np.full(P, np.inf)
        cond[ok] = np.linalg.cond(A[ok])
        ok &= cond < 1e12
    sol = np.zeros((P, 3, 3))
    if ok.any():
        # L A = B  ⇔  A Lᵀ = Bᵀ (A symmetric)
        sol[ok, :, :nd] = np.transpose(np.linalg.solve(A[ok], np.transpose(B[ok], (0, 2, 1))), (0, 2, 1))
    out[ok] = sol[ok]
    return out


def _cylindrical_gradient(L: np.ndarray, vbar: np.ndarray, plan: _Plan) -> np.ndarray:
    """Physical components of ∇v in (r, θ, z) from the fitted ∂/∂r (column 0) and ∂/∂z (column 1)
    of (v_r, v_θ, v_z) and the fitted velocity ``vbar`` at the field point, for an axisymmetric
    field: L_rθ = −v_θ/r and L_θθ = v_r/r (the metric terms), L_zθ = 0."""
    out = np.zeros_like(L)
    r = plan.r_points
    out[:, :, 0] = L[:, :, 0]
    if "z" in plan.grid.names:
        out[:, :, 2] = L[:, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out[:, 0, 1] = -vbar[:, 1] / r
        out[:, 1, 1] = vbar[:, 0] / r
    return out


def _sym(L: np.ndarray) -> np.ndarray:
    return 0.5 * (L + np.transpose(L, (0, 2, 1)))


def _contact_gradient(src: np.ndarray, f: FieldContext) -> np.ndarray:
    """(Σ ψ Δw ⊗ l)(Σ ψ l ⊗ l)⁻¹ from the 9 + 6 columns of a contact least-squares sum."""
    return _lstsq_gradient(src[:, :9].reshape(-1, 3, 3), _from6(src[:, 9:15]), f.dimension)


# ================================================================================================
# the fields (registration order = the order of fields="all" and of docs/cg.md)
# ================================================================================================
@cg_field("scalar", "1/L^3", sums=("base",))
def number_density(f):
    """n = Σ_i φ(r − r_i)."""
    return f.sums["base"][:, 0]


@cg_field("scalar", "M/L^3", needs=("mass",), sums=("base",))
def density(f):
    """ρ = Σ_i m_i φ(r − r_i)."""
    return f.sums["base"][:, 1]


@cg_field("scalar", "-", needs=("radius",), sums=("base",))
def volume_fraction(f):
    """ν = Σ_i V_i φ(r − r_i), V_i = 4/3 π a_i³ (2D: π a_i²)."""
    return f.sums["base"][:, 2]


@cg_field("vector", "M/(L^2 T)", needs=("mass", "velocity"), sums=("mom",))
def momentum(f):
    """j = Σ_i m_i v_i φ(r − r_i)."""
    return f.sums["mom"]


@cg_field("vector", "L/T", needs=("mass", "velocity"), sums=("mom",), uses=("density",))
def velocity(f):
    """V = j/ρ (NaN where ρ = 0)."""
    return _divide(f.sums["mom"], f.field("density")[:, None])


@cg_field("sym", "M/(L T^2)", needs=("mass", "velocity"), sums=("mvv",), uses=("velocity",))
def kinetic_stress(f):
    """σ^k = Σ_i m_i v_i ⊗ v_i φ − ρ V ⊗ V (V = 0 where ρ = 0)."""
    V = f.field("velocity")
    Vs = np.where(np.isfinite(V), V, 0.0)
    return _from6(f.sums["mvv"]) - f.field("density")[:, None, None] * Vs[:, :, None] * Vs[:, None, :]


@cg_field("tensor", "M/(L T^2)", needs=("contacts",), sums=("sigc",))
def contact_stress(f):
    """σ^c = Σ_(pairs i<j) f_ij ⊗ r_ij ∫_0^1 φ(r − r_i + s r_ij) ds."""
    return f.sums["sigc"].reshape(-1, 3, 3)


@cg_field("tensor", "M/(L T^2)", needs=("wall_contacts",), sums=("sigw",))
def wall_stress(f):
    """σ^w = Σ_(i, wall k) f_ik ⊗ b_ik ∫_0^1 φ(r − r_i + s b_ik) ds, b_ik = r_i − c_ik."""
    return f.sums["sigw"].reshape(-1, 3, 3)


@cg_field("tensor", "M/(L T^2)", needs=("mass", "velocity", "contacts"),
          uses=("kinetic_stress", "contact_stress", "wall_stress"))
def stress(f):
    """σ = σ^k + σ^c + σ^w (inputs without wall contacts — LAMMPS dumps — sum σ^w = 0)."""
    return f.field("kinetic_stress") + f.field("contact_stress") + f.field("wall_stress")


@cg_field("sym", "-", needs=("radius", "contacts"), sums=("fabric",))
def fabric(f):
    """F = Σ_p V_p φ(r − r_p) Σ_(c∈p) n_c ⊗ n_c."""
    return _from6(f.sums["fabric"][:, 1:7])


@cg_field("scalar", "-", needs=("radius", "contacts"), sums=("fabric",), uses=("volume_fraction",))
def coordination(f):
    """C = Σ_p V_p C_p φ / ν: contacts per particle (walls included)."""
    return _divide(f.sums["fabric"][:, 0], f.field("volume_fraction"))


@cg_field("scalar", "M L^2/T^2", needs=("mass", "velocity"), uses=("kinetic_stress", "number_density"))
def temperature(f):
    """T = tr σ^k / (D n) = m⟨v'²⟩/D [energy]."""
    return _divide(np.trace(f.field("kinetic_stress"), axis1=1, axis2=2), f.dimension * f.field("number_density"))


@cg_field("vector", "M/(L T)", needs=("mass", "radius", "omega"), sums=("spin",))
def spin_density(f):
    """s = Σ_i I_i ω_i φ, I_i = q m_i a_i² (q = 2/5 spheres, 1/2 disks)."""
    return f.sums["spin"][:, 0:3]


@cg_field("vector", "1/T", needs=("radius", "omega"), sums=("spin",), uses=("volume_fraction",))
def eigen_rotation(f):
    """Ω = Σ_i V_i ω_i φ / ν: the particles' own mean rotation."""
    return _divide(f.sums["spin"][:, 3:6], f.field("volume_fraction")[:, None])


@cg_field("tensor", "1/T", needs=("mass", "velocity"), sums=("lsv",))
def velocity_gradient(f):
    """L = C_vd C_dd⁻¹: kernel-weighted least squares of v_i = V + L d_i (weights m_i φ_i,
    d_i = r_i − r) over the resolved axes (Lätzel, Luding & Herrmann, Granular Matter 2 (2000)
    123); cylindrical grids add the metric terms (:func:`_cylindrical_gradient`)."""
    S, plan = f.sums, f.plan
    s, m1, m2 = S["lsv_s"], S["lsv_m1"].reshape(-1, 4, 3), S["lsv_m2"].reshape(-1, 3, 3)
    s0 = s[:, 0]
    dbar = _divide(m1[:, 0, :], s0[:, None])
    vbar = _divide(s[:, 1:4], s0[:, None])
    cdd = _divide(m2, s0[:, None, None]) - dbar[:, :, None] * dbar[:, None, :]
    cvd = _divide(m1[:, 1:4, :], s0[:, None, None]) - vbar[:, :, None] * dbar[:, None, :]
    L = _lstsq_gradient(cvd, cdd, plan.nres)
    if plan.cyl:   # the fitted velocity at the field point (d = 0): v̄ − L d̄
        v0 = vbar - np.einsum("pab,pb->pa", np.where(np.isfinite(L), L, 0.0), dbar)
        return _cylindrical_gradient(L, v0, plan)
    Lp = np.zeros_like(L)   # column k of the fit is the resolved axis dims[k]
    for k, a in enumerate(plan.dims):
        Lp[:, :, a] = L[:, :, k]
    Lp[~np.all(np.isfinite(L), axis=(1, 2))] = np.nan
    return Lp


@cg_field("tensor", "1/T", needs=("velocity", "contacts"), sums=("lsc",))
def contact_velocity_gradient(f):
    """L_c = (Σ_c ψ_c Δv_c ⊗ l_c)(Σ_c ψ_c l_c ⊗ l_c)⁻¹, Δv_c = v_i − v_j, l_c = r_ij."""
    return _contact_gradient(f.sums["lsc"], f)


@cg_field("sym", "1/T", needs=("velocity", "contacts"), sums=("lsc",))
def strain_rate(f):
    """sym L_c."""
    return _sym(_contact_gradient(f.sums["lsc"], f))


@cg_field("sym", "-", needs=("contacts",))
def strain(f):
    """E = sym[(Σ_c ψ_c Δu_c ⊗ l_c)(Σ_c ψ_c l_c ⊗ l_c)⁻¹], Δu_c between the first snapshot and the
    last (two frames: ``f.strain_sums``, from :func:`coupling.cg.sums._strain_sums`)."""
    return _sym(_contact_gradient(f.strain_sums, f))
