"""Particle-vs-theory comparisons and fits."""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar


def fit_haff_tau(t, e_ratio, t_max=None) -> float:
    """τ of Haff's law E/E0 = (1 + t/τ)⁻² by least squares on ln(E/E0) over 0 < t ≤ t_max.

    The logarithmic residual weighs early and late times alike (the form analyze.py of the peer
    runs uses, so fitted τ are comparable with LAMMPS's).
    """
    t = np.asarray(t, dtype=float)
    y = np.log(np.asarray(e_ratio, dtype=float))
    sel = t > 0
    if t_max is not None:
        sel &= t <= t_max
    if sel.sum() < 2:
        raise ValueError("fit_haff_tau needs at least two samples with 0 < t <= t_max")
    ts, ys = t[sel], y[sel]

    def sse(log_tau):
        return float(np.sum((ys + 2.0 * np.log1p(ts / np.exp(log_tau))) ** 2))

    res = minimize_scalar(sse, bounds=(np.log(1e-3 * ts[-1]), np.log(1e4 * ts[-1])), method="bounded",
                          options=dict(xatol=1e-10))
    return float(np.exp(res.x))
