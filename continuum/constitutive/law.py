"""The anisotropic hypoplastic-style law of Magnanimo & Luding (Granular Matter 13 (2011) 225) at one
material point, in the incremental form of the bi-axial box's eigen-system; the 3D counterpart after
Kumar, Luding & Magnanimo (Acta Mech. 225 (2014) 2319). Pure NumPy: no FEniCSx here.

Conventions (used by every function of this package, the FEM material and the calibration)
------------------------------------------------------------------------------------------
Compression is positive (strains and stresses). All quantities are in the box's eigen-system:
principal strains e1, e2 (, e3) and principal stresses σ1, σ2 (, σ3) along the box's axes,
direction 1 the loaded (axial) one.

2D (plane):
    ε_v = e1 + e2            γ = e1 − e2
    p   = (σ1 + σ2)/2        τ = (σ1 − σ2)/2
    inverse: e1, e2 = (ε_v ± γ)/2;  σ1, σ2 = p ± τ.
    Isotropic linear elasticity σ = λ tr(ε) 1 + 2μ ε gives p = (λ + μ) ε_v and τ = μ γ, so
    2B = K₂ = λ + μ (the 2D bulk modulus, p = K₂ ε_v) and 2G = μ (the shear modulus).

3D (axisymmetric about direction 1; lateral e2 = e3, σ2 = σ3):
    ε_v = e1 + e2 + e3       γ = e1 − (e2 + e3)/2      (= e1 − e2 when e2 = e3)
    p   = (σ1 + σ2 + σ3)/3   τ = (σ1 − (σ2 + σ3)/2)/2  (= (σ1 − σ2)/2 when σ2 = σ3)
    inverse (axisymmetric): e1 = ε_v/3 + 2γ/3, e2 = e3 = ε_v/3 − γ/3;
                            σ1 = p + 4τ/3,     σ2 = σ3 = p − 2τ/3.
    Isotropic linear elasticity gives p = K ε_v and τ = μ γ, so 3B = K = λ + 2μ/3 (the bulk
    modulus) and 2G = μ (the shear modulus).

In both, B and G are moduli in the stress unit of the input (Pa, or DEM units); strains are
dimensionless; A (the anisotropy modulus) has the stress unit too; β_A is dimensionless (per unit
of γ); s = τ/p and s_max are dimensionless.

The law (one increment, explicit: the moduli, S and A of the state at its start)
--------------------------------------------------------------------------------
    S  = 1 − s/s_max,  s = τ/p                (s_max carries the sign of dγ)
    dp = d·B dε_v + A S dγ                    (d = 2 in 2D, 3 in 3D)
    dτ = A dε_v + 2G S dγ
    dA = β_A (A_max − A) |dγ|                 (A_max carries the sign of dγ)
Optionally B = B₀ (p/p_ref)^n_B and G = G₀ (p/p_ref)^n_G (n = 0: constant moduli, the default).
For a fixed sign of dγ the increment is linear in (dε_v, dγ): ``tangent`` gives the 2×2 matrix.
s is τ/p for p > 0, 0 where p = τ = 0 (an unloaded start) and NaN otherwise (no tension): a path
that reaches p ≤ 0 under shear yields NaN, which the driver reports.

The stress-ratio form of the papers' fits, ∂s/∂γ = β_s (s_max − s) (s_max with the sign of dγ), is
``stress_ratio_increment``; under isobaric shear the S form follows it with the rate
β_s = (2G − A²/(d·B)) / (p s_max) (``isobaric_beta_s``): with dp = 0, dε_v = −A S dγ/(d·B), so
dτ = (2G − A²/(d·B)) S dγ and ds = dτ/p = β_s (s_max − s) dγ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

__all__ = ["Params", "State", "invariants", "stress_invariants", "principal_stress",
           "principal_strain", "stress_ratio", "moduli", "tangent", "increment",
           "stress_ratio_increment", "stress_ratio_exact", "isobaric_beta_s", "initial_state",
           "PARAM_KEYS", "check_dim"]

#: the fitted parameters, in the order of params.toml
PARAM_KEYS = ("B", "G", "A0", "A_max", "beta_A", "s_max")


def _num(x) -> str:
    """A number as plain text for a message (``2.0``, never ``np.float64(2.0)``)."""
    try:
        return repr(float(x))
    except (TypeError, ValueError):
        return repr(x)


def check_dim(dim) -> int:
    """The dimension as an int, or a ValueError naming it and the allowed values."""
    if isinstance(dim, bool) or dim not in (2, 3):
        raise ValueError(f"dim = {dim!r}: allowed 2 or 3")
    return int(dim)


@dataclass(frozen=True)
class Params:
    """The law's parameters (stress unit of the input for B, G, A0, A_max, p_ref).

    B, G      moduli at p_ref (> 0); d·B is the bulk modulus, 2G the shear modulus (module docstring)
    A0        the initial anisotropy modulus (any finite value)
    A_max     its critical-state magnitude (≥ 0; the limit is sign(dγ)·A_max)
    beta_A    the rate of A in γ (≥ 0)
    s_max     the critical-state stress ratio magnitude (> 0; the limit is sign(dγ)·s_max)
    n_B, n_G  power-law exponents of B and G in p (B = B₀ (p/p_ref)^n_B), in [0, 2]; 0 = constant
    p_ref     the reference pressure of the power laws (> 0)
    """
    B: float
    G: float
    A0: float = 0.0
    A_max: float = 0.0
    beta_A: float = 0.0
    s_max: float = 1.0
    n_B: float = 0.0
    n_G: float = 0.0
    p_ref: float = 1.0

    _RANGES = {  # key: (low, low open, high, high open)
        "B": (0.0, True, math.inf, True),
        "G": (0.0, True, math.inf, True),
        "A0": (-math.inf, True, math.inf, True),
        "A_max": (0.0, False, math.inf, True),
        "beta_A": (0.0, False, math.inf, True),
        "s_max": (0.0, True, math.inf, True),
        "n_B": (0.0, False, 2.0, False),
        "n_G": (0.0, False, 2.0, False),
        "p_ref": (0.0, True, math.inf, True),
    }

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"Params: {f.name} = {v!r}: must be a number")
            lo, lo_open, hi, hi_open = self._RANGES[f.name]
            v = float(v)
            ok = (math.isfinite(v) and (v > lo if lo_open else v >= lo)
                  and (v < hi if hi_open else v <= hi))
            if not ok:
                rng = (f"{'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}")
                raise ValueError(f"Params: {f.name} = {_num(v)} outside the allowed range {rng}")
            object.__setattr__(self, f.name, v)

    def check_stable(self, dim) -> "Params":
        """Raise unless the elastic tangent at S = 1 is positive definite for |A| ≤ max(|A0|, A_max):
        A² < d·B · 2G (at p_ref; with power-law moduli the bound moves with p). Returns self."""
        d = check_dim(dim)
        a = max(abs(self.A0), self.A_max)
        bound = math.sqrt(d * self.B * 2.0 * self.G)
        if not a < bound:
            key, val = ("A_max", self.A_max) if self.A_max >= abs(self.A0) else ("A0", self.A0)
            raise ValueError(f"Params: {key} = {_num(val)}: |A| must stay below sqrt({d}·B·2G) = "
                             f"{_num(bound)} for a stable (positive-definite) tangent in {d}D")
        return self

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self, **kw) -> "Params":
        d = self.as_dict()
        d.update(kw)
        return Params(**d)


class State(NamedTuple):
    """The state of a material point: strains, stresses and the anisotropy modulus. Each field a
    float or an array (every function here works elementwise, e.g. on quadrature points)."""
    eps_v: float
    gamma: float
    p: float
    tau: float
    A: float

    @property
    def s(self):
        return stress_ratio(self.p, self.tau)


def initial_state(params: Params, p0=0.0, tau0=0.0, eps_v0=0.0, gamma0=0.0) -> State:
    """The starting state: given stresses and strains, A = A0."""
    return State(eps_v0, gamma0, p0, tau0, params.A0)


# --- the map between principal values and invariants -------------------------------------------

def invariants(principal_strains, dim):
    """(ε_v, γ) from principal strains, shape (..., dim), compression positive."""
    d = check_dim(dim)
    e = np.asarray(principal_strains, dtype=float)
    if e.shape[-1:] != (d,):
        raise ValueError(f"principal_strains: last axis of length {e.shape[-1:] or 0}; need {d} in {d}D")
    if d == 2:
        return e[..., 0] + e[..., 1], e[..., 0] - e[..., 1]
    return e[..., 0] + e[..., 1] + e[..., 2], e[..., 0] - 0.5 * (e[..., 1] + e[..., 2])


def stress_invariants(principal_stresses, dim):
    """(p, τ) from principal stresses, shape (..., dim), compression positive."""
    d = check_dim(dim)
    s = np.asarray(principal_stresses, dtype=float)
    if s.shape[-1:] != (d,):
        raise ValueError(f"principal_stresses: last axis of length {s.shape[-1:] or 0}; need {d} in {d}D")
    if d == 2:
        return 0.5 * (s[..., 0] + s[..., 1]), 0.5 * (s[..., 0] - s[..., 1])
    return (s[..., 0] + s[..., 1] + s[..., 2]) / 3.0, 0.5 * (s[..., 0] - 0.5 * (s[..., 1] + s[..., 2]))


def principal_stress(p, tau, dim):
    """Principal stresses, shape (..., dim), from (p, τ): 2D p ± τ; 3D (p + 4τ/3, p − 2τ/3, p − 2τ/3)."""
    d = check_dim(dim)
    p, tau = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(tau, dtype=float))
    if d == 2:
        return np.stack([p + tau, p - tau], axis=-1)
    return np.stack([p + 4.0 * tau / 3.0, p - 2.0 * tau / 3.0, p - 2.0 * tau / 3.0], axis=-1)


def principal_strain(eps_v, gamma, dim):
    """Principal strains, shape (..., dim), from (ε_v, γ): 2D (ε_v ± γ)/2; 3D axisymmetric."""
    d = check_dim(dim)
    ev, g = np.broadcast_arrays(np.asarray(eps_v, dtype=float), np.asarray(gamma, dtype=float))
    if d == 2:
        return np.stack([0.5 * (ev + g), 0.5 * (ev - g)], axis=-1)
    return np.stack([ev / 3.0 + 2.0 * g / 3.0, ev / 3.0 - g / 3.0, ev / 3.0 - g / 3.0], axis=-1)


# --- the law ------------------------------------------------------------------------------------

def stress_ratio(p, tau):
    """s = τ/p for p > 0; 0 where p = τ = 0; NaN elsewhere (tension or shear without pressure)."""
    p = np.asarray(p, dtype=float)
    tau = np.asarray(tau, dtype=float)
    pos = p > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(pos, tau / np.where(pos, p, 1.0), np.where((p == 0.0) & (tau == 0.0), 0.0, np.nan))
    return s if s.ndim else float(s)


def moduli(p, params: Params):
    """(B, G) at pressure p: B₀ (p/p_ref)^n_B, G₀ (p/p_ref)^n_G (constants when n = 0).
    With n > 0 and p < 0 the result is NaN (a power law holds in compression only)."""
    if params.n_B == 0.0 and params.n_G == 0.0:
        return params.B, params.G
    x = np.asarray(p, dtype=float) / params.p_ref
    with np.errstate(invalid="ignore"):
        xs = np.where(x >= 0.0, x, np.nan)
        B = params.B * xs ** params.n_B if params.n_B else params.B + 0.0 * xs
        G = params.G * xs ** params.n_G if params.n_G else params.G + 0.0 * xs
    return B, G


def _signed(d_gamma):
    """sign(dγ) with sign(0) = +1 (the S dγ and |dγ| terms vanish there anyway)."""
    return np.where(np.asarray(d_gamma, dtype=float) < 0.0, -1.0, 1.0)


def tangent(state: State, params: Params, dim, sign=1.0):
    """The matrix M, shape (..., 2, 2), with (dp, dτ) = M (dε_v, dγ) for dγ of the given sign:
    M = [[d·B, A S], [A, 2G S]], S = 1 − s/(sign·s_max)."""
    d = check_dim(dim)
    B, G = moduli(state.p, params)
    S = 1.0 - stress_ratio(state.p, state.tau) / (np.sign(sign) * params.s_max)
    A = np.asarray(state.A, dtype=float)
    B, G, S, A = np.broadcast_arrays(np.asarray(B, float), np.asarray(G, float), np.asarray(S, float), A)
    M = np.empty(A.shape + (2, 2))
    M[..., 0, 0] = d * B
    M[..., 0, 1] = A * S
    M[..., 1, 0] = A
    M[..., 1, 1] = 2.0 * G * S
    return M


def increment(state: State, d_eps_v, d_gamma, params: Params, dim) -> State:
    """The state after one strain increment (dε_v, dγ), explicit in the start state:
    dp = d·B dε_v + A S dγ, dτ = A dε_v + 2G S dγ, dA = β_A (A_max − A)|dγ|, with s_max and A_max
    signed as dγ. Works elementwise on arrays."""
    d = check_dim(dim)
    dev = np.asarray(d_eps_v, dtype=float)
    dg = np.asarray(d_gamma, dtype=float)
    sgn = _signed(dg)
    B, G = moduli(state.p, params)
    S = 1.0 - stress_ratio(state.p, state.tau) / (sgn * params.s_max)
    A = state.A
    dp = d * B * dev + A * S * dg
    dtau = A * dev + 2.0 * G * S * dg
    dA = params.beta_A * (sgn * params.A_max - A) * np.abs(dg)
    out = State(state.eps_v + dev, state.gamma + dg, state.p + dp, state.tau + dtau, A + dA)
    if all(np.ndim(v) == 0 for v in out):
        return State(*(float(v) for v in out))
    return out


# --- the stress-ratio form ----------------------------------------------------------------------

def stress_ratio_increment(s, d_gamma, beta_s, s_max):
    """The papers' fit form, one explicit step: ds = β_s (sign(dγ)·s_max − s) |dγ|."""
    dg = np.asarray(d_gamma, dtype=float)
    return beta_s * (_signed(dg) * s_max - s) * np.abs(dg)


def stress_ratio_exact(gamma, s0, beta_s, s_max):
    """The exact solution of ∂s/∂γ = β_s (s_max − s) for monotonic γ ≥ 0 from s(0) = s0:
    s = s_max − (s_max − s0) exp(−β_s γ)."""
    return s_max - (s_max - s0) * np.exp(-beta_s * np.asarray(gamma, dtype=float))


def isobaric_beta_s(p, A, params: Params, dim):
    """The rate β_s = (2G − A²/(d·B)) / (p s_max) with which the S form drives s to s_max under
    isobaric shear (dp = 0), at pressure p and anisotropy A (module docstring)."""
    d = check_dim(dim)
    B, G = moduli(p, params)
    return (2.0 * G - np.asarray(A, dtype=float) ** 2 / (d * B)) / (np.asarray(p, dtype=float) * params.s_max)
