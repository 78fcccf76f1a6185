"""The split-bottom ring cell, DEM against FEniCSx (docs/shearcell.md; issue #18 "Comparison and demo").

The chain: the DEM cells' run folders (one per filling height, written by
:func:`coupling.splitbottom.run_split_bottom`) → the μ(I) parameters fitted on the shear band's
coarse-grained points (:func:`band_mask`, :func:`fit_mu_I`) → the non-local amplitude A fitted on
ONE filling height (:func:`fit_amplitude`: 1D minimisation of the surface ω misfit) → for every
height the local and non-local continuum solves on the DEM's geometry
(:func:`continuum.rheology.problems.split_bottom`) → erf fits of the surface and depth-resolved
ω(r)/Ω of the three → ``shear_band.csv``, the (r, z) fields as CSV (and XDMF), the PNGs
(:func:`compare_cells`). :func:`cross_check` is the issue's pass/fail check of a model's surface
profile against the DEM's (L2 within 10 %, R_c within 2 d); :func:`step_model` and
:func:`line_model` are the null models that must fail it.

A run folder (the interface with coupling.splitbottom):

* ``fields.csv``: ``#`` lines, then a header ``r, z, omega_over_Omega, nu, p, tau, mu, shear_rate,
  I`` (more columns may follow), one row per point of a regular (r, z) grid, r fastest;
* ``cell.toml``: ``H`` (measured surface height), ``H_target, r_inner, r_split, r_outer, d, Omega,
  rho_p, gravity, phi_bulk, n_free, n_fixed, steps, dt, steady_time, wall_seconds,
  particle_steps_per_second``;
* ``surface.csv`` (``r, omega_over_Omega``) and ``fit.toml`` (``R_c, W, fit_rms``).

:func:`write_continuum_cell` writes a continuum solution in that format: the comparison is
checked on such folders, whose parameters are known (tests/test_shearcell.py).

Units: the scene's (any consistent set); lengths in the scene's length unit, ω/Ω [-], p and τ
[stress], |γ̇| [1/time], μ, I, ν [-].
"""
from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
from scipy.integrate import trapezoid
from scipy.interpolate import RegularGridInterpolator
from scipy.optimize import least_squares, minimize_scalar

from continuum.rheology.laws import erf_profile, fenistein_centre, fit_erf, mu_of_I
from dem.io import atomic_write

try:                                        # Python >= 3.11
    import tomllib as _toml
except ImportError:                         # pragma: no cover
    import tomli as _toml                   # type: ignore

__all__ = ["FIELD_COLUMNS", "CELL_KEYS", "DemCell", "read_cell", "band_mask", "MuIFit", "fit_mu_I",
           "lithostatic_pressure", "dem_pressure", "solve_continuum", "AmplitudeFit", "fit_amplitude",
           "surface_l2", "model_surface", "CheckResult", "cross_check", "step_model", "line_model", "write_continuum_cell",
           "compare_cells", "SHEAR_BAND_COLUMNS", "RATE_TOL", "demo_shear_cell", "DEMO"]

FIELD_COLUMNS = ("r", "z", "omega_over_Omega", "nu", "p", "tau", "mu", "shear_rate", "I")
CELL_KEYS = ("H", "H_target", "r_inner", "r_split", "r_outer", "d", "Omega", "rho_p", "gravity", "phi_bulk",
             "n_free", "n_fixed", "steps", "dt", "steady_time", "wall_seconds", "particle_steps_per_second")
#: rate independence of a continuum prediction: max |Δ(ω/Ω)| of the surface profile at Ω/2 (case 27: 5 %)
RATE_TOL = 0.05
SHEAR_BAND_COLUMNS = ("H", "Rs", "d", "Rc_dem", "W_dem", "Rc_local", "W_local", "Rc_nonlocal", "W_nonlocal")


# --- reading a run folder ---------------------------------------------------------------------------
def _read_csv_columns(path: Path) -> dict:
    """{name: float array} of a CSV whose first non-# line is the header."""
    with open(path) as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise ValueError(f"{path}: needs a header line and at least one row (found {len(lines)} non-# lines)")
    names = [c.strip() for c in lines[0].split(",")]
    try:
        data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=float)
    except ValueError as exc:
        raise ValueError(f"{path}: a row is not numbers ({exc})") from None
    if data.ndim != 2 or data.shape[1] != len(names):
        raise ValueError(f"{path}: rows of {data.shape[1] if data.ndim == 2 else '?'} values under a header of "
                         f"{len(names)} names")
    return {n: data[:, k] for k, n in enumerate(names)}


@dataclass(eq=False)
class DemCell:
    """One run folder: ``cell`` (cell.toml as a dict), the grid ``r`` [nr], ``z`` [nz] and the
    fields {name: array [nz, nr]} (row k is z[k]), the surface profile ``r_surface``,
    ``omega_surface`` (its finite samples at least ``cg_width`` from the cylinders) and its erf
    fit ``R_c``, ``W``, ``fit_rms`` (fit.toml, top level or its ``[surface]`` table);
    ``surface_layer`` = (z_from, z_to) when the DEM's surface profile is a layer average (then
    the models' surface profiles are averaged over the same layer), None for z = H."""

    folder: Path
    cell: dict
    r: np.ndarray
    z: np.ndarray
    fields: dict
    r_surface: np.ndarray
    omega_surface: np.ndarray
    R_c: float
    W: float
    fit_rms: float
    surface_layer: Optional[tuple] = None

    def __getattr__(self, name):            # the cell.toml keys as attributes: cell.H, cell.d, ...
        c = self.__dict__.get("cell")
        if c is not None and name in c:
            return c[name]
        raise AttributeError(name)


