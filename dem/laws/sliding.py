"""Sliding friction: the tangential spring–dashpot with a Coulomb limit (LAMMPS
``gran/hooke/history``; validation cases 8, 9), and the one spring update that the sliding and
rolling springs both use.

Relative tangential velocity of the contact points, lever arms l = a − δ/2 from the centres to
the contact point (their sum is |r_i − r_j|: a rigid rotation of the pair gives exactly v_t = 0):

    v_t = (v_i − v_j) − ((v_i − v_j)·n) n − (l_i ω_i + l_j ω_j) × n

The spring ξ turns with the contact (into the new tangent plane, and about n by
½(ω_i + ω_j)·n dt, to second order) keeping |ξ| (objective), then ξ += v_t dt and

    f_t = −k_t ξ − γ_t v_t;  sliding when |f_t| > μ_s |f_n| (μ_d while already sliding);
    sliding: |f_t| = μ_d |f_n| and ξ = −(f_t + γ_t v_t)/k_t.

Keys: ``stiffness`` k_t [force/length], ``damping`` γ_t [force/velocity], ``friction`` μ_d,
``static_friction`` μ_s ≥ μ_d (default μ_d); ``mindlin = true`` takes the Hertz–Mindlin spring
instead (:mod:`dem.laws.mindlin`). Torque on i: l_i (−n × f_t). Elastic energy ½ k_t |ξ|².
Time step: ω·dt ≤ 1 with ω² = k_t (1 + q)/(q m_eff) (contact-point mass q/(1 + q) m_eff,
q = I/(m a²); validation case 8). LAMMPS: ``gran/hooke/history`` k_t, γ_t/m_eff, xmu; ``pair_style
granular`` ``tangential linear_history k_t x μ`` with x = γ_t/γ_n (LAMMPS damps the tangential
force by x times the normal dashpot; a constant one only for the linear normal law).
"""
from __future__ import annotations

from typing import ClassVar, Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.state import INERTIA_FACTOR
from dem.validate import fmt, non_negative, require

from .base import PairContext, Spring, check_spring_dt, uniform

NAME = "tangential"
KEYS = ("stiffness", "damping", "friction", "static_friction", "mindlin")
#: parameter-table columns: k_t, γ_t, μ_d, μ_s
KT, GT, MU, MU_S = 4, 5, 6, 7
COLUMNS = (KT, GT, MU, MU_S)


def parse_friction(t: dict, key: str) -> tuple[float, Optional[float]]:
    """(μ_d, μ_s or None) of a sliding, rolling or torsion table."""
    mu = non_negative(require(t, key, "friction", "a number ≥ 0"), f"{key}.friction")
    mus = None
    if "static_friction" in t:
        mus = non_negative(t["static_friction"], f"{key}.static_friction")
        if mus < mu:
            raise SceneError(f"{key}.static_friction = {fmt(t['static_friction'])} is smaller than "
                             f"{key}.friction = {fmt(t['friction'])} (the dynamic coefficient); "
                             f"allowed: static_friction ≥ friction")
    return mu, mus


class Sliding(Spring):
    """The linear sliding spring k_t, γ_t with μ_d (``friction``) and μ_s (``static_friction``)."""
    columns: ClassVar[tuple] = COLUMNS

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        q = INERTIA_FACTOR[ctx.dimension]
        check_spring_dt("tangential", self.stiffness, self.stiffness * (1 + q) / (q * ctx.m_eff), ctx, dt)

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list, num) -> tuple:
        """(k_t, γ_t(LAMMPS) = γ_t/m_eff, xmu) of ``gran/hooke/history``."""
        if self.mu_s != self.friction:
            raise ValueError(f"{label}: static_friction = {fmt(self.mu_s)} ≠ friction = {fmt(self.friction)} cannot "
                             f"be exported; LAMMPS gran/hooke/history has one linear spring and one friction "
                             f"coefficient")
        gt_abs = float(self.damping)
        if gt_abs != 0.0 and not uniform(meff_min, meff_max):
            raise ValueError(f"{label}: LAMMPS damps the tangential force per unit reduced mass "
                             f"(m_eff gamma_t v_t), so the constant gamma_t = {fmt(gt_abs)} cannot be exported "
                             f"when the reduced masses differ (m_eff from {fmt(meff_min)} to {fmt(meff_max)})")
        mu = float(self.friction)
        if not (0.0 <= mu <= 1.0e4):
            raise ValueError(f"{label}: friction = {fmt(mu)} outside LAMMPS' xmu range [0, 1e4]")
        gt = gt_abs / (0.5 * (meff_min + meff_max))
        notes.append(f"{label}: k_t = {num(self.stiffness)}, gamma_t = {num(gt_abs)} -> gamma_t(LAMMPS) = "
                     f"gamma_t / m_eff = {num(gt)}, xmu = {num(mu)}")
        return float(self.stiffness), gt, mu


    def lammps_granular(self, label: str, gamma_n, notes: list, num) -> str:
        """``tangential linear_history k_t x μ`` of ``pair_style granular`` against the normal
        dashpot gamma_n [force/velocity] (None: a normal damping that depends on δ)."""
        check_one_friction(label, "tangential", self)
        gt = float(self.damping)
        if gt == 0.0:
            x = 0.0
        elif gamma_n is None or gamma_n == 0.0:
            why = ("depends on the overlap (hertz, tsuji)" if gamma_n is None else "is zero")
            raise ValueError(f"{label}: tangential.damping = {fmt(gt)} cannot be exported: LAMMPS damps the "
                             f"tangential force by x times the normal damping, which here {why}; allowed: "
                             f"tangential.damping = 0, or a linear normal law with damping > 0")
        else:
            x = gt / gamma_n
            notes.append(f"{label}: tangential gamma_t = {num(gt)} = x gamma_n with x = {num(x)}")
        return f"tangential linear_history {num(self.stiffness)} {num(x)} {num(self.friction)}"


