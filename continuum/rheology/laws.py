"""The dense-flow laws as arithmetic: μ(I), the non-local fluidity's local part and length, the
closed forms the solvers are checked against, and the erf fit of a shear band (docs/rheology.md).

Everything here takes floats and NumPy arrays; :func:`mu_of_I` and :func:`cooperativity_rate`
are plain arithmetic and take UFL expressions too (the physics in :mod:`continuum.rheology.flow`
write their residuals with them). No FEniCSx is needed.

Units: any consistent set; d [length], ρ_s [mass/length³] (the grains' material density),
P [mass/(length·time²)], γ̇ [1/time], g (fluidity) [1/time].
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.special import erf


def _check(name, value, lo, hi, lo_open=True, hi_open=True):
    v = float(value)
    ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not (ok and math.isfinite(v)):
        lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
        raise ValueError(f"{name} = {value!r} outside the allowed range {lb}{lo}, {hi}{rb}")
    return v


def check_mu_parameters(mu_s, mu_2, I_0):
    """Refuse μ_s ≤ 0, μ_2 ≤ μ_s or I_0 ≤ 0 (one line naming the key and the allowed range)."""
    mu_s = _check("mu_s", mu_s, 0.0, math.inf)
    mu_2 = _check("mu_2", mu_2, mu_s, math.inf)
    I_0 = _check("I_0", I_0, 0.0, math.inf)
    return mu_s, mu_2, I_0


def inertial_number(rate, d, P, rho_s):
    """I = γ̇ d / √(P/ρ_s) (GDR MiDi, EPJE 14 (2004) 341) [-]."""
    return rate * d / np.sqrt(P / rho_s)


def mu_of_I(I, mu_s, mu_2, I_0):
    """μ(I) = μ_s + (μ_2 − μ_s)/(I_0/I + 1) (Jop, Forterre & Pouliquen, Nature 441 (2006) 727),
    written as μ_s + (μ_2 − μ_s) I/(I_0 + I) so that I = 0 gives μ_s (no division by I)."""
    return mu_s + (mu_2 - mu_s) * I / (I_0 + I)


def I_of_mu(mu, mu_s, mu_2, I_0):
    """The inverse of :func:`mu_of_I`: I = I_0 (μ − μ_s)/(μ_2 − μ) for μ_s ≤ μ < μ_2."""
    mu = np.asarray(mu, dtype=float)
    if np.any(mu < mu_s) or np.any(mu >= mu_2):
        raise ValueError(f"mu = {mu!r} outside the allowed range [mu_s, mu_2) = [{mu_s}, {mu_2})")
    return I_0 * (mu - mu_s) / (mu_2 - mu)


def bagnold_profile(z, h, theta, d, phi, gravity, mu_s, mu_2, I_0):
    """Steady velocity u(z) of a layer of thickness h on a rough plane inclined at θ [rad]:
    u = (2/3) (I/d) √(φ g cos θ) (h^{3/2} − (h − z)^{3/2}) with I = I_0 (tan θ − μ_s)/(μ_2 − tan θ)
    (GDR MiDi 2004; Jop et al. 2006), for μ_s < tan θ < μ_2; z from the base [length]."""
    t = math.tan(theta)
    if not (mu_s < t < mu_2):
        raise ValueError(f"tan(theta) = {t:.6g} outside the allowed range (mu_s, mu_2) = ({mu_s}, {mu_2}): "
                         "no steady flow")
    I = I_of_mu(t, mu_s, mu_2, I_0)
    z = np.asarray(z, dtype=float)
    return (2.0 / 3.0) * (I / d) * math.sqrt(phi * gravity * math.cos(theta)) * (h ** 1.5 - (h - z) ** 1.5)


# --- non-local granular fluidity ---------------------------------------------------------------------
def g_local(mu, P, mu_s, b, d, rho_s):
    """Local fluidity g_loc = √(P/(ρ_s d²)) (μ − μ_s)/(b μ) for μ > μ_s, 0 otherwise [1/time]
    (Kamrin & Koval, PRL 108 (2012) 178301; from the local law μ = μ_s + b I and γ̇ = g μ)."""
    mu = np.asarray(mu, dtype=float)
    return np.where(mu > mu_s, np.sqrt(np.asarray(P, dtype=float) / (rho_s * d * d)) * (mu - mu_s)
                    / (b * np.maximum(mu, 1e-300)), 0.0)


def cooperativity_length(mu, mu_s, A, d):
    """ξ = A d / √|μ − μ_s| [length] (Henann & Kamrin, PNAS 110 (2013) 6730)."""
    return A * d / np.sqrt(np.abs(np.asarray(mu, dtype=float) - mu_s))


def cooperativity_rate(mu, mu_s, A, d):
    """1/ξ² = |μ − μ_s|/(A d)² [1/length²]: finite (zero) at μ = μ_s where ξ diverges; the
    fluidity equation ∇²g = (g − g_loc)/ξ² is written with it."""
    return abs(mu - mu_s) / (A * d) ** 2 if np.isscalar(mu) else np.abs(mu - mu_s) / (A * d) ** 2


def two_layer_fluidity(y, L1, L2, xi1, xi2, g1):
    """Closed form of ξ² g'' = g − g_loc on 0 < y < L1 + L2 with g_loc = g1 and length ξ1 in the
    first layer (μ > μ_s), g_loc = 0 and ξ2 in the second (μ < μ_s), g' = 0 at both ends, g and g'
    continuous at y = L1: g = g1 + C cosh(y/ξ1) (layer 1), D cosh((L1 + L2 − y)/ξ2) (layer 2)."""
    c1, s1 = math.cosh(L1 / xi1), math.sinh(L1 / xi1)
    c2, s2 = math.cosh(L2 / xi2), math.sinh(L2 / xi2)
    # g1 + C c1 = D c2 ;  C s1/xi1 = -D s2/xi2
    D = g1 / (c2 + c1 * s2 * xi1 / (xi2 * s1))
    C = -D * s2 * xi1 / (xi2 * s1)
    y = np.asarray(y, dtype=float)
    return np.where(y <= L1, g1 + C * np.cosh(y / xi1), D * np.cosh((L1 + L2 - y) / xi2))


# --- the erf fit of a shear band ----------------------------------------------------------------------
def erf_profile(r, R_c, W):
    """ω(r)/Ω = ½ + ½ erf((r − R_c)/W) (Fenistein & van Hecke, Nature 425 (2003) 256)."""
    return 0.5 + 0.5 * erf((np.asarray(r, dtype=float) - R_c) / W)


def fit_erf(r, omega_ratio):
    """(R_c, W, rms) of the least-squares fit of :func:`erf_profile` to samples ω(r)/Ω; rms is
    the root-mean-square residual (a measure of how well an erf describes the profile). The
    start is the r where ω/Ω crosses ½ and the 16–84 % distance."""
    r = np.asarray(r, dtype=float)
    y = np.asarray(omega_ratio, dtype=float)
    if r.shape != y.shape or r.size < 4:
        raise ValueError(f"fit_erf: r and omega_ratio need the same shape and at least 4 samples "
                         f"(got {r.shape}, {y.shape})")
    o = np.argsort(r)
    r, y = r[o], y[o]
    span = r[-1] - r[0]
    i = int(np.argmin(np.abs(y - 0.5)))
    lo = r[np.argmin(np.abs(y - 0.16))]
    hi = r[np.argmin(np.abs(y - 0.84))]
    w0 = max(abs(hi - lo) / math.sqrt(2.0), 1e-3 * span)
    res = least_squares(lambda p: erf_profile(r, p[0], abs(p[1])) - y, [r[i], w0],
                        x_scale=[span, w0], xtol=1e-12, ftol=1e-12)
    Rc, W = float(res.x[0]), float(abs(res.x[1]))
    rms = float(np.sqrt(np.mean(res.fun ** 2)))
    return Rc, W, rms


def fenistein_centre(H, R_s):
    """R_c = R_s (1 − (H/R_s)^{5/2}) (Fenistein, van de Meent & van Hecke, PRL 92 (2004) 094301)."""
    return R_s * (1.0 - (np.asarray(H, dtype=float) / R_s) ** 2.5)
