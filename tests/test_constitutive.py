"""The anisotropic hypoplastic-style law at a material point (continuum.constitutive), against the
properties the papers state: Magnanimo & Luding, Granular Matter 13 (2011) 225 (the law in the
bi-axial box's eigen-system; isobaric shear; ratcheting under cyclic loading, dilatancy against
contractancy from fast against slow anisotropy) and Kumar, Luding & Magnanimo, Acta Mech. 225
(2014) 2319 (the 3D form, p = 3B ε_v). Pure NumPy, a few ms each.
"""
import math

import numpy as np
import pytest

from continuum.constitutive.law import (Params, State, increment, initial_state, invariants,
                                        isobaric_beta_s, principal_strain, principal_stress,
                                        stress_invariants, stress_ratio_exact, stress_ratio_increment,
                                        tangent)
from continuum.constitutive.path import Segment, drive, drive_steps, mode_path, run_path


def hooke(strain, lam, mu):
    """σ = λ tr(ε) 1 + 2μ ε of a diagonal strain tensor (its principal values)."""
    e = np.asarray(strain, dtype=float)
    return lam * e.sum() + 2.0 * mu * e


def full(e, dim):
    """The principal strains in the law's map: 3D axisymmetric (e2 = e3)."""
    return np.asarray(e if dim == 2 else (e[0], e[1], e[1]), dtype=float)


@pytest.mark.parametrize("dim", [2, 3])
def test_maps_round_trip(dim):
    """The maps of the module docstring are inverse to each other (2D: ε_v = e1 + e2, γ = e1 − e2,
    p = (σ1 + σ2)/2, τ = (σ1 − σ2)/2; 3D axisymmetric, ε_v = tr ε, p = tr σ/3)."""
    ev, g = invariants(principal_strain(0.3, -0.07, dim), dim)
    p, t = stress_invariants(principal_stress(2.5, 0.4, dim), dim)
    assert (ev, g, p, t) == pytest.approx((0.3, -0.07, 2.5, 0.4), abs=1e-15)
    e = principal_strain(0.3, -0.07, dim)
    assert e.sum() == pytest.approx(0.3, abs=1e-15)


@pytest.mark.parametrize("dim", [2, 3])
def test_zero_anisotropy_is_isotropic_linear_elasticity(dim):
    """With A = 0 and far from the critical state (S = 1) the law is Hooke's law σ = λ tr ε 1 + 2μ ε
    (Magnanimo & Luding 2011: B and G the bulk and shear moduli), with d·B = K (2D K = λ + μ,
    3D K = λ + 2μ/3) and 2G = μ: a random strain path, compared in tensor form through the
    invariant maps, to 1e-12. The null, the same path with A = 0.2 μ, misses by far more."""
    lam, mu = 70.0, 30.0
    K = lam + mu if dim == 2 else lam + 2.0 * mu / 3.0
    P = Params(B=K / dim, G=mu / 2.0, s_max=1e12)
    rng = np.random.default_rng(3)
    steps = rng.normal(scale=1e-4, size=(50, 2))
    sigma0 = hooke(full((0.01, 0.01), dim), lam, mu)              # a prestressed isotropic start
    p0, t0 = stress_invariants(sigma0, dim)

    def final(params):
        st = State(*invariants(full((0.01, 0.01), dim), dim), p0, t0, params.A0)
        for de in steps:
            dev, dg = invariants(full(de, dim), dim)
            st = increment(st, dev, dg, params, dim)
        return principal_stress(st.p, st.tau, dim), st

    got, st = final(P)
    want = hooke(full((0.01, 0.01) + steps.sum(axis=0), dim), lam, mu)
    assert np.max(np.abs(got - want)) < 1e-12 * np.max(np.abs(want))
    # one step from an isotropic state (τ = 0: S = 1 for any s_max) is Hooke's exactly too
    P1 = Params(B=K / dim, G=mu / 2.0, s_max=0.3)
    st1 = increment(State(0.0, 0.0, 1.0, 0.0, 0.0), *invariants(full((2e-4, -1e-4), dim), dim), P1, dim)
    want1 = principal_stress(1.0, 0.0, dim) + hooke(full((2e-4, -1e-4), dim), lam, mu)
    assert np.max(np.abs(principal_stress(st1.p, st1.tau, dim) - want1)) < 1e-12
    null, _ = final(P.replace(A0=0.2 * mu))
    assert np.max(np.abs(null - want)) > 1e-4 * np.max(np.abs(want))


