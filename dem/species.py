"""Contact parameters: (r, t_c) ↔ (k, γ) for the linear spring–dashpot, and time-step limits.

Linear spring–dashpot, f = k δ + γ δ̇ on a pair of reduced mass m_eff = m_i m_j / (m_i + m_j)
(a wall: m_eff = m_i). With ω0² = k/m_eff, η = γ/(2 m_eff), ω = √(ω0² − η²):

    t_c = π / ω,   r = exp(−η t_c)                                     (validation case 1)
    η = −ln r / t_c,   k = m_eff (π²/t_c² + η²),   γ = 2 m_eff η         (validation case 2)

Source: Luding, Eur. J. Environ. Civ. Eng. 12 (2008) 785; MercuryDPM
LinearViscoelasticNormalSpecies. Units: k [force/length], γ [force/velocity = mass/time].
"""
from __future__ import annotations

import math


def stiffness_damping_from(restitution: float, contact_time: float, m_eff: float) -> tuple[float, float]:
    """(k, γ) that give restitution r and contact duration t_c to a pair of reduced mass m_eff."""
    k_per, g_per = stiffness_damping_per_meff(restitution, contact_time)
    return k_per * m_eff, g_per * m_eff


def stiffness_damping_per_meff(restitution: float, contact_time: float) -> tuple[float, float]:
    """(k/m_eff, γ/m_eff) = (π²/t_c² + η², 2η) with η = −ln r / t_c [1/time², 1/time]."""
    if not (0.0 < restitution <= 1.0):
        raise ValueError(f"restitution = {restitution!r} outside (0, 1]")
    if not contact_time > 0.0:
        raise ValueError(f"contact_time = {contact_time!r} must be > 0")
    eta = -math.log(restitution) / contact_time
    return math.pi ** 2 / contact_time ** 2 + eta ** 2, 2.0 * eta


def restitution_contact_time(stiffness: float, damping: float, m_eff: float) -> tuple[float, float]:
    """(r, t_c) of a linear contact (k, γ) on reduced mass m_eff.

    Over-damped contacts (γ ≥ 2√(k m_eff)) do not rebound: r = 0 and t_c = inf is returned.
    """
    w0sq = stiffness / m_eff
    eta = damping / (2.0 * m_eff)
    wsq = w0sq - eta * eta
    if wsq <= 0.0:
        return 0.0, math.inf
    w = math.sqrt(wsq)
    tc = math.pi / w
    return math.exp(-eta * tc), tc


def undamped_half_period(stiffness: float, m_eff: float) -> float:
    """π √(m_eff / k): the contact time scale, also for over-damped contacts [time]."""
    return math.pi * math.sqrt(m_eff / stiffness)


def time_step_limit_time(stiffness: float, damping: float, m_eff: float) -> float:
    """The contact time the dt check uses: t_c = π/ω, or π/ω0 for an over-damped contact (which
    has no t_c). The same physics given as (k, γ) or as (r, t_c) is then checked alike."""
    _, tc = restitution_contact_time(stiffness, damping, m_eff)
    return tc if math.isfinite(tc) else undamped_half_period(stiffness, m_eff)


def reduced_mass(m_i: float, m_j: float) -> float:
    """m_i m_j / (m_i + m_j); pass m_j = math.inf for a wall."""
    if math.isinf(m_j):
        return m_i
    return m_i * m_j / (m_i + m_j)
