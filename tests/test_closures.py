"""Kinetic-theory closures against their formulas, tables and limits (validation cases 18, 22–24).

The closures take T per unit mass (θ = ⟨v'²⟩/3); the Haff helpers of case 18 take T = mθ.
"""
import math

import numpy as np
import pytest

from continuum.kinetic import closures as C
from continuum.kinetic.closures import (bulk_viscosity_lun, conductivity_lun, dissipation_rate_lun,
                                        g0_cs, g0_polydisperse, haff_tau, pressure_lun,
                                        shear_viscosity_lun, size_moment_ratios)

# case 22: ν, g0, Z_CS, P/(nT) at r = 0.9
CASE22 = [(0.10, 1.303155, 1.521262, 1.495199),
          (0.25, 2.074074, 3.074074, 2.970370),
          (0.40, 3.703704, 6.925926, 6.629630),
          (0.50, 6.000000, 13.000000, 12.400000),
          (0.55, 7.956104, 18.503429, 17.628258)]


@pytest.mark.parametrize("nu, g0, z_cs, z_09", CASE22)
def test_equation_of_state_case22(nu, g0, z_cs, z_09):
    assert g0_cs(nu) == pytest.approx(g0, abs=1.5e-6)
    assert g0_cs(nu) == pytest.approx(C.g0_carnahan_starling(nu), rel=1e-14)
    # P/(nT) with T per unit mass: p/(ρ_p ν T)
    assert pressure_lun(nu, 1.0, 1.0, 1.0, g0_cs(nu)) / nu == pytest.approx(z_cs, abs=1.5e-6)
    assert pressure_lun(nu, 1.0, 0.9, 1.0, g0_cs(nu)) / nu == pytest.approx(z_09, abs=1.5e-6)
    # Carnahan–Starling in closed form
    assert 1 + 4 * nu * g0_cs(nu) == pytest.approx((1 + nu + nu ** 2 - nu ** 3) / (1 - nu) ** 3, rel=1e-13)
    # p scales as ρ_p T
    assert pressure_lun(nu, 2.5, 0.9, 3.0, g0_cs(nu)) == pytest.approx(7.5 * nu * z_09, rel=1e-6)


def bmcsl_z(nu, radii, weights):
    """Boublík–Mansoori–Carnahan–Starling–Leland Z from ξ_k = (π/6) n ⟨σ^k⟩ (σ = 2a)."""
    s = 2 * np.asarray(radii, float)
    w = np.asarray(weights, float) / np.sum(weights)
    n = nu / (math.pi / 6 * np.sum(w * s ** 3))
    xi = [math.pi / 6 * n * np.sum(w * s ** k) for k in range(4)]
    return (6 / (math.pi * n)) * (xi[0] / (1 - xi[3]) + 3 * xi[1] * xi[2] / (1 - xi[3]) ** 2
                                  + (3 - xi[3]) * xi[2] ** 3 / (1 - xi[3]) ** 3)


def test_polydisperse_g0_case23():
    nus = np.linspace(0.0, 0.6, 13)
    # O1 = O2 = 1 recovers case 22
    assert np.allclose(g0_polydisperse(nus, 1.0, 1.0), g0_cs(nus), rtol=1e-14)
    assert size_moment_ratios([0.5] * 7) == pytest.approx((1.0, 1.0), rel=1e-14)
    # bidisperse 1:2 by number: ⟨a⟩ = 3/2, ⟨a²⟩ = 5/2, ⟨a³⟩ = 9/2
    O1, O2 = size_moment_ratios([1.0, 2.0], [0.5, 0.5])
    assert (O1, O2) == pytest.approx((3 / 2 * 5 / 2 / (9 / 2), (5 / 2) ** 3 / (9 / 2) ** 2), rel=1e-14)
    assert size_moment_ratios([1, 1, 1, 2]) == pytest.approx(size_moment_ratios([1, 2], [3, 1]), rel=1e-14)
    rng = np.random.default_rng(23)
    for radii, weights in [([1.0, 2.0], [0.5, 0.5]), ([1.0, 1.4], [0.3, 0.7]),
                           (rng.uniform(0.5, 1.5, 50), np.ones(50))]:
        O1, O2 = size_moment_ratios(radii, weights)
        assert 0 < O1 < 1 and 0 < O2 < 1
        for nu in (0.05, 0.25, 0.45, 0.6):
            z = 1 + 4 * nu * g0_polydisperse(nu, O1, O2)
            assert z == pytest.approx(bmcsl_z(nu, radii, weights), rel=1e-12)   # it is BMCSL
            assert z < 1 + 4 * nu * g0_cs(nu)   # the mixture pressure lies below the monodisperse one


