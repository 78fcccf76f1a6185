"""Hertz's normal law with a velocity-independent restitution (validation cases 5, 6, 35).

    f = K δ^{3/2} + D √(m_eff K √δ) δ̇,   K = (4/3) E* √R*   or K given [force/length^{3/2}],

with R* = a_i a_j/(a_i + a_j) (a wall: a_i), E* = E/(2(1 − ν²)) for two bodies of one material
(a wall too), D = √5 |β|, β = ln r/√(ln² r + π²): the damping of Tsuji, Tanaka & Ishida (1992)
in the form that gives the restitution r at every impact speed (Antypov & Elliott, EPL 94 (2011)
50004; validation case 6). Elastic energy (2/5) K δ^{5/2}.

Time step: with (E, ν), dt ≤ 0.3 t_R, the Rayleigh time t_R = π a √(ρ/G)/(0.1631 ν + 0.8766)
of the smallest particle (G = E/(2(1 + ν)); validation case 35, common practice 0.1–0.3 t_R);
with K alone, dt ≤ t_c/10 of the fastest collision a run accepts, the one whose δ_max reaches
HERTZ_OVERLAP_LIMIT of the radius, t_c = 2.94327 δ_max/v (validation case 5).
Event-driven rule: the constant restitution r. LAMMPS: not by the gran styles; ``pair_style
granular`` ``hertz k_n e' damping tsuji`` with k_n = (4/3) E* (or K/√R* for one R* per type pair)
and e' the argument whose Tsuji polynomial α(e') (LAMMPS turns its damping argument into α by it)
equals D: the same force, f = k_n √(R*δ) δ + α √(m_eff k_n √(R*δ)) δ̇.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import check_keys, fmt, in_range, positive, require

from .base import DT_FRACTION, PairContext, uniform

NAME = "hertz"
KEYS = ("law", "stiffness", "youngs_modulus", "poisson_ratio", "restitution")
#: parameter-table columns: K = HZ_K + HZ_KR √R*, D
HZ_K, HZ_KR, HZ_D = 16, 17, 18
COLUMNS = (HZ_K, HZ_KR, HZ_D)
#: the run is refused when dt > RAYLEIGH_FRACTION · t_R (Rayleigh time of the smallest particle;
#: validation case 35 quotes dt = 0.1–0.3 t_R as common practice, we refuse above 0.3)
RAYLEIGH_FRACTION = 0.3
#: K given without (E, ν): dt ≤ t_c/10 of the fastest collision a run accepts, the one whose
#: δ_max reaches HERTZ_OVERLAP_LIMIT of the radius (a run stops there)
HERTZ_OVERLAP_LIMIT = 0.5
#: ∫_0^1 dx/√(1 − x^{5/2}) · 2: t_c = HERTZ_TC_FACTOR δ_max/v (validation case 5)
HERTZ_TC_FACTOR = 2.94327


def rayleigh_time(radius: float, density: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """t_R = π a √(ρ/G)/(0.1631 ν + 0.8766), G = E/(2(1 + ν)) [time] (validation case 35)."""
    g = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius * math.sqrt(density / g) / (0.1631 * poisson_ratio + 0.8766)


#: LAMMPS' Tsuji polynomial α(e) = Σ c_k e^k (pair_style granular, damping tsuji; Tsuji, Tanaka &
#: Ishida, Powder Technol. 71 (1992) 239): the coefficient of √(m_eff k_n a) δ̇ it damps with
TSUJI_POLY = (1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218)
#: α decreases monotonically on this interval (from 89.3 to -0.031): every D ≥ 0 has one argument
TSUJI_INTERVAL = (-1.0, 1.1)


def tsuji_alpha(e: float) -> float:
    """α(e) of LAMMPS' Tsuji damping (its argument e is nominally a restitution)."""
    return sum(c * e ** k for k, c in enumerate(TSUJI_POLY))


