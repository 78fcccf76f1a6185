"""Luding's hysteretic elasto-plastic adhesive normal law (validation cases 11 and 12).

The force–overlap path is checked branch by branch and at every switch on the kernel's own law
(``dem.laws.luding.hysteresis``, the function the pair and wall forces call), against the
piecewise formulas written out here; the restitution against impact speed (including the
sticking window) and the dissipated energy through head-on collisions in the engine.

Reading above δ*: MercuryDPM's (δ_max capped at δ*, the contact elastic along the k̂2 line
f = k̂2 (δ − δ0*), δ0* = φ_f a12), not the literal k1 δ of the case formula.
"""
import math

import numpy as np
import pytest

from dem import SceneError, Simulation
from dem.laws.luding import NO_PLASTIC_LIMIT, hysteresis as _luding

from conftest import scene_dict

K1, K2, PHI = 1.0e4, 5.0e4, 0.05
A12 = 0.5                                        # 2 a1 a2/(a1 + a2) for a = 0.5
DSTAR = K2 / (K2 - K1) * PHI * A12               # δ* = 0.03125
DSF = K2 / (K2 - K1) * PHI
M12 = 0.5


def k2_of(dm):
    return K1 + (K2 - K1) * min(dm / DSTAR, 1.0)


def delta0_of(dm):
    return (1 - K1 / k2_of(dm)) * dm


def walk(path, kc, dm=0.0):
    """Forces and δ_max along a prescribed overlap path, through the kernel's law."""
    f, d = [], []
    for delta in path:
        fh, dm = _luding(K1, K2, kc, PHI, DSF, delta, A12, dm)
        f.append(fh)
        d.append(dm)
    return np.array(f), np.array(d)


def test_plastic_limit_depth():
    assert DSTAR == pytest.approx(0.03125, rel=1e-15)
    assert delta0_of(DSTAR) == pytest.approx(PHI * A12, rel=1e-14)   # δ0* = φ_f a12


def test_loading_unloading_adhesion_reloading_path_exact():
    kc = K1
    d1 = 0.4 * DSTAR
    load = np.linspace(1e-4 * DSTAR, d1, 50)
    f, dm = walk(load, kc)
    assert np.allclose(f, K1 * load, rtol=1e-14, atol=0)                # plastic loading: k1 δ
    assert np.array_equal(dm, load)                                     # δ_max follows δ
    k2, d0 = k2_of(d1), delta0_of(d1)
    assert k2 == pytest.approx(2.6 * K1, rel=1e-14)
    dmin = d0 * k2 / (k2 + kc)                                          # case 12
    # unloading on the k2 line down to the switch at δ_min (just above it: still the k2 line)
    unload = np.linspace(d1, dmin * (1 + 1e-9), 40)[1:]
    f, dm = walk(unload, kc, d1)
    assert np.allclose(f, k2 * (unload - d0), rtol=1e-12, atol=1e-12 * K1 * d1)
    assert np.all(dm == d1)
    # just below δ_min: the adhesive branch −kc δ, with δ_max reset so that the new k2 line
    # passes through (δ, −kc δ) exactly; f_min = −kc δ_min is the most negative force
    ad = np.linspace(dmin * (1 - 1e-9), 0.3 * dmin, 30)
    f, dm = walk(ad, kc, d1)
    assert np.allclose(f, -kc * ad, rtol=1e-14)
    for delta, m in zip(ad, dm):
        assert k2_of(m) * (delta - delta0_of(m)) == pytest.approx(-kc * delta, rel=1e-9)
    assert np.all(np.diff(dm) < 0) and dm[0] < d1
    # reloading from the adhesive branch: the new line up to its δ_max', then k1 δ again
    dm_r = dm[-1]
    rel = np.linspace(0.3 * dmin, dm_r * (1 - 1e-9), 40)[1:]
    f, m = walk(rel, kc, dm_r)
    assert np.allclose(f, k2_of(dm_r) * (rel - delta0_of(dm_r)), rtol=1e-9, atol=1e-12 * K1 * d1)
    assert np.all(m == dm_r)
    f, m = walk([dm_r * (1 + 1e-9), 0.9 * DSTAR], kc, dm_r)
    assert f[0] == pytest.approx(K1 * dm_r * (1 + 1e-9), rel=1e-14) and f[1] == pytest.approx(0.9 * K1 * DSTAR)