def _rate(gamma, gap):
    """The exponential rate λ of gap ∝ exp(−λ γ): least-squares slope of log(gap) against γ."""
    return -np.polyfit(gamma, np.log(gap), 1)[0]


@pytest.mark.parametrize("dim", [2, 3])
def test_isobaric_shear_approaches_limits_at_their_rates(dim):
    """Monotonic γ at constant p (Magnanimo & Luding 2011, isobaric): the S form gives
    ∂s/∂γ = β_s (s_max − s) with β_s = (2G − A²/(d·B))/(p s_max) (dp = 0 eliminates dε_v), and
    dA = β_A (A_max − A)|dγ| gives A_max − A ∝ exp(−β_A γ). Rates fitted from the curves agree
    with these within 1 % (explicit steps of dγ = 2e-5: bias β dγ/2 < 0.3 %); the null rates — 2G/(p s_max)
    without the coupling, and β_A for s — miss by more than 10 %."""
    P = Params(B=100.0, G=50.0, A0=60.0, A_max=60.0, beta_A=40.0, s_max=0.25)   # A held at A_max
    p0 = 2.0
    c = run_path(P, dim, 4, 0.04, 2000, p0=p0)
    assert np.max(np.abs(c.p - p0)) < 1e-12                                   # p held
    want = isobaric_beta_s(p0, P.A_max, P, dim)
    keep = c.gamma > 0.0
    got = _rate(c.gamma[keep], P.s_max - c.s[keep])
    assert got == pytest.approx(want, rel=0.01)
    null = 2.0 * P.G / (p0 * P.s_max)
    assert abs(null / got - 1.0) > 0.10
    # A from A0 = 0: rate β_A; s then follows the integrated rate of the current A
    Q = P.replace(A0=0.0)
    c = run_path(Q, dim, 4, 0.04, 2000, p0=p0)
    keep = c.gamma > 0.0
    assert _rate(c.gamma[keep], Q.A_max - c.A[keep]) == pytest.approx(Q.beta_A, rel=0.01)
    assert abs(_rate(c.gamma[keep], P.s_max - c.s[keep]) / Q.beta_A - 1.0) > 0.10
    bs = isobaric_beta_s(p0, c.A, Q, dim)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (bs[1:] + bs[:-1]) * np.diff(c.gamma))])
    predicted = Q.s_max * (1.0 - np.exp(-integral))
    mid = c.gamma < 0.01                                                      # before round-off
    assert np.max(np.abs(c.s[mid] - predicted[mid])) < 0.01 * Q.s_max


def test_stress_ratio_form_converges_to_its_exponential():
    """The stress-ratio form ds = β_s (s_max − s)|dγ| integrated in steps approaches
    s = s_max − (s_max − s0) exp(−β_s γ) at first order: halving the step halves the error
    (ratio 2 ± 0.2); a reversal (dγ < 0) drives s to −s_max."""
    def integrate(n, gmax=0.1, beta=30.0, smax=0.3):
        s = 0.05
        for _ in range(n):
            s += stress_ratio_increment(s, gmax / n, beta, smax)
        return s
    exact = stress_ratio_exact(0.1, 0.05, 30.0, 0.3)
    e1, e2 = abs(integrate(200) - exact), abs(integrate(400) - exact)
    assert e1 / e2 == pytest.approx(2.0, abs=0.2)
    s = 0.1
    for _ in range(5000):
        s += stress_ratio_increment(s, -1e-3, 30.0, 0.3)
    assert s == pytest.approx(-0.3, abs=1e-9)


def test_driver_step_size_convergence():
    """The driver's explicit increments are first-order accurate: on a deviatoric (mode 2) path the
    differences of p and A between runs with n, 2n and 4n steps shrink by 2 (ratio 2 ± 0.1, as for
    any first-order scheme: the error is c/n + O(1/n²)); a zeroth-order error would give ratio 1.
    (τ, near s_max at the end, has two error terms of opposite sign: 2.17 at these n, 2.85 at n = 100.)"""
    P = Params(B=100.0, G=40.0, A0=5.0, A_max=40.0, beta_A=60.0, s_max=0.3)
    ends = [run_path(P, 2, 2, 0.02, n, p0=1.0) for n in (800, 1600, 3200)]
    for q in ("p", "A"):
        v = [getattr(c, q)[-1] for c in ends]
        assert (v[0] - v[1]) / (v[1] - v[2]) == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("dim", [2, 3])