def read_cell(folder) -> DemCell:
    """Read a split-bottom run folder (fields.csv, cell.toml, surface.csv, fit.toml; the format in
    this module's docstring). Refuses a missing file, column or key, and a grid that is not regular
    with r fastest, naming what is wrong."""
    folder = Path(folder)
    for f in ("fields.csv", "cell.toml", "surface.csv", "fit.toml"):
        if not (folder / f).is_file():
            raise FileNotFoundError(f"{folder}: no {f} (a split-bottom run folder holds fields.csv, cell.toml, "
                                    f"surface.csv, fit.toml)")
    with open(folder / "cell.toml", "rb") as fh:
        cell = _toml.load(fh)
    missing = [k for k in CELL_KEYS if k not in cell]
    if missing:
        raise ValueError(f"{folder / 'cell.toml'}: missing key(s) {', '.join(missing)}")
    for k in ("H", "r_split", "r_outer", "d", "Omega", "rho_p", "gravity", "phi_bulk"):
        v = float(cell[k])
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{folder / 'cell.toml'}: {k} = {cell[k]!r} outside the allowed range (0, inf)")
    if not (0.0 <= float(cell["r_inner"]) < float(cell["r_split"]) < float(cell["r_outer"])):
        raise ValueError(f"{folder / 'cell.toml'}: r_split = {cell['r_split']!r} outside the allowed range "
                         f"(r_inner, r_outer) = ({cell['r_inner']}, {cell['r_outer']})")
    cols = _read_csv_columns(folder / "fields.csv")
    missing = [c for c in FIELD_COLUMNS if c not in cols]
    if missing:
        raise ValueError(f"{folder / 'fields.csv'}: missing column(s) {', '.join(missing)}")
    r_all, z_all = cols["r"], cols["z"]
    r = np.unique(r_all)
    z = np.unique(z_all)
    nr, nz = r.size, z.size
    if nr * nz != r_all.size or not (np.allclose(r_all, np.tile(r, nz)) and np.allclose(z_all, np.repeat(z, nr))):
        raise ValueError(f"{folder / 'fields.csv'}: the points are not a regular (r, z) grid with r fastest "
                         f"({r_all.size} rows, {nr} distinct r, {nz} distinct z)")
    fields = {k: v.reshape(nz, nr) for k, v in cols.items() if k not in ("r", "z")}
    s = _read_csv_columns(folder / "surface.csv")
    for c in ("r", "omega_over_Omega"):
        if c not in s:
            raise ValueError(f"{folder / 'surface.csv'}: missing column {c}")
    with open(folder / "fit.toml", "rb") as fh:
        fit = _toml.load(fh)
    fit = fit.get("surface", fit)                  # coupling.splitbottom writes a [surface] table
    for k in ("R_c", "W", "fit_rms"):
        if k not in fit:
            raise ValueError(f"{folder / 'fit.toml'}: missing key {k} (top level or in [surface])")
    layer = (float(fit["z_from"]), float(fit["z_to"])) if "z_from" in fit and "z_to" in fit else None
    cell = {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v) for k, v in cell.items()}
    # the surface samples the checks use: finite, and (as the DEM's own fit) at least the CG width
    # from the cylinders, where the kernel reaches past the walls
    margin = float(cell.get("cg_width", 0.0))
    rs, ws = s["r"], s["omega_over_Omega"]
    ok = np.isfinite(ws) & (rs >= float(cell["r_inner"]) + margin - 1e-9) & (rs <= float(cell["r_outer"]) - margin + 1e-9)
    if ok.sum() < 4:
        raise ValueError(f"{folder / 'surface.csv'}: {int(ok.sum())} finite sample(s) at least {margin:g} from the "
                         f"cylinders; at least 4 are needed")
    return DemCell(folder, cell, r, z, fields, rs[ok], ws[ok], float(fit["R_c"]), float(fit["W"]),
                   float(fit["fit_rms"]), layer)