def enskog_shear(nu, T, d, rho, g):
    mu0 = 5 * rho * d * math.sqrt(math.pi * T) / 96
    return mu0 / g * ((1 + 8 / 5 * nu * g) ** 2 + 768 / (25 * math.pi) * nu ** 2 * g ** 2)


def enskog_conductivity(nu, T, d, rho, g):
    k0 = 75 * rho * d * math.sqrt(math.pi * T) / 384
    return k0 / g * ((1 + 12 / 5 * nu * g) ** 2 + 512 / (25 * math.pi) * nu ** 2 * g ** 2)


@pytest.mark.parametrize("nu", [0.0, 0.01, 0.1, 0.25, 0.4, 0.55])
def test_elastic_enskog_limits_case24(nu):
    T, d, rho = 0.37, 1.3, 2.1
    g = g0_cs(nu)
    assert shear_viscosity_lun(nu, T, 1.0, d, rho, g) == pytest.approx(enskog_shear(nu, T, d, rho, g), rel=1e-13)
    assert conductivity_lun(nu, T, 1.0, d, rho, g) == pytest.approx(enskog_conductivity(nu, T, d, rho, g),
                                                                    rel=1e-13)
    # Enskog's elastic bulk viscosity (4/9) n² d⁴ g0 √(π m k_B T), k_B T = m T (T per unit mass)
    m = rho * math.pi * d ** 3 / 6
    n = nu / (math.pi * d ** 3 / 6)
    mub = 4 / 9 * n ** 2 * d ** 4 * g * math.sqrt(math.pi * m * m * T)
    assert bulk_viscosity_lun(nu, T, 1.0, d, rho, g) == pytest.approx(mub, rel=1e-13, abs=1e-300)
    assert dissipation_rate_lun(nu, T, 1.0, d, rho, g) == 0.0
    # the dilute limit of the elastic gas: Chapman's μ0 and κ0
    if nu == 0.0:
        assert shear_viscosity_lun(0.0, T, 1.0, d, rho, 1.0) == pytest.approx(5 * rho * d * math.sqrt(math.pi * T) / 96)
        assert conductivity_lun(0.0, T, 1.0, d, rho, 1.0) == pytest.approx(75 * rho * d * math.sqrt(math.pi * T) / 384)


def mfix_lun(nu, T, e, d, rho, g):
    """The Lun et al. coefficients as MFIX writes them (calc_mu_s.f, GT_PDE_LUN, α = 1): shear
    viscosity through its bulk-viscosity term, conductivity with 1/g0 factored out."""
    eta = (1 + e) / 2
    mu_s0 = 5 * math.sqrt(math.pi * T) * d * rho / 96
    mu_b = 256 * mu_s0 * nu * nu * g / (5 * math.pi)        # MFIX's Mu_b_v; the bulk viscosity is η·Mu_b_v
    mu = mu_s0 / (eta * (2 - eta) * g) * (1 + 1.6 * eta * nu * g) * (1 + 1.6 * eta * (3 * eta - 2) * nu * g) \
        + 0.6 * mu_b * eta
    kth = 75 * rho * d * math.sqrt(math.pi * T) / (48 * eta * (41 - 33 * eta))
    kappa = kth / g * ((1 + 12 / 5 * eta * nu * g) * (1 + 12 / 5 * eta * eta * (4 * eta - 3) * nu * g)
                       + 64 / (25 * math.pi) * (41 - 33 * eta) * (eta * nu * g) ** 2)
    p = rho * nu * (1 + 4 * eta * nu * g) * T
    return p, mu, eta * mu_b, kappa


