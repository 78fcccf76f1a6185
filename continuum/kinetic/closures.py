"""Kinetic-theory closures of a granular gas, as pure functions (no dolfinx needed).

Two temperature conventions live here, each named where it is used:

* the Haff / Enskog-frequency helpers (case 18) take the temperature in energy units,
  T = m⟨v'²⟩/D [energy] with the particle mass m (docs/notation.md);
* the Lun et al. closures (cases 22–24) take the granular temperature **per unit mass**,
  θ = ⟨v'²⟩/3 [length²/time²], with the material density ρ_p [mass/length³], the diameter
  d [length], the normal restitution e [-] and the contact value g0 [-] passed in (so that any g0,
  mono- or polydisperse, can be used). In their signatures the argument is called ``T``.

The Lun et al. closures, ``g0_cs`` and ``g0_polydisperse`` are written with arithmetic and ``**``
only: they accept floats, NumPy arrays and UFL expressions (dolfinx ``Constant``/``Function``)
alike. Numeric arguments are range-checked before the formula is evaluated; UFL arguments are
passed through unchecked (their values are not known when the form is built).

Sources: Carnahan & Starling, J. Chem. Phys. 51 (1969) 635 (g0, 3D); Henderson's 2D contact value
g0 = (1 − 7ν/16)/(1 − ν)²; Haff, J. Fluid Mech. 134 (1983) 401; Luding, EJECE 12 (2008) 785 and
Luding et al., PRE 58 (1998) 3416 (Enskog collision frequency t_E⁻¹) — shared validation case 18;
Lun, Savage, Jeffrey & Chepurniy, J. Fluid Mech. 140 (1984) 223 and Jenkins & Richman, Arch.
Rational Mech. Anal. 87 (1985) 355 (p, μ, μ_b, κ, Γ) — cases 22 and 24; Boublík (1970),
Mansoori et al. (1971) and Ogarko & Luding, J. Chem. Phys. 136 (2012) 124508 (polydisperse g0) —
case 23; Garzó & Dufty, PRE 59 (1999) 5895 (inelastic Enskog coefficients, first Sonine
approximation). docs/continuum_closures.md lists every equation with its units.
"""
from __future__ import annotations

import math

import numpy as np


def g0_carnahan_starling(nu):
    """Pair correlation at contact, 3D: g0 = (1 − ν/2)/(1 − ν)³ [-]."""
    nu = np.asarray(nu, dtype=float)
    return (1.0 - 0.5 * nu) / (1.0 - nu) ** 3


def g0_henderson_2d(nu):
    """Pair correlation at contact, 2D disks: g0 = (1 − 7ν/16)/(1 − ν)² [-]."""
    nu = np.asarray(nu, dtype=float)
    return (1.0 - 7.0 * nu / 16.0) / (1.0 - nu) ** 2


def enskog_collision_frequency(nu, T, m, d, dimension=3):
    """Collisions per particle and unit time, ω_E = t_E⁻¹ [1/time].

    3D: ω_E = 24 ν g0(ν) √(T/m) / (√π d);  2D: ω_E = 8 ν g0(ν) √(T/m) / (√π d).
    """
    if dimension == 3:
        return 24.0 * nu * g0_carnahan_starling(nu) * np.sqrt(T / m) / (math.sqrt(math.pi) * d)
    if dimension == 2:
        return 8.0 * nu * g0_henderson_2d(nu) * np.sqrt(T / m) / (math.sqrt(math.pi) * d)
    raise ValueError(f"dimension = {dimension!r}: allowed 2 or 3")


