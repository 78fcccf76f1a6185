"""The homogeneous reduction (Haff ODE), its Sonine correction and the linear theory of the shear
instability (validation cases 18–21).

Units: T per unit mass; the reference gas has d = 1, m = 1 (ρ_p = 6/π), T0 = 1/3 (⟨v²⟩ = 1).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from continuum.kinetic import haff as H
from continuum.kinetic.closures import enskog_collision_frequency, g0_cs, haff_tau

RHO = 6 / math.pi


@pytest.mark.parametrize("r, a2", [(0.9, -0.014560), (0.8, -0.012577), (0.95, -0.009728)])
def test_sonine_a2_case20(r, a2):
    assert H.sonine_a2(r) == pytest.approx(a2, abs=5e-7)


def test_sonine_kurtosis_and_tau_case20():
    a2 = H.sonine_a2(0.9)
    assert 5 / 3 * (1 + a2) == pytest.approx(1.64240, abs=5e-6)          # ⟨v⁴⟩/⟨v²⟩² at r = 0.9
    t0 = H.haff_time(0.25, 0.9, 1.0, 1 / 3)
    ts = H.haff_time(0.25, 0.9, 1.0, 1 / 3, sonine=True)
    assert ts / t0 - 1 == pytest.approx(0.0027, abs=5e-5)                # "τ is changed by only +0.27 %"
    assert H.sonine_a2(1.0) == 0.0 and H.sonine_a2(1 / math.sqrt(2)) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("nu, r", [(0.25, 0.9), (0.05, 0.5), (0.45, 0.98)])
def test_haff_time_is_case18_tau(nu, r):
    T0 = 1 / 3
    assert H.haff_time(nu, r, 1.0, T0) == pytest.approx(haff_tau(nu, r, T0, 1.0, 1.0), rel=1e-13)
    assert H.collision_frequency(nu, T0, 1.0) == pytest.approx(enskog_collision_frequency(nu, T0, 1.0, 1.0),
                                                               rel=1e-13)
    assert H.cooling_rate(nu, T0, r, 1.0) == pytest.approx((1 - r * r) * H.collision_frequency(nu, T0, 1.0) / 3,
                                                           rel=1e-13)
    # case 18's reference gas: τ = 7.790363 at ν = 0.25, r = 0.9
    if (nu, r) == (0.25, 0.9):
        assert H.haff_time(nu, r, 1.0, T0) == pytest.approx(7.790363, rel=1e-6)


@pytest.mark.parametrize("sonine", [False, True])
@pytest.mark.parametrize("nu, r", [(0.25, 0.9), (0.1, 0.6)])
def test_closed_form_against_numerical_ode(nu, r, sonine):
    T0, d = 1 / 3, 1.0
    tau = H.haff_time(nu, r, d, T0, sonine=sonine)
    t = np.linspace(0.0, 20 * tau, 201)
    closed = H.haff_temperature(t, nu, r, d, T0, sonine=sonine)
    numeric = H.solve_haff_ode(t, nu, r, d, RHO, T0, sonine=sonine)
    assert numeric[0] == T0
    assert np.max(np.abs(numeric / closed - 1)) < 1e-8
    assert closed[-1] / T0 == pytest.approx(1 / 21 ** 2, rel=1e-12)
    # the right-hand side is −ζT
    assert H.haff_rhs(T0, nu, r, d, RHO, sonine=sonine) == pytest.approx(
        -H.cooling_rate(nu, T0, r, d, sonine=sonine) * T0, rel=1e-13)


def test_no_cooling_when_elastic():
    t = np.linspace(0, 50, 11)
    assert H.haff_time(0.25, 1.0, 1.0, 1 / 3) == math.inf
    assert np.all(H.haff_temperature(t, 0.25, 1.0, 1.0, 1 / 3) == 1 / 3)
    assert np.allclose(H.solve_haff_ode(t, 0.25, 1.0, 1.0, RHO, 1 / 3), 1 / 3, rtol=1e-14)


@pytest.mark.parametrize("call, key", [
    (lambda: H.solve_haff_ode([0, 1], 0.0, 0.9, 1.0, RHO, 1.0), "nu"),
    (lambda: H.solve_haff_ode([0, 1], 0.25, 0.9, 1.0, RHO, -1.0), "T0"),
    (lambda: H.solve_haff_ode([1, 0], 0.25, 0.9, 1.0, RHO, 1.0), "t"),
    (lambda: H.haff_temperature([0, 1], 0.25, 1.5, 1.0, 1.0), "e"),
    (lambda: H.box_shear_modes(-1.0, 0.25, 0.9, 1.0), "L"),
    (lambda: H.sonine_a2(0.9, dimension=4), "dimension")])
def test_bad_input(call, key):
    with pytest.raises(ValueError, match=key):
        call()


# case 21: ν, r, k⊥d, L⊥/d, N, L/d, L/L⊥, e-folds per collision, C for growth by √N
CASE21 = [(0.25, 0.90, 0.47689, 13.18, 1e5, 59.39, 4.51, 33.2, 190),
          (0.25, 0.90, 0.47689, 13.18, 1e4, 27.57, 2.09, 40.9, 190),
          (0.25, 0.90, 0.47689, 13.18, 1e6, 127.9, 9.71, 31.9, 220),
          (0.25, 0.80, 0.68433, 9.18, 1e5, 59.39, 6.47, 17.1, 100),
          (0.25, 0.95, 0.33449, 18.78, 1e5, 59.39, 3.16, 68.4, 390)]


@pytest.mark.parametrize("nu, r, kd, Lp, N, L, ratio, efold, csqrt", CASE21)
def test_shear_instability_table_case21(nu, r, kd, Lp, N, L, ratio, efold, csqrt):
    kperp = H.shear_mode_cutoff(nu, r, 1.0)
    assert kperp == pytest.approx(kd, abs=5e-6)
    assert 2 * math.pi / kperp == pytest.approx(Lp, abs=5e-3)
    box = H.box_side(N, nu)
    # L = (Nπ/(6ν))^(1/3) d: 59.3863, 27.5647, 127.944 — the table's 27.57 is 27.5647 rounded up
    # (flagged in docs/continuum_closures.md), hence 0.01 d rather than half a unit of its last digit
    assert box == pytest.approx(L, abs=1e-2 if L < 100 else 5e-2)
    assert box * kperp / (2 * math.pi) == pytest.approx(ratio, abs=5e-3)
    lam = H.shear_mode_growth_per_collision(2 * math.pi / box, nu, r, 1.0)
    assert float(lam) == pytest.approx((1 - r * r) / 6 * (1 - (2 * math.pi / box / kperp) ** 2), rel=1e-13)
    assert 1 / lam == pytest.approx(efold, abs=0.05)
    # "≈" in the table: the computed 191, 189, 220, 98, 394 round to the listed values
    assert math.log(math.sqrt(N)) / lam == pytest.approx(csqrt, rel=0.05)
    modes = H.box_shear_modes(box, nu, r, 1.0, N=N)
    first = modes[0]
    assert first["n2"] == 1 and first["wavevectors"] == 6 and first["modes"] == 12
    assert first["lam"] == pytest.approx(float(lam), rel=1e-13)
    assert first["collisions_sqrtN"] == pytest.approx(math.log(math.sqrt(N)) / lam, rel=1e-13)
    assert all(m["k"] < kperp for m in modes) and all(m["lam"] > 0 for m in modes)
    assert max(m["n2"] for m in modes) < ratio ** 2 <= max(m["n2"] for m in modes) + 3


def test_case21_needs_the_inelastic_lun_viscosity():
    """The table's k⊥d = 0.47689 uses μ at e = r; the elastic (Enskog) μ gives 0.4571."""
    from continuum.kinetic.closures import shear_viscosity_lun
    zeta = H.cooling_rate(0.25, 1.0, 0.9, 1.0)
    mu_el = shear_viscosity_lun(0.25, 1.0, 1.0, 1.0, 1.0, g0_cs(0.25)) / 0.25
    assert math.sqrt(zeta / (2 * mu_el)) == pytest.approx(0.45711, abs=5e-5)


