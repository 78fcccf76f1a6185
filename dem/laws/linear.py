"""The linear spring–dashpot normal law, f = k δ + γ δ̇ (validation cases 1–3).

Given either as (stiffness k [force/length], damping γ [force/velocity]), the same for every
particle pair of the species, or as (restitution r, contact_time t_c [time]), resolved per pair
from its own reduced mass m_eff = m_i m_j/(m_i + m_j) (a wall: m_i) so that r and t_c hold for
every pair of sizes (``dem.species.stiffness_damping_per_meff``):

    ω0² = k/m_eff,  η = γ/(2 m_eff),  ω = √(ω0² − η²),  t_c = π/ω,  r = exp(−η t_c)
    k = m_eff (π²/t_c² + η²),  γ = 2 m_eff η  with  η = −ln r / t_c

Sources: Luding, Eur. J. Environ. Civ. Eng. 12 (2008) 785; MercuryDPM
``LinearViscoelasticNormalSpecies``.

Table columns: k = K_ABS + K_PER·m_eff, γ = G_ABS + G_PER·m_eff. Elastic energy ½ k δ².
Time step: dt ≤ t_c/10 at the smallest m_eff of the pair, and η·dt ≤ DAMPING_STEP_LIMIT.
Event-driven rule: r (given), or r = exp(−η π/ω) of each colliding pair's m_eff (mode 1).
LAMMPS: ``gran/hooke`` k_n and γ_n = γ/m_eff (LAMMPS damps per unit reduced mass); ``pair_style
granular`` ``hooke k γ damping velocity`` (any masses), or ``hooke k damping mass_velocity`` with
γ = γ_per·m_eff for (r, t_c) (one m_eff per type pair, which k needs).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

from dem import species as sp
from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import check_keys, fmt, in_range, non_negative, positive

from .base import DT_FRACTION, PairContext, lammps_number as _num, uniform

NAME = "linear"
KEYS = ("law", "stiffness", "damping", "restitution", "contact_time")
#: parameter-table columns
K_ABS, K_PER, G_ABS, G_PER = 0, 1, 2, 3
COLUMNS = (K_ABS, K_PER, G_ABS, G_PER)
#: largest η·dt (η = γ/(2 m_eff)) accepted: beyond it the restitution of a strongly damped contact
#: is off by more than 1 % even at a favourable contact phase (r = 0.01 needs dt ≤ t_c/92). The
#: error also depends on where in a step the contact starts and ends: averaged over phases it is
#: -1 % for r = 0.1 at t_c/50 (η·dt = 0.046), up to 9 % at the worst phase (docs/performance.md)
DAMPING_STEP_LIMIT = 0.05


@dataclass(frozen=True)
class Linear:
    """f = k δ + γ δ̇: (stiffness, damping) given, or (restitution, contact_time) (the others None)."""
    stiffness: Optional[float]     # k [force/length]
    damping: Optional[float]       # γ [force/velocity]
    restitution: Optional[float]   # r [-]
    contact_time: Optional[float]  # t_c [time]
    law: ClassVar[str] = NAME

    @classmethod
    def parse(cls, t: dict, key: str) -> "Linear":
        check_keys(t, key, KEYS, context=' with law = "linear"')
        given = tuple(k for k in KEYS[1:] if k in t)
        if given == ("stiffness", "damping"):
            return cls(positive(t["stiffness"], f"{key}.stiffness"), non_negative(t["damping"], f"{key}.damping"),
                       None, None)
        if given == ("restitution", "contact_time"):
            r = in_range(t["restitution"], f"{key}.restitution", lo=0.0, hi=1.0, lo_closed=False)
            return cls(None, None, r, positive(t["contact_time"], f"{key}.contact_time"))
        raise SceneError(f"{key} = {fmt(t)}: a linear normal law must be given as exactly one of "
                         f"(stiffness, damping) or (restitution, contact_time); given: "
                         f"({', '.join(given) if given else 'none of them'})")

    def to_dict(self) -> dict:
        if self.stiffness is not None:
            return {"law": NAME, "stiffness": self.stiffness, "damping": self.damping}
        return {"law": NAME, "restitution": self.restitution, "contact_time": self.contact_time}

    def stiffness_damping(self, m_eff: float) -> tuple[float, float]:
        """(k, γ) for a contact of reduced mass m_eff (a wall contact: m_eff = particle mass)."""
        if self.stiffness is not None:
            return self.stiffness, self.damping
        return sp.stiffness_damping_from(self.restitution, self.contact_time, m_eff)

    def contact_time_limit(self, m_eff: float) -> float:
        """The contact time the dt check uses: t_c = π/ω of (k, γ) at m_eff (π/ω0 for an
        over-damped contact, which has no t_c), or the given t_c [time]."""
        if self.stiffness is not None:
            return sp.time_step_limit_time(self.stiffness, self.damping, m_eff)
        return self.contact_time

    def restitution_at(self, m_eff: float) -> float:
        """r of a contact of reduced mass m_eff (0 when over-damped)."""
        if self.restitution is not None:
            return self.restitution
        return sp.restitution_contact_time(self.stiffness, self.damping, m_eff)[0]

    def check_dt(self, ctx: PairContext, dt: float) -> None:
        """dt ≤ t_c/10 and η·dt ≤ DAMPING_STEP_LIMIT at the pair's smallest reduced mass."""
        check_dt_damped(self.contact_time_limit(ctx.m_eff), self.stiffness_damping(ctx.m_eff)[1], ctx, dt)

    def fill_row(self, row) -> None:
        if self.stiffness is not None:
            row[K_ABS] = self.stiffness
            row[G_ABS] = self.damping
        else:
            row[K_PER], row[G_PER] = sp.stiffness_damping_per_meff(self.restitution, self.contact_time)

    def event_rule(self, row, kev) -> None:
        """The event engine's collision-table row (``dem._kernels.event``): r given, or mode 1 with
        (k, γ) (r = exp(−η π/ω) of each colliding pair's m_eff: the soft engine's restitution)."""
        if self.restitution is not None:
            row[kev.T_R] = self.restitution
        else:
            row[kev.T_MODE] = 1.0
            row[kev.T_K] = self.stiffness
            row[kev.T_GAMMA] = self.damping

    def check_event(self, ctx: PairContext) -> None:
        """Event engine: a (k, γ) law over-damped at the pair's smallest m_eff has r = 0."""
        if self.stiffness is None:
            return
        r, _ = sp.restitution_contact_time(self.stiffness, self.damping, ctx.m_eff)
        if not r > 0.0:
            i = ctx.index
            raise SceneError(
                f"interactions[{i}].normal = {{stiffness = {fmt(self.stiffness)}, damping = "
                f"{fmt(self.damping)}}} is over-damped for the pair [{fmt(ctx.pair[0])}, {fmt(ctx.pair[1])}] "
                f"({ctx.why}) at m_eff = {fmt(ctx.m_eff)}: restitution 0, no rebound, which the event engine "
                f"cannot run (inelastic collapse); give interactions[{i}].event.restitution in (0, 1]")

    def lammps(self, label: str, meff_min: float, meff_max: float, notes: list) -> tuple[float, float]:
        """(k_n, γ_n) of ``pair_style gran/hooke`` for pairs whose m_eff span [meff_min, meff_max]:
        LAMMPS damps per unit reduced mass (F = k δ − m_eff γ_n v_n), and takes one k_n."""
        same = uniform(meff_min, meff_max)
        spread = f"m_eff from {fmt(meff_min)} to {fmt(meff_max)}"
        meff = 0.5 * (meff_min + meff_max)
        if self.stiffness is not None:
            kn = float(self.stiffness)
            gam = float(self.damping or 0.0)
            if gam != 0.0 and not same:
                raise ValueError(f"{label}: LAMMPS gran/hooke damps per unit reduced mass "
                                 f"(F = k delta - m_eff gamma_n v_n), so the constant dashpot gamma = {fmt(gam)} "
                                 f"cannot be exported when the reduced masses of the pairs differ ({spread})")
            gn = gam / meff
            notes.append(f"{label}: k = {_num(kn)}, gamma = {_num(gam)} [force/velocity] -> "
                         f"gamma_n(LAMMPS) = gamma / m_eff = {_num(gam)} / {_num(meff)} = {_num(gn)}")
            return kn, gn
        if not same:
            raise ValueError(f"{label}: a law given as (restitution, contact_time) has k and gamma "
                             f"proportional to m_eff, but LAMMPS gran/hooke takes one k_n for all pairs; "
                             f"it cannot be exported when the reduced masses differ ({spread})")
        k_per, g_per = sp.stiffness_damping_per_meff(self.restitution, self.contact_time)
        kn = k_per * meff
        notes.append(f"{label}: r = {_num(self.restitution)}, t_c = {_num(self.contact_time)}, m_eff = {_num(meff)} "
                     f"-> k = {_num(kn)}, gamma = {_num(g_per * meff)}, gamma_n(LAMMPS) = gamma / m_eff = {_num(g_per)}")
        return kn, g_per


    def lammps_granular(self, label: str, meff: tuple, rs: tuple, notes: list, num) -> tuple:
        """(normal-model arguments of ``pair_style granular``, the dashpot γ [force/velocity] of
        every pair of the type pair) for pairs whose m_eff span meff."""
        if self.stiffness is not None:
            g = float(self.damping or 0.0)
            return f"hooke {num(self.stiffness)} {num(g)} damping velocity", g
        if not uniform(*meff):
            raise ValueError(f"{label}: normal = {{restitution = {fmt(self.restitution)}, contact_time = "
                             f"{fmt(self.contact_time)}}} makes k proportional to each pair's m_eff, but LAMMPS "
                             f"takes one k_n per type pair and m_eff here spans {fmt(meff[0])} to {fmt(meff[1])}; "
                             f"give (stiffness, damping), or species of one size each")
        k_per, g_per = sp.stiffness_damping_per_meff(self.restitution, self.contact_time)
        kn = k_per * meff[0]
        notes.append(f"{label}: r = {num(self.restitution)}, t_c = {num(self.contact_time)}, m_eff = {num(meff[0])} "
                     f"-> k = {num(kn)}; gamma = {num(g_per)} m_eff (damping mass_velocity)")
        return f"hooke {num(kn)} {num(g_per)} damping mass_velocity", g_per * meff[0]