def haff_tau(nu, r, T0, m, d, dimension=3):
    """Haff time τ [time] of E(t)/E0 = T/T0 = (1 + t/τ)⁻² for a homogeneous cooling gas:

    3D: τ⁻¹ = (1 − r²) ω_E(T0)/6;  2D: τ⁻¹ = (1 − r²) ω_E(T0)/4, with ω_E from
    :func:`enskog_collision_frequency`. r = 1 gives τ = inf (no cooling).
    """
    if not (0.0 < r <= 1.0):
        raise ValueError(f"r = {r!r} outside (0, 1]")
    if r == 1.0:
        return math.inf
    w = enskog_collision_frequency(nu, T0, m, d, dimension)
    return float((6.0 if dimension == 3 else 4.0) / ((1.0 - r * r) * w))


def haff_energy_ratio(t, tau):
    """E(t)/E0 = (1 + t/τ)⁻² [-]."""
    return (1.0 + np.asarray(t, dtype=float) / tau) ** -2


# ---------------------------------------------------------------------------------------------
# Lun et al. (1984) / Jenkins & Richman (1985) closures — arithmetic only (float, ndarray, UFL)
# ---------------------------------------------------------------------------------------------

_SQRT_PI = math.sqrt(math.pi)


def _numeric(x) -> bool:
    """True for values whose range can be checked now (numbers, NumPy arrays); False for UFL."""
    return isinstance(x, (int, float, np.ndarray, np.number))


def _check(name, value, lo=None, hi=None, lo_open=False, hi_open=False):
    """Raise ValueError naming ``name``, its value and the allowed range when a numeric ``value``
    (scalar or array) leaves [lo, hi] (open ends as flagged). UFL values pass unchecked."""
    if not _numeric(value):
        return
    v = np.asarray(value, dtype=float)
    bad = ~np.isfinite(v)
    if lo is not None:
        bad |= (v <= lo) if lo_open else (v < lo)
    if hi is not None:
        bad |= (v >= hi) if hi_open else (v > hi)
    if np.any(bad):
        first = v[bad].flat[0] if v.ndim else float(v)
        lo_s = "-inf" if lo is None else repr(lo)
        hi_s = "inf" if hi is None else repr(hi)
        rng = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
        raise ValueError(f"{name} = {first!r} outside the allowed range {rng}")


def _check_state(nu=None, T=None, e=None, d=None, rho_p=None, g0=None):
    if nu is not None:
        _check("nu (volume fraction)", nu, 0.0, 1.0, hi_open=True)
    if T is not None:
        _check("T (granular temperature per unit mass)", T, 0.0)
    if e is not None:
        _check("e (normal restitution)", e, 0.0, 1.0)
    if d is not None:
        _check("d (diameter)", d, 0.0, lo_open=True)
    if rho_p is not None:
        _check("rho_p (material density)", rho_p, 0.0, lo_open=True)
    if g0 is not None:
        _check("g0 (contact value)", g0, 0.0, lo_open=True)


def g0_cs(nu):
    """Carnahan–Starling contact value, 3D: g0 = (1 − ν/2)/(1 − ν)³ [-] (arithmetic only).

    ν [-] in [0, 1). Carnahan & Starling, J. Chem. Phys. 51 (1969) 635; validation case 22.
    """
    _check_state(nu=nu)
    return (1.0 - 0.5 * nu) / (1.0 - nu) ** 3


def dg0_cs_dnu(nu):
    """dg0/dν of :func:`g0_cs`: (5/2 − ν)/(1 − ν)⁴ [-] (needed by the Garzó–Dufty ∇ν heat flux)."""
    _check_state(nu=nu)
    return (2.5 - nu) / (1.0 - nu) ** 4