@pytest.mark.parametrize("nu, e", [(0.05, 0.9), (0.25, 0.9), (0.25, 0.5), (0.4, 0.8), (0.55, 0.95)])
def test_lun_against_the_mfix_form(nu, e):
    T, d, rho = 0.8, 0.9, 2.6
    g = g0_cs(nu)
    p, mu, mub, kappa = mfix_lun(nu, T, e, d, rho, g)
    assert pressure_lun(nu, T, e, rho, g) == pytest.approx(p, rel=1e-13)
    assert shear_viscosity_lun(nu, T, e, d, rho, g) == pytest.approx(mu, rel=1e-13)
    assert bulk_viscosity_lun(nu, T, e, d, rho, g) == pytest.approx(mub, rel=1e-13)
    assert conductivity_lun(nu, T, e, d, rho, g) == pytest.approx(kappa, rel=1e-13)


# μ/(ρ_p d √T), κ/(ρ_p d √T), μ_b/(ρ_p d √T), Γ d/(ρ_p T^1.5) at ν = 0.25 with CS g0
# (docs/continuum_closures.md; computed once from the formulas above)
TABLE_025 = {1.0: (0.2660135122, 1.1333538395, 0.1950284980, 0.0),
             0.9: (0.2444070480, 0.8813454943, 0.1852770731, 0.1667493658),
             0.8: (0.2248872869, 0.7099787738, 0.1755256482, 0.3159461668)}


@pytest.mark.parametrize("e", sorted(TABLE_025))
def test_lun_tabulated_values(e):
    g = g0_cs(0.25)
    got = (shear_viscosity_lun(0.25, 1.0, e, 1.0, 1.0, g), conductivity_lun(0.25, 1.0, e, 1.0, 1.0, g),
           bulk_viscosity_lun(0.25, 1.0, e, 1.0, 1.0, g), dissipation_rate_lun(0.25, 1.0, e, 1.0, 1.0, g))
    assert got == pytest.approx(TABLE_025[e], rel=1e-9, abs=1e-12)
    # scalings: μ, κ, μ_b ∝ ρ_p d √T; Γ ∝ ρ_p T^1.5/d
    assert shear_viscosity_lun(0.25, 4.0, e, 2.0, 3.0, g) == pytest.approx(12 * got[0], rel=1e-13)
    assert dissipation_rate_lun(0.25, 4.0, e, 2.0, 3.0, g) == pytest.approx(12 * got[3], rel=1e-13, abs=1e-300)


@pytest.mark.parametrize("nu, r", [(0.25, 0.9), (0.1, 0.5), (0.5, 0.95), (0.01, 0.99)])
def test_dissipation_reproduces_haff_tau_case18(nu, r):
    """(3/2) ρ_p ν dT/dt = −Γ = −A T^(3/2)  ⇒  T = T0 (1 + t/τ)⁻², τ = 3 ρ_p ν/(A √T0)."""
    rho, d, T0 = 6 / math.pi, 1.0, 1 / 3          # m = 1: T0 per unit mass = T0 in energy units
    m = rho * math.pi * d ** 3 / 6
    A = dissipation_rate_lun(nu, T0, r, d, rho, g0_cs(nu)) / T0 ** 1.5
    tau = 3 * rho * nu / (A * math.sqrt(T0))
    assert tau == pytest.approx(haff_tau(nu, r, m * T0, m, d), rel=1e-13)
    # and ζ = Γ/((3/2) ρ_p ν T) = (1 − r²) ω_E/3
    zeta = dissipation_rate_lun(nu, T0, r, d, rho, g0_cs(nu)) / (1.5 * rho * nu * T0)
    assert zeta == pytest.approx((1 - r * r) * C.enskog_collision_frequency(nu, m * T0, m, d) / 3, rel=1e-13)