# --- the band and the μ(I) fit -----------------------------------------------------------------------
def band_mask(c: DemCell, *, rate_fraction=0.2, wall_gap=2.0, surface_gap=1.0) -> np.ndarray:
    """The shear band's points [nz, nr] (bool): at least ``wall_gap`` mean diameters from the
    cylinders and the bottom, at least ``surface_gap`` d below the surface z = H, p > 0, finite μ
    and I > 0, and |γ̇| ≥ ``rate_fraction`` × the largest |γ̇| among those points (the largest of
    the whole grid sits at the split, on the bottom, where the velocity jumps). A cell too shallow
    for the gaps has no band point (all False)."""
    if not (0.0 < rate_fraction < 1.0):
        raise ValueError(f"rate_fraction = {rate_fraction!r} outside the allowed range (0, 1)")
    for k, v in (("wall_gap", wall_gap), ("surface_gap", surface_gap)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{k} = {v!r} outside the allowed range [0, inf) (mean diameters)")
    d = c.d
    R, Z = np.meshgrid(c.r, c.z)
    f = c.fields
    geo = ((R - c.r_inner >= wall_gap * d) & (c.r_outer - R >= wall_gap * d) & (Z >= wall_gap * d)
           & (c.H - Z >= surface_gap * d) & (f["p"] > 0) & np.isfinite(f["mu"]) & (f["I"] > 0)
           & np.isfinite(f["I"]) & np.isfinite(f["shear_rate"]))
    if not geo.any():                   # a shallow cell: no point far enough from the walls (pooled fits use the others)
        return geo
    rate = np.where(geo, f["shear_rate"], -np.inf)
    return geo & (rate >= rate_fraction * rate.max())


@dataclass
class MuIFit:
    """μ(I) = μ_s + (μ_2 − μ_s)/(I_0/I + 1) fitted by least squares to the band's (I, μ), with
    standard deviations (``std``: {name: σ}, from s² (JᵀJ)⁻¹), and the linear local law of the
    non-local model μ = μ_s_lin + b I (``mu_s_lin``, ``b``, their std in ``std``) fitted to the same
    points; ``n`` points, ``rms`` residual of the μ(I) fit, the points ``I``, ``mu``, ``p``, ``nu``."""

    mu_s: float
    mu_2: float
    I_0: float
    mu_s_lin: float
    b: float
    std: dict
    n: int
    rms: float
    I: np.ndarray = field(repr=False, default=None)
    mu: np.ndarray = field(repr=False, default=None)
    p: np.ndarray = field(repr=False, default=None)
    nu: np.ndarray = field(repr=False, default=None)

    def as_dict(self):
        return {"mu_s": self.mu_s, "mu_2": self.mu_2, "I_0": self.I_0, "mu_s_lin": self.mu_s_lin, "b": self.b,
                **{f"{k}_std": v for k, v in self.std.items()}, "n": self.n, "rms": self.rms}


def _cov_std(J, res, names):
    n, m = J.shape
    s2 = float(res @ res) / max(n - m, 1)
    try:
        cov = np.linalg.inv(J.T @ J) * s2
        return {k: float(math.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(names)}
    except np.linalg.LinAlgError:
        return {k: math.inf for k in names}


def fit_mu_I(cells: Sequence[DemCell], masks: Optional[Sequence[np.ndarray]] = None, **mask_kw) -> MuIFit:
    """Fit μ(I) (μ_s, μ_2, I_0) and μ = μ_s + b I to the band points of one or more cells (masks:
    :func:`band_mask` of each unless given). Needs at least 5 points."""
    cells = list(cells)
    if masks is None:
        masks = [band_mask(c, **mask_kw) for c in cells]
    I = np.concatenate([c.fields["I"][m] for c, m in zip(cells, masks)])
    mu = np.concatenate([c.fields["mu"][m] for c, m in zip(cells, masks)])
    p = np.concatenate([c.fields["p"][m] for c, m in zip(cells, masks)])
    nu = np.concatenate([c.fields["nu"][m] for c, m in zip(cells, masks)])
    if I.size < 5:
        raise ValueError(f"fit_mu_I: {I.size} band point(s); at least 5 are needed (lower rate_fraction or the gaps)")
    # the linear law first: its intercept and slope start the μ(I) fit
    M = np.column_stack([np.ones_like(I), I])
    coef, *_ = np.linalg.lstsq(M, mu, rcond=None)
    std_lin = _cov_std(M, mu - M @ coef, ["mu_s_lin", "b"])
    mu_s0 = float(min(coef[0], mu.min()))
    I_0 = float(np.median(I))
    mu_20 = mu_s0 + max(float(coef[1]), 1e-3) * I_0 * 2.0
    # parameters (μ_s, μ_2 − μ_s, log I_0): the bounds μ_2 > μ_s, I_0 > 0 hold by construction
    def resid(q):
        return mu_of_I(I, q[0], q[0] + q[1], math.exp(q[2])) - mu

    # I_0 no lower than the band's smallest I: below the data nothing shows the lower plateau μ_s,
    # and a band whose μ is flat in I (quasi-static) would otherwise drive μ_s → 0, I_0 → 0 (a law
    # that jumps from 0 to μ_2 below the data: unphysical, and stiff for the continuum solve)
    lI0_min = math.log(max(float(I.min()), 1e-12))
    r = least_squares(resid, [mu_s0, mu_20 - mu_s0, max(math.log(I_0), lI0_min)],
                      bounds=([0.0, 1e-9, lI0_min], [np.inf, np.inf, 30.0]), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    mu_s, dmu, lI0 = r.x
    I_0 = math.exp(lI0)
    # the std in the natural parameters (μ_s, μ_2, I_0): Jacobian by the chain rule
    J = r.jac.copy()
    T = np.array([[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 1.0 / I_0]])   # ∂q/∂(μ_s, μ_2, I_0)
    std = _cov_std(J @ T, r.fun, ["mu_s", "mu_2", "I_0"])
    std.update(std_lin)
    return MuIFit(float(mu_s), float(mu_s + dmu), float(I_0), float(coef[0]), float(coef[1]), std, int(I.size),
                  float(np.sqrt(np.mean(r.fun ** 2))), I, mu, p, nu)


# --- pressure for the continuum -----------------------------------------------------------------------
def lithostatic_pressure(c: DemCell) -> Callable:
    """P = ρ_p φ_bulk g (H − z) [stress] (``pressure="lithostatic"``): a callable of numpy
    coordinates x (3, n)."""
    k = c.rho_p * c.phi_bulk * c.gravity
    H = c.H
    return lambda x: k * np.maximum(H - x[1], 0.0)


def dem_pressure(c: DemCell) -> Callable:
    """The DEM's coarse-grained p(r, z) (``pressure="dem"``, the default), bilinear on its grid,
    coordinates outside it clipped to its edge (the grid need not reach the walls), negative and
    missing (NaN) values set to 0."""
    f = RegularGridInterpolator((c.z, c.r), np.nan_to_num(np.maximum(c.fields["p"], 0.0), nan=0.0), method="linear")
    zlo, zhi, rlo, rhi = c.z[0], c.z[-1], c.r[0], c.r[-1]
    return lambda x: f(np.column_stack([np.clip(x[1], zlo, zhi), np.clip(x[0], rlo, rhi)]))


def _pressure(c: DemCell, pressure):
    if pressure == "lithostatic":
        return lithostatic_pressure(c)
    if pressure == "dem":
        return dem_pressure(c)
    raise ValueError(f"pressure = {pressure!r}: allowed 'lithostatic' (ρ_p φ_bulk g (H − z), the default) or 'dem' "
                     f"(the DEM's coarse-grained p)")


def solve_continuum(c: DemCell, model: str, *, mu: Optional[MuIFit] = None, params: Optional[dict] = None, A=None,
                    pressure="dem", cells_per_d=2.0, g_min=None):
    """The continuum split-bottom cell on the DEM's geometry (H measured, R_i, R_s, R_o, d, Ω, ρ_p,
    φ_bulk, g): ``model`` "local" (μ_s, μ_2, I_0) or "nonlocal" (μ_s, b, A), the parameters from
    ``mu`` (a :class:`MuIFit`: the non-local model takes its linear law μ_s_lin, b) or ``params``
    (a dict with those keys). Returns :class:`continuum.rheology.problems.SplitBottom`."""
    from continuum.rheology.problems import split_bottom
    if model not in ("local", "nonlocal"):
        raise ValueError(f"model = {model!r}: allowed 'local' or 'nonlocal'")
    if (mu is None) == (params is None):
        raise ValueError("solve_continuum: give mu (a MuIFit) or params (a dict), one of them")
    if params is None:
        params = (dict(mu_s=mu.mu_s, mu_2=mu.mu_2, I_0=mu.I_0) if model == "local"
                  else dict(mu_s=mu.mu_s_lin, b=mu.b))
    geo = dict(d=c.d, Omega=c.Omega, rho_s=c.rho_p, phi=c.phi_bulk, gravity=c.gravity, cells_per_d=cells_per_d,
               pressure=_pressure(c, pressure))
    if model == "local":
        return split_bottom(c.H, c.r_split, c.r_inner, c.r_outer, mu_s=params["mu_s"], mu_2=params["mu_2"],
                            I_0=params["I_0"], **geo)
    A = params.get("A") if A is None else A
    if A is None:
        raise ValueError("solve_continuum: the non-local model needs A")
    if not (params["b"] > 0 and params["mu_s"] > 0):
        raise ValueError(f"solve_continuum: the non-local local law needs mu_s > 0 and b > 0 (got mu_s = "
                         f"{params['mu_s']!r}, b = {params['b']!r})")
    # split_bottom's local start needs μ_2 > μ_s: the linear law's tangent μ(I) (μ_2 − μ_s = b I_0)
    return split_bottom(c.H, c.r_split, c.r_inner, c.r_outer, mu_s=params["mu_s"], mu_2=params["mu_s"] + params["b"],
                        I_0=1.0, b=params["b"], A=float(A), g_min=g_min, **geo)


# --- the check of a surface profile ------------------------------------------------------------------
def surface_l2(r_ref, omega_ref, omega_model) -> float:
    """‖ω_model − ω_ref‖₂ / ‖ω_ref‖₂ over the reference's surface samples (trapezoid rule in r)."""
    r_ref = np.asarray(r_ref, dtype=float)
    o = np.argsort(r_ref)
    r_ref, a, b = r_ref[o], np.asarray(omega_ref, float)[o], np.asarray(omega_model, float)[o]
    return float(math.sqrt(trapezoid((b - a) ** 2, r_ref) / trapezoid(a ** 2, r_ref)))


@dataclass
class CheckResult:
    """:func:`cross_check`'s verdict: ``l2`` (relative), ``dRc`` = |R_c − R_c,ref| [length], the
    tolerances, ``passed``."""

    l2: float
    dRc: float
    l2_tol: float
    rc_tol: float
    passed: bool


def cross_check(r_ref, omega_ref, Rc_ref, omega_model, d, *, l2_tol=0.10, rc_diameters=2.0) -> CheckResult:
    """The issue's check of a model's surface ω(r)/Ω against the DEM's: relative L2 difference
    ≤ ``l2_tol`` (10 %) and |R_c − R_c,ref| ≤ ``rc_diameters`` d (2 d), R_c of the model from the
    erf fit of its values at the reference's r."""
    Rc, _, _ = fit_erf(r_ref, omega_model)
    l2 = surface_l2(r_ref, omega_ref, omega_model)
    dRc = abs(Rc - Rc_ref)
    return CheckResult(l2, dRc, l2_tol, rc_diameters * d, bool(l2 <= l2_tol and dRc <= rc_diameters * d))


def step_model(r, R_c):
    """Null model: a band of zero width at R_c, ω/Ω = 0 inside, 1 outside (½ at R_c)."""
    r = np.asarray(r, dtype=float)
    return np.where(r > R_c, 1.0, np.where(r < R_c, 0.0, 0.5))


def line_model(r, omega_ref):
    """Null model: the least-squares straight line ω/Ω = a + b r through the reference profile
    (no localisation: shear spread across the cell)."""
    r = np.asarray(r, dtype=float)
    M = np.column_stack([np.ones_like(r), r])
    coef, *_ = np.linalg.lstsq(M, np.asarray(omega_ref, float), rcond=None)
    return M @ coef


def model_surface(cell: DemCell, sol) -> np.ndarray:
    """A continuum solution's surface ω(r)/Ω at the cell's surface samples: the mean over the node
    rows of the DEM's surface layer (``cell.surface_layer``; ν is uniform in the continuum) or
    the row z = H, linear in r between the nodes."""
    if cell.surface_layer is None:
        return np.interp(cell.r_surface, sol.r_surface, sol.omega_surface)
    r, z, u, _ = _grid_of(sol)
    lo, hi = cell.surface_layer
    rows = (z >= lo - 1e-9) & (z <= hi + 1e-9)
    if not rows.any():
        rows = np.abs(z - 0.5 * (lo + hi)) == np.abs(z - 0.5 * (lo + hi)).min()
    w = (u[rows] / (r[None, :] * sol.params["Omega"])).mean(axis=0)
    return np.interp(cell.r_surface, r, w)




# --- the amplitude A from one height ------------------------------------------------------------------
@dataclass
class AmplitudeFit:
    """A fitted on one height: ``A``, the misfit (relative surface L2) at it, every evaluation
    (``trials``: [(A, misfit)], sorted by A), ``std``: the change of A that raises the misfit by
    ``delta`` (default 0.01, a tenth of the cross-check's 10 %), from a parabola in misfit² through
    the trials nearest the minimum (inf if they show no curvature), ``seconds``, ``at_bound``:
    the minimum lies within 2 ``xatol`` (in ln A) of a bound of the search (the surface wants an A
    outside it: at the lower bound, a non-local model close to the local one)."""

    A: float
    misfit: float
    trials: list
    std: float
    seconds: float
    at_bound: bool = False


def fit_amplitude(c: DemCell, mu: Optional[MuIFit] = None, *, params: Optional[dict] = None, bounds=(0.05, 3.0),
                  xatol=0.02, pressure="dem", cells_per_d=2.0, delta=0.01) -> AmplitudeFit:
    """The non-local amplitude A minimising the relative L2 misfit of the continuum's surface
    ω(r)/Ω to the cell's (bounded Brent in log A, to ``xatol`` in log A)."""
    lo, hi = float(bounds[0]), float(bounds[1])
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"bounds = {bounds!r}: need 0 < low < high < inf")
    if (mu is None) == (params is None):
        raise ValueError("fit_amplitude: give mu (a MuIFit) or params (mu_s, b), one of them")
    prm = dict(mu_s=mu.mu_s_lin, b=mu.b) if params is None else dict(params)
    t0 = time.perf_counter()
    trials = []

    def misfit(la):
        try:
            sol = solve_continuum(c, "nonlocal", params=prm, A=math.exp(la), pressure=pressure,
                                  cells_per_d=cells_per_d)
        except RuntimeError:                 # a trial A whose solve does not converge: the worst misfit
            trials.append((math.exp(la), math.inf))
            return 1e3
        m = surface_l2(c.r_surface, c.omega_surface, model_surface(c, sol))
        trials.append((math.exp(la), m))
        return m

    res = minimize_scalar(misfit, bounds=(math.log(lo), math.log(hi)), method="bounded",
                          options={"xatol": xatol})
    A, m = math.exp(res.x), float(res.fun)
    tr = sorted(trials)
    # the A change that raises the misfit by `delta`: a parabola m² = c0 + c1 x + c2 x², x = A − A*,
    # through the (up to) 5 trials nearest A* in log A
    near = sorted((t for t in tr if math.isfinite(t[1])), key=lambda t: abs(math.log(t[0] / A)))[:5]
    std = math.inf
    if len(near) >= 3:
        x = np.array([a - A for a, _ in near])
        c2 = np.polyfit(x, np.array([v * v for _, v in near]), 2)[0]
        if c2 > 0:
            std = float(delta / math.sqrt(c2))
    at_bound = bool(min(abs(res.x - math.log(lo)), abs(res.x - math.log(hi))) <= 2.0 * xatol)
    return AmplitudeFit(A, m, tr, std, time.perf_counter() - t0, at_bound)


# --- a continuum solution as a run folder ---------------------------------------------------------------
def _fmt(v):
    if isinstance(v, str):
        return '"' + v.replace('"', "'") + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))