def g0_polydisperse(nu, O1, O2):
    """Contact value of a polydisperse hard-sphere gas (BMCSL rewritten by Ogarko & Luding):

        g0 = [(1 − ν)² + 3 O1 (1 − ν) + O2 (3 − ν) ν] / [4 (1 − ν)³]  [-],

    so that Z = P/(nT) = 1 + 4 ν g0 is the Boublík–Mansoori–Carnahan–Starling–Leland mixture
    equation of state. O1 = ⟨a⟩⟨a²⟩/⟨a³⟩ and O2 = ⟨a²⟩³/⟨a³⟩² (:func:`size_moment_ratios`);
    O1 = O2 = 1 (monodisperse) gives :func:`g0_cs`. Arithmetic only. Ogarko & Luding,
    J. Chem. Phys. 136 (2012) 124508; validation case 23.
    """
    _check_state(nu=nu)
    _check("O1 (<a><a^2>/<a^3>)", O1, 0.0, 1.0, lo_open=True)
    _check("O2 (<a^2>^3/<a^3>^2)", O2, 0.0, 1.0, lo_open=True)
    return ((1.0 - nu) ** 2 + 3.0 * O1 * (1.0 - nu) + O2 * (3.0 - nu) * nu) / (4.0 * (1.0 - nu) ** 3)


def size_moment_ratios(radii, weights=None):
    """(O1, O2) = (⟨a⟩⟨a²⟩/⟨a³⟩, ⟨a²⟩³/⟨a³⟩²) of number-weighted radius moments [-].

    ``radii``: the particle radii [length] (or the distinct radii with ``weights`` = their number
    fractions or counts). Both ratios are ≤ 1, with equality only for a monodisperse gas.
    """
    a = np.asarray(radii, dtype=float).ravel()
    if a.size == 0:
        raise ValueError("radii: empty; need at least one radius")
    _check("radii", a, 0.0, lo_open=True)
    if weights is None:
        w = np.ones_like(a)
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape != a.shape:
            raise ValueError(f"weights: {w.size} values for {a.size} radii; need one weight per radius")
        _check("weights", w, 0.0)
        if not np.sum(w) > 0.0:
            raise ValueError("weights: all zero; need a positive total weight")
    w = w / np.sum(w)
    m1, m2, m3 = (float(np.sum(w * a ** k)) for k in (1, 2, 3))
    return m1 * m2 / m3, m2 ** 3 / m3 ** 2


def pressure_lun(nu, T, e, rho_p, g0):
    """Granular pressure p = ρ_p ν T (1 + 4 η ν g0), η = (1 + e)/2 [mass/(length·time²)].

    Equivalently P/(nT) = 1 + 2(1 + e) ν g0 with T per unit mass (e = 1: Carnahan–Starling
    Z = 1 + 4νg0). Lun et al. (1984); Jenkins & Richman (1985); validation cases 22 and 24.
    """
    _check_state(nu=nu, T=T, e=e, rho_p=rho_p, g0=g0)
    eta = 0.5 * (1.0 + e)
    return rho_p * nu * T * (1.0 + 4.0 * eta * nu * g0)


def shear_viscosity_lun(nu, T, e, d, rho_p, g0):
    """Shear viscosity [mass/(length·time)] of Lun et al. (1984), η = (1 + e)/2:

        μ = (5 ρ_p d √(πT)/96) { (1 + 8/5 η ν g0)(1 + 8/5 η(3η − 2) ν g0) / (η(2 − η) g0)
                                 + 768/(25π) η ν² g0 }.

    e = 1: the Enskog value (μ0/g0)[(1 + 8/5 νg0)² + 768/(25π) ν²g0²], μ0 = 5ρ_p d√(πT)/96.
    Validation case 24 (checked against MFIX's LUN_1984 implementation, calc_mu_s.f, with its
    α = 1, and against the Enskog limit).
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    eta = 0.5 * (1.0 + e)
    mu0 = 5.0 * rho_p * d * _SQRT_PI * T ** 0.5 / 96.0
    return mu0 * ((1.0 + 1.6 * eta * nu * g0) * (1.0 + 1.6 * eta * (3.0 * eta - 2.0) * nu * g0)
                  / (eta * (2.0 - eta) * g0) + 768.0 / (25.0 * math.pi) * eta * nu ** 2 * g0)


def bulk_viscosity_lun(nu, T, e, d, rho_p, g0):
    """Bulk viscosity μ_b = (4/(3√π)) ρ_p d ν² g0 (1 + e) √T [mass/(length·time)].

    e = 1: Enskog's (4/9) n² d⁴ g0 √(π m k_B T). Lun et al. (1984); validation case 24.
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    return 4.0 / (3.0 * _SQRT_PI) * rho_p * d * nu ** 2 * g0 * (1.0 + e) * T ** 0.5


