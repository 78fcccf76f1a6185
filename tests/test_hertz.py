"""Hertz normal law (validation cases 5, 6, 35).

Glass spheres (E = 63 GPa, ν = 0.23, ρ = 2500 kg/m³, a = 1 mm; SI units) in head-on collisions:
contact duration and maximum overlap against the closed form (case 5), the restitution of the
Tsuji-type damping γ = √5 |β| √(m* K √δ) equal to the input r at every impact speed over two
decades (case 6), the Rayleigh time and the time-step refusal (case 35).
"""
import math

import numpy as np
import pytest

from dem import SceneError, Simulation
from dem.laws.hertz import rayleigh_time

from conftest import scene_dict

E, NU, RHO, A = 63e9, 0.23, 2500.0, 1e-3
E_STAR = E / (2 * (1 - NU ** 2))
R_STAR = A / 2
K = 4 / 3 * E_STAR * math.sqrt(R_STAR)
M = RHO * 4 / 3 * math.pi * A ** 3
M_STAR = M / 2
INT = 1.471638                       # ∫_0^1 dx/√(1 − x^{5/2})


def closed_form(v):
    """(δ_max, t_c) of an undamped Hertz collision at relative speed v (case 5)."""
    dmax = (5 * M_STAR * v ** 2 / (4 * K)) ** 0.4
    return dmax, 2 * INT * dmax / v


def hertz_scene(v, restitution, dt, gap_time=0.2, extra=3.0):
    dmax, tc = closed_form(v)
    gap = v * gap_time * tc                 # free flight of 0.2 t_c before the contact
    steps = int(math.ceil((gap_time + extra) * tc / dt))
    d = scene_dict(lower=[-0.01] * 3, upper=[0.01] * 3, dt=dt, steps=steps, density=RHO,
                   normal={"law": "hertz", "youngs_modulus": E, "poisson_ratio": NU,
                           "restitution": restitution})
    x = [[-A - gap / 2, 0, 0], [A + gap / 2, 0, 0]]
    vv = [[v / 2, 0, 0], [-v / 2, 0, 0]]
    return d, x, vv, gap


def collide(tmp_scene, v, restitution, nres):
    dmax, tc = closed_form(v)
    dt = tc / nres
    d, x, vv, gap = hertz_scene(v, restitution, dt)
    sim = Simulation(tmp_scene(d, x=x, v=vv, diameter=2 * A))
    sim.run()
    xs, vs = sim.state.x, sim.state.v
    vrel = vs[1, 0] - vs[0, 0]
    sep = xs[1, 0] - xs[0, 0]
    t_out = sim.time - (sep - 2 * A) / vrel            # free flight extrapolated back
    t_in = gap / v
    over = np.array(sim.series["max_overlap"]) * A
    return vrel / v, t_out - t_in, over.max(), tc, dmax


def test_glass_numbers_of_case_5():
    assert E_STAR == pytest.approx(3.326e10, rel=1e-3)
    assert K == pytest.approx(9.916e8, rel=1e-3)
    assert M_STAR == pytest.approx(5.236e-6, rel=1e-3)
    dmax, tc = closed_form(1.0)
    assert dmax == pytest.approx(2.1273e-6, rel=1e-4)
    assert tc == pytest.approx(6.2612e-6, rel=1e-4)
    assert K * dmax ** 1.5 == pytest.approx(3.0767, rel=1e-4)
    # t_c = 3.21807 (m*/K)^{2/5} v^{-1/5}, and the fastest collisions: t_c(10)/t_c(1) = 0.631
    assert tc == pytest.approx(3.21807 * (M_STAR / K) ** 0.4, rel=1e-5)
    assert closed_form(10.0)[1] / tc == pytest.approx(10 ** -0.2, rel=1e-12)
    assert 10 ** -0.2 == pytest.approx(0.631, abs=5e-4)


def test_elastic_collision_duration_and_overlap(tmp_scene):
    """Case 5: t_c and δ_max within 1e-4 at dt = t_c/200; energy conserved (e = 1)."""
    e, tc_dem, dmax_dem, tc, dmax = collide(tmp_scene, 1.0, 1.0, 200)
    assert abs(tc_dem / tc - 1) < 1e-4, (tc_dem, tc)
    assert abs(dmax_dem / dmax - 1) < 1e-4, (dmax_dem, dmax)
    assert abs(e - 1) < 1e-6


@pytest.mark.parametrize("v", [0.1, 1.0, 10.0])
def test_restitution_independent_of_impact_speed(tmp_scene, v):
    """Case 6: e = r at 0.1, 1 and 10 m/s (two decades; t_c changes by 10^0.4 = 2.5×)."""
    r = 0.5
    e, tc_dem, *_ = collide(tmp_scene, v, r, 100)
    assert abs(e / r - 1) < 2e-3, (v, e)


def test_strong_damping_extreme(tmp_scene):
    """r → 0.01 (|β| = 0.83): still r within 1 % at dt = t_c/200 (1.6 % at t_c/50)."""
    e, *_ = collide(tmp_scene, 1.0, 0.01, 200)
    assert abs(e / 0.01 - 1) < 0.01, e


def test_rayleigh_time_of_glass():
    """Case 35: G = 2.561e10 Pa, t_R = 1.0738e-6 s = t_c(1 m/s)/5.83."""
    assert E / (2 * (1 + NU)) == pytest.approx(2.561e10, rel=1e-3)
    t_r = rayleigh_time(A, RHO, E, NU)
    assert t_r == pytest.approx(1.0738e-6, rel=1e-4)
    assert closed_form(1.0)[1] / t_r == pytest.approx(5.83, abs=0.01)


