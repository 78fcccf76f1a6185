"""The closure set of the kinetic-theory solver is selectable (Gas(closures="lun" | "garzo-dufty"))
and selecting Garzó & Dufty, PRE 59 (1999) 5895, changes what the solver computes as their
coefficients predict:

* homogeneous cooling follows T0 (1 + t/τ)⁻² with GD99's cooling rate ζ = ζ_Lun (1 + 3c*/32),
  c* = 2a₂ (the first Sonine correction, validation case 20) — at e = 0.5 τ is 0.97 % shorter
  than Lun's, and the PDE leaves Lun's law by 1.8 % at 10 τ;
* uniform shear reaches T = μ(T=1) γ̇²/Γ(T=1) of GD99's viscosity and cooling rate (5.6 % above
  Lun's at ν = 0.2, e = 0.8) from Lun's temperature;
* a gas heated by two walls at T_w (no shear) has the profiles of the boundary-value problem
  p(ν, T) = const, (κT' + μ_ν ν')' = Γ, ∫ν = ν̄ H solved by scipy with the same closures — the
  density-gradient heat flux μ_ν ∇ν included (without it T moves by 3 %);
* the manufactured solution converges at order 2 with GD99 (the ∇ν heat flux in the weak form
  and in the strong residual agree).

Marker fem: without FEniCSx these tests fail, not skip.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from continuum.kinetic import closures as cl
from continuum.kinetic import haff
from continuum.kinetic.balance import Dirichlet, Gas, KineticBalance
from continuum.kinetic.problems import couette_steady, homogeneous_cooling, mms_errors

pytestmark = pytest.mark.fem


def test_closure_key_is_validated_before_compute():
    with pytest.raises(ValueError, match=r"closures = 'gd': allowed 'lun' or 'garzo-dufty'"):
        Gas(restitution=0.9, closures="gd")
    with pytest.raises(ValueError, match=r"closures = 'enskog': allowed 'lun' or 'garzo-dufty'"):
        couette_steady(10.0, 0.2, 0.9, closures="enskog")
    assert Gas(restitution=0.9).closure_set is cl.Lun1984
    assert Gas(restitution=0.9, closures="garzo-dufty").closure_set is cl.GarzoDufty1999
    assert set(cl.CLOSURES) == {"lun", "garzo-dufty"}


def test_dg0_polydisperse_dnu_is_the_derivative():
    """Central differences (h = 1e-6) of g0_polydisperse within 1e-7; O1 = O2 = 1 is dg0_cs_dnu."""
    nu = np.linspace(0.05, 0.55, 11)
    for O1, O2 in ((1.0, 1.0), (0.9, 0.8), (0.7, 0.5)):
        fd = (cl.g0_polydisperse(nu + 1e-6, O1, O2) - cl.g0_polydisperse(nu - 1e-6, O1, O2)) / 2e-6
        np.testing.assert_allclose(cl.dg0_polydisperse_dnu(nu, O1, O2), fd, rtol=1e-7)
    np.testing.assert_allclose(cl.dg0_polydisperse_dnu(nu, 1.0, 1.0), cl.dg0_cs_dnu(nu), rtol=1e-13)


def test_homogeneous_cooling_follows_the_gd99_cooling_rate():
    """ν = 0.25, e = 0.5, 1D periodic box, adaptive BDF2 (rtol 1e-6) to 10 τ_Lun: T within 1e-3 of
    T0 (1 + t/τ_GD)⁻², τ_GD = 2/(ζ_Lun (1 + 3a₂/16)) (measured 2.2e-4; the tolerance is the adaptive
    step's, test_kinetic_fem's rtol test), and more than 1 % from Lun's law (measured 1.8 %)."""
    nu, e = 0.25, 0.5
    tau_lun = haff.haff_time(nu, e, 1.0, 1.0)
    r = homogeneous_cooling(nu, e, 1.0, 10 * tau_lun, dim=1, n=2, closures="garzo-dufty", rtol=1e-6)
    zeta_gd = cl.dissipation_rate_gd99(nu, 1.0, e, 1.0, 1.0, cl.g0_cs(nu)) / (1.5 * nu)   # ζ at T = 1
    assert r.tau == pytest.approx(2.0 / zeta_gd, rel=1e-12)
    assert r.tau / tau_lun == pytest.approx(1.0 / haff.sonine_cooling_factor(e), rel=1e-12)
    T_gd = haff.haff_temperature(r.t, nu, e, 1.0, 1.0, sonine=True)
    T_lun = haff.haff_temperature(r.t, nu, e, 1.0, 1.0)
    assert np.max(np.abs(r.T_mean / T_gd - 1)) < 1e-3
    assert np.max(np.abs(r.T_mean / T_lun - 1)) > 1e-2
    assert r.nu_spread.max() < 1e-12 and r.u_max.max() < 1e-12
    ode = homogeneous_cooling(nu, e, 1.0, 10 * tau_lun, method="ode", closures="garzo-dufty")
    assert np.max(np.abs(ode.T_mean / ode.T_haff - 1)) < 1e-8