def conductivity_lun(nu, T, e, d, rho_p, g0):
    """Conductivity of granular temperature (q = −κ∇T, T per unit mass) [mass/(length·time)]:

        κ = (75 ρ_p d √(πT)/(48 η(41 − 33η))) { (1 + 12/5 η ν g0)(1 + 12/5 η²(4η − 3) ν g0)/g0
                                               + (64/(25π))(41 − 33η) η² ν² g0 }.

    e = 1: Enskog's (κ0/g0)[(1 + 12/5 νg0)² + 512/(25π) ν²g0²], κ0 = 75ρ_p d√(πT)/384.
    Lun et al. (1984); validation case 24 (same form as MFIX's LUN_1984 Kth_s).
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    eta = 0.5 * (1.0 + e)
    k0 = 75.0 * rho_p * d * _SQRT_PI * T ** 0.5 / (48.0 * eta * (41.0 - 33.0 * eta))
    return k0 * ((1.0 + 2.4 * eta * nu * g0) * (1.0 + 2.4 * eta ** 2 * (4.0 * eta - 3.0) * nu * g0) / g0
                 + 64.0 / (25.0 * math.pi) * (41.0 - 33.0 * eta) * eta ** 2 * nu ** 2 * g0)


def dissipation_rate_lun(nu, T, e, d, rho_p, g0):
    """Collisional dissipation rate Γ = (12 (1 − e²)/√π) ρ_p ν² g0 T^(3/2)/d
    [energy/(volume·time) = mass/(length·time³)].

    In the homogeneous gas (3/2) ρ_p ν dT/dt = −Γ gives dT/dt = −ζT with ζ = (1 − e²) ω_E/3,
    ω_E = 24 ν g0 √T/(√π d): Haff's τ of case 18 exactly. Lun et al. (1984); case 24.
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    return 12.0 * (1.0 - e ** 2) / _SQRT_PI * rho_p * nu ** 2 * g0 * T ** 1.5 / d


# ---------------------------------------------------------------------------------------------
# Garzó & Dufty (1999): inelastic Enskog coefficients, first Sonine approximation (3D)
# ---------------------------------------------------------------------------------------------
# Reduced forms of Garzó & Dufty, PRE 59 (1999) 5895, as collected for d = 3 in MFIX's GD_99
# model (calc_mu_s.f, GT_PDE_GD); χ = g0, φ = ν, α = e, T per unit mass. Units: η0 = 5ρ_p d√(πT)/96
# (= Chapman's dilute viscosity = μ0 of Lun et al.), κ0 = (15/4) η0, ν0 = (96/5)(ν/d)√(T/π).

def _c_star_gd99(e):
    """c* = 32(1 − e)(1 − 2e²)/(81 − 17e + 30e²(1 − e)) = 2a₂ (3D; van Noije & Ernst's a₂)."""
    return 32.0 * (1.0 - e) * (1.0 - 2.0 * e ** 2) / (81.0 - 17.0 * e + 30.0 * e ** 2 * (1.0 - e))


def _zeta_star_gd99(e, g0):
    """Reduced cooling rate ζ* = ζ/ν0 = (5/12) χ (1 − e²)(1 + 3c*/32)."""
    return 5.0 / 12.0 * g0 * (1.0 - e ** 2) * (1.0 + 3.0 * _c_star_gd99(e) / 32.0)