def _write_toml(path, d: dict):
    with atomic_write(path, "w") as fh:
        for k, v in d.items():
            if v is not None:
                fh.write(f"{k} = {_fmt(v)}\n")
    return path


def _write_table(path, cols: dict, comments: Sequence[str] = ()):
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float).ravel() for n in names])
    with atomic_write(path, "w") as fh:
        for c in comments:
            fh.write(f"# {c}\n")
        fh.write(",".join(names) + "\n")
        for row in data:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    return path


def _grid_of(sol):
    """(r [nr], z [nz], u [nz, nr], g or None) of a SplitBottom's nodal fields (a box mesh's nodes)."""
    scale = 1e-9 * max(1.0, float(np.max(np.abs(sol.r))), float(np.max(np.abs(sol.z))))
    kr, kz = np.round(sol.r / scale), np.round(sol.z / scale)        # round-off in the node coordinates
    o = np.lexsort((kr, kz))                           # z slowest, r fastest
    r, z = sol.r[o][: np.unique(kr).size], sol.z[o][:: np.unique(kr).size]
    if r.size * z.size != sol.r.size:
        raise ValueError(f"the continuum nodes are not a box grid ({sol.r.size} nodes, {r.size} r, {z.size} z)")
    u = sol.u[o].reshape(z.size, r.size)
    g = None if sol.g is None else sol.g[o].reshape(z.size, r.size)
    return r, z, u, g


