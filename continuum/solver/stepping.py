"""Time-stepping arithmetic of the solver layer: pure functions of numbers and arrays (no dolfinx).

* :func:`bdf_coefficients` — ∂y/∂t ≈ a0 y_{n+1} + a1 y_n + a2 y_{n−1}: backward Euler, or BDF2 with
  variable step (Hairer, Nørsett & Wanner, *Solving ODEs I*, III.5);
* :func:`extrapolate` and :data:`MILNE` — the local error estimate of a step by Milne's device:
  the distance of the solution from the explicit polynomial extrapolation of the accepted states
  times C/(C − C_pred) (1/3 for BE, 2/11 for BDF2);
* :func:`step_factor` — the step controller dt ← dt · min(2, max(0.2, 0.9 (rtol/err)^(1/(p+1)))).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SCHEMES = ("be", "bdf2")
#: order p of each scheme
ORDER = {"be": 1, "bdf2": 2}
#: C/(C − C_pred) of Milne's device: error constants C of the scheme and C_pred of the explicit
#: extrapolation through the same points (BE: C = 1/2, linear extrapolation −1: 1/3; BDF2 with
#: constant step: C = −2/9, quadratic extrapolation 1: 2/11)
MILNE = {"be": 1.0 / 3.0, "bdf2": 2.0 / 11.0}


class StepFailed(RuntimeError):
    """A time step whose Newton solve did not converge or left the physical range."""


@dataclass
class RunLog:
    """Accepted steps: times t [time], sizes dt [time], Newton iterations; rejected steps."""

    t: list = field(default_factory=list)
    dt: list = field(default_factory=list)
    newton: list = field(default_factory=list)
    rejected: int = 0


def bdf_coefficients(scheme, dt, times):
    """(a0, a1, a2) [1/time] of ∂y/∂t ≈ a0 y_{n+1} + a1 y_n + a2 y_{n−1} for a step dt from the
    accepted ``times`` (…, t_{n−1}, t_n): backward Euler (1/dt, −1/dt, 0), or — with two accepted
    states — variable-step BDF2 with ω = dt/(t_n − t_{n−1}):

        [(1 + 2ω)/(1 + ω) y_{n+1} − (1 + ω) y_n + ω²/(1 + ω) y_{n−1}] / dt.

    The first step of BDF2 is backward Euler."""
    if scheme == "be" or len(times) < 2:
        return 1.0 / dt, -1.0 / dt, 0.0
    om = dt / (times[-1] - times[-2])
    return ((1.0 + 2.0 * om) / ((1.0 + om) * dt), -(1.0 + om) / dt, om * om / ((1.0 + om) * dt))


def extrapolate(t_new, times, states):
    """Lagrange polynomial through (times[i], states[i]) evaluated at t_new (linear for two
    states (t_{n−1}, t_n): y_n + (y_n − y_{n−1})(t − t_n)/(t_n − t_{n−1}); quadratic for three); ``states`` are arrays
    of one shape."""
    n = len(times)
    if n == 2:
        (t1, t0), (y1, y0) = times, states
        return y0 + (y0 - y1) * (t_new - t0) / (t0 - t1)
    pred = np.zeros_like(states[-1])
    for i in range(n):
        li = 1.0
        for j in range(n):
            if j != i:
                li *= (t_new - times[j]) / (times[i] - times[j])
        pred += li * states[i]
    return pred


def step_factor(rtol, err, order):
    """dt_new/dt = min(2, max(0.2, 0.9 (rtol/err)^(1/(p+1)))) [-] for a local error ``err``."""
    return min(2.0, max(0.2, 0.9 * (rtol / max(err, 1e-300)) ** (1.0 / (order + 1))))


def reduced_factor(rtol, err, order):
    """dt_new/dt for a rejected step (err > 2 rtol): max(0.2, 0.9 (rtol/err)^(1/(p+1))) [-]."""
    return max(0.2, 0.9 * (rtol / err) ** (1.0 / (order + 1)))


def first_adaptive_step(dt, rtol, dt_min):
    """The first (backward-Euler) step of an adaptive run has no error estimate: it is taken at
    dt·√rtol, whose local error ~ rtol (dt/τ)², and the controller grows the step from there."""
    return max(dt * math.sqrt(rtol), dt_min)