def _kappa_k_star_gd99(nu, e, g0):
    c = _c_star_gd99(e)
    p_star = 1.0 + 2.0 * (1.0 + e) * nu * g0
    nu_kappa = g0 / 3.0 * (1.0 + e) * (1.0 + 33.0 / 16.0 * (1.0 - e) + (19.0 - 3.0 * e) / 1024.0 * c)
    return (2.0 / 3.0 * (1.0 + 0.5 * (1.0 + p_star) * c + 0.6 * nu * g0 * (1.0 + e) ** 2
                         * (2.0 * e - 1.0 + (0.5 * (1.0 + e) - 5.0 / (3.0 * (1.0 + e))) * c))
            / (nu_kappa - 2.0 * _zeta_star_gd99(e, g0))), nu_kappa


def shear_viscosity_gd99(nu, T, e, d, rho_p, g0):
    """Shear viscosity η = η0 η* [mass/(length·time)] of Garzó & Dufty (1999):

        η* = η_k* (1 + (4/5) ν χ (1 + e)) + (3/5) γ*,
        η_k* = (1 − (2/5)(1 + e)(1 − 3e) ν χ)/(ν_η* − ζ*/2),
        ν_η* = χ (1 − (1 − e)²/4)(1 − c*/64),  γ* = (128/(5π)) ν² χ (1 + e)(1 − c*/32),

    ζ* = (5/12) χ (1 − e²)(1 + 3c*/32), c* = 32(1 − e)(1 − 2e²)/(81 − 17e + 30e²(1 − e)).
    e = 1 gives the Enskog value of :func:`shear_viscosity_lun`. Arithmetic only.
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    c = _c_star_gd99(e)
    eta0 = 5.0 * rho_p * d * _SQRT_PI * T ** 0.5 / 96.0
    nu_eta = g0 * (1.0 - 0.25 * (1.0 - e) ** 2) * (1.0 - c / 64.0)
    gamma = 128.0 / (5.0 * math.pi) * nu ** 2 * g0 * (1.0 + e) * (1.0 - c / 32.0)
    eta_k = (1.0 - 0.4 * (1.0 + e) * (1.0 - 3.0 * e) * nu * g0) / (nu_eta - 0.5 * _zeta_star_gd99(e, g0))
    return eta0 * (eta_k * (1.0 + 0.8 * nu * g0 * (1.0 + e)) + 0.6 * gamma)


def bulk_viscosity_gd99(nu, T, e, d, rho_p, g0):
    """Bulk viscosity η0 γ* = η0 (128/(5π)) ν² χ (1 + e)(1 − c*/32) [mass/(length·time)]
    (Garzó & Dufty 1999); e = 1: :func:`bulk_viscosity_lun`. Arithmetic only."""
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    eta0 = 5.0 * rho_p * d * _SQRT_PI * T ** 0.5 / 96.0
    return eta0 * 128.0 / (5.0 * math.pi) * nu ** 2 * g0 * (1.0 + e) * (1.0 - _c_star_gd99(e) / 32.0)


def conductivity_gd99(nu, T, e, d, rho_p, g0):
    """Conductivity κ = κ0 κ* (q = −κ∇T − μ_ν∇ν, T per unit mass) [mass/(length·time)]:

        κ* = κ_k* (1 + (6/5) ν χ (1 + e)) + (256/25)(ν²/π) χ (1 + e)(1 + 7c*/32),
        κ_k* = (2/3)[1 + (1 + p*)c*/2 + (3/5) ν χ (1 + e)² (2e − 1 + ((1 + e)/2 − 5/(3(1 + e))) c*)]
               / (ν_κ* − 2ζ*),
        ν_κ* = (χ/3)(1 + e)(1 + (33/16)(1 − e) + (19 − 3e) c*/1024),  p* = 1 + 2(1 + e) ν χ,

    κ0 = 75 ρ_p d √(πT)/384. e = 1: :func:`conductivity_lun`. Garzó & Dufty (1999); arithmetic only.
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    c = _c_star_gd99(e)
    kappa0 = 75.0 * rho_p * d * _SQRT_PI * T ** 0.5 / 384.0
    kk, _ = _kappa_k_star_gd99(nu, e, g0)
    return kappa0 * (kk * (1.0 + 1.2 * nu * g0 * (1.0 + e))
                     + 256.0 / 25.0 * nu ** 2 / math.pi * g0 * (1.0 + e) * (1.0 + 7.0 * c / 32.0))


