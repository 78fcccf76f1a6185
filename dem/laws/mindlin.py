"""The Hertz–Mindlin sliding spring (``tangential.mindlin = true``; validation case 7).

    k_t = 8 G* √(R* δ),   1/G* = 2 · 2(2 − ν)(1 + ν)/E,   γ_t = 2√(5/6) |β| √(m_eff k_t)

with E, ν and the restitution r (β = ln r/√(ln² r + π²)) of the Hertz normal law, which must be
given by (youngs_modulus, poisson_ratio) (LIGGGHTS ``normal_model_hertz.h``; Mindlin 1949). For one
material k_t/(dF_n/dδ) = 2(1 − ν)/(2 − ν). The spring update and the Coulomb limits are those of
:mod:`dem.laws.sliding`. Elastic energy ½ k_t(δ) |ξ|². No fixed time-step limit of its own (k_t
grows with δ; the Hertz law's Rayleigh-time check covers it). LAMMPS: not by the gran styles;
``pair_style granular`` ``tangential mindlin 8G* x μ`` (LAMMPS multiplies k_t by a = √(R*δ)) with
x = 2√(G*/E*): LAMMPS' tangential damping is x times the normal (Tsuji) one, D √(m_eff K √δ).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import fmt

from .base import PairContext
from .hertz import hertz_beta
from .sliding import MU, MU_S, check_one_friction

#: parameter-table columns: k_t = KT_HM √(R* δ) (= 8 G*), γ_t = GT_HM √(m_eff k_t)
KT_HM, GT_HM = 25, 26
COLUMNS = (KT_HM, GT_HM)


def shear_modulus_effective(youngs_modulus: float, poisson_ratio: float) -> float:
    """G* of two bodies of one material: 1/G* = 2 · 2(2 − ν)(1 + ν)/E (validation case 7)."""
    return youngs_modulus / (4.0 * (2.0 - poisson_ratio) * (1.0 + poisson_ratio))


@dataclass(frozen=True)
class Mindlin:
    friction: float                           # μ_d [-]
    static_friction: Optional[float] = None   # μ_s [-]
    mindlin: ClassVar[bool] = True
    stiffness: ClassVar[None] = None
    damping: ClassVar[None] = None

    @classmethod
    def parse_rest(cls, t: dict, key: str, normal, mu: float, mus: Optional[float]) -> "Mindlin":
        for k in ("stiffness", "damping"):
            if k in t:
                raise SceneError(f"{key}.{k} = {fmt(t[k])} is not taken with {key}.mindlin = true (the "
                                 f"Hertz–Mindlin spring k_t = 8 G* √(R* δ) and its damping follow from "
                                 f"the normal law's youngs_modulus, poisson_ratio and restitution); "
                                 f"remove {key}.{k}")
        if normal is None or normal.law != "hertz" or normal.youngs_modulus is None:
            raise SceneError(f"{key}.mindlin = true needs a hertz normal law given by youngs_modulus "
                             f"and poisson_ratio (G* comes from them); the normal law here is "
                             f"{fmt(normal.law if normal else None)}"
                             + ("" if normal is None or normal.law != "hertz" else " given by stiffness"))
        return cls(mu, mus)

    @property
    def mu_s(self) -> float:
        return self.friction if self.static_friction is None else self.static_friction

    def to_dict(self) -> dict:
        d = {"mindlin": True, "friction": self.friction}
        if self.static_friction is not None:
            d["static_friction"] = self.static_friction
        return d

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        return None

    def fill_row(self, row, normal=None) -> None:
        row[KT_HM] = 8.0 * shear_modulus_effective(normal.youngs_modulus, normal.poisson_ratio)
        row[GT_HM] = 2.0 * math.sqrt(5.0 / 6.0) * hertz_beta(normal.restitution)
        row[MU] = self.friction
        row[MU_S] = self.mu_s

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list, num):
        raise ValueError(f"{label}: the Hertz–Mindlin sliding spring cannot be exported; LAMMPS "
                         f"gran/hooke/history has one linear spring and one friction coefficient")


    def lammps_granular(self, label: str, normal, notes: list, num) -> str:
        """``tangential mindlin k_t x μ``: k_t = 8 G*, x = γ_t/γ_n = 2√(G*/E*) (both ∝ √(m_eff k √δ))."""
        check_one_friction(label, "tangential", self)
        g = shear_modulus_effective(normal.youngs_modulus, normal.poisson_ratio)
        x = 2.0 * math.sqrt(g / normal.effective_modulus)
        notes.append(f"{label}: mindlin k_t = 8 G* = {num(8.0 * g)} (times sqrt(R* delta) in LAMMPS), damping "
                     f"x = 2 sqrt(G*/E*) = {num(x)} of the normal (tsuji) damping")
        return f"tangential mindlin {num(8.0 * g)} {num(x)} {num(self.friction)}"


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def stiffness(prm, delta, rs, meff):
    """(k_t, γ_t) = (8 G* √(R* δ), 2√(5/6)|β| √(m_eff k_t))."""
    kt = prm[KT_HM] * np.sqrt(delta * rs)
    return kt, prm[GT_HM] * np.sqrt(meff * kt)