@pytest.mark.parametrize("closures", ["garzo-dufty", "lun"])
def test_uniform_shear_reaches_the_temperature_of_the_closure_set(closures):
    """u = ∓U imposed at z = 0, gap (T free: adiabatic ends), ν = 0.2, e = 0.8, started at the
    other set's uniform-shear T: the steady state is uniform with μγ̇² = Γ of the selected set,
    T = μ(1) γ̇²/Γ(1), to 1e-8 (Newton tolerance); the two sets' T differ by 5.6 %."""
    gap, nu, e, U = 10.0, 0.2, 0.8, 0.5
    rate = 2 * U / gap
    g0 = cl.g0_cs(nu)
    T_of = {key: cs.shear_viscosity(nu, 1.0, e, 1.0, 1.0, g0) * rate ** 2 / cs.dissipation_rate(nu, 1.0, e, 1.0, 1.0, g0)
            for key, cs in cl.CLOSURES.items()}
    assert T_of["garzo-dufty"] / T_of["lun"] - 1 == pytest.approx(0.056, abs=1e-3)
    from continuum import fields
    msh = fields.create_mesh([0.0], [gap], [16])
    bcs = [Dirichlet("u", "x-", (0.0, -U, 0.0)), Dirichlet("u", "x+", (0.0, U, 0.0))]
    b = KineticBalance(msh, Gas(restitution=e, closures=closures), velocity_dim=3, dirichlet=bcs)
    other = "lun" if closures == "garzo-dufty" else "garzo-dufty"
    b.set_state(nu, lambda x: np.vstack([0 * x[0], -U + 2 * U * x[0] / gap, 0 * x[0]]), T_of[other])
    assert b.steady(0.5 / math.sqrt(T_of[other]), tol=1e-11) > 3
    lo, hi = b.field_range("T")
    assert abs(lo / T_of[closures] - 1) < 1e-8 and abs(hi / T_of[closures] - 1) < 1e-8
    nlo, nhi = b.field_range("nu")
    assert nhi - nlo < 1e-9 and b.mass() / gap == pytest.approx(nu, rel=1e-12)