def heat_flux_nu_coefficient_gd99(nu, T, e, d, rho_p, g0, dg0_dnu):
    """Coefficient μ_ν of the density-gradient heat flux q = −κ∇T − μ_ν∇ν [mass·length/time³]
    (the Jenkins–Richman / Garzó–Dufty term, zero for e = 1): μ_ν = (T κ0/ν) μ*, with

        μ* = μ_k* (1 + (6/5) ν χ (1 + e)),
        μ_k* = 2 [ζ* κ_k* (1 + ν ∂_ν ln χ) + (p*/3)(1 + ν ∂_ν ln p*) c*
                  − (4/5) ν χ (1 + (ν/2) ∂_ν ln χ)(1 + e)(e(1 − e) + (4/3 + e(1 − e)) c*/4)]
               / (2ν_κ* − 3ζ*),

    ν_κ*, ζ*, κ_k*, p*, c* as in :func:`conductivity_gd99`; ``dg0_dnu`` = dχ/dν
    (:func:`dg0_cs_dnu` for Carnahan–Starling). Garzó & Dufty (1999) write q = −κ∇T − μ∇n with
    μ = (Tκ0/n) μ*; μ_ν = μ n/ν. Note: MFIX's GD_99 transcription writes (1 + ν dχ/dν) where
    the logarithmic derivative ν ∂_ν ln χ = (ν/χ) dχ/dν belongs (n ∂_n ln(nχ) of the cooling
    rate; MFIX's GTSH model uses the logarithmic form) — docs/continuum_closures.md. Arithmetic only.
    """
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    c = _c_star_gd99(e)
    kappa0 = 75.0 * rho_p * d * _SQRT_PI * T ** 0.5 / 384.0
    kk, nu_kappa = _kappa_k_star_gd99(nu, e, g0)
    zeta = _zeta_star_gd99(e, g0)
    dlng = nu * dg0_dnu / g0                      # ν ∂_ν ln χ
    p_term = (1.0 + 2.0 * (1.0 + e) * nu * g0) / 3.0 + 2.0 / 3.0 * nu * (1.0 + e) * (g0 + nu * dg0_dnu)
    mu_k = 2.0 * (zeta * kk * (1.0 + dlng) + p_term * c
                  - 0.8 * nu * g0 * (1.0 + 0.5 * dlng) * (1.0 + e)
                  * (e * (1.0 - e) + 0.25 * (4.0 / 3.0 + e * (1.0 - e)) * c)) / (2.0 * nu_kappa - 3.0 * zeta)
    return T * kappa0 * mu_k * (1.0 + 1.2 * nu * g0 * (1.0 + e)) / nu


def dissipation_rate_gd99(nu, T, e, d, rho_p, g0):
    """Γ = (3/2) ρ_p ν T ζ with ζ = ζ* ν0: Lun's Γ times 1 + 3c*/32 (the first Sonine correction
    of case 20, c* = 2a₂) [energy/(volume·time)]. Garzó & Dufty (1999); arithmetic only."""
    _check_state(nu=nu, T=T, e=e, d=d, rho_p=rho_p, g0=g0)
    return dissipation_rate_lun(nu, T, e, d, rho_p, g0) * (1.0 + 3.0 * _c_star_gd99(e) / 32.0)


