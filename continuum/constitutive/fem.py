"""The anisotropic law of :mod:`continuum.constitutive.law` as a FEniCSx material, and the plane-strain
bi-axial specimen solved incrementally with Newton (docs/constitutive-fem.md).

Conventions: those of :mod:`continuum.constitutive.law` — compression positive, the law written in
an eigen-system with direction 1 the axial one. The specimen's axial direction (its "z") is mesh
axis 1 (y), its lateral direction mesh axis 0 (x). Stress and strain components are stored in the
specimen's axes, compression positive: ε = −sym ∇u, σ the compressive stress.

The material (state at the quadrature points, :func:`update`)
--------------------------------------------------------------
Each quadrature point carries (σ_xx, σ_yy, σ_xy, A, ε_xx, ε_yy, ε_xy). A load step with the strain
increment Δε = ε(u) − ε(u_n) at a point is applied in the increment's own eigen-system:

1. the angle θ ∈ [−π/4, π/4] of its principal direction 1 from the axial axis, tan 2θ =
   2Δε_xy/(Δε_yy − Δε_xx) (direction 1 is the eigen-direction nearest the specimen's axial axis,
   so an increment coaxial with the specimen keeps the specimen's labels, and dγ may be negative);
2. the stress in that frame, σ'_11, σ'_22, σ'_12; p = (σ'_11 + σ'_22)/2, τ = (σ'_11 − σ'_22)/2;
3. (p, τ, A) ← ``law.increment`` with dε_v = Δe1 + Δe2, dγ = Δe1 − Δe2 (Δe the increment's
   eigenvalues); σ'_12 is kept (the increment has no shear in its frame);
4. the new stress rotated back to the specimen's axes.

When the increment is coaxial with the specimen (Δε_xy = 0: the homogeneous bi-axial test, where
the specimen's axes are the eigen-system) θ = 0 exactly and this is the material-point law itself.
When the principal axes rotate, the law is applied in the frame of each increment: isotropic
elasticity (A = 0, S = 1) is then exact in any orientation, but the anisotropy A is attached to
the increment's axes, not to a fabric direction, and for a nearly isotropic increment (Δe1 ≈ Δe2)
that frame is ill-defined — a limitation of a law written in one eigen-system.

The tangent
-----------
For a fixed sign of dγ the law is linear in (dε_v, dγ) (``law.tangent``: M = [[2B, A S], [A, 2G S]]),
so in the increment's frame, with T = [[1, 1], [1, −1]] ((dε_v, dγ) = T (de1, de2), (dσ1, dσ2) =
T (dp, dτ)):

    (dσ'_11, dσ'_22) = T M T (de'_11, de'_22),   dσ'_12 = 4 G S de'_12,

rotated to the specimen's axes. sign(dγ) is that of the current iterate; where dγ = 0 (a point the
increment has not reached yet) that of the point's last increment (+1 at the start). For a coaxial
increment this is the exact derivative of the update (consistent: Newton converges in one step
while no point changes its sign of dγ); the shear row 4 G S is the law's deviatoric stiffness for
an increment at 45°, without the A coupling, and the rotation of the frame is left out of the
tangent (Newton converges more slowly when the axes rotate). At the critical state S → 0 and the
exact tangent is singular: the deviatoric deformations of the mesh cost nothing, and the linear
solve would amplify round-off along them into the displacement (seen: a cyclic path that reaches
s = −s_max to 1e-12 fails in the first increment after it). The deviatoric stiffness of the tangent
is therefore 2G S with |S| raised to 1e-6 where it is smaller (:data:`S_FLOOR`; its sign kept):
exact wherever |S| > 1e-6 — also past the critical state, S < 0, where an explicit step of the law
overshot s_max — and within 1e-6 of the critical state Newton converges linearly instead of in
one step. ``tangent="elastic"`` uses the isotropic initial
stiffness (A = 0, S = 1: 2B, 2G) instead: the initial-stiffness iteration, converging linearly
(it fails where the law is stiffer than that, S up to 2 right after a reversal from the critical
state).

The specimen (:class:`BiaxialSpecimen`)
---------------------------------------
The rectangle [0, W] × [0, H] (P1 or P2 displacement, triangles), bottom (y = 0) and left (x = 0)
on rollers (u_y = 0, u_x = 0), the top displacement-controlled (u_y = −H ε_zz, ε_zz the axial
strain, compression positive), the right side under the constant side pressure p_side (traction
−p_side n). Weak form (plane strain, per unit thickness):

    F(u; v) = ∫_Ω σ(u) : ε(v) dx + ∫_{x = W} p_side n·v ds = 0,

σ(u) the material's update from ε(u) − ε(u_n). The initial state is isotropic, σ = p_side 1
(in equilibrium with the side pressure), A = A0, u = 0. Each load step is one SNES Newton solve
(``newtonls`` with the full step, MUMPS LU).
"""
from __future__ import annotations