def test_ratcheting_sign_set_by_rates(dim):
    """A cyclic isobaric path (γ: 0 → a → −a → 0, p held) ratchets: ε_v drifts by the same amount
    every cycle (Magnanimo & Luding 2011), contractant (ε_v grows, compression positive) when the
    anisotropy is slow (β_A = β_s/10) and dilatant when it is fast (β_A = 10 β_s). The null, A = 0,
    has no volumetric response at all."""
    base = Params(B=100.0, G=50.0, A0=0.0, A_max=30.0, beta_A=1.0, s_max=0.3)
    bs = float(isobaric_beta_s(1.0, base.A_max, base, dim))
    drift = {}
    for name, bA in (("slow", bs / 10.0), ("fast", bs * 10.0)):
        c = run_path(base.replace(beta_A=bA), dim, 4, 0.02, 200, p0=1.0, cycles=3)
        ends = c.eps_v[::800]                                  # every cycle's end (γ = 0)
        assert np.max(np.abs(c.gamma[::800])) < 1e-12
        drift[name] = np.diff(ends)
        assert drift[name][2] == pytest.approx(drift[name][1], rel=0.02)     # a steady drift
    assert np.all(drift["slow"] > 1e-5)
    assert np.all(drift["fast"][1:] < -1e-5)
    c = run_path(base.replace(A_max=0.0), dim, 4, 0.02, 200, p0=1.0, cycles=3)
    assert np.max(np.abs(c.eps_v)) == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_modes_keep_their_controls(dim):
    """Each mode holds what it controls: mode 1 the lateral strain, mode 2 the volume, mode 3 the
    side stress, mode 4 the pressure (to round-off: the controls are solved exactly per step)."""
    P = Params(B=80.0, G=30.0, A0=3.0, A_max=20.0, beta_A=50.0, s_max=0.35)
    c1 = run_path(P, dim, 1, 0.01, 100, p0=1.0)
    assert np.max(np.abs(principal_strain(c1.eps_v, c1.gamma, dim)[:, 1])) < 1e-15
    c2 = run_path(P, dim, 2, 0.01, 100, p0=1.0, cycles=1)
    assert np.max(np.abs(c2.eps_v)) < 1e-15
    c3 = run_path(P, dim, 3, 0.01, 100, p0=1.0)
    side = principal_stress(c3.p, c3.tau, dim)[:, 1]
    assert np.max(np.abs(side - 1.0)) < 1e-12 and np.ptp(c3.p) > 0.1
    c4 = run_path(P, dim, 4, 0.01, 100, p0=1.0, cycles=1)
    assert np.max(np.abs(c4.p - 1.0)) < 1e-12 and np.ptp(c4.eps_v) > 0


def test_driver_replays_the_law():
    """The driver's float loop is the law's ``increment``: replaying its strain increments through
    ``increment`` gives the same states to 1e-12 (one law, two entry points)."""
    P = Params(B=80.0, G=30.0, A0=3.0, A_max=20.0, beta_A=50.0, s_max=0.35, n_B=0.5, n_G=0.5)
    c = run_path(P, 2, 4, 0.01, 50, p0=1.0, cycles=1)
    st = initial_state(P, p0=1.0)
    for k in range(len(c.p) - 1):
        st = increment(st, c.eps_v[k + 1] - c.eps_v[k], c.gamma[k + 1] - c.gamma[k], P, 2)
        assert (st.p, st.tau, st.A) == pytest.approx((c.p[k + 1], c.tau[k + 1], c.A[k + 1]), abs=1e-12)
    # the vectorised increment and tangent on arrays (quadrature points) agree with the scalar one
    arr = State(np.zeros(3), np.zeros(3), np.array([1.0, 2.0, 3.0]), np.array([0.1, -0.2, 0.0]), np.ones(3))
    dev, dg = np.array([1e-4, -1e-4, 0.0]), np.array([2e-4, -3e-4, 1e-4])
    out = increment(arr, dev, dg, P, 3)
    for i in range(3):
        one = increment(State(0.0, 0.0, arr.p[i], arr.tau[i], 1.0), dev[i], dg[i], P, 3)
        assert (out.p[i], out.tau[i], out.A[i]) == pytest.approx((one.p, one.tau, one.A), abs=1e-15)
        M = tangent(State(0.0, 0.0, arr.p[i], arr.tau[i], 1.0), P, 3, sign=np.sign(dg[i]))
        assert M @ [dev[i], dg[i]] == pytest.approx([one.p - arr.p[i], one.tau - arr.tau[i]], abs=1e-15)