def test_arrays_elementwise():
    nu = np.array([0.05, 0.2, 0.45])
    T = np.array([0.1, 1.0, 3.0])
    g = g0_cs(nu)
    for f in (shear_viscosity_lun, bulk_viscosity_lun, conductivity_lun, dissipation_rate_lun):
        vec = f(nu, T, 0.85, 1.0, 2.0, g)
        assert vec.shape == (3,)
        assert np.allclose(vec, [f(float(a), float(b), 0.85, 1.0, 2.0, float(c)) for a, b, c in zip(nu, T, g)],
                           rtol=1e-14)


@pytest.mark.parametrize("call, key", [
    (lambda: g0_cs(1.0), "nu"), (lambda: g0_cs(np.array([0.2, -0.1])), "nu"),
    (lambda: pressure_lun(0.2, -1.0, 0.9, 1.0, 1.5), "T"),
    (lambda: shear_viscosity_lun(0.2, 1.0, 1.1, 1.0, 1.0, 1.5), "e"),
    (lambda: conductivity_lun(0.2, 1.0, 0.9, 0.0, 1.0, 1.5), "d"),
    (lambda: bulk_viscosity_lun(0.2, 1.0, 0.9, 1.0, -2.0, 1.5), "rho_p"),
    (lambda: dissipation_rate_lun(0.2, 1.0, 0.9, 1.0, 1.0, float("nan")), "g0"),
    (lambda: g0_polydisperse(0.3, 1.2, 0.9), "O1"),
    (lambda: size_moment_ratios([1.0, -2.0]), "radii"),
    (lambda: size_moment_ratios([1.0, 2.0], [1.0]), "weights")])
def test_bad_input_names_the_key(call, key):
    with pytest.raises(ValueError, match=key):
        call()


@pytest.mark.fem
def test_closures_on_ufl_expressions():
    """The same functions build UFL integrands from dolfinx Constants/Functions (through the
    public continuum.fields; without FEniCSx this test fails, not skips)."""
    from continuum import fields

    mesh = fields.create_mesh([0.0], [1.0], [4])
    V = fields.scalar_space(mesh, "P1")
    nu = fields.function(V, 0.3)
    T = fields.constant(mesh, 0.7)
    e, d, rho = 0.85, 1.2, 2.0

    def integral(expr):
        return fields.integrate(expr, mesh)

    g = g0_cs(nu)
    g_poly = g0_polydisperse(nu, 0.9, 0.8)
    assert integral(g) == pytest.approx(g0_cs(0.3), rel=1e-12)
    assert integral(g_poly) == pytest.approx(g0_polydisperse(0.3, 0.9, 0.8), rel=1e-12)
    from continuum.kinetic.closures import (bulk_viscosity_gd99, conductivity_gd99, dg0_cs_dnu,
                                            dissipation_rate_gd99, heat_flux_nu_coefficient_gd99,
                                            shear_viscosity_gd99)
    for f in (shear_viscosity_lun, bulk_viscosity_lun, conductivity_lun, dissipation_rate_lun,
              shear_viscosity_gd99, bulk_viscosity_gd99, conductivity_gd99, dissipation_rate_gd99):
        assert integral(f(nu, T, e, d, rho, g)) == pytest.approx(f(0.3, 0.7, e, d, rho, g0_cs(0.3)), rel=1e-12)
    assert integral(heat_flux_nu_coefficient_gd99(nu, T, e, d, rho, g, dg0_cs_dnu(nu))) == pytest.approx(
        heat_flux_nu_coefficient_gd99(0.3, 0.7, e, d, rho, g0_cs(0.3), dg0_cs_dnu(0.3)), rel=1e-12)
    assert integral(pressure_lun(nu, T, e, rho, g)) == pytest.approx(pressure_lun(0.3, 0.7, e, rho, g0_cs(0.3)),
                                                                     rel=1e-12)


