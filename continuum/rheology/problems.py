"""The problems built on :mod:`continuum.rheology.flow` (docs/rheology.md): plane shear at
constant pressure, the inclined plane, the 1D fluidity equation, and the split-bottom ring cell."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import ufl
from scipy.integrate import trapezoid

from continuum import _fem
from continuum.rheology import laws as _laws
from continuum.rheology.flow import FluidityEquation, LocalShear, MuI, NonlocalFluidity, NonlocalShear
from continuum.solver import Dirichlet, Domain, Problem


__all__ = ["plane_shear", "inclined_plane", "newtonian_fit", "fluidity_1d", "SplitBottom", "split_bottom"]


def _pos(name, value):
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} = {value!r} outside the allowed range (0, inf)")
    return v


def _int(name, value, lo):
    if not (isinstance(value, (int, np.integer)) and value >= lo):
        raise ValueError(f"{name} = {value!r} outside the allowed range [{lo}, inf) (an integer)")
    return int(value)


def _nodal(f, comm):
    """(coordinates [n, 3], values [n]) of a scalar Function's nodes on every rank, sorted by x then y."""
    X, v = _fem.gather_dofs(f)
    out = None
    if comm.rank == 0:
        o = np.lexsort((X[:, 1], X[:, 0]))
        out = (X[o], v[o])
    return comm.bcast(out, root=0)


# --- plane shear ------------------------------------------------------------------------------------
def plane_shear(rate, P, rheology: MuI, *, n=8, L=1.0, comm=None):
    """Plane shear at constant P: u(0) = 0, u(L) = γ̇ L on the 1D mesh [0, L] with n cells.
    Returns dict: ``z``, ``u`` (nodes), ``tau`` = ∫ η ∂_z u dz / L (the wall traction, work-
    conjugate to the wall speed), ``mu_measured`` = τ/P, ``I`` (imposed), ``mu_expected`` = μ(I)."""
    rate, P, L = _pos("rate", rate), _pos("P", P), _pos("L", L)
    n = _int("n", n, 1)
    dom = Domain.box([0.0], [L], [n], comm=comm)
    ph = LocalShear(rheology, P, dirichlet=[Dirichlet("u", "x-", 0.0), Dirichlet("u", "x+", rate * L)])
    pb = Problem(dom, ph)
    pb.set_state({"u": lambda x: rate * x[0]})
    pb.newton_steady()
    (u,) = pb.fields()
    eta, _, s = ph.viscosity(u, pb.x)
    tau = _fem.assemble_scalar(eta * s[0] * pb.dx, pb.comm) / L
    z, uv = _nodal(u, pb.comm)
    I = _laws.inertial_number(rate, rheology.d, P, rheology.rho_s)
    return {"z": z[:, 0], "u": uv, "tau": tau, "mu_measured": tau / P, "I": I,
            "mu_expected": float(rheology.mu(I))}


# --- inclined plane ----------------------------------------------------------------------------------
def inclined_plane(theta, h, rheology: MuI, *, phi=0.6, gravity=1.0, n=64, lambdas=None, degree=1, comm=None):
    """Steady flow of a layer of thickness h on a rough plane inclined at θ [rad]: u(0) = 0,
    stress-free surface, P = ρ_s φ g cos θ (h − z), f = ρ_s φ g sin θ. Continuation in λ along
    ``lambdas`` (decreasing; default (rheology.lam,)), preceded by 100 and 10 times the largest.
    Returns dict: ``z``, ``u`` (list, one nodal array per λ), ``lambdas``, ``exact`` (Bagnold),
    ``newton`` (iterations per λ)."""
    theta, h = _pos("theta", theta), _pos("h", h)
    n = _int("n", n, 2)
    lambdas = [rheology.lam] if lambdas is None else [float(l) for l in lambdas]
    rs, c, s = rheology.rho_s, math.cos(theta), math.sin(theta)
    exact_fn = lambda z: _laws.bagnold_profile(z, h, theta, rheology.d, phi, gravity, rheology.mu_s,
                                               rheology.mu_2, rheology.I_0)
    dom = Domain.box([0.0], [h], [n], comm=comm)
    ph = LocalShear(rheology, lambda x: rs * phi * gravity * c * (h - x[0]), body_force=rs * phi * gravity * s,
                    dirichlet=[Dirichlet("u", "x-", 0.0)], degree=degree)
    pb = Problem(dom, ph)
    umax = float(exact_fn(np.array([h]))[0])
    pb.set_state({"u": lambda x: umax * x[0] / h})       # a linear start with the right surface speed
    # a few λ levels above the first requested one: the Newton start
    lam0 = max(lambdas)
    ladder = [lam0 * 100.0, lam0 * 10.0] + lambdas
    out_u, its = [], []
    for k, lam in enumerate(ladder):
        ph.set_lambda(lam)
        it = pb.newton_steady()
        if k >= 2:
            (u,) = pb.fields()
            z, uv = _nodal(u, pb.comm)
            out_u.append(uv)
            its.append(it)
    zz = z[:, 0]
    return {"z": zz, "u": out_u, "lambdas": lambdas, "exact": exact_fn(zz), "newton": its}


