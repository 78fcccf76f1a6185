"""Homogeneous cooling against Haff's law with the Enskog τ (validation case 18).

N = 2000, ν = 0.25, r = 0.9, t_c = 0.005, dt = t_c/50, T0 = m/3: τ_Enskog = 7.7904. The fit of
E/E0 = (1 + t/τ)⁻² over t < 2τ (mean of three seeds) must lie within 5 % of it; LAMMPS on the
N = 20000 reference scene gives 8.07 (+3.6 %); event-driven hard spheres give the same offset
(docs/event.md), which the simple Enskog theory leaves out.
"""
import math

import numpy as np
import pytest

from continuum.kinetic import enskog_collision_frequency, g0_carnahan_starling, haff_tau
from coupling.compare import fit_haff_tau
from coupling.cooling import gas_parameters
from dem import Simulation, load_scene, scene_from_dict

from conftest import scene_dict

TAU = 7.790363  # √π d/(4(1−r²)ν g0) √(m/T0), ν = 0.25, r = 0.9, T0 = 1/3


def test_closures_against_formulas():
    assert g0_carnahan_starling(0.25) == pytest.approx(2.074074, rel=1e-6)   # case 22 table
    assert g0_carnahan_starling(0.5) == pytest.approx(6.0, rel=1e-12)
    w = enskog_collision_frequency(0.25, 1 / 3, 1.0, 1.0)
    assert w == pytest.approx(24 * 0.25 * 2.0740740740 * math.sqrt(1 / 3) / math.sqrt(math.pi), rel=1e-9)
    tau = haff_tau(0.25, 0.9, 1 / 3, 1.0, 1.0)
    assert tau == pytest.approx(math.sqrt(math.pi) / (4 * 0.19 * 0.25 * g0_carnahan_starling(0.25))
                                * math.sqrt(3), rel=1e-12)
    assert tau == pytest.approx(TAU, rel=1e-6)
    assert haff_tau(0.25, 1.0, 1 / 3, 1.0, 1.0) == math.inf


def cooling_scene(seed):
    L = (2000 * math.pi / 6 / 0.25) ** (1 / 3)
    d = scene_dict(lower=[0.0] * 3, upper=[L] * 3, periodic=[True] * 3, dt=1e-4, steps=156_000,
                   normal={"law": "linear", "restitution": 0.9, "contact_time": 0.005},
                   series_every=500, seed=seed,
                   particles={"count": 2000, "size": {"distribution": "mono", "diameter": 1.0},
                              "placement": "random", "velocity": {"kind": "maxwell", "rms": 1.0}})
    return scene_from_dict(d)


def test_haff_tau_three_seeds():
    taus = []
    for seed in (101, 202, 303):
        sc = cooling_scene(seed)
        gp = gas_parameters(sc)
        assert gp["nu"] == pytest.approx(0.25, rel=1e-12) and gp["T0"] == pytest.approx(1 / 3, rel=1e-12)
        sim = Simulation(sc).run()
        t = np.asarray(sim.series["t"])
        e = np.asarray(sim.series["E_trans"]) + np.asarray(sim.series["E_rot"])
        taus.append(fit_haff_tau(t, e / e[0], t_max=2 * TAU))
    tau = float(np.mean(taus))
    assert abs(tau / TAU - 1) < 0.05, taus


def test_reference_scene_reproduces_bit_for_bit(tmp_path):
    from dem import reference_scene
    sc = load_scene(reference_scene("cooling_n2000")).with_steps(5000)
    a = Simulation(sc).run()
    b = Simulation(load_scene(reference_scene("cooling_n2000")).with_steps(5000)).run()
    for k in a.series:
        assert a.series[k] == b.series[k]
    assert np.array_equal(a.state.x, b.state.x) and np.array_equal(a.state.v, b.state.v)
    # frictionless: no tangential history, no rotation is carried
    assert not a.laws.rotation and a._hist.size == 0 and a._whist.size == 0
