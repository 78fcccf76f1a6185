"""Luding's hysteretic elasto-plastic adhesive normal law (validation case 11).

Luding, Granular Matter 10 (2008) 235; the implementation follows MercuryDPM's
``LinearPlasticViscoelasticNormalSpecies`` reading. Parameters: k1 (loading), k̂2 = k2_max
(un/reloading at δ_max ≥ δ*), kc (adhesion) [force/length], φ_f (plasticity depth, a fraction
of a12 = 2 a_i a_j/(a_i + a_j)) [-], γ (dashpot) [force/velocity]. With δ* = k̂2/(k̂2 − k1) φ_f a12:

    k2(δ_max) = k1 + (k̂2 − k1) δ_max/δ*  (k̂2 for δ_max ≥ δ*),   δ0 = (1 − k1/k2) δ_max
    loading (δ ≥ δ_max):        f = k1 δ (δ_max follows δ); above δ*: f = k̂2 (δ − φ_f a12)
    un/reloading:               f = k2 (δ − δ0)
    adhesive (k2 line < −kc δ): f = −kc δ, δ_max reset so the k2(δ_max) line passes through it

plus the dashpot −γ v_n. The Coulomb limits of the sliding, rolling and torsion springs use the
adhesion-shifted f_n + kc δ. History: δ_max (one column). Elastic energy ½ k2 (δ − δ0)², what
unloading along the current k2 line gives back. Time step: dt ≤ t_c/10 of the stiffest branch
(k̂2, γ) and η·dt ≤ DAMPING_STEP_LIMIT. No event-driven rule; not exported to LAMMPS.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dem import species as sp
from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import check_keys, fmt, in_range, non_negative, positive, require

from .base import PairContext
from .linear import check_dt_damped

NAME = "luding"
KEYS = ("law", "k1", "k2_max", "kc", "phi_f", "damping")
#: parameter-table columns: k1, k̂2, kc, φ_f, γ and δ*/a12 = k̂2/(k̂2 − k1) φ_f
LU_K1, LU_K2, LU_KC, LU_PHI, LU_G, LU_DSF = 19, 20, 21, 22, 23, 24
COLUMNS = (LU_K1, LU_K2, LU_KC, LU_PHI, LU_G, LU_DSF)
#: stands for δ* = ∞ when k̂2 = k1 (no plasticity); finite, as the kernels assume no infinities
NO_PLASTIC_LIMIT = 1.0e250
#: history columns of this law: δ_max
HISTORY = 1


@dataclass(frozen=True)
class Luding:
    k1: float
    k2_max: float
    kc: float
    phi_f: float
    damping: float
    law: ClassVar[str] = NAME

    @classmethod
    def parse(cls, t: dict, key: str) -> "Luding":
        check_keys(t, key, KEYS, context=' with law = "luding"')
        k1 = positive(require(t, key, "k1", "a number > 0"), f"{key}.k1")
        k2 = positive(require(t, key, "k2_max", "a number ≥ k1"), f"{key}.k2_max")
        if k2 < k1:
            raise SceneError(f"{key}.k2_max = {fmt(t['k2_max'])} is smaller than {key}.k1 = {fmt(t['k1'])}; "
                             f"allowed: k2_max ≥ k1 (k1/k2_max in (0, 1]; k2_max = k1 is elastic)")
        kc = non_negative(require(t, key, "kc", "a number ≥ 0"), f"{key}.kc")
        phi = in_range(require(t, key, "phi_f", "a number in (0, 1)"), f"{key}.phi_f", lo=0.0, hi=1.0,
                       lo_closed=False, hi_closed=False)
        g = non_negative(t.get("damping", 0.0), f"{key}.damping")
        return cls(k1, k2, kc, phi, g)

    def to_dict(self) -> dict:
        return {"law": NAME, "k1": self.k1, "k2_max": self.k2_max, "kc": self.kc, "phi_f": self.phi_f,
                "damping": self.damping}

    def stiffness_damping(self, m_eff: float) -> tuple[float, float]:
        """(k̂2, γ): the stiffest branch."""
        return self.k2_max, self.damping

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        check_dt_damped(sp.time_step_limit_time(self.k2_max, self.damping, ctx.m_eff), self.damping, ctx, dt)

    def fill_row(self, row) -> None:
        row[LU_K1], row[LU_K2], row[LU_KC], row[LU_PHI], row[LU_G] = (self.k1, self.k2_max, self.kc,
                                                                     self.phi_f, self.damping)
        row[LU_DSF] = self.k2_max / (self.k2_max - self.k1) * self.phi_f if self.k2_max > self.k1 \
            else NO_PLASTIC_LIMIT

    def restitution_at(self, m_eff: float):
        raise ValueError("the luding law has no single restitution (it depends on the impact speed "
                         "and on the contact's history)")

    event_rule = None   # no event-driven rule (the event engine refuses the law)

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list):
        raise ValueError(f"{label}: normal law {NAME!r} cannot be exported; LAMMPS gran/hooke is the "
                         f"linear spring-dashpot (law = \"linear\"), and no LAMMPS pair style has Luding's "
                         f"elasto-plastic adhesive law")

    def lammps_granular(self, label: str, meff: tuple, rs: tuple, notes: list, num):
        raise ValueError(f"{label}: normal.law = {NAME!r} cannot be exported: no LAMMPS pair style has Luding's "
                         f"elasto-plastic adhesive law (loading stiffness k1, unloading k2 growing with the "
                         f"largest overlap, adhesion kc); pair_style granular's hooke, hertz, dmt and jkr are "
                         f"elastic")


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def hysteresis(k1, k2h, kc, phi, dsf, delta, a12, dm):
    """Luding's hysteretic elasto-plastic adhesive force f_hys (no dashpot) and the new δ_max
    (the branches of the module docstring; the adhesive branch's δ_max is the root of
    c dm² − c δ dm − (k1 + kc) δ = 0 with c = (k̂2 − k1)/δ*, as k2 itself depends on δ_max)."""
    dstar = dsf * a12
    if delta >= dm:
        if delta <= dstar:
            return k1 * delta, delta
        return k2h * (delta - phi * a12), dstar
    if dm >= dstar:
        k2 = k2h
        d0 = phi * a12
    else:
        k2 = k1 + (k2h - k1) * dm / dstar
        d0 = (1.0 - k1 / k2) * dm
    f = k2 * (delta - d0)
    if f > -kc * delta:
        return f, dm
    c = (k2h - k1) / dstar
    dmn = 0.5 * delta + np.sqrt(0.25 * delta * delta + (k1 + kc) * delta / c)
    if dmn > dstar:
        dmn = dstar
    return -kc * delta, dmn


@njit(**INLINE)
def force(prm, h, o, delta, vn, meff, rs, a12):
    """(f_n, f_y) = (f_hys − γ v_n, f_n + kc δ); δ_max (h[o]) updated."""
    fh, dm = hysteresis(prm[LU_K1], prm[LU_K2], prm[LU_KC], prm[LU_PHI], prm[LU_DSF], delta, a12, h[o])
    h[o] = dm
    fn = fh - prm[LU_G] * vn
    return fn, fn + prm[LU_KC] * delta


@njit(**INLINE)
def energy(prm, h, o, delta, meff, rs, a12):
    """½ k2 (δ − δ0)² of the current un/reloading line [energy]."""
    dm = h[o]
    k1 = prm[LU_K1]
    dstar = prm[LU_DSF] * a12
    if dm >= dstar:
        k2 = prm[LU_K2]
        d0 = prm[LU_PHI] * a12
    else:
        k2 = k1 + (prm[LU_K2] - k1) * dm / dstar
        d0 = (1.0 - k1 / k2) * dm
    return 0.5 * k2 * (delta - d0) ** 2