def check_one_friction(label: str, part: str, law) -> None:
    """LAMMPS' granular models take one friction coefficient: μ_s must equal μ_d."""
    if law.mu_s != law.friction:
        raise ValueError(f"{label}: {part}.static_friction = {fmt(law.mu_s)} differs from {part}.friction = "
                         f"{fmt(law.friction)}; LAMMPS' granular {part} models have one friction coefficient "
                         f"(remove {part}.static_friction to export)")


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def spring(x0, x1, x2, n0, n1, n2, vt0, vt1, vt2, spin, kt, gt, mu_lim, mu, fn, dt, recip):
    """One update of a tangential spring ξ = (x0, x1, x2) on a contact of normal n moving at v_t;
    returns (ξ', f_t, sliding). The module docstring's update; mu_lim: the coefficient the contact
    must exceed to slide (μ_s after a sticking step, μ_d while sliding), mu: μ_d, fn: the force
    the limit is taken of. The rolling spring is the same update (v_t → v_r).

    Written without branches (selects), so that the staged SIMD pair loop vectorises it; the
    same bits as the branchy form (multiplying by 1.0 where nothing changes). recip: None, and a
    sliding contact's spring is reset with three divisions by k_t; or True, and with one
    reciprocal of k_t and three products (the SIMD loop, bound by its divider, takes this)."""
    xn = x0 * n0 + x1 * n1 + x2 * n2
    old2 = x0 * x0 + x1 * x1 + x2 * x2
    x0 -= xn * n0
    x1 -= xn * n1
    x2 -= xn * n2
    c0 = n1 * x2 - n2 * x1
    c1 = n2 * x0 - n0 * x2
    c2 = n0 * x1 - n1 * x0
    cs = 1.0 - 0.5 * spin * spin
    x0 = cs * x0 + spin * c0
    x1 = cs * x1 + spin * c1
    x2 = cs * x2 + spin * c2
    new2 = x0 * x0 + x1 * x1 + x2 * x2
    sc = np.sqrt(old2 / new2) if new2 > 0.0 else 1.0
    x0 = x0 * sc + vt0 * dt
    x1 = x1 * sc + vt1 * dt
    x2 = x2 * sc + vt2 * dt
    ft0 = -kt * x0 - gt * vt0
    ft1 = -kt * x1 - gt * vt1
    ft2 = -kt * x2 - gt * vt2
    ft2m = ft0 * ft0 + ft1 * ft1 + ft2 * ft2
    fmax = mu * abs(fn)
    flim = mu_lim * abs(fn)
    slide = ft2m > flim * flim
    sc2 = fmax / np.sqrt(ft2m) if slide else 1.0
    ft0 *= sc2
    ft1 *= sc2
    ft2 *= sc2
    if slide and kt > 0.0:
        if recip is None:
            x0 = -(ft0 + gt * vt0) / kt
            x1 = -(ft1 + gt * vt1) / kt
            x2 = -(ft2 + gt * vt2) / kt
        else:
            rkt = 1.0 / kt
            x0 = -(ft0 + gt * vt0) * rkt
            x1 = -(ft1 + gt * vt1) * rkt
            x2 = -(ft2 + gt * vt2) * rkt
    return x0, x1, x2, ft0, ft1, ft2, slide


@njit(**INLINE)
def stiffness(prm, delta, rs, meff):
    """(k_t, γ_t) of the linear spring."""
    return prm[KT], prm[GT]