def pressure_gd99(nu, T, e, rho_p, g0):
    """Granular pressure of Garzó & Dufty (1999), p = n T p* with p* = 1 + 2(1 + e) ν χ, i.e.
    ρ_p ν T (1 + 2(1 + e) ν g0) [mass/(length·time²)] — the same as :func:`pressure_lun`
    (4η = 2(1 + e)). Arithmetic only."""
    return pressure_lun(nu, T, e, rho_p, g0)


def dg0_polydisperse_dnu(nu, O1, O2):
    """dg0/dν of :func:`g0_polydisperse` [-]: with N = (1 − ν)² + 3 O1 (1 − ν) + O2 (3 − ν) ν,

        dg0/dν = [N'(1 − ν) + 3N] / (4 (1 − ν)⁴),   N' = −2(1 − ν) − 3 O1 + O2 (3 − 2ν);

    O1 = O2 = 1 gives :func:`dg0_cs_dnu`. Arithmetic only."""
    _check_state(nu=nu)
    N = (1.0 - nu) ** 2 + 3.0 * O1 * (1.0 - nu) + O2 * (3.0 - nu) * nu
    dN = -2.0 * (1.0 - nu) - 3.0 * O1 + O2 * (3.0 - 2.0 * nu)
    return (dN * (1.0 - nu) + 3.0 * N) / (4.0 * (1.0 - nu) ** 4)


# ---------------------------------------------------------------------------------------------
# closure sets: the transport coefficients a continuum solver takes together, by paper
# ---------------------------------------------------------------------------------------------

class Lun1984:
    """Lun, Savage, Jeffrey & Chepurniy, J. Fluid Mech. 140 (1984) 223 (with Jenkins & Richman
    1985): p, μ, μ_b, κ, Γ of :func:`pressure_lun` … :func:`dissipation_rate_lun`; no
    density-gradient heat flux (``heat_flux_nu is None``). Validation cases 22 and 24."""

    key = "lun"
    pressure = staticmethod(pressure_lun)
    shear_viscosity = staticmethod(shear_viscosity_lun)
    bulk_viscosity = staticmethod(bulk_viscosity_lun)
    conductivity = staticmethod(conductivity_lun)
    dissipation_rate = staticmethod(dissipation_rate_lun)
    heat_flux_nu = None


class GarzoDufty1999:
    """Garzó & Dufty, PRE 59 (1999) 5895: the inelastic Enskog coefficients in the first Sonine
    approximation (3D) — :func:`pressure_gd99`, :func:`shear_viscosity_gd99`,
    :func:`bulk_viscosity_gd99`, :func:`conductivity_gd99`, :func:`dissipation_rate_gd99` (the
    cooling rate with its Sonine correction 1 + 3c*/32) and the density-gradient heat flux
    q = −κ∇T − μ_ν∇ν (:func:`heat_flux_nu_coefficient_gd99`, its ``dg0_dnu`` argument dχ/dν).
    e = 1 gives the Enskog values of :class:`Lun1984` and μ_ν = 0."""

    key = "garzo-dufty"
    pressure = staticmethod(pressure_gd99)
    shear_viscosity = staticmethod(shear_viscosity_gd99)
    bulk_viscosity = staticmethod(bulk_viscosity_gd99)
    conductivity = staticmethod(conductivity_gd99)
    dissipation_rate = staticmethod(dissipation_rate_gd99)
    heat_flux_nu = staticmethod(heat_flux_nu_coefficient_gd99)


#: the closure sets a kinetic-theory solver can take, by key (``Gas(closures=...)``)
CLOSURES = {"lun": Lun1984, "garzo-dufty": GarzoDufty1999}


def closure_set(key):
    """The closure set of ``key`` (:data:`CLOSURES`); a clear error naming the allowed keys."""
    if key not in CLOSURES:
        allowed = " or ".join(repr(k) for k in CLOSURES)
        raise ValueError(f"closures = {key!r}: allowed {allowed}")
    return CLOSURES[key]