def write_continuum_cell(folder, sol, *, phi=None, rho=None, gravity=None, note="") -> Path:
    """Write a continuum split-bottom solution (:class:`SplitBottom`) as a run folder in the DEM's
    format: fields on the mesh's node grid; |γ̇| = |(r ∂_r(u/r), ∂_z u)| by central differences;
    p lithostatic; μ = τ/p from the model's law (local: μ(I_λ) |γ̇|/√(|γ̇|² + λ²); non-local:
    |γ̇|/√(g² + g_min²)); I = |γ̇| d/√(p/ρ); ν = φ. cell.toml carries the solve's parameters too."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    P = sol.params
    phi = P["phi"] if phi is None else phi
    rho = P["rho_s"] if rho is None else rho
    gravity = P["gravity"] if gravity is None else gravity
    r, z, u, g = _grid_of(sol)
    R, Z = np.meshgrid(r, z)
    Om, d, H = P["Omega"], P["d"], P["H"]
    s_r = R * np.gradient(u / R, r, axis=1)
    s_z = np.gradient(u, z, axis=0)
    rate = np.sqrt(s_r ** 2 + s_z ** 2)
    p = rho * phi * gravity * np.maximum(H - Z, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        I = np.where(p > 0, rate * d / np.sqrt(p / rho), np.inf)
        if sol.model == "local":
            lam = P["lam"]
            rl = np.sqrt(rate ** 2 + lam ** 2)
            Il = np.where(p > 0, rl * d / np.sqrt(p / rho), np.inf)
            mu_l = np.where(np.isfinite(Il), mu_of_I(Il, P["mu_s"], P["mu_2"], P["I_0"]), P["mu_2"])
            mu = mu_l * rate / rl
        else:
            mu = rate / np.sqrt(g ** 2 + P["g_min"] ** 2)
    tau = mu * p
    cols = {"r": R, "z": Z, "omega_over_Omega": u / (R * Om), "nu": np.full_like(R, phi), "p": p, "tau": tau,
            "mu": mu, "shear_rate": rate, "I": I, "u_phi": u}
    _write_table(folder / "fields.csv", cols, [f"continuum split_bottom ({sol.model}) written as a run folder. {note}"])
    _write_table(folder / "surface.csv", {"r": sol.r_surface, "omega_over_Omega": sol.omega_surface})
    _write_toml(folder / "fit.toml", {"R_c": sol.R_c, "W": sol.W, "fit_rms": sol.fit_rms})
    cell = dict(H=H, H_target=H, r_inner=P["R_i"], r_split=P["R_s"], r_outer=P["R_o"], d=d, Omega=Om, rho_p=rho,
                gravity=gravity, phi_bulk=phi, n_free=0, n_fixed=0, steps=0, dt=0.0, steady_time=0.0,
                wall_seconds=sol.seconds, particle_steps_per_second=0.0, source=f"continuum {sol.model}",
                **{f"true_{k}": P[k] for k in ("mu_s", "mu_2", "I_0", "b", "A", "g_min", "cells_per_d")
                   if P.get(k) is not None})
    _write_toml(folder / "cell.toml", cell)
    return folder


# --- the comparison ------------------------------------------------------------------------------------
def _on_grid(sol, c: DemCell):
    """The continuum's ω/Ω on the DEM grid [nz, nr] (bilinear on the node grid, clipped to it)."""
    r, z, u, _ = _grid_of(sol)
    f = RegularGridInterpolator((z, r), u / (r[None, :] * sol.params["Omega"]))
    R, Z = np.meshgrid(np.clip(c.r, r[0], r[-1]), np.clip(c.z, z[0], z[-1]))
    return f(np.column_stack([Z.ravel(), R.ravel()])).reshape(Z.shape)


def _depth_fits(c: DemCell, grids: dict):
    """erf fits of ω(r)/Ω on each z row of the DEM grid below the surface (rows whose DEM profile
    spans 0.2 … 0.8): [(z, {model: (R_c, W, rms)})]."""
    out = []
    for k, zk in enumerate(c.z):
        if zk > c.H:
            continue
        prof = c.fields["omega_over_Omega"][k]
        if not (np.nanmin(prof) < 0.2 and np.nanmax(prof) > 0.8):
            continue
        row = {}
        for name, w in grids.items():
            ok = np.isfinite(w[k])
            try:
                row[name] = fit_erf(c.r[ok], w[k][ok])
            except (ValueError, RuntimeError):           # too few samples, or no convergence: recorded as nan
                row[name] = (math.nan, math.nan, math.nan)
        out.append((float(zk), row))
    return out