# --- Garzó & Dufty (1999) -------------------------------------------------------------------

from continuum.kinetic.closures import (bulk_viscosity_gd99, conductivity_gd99, dg0_cs_dnu,  # noqa: E402
                                        dissipation_rate_gd99, heat_flux_nu_coefficient_gd99,
                                        shear_viscosity_gd99)


@pytest.mark.parametrize("nu", [0.0, 0.1, 0.3, 0.55])
def test_gd99_elastic_limit_is_enskog(nu):
    T, d, rho = 0.6, 1.1, 2.5
    g = g0_cs(nu)
    assert shear_viscosity_gd99(nu, T, 1.0, d, rho, g) == pytest.approx(enskog_shear(nu, T, d, rho, g), rel=1e-13)
    assert conductivity_gd99(nu, T, 1.0, d, rho, g) == pytest.approx(enskog_conductivity(nu, T, d, rho, g),
                                                                     rel=1e-13)
    assert bulk_viscosity_gd99(nu, T, 1.0, d, rho, g) == pytest.approx(bulk_viscosity_lun(nu, T, 1.0, d, rho, g),
                                                                       rel=1e-13, abs=1e-300)
    if nu > 0:
        assert heat_flux_nu_coefficient_gd99(nu, T, 1.0, d, rho, g, dg0_cs_dnu(nu)) == pytest.approx(0.0, abs=1e-15)


def mfix_gd99(nu, T, e, d, rho, chi):
    """η, μ_b, κ of MFIX's GD_99 model (calc_mu_s.f, GT_PDE_GD; no gas), retyped term by term."""
    c_star = 32.0 * (1.0 - e) * (1.0 - 2.0 * e * e) / (81.0 - 17.0 * e + 30.0 * e * e * (1.0 - e))
    zeta0_star = (5.0 / 12.0) * chi * (1.0 - e * e) * (1.0 + (3.0 / 32.0) * c_star)
    nu_eta_star = chi * (1.0 - 0.25 * (1.0 - e) * (1.0 - e)) * (1.0 - (c_star / 64.0))
    gamma_star = (4.0 / 5.0) * (32.0 / math.pi) * nu * nu * chi * (1.0 + e) * (1.0 - (c_star / 32.0))
    eta_k_star = (1.0 - (2.0 / 5.0) * (1.0 + e) * (1.0 - 3.0 * e) * nu * chi) / (nu_eta_star - 0.5 * zeta0_star)
    eta_star = eta_k_star * (1.0 + (4.0 / 5.0) * nu * chi * (1.0 + e)) + (3.0 / 5.0) * gamma_star
    m = math.pi / 6 * d ** 3 * rho
    eta0 = 5.0 * m * math.sqrt(T / math.pi) / (16.0 * d * d)
    press_star = 1.0 + 2.0 * (1.0 + e) * nu * chi
    kappa0 = (15.0 / 4.0) * eta0
    nu_kappa_star = (chi / 3.0) * (1.0 + e) * (1.0 + (33.0 / 16.0) * (1.0 - e) + ((19.0 - 3.0 * e) / 1024.0) * c_star)
    kappa_k_star = (2.0 / 3.0) * (1.0 + 0.5 * (1.0 + press_star) * c_star + (3.0 / 5.0) * nu * chi * (1.0 + e) ** 2
                                  * (2.0 * e - 1.0 + (0.5 * (1.0 + e) - 5.0 / (3 * (1.0 + e))) * c_star)) \
        / (nu_kappa_star - 2.0 * zeta0_star)
    kappa_star = kappa_k_star * (1.0 + (6.0 / 5.0) * nu * chi * (1.0 + e)) \
        + (256.0 / 25.0) * (nu * nu / math.pi) * chi * (1.0 + e) * (1.0 + (7.0 / 32.0) * c_star)
    return eta0 * eta_star, eta0 * gamma_star, kappa0 * kappa_star