import math

import numpy as np
import ufl
from mpi4py import MPI

from continuum import _fem
from continuum._fem import quadrature as _q
from continuum.constitutive import law as _law
from continuum.solver.domain import FACE_TAGS, Domain
from continuum.solver.stepping import StepFailed

__all__ = ["STATE", "TANGENTS", "update", "BiaxialSpecimen"]

#: the components of the state at each quadrature point (specimen axes, compression positive)
STATE = ("sigma_xx", "sigma_yy", "sigma_xy", "A", "eps_xx", "eps_yy", "eps_xy")
#: the tangents the Newton solve may use
TANGENTS = ("consistent", "elastic")
#: the floor of S in the tangent's deviatoric stiffness 2G S (module docstring, "The tangent")
S_FLOOR = 1e-6


def _frame(d_eps):
    """(sin θ, cos θ) of the increment's principal direction 1 nearest the axial (y) axis; d_eps
    (..., 3) = (xx, yy, xy)."""
    a = d_eps[..., 1] - d_eps[..., 0]
    sg = np.where(a < 0.0, -1.0, 1.0)
    th = 0.5 * np.arctan2(2.0 * d_eps[..., 2] * sg, np.abs(a))
    return np.sin(th), np.cos(th)


def _rotation(s, c):
    """R (..., 3, 3) with (T_11, T_22, T_12) = R (T_xx, T_yy, T_xy) for n1 = (s, c), n2 = (c, −s)
    (x, y components); R is its own inverse."""
    R = np.empty(np.shape(s) + (3, 3))
    R[..., 0, :] = np.stack([s * s, c * c, 2.0 * s * c], axis=-1)
    R[..., 1, :] = np.stack([c * c, s * s, -2.0 * s * c], axis=-1)
    R[..., 2, :] = np.stack([s * c, -s * c, c * c - s * s], axis=-1)
    return R