def test_time_step_above_rayleigh_limit_refused(tmp_scene):
    t_r = rayleigh_time(A, RHO, E, NU)
    d, x, vv, _ = hertz_scene(1.0, 0.5, 0.31 * t_r)
    with pytest.raises(SceneError, match=r"run.dt = .* larger than 0.3 t_R .*Rayleigh time"):
        tmp_scene(d, x=x, v=vv, diameter=2 * A)
    d, x, vv, _ = hertz_scene(1.0, 0.5, 0.29 * t_r)
    tmp_scene(d, x=x, v=vv, diameter=2 * A)            # accepted


def test_hertz_given_by_stiffness_checks_fastest_collision(tmp_scene):
    """K given directly (no E, ν): dt ≤ t_c/10 of the collision whose δ_max is half the radius."""
    d, x, vv, _ = hertz_scene(1.0, 0.5, 1e-8)
    d["interactions"][0]["normal"] = {"law": "hertz", "stiffness": K, "restitution": 0.5}
    tc_lim = 2.94327 * math.sqrt(5 * M_STAR / (4 * K)) * (0.5 * A) ** -0.25
    d["run"]["dt"] = 0.11 * tc_lim
    with pytest.raises(SceneError, match=r"hertz pair .* fastest collision"):
        tmp_scene(d, x=x, v=vv, diameter=2 * A)
    d["run"]["dt"] = 0.09 * tc_lim
    tmp_scene(d, x=x, v=vv, diameter=2 * A)


@pytest.mark.parametrize("normal, match", [
    ({"law": "hertz", "stiffness": 1e5}, r"missing required key .*restitution"),
    ({"law": "hertz", "stiffness": 1e5, "youngs_modulus": 1e9, "poisson_ratio": 0.3, "restitution": 0.5},
     r"exactly one of stiffness .* or \(youngs_modulus, poisson_ratio\)"),
    ({"law": "hertz", "youngs_modulus": 1e9, "poisson_ratio": 0.5, "restitution": 0.5},
     r"poisson_ratio = 0.5 .*\(-1, 0.5\)"),
    ({"law": "hertz", "stiffness": 1e5, "restitution": 0.0}, r"restitution = 0.0 .*\(0, 1\]"),
    ({"law": "hertz", "stiffness": 1e5, "damping": 1.0, "restitution": 0.5}, r"damping"),
])
def test_bad_hertz_tables_refused(tmp_scene, normal, match):
    d = scene_dict(normal=normal)
    with pytest.raises(SceneError, match=match):
        tmp_scene(d, x=[[-1, 0, 0], [1, 0, 0]])


def test_wall_and_unlike_sizes(tmp_scene):
    """Per pair from its own R*, m*: a sphere on a wall (R* = a, m* = m) meets the closed form of
    case 5 with those, and the restitution r holds at the wall and for a 1:2 size pair."""
    v, r = 1.0, 0.5
    k_w = 4 / 3 * E_STAR * math.sqrt(A)                         # wall: R* = a
    dmax = (5 * M * v ** 2 / (4 * k_w)) ** 0.4
    tc = 2 * INT * dmax / v
    floor = {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], "species": "floor"}
    normal = {"law": "hertz", "youngs_modulus": E, "poisson_ratio": NU, "restitution": r}
    for rr in (1.0, r):
        d = scene_dict(lower=[-0.01] * 3, upper=[0.01] * 3, dt=tc / 200, steps=int(3.2 * 200), density=RHO,
                       normal=dict(normal, restitution=rr), walls=[floor])
        d["particles"] = None
        gap = 0.2 * v * tc
        sim = Simulation(tmp_scene(d, x=[[A + gap, 0, 0]], v=[[-v, 0, 0]], diameter=2 * A))
        sim.run()
        e = sim.state.v[0, 0] / v
        if rr == 1.0:
            t_out = sim.time - (sim.state.x[0, 0] - A) / sim.state.v[0, 0]
            assert abs((t_out - gap / v) / tc - 1) < 1e-3
            assert abs(max(sim.series["max_overlap"]) * A / dmax - 1) < 1e-3
            assert abs(e - 1) < 1e-6
        else:
            assert abs(e / r - 1) < 2e-3
    # a 1:2 pair: R* = 2a/3, m* = 8m/9
    from conftest import write_particles
    a2 = 2 * A
    ms = M * 8 / 9
    dmax = (5 * ms * v ** 2 / (4 * (4 / 3 * E_STAR * math.sqrt(2 * A / 3)))) ** 0.4
    tc = 2 * INT * dmax / v
    d = scene_dict(lower=[-0.02] * 3, upper=[0.02] * 3, dt=tc / 100, steps=400, density=RHO, normal=normal)
    import tempfile
    from pathlib import Path
    from dem import scene_from_dict
    tmp = Path(tempfile.mkdtemp())
    gap = 0.2 * v * tc
    write_particles(tmp / "p.csv", [[-A - gap / 2, 0, 0], [a2 + gap / 2, 0, 0]], [[v, 0, 0], [0, 0, 0]],
                    diameter=[2 * A, 2 * a2])
    d["particles"] = {"file": "p.csv", "species": "grain"}
    sim = Simulation(scene_from_dict(d, base_dir=tmp)).run()
    vs = sim.state.v
    assert abs((vs[1, 0] - vs[0, 0]) / v / r - 1) < 2e-3
