"""Linear spring–dashpot collisions against the analytic solution (validation cases 1–3, 34).

Set-up of the reference scene collision_r09: two spheres d = 1, m = 1 (m_eff = 1/2), gap 0.1,
closing speed 2, k = 1e5, dt = t_c/50. The restitution is measured from the final velocities and
the contact duration from the free flight before and after (as the peers' analyze.py does).
LAMMPS gives r = 0.0959 / 0.4927 / 0.8997 / 0.9900 here because it damps with the half-step
velocity; grainbridge damps with the predicted full-step velocity.
"""
import math

import numpy as np
import pytest

from dem import Simulation
from dem.species import restitution_contact_time, stiffness_damping_from

from conftest import scene_dict

K = 1.0e5
V0 = 2.0


def analytic(r, m_eff):
    """(k fixed) γ for restitution r, and t_c = π/ω (validation case 1)."""
    beta = -math.log(r) / math.pi
    w = math.sqrt(K / m_eff) / math.sqrt(1 + beta * beta)
    eta = beta * w
    return 2 * eta * m_eff, math.pi / w


def run_pair(tmp_scene, r, nres):
    gamma, tc = analytic(r, 0.5)
    dt = tc / nres
    d = scene_dict(dt=dt, steps=int(math.ceil(0.15 / dt)),
                   normal={"law": "linear", "stiffness": K, "damping": gamma})
    sim = Simulation(tmp_scene(d, x=[[-0.55, 0, 0], [0.55, 0, 0]], v=[[1.0, 0, 0], [-1.0, 0, 0]]))
    sim.run()
    x, v = sim.state.x, sim.state.v
    sep, vrel = x[1, 0] - x[0, 0], v[1, 0] - v[0, 0]
    t_out = sim.time - (sep - 1.0) / vrel
    return vrel / V0, t_out - 0.05, tc


@pytest.mark.parametrize("r, tol_r", [(0.1, 0.01), (0.5, 0.005), (0.9, 0.005), (0.99, 0.005)])
def test_pair_restitution_and_duration(tmp_scene, r, tol_r):
    r_eff, t_eff, tc = run_pair(tmp_scene, r, 50)
    assert abs(r_eff / r - 1) < tol_r, (r_eff, r)
    assert abs(t_eff / tc - 1) < 0.01, (t_eff, tc)


def test_better_than_half_step_damping(tmp_scene):
    """At r = 0.1 LAMMPS is 4 % low; we are within 0.5 % at the reference phase."""
    r_eff, _, _ = run_pair(tmp_scene, 0.1, 50)
    assert abs(r_eff / 0.1 - 1) < 0.005


@pytest.mark.parametrize("r", [0.1, 0.5, 0.9])
def test_wall_collision_uses_particle_mass(tmp_scene, r):
    """Sphere on a fixed plane: m_eff = m (case 3). Parameters given as (r, t_c): the pair's own
    m_eff resolves k and γ, so r and t_c hold at the wall too."""
    tc = 0.005
    dt = tc / 50
    wall = {"kind": "plane", "point": [0.0, 0.0, -1.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}
    d = scene_dict(dt=dt, steps=int(math.ceil(0.1 / dt)),
                   normal={"law": "linear", "restitution": r, "contact_time": tc}, walls=[wall])
    # the sphere starts 0.05 above the wall, approaching at 1
    sim = Simulation(tmp_scene(d, x=[[0.0, 0.0, -0.45]], v=[[0.0, 0.0, -1.0]]))
    sim.run()
    vz = sim.state.v[0, 2]
    t_out = sim.time - (sim.state.x[0, 2] - (-0.5)) / vz
    assert abs(vz / r - 1) < (0.01 if r < 0.5 else 0.005)
    assert abs((t_out - 0.05) / tc - 1) < 0.01


def test_wall_with_pair_constants_is_sqrt2_slower(tmp_scene):
    """Same (k, γ) at the wall as for the pair: t_c,wall = √2 t_c,pair when undamped (case 3)."""
    k = 1e5
    d = scene_dict(dt=1e-5, steps=20000, normal={"law": "linear", "stiffness": k, "damping": 0.0},
                   walls=[{"kind": "plane", "point": [0, 0, -1.0], "normal": [0, 0, 1.0], "species": "floor"}])
    sim = Simulation(tmp_scene(d, x=[[0.0, 0.0, -0.45]], v=[[0.0, 0.0, -1.0]]))
    sim.run()
    t_out = sim.time - (sim.state.x[0, 2] + 0.5) / sim.state.v[0, 2]
    tc_pair = math.pi * math.sqrt(0.5 / k)
    assert abs((t_out - 0.05) / (math.sqrt(2) * tc_pair) - 1) < 0.005
    assert abs(sim.state.v[0, 2] - 1.0) < 1e-5  # elastic (discrete onset: O((ω dt)²))


def test_inverse_mapping_round_trip():
    """Validation case 2: glass bead, t_c = 1e-4 s, r = 0.9."""
    m = 2500 * math.pi * 0.002 ** 3 / 6
    meff = m / 2
    k, g = stiffness_damping_from(0.9, 1e-4, meff)
    assert k == pytest.approx(5173.53, rel=1e-5)
    assert g == pytest.approx(1.103330e-2, rel=1e-5)
    r, tc = restitution_contact_time(k, g, meff)
    assert r == pytest.approx(0.9, rel=1e-12)
    assert tc == pytest.approx(1e-4, rel=1e-12)
