"""Rolling resistance: a spring–dashpot on the rolling velocity with a Coulomb limit (Luding,
EJECE 12 (2008) 785, eqs. 15–16; MercuryDPM's choice of the lever a'; validation case 10).

    v_r = a' (ω_i − ω_j) × n,   a' = 2 a_i a_j/(a_i + a_j) (a wall: 2 a_i)

The spring ξ_r is updated like the sliding spring (:func:`dem.laws.sliding.spring`, v_t → v_r),
f_r = −k_r ξ_r − γ_r v_r capped at μ_r |f_n| (μ_r,s to start rolling); torque on i a' n × f_r (on
j the opposite). Keys: ``stiffness`` k_r [force/length], ``damping`` γ_r [force/velocity],
``friction`` μ_r, ``static_friction`` μ_r,s ≥ μ_r. History ξ_r (3 columns). Elastic energy
½ k_r |ξ_r|². Time step: ω·dt ≤ 1 with ω² = (a'/a)² k_r/(q m_eff) (relative rotation of inertia
q m_eff a², q = I/(m a²); a'/a = 1 for equal spheres, 2 at a wall). LAMMPS: not by gran/hooke;
``pair_style granular`` ``rolling sds 4k_r 4γ_r 2μ_r``: LAMMPS' rolling velocity and torque lever
are R* = a'/2, so its spring displacement is half ours and its force twice ours for one torque.
"""
from __future__ import annotations

from typing import ClassVar

from dem.jit import INLINE, njit
from dem.state import INERTIA_FACTOR

from dem.validate import fmt

from .base import PairContext, Spring, check_spring_dt, uniform
from .sliding import check_one_friction, spring

NAME = "rolling"
KEYS = ("stiffness", "damping", "friction", "static_friction")
#: parameter-table columns: k_r, γ_r, μ_r, μ_r,s
KR, GR, MUR, MUR_S = 8, 9, 10, 11
COLUMNS = (KR, GR, MUR, MUR_S)
#: history columns of this part: ξ_r
HISTORY = 3


class Resistance(Spring):
    """A rolling or torsion resistance: stiffness, damping, μ_d and μ_s (None: μ_d)."""
    part: ClassVar[str] = NAME
    columns: ClassVar[tuple] = COLUMNS

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        q = INERTIA_FACTOR[ctx.dimension]
        lever = 2.0 if ctx.wall else 1.0
        check_spring_dt(self.part, self.stiffness, lever ** 2 * self.stiffness / (q * ctx.m_eff), ctx, dt)

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list, num):
        raise ValueError(f"{label}: {self.part} resistance cannot be exported; LAMMPS gran/hooke/history "
                         f"has no {self.part} spring (remove the {self.part} table)")


    def lammps_granular(self, label: str, rs: tuple, notes: list, num) -> str:
        """``rolling sds 4k 4γ 2μ`` (the module docstring), or for torsion ``twisting sds k a'² γ a'² μ a'``
        (LAMMPS' twisting has no lever: its spring is an angle, its torque limit μ |f_n|)."""
        check_one_friction(label, self.part, self)
        if self.part == "rolling":
            return f"rolling sds {num(4.0 * self.stiffness)} {num(4.0 * self.damping)} {num(2.0 * self.friction)}"
        if not uniform(*rs):
            raise ValueError(f"{label}: torsion cannot be exported when R* spans {fmt(rs[0])} to {fmt(rs[1])}: "
                             f"LAMMPS' twisting spring acts on the angle with one coefficient per type pair, and "
                             f"ours on the arc a' = 2R* times it (k_twist = k_o a'^2); use one radius per species")
        ap = 2.0 * rs[0]
        notes.append(f"{label}: torsion lever a' = 2R* = {num(ap)}: twisting k = k_o a'^2, gamma = gamma_o a'^2, "
                     f"mu = mu_o a'")
        return (f"twisting sds {num(self.stiffness * ap * ap)} {num(self.damping * ap * ap)} "
                f"{num(self.friction * ap)}")


class Rolling(Resistance):
    pass


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def torque(prm, h, o, of, n0, n1, n2, dw0, dw1, dw2, ap, spin, fy, dt):
    """The rolling spring of one contact (ξ_r in h[o:o+3]; its sliding flag in h[of] when of ≥ 0,
    i.e. with static friction); returns the torque a' n × f_r on i (dw = ω_i − ω_j)."""
    mlim = prm[MUR]
    if of >= 0:
        if h[of] < 0.5:
            mlim = prm[MUR_S]
    y0, y1, y2, fr0, fr1, fr2, sl = spring(
        h[o], h[o + 1], h[o + 2], n0, n1, n2,
        ap * (dw1 * n2 - dw2 * n1), ap * (dw2 * n0 - dw0 * n2), ap * (dw0 * n1 - dw1 * n0),
        spin, prm[KR], prm[GR], mlim, prm[MUR], fy, dt, None)
    h[o] = y0
    h[o + 1] = y1
    h[o + 2] = y2
    if of >= 0:
        h[of] = 1.0 if sl else 0.0
    return ap * (n1 * fr2 - n2 * fr1), ap * (n2 * fr0 - n0 * fr2), ap * (n0 * fr1 - n1 * fr0)


@njit(**INLINE)
def energy(prm, h, o):
    return 0.5 * prm[KR] * (h[o] ** 2 + h[o + 1] ** 2 + h[o + 2] ** 2)