def test_shear_mode_amplitude_against_direct_integration():
    """du/dt = −ν_kin(T(t)) k² u with T(t) from the numerical Haff ODE: the closed forms of
    :func:`shear_mode_amplitude` follow, and u/√T grows as exp(λ C(t)) (cases 19, 21)."""
    nu, r, d, T0 = 0.25, 0.9, 1.0, 1 / 3
    tau = H.haff_time(nu, r, d, T0)
    k = 0.5 * H.shear_mode_cutoff(nu, r, d)
    t = np.linspace(0, 10 * tau, 51)

    def rhs(tt, y):
        T = H.haff_temperature(tt, nu, r, d, T0)
        return [-H.kinematic_viscosity(nu, float(T), r, d) * k * k * y[0]]

    u = solve_ivp(rhs, (0, t[-1]), [1.0], method="DOP853", t_eval=t, rtol=1e-11, atol=1e-14).y[0]
    amp, rel = H.shear_mode_amplitude(t, k, nu, r, d, T0)
    assert np.max(np.abs(u / amp - 1)) < 1e-8
    T = H.solve_haff_ode(t, nu, r, d, RHO, T0)
    assert np.max(np.abs(u / np.sqrt(T / T0) / rel - 1)) < 1e-7
    C = H.collisions_from_time(t, tau, H.collision_frequency(nu, T0, d))
    lam = H.shear_mode_growth_per_collision(k, nu, r, d)
    assert np.allclose(rel, np.exp(lam * C), rtol=1e-12)
    assert np.allclose(H.time_from_collisions(C, tau, H.collision_frequency(nu, T0, d)), t, rtol=1e-12,
                       atol=1e-12)
    # a mode at k⊥ is neutral relative to the thermal speed
    assert np.allclose(H.shear_mode_amplitude(t, H.shear_mode_cutoff(nu, r, d), nu, r, d, T0)[1], 1.0,
                       rtol=1e-12)