def update(sigma, A, d_eps, params, sign_prev=None, tangent="consistent"):
    """One load step at many points (pure NumPy; module docstring, "The material").

    ``sigma`` (N, 3): (σ_xx, σ_yy, σ_xy) at the step's start; ``A`` (N,); ``d_eps`` (N, 3): the
    strain increment (Δε_xx, Δε_yy, Δε_xy), tensor components, compression positive; ``sign_prev``
    (N,): sign of each point's last dγ (default +1). Returns (σ_new (N, 3), A_new (N,), C (N, 3, 3),
    sign (N,)) with C the tangent dσ_new/dΔε (``tangent`` "consistent" or "elastic")."""
    if tangent not in TANGENTS:
        raise ValueError(f"tangent = {tangent!r}: allowed {TANGENTS}")
    sigma = np.asarray(sigma, dtype=float)
    d_eps = np.asarray(d_eps, dtype=float)
    A = np.asarray(A, dtype=float)
    s, c = _frame(d_eps)
    R = _rotation(s, c)
    sig_f = np.einsum("nij,nj->ni", R, sigma)
    de_f = np.einsum("nij,nj->ni", R, d_eps)
    e1, e2 = de_f[:, 0], de_f[:, 1]
    p = 0.5 * (sig_f[:, 0] + sig_f[:, 1])
    tau = 0.5 * (sig_f[:, 0] - sig_f[:, 1])
    zero = np.zeros_like(p)
    st = _law.State(zero, zero, p, tau, A)
    dev, dg = e1 + e2, e1 - e2
    new = _law.increment(st, dev, dg, params, 2)
    sig_new_f = np.stack([np.asarray(new.p + new.tau, dtype=float) * np.ones_like(p),
                          np.asarray(new.p - new.tau, dtype=float) * np.ones_like(p), sig_f[:, 2]], axis=-1)
    sig_new = np.einsum("nij,nj->ni", R, sig_new_f)
    prev = np.ones_like(p) if sign_prev is None else np.asarray(sign_prev, dtype=float)
    scale = np.abs(e1) + np.abs(e2)
    sign = np.where(np.abs(dg) > 1e-12 * scale, np.where(dg < 0.0, -1.0, 1.0), prev)
    B, G = (np.asarray(m, dtype=float) * np.ones_like(p) for m in _law.moduli(p, params))
    if tangent == "consistent":
        M = _law.tangent(st, params, 2, sign)            # [[2B, A S], [A, 2G S]], S of sign(dγ)
        S = 1.0 - np.asarray(_law.stress_ratio(p, tau), dtype=float) / (sign * params.s_max)
        S = np.where(np.abs(S) < S_FLOOR, np.where(S < 0.0, -S_FLOOR, S_FLOOR), S)
        M[:, 1, 1] = 2.0 * G * S
    else:
        M = np.zeros((len(p), 2, 2))
        M[:, 0, 0] = 2.0 * B
        M[:, 1, 1] = 2.0 * G
        S = np.ones_like(p)
    T = np.array([[1.0, 1.0], [1.0, -1.0]])
    K = np.zeros((len(p), 3, 3))
    K[:, :2, :2] = np.einsum("ij,njk,kl->nil", T, M, T)
    K[:, 2, 2] = 4.0 * G * S
    C = np.einsum("nij,njk,nkl->nil", R, K, R)
    A_new = np.asarray(new.A, dtype=float) * np.ones_like(p)
    return sig_new, A_new, C, sign


def _num(x) -> str:
    """A number as plain text for a message (``2.0``, never NumPy 2's ``np.float64(2.0)``)."""
    if isinstance(x, (bool, np.bool_)):
        return repr(bool(x))
    if isinstance(x, (int, np.integer)):
        return repr(int(x))
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    return repr(x)


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)) or not float(value) > 0.0:
        raise ValueError(f"{name} = {_num(value)} outside the allowed range (0, inf)")
    return float(value)