@pytest.mark.parametrize("nu, e", [(0.05, 0.9), (0.25, 0.7), (0.4, 0.5), (0.55, 0.95)])
def test_gd99_against_the_mfix_form(nu, e):
    T, d, rho = 0.8, 0.9, 2.6
    g = g0_cs(nu)
    eta, mub, kappa = mfix_gd99(nu, T, e, d, rho, g)
    assert shear_viscosity_gd99(nu, T, e, d, rho, g) == pytest.approx(eta, rel=1e-13)
    assert bulk_viscosity_gd99(nu, T, e, d, rho, g) == pytest.approx(mub, rel=1e-13)
    assert conductivity_gd99(nu, T, e, d, rho, g) == pytest.approx(kappa, rel=1e-13)


@pytest.mark.parametrize("e", [0.9, 0.7, 0.5])
def test_gd99_dilute_limit_brey_et_al(e):
    """ν → 0: the Boltzmann (Brey, Dufty, Kim & Santos 1998) forms with χ = 1:
    η* = 1/(ν_η* − ζ*/2), κ* = (2/3)(1 + c*)/(ν_κ* − 2ζ*), μ* = 2ζ*(κ* + c*/(3ζ*))/(2ν_κ* − 3ζ*)."""
    a2 = 16 * (1 - e) * (1 - 2 * e * e) / (9 + 72 - e * (41 - 24) + 30 * e * e * (1 - e))   # case 20, D = 3
    c = 2 * a2
    zeta = 5 / 12 * (1 - e * e) * (1 + 3 * c / 32)
    nu_eta = (3 - e) * (1 + e) / 4 * (1 - c / 64)
    nu_kappa = (1 + e) / 3 * (1 + 33 / 16 * (1 - e) + (19 - 3 * e) / 1024 * c)
    eta_s = 1 / (nu_eta - zeta / 2)
    kappa_s = 2 / 3 * (1 + c) / (nu_kappa - 2 * zeta)
    mu_s = 2 * zeta * (kappa_s + c / (3 * zeta)) / (2 * nu_kappa - 3 * zeta)
    T, d, rho, nu = 1.0, 1.0, 1.0, 1e-9
    eta0 = 5 * rho * d * math.sqrt(math.pi * T) / 96
    kappa0 = 15 / 4 * eta0
    assert shear_viscosity_gd99(nu, T, e, d, rho, 1.0) == pytest.approx(eta0 * eta_s, rel=1e-7)
    assert conductivity_gd99(nu, T, e, d, rho, 1.0) == pytest.approx(kappa0 * kappa_s, rel=1e-7)
    assert heat_flux_nu_coefficient_gd99(nu, T, e, d, rho, 1.0, 2.5) * nu / (T * kappa0) == pytest.approx(mu_s, rel=1e-7)
    assert mu_s > 0 and kappa_s > 1 and eta_s > 1


def test_gd99_cooling_is_the_sonine_corrected_lun_rate():
    for e in (0.95, 0.9, 0.8, 0.5):
        a2 = 16 * (1 - e) * (1 - 2 * e * e) / (81 - 17 * e + 30 * e * e * (1 - e))
        g = g0_cs(0.3)
        assert dissipation_rate_gd99(0.3, 0.5, e, 1.0, 2.0, g) == pytest.approx(
            dissipation_rate_lun(0.3, 0.5, e, 1.0, 2.0, g) * (1 + 3 * a2 / 16), rel=1e-13)


def test_dg0_cs_dnu_is_the_derivative():
    for nu in (0.05, 0.3, 0.6):
        h = 1e-6
        assert dg0_cs_dnu(nu) == pytest.approx((g0_cs(nu + h) - g0_cs(nu - h)) / (2 * h), rel=1e-8)