def test_demo_reduction_needs_no_dolfinx():
    """The cooling demo's continuum curve comes from the homogeneous reduction alone: importing it
    (and the demo module) loads no dolfinx, and it is Haff's law with the case-18 τ."""
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    code = ("import sys, math, numpy as np\n"
            "from coupling.cooling import continuum_energy_ratio\n"
            "from continuum.kinetic.closures import haff_tau, haff_energy_ratio\n"
            "gp = dict(nu=0.25, m=1.0, d=1.0, T0=1/3, dimension=3)\n"
            "t = np.linspace(0, 30, 31)\n"
            "e = continuum_energy_ratio(t, gp, 0.9)\n"
            "ref = haff_energy_ratio(t, haff_tau(0.25, 0.9, 1/3, 1.0, 1.0))\n"
            "assert np.max(np.abs(e / ref - 1)) < 1e-8, e / ref\n"
            "assert 'dolfinx' not in sys.modules and 'ufl' not in sys.modules\n"
            "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(root),
                       env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


@pytest.mark.fem
def test_pde_homogeneous_cooling_follows_the_reduction():
    """Cross-check with the solver: the (ν, u, T) balance on a uniform box keeps the state uniform
    and follows this module's closed form within 0.5 % (issue 6) up to t = 5τ."""
    from continuum.kinetic.problems import homogeneous_cooling
    nu, r, T0 = 0.25, 0.9, 1 / 3
    tau = H.haff_time(nu, r, 1.0, T0)
    res = homogeneous_cooling(nu, r, T0, 5 * tau, d=1.0, rho_p=RHO, dim=1, n=4)
    assert res.tau == pytest.approx(tau, rel=1e-13)
    assert res.t[-1] == pytest.approx(5 * tau, rel=1e-9)
    closed = H.haff_temperature(res.t, nu, r, 1.0, T0)
    assert np.max(np.abs(res.T_mean / closed - 1)) < 5e-3
    assert np.max(res.nu_spread) < 1e-10 and np.max(res.u_max) < 1e-10


@pytest.mark.fem
@pytest.mark.parametrize("q", [0.5, 1.5])
def test_pde_shear_mode_follows_linear_theory(q):
    """Perturbed cooling (issue 6): the solver's transverse mode u_x ∝ cos(kz), k = q k_⊥, against
    :func:`shear_mode_amplitude`: u/u0 = (1 + t/τ)^(−q²) within 1 % to t = 3τ, and u/√T grows
    (q < 1) or decays (q > 1) with the exponent 1 − q² within 0.01."""
    from continuum.kinetic.problems import perturbed_cooling_shear
    nu, r, T0 = 0.25, 0.9, 1 / 3
    res = perturbed_cooling_shear(nu, r, T0, q, 3.0, rho_p=RHO)
    assert res.k == pytest.approx(q * H.shear_mode_cutoff(nu, r, 1.0), rel=1e-13)
    amp, rel = H.shear_mode_amplitude(res.t, res.k, nu, r, 1.0, T0)
    assert np.max(np.abs(res.amplitude / res.amplitude[0] / amp - 1)) < 1e-2
    assert res.exponent_measured == pytest.approx(1 - q * q, abs=1e-2)
    growth = res.amplitude[-1] / np.sqrt(res.T_mean[-1]) / (res.amplitude[0] / np.sqrt(res.T_mean[0]))
    assert (growth > 1) == (q < 1)
    assert growth == pytest.approx(rel[-1], rel=1e-2)


def test_shear_instability_onset_case21():
    """C = ln(√N)/λ and t/τ = exp(C(1 − r²)/6) − 1: N = 1e5, r = 0.9 gives C = 191 and t ≈ 425τ
    (case 21: "C = 190 to t ≈ 400 τ"); C = 100 ↔ t ≈ 23τ as in case 21's text."""
    o = H.shear_instability_onset(1e5, 0.25, 0.9)
    assert o["C"] == pytest.approx(191.2, abs=0.1)
    assert o["t_over_tau"] == pytest.approx(math.expm1(o["C"] * 0.19 / 6), rel=1e-12)
    assert 380 < o["t_over_tau"] < 450
    assert H.time_from_collisions(100, 1.0, 6 / 0.19) == pytest.approx(22.7, abs=0.1)
    # a box smaller than L_⊥ has no unstable transverse mode
    small = H.shear_instability_onset(500, 0.25, 0.9)
    assert small["L_over_Lperp"] < 1 and small["C"] == math.inf
    assert H.box_shear_modes(small["L"], 0.25, 0.9, 1.0) == []