def test_above_plastic_limit_follows_k2max_line():
    """MercuryDPM's reading: for δ > δ* the force is k̂2 (δ − δ0*), above the literal k1 δ, and
    δ_max stays at δ*; unloading from there follows the same line (elastic, no more plasticity)."""
    kc = K1
    path = np.linspace(0.5 * DSTAR, 3 * DSTAR, 60)
    f, dm = walk(path, kc)
    below = path <= DSTAR
    assert np.allclose(f[below], K1 * path[below], rtol=1e-14)
    assert np.allclose(f[~below], K2 * (path[~below] - PHI * A12), rtol=1e-13)
    assert np.all(f[~below] > K1 * path[~below])                      # not the literal reading
    assert np.all(dm[~below] == DSTAR)
    back = np.linspace(3 * DSTAR, 1.2 * PHI * A12, 40)
    fb, dmb = walk(back, kc, DSTAR)
    assert np.allclose(fb, K2 * (back - PHI * A12), rtol=1e-12)
    assert np.all(dmb == DSTAR)


@pytest.mark.parametrize("kc_over_k1, ratio, cohesion", [(1.0, -0.666667, 0.133333), (0.2, -0.153846, 0.030769)])
def test_pull_off_force_and_macro_cohesion(kc_over_k1, ratio, cohesion):
    """Case 12 with k2 = 5 k1 (δ_max = δ*): f_min/f_max and (1 − k1/k2)/(1 + k2/kc)."""
    kc = kc_over_k1 * K1
    _, dm = walk(np.linspace(1e-3 * DSTAR, DSTAR, 200), kc)
    assert dm[-1] == DSTAR
    sweep = np.linspace(DSTAR, 0.0, 200001)[1:-1]
    f, _ = walk(sweep, kc, DSTAR)
    fmin, fmax = f.min(), K1 * DSTAR
    k2 = K2
    assert fmin / fmax == pytest.approx(-(k2 / K1 - 1) / (1 + k2 / kc), rel=1e-4)
    assert fmin / fmax == pytest.approx(ratio, abs=1e-6 + 1e-4 * abs(ratio))
    assert -(-(k2 - K1) * DSTAR / (1 + k2 / kc)) / (k2 * DSTAR) == pytest.approx(cohesion, abs=1e-6)
    assert (1 - K1 / k2) / (1 + k2 / kc) == pytest.approx(cohesion, abs=1e-6)


def test_elastic_when_k2max_equals_k1():
    """k1/k2 = 1: no plasticity and no adhesion (the k2 line is the k1 line)."""
    path = np.concatenate([np.linspace(0.001, 0.05, 30), np.linspace(0.05, 0.0001, 30)])
    dm = 0.0
    for delta in path:
        fh, dm = _luding(K1, K1, 10 * K1, PHI, NO_PLASTIC_LIMIT, delta, A12, dm)
        assert fh == pytest.approx(K1 * delta, rel=1e-14)


# ---------------------------------------------------------------------- collisions in the engine

def e_closed_form(v, k1, k2h, kc, dstar, m12):
    """Case 11 (γ = 0): e² for an impact at relative speed v; ≤ 0 means sticking."""
    vstar = dstar * math.sqrt(k1 / m12)
    if v <= vstar:
        dmax = v * math.sqrt(m12 / k1)
        k2 = k1 + (k2h - k1) * dmax / dstar
        return k1 / k2 - kc * (k2 - k1) ** 2 / (k1 * k2 * (k2 + kc))
    d0 = (1 - k1 / k2h) * dstar
    return 1 - (k1 * dstar ** 2 * (1 - k1 / k2h) + k2h * kc * d0 ** 2 / (k2h + kc)) / (m12 * v ** 2)


