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


def test_moving_floor_drags_sphere_to_two_sevenths(tmp_scene):
    """A sphere at rest on a floor moving at v_w: friction spins it up until it rolls on the
    floor without slip, at v = q/(1 + q) v_w = (2/7) v_w (prescribed wall velocity)."""
    vw = 1.0
    d = friction_scene(3, [0.0, 0.0, -1.0], steps=15000)
    d["walls"][0]["velocity"] = [vw, 0.0, 0.0]
    kn = math.pi ** 2 / TC ** 2 + (math.log(0.5) / TC) ** 2
    sim = Simulation(tmp_scene(d, x=[[0.0, 0.0, 0.5 - 1.0 / kn]]))
    sim.run()
    assert sim.state.v[0, 0] == pytest.approx(2.0 / 7.0 * vw, rel=0.01)
    assert sim.wall_points()[0, 0] == pytest.approx(vw * sim.time, rel=1e-12)


def test_tangential_spring_is_objective_under_rigid_rotation():
    """Validation case 8: a stuck pair in rigid rotation (v_i = Ω × x_i, ω_i = Ω) has no relative
    contact velocity (lever arms a − δ/2 to the contact point); its spring ξ turns with the
    contact, also about the normal, and keeps |ξ| (drift < 1e-10 per step): the tangential force
    keeps its magnitude."""
    from dem._kernels.forces import pair_force
    from dem._kernels.laws import OUTW
    from dem.laws import NPARAM, LawSet
    from dem.laws.linear import K_ABS
    from dem.laws.sliding import KT, MU
    dt, omega, steps = 1e-3, 2.0, 2000
    pp = np.zeros((1, 1, NPARAM))
    pp[0, 0, K_ABS] = 1e4
    pp[0, 0, KT] = 3e3
    pp[0, 0, MU] = 1e3                       # never sliding
    hist = np.zeros((1, 3))
    out = np.zeros((1, OUTW))
    species = np.zeros(2, dtype=np.int32)
    law = LawSet("linear", "linear")
    Om = np.array([0.3, -0.2, 1.0])
    Om *= omega / np.linalg.norm(Om)
    K = np.array([[0, -Om[2], Om[1]], [Om[2], 0, -Om[0]], [-Om[1], Om[0], 0]])
    x0 = np.array([[0.4995, 0.0, 0.0], [-0.4995, 0.0, 0.0]])
    n0 = np.array([1.0, 0.0, 0.0])
    xi0 = np.cross(n0, [0.0, 0.3, 0.7])
    xi0 *= 1e-3 / np.linalg.norm(xi0)
    hist[0] = xi0
    norms = []
    for k in range(1, steps + 1):
        th = omega * k * dt
        axis = Om / omega
        Kn = K / omega
        Rm = np.eye(3) + np.sin(th) * Kn + (1 - np.cos(th)) * Kn @ Kn    # Rodrigues
        x = x0 @ Rm.T
        pk = np.zeros((2, 8))
        pk[:, 0:3] = x
        pk[:, 3:6] = x @ K.T                 # Ω × x
        pk[:, 6] = 0.5
        pk[:, 7] = 1.0
        wp = np.tile(Om, (2, 1))
        assert pair_force(law, 0, 1, 0.0, 0.0, 0.0, pk, wp, species, pp, hist, 0, dt, out, 0)
        norms.append(np.linalg.norm(hist[0]))
        n = (x[0] - x[1]) / np.linalg.norm(x[0] - x[1])
        assert abs(hist[0] @ n) < 1e-12 * np.linalg.norm(hist[0])
    norms = np.array(norms)
    assert np.max(np.abs(np.diff(norms))) / norms[0] < 1e-10
    assert abs(norms[-1] / np.linalg.norm(xi0) - 1) < 1e-9
    # and it turned with the pair, ξ(t) = R ξ0, up to the O(Ω² dt) error of the per-step rotation
    # (here Ω t = 4 rad in all, a third of it about the normal)
    err = np.linalg.norm(hist[0] - Rm @ xi0) / norms[0]
    assert err < 2 * omega ** 2 * dt * steps * dt
