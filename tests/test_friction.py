"""Coulomb friction with a linear tangential spring (validation case 9).

(a) A sphere sliding on a floor without spin starts rolling without slip at v0/(1 + q): 5/7 v0
for a solid sphere (q = 2/5), 2/3 v0 for a disk (q = 1/2), after t_s = q v0/((1 + q) μ g).
(b) A sphere on a floor tilted by θ rolls without slip below tan θ = (7/2) μ and slides above.
(A block of unbonded spheres is no test of tan θ = μ here: its spheres roll, gear-wise; bonded
clumps and rolling resistance come with the contact-physics work.)
"""
import math

import numpy as np
import pytest

from dem import Simulation

from conftest import scene_dict

MU = 0.3
TC = 0.01


def friction_scene(dim, gravity, mu=MU, steps=15000):
    kn_per = math.pi ** 2 / TC ** 2 + (math.log(0.5) / TC) ** 2   # k / m_eff for r = 0.5
    kn = kn_per * 1.0                                              # wall pair: m_eff = m = 1
    tang = {"stiffness": 2.0 / 7.0 * kn, "damping": 0.0, "friction": mu}
    floor = {"kind": "plane", "point": [0.0] * dim, "normal": [0.0] * (dim - 1) + [1.0], "species": "floor"}
    density = 6.0 / math.pi if dim == 3 else 4.0 / math.pi          # m = 1 for d = 1
    return scene_dict(dimension=dim, lower=[-50.0] * (dim - 1) + [0.0], upper=[50.0] * (dim - 1) + [10.0],
                      gravity=gravity, dt=TC / 50, steps=steps, density=density,
                      normal={"law": "linear", "restitution": 0.5, "contact_time": TC},
                      tangential=tang, walls=[floor])


@pytest.mark.parametrize("dim, q", [(3, 2.0 / 5.0), (2, 1.0 / 2.0)])
def test_slide_to_roll(tmp_scene, dim, q):
    g, v0 = 1.0, 1.0
    d = friction_scene(dim, [0.0] * (dim - 1) + [-g], steps=15000)
    z0 = 0.5 - 1.0 / (math.pi ** 2 / TC ** 2 + (math.log(0.5) / TC) ** 2)   # resting overlap m g / k
    x = [[0.0] * (dim - 1) + [z0]]
    v = [[v0] + [0.0] * (dim - 1)]
    sim = Simulation(tmp_scene(d, x=x, v=v))
    t_s = q * v0 / ((1 + q) * MU * g)
    sim.run()                                  # t = 3, well after t_s ≈ 1.0–1.1
    assert sim.time > 2.5 * t_s
    vx = sim.state.v[0, 0]
    assert vx == pytest.approx(v0 / (1 + q), rel=0.01)
    # rolling without slip: v = -a ω about the axis normal to the motion and the floor normal
    w = sim.state.omega[0, 1] if dim == 3 else -sim.state.omega[0, 2]
    assert vx == pytest.approx(0.5 * w, rel=0.01)


@pytest.mark.parametrize("ratio", [0.6, 1.5])
def test_sphere_on_incline_rolls_or_slides(tmp_scene, ratio):
    """Case 9(b): a sphere without rolling resistance rolls without slip, a = (5/7) g sin θ, while
    tan θ < (7/2) μ (static friction holds the contact point), and slides with
    a = g (sin θ − μ cos θ) above (the Coulomb cap). The incline is a tilted gravity."""
    theta = math.atan(ratio * 3.5 * MU)
    g = [math.sin(theta), 0.0, -math.cos(theta)]
    d = friction_scene(3, g, steps=7500)
    d["domain"]["lower"] = [-500.0, -50.0, 0.0]
    d["domain"]["upper"] = [500.0, 50.0, 10.0]
    kn = math.pi ** 2 / TC ** 2 + (math.log(0.5) / TC) ** 2
    sim = Simulation(tmp_scene(d, x=[[0.0, 0.0, 0.5 - math.cos(theta) / kn]]))
    sim.run(steps=2500)                         # t = 0.5: the contact settles
    v1, t1 = sim.state.v[0, 0], sim.time
    sim.run()                                   # to t = 1.5
    acc = (sim.state.v[0, 0] - v1) / (sim.time - t1)
    if ratio < 1:
        assert acc == pytest.approx(5.0 / 7.0 * math.sin(theta), rel=0.01)
    else:
        assert acc == pytest.approx(math.sin(theta) - MU * math.cos(theta), rel=0.01)