def test_power_law_moduli():
    """B = B₀ (p/p_ref)^n_B: isotropic compression from p0 follows dp/dε_v = 2B₀ (p/p_ref)^n, whose
    solution for n = 1/2 is √p = √p0 + B₀ ε_v/√p_ref (to 1e-4 at 2000 steps)."""
    P = Params(B=50.0, G=20.0, n_B=0.5, n_G=0.5, p_ref=1.0)
    c = run_path(P, 2, 0, 0.02, 2000, p0=1.0)
    assert np.sqrt(c.p[-1]) == pytest.approx(1.0 + 50.0 * 0.02, rel=1e-4)


def test_tension_is_reported_as_nan():
    """No tension: a path that takes p below 0 under shear gives NaN from there, never a number."""
    P = Params(B=10.0, G=5.0, A0=1.0, A_max=1.0, s_max=0.3)
    c = drive(P, 2, [Segment({"eps_v": -0.2, "gamma": 0.01}, 100)], initial_state(P, p0=1.0))
    assert np.isnan(c.p[-1]) and np.all(np.isfinite(c.p[:20]))


@pytest.mark.parametrize("kw, msg", [
    (dict(B=-1.0, G=1.0), "Params: B = -1.0 outside the allowed range (0.0, inf)"),
    (dict(B=1.0, G=0.0), "Params: G = 0.0 outside the allowed range (0.0, inf)"),
    (dict(B=1.0, G=1.0, A_max=-2.0), "Params: A_max = -2.0 outside the allowed range [0.0, inf)"),
    (dict(B=1.0, G=1.0, beta_A=math.nan), "Params: beta_A = nan outside the allowed range [0.0, inf)"),
    (dict(B=1.0, G=1.0, s_max=0.0), "Params: s_max = 0.0 outside the allowed range (0.0, inf)"),
    (dict(B=1.0, G=1.0, n_B=3.0), "Params: n_B = 3.0 outside the allowed range [0.0, 2.0]"),
    (dict(B="1", G=1.0), "Params: B = '1': must be a number"),
])
def test_bad_parameters(kw, msg):
    """A bad parameter is named with its value and the allowed range, in one line."""
    with pytest.raises(ValueError) as e:
        Params(**kw)
    assert str(e.value) == msg


def test_bad_paths_and_unstable_parameters():
    """The driver refuses what it cannot run, naming the value: an unstable tangent (A² ≥ d·B·2G),
    a bad dimension, mode or control."""
    with pytest.raises(ValueError, match=r"A_max = 10.0: \|A\| must stay below sqrt\(2·B·2G\) = 2.0"):
        run_path(Params(B=1.0, G=1.0, A_max=10.0), 2, 4, 0.01, 10, p0=1.0)
    with pytest.raises(ValueError, match="dim = 4: allowed 2 or 3"):
        run_path(Params(B=1.0, G=1.0), 4, 0, 0.01, 10)
    with pytest.raises(ValueError, match="mode = 7: allowed 0 "):
        mode_path(7, 0.01, 10)
    with pytest.raises(ValueError, match="mode 4 .isobaric.: give p"):
        mode_path(4, 0.01, 10)
    with pytest.raises(ValueError, match="control 'phi': allowed eps_v, gamma"):
        Segment({"phi": 1.0, "p": 1.0}, 10)
    with pytest.raises(ValueError, match="steps = 0: must be an integer >= 1"):
        Segment({"gamma": 1.0, "p": 1.0}, 0)
    with pytest.raises(ValueError, match=r"controls \('p', 'p'\)"):
        drive_steps(Params(B=1.0, G=1.0), 2, State(0, 0, 1, 0, 0), ("p", "p"), ([1.0], [1.0]))