def _power_fit(x, y):
    """c, e of y = c x^e (least squares in logs)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0)
    if ok.sum() < 2:
        return math.nan, math.nan
    e, lc = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return math.exp(lc), e


def compare_cells(folders: Sequence, out, *, fit_height: Optional[int] = None, pressure="dem",
                  cells_per_d=2.0, mask_kw: Optional[dict] = None, A_bounds=(0.05, 3.0), plots=True,
                  rate_check=True, progress: Optional[Callable[[str], None]] = None) -> dict:
    """The comparison of docs/shearcell.md on run folders (one per filling height): μ(I) from the
    band points of all of them, A from ``fit_height`` (an index into the folders sorted by H;
    default the middle one), local and non-local continuum solves of every height, erf fits, the
    cross-check of each model against the DEM, and the files in ``out``. ``rate_check``: both
    models solved again at Ω/2 (the same parameters and p), their surface ω/Ω compared with the
    one at Ω (rate.csv: rate independence is max |Δω/Ω| < RATE_TOL). Returns a dict."""
    from .cg import write_grid_xdmf
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    cells = sorted((read_cell(f) for f in folders), key=lambda c: c.H)
    if len(cells) < 1:
        raise ValueError("compare_cells: no run folder given")
    _pressure(cells[0], pressure)                       # refuse a bad name before any compute
    k_fit = len(cells) // 2 if fit_height is None else int(fit_height)
    if not (0 <= k_fit < len(cells)):
        raise ValueError(f"fit_height = {fit_height!r} outside the allowed range [0, {len(cells) - 1}]")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mask_kw = dict(mask_kw or {})
    masks = [band_mask(c, **mask_kw) for c in cells]
    mu = fit_mu_I(cells, masks)
    say(f"mu(I) from {mu.n} band points: mu_s = {mu.mu_s:.4f} ± {mu.std['mu_s']:.2g}, mu_2 = {mu.mu_2:.4f} ± "
        f"{mu.std['mu_2']:.2g}, I_0 = {mu.I_0:.4g} ± {mu.std['I_0']:.2g}; b = {mu.b:.4g} ± {mu.std['b']:.2g}")
    amp = fit_amplitude(cells[k_fit], mu, bounds=A_bounds, pressure=pressure, cells_per_d=cells_per_d)
    say(f"A = {amp.A:.4g} from H = {cells[k_fit].H:.3g} (surface misfit {amp.misfit:.3f}, {len(amp.trials)} solves, "
        f"{amp.seconds:.0f} s)" + (f"; AT THE BOUND of the search {A_bounds}" if amp.at_bound else ""))
    rows, checks, sols, depth, rates = [], [], [], [], []
    (out / "fields").mkdir(exist_ok=True)
    solve_seconds = {"local": [], "nonlocal": []}
    failed = []
    for k_cell, c in enumerate(cells):
        try:
            loc = solve_continuum(c, "local", mu=mu, pressure=pressure, cells_per_d=cells_per_d)
            non = solve_continuum(c, "nonlocal", mu=mu, A=amp.A, pressure=pressure, cells_per_d=cells_per_d)
        except RuntimeError as exc:             # a solve that does not converge: this height is reported, left out
            say(f"H = {c.H:.3g}: a continuum solve did not converge ({exc}); this height is left out of "
                f"shear_band.csv, checks.csv and the plots (failed.csv)")
            failed.append(dict(H=c.H, error=str(exc)))
            continue
        solve_seconds["local"].append(loc.seconds)
        solve_seconds["nonlocal"].append(non.seconds)
        sols.append((c, loc, non))
        om_loc, om_non = model_surface(c, loc), model_surface(c, non)
        f_loc, f_non = fit_erf(c.r_surface, om_loc), fit_erf(c.r_surface, om_non)   # on the DEM's samples
        rows.append(dict(H=c.H, Rs=c.r_split, d=c.d, Rc_dem=c.R_c, W_dem=c.W, Rc_local=f_loc[0], W_local=f_loc[1],
                         Rc_nonlocal=f_non[0], W_nonlocal=f_non[1]))
        ck = {name: cross_check(c.r_surface, c.omega_surface, c.R_c, om, c.d) for name, om in
              (("local", om_loc), ("nonlocal", om_non),
               ("step", step_model(c.r_surface, c.R_c)), ("line", line_model(c.r_surface, c.omega_surface)))}
        checks.append((c, ck))
        if rate_check:
            half = DemCell(**{**c.__dict__, "cell": {**c.cell, "Omega": 0.5 * c.Omega}})
            for name, sol, kw in (("local", loc, {}), ("nonlocal", non, {"A": amp.A})):
                try:
                    sh = solve_continuum(half, name, mu=mu, pressure=pressure, cells_per_d=cells_per_d, **kw)
                except RuntimeError as exc:      # a solve at Ω/2 that does not converge is reported, not fatal
                    say(f"H = {c.H:.3g}: the {name} solve at Omega/2 did not converge ({exc}); rate.csv says so")
                    rates.append(dict(H=c.H, model=name, Omega=c.Omega, max_domega=math.nan, Rc=sol.R_c,
                                      Rc_half=math.nan, W=sol.W, W_half=math.nan, converged=0, passed=0))
                    continue
                dmax = float(np.max(np.abs(model_surface(half, sh) - model_surface(c, sol))))
                rates.append(dict(H=c.H, model=name, Omega=c.Omega, max_domega=dmax, Rc=sol.R_c, Rc_half=sh.R_c,
                                  W=sol.W, W_half=sh.W, converged=1, passed=int(dmax < RATE_TOL)))
        grids = {"dem": c.fields["omega_over_Omega"], "local": _on_grid(loc, c), "nonlocal": _on_grid(non, c)}
        depth.append((c, _depth_fits(c, grids)))
        tag = f"H{c.H:.3g}"
        _write_table(out / "fields" / f"{tag}_on_dem_grid.csv",
                     {"r": np.meshgrid(c.r, c.z)[0], "z": np.meshgrid(c.r, c.z)[1],
                      "omega_dem": grids["dem"], "omega_local": grids["local"], "omega_nonlocal": grids["nonlocal"],
                      "band": masks[k_cell].astype(float)},
                     [f"H = {c.H:g}: omega/Omega of the DEM and of both continuum models on the DEM's grid; band = the "
                      f"mu(I) fit's mask"])
        Rg, Zg = np.meshgrid(c.r, c.z)
        write_grid_xdmf(out / "fields" / f"{tag}_on_dem_grid.h5",
                        np.stack([Rg, np.zeros_like(Rg), Zg], axis=-1)[:, :, None, :],
                        {**{f"omega_{m}": grids[m][:, :, None] for m in ("dem", "local", "nonlocal")},
                         "band": masks[k_cell].astype(float)[:, :, None]},
                        attrs=dict(source=f"omega/Omega of the DEM and both continuum models on the DEM grid, H = {c.H:g}",
                                   units="the scene's (d = 1)"))
        loc.write_csv(out / "fields" / f"{tag}_local_nodes.csv")
        non.write_csv(out / "fields" / f"{tag}_nonlocal_nodes.csv")
        say(f"H = {c.H:.3g}: R_c DEM {c.R_c:.3f} local {f_loc[0]:.3f} non-local {f_non[0]:.3f}; W DEM {c.W:.3f} "
            f"local {f_loc[1]:.3f} non-local {f_non[1]:.3f}; non-local L2 {ck['nonlocal'].l2:.3f} "
            f"({'pass' if ck['nonlocal'].passed else 'FAIL'})"
            + (f"; at Omega/2 max |d omega/Omega| local {rates[-2]['max_domega']:.3f}, non-local "
               f"{rates[-1]['max_domega']:.3f}" if rate_check else ""))
    if failed:
        with atomic_write(out / "failed.csv", "w") as fh:
            w = csv.writer(fh)
            w.writerow(["H", "error"])
            for q in failed:
                w.writerow([repr(float(q["H"])), q["error"]])
    if not rows:
        raise RuntimeError(f"compare_cells: no height could be solved ({failed[0]['error']})")
    with atomic_write(out / "shear_band.csv", "w") as fh:
        w = csv.DictWriter(fh, fieldnames=list(SHEAR_BAND_COLUMNS))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(float(v)) for k, v in r.items()})
    with atomic_write(out / "checks.csv", "w") as fh:
        w = csv.writer(fh)
        w.writerow(["H", "model", "l2", "dRc", "l2_tol", "rc_tol", "passed", "fitted_height"])
        for k, (c, ck) in enumerate(checks):
            for name, v in ck.items():
                w.writerow([repr(c.H), name, repr(v.l2), repr(v.dRc), v.l2_tol, v.rc_tol, int(v.passed), int(k == k_fit)])
    if rate_check:
        with atomic_write(out / "rate.csv", "w") as fh:
            w = csv.writer(fh)
            w.writerow(list(rates[0]))
            for q in rates:
                w.writerow([repr(float(v)) if isinstance(v, float) else v for v in q.values()])
    with atomic_write(out / "depth_fits.csv", "w") as fh:
        w = csv.writer(fh)
        w.writerow(["H", "z", "Rc_dem", "W_dem", "Rc_local", "W_local", "Rc_nonlocal", "W_nonlocal"])
        for c, rowsz in depth:
            for zk, fr in rowsz:
                w.writerow([repr(c.H), repr(zk)] + [repr(float(fr[m][i])) for m in ("dem", "local", "nonlocal")
                                                    for i in (0, 1)])
    _write_toml(out / "params.toml", {**{k: v for k, v in mu.as_dict().items()}, "A": amp.A,
                                      "A_std": amp.std, "A_at_bound": amp.at_bound, "A_misfit": amp.misfit, "A_from_H": cells[k_fit].H,
                                      "pressure": pressure, "cells_per_d": cells_per_d,
                                      **{f"mask_{k}": v for k, v in mask_kw.items()}})
    Hs = np.array([r["H"] for r in rows])
    Rs = cells[0].r_split
    cW = {m: _power_fit(Hs, [r[f"W_{m}"] for r in rows]) for m in ("dem", "local", "nonlocal")}
    res = dict(cells=cells, mu=mu, amplitude=amp, rows=rows, checks=checks, depth=depth, fit_index=k_fit, rates=rates,
               failed=failed,
               solve_seconds=solve_seconds, W_power=cW, csv=out / "shear_band.csv", out=out,
               seconds=time.perf_counter() - t0)
    if plots:
        res["pngs"] = _plots(out, sols, mu, masks, cells, rows, Rs, checks)
    return res


def _plots(out: Path, sols, mu: MuIFit, masks, cells, rows, Rs, checks=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pngs = {}
    # ω fields side by side, one row per height
    fig, axs = plt.subplots(len(sols), 3, figsize=(12, 2.8 * len(sols) + 0.6), squeeze=False, constrained_layout=True)
    for i, (c, loc, non) in enumerate(sols):
        for j, (name, w) in enumerate((("DEM", c.fields["omega_over_Omega"]), ("local μ(I)", _on_grid(loc, c)),
                                       ("non-local", _on_grid(non, c)))):
            ax = axs[i, j]
            im = ax.pcolormesh(c.r, c.z, w, vmin=0, vmax=1, cmap="viridis", shading="auto")
            ax.contour(c.r, c.z, w, levels=[0.16, 0.5, 0.84], colors="w", linewidths=0.7)
            ax.axhline(c.H, color="k", lw=0.6)
            ax.set_title(f"{name}, H = {c.H:.3g}", fontsize=9)
            ax.set_xlabel("r")
            ax.set_ylabel("z")
    fig.colorbar(im, ax=axs, shrink=0.6, label="ω/Ω (contours 0.16, 0.5, 0.84)")
    pngs["fields"] = out / "omega_fields.png"
    fig.savefig(pngs["fields"], dpi=110)
    plt.close(fig)
    # surface profiles
    fig, ax = plt.subplots(figsize=(10.5, 4.2))
    for i, (c, loc, non) in enumerate(sols):
        col = f"C{i}"
        ck = checks[i][1] if checks is not None else None
        verdict = "" if ck is None else "".join(
            f"; {name} L2 {ck[key].l2:.0%} {'pass' if ck[key].passed else 'fail'}"
            for key, name in (("nonlocal", "non-local"), ("local", "local"), ("line", "line")))
        ax.plot(c.r_surface, c.omega_surface, "o", ms=3, color=col, label=f"DEM H = {c.H:.3g}{verdict}")
        ax.plot(c.r_surface, model_surface(c, loc), ":", color=col, label="local" if i == 0 else None)
        ax.plot(c.r_surface, model_surface(c, non), "-", color=col, label="non-local" if i == 0 else None)
        ax.plot(c.r_surface, line_model(c.r_surface, c.omega_surface), "-.", lw=0.7, color=col, alpha=0.6,
                label="straight-line null" if i == 0 else None)
    ax.axvline(Rs, color="k", lw=0.5)
    ax.set_xlabel("r")
    ax.set_ylabel("surface ω/Ω" + (" (mean over the DEM's surface layer)" if cells[0].surface_layer else ""))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="check: L2 ≤ 10 %, |ΔR_c| ≤ 2 d",
              title_fontsize=7)
    pngs["surface"] = out / "surface_profiles.png"
    fig.tight_layout()
    fig.savefig(pngs["surface"], dpi=110)
    plt.close(fig)
    # R_c(H), W(H)
    H = np.array([r["H"] for r in rows])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    hh = np.linspace(0.0, max(H.max(), 0.1) * 1.1, 100)
    a1.plot(hh / Rs, (hh / Rs) ** 2.5, "k-", label="(H/R_s)^{5/2} (Fenistein et al. 2004)")
    for m, sty in (("dem", "ko"), ("local", "s:"), ("nonlocal", "^-")):
        a1.plot(H / Rs, [(Rs - r[f"Rc_{m}"]) / Rs for r in rows], sty, label=m)
    a1.set_xlabel("H/R_s")
    a1.set_ylabel("(R_s − R_c)/R_s")
    a1.legend(fontsize=7)
    for m, sty in (("dem", "ko"), ("local", "s:"), ("nonlocal", "^-")):
        W = np.array([r[f"W_{m}"] for r in rows])
        a2.plot(H, W, sty, label=m)
        cfit = np.exp(np.mean(np.log(W[W > 0]) - (2.0 / 3.0) * np.log(H[W > 0]))) if np.any(W > 0) else math.nan
        if m == "dem":
            a2.plot(hh[1:], cfit * hh[1:] ** (2.0 / 3.0), "k--", lw=0.8, label=f"{cfit:.3g} H^(2/3) fitted to DEM")
    a2.set_xlabel("H")
    a2.set_ylabel("W")
    a2.legend(fontsize=7)
    pngs["laws"] = out / "band_laws.png"
    fig.tight_layout()
    fig.savefig(pngs["laws"], dpi=110)
    plt.close(fig)
    # constitutive relations from the DEM band
    fab = all("fabric_dev" in c.fields for c in cells)
    turn = all("angle_stress" in c.fields and "eigen_rotation" in c.fields for c in cells)
    if turn:
        fig, axs = plt.subplots(2, 3, figsize=(15, 8))
        axs = axs.ravel()
    else:
        fig, axs = plt.subplots(1, 4 if fab else 3, figsize=(17 if fab else 13, 3.8))
    b1, b2, b3 = axs[:3]
    b1.loglog(mu.I, mu.mu, ".", ms=3, label="DEM band")
    Ig = np.geomspace(max(mu.I.min(), 1e-8), mu.I.max(), 100)
    b1.loglog(Ig, mu_of_I(Ig, mu.mu_s, mu.mu_2, mu.I_0), "k-",
              label=f"μ(I): μ_s={mu.mu_s:.3f}, μ_2={mu.mu_2:.3f}, I_0={mu.I_0:.3g}")
    b1.loglog(Ig, mu.mu_s_lin + mu.b * Ig, "r--", lw=0.8, label=f"μ_s + b I, b={mu.b:.3g}")
    b1.set_xlabel("I")
    b1.set_ylabel("μ = τ/p")
    b1.legend(fontsize=7)
    b2.plot(mu.p, mu.mu, ".", ms=3)
    b2.set_xlabel("p")
    b2.set_ylabel("μ")
    b2.set_title("μ against p (Mohr–Coulomb: flat)", fontsize=9)
    b3.semilogx(mu.I, mu.nu, ".", ms=3)
    b3.set_xlabel("I")
    b3.set_ylabel("ν")
    if fab:                                  # the deviatoric fabric of the band (coupling.splitbottom's extra column)
        fd = np.concatenate([c.fields["fabric_dev"][m] for c, m in zip(cells, masks)])
        axs[3].semilogx(mu.I, fd, ".", ms=3)
        axs[3].set_xlabel("I")
        axs[3].set_ylabel("√J₂ of the deviatoric fabric")
    if turn:                                 # alignment and eigen-rotation of the band (coupling.splitbottom's extras)
        def band(name):
            return np.concatenate([c.fields[name][m] for c, m in zip(cells, masks)])
        for name, sty, lab in (("angle_stress", "r.", "stress σ"), ("angle_fabric", "b.", "fabric F"),
                               ("angle_strain", "k.", "strain rate −D")):
            axs[4].semilogx(mu.I, band(name), sty, ms=3, label=lab)
        axs[4].set_xlabel("I")
        axs[4].set_ylabel("major direction from n = s/|s| towards e_φ [°]")
        axs[4].set_title("alignment in the shear plane (−D: −45°)", fontsize=9)
        axs[4].legend(fontsize=7)
        wn = np.hypot(band("half_vorticity_r"), band("half_vorticity_z"))
        with np.errstate(divide="ignore", invalid="ignore"):
            axs[5].semilogx(mu.I, band("eigen_rotation") / wn, "g.", ms=3)
        axs[5].axhline(0.0, color="0.7", lw=0.8)
        axs[5].set_xlabel("I")
        axs[5].set_ylabel("ω*/|w|, ω* = (ω − w)·ŵ, w = ½ curl v")
        axs[5].set_title("eigen-rotation of the grains", fontsize=9)
    fig.tight_layout()
    pngs["constitutive"] = out / "constitutive.png"
    fig.savefig(pngs["constitutive"], dpi=110)
    plt.close(fig)
    return pngs


# --- the demo ---------------------------------------------------------------------------------------------
#: the DEM cells of :func:`demo_shear_cell`: ``cell``, the name of a coupling.splitbottom size whose
#: ``setup`` (SplitBottomSetup keywords, all heights) and ``run`` (run_split_bottom keywords) the demo
#: takes, the heights H/R_s, the VTU ``snapshots`` per height, the continuum mesh.
#: "full": the lecture's quarter cell (coupling.splitbottom.FULL: MercuryDPM's ShearCell3D geometry
#: R_i, R_s, R_o = 6, 36, 47 d on a 90° wedge, one thread per cell) at H/R_s = 0.2, 0.35, 0.5
#: (about 13,000, 23,000 and 33,000 free spheres), driven and sampled as coupling.splitbottom's QUICK.
#: "quick": the cross-check's small cell (coupling.splitbottom.SMALL: a 45° wedge of 7.5, 20, 26 d,
#: one thread per cell) at H/R_s = 0.2, 0.3, 0.4 (about 1,050, 1,600 and 2,100 free spheres), the same drive.
DEMO = {
    "quick": dict(cell="SMALL", heights=(0.2, 0.3, 0.4), snapshots=2, cells_per_d=2.0),
    "full": dict(cell="FULL", heights=(0.2, 0.35, 0.5), snapshots=4, cells_per_d=2.0),
}


def demo_cells(size: str) -> tuple:
    """``DEMO[size]``'s cell: (setup, run) keywords, taken from its coupling.splitbottom size."""
    from . import splitbottom
    if size not in DEMO:
        raise ValueError(f"size = {size!r}: allowed {', '.join(DEMO)}")
    cfg = DEMO[size]
    ref = getattr(splitbottom, cfg["cell"])
    return dict(ref["setup"]), dict(ref["run"], snapshots=cfg["snapshots"])