def check_dt_damped(tc: float, gamma: float, ctx: PairContext, dt: float) -> None:
    """dt ≤ t_c/10, and η·dt ≤ DAMPING_STEP_LIMIT with η = γ/(2 m_eff) (linear and Luding laws)."""
    if dt > DT_FRACTION * tc:
        raise SceneError(
            f"run.dt = {fmt(dt)} is larger than t_c/10 = {fmt(DT_FRACTION * tc)} for {ctx.label}: t_c = "
            f"{fmt(tc)} at the smallest reduced mass of the scene m_eff = {fmt(ctx.m_eff)}; allowed: run.dt ≤ t_c/10")
    eta = gamma / (2.0 * ctx.m_eff)
    if eta * dt > DAMPING_STEP_LIMIT:
        raise SceneError(
            f"run.dt = {fmt(dt)} is too large for the damping of the pair [{fmt(ctx.pair[0])}, "
            f"{fmt(ctx.pair[1])}] of interactions[{ctx.index}] ({ctx.why}): η·dt = {eta * dt:.3g} with "
            f"η = γ/(2 m_eff) = {fmt(eta)}; allowed: η·dt ≤ {DAMPING_STEP_LIMIT}, i.e. run.dt ≤ "
            f"{fmt(DAMPING_STEP_LIMIT / eta)} (beyond it the restitution of strongly damped contacts is off "
            f"by more than 1 %; see docs/performance.md for the error against dt)")


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def linear_force(kna, knp, gna, gnp, delta, vn, meff):
    """f_n = k δ − γ v_n with k = kna + knp m_eff, γ = gna + gnp m_eff (v_n = (v_i − v_j)·n < 0
    approaching, so −γ v_n pushes apart) [force]. The one place this formula is written: the
    staged SIMD loop and the one-contact force both call it."""
    k = kna + knp * meff
    g = gna + gnp * meff
    return k * delta - g * vn


@njit(**INLINE)
def force(prm, h, o, delta, vn, meff, rs, a12):
    """(f_n, f_y): the normal force and the force the Coulomb limits use (the same here)."""
    fn = linear_force(prm[K_ABS], prm[K_PER], prm[G_ABS], prm[G_PER], delta, vn, meff)
    return fn, fn


@njit(**INLINE)
def energy(prm, h, o, delta, meff, rs, a12):
    """½ k δ² [energy]."""
    k = prm[K_ABS] + prm[K_PER] * meff
    return 0.5 * k * delta * delta