def newtonian_fit(z, u_exact, h, force):
    """Null model: the Newtonian profile u = (f/η)(h z − z²/2) with η fitted so that its mean
    (trapezoid rule on the nodes) equals that of ``u_exact``."""
    shape = force * (h * z - 0.5 * z * z)
    eta = trapezoid(shape, z) / trapezoid(u_exact, z)
    return shape / eta


# --- 1D fluidity ------------------------------------------------------------------------------------
def fluidity_1d(mu, P, fluidity: NonlocalFluidity, *, L=1.0, n=64, g_left=None, g_right=None, degree=1, comm=None):
    """The fluidity equation on [0, L] (n cells) for given μ(y), P(y): numbers, callables of numpy
    coordinates x (3, n) (interpolated into P1), or for μ layers [(y_end, μ), ...] (piecewise
    constant, exact at the quadrature points when the y_end are nodes); ``g_left`` / ``g_right``:
    Dirichlet values, None for zero flux. Returns (y, g) at the nodes."""
    L = _pos("L", L)
    n = _int("n", n, 1)
    dom = Domain.box([0.0], [L], [n], comm=comm)
    if isinstance(mu, (list, tuple)):
        layers = [(float(a), float(m)) for a, m in mu]
        y = ufl.SpatialCoordinate(dom.mesh)[0]
        expr = layers[-1][1]
        for y_end, m in reversed(layers[:-1]):
            expr = ufl.conditional(ufl.lt(y, y_end), m, expr)
        mu = expr
    bcs = [Dirichlet("g", f, v) for f, v in (("x-", g_left), ("x+", g_right)) if v is not None]
    ph = FluidityEquation(fluidity, mu, P, dirichlet=bcs, degree=degree)
    pb = Problem(dom, ph)
    pb.set_state({"g": 0.0})
    pb.newton_steady()
    (g,) = pb.fields()
    y, gv = _nodal(g, pb.comm)
    return y[:, 0], gv


# --- the split-bottom ring cell ----------------------------------------------------------------------
@dataclass
class SplitBottom:
    """Result of :func:`split_bottom`: nodes ``r``, ``z`` [length] and ``u`` (u_φ [length/time]),
    ``omega`` = u/(r Ω) [-], ``g`` (fluidity [1/time]; None for the local model) at the nodes of
    the (r, z) mesh; the surface profile ``r_surface``, ``omega_surface``; the fit ``R_c``, ``W``
    [length], ``fit_rms`` [-] (rms residual of the erf fit); ``model`` ("local" or "nonlocal"),
    ``params`` (the inputs and the mesh), ``seconds`` (wall time)."""

    r: np.ndarray
    z: np.ndarray
    u: np.ndarray
    omega: np.ndarray
    g: Optional[np.ndarray]
    r_surface: np.ndarray
    omega_surface: np.ndarray
    R_c: float
    W: float
    fit_rms: float
    model: str
    params: dict = field(default_factory=dict)
    seconds: float = 0.0

    def columns(self):
        """The nodal fields as CSV-ready columns {name: array}."""
        out = {"r": self.r, "z": self.z, "u_phi": self.u, "omega_over_Omega": self.omega}
        if self.g is not None:
            out["g"] = self.g
        return out

    def write_csv(self, path):
        """The nodal fields, one row per node (header r,z,u_phi,omega_over_Omega[,g])."""
        cols = self.columns()
        np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols),
                   comments="")
        return path