def _run_one(args):
    from coupling.splitbottom import SplitBottomSetup, run_split_bottom
    setup_kw, run_kw, workdir, threads, verbose = args
    tag = Path(workdir).name

    def say(msg):                     # the worker's lines, on the stderr it shares with the parent
        print(f"shear-cell {tag}: {msg}", file=sys.stderr, flush=True)
    run_split_bottom(SplitBottomSetup(**setup_kw), workdir, threads=threads, progress=say if verbose else None,
                     **run_kw)
    return str(workdir)


def demo_shear_cell(out, size: str = "quick", threads: int = 1, workers: int = 2,
                    progress: Optional[Callable[[str], None]] = None) -> dict:
    """Run the DEM cells of ``DEMO[size]`` (coupling.splitbottom.run_split_bottom, one per height,
    in ``workers`` processes of ``threads`` threads) into DIR/dem/H*, then :func:`compare_cells`
    into DIR with the DEM's pressure, and into DIR/lithostatic with P = ρ_p φ_bulk g (H − z).
    Returns compare_cells' dict (p from the DEM) with ``lithostatic`` (the other's),
    ``dem_seconds`` and ``seconds`` (wall)."""
    from concurrent.futures import as_completed

    from ._pool import stoppable_pool
    if size not in DEMO:
        raise ValueError(f"size = {size!r}: allowed {', '.join(DEMO)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r}: allowed an integer >= 1")
    out = Path(out)
    cfg = DEMO[size]
    s, run = demo_cells(size)
    if s.get("wedge", 360.0) != 360.0 and threads != 1:
        raise ValueError(f"threads = {threads!r}: the {size} cells are {s['wedge']:g}° wedges, which run on one "
                         f"thread; allowed 1 (the cells already run side by side, one process each: {workers} at a time)")
    jobs = [(dict(s, height=h * s["r_split"]), dict(run), out / "dem" / f"H{h:.2f}", threads,
             progress is not None) for h in cfg["heights"]]
    t0 = time.perf_counter()
    say = progress or (lambda m: None)
    say(f"shear-cell: {len(jobs)} DEM cells (H/R_s = {', '.join(f'{h:g}' for h in cfg['heights'])}) in {workers} processes")
    with stoppable_pool(workers, "shear-cell demo") as ex:
        # the tallest (costliest) cells first: the last one to start is the cheapest
        futs = [ex.submit(_run_one, j) for j in sorted(jobs, key=lambda j: -j[0]["height"])]
        for k, f in enumerate(as_completed(futs)):
            say(f"shear-cell: DEM cell {Path(f.result()).name} done ({k + 1} of {len(jobs)}, "
                f"{time.perf_counter() - t0:.0f} s)")
        folders = [f.result() for f in futs]
    t_dem = time.perf_counter() - t0
    say(f"shear-cell: DEM done in {t_dem:.0f} s; the comparison, p from the DEM")
    try:
        res = compare_cells(folders, out, cells_per_d=cfg["cells_per_d"], pressure="dem", progress=progress)
        say("shear-cell: the comparison again, p lithostatic, into lithostatic/")
        res["lithostatic"] = compare_cells(folders, out / "lithostatic", cells_per_d=cfg["cells_per_d"],
                                           pressure="lithostatic", progress=progress)
    except RuntimeError as exc:
        raise RuntimeError(f"the comparison stopped: {exc}. The DEM run folders are kept in {out / 'dem'} "
                           f"(coupling.shearcell.compare_cells compares them again without the DEM)") from exc
    res["dem_seconds"] = t_dem
    res["seconds"] = time.perf_counter() - t0
    return res