class BiaxialSpecimen:
    """The plane-strain bi-axial specimen of the module docstring.

    ``params``: :class:`continuum.constitutive.law.Params` (stress unit of p_side); ``p_side``: the
    side pressure (> 0, also the initial isotropic stress); ``n``: cells per side (1 … 64);
    ``degree``: the displacement's Lagrange degree (1 or 2; the quadrature degree is 2 for both:
    exact for the stiffness of P2, whose strain is linear); ``width``, ``height`` [length];
    ``tangent``: "consistent" or "elastic"; ``newton_steps``: None (Newton to convergence: SNES
    rtol 1e-10 or atol 1e-12 p_side max(W, H), at most 25 iterations, else :class:`StepFailed`)
    or a number k ≥ 1 of Newton steps per load step taken without a convergence check (the law is
    piecewise linear: with the consistent tangent one step is exact while no point changes its sign
    of dγ); ``solver_options``: more PETSc options.

    :meth:`load` applies a sequence of axial strains; :attr:`history` holds per load step
    (and the start): ``eps_zz`` (prescribed), ``eps_xx`` (lateral strain, the mean over the
    specimen), ``p``, ``tau`` (in the specimen's axes, p = (σ_yy + σ_xx)/2, τ = (σ_yy − σ_xx)/2,
    the means over the specimen), ``A`` (mean), ``p_range``, ``tau_range``, ``A_range``
    ((min, max) over all quadrature points: a homogeneous state has min = max) and ``newton``
    (iterations).
    """

    def __init__(self, params, *, p_side, n=2, degree=1, width=1.0, height=1.0, tangent="consistent",
                 newton_steps=None, solver_options=None, comm=None):
        if not isinstance(params, _law.Params):
            raise ValueError(f"params = {params!r}: must be a continuum.constitutive.law.Params")
        self.params = params
        self.p_side = _positive("p_side", p_side)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 64:
            raise ValueError(f"n = {_num(n)} outside the allowed range 1 … 64 (cells per side, an integer)")
        if degree not in (1, 2) or isinstance(degree, bool):
            raise ValueError(f"degree = {_num(degree)}: allowed 1 or 2 (Lagrange degree of the displacement)")
        if tangent not in TANGENTS:
            raise ValueError(f"tangent = {tangent!r}: allowed {TANGENTS}")
        if newton_steps is not None and (isinstance(newton_steps, bool) or not isinstance(
                newton_steps, (int, np.integer)) or not 1 <= int(newton_steps) <= 100):
            raise ValueError(f"newton_steps = {_num(newton_steps)}: allowed None or an integer 1 … 100")
        self.W = _positive("width", width)
        self.H = _positive("height", height)
        self.tangent = tangent
        self.newton_steps = None if newton_steps is None else int(newton_steps)
        self.qdeg = 2
        self.domain = Domain.box([0.0, 0.0], [self.W, self.H], [int(n), int(n)], comm=comm)
        msh = self.domain.mesh
        self.mesh = msh
        self.comm = msh.comm
        self.V = _fem.vector_space(msh, int(degree), 2)
        self.u = _fem.function(self.V, "u")
        self.u_n = _fem.function(self.V, "u_n")
        self.u_nm1 = _fem.function(self.V, "u_nm1")       # the one before (the predictor)
        nst = len(STATE)
        self.Qs = _q.quadrature_space(msh, self.qdeg, nst)
        self.Qc = _q.quadrature_space(msh, self.qdeg, 9)
        self.state = _fem.function(self.Qs, "state")      # accepted (start of the step)
        self.trial = _fem.function(self.Qs, "trial")      # at the current Newton iterate
        self.C = _fem.function(self.Qc, "tangent")
        self.dx = _q.quadrature_measure(msh, self.qdeg)

        def eps(w):
            return -ufl.sym(ufl.grad(w))

        de = eps(self.u - self.u_n)
        self._strain = _q.QuadratureEvaluator(ufl.as_vector([de[0, 0], de[1, 1], de[0, 1]]), msh, self.qdeg)
        s = self.trial
        sig = ufl.as_matrix([[s[0], s[2]], [s[2], s[1]]])
        v = ufl.TestFunction(self.V)
        du = ufl.TrialFunction(self.V)
        ed = eps(du)
        evec = ufl.as_vector([ed[0, 0], ed[1, 1], ed[0, 1]])
        Cm = ufl.as_matrix([[self.C[3 * i + j] for j in range(3)] for i in range(3)])
        ds_vec = ufl.dot(Cm, evec)
        dsig = ufl.as_matrix([[ds_vec[0], ds_vec[2]], [ds_vec[2], ds_vec[1]]])
        nrm = ufl.FacetNormal(msh)
        ds = ufl.Measure("ds", domain=msh, subdomain_data=self.domain.tags)
        self._p_side = _fem.constant(msh, self.p_side)
        F = ufl.inner(sig, eps(v)) * self.dx + self._p_side * ufl.dot(nrm, v) * ds(FACE_TAGS["x+"])
        J = ufl.inner(dsig, eps(v)) * self.dx
        # rollers and the loaded top
        self._top = None
        bcs = []
        for face, comp in (("y-", 1), ("x-", 0), ("y+", 1)):
            Wsub = _fem.sub_space(self.V, (comp,))
            Vc, _ = _fem.collapse(self.V, (comp,))
            g = _fem.function(Vc)
            bcs.append(_fem.dirichlet_bc(Wsub, Vc, self.domain.facets(face), g))
            if face == "y+":
                self._top = g
        self.bcs = bcs
        # converged: residual reduced 1e10-fold, or below round-off of the loads (force per unit
        # thickness ~ p_side × side length): a predictor that is already exact must not iterate
        opts = {"snes_linesearch_type": "basic", "snes_rtol": 1e-10,
                "snes_atol": 1e-12 * self.p_side * max(self.W, self.H),
                "snes_max_it": 25 if self.newton_steps is None else self.newton_steps}
        opts.update(solver_options or {})
        self.solver = _fem.SNESSolver(F, self.u, bcs, opts, J=J, update=self._update)
        # means over the specimen: one compiled functional ∫ c·state dx, c a unit vector
        self._c = _fem.constant(msh, np.zeros(nst))
        self._mean = _fem.form(ufl.dot(self._c, self.state) * self.dx)
        self.area = self.W * self.H
        # initial state: isotropic p_side, A0
        npts = len(_q.quadrature_points(msh, self.qdeg)[0])
        ncells = len(_q.local_cells(msh))
        init = np.zeros((ncells, npts, nst))
        init[..., 0] = init[..., 1] = self.p_side
        init[..., 3] = params.A0
        _q.set_quadrature_values(self.state, init)
        _q.set_quadrature_values(self.trial, init)
        self._sign = np.ones((ncells, npts))
        self._sign_trial = self._sign.copy()
        self.eps_zz = self._eps_prev = 0.0
        self.history = {k: [] for k in ("eps_zz", "eps_xx", "p", "tau", "A", "p_range", "tau_range",
                                        "A_range", "newton")}
        self._record(0)

    # --- the material at the current iterate -------------------------------------------------
    def _update(self):
        d = self._strain.evaluate()
        shp = d.shape[:2]
        st = _q.quadrature_values(self.state).reshape(-1, len(STATE))
        sig, A, C, sign = update(st[:, :3], st[:, 3], d.reshape(-1, 3), self.params,
                                 self._sign.reshape(-1), self.tangent)
        new = np.concatenate([sig, A[:, None], st[:, 4:] + d.reshape(-1, 3)], axis=1)
        _q.set_quadrature_values(self.trial, new.reshape(shp + (len(STATE),)))
        _q.set_quadrature_values(self.C, C.reshape(shp + (9,)))
        self._sign_trial = sign.reshape(shp)

    # --- loading ---------------------------------------------------------------------------------
    def step(self, eps_zz):
        """One load step to the axial strain ``eps_zz`` (total, compression positive); returns the
        Newton iterations."""
        e = float(eps_zz)
        if not math.isfinite(e) or abs(e) >= 0.5:
            raise ValueError(f"eps_zz = {_num(eps_zz)} outside the allowed range (-0.5, 0.5) (axial strain, "
                             "compression positive; the law is one of small strains)")
        # predictor: the last increment's displacement scaled to this one (at a reversal every
        # point starts on the new sign of dγ), then the prescribed top displacement
        de_prev = self.eps_zz - self._eps_prev
        if de_prev != 0.0:
            r = (e - self.eps_zz) / de_prev
            self.u.x.array[:] = self.u_n.x.array + r * (self.u_n.x.array - self.u_nm1.x.array)
        self._top.x.array[:] = -self.H * e
        _fem.apply_dirichlet(self.u, self.bcs)
        ok, its, reason = self.solver.solve()
        if self.newton_steps is None and not ok or not np.all(np.isfinite(self.u.x.array)):
            self.u.x.array[:] = self.u_n.x.array
            raise StepFailed(f"Newton (SNES) did not converge at eps_zz = {e:.6g}: reason {reason}")
        self._update()                      # the state at the accepted displacement
        self.state.x.array[:] = self.trial.x.array
        self._sign = self._sign_trial.copy()
        self.u_nm1.x.array[:] = self.u_n.x.array
        self.u_n.x.array[:] = self.u.x.array
        self._eps_prev = self.eps_zz
        self.eps_zz = e
        self._record(its)
        return its

    def load(self, eps_zz_values):
        """Load steps to each axial strain of ``eps_zz_values`` in turn; returns :attr:`history`."""
        for e in eps_zz_values:
            self.step(e)
        return self.history

    def axial_strains(self, segments):
        """The axial strains of a loading path of :mod:`continuum.constitutive.path` that this
        specimen can apply: every segment ``{"e1": change, "sigma2": p_side}`` (mode 3, the
        bi-axial test with the side stress held), e1 in equal increments as the material-point
        driver takes them. Anything else is refused."""
        out, e = [], self.eps_zz
        for k, seg in enumerate(segments):
            c = dict(seg.controls)
            if set(c) != {"e1", "sigma2"} or abs(c["sigma2"] - self.p_side) > 1e-12 * self.p_side:
                shown = "{" + ", ".join(f"{key!r}: {_num(v)}" for key, v in c.items()) + "}"
                raise ValueError(f"segment {k}: controls = {shown}: the specimen applies e1 (axial strain) "
                                 f"with sigma2 held at p_side = {self.p_side!r} (mode 3) only")
            d = c["e1"] / seg.steps
            for _ in range(seg.steps):
                e += d
                out.append(e)
        return out

    def load_path(self, segments):
        """Apply a mode-3 loading path (:meth:`axial_strains`); returns :attr:`history`."""
        return self.load(self.axial_strains(segments))

    # --- results ---------------------------------------------------------------------------------
    def point_values(self):
        """{name: array} at all quadrature points of this rank's cells: the components of
        :data:`STATE` and p, tau, s (specimen axes)."""
        st = _q.quadrature_values(self.state).reshape(-1, len(STATE))
        out = {k: st[:, i] for i, k in enumerate(STATE)}
        out["p"] = 0.5 * (out["sigma_yy"] + out["sigma_xx"])
        out["tau"] = 0.5 * (out["sigma_yy"] - out["sigma_xx"])
        out["s"] = _law.stress_ratio(out["p"], out["tau"])
        return out

    def mean(self, name):
        """The mean of one component of :data:`STATE` over the specimen."""
        c = np.zeros(len(STATE))
        c[STATE.index(name)] = 1.0
        self._c.value = c
        return _fem.assemble_form(self._mean, self.comm) / self.area

    def _range(self, a):
        lo = self.comm.allreduce(float(np.min(a)) if a.size else math.inf, op=MPI.MIN)
        hi = self.comm.allreduce(float(np.max(a)) if a.size else -math.inf, op=MPI.MAX)
        return lo, hi

    def _record(self, its):
        pv = self.point_values()
        sxx, syy, a = self.mean("sigma_xx"), self.mean("sigma_yy"), self.mean("A")
        h = self.history
        h["eps_zz"].append(self.eps_zz)
        h["eps_xx"].append(self.mean("eps_xx"))
        h["p"].append(0.5 * (syy + sxx))
        h["tau"].append(0.5 * (syy - sxx))
        h["A"].append(a)
        h["p_range"].append(self._range(pv["p"]))
        h["tau_range"].append(self._range(pv["tau"]))
        h["A_range"].append(self._range(pv["A"]))
        h["newton"].append(int(its))