def tsuji_argument(d: float) -> float:
    """The argument e in TSUJI_INTERVAL with α(e) = d (bisection to the last bit)."""
    lo, hi = TSUJI_INTERVAL
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if tsuji_alpha(mid) > d:
            lo = mid
        else:
            hi = mid
    return lo if abs(tsuji_alpha(lo) - d) <= abs(tsuji_alpha(hi) - d) else hi


def hertz_beta(restitution: float) -> float:
    """|β| = −ln r/√(ln² r + π²): the damping ratio of the mapped linear oscillator (case 6)."""
    lr = math.log(restitution)
    return -lr / math.sqrt(lr * lr + math.pi ** 2)


@dataclass(frozen=True)
class Hertz:
    """Hertz given by ``stiffness`` K, or by (``youngs_modulus`` E, ``poisson_ratio`` ν); and r."""
    stiffness: Optional[float]        # K [force/length^{3/2}]
    restitution: float                # r [-]
    youngs_modulus: Optional[float] = None   # E [force/length²]
    poisson_ratio: Optional[float] = None    # ν [-]
    law: ClassVar[str] = NAME

    @classmethod
    def parse(cls, t: dict, key: str) -> "Hertz":
        check_keys(t, key, KEYS, context=' with law = "hertz"')
        r = in_range(require(t, key, "restitution", "a number in (0, 1]"), f"{key}.restitution",
                     lo=0.0, hi=1.0, lo_closed=False)
        given = tuple(k for k in ("stiffness", "youngs_modulus", "poisson_ratio") if k in t)
        if given == ("stiffness",):
            return cls(positive(t["stiffness"], f"{key}.stiffness"), r)
        if given == ("youngs_modulus", "poisson_ratio"):
            e = positive(t["youngs_modulus"], f"{key}.youngs_modulus")
            nu = in_range(t["poisson_ratio"], f"{key}.poisson_ratio", lo=-1.0, hi=0.5, lo_closed=False,
                          hi_closed=False)
            return cls(None, r, e, nu)
        raise SceneError(f"{key} = {fmt(t)}: a hertz normal law must be given as exactly one of "
                         f"stiffness (f = K δ^(3/2)) or (youngs_modulus, poisson_ratio); given: "
                         f"({', '.join(given) if given else 'none of them'})")

    def to_dict(self) -> dict:
        d = {"law": NAME}
        if self.stiffness is not None:
            d["stiffness"] = self.stiffness
        else:
            d.update(youngs_modulus=self.youngs_modulus, poisson_ratio=self.poisson_ratio)
        d["restitution"] = self.restitution
        return d

    @property
    def effective_modulus(self) -> Optional[float]:
        """E* = E/(2(1 − ν²)) for two bodies of this material (a wall too) [force/length²]."""
        if self.youngs_modulus is None:
            return None
        return self.youngs_modulus / (2.0 * (1.0 - self.poisson_ratio ** 2))

    def restitution_at(self, m_eff: float) -> float:
        return self.restitution

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        if self.youngs_modulus is not None:
            t_r = min(rayleigh_time(a_min, rho, self.youngs_modulus, self.poisson_ratio)
                      for a_min, _, rho in ctx.species)
            if dt > RAYLEIGH_FRACTION * t_r:
                raise SceneError(
                    f"run.dt = {fmt(dt)} is larger than {RAYLEIGH_FRACTION} t_R = {fmt(RAYLEIGH_FRACTION * t_r)} "
                    f"for {ctx.label}: the Rayleigh time of its smallest particle is t_R = π a √(ρ/G)/"
                    f"(0.1631 ν + 0.8766) = {fmt(t_r)}; allowed: run.dt ≤ {RAYLEIGH_FRACTION} t_R")
            return
        amax = max(a_max for _, a_max, _ in ctx.species)
        dlim = HERTZ_OVERLAP_LIMIT * amax
        tc = HERTZ_TC_FACTOR * math.sqrt(5.0 * ctx.m_eff / (4.0 * self.stiffness)) * dlim ** -0.25
        if dt > DT_FRACTION * tc:
            raise SceneError(
                f"run.dt = {fmt(dt)} is larger than t_c/10 = {fmt(DT_FRACTION * tc)} for the hertz pair "
                f"[{fmt(ctx.pair[0])}, {fmt(ctx.pair[1])}] of interactions[{ctx.index}] ({ctx.why}): t_c = "
                f"{fmt(tc)} is the duration of the fastest collision a run accepts (δ_max = {HERTZ_OVERLAP_LIMIT} "
                f"a, where a run stops) at m_eff = {fmt(ctx.m_eff)}; allowed: run.dt ≤ t_c/10 (or give "
                f"youngs_modulus and poisson_ratio for the Rayleigh-time check)")

    def fill_row(self, row) -> None:
        if self.stiffness is not None:
            row[HZ_K] = self.stiffness
        else:
            row[HZ_KR] = 4.0 / 3.0 * self.effective_modulus
        row[HZ_D] = math.sqrt(5.0) * hertz_beta(self.restitution)

    def event_rule(self, row, kev) -> None:
        """The restitution does not depend on the impact speed: a constant r."""
        row[kev.T_R] = self.restitution

    def check_event(self, ctx: PairContext) -> None:
        return None

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list):
        raise ValueError(f"{label}: normal law {NAME!r} cannot be exported; LAMMPS gran/hooke is the "
                         f"linear spring-dashpot (law = \"linear\")")

    def lammps_granular(self, label: str, meff: tuple, rs: tuple, notes: list, num) -> tuple:
        """(normal-model arguments of ``pair_style granular``, None) for pairs whose R* span rs:
        ``hertz k_n e' damping tsuji`` (``damping velocity`` with 0 when r = 1). None: the normal
        damping depends on δ (a constant tangential dashpot cannot be expressed against it)."""
        if self.stiffness is not None:
            if not uniform(*rs):
                raise ValueError(f"{label}: normal.stiffness = {fmt(self.stiffness)} gives f = K δ^(3/2) for every "
                                 f"pair, but LAMMPS' hertz is f = k_n √(R* δ) δ with one k_n per type pair, and R* "
                                 f"here spans {fmt(rs[0])} to {fmt(rs[1])}; give youngs_modulus and poisson_ratio "
                                 f"(K = 4/3 E* √R*), or one radius per species")
            kn = self.stiffness / math.sqrt(rs[0])
            src = f"K/sqrt(R*) = {num(self.stiffness)}/sqrt({num(rs[0])})"
        else:
            kn = 4.0 / 3.0 * self.effective_modulus
            src = f"(4/3) E* = (4/3) E/(2(1 - nu^2)), E = {num(self.youngs_modulus)}, nu = {num(self.poisson_ratio)}"
        d = math.sqrt(5.0) * hertz_beta(self.restitution)
        if d == 0.0:
            notes.append(f"{label}: hertz k_n = {src} = {num(kn)}; r = 1: no damping")
            return f"hertz {num(kn)} 0.0 damping velocity", None
        e = tsuji_argument(d)
        notes.append(f"{label}: hertz k_n = {src} = {num(kn)}; damping D = sqrt(5)|beta(r = {num(self.restitution)})| "
                     f"= {num(d)}, passed as tsuji argument {num(e)} (not a restitution: LAMMPS' Tsuji polynomial "
                     f"of it is D, {num(tsuji_alpha(e))})")
        return f"hertz {num(kn)} {num(e)} damping tsuji", None


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def force(prm, h, o, delta, vn, meff, rs, a12):
    """(f_n, f_y) = (K δ^{3/2} − D √(m_eff K √δ) v_n, the same), K = k0 + kr √R*."""
    kk = prm[HZ_K] + prm[HZ_KR] * np.sqrt(rs)
    sd = np.sqrt(delta)
    fn = kk * delta * sd - prm[HZ_D] * np.sqrt(meff * kk * sd) * vn
    return fn, fn


@njit(**INLINE)
def energy(prm, h, o, delta, meff, rs, a12):
    """(2/5) K δ^{5/2} [energy]."""
    kk = prm[HZ_K] + prm[HZ_KR] * np.sqrt(rs)
    return 0.4 * kk * delta * delta * np.sqrt(delta)