def _heated_gap_bvp(H, nu_bar, e, T_w, cs):
    """Half gap [0, H/2] of the gas between two walls at T_w, u = 0: y = (T, ν, Q, m) with
    Q = κT' + μ_ν ν' (minus the heat flux), m = ∫_0^z ν; p(ν, T) = const gives ν' = −(p_T/p_ν) T',
    so T' = Q/(κ − μ_ν p_T/p_ν), Q' = Γ, m' = ν; T(0) = T_w, m(0) = 0, Q(H/2) = 0 (symmetry),
    m(H/2) = ν̄ H/2. p_T, p_ν by central differences of the closure set's pressure."""
    from scipy.integrate import solve_bvp

    def p(n, T):
        return cs.pressure(n, T, e, 1.0, cl.g0_cs(n))

    def rhs(z, y):
        T, n, Q, m = y
        g0 = cl.g0_cs(n)
        kap = cs.conductivity(n, T, e, 1.0, 1.0, g0)
        mun = 0 * n if cs.heat_flux_nu is None else cs.heat_flux_nu(n, T, e, 1.0, 1.0, g0, cl.dg0_cs_dnu(n))
        hT, hn = 1e-7 * T, 1e-7 * n
        pT = (p(n, T + hT) - p(n, T - hT)) / (2 * hT)
        pn = (p(n + hn, T) - p(n - hn, T)) / (2 * hn)
        Tp = Q / (kap - mun * pT / pn)
        return np.vstack([Tp, -pT / pn * Tp, cs.dissipation_rate(n, T, e, 1.0, 1.0, g0), n])

    def bc(ya, yb):
        return np.array([ya[0] - T_w, ya[3], yb[2], yb[3] - nu_bar * H / 2])

    z = np.linspace(0.0, H / 2, 101)
    y0 = np.vstack([np.full_like(z, T_w), np.full_like(z, nu_bar), 0 * z, nu_bar * z])
    sol = solve_bvp(rhs, bc, z, y0, tol=1e-10, max_nodes=100000)
    assert sol.success, sol.message
    return sol


def test_heated_gap_matches_the_boundary_value_problem_of_each_closure_set():
    """Gap 10 d, ν̄ = 0.1, e = 0.9, T = 1 at both walls, no shear (specular walls for u), 128 P1
    cells: T within 1e-4 and ν within 3e-4 of the scipy BVP of the same closure set on the half gap
    (measured 1e-5 and 4e-5: P1's h² error); Garzó–Dufty's and Lun's profiles differ by 4.7 % in T,
    and dropping μ_ν from the GD99 BVP moves T by 3 %: both far outside the tolerance."""
    H, nu_bar, e = 10.0, 0.1, 0.9
    T = {}
    for key in ("garzo-dufty", "lun"):
        r = couette_steady(H, nu_bar, e, n_cells=128, dirichlet=dict(T=(1.0, 1.0)), closures=key)
        assert np.max(np.abs(r.u)) < 1e-6 and r.mean_nu_achieved == pytest.approx(nu_bar, rel=1e-10)
        half = r.z <= H / 2 + 1e-12
        sol = _heated_gap_bvp(H, nu_bar, e, 1.0, cl.CLOSURES[key])
        T_bvp, nu_bvp = sol.sol(r.z[half])[:2]
        assert np.max(np.abs(r.T[half] / T_bvp - 1)) < 1e-4, key
        assert np.max(np.abs(r.nu[half] / nu_bvp - 1)) < 3e-4, key
        assert np.max(np.abs(r.T - r.T[::-1])) < 1e-8          # symmetric about the mid-plane
        T[key] = T_bvp
    assert np.max(np.abs(T["garzo-dufty"] / T["lun"] - 1)) > 0.03

    class WithoutHeatFluxNu(cl.GarzoDufty1999):
        heat_flux_nu = None

    T0 = _heated_gap_bvp(H, nu_bar, e, 1.0, WithoutHeatFluxNu).sol(r.z[half])[0]
    assert np.max(np.abs(T0 / T["garzo-dufty"] - 1)) > 0.02


def test_mms_converges_with_gd99():
    """The manufactured solution of test_kinetic_fem (1D, P1, 8/16/32 cells, BDF2 exact in t)
    with Garzó–Dufty closures: L2 order of ν, u, T at the finest pair in [1.9, 2.15]."""
    errs = [[mms_errors(n, 1, "space", "bdf2", dt=0.05, t_end=0.2, closures="garzo-dufty").errors[k]
             for k in ("nu", "u", "T")] for n in (8, 16, 32)]
    e = np.asarray(errs)
    orders = np.log2(e[:-1] / e[1:])
    assert np.all(orders[-1] > 1.9) and np.all(orders[-1] < 2.15), orders