def split_bottom(H, R_s, R_i, R_o, *, d=1.0, mu_s=0.38, mu_2=0.64, I_0=0.28, b=None, A=None, Omega=0.01,
                 rho_s=1.0, phi=0.6, gravity=1.0, pressure=None, cells_per_d=1.0, lam=None, g_min=None,
                 g_walls="zero-flux", comm=None):
    """Steady azimuthal velocity u_φ(r, z) in the split-bottom ring cell: inner cylinder r = R_i
    at rest, outer cylinder r = R_o and the bottom r > R_s rotating at Ω, stress-free surface
    z = H; local μ(I) (``A=None``: μ_s, μ_2, I_0, λ) or the non-local fluidity (``A`` given: μ_s,
    b, A, g_min; b defaults to (μ_2 − μ_s)/I_0, the slope of μ(I) at I = 0; g_min to 0.1 Ω). Pressure lithostatic ρ_s φ g (H − z) unless ``pressure`` (a
    callable of numpy coordinates x (3, n), x[0] = r, x[1] = z, e.g. an interpolant of DEM
    fields) is given. Mesh: right triangles of legs ≈ d/cells_per_d. λ (default 1e-3 Ω) is reached
    by continuation from 1000 λ in factors of √10. The non-local solve starts from the local
    solution (g = |γ̇|/μ of it) and reaches the steady state of (u, g) by pseudo-transient
    continuation (:meth:`continuum.solver.Problem.steady`, steady residual reduced 1e6-fold).
    ``g_walls``: "zero-flux" (∂g/∂n = 0 on every face, the condition of Henann & Kamrin 2013)
    or "zero" (g = 0 on the cylinders and the bottom). The surface ω(r)/Ω is fitted with
    ½ + ½ erf((r − R_c)/W). Returns :class:`SplitBottom`."""
    t0 = time.perf_counter()
    if g_walls not in ("zero-flux", "zero"):
        raise ValueError(f"g_walls = {g_walls!r}: allowed 'zero-flux' or 'zero'")
    H, R_s, R_i, R_o, d, Omega = (_pos(k, v) for k, v in
                                  (("H", H), ("R_s", R_s), ("R_i", R_i), ("R_o", R_o), ("d", d), ("Omega", Omega)))
    if not (R_i < R_s < R_o):
        raise ValueError(f"R_s = {R_s!r} outside the allowed range (R_i, R_o) = ({R_i}, {R_o})")
    cells_per_d = _pos("cells_per_d", cells_per_d)
    nr = max(4, int(round((R_o - R_i) / d * cells_per_d)))
    nz = max(2, int(round(H / d * cells_per_d)))
    dom = Domain.box([R_i, 0.0], [R_o, H], [nr, nz], comm=comm)
    lam = 1e-3 * Omega if lam is None else _pos("lam", lam)
    if pressure is None:
        pressure = lambda x: rho_s * phi * gravity * (H - x[1])      # noqa: E731

    def bottom(x, t):
        return ufl.conditional(ufl.gt(x[0], R_s), Omega * x[0], 0.0)

    bcs = [Dirichlet("u", "x-", 0.0), Dirichlet("u", "x+", Omega * R_o), Dirichlet("u", "y-", bottom)]
    rh = MuI(mu_s, mu_2, I_0, d=d, rho_s=rho_s, lam=lam)
    pb = Problem(dom, LocalShear(rh, pressure, geometry="axisymmetric", dirichlet=bcs),
                 solver_options={"snes_max_it": 60, "snes_rtol": 1e-7})
    # start: a linear ramp of ω across the cell
    pb.set_state({"u": lambda x: Omega * x[0] * np.clip((x[0] - R_i) / (R_o - R_i), 0.0, 1.0)})
    for lm in lam * 10.0 ** np.arange(3.0, -0.25, -0.5):
        pb.physics.set_lambda(lm)
        pb.newton_steady()
    (u,) = pb.fields()
    model, gv = "local", None
    if A is not None:
        b = (mu_2 - mu_s) / I_0 if b is None else _pos("b", b)
        g_min = 0.1 * Omega if g_min is None else _pos("g_min", g_min)
        fl = NonlocalFluidity(mu_s, b, _pos("A", A), d=d, rho_s=rho_s, g_min=g_min)
        gbcs = [] if g_walls == "zero-flux" else [Dirichlet("g", f, 0.0) for f in ("x-", "x+", "y-")]
        nl = Problem(dom, NonlocalShear(fl, pressure, geometry="axisymmetric", dirichlet=bcs + gbcs,
                                        rate_ref=Omega),
                     solver_options={"snes_max_it": 50})
        _, mu_loc, s_loc = pb.physics.viscosity(u, pb.x)
        nl.set_state({"u": u, "g": ufl.sqrt(ufl.dot(s_loc, s_loc) + lam ** 2) / mu_loc})
        # Newton's absolute tolerance from the start's steady residual: near the steady state the
        # residual of a step is at its round-off floor long before 1e-9 of its own start
        r0 = nl.steady_residual()
        nl.solver = _fem.SNESSolver(nl.F, nl.w, nl.bcs, {"snes_max_it": 50, "snes_rtol": 1e-7,
                                                         "snes_atol": 1e-9 * r0})
        nl.steady(1e-2 / Omega, tol=1e-6, max_steps=300)
        u, g = nl.fields()
        model = "nonlocal"
        _, gv = _nodal(g, dom.comm)
    X, uv = _nodal(u, dom.comm)
    r, z = X[:, 0], X[:, 1]
    omega = uv / (r * Omega)
    top = np.abs(z - H) < 1e-9 * max(1.0, H)
    rs, os_ = r[top], omega[top]
    Rc, W, rms = _laws.fit_erf(rs, os_)
    params = dict(H=H, R_s=R_s, R_i=R_i, R_o=R_o, d=d, mu_s=mu_s, mu_2=mu_2, I_0=I_0, b=b, A=A, Omega=Omega,
                  rho_s=rho_s, phi=phi, gravity=gravity, cells_per_d=cells_per_d, lam=lam, g_min=g_min,
                  g_walls=g_walls, nr=nr, nz=nz)
    return SplitBottom(r, z, uv, omega, gv, rs, os_, Rc, W, rms, model, params, time.perf_counter() - t0)