def luding_scene(v, k1=K1, k2h=K2, kc=K1, dt=5e-5, t_after=0.3):
    gap = 0.002 * v
    steps = int(math.ceil((gap / v + t_after) / dt))
    d = scene_dict(dt=dt, steps=steps, series_every=max(1, steps // 20),
                   normal={"law": "luding", "k1": k1, "k2_max": k2h, "kc": kc, "phi_f": PHI})
    return d, [[-0.5 - gap / 2, 0, 0], [0.5 + gap / 2, 0, 0]], [[v / 2, 0, 0], [-v / 2, 0, 0]]


VSTAR = DSTAR * math.sqrt(K1 / M12)


@pytest.mark.parametrize("v_over", [0.1, 0.25, 0.6, 1.0, 1.5, 2.0])
def test_restitution_against_impact_speed_with_sticking_window(tmp_scene, v_over):
    """kc = k1: e² = (3 − x)/(1 + x), x = k2/k1 below v*; rebound at low speed, sticking between
    v*/2 and 1.155 v*, rebound again above (e² = 1 − 4/3 (v*/v)²)."""
    v = v_over * VSTAR
    e2 = e_closed_form(v, K1, K2, K1, DSTAR, M12)
    d, x, vv = luding_scene(v)
    sim = Simulation(tmp_scene(d, x=x, v=vv))
    sim.run()
    vrel = sim.state.v[1, 0] - sim.state.v[0, 0]
    touching = sim.series["contacts"][-1]
    if e2 > 0:
        assert touching == 0
        assert vrel / v == pytest.approx(math.sqrt(e2), rel=3e-3), (v_over, vrel / v, math.sqrt(e2))
    else:
        assert touching == 1, "the pair must stick"
        assert sim.state.x[1, 0] - sim.state.x[0, 0] < 1.0


def test_dissipated_energy_is_the_hysteresis_loop(tmp_scene):
    """Below v*: ½ m12 v² (1 − e²) = ½ (k1 δ_max + kc δ_min) δ0, the area of the loop
    (0,0) → (δ_max, k1 δ_max) → (δ_min, −kc δ_min) → (0,0)."""
    v = 0.25 * VSTAR
    kc = K1
    d, x, vv = luding_scene(v, kc=kc)
    sim = Simulation(tmp_scene(d, x=x, v=vv)).run()
    vrel = sim.state.v[1, 0] - sim.state.v[0, 0]
    lost = 0.5 * M12 * (v ** 2 - vrel ** 2)
    dmax = v * math.sqrt(M12 / K1)
    k2 = k2_of(dmax)
    d0 = (1 - K1 / k2) * dmax
    dmin = d0 * k2 / (k2 + kc)
    assert lost == pytest.approx(0.5 * (K1 * dmax + kc * dmin) * d0, rel=5e-3)


def test_extreme_stiffness_ratio_and_cohesion(tmp_scene):
    """k1/k2 = 0.01 and kc = 10 k1 at low speed (δ_max = 0.005 δ*): e from the closed form."""
    k2h, kc = 100 * K1, 10 * K1
    dstar = k2h / (k2h - K1) * PHI * A12
    v = 0.005 * dstar * math.sqrt(K1 / M12)
    e2 = e_closed_form(v, K1, k2h, kc, dstar, M12)
    assert 0.2 < e2 < 0.6
    d, x, vv = luding_scene(v, k2h=k2h, kc=kc, dt=2e-5, t_after=0.1)
    sim = Simulation(tmp_scene(d, x=x, v=vv)).run()
    vrel = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert vrel / v == pytest.approx(math.sqrt(e2), rel=5e-3)


@pytest.mark.parametrize("normal, match", [
    ({"law": "luding", "k1": 1e4, "k2_max": 5e3, "kc": 0.0, "phi_f": 0.05},
     r"k2_max = 5000.0 is smaller than .*k1 = 10000.0.*allowed: k2_max ≥ k1"),
    ({"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": -1.0, "phi_f": 0.05}, r"kc = -1.0"),
    ({"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": 0.0, "phi_f": 0.0}, r"phi_f = 0.0 .*\(0, 1\)"),
    ({"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": 0.0}, r"missing required key .*phi_f"),
    ({"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": 0.0, "phi_f": 0.05, "stiffness": 1.0},
     r"stiffness"),
])
def test_bad_luding_tables_refused(tmp_scene, normal, match):
    d = scene_dict(normal=normal)
    with pytest.raises(SceneError, match=match):
        tmp_scene(d, x=[[-1, 0, 0], [1, 0, 0]])


def test_luding_time_step_uses_k2max(tmp_scene):
    d, x, vv = luding_scene(1.0, dt=1.1e-3)                 # t_c(k̂2, m_eff = 1/2) = 9.93e-3
    with pytest.raises(SceneError, match=r"run.dt = 0.0011 is larger than t_c/10"):
        tmp_scene(d, x=x, v=vv)


@pytest.mark.parametrize("v_over", [0.5, 2.0])
def test_no_adhesion_restitution(tmp_scene, v_over):
    """kc = 0: e² = k1/k2(δ_max) below v*, e² = 1 − k1 δ*² (1 − k1/k̂2)/(m12 v²) above."""
    v = v_over * VSTAR
    e2 = e_closed_form(v, K1, K2, 0.0, DSTAR, M12)
    if v_over < 1:
        assert e2 == pytest.approx(K1 / k2_of(v * math.sqrt(M12 / K1)), rel=1e-12)
    d, x, vv = luding_scene(v, kc=0.0)
    sim = Simulation(tmp_scene(d, x=x, v=vv)).run()
    vrel = sim.state.v[1, 0] - sim.state.v[0, 0]
    assert vrel / v == pytest.approx(math.sqrt(e2), rel=3e-3)


def test_friction_limit_uses_adhesion_shifted_normal_force():
    """With the Luding law the Coulomb limit is μ (f_n + kc δ) (Luding 2008): a sliding contact on
    the loading branch carries |f_t| = μ (k1 + kc) δ, not μ k1 δ; on the adhesive branch
    (f_n = −kc δ) the limit is 0, not μ kc δ."""
    from dem._kernels.forces import pair_force
    from dem._kernels.laws import OUTW
    from dem.laws import NPARAM, LawSet
    from dem.laws.luding import LU_DSF, LU_G, LU_K1, LU_K2, LU_KC, LU_PHI
    from dem.laws.sliding import KT, MU, MU_S
    pp = np.zeros((1, 1, NPARAM))
    pp[0, 0, [LU_K1, LU_K2, LU_KC, LU_PHI, LU_DSF, LU_G]] = [K1, K2, K1, PHI, DSF, 0.0]
    pp[0, 0, [KT, MU, MU_S]] = [1e4, 0.5, 0.5]
    law = LawSet("luding", "linear")                           # the history row: ξ_t (3), δ_max
    species = np.zeros(2, dtype=np.int32)
    out = np.zeros((1, OUTW))
    for delta, dm in [(0.9 * DSTAR, 0.9 * DSTAR), (0.02 * DSTAR, DSTAR)]:   # loading; adhesive branch
        pk = np.zeros((2, 8))
        pk[0, 0], pk[1, 0] = 0.5 - delta / 2, -0.5 + delta / 2
        pk[:, 6] = 0.5
        pk[:, 7] = 1.0
        hist = np.array([[0.0, 1.0, 0.0, dm]])                 # ξ_t far beyond the limit, δ_max
        assert pair_force(law, 0, 1, 0.0, 0.0, 0.0, pk, np.zeros((2, 3)), species, pp, hist, 0, 0.0, out, 0)
        fh, _ = _luding(K1, K2, K1, PHI, DSF, delta, A12, dm)
        assert out[0, 0] == pytest.approx(fh, rel=1e-12)      # normal force along x
        assert abs(out[0, 1]) == pytest.approx(0.5 * abs(fh + K1 * delta), rel=1e-12)
    assert fh == pytest.approx(-K1 * 0.02 * DSTAR, rel=1e-12)  # it was the adhesive branch
