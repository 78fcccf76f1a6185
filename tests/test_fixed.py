"""Fixed particles: species with a prescribed motion (at rest, translating, turning rigidly), which
take part in contacts but are not integrated (dem._kernels.fixed, docs/scenes.md "fixed").

Every scene here has the same laws (linear (r, t_c) normal law and a sliding spring), so the step
loop compiles once for the file."""
import math

import numpy as np
import pytest

from dem import SceneError, Simulation, scene_from_dict

from conftest import RHO_UNIT_MASS, write_particles

R = 0.9                      # restitution of every pair
TC = 0.01                    # contact time
DT = TC / 50


def fixed_scene(tmp_path, x, v, species, fixed, steps, gravity=None, lower=-10.0, upper=10.0, name="p.csv",
                checkpoint_every=0):
    """Free 'grain' and fixed 'glued' spheres of diameter 1 (m = 1) in a closed box, no walls."""
    x = np.asarray(x, dtype=float)
    write_particles(tmp_path / name, x, v)
    rows = (tmp_path / name).read_text().splitlines()
    rows[0] += ",species"
    rows[1:] = [r + "," + s for r, s in zip(rows[1:], species)]
    (tmp_path / name).write_text("\n".join(rows) + "\n")
    law = {"normal": {"law": "linear", "restitution": R, "contact_time": TC},
           "tangential": {"stiffness": 1000.0, "damping": 0.0, "friction": 0.5}}
    d = {"scene": {"name": "fixed", "dimension": 3, "engine": "soft", "seed": 1},
         "domain": {"lower": [lower] * 3, "upper": [upper] * 3, "periodic": [False] * 3,
                    "gravity": list(gravity or [0.0, 0.0, 0.0])},
         "species": [{"name": "grain", "density": RHO_UNIT_MASS},
                     {"name": "glued", "density": RHO_UNIT_MASS, "fixed": fixed}],
         "particles": {"file": name, "diameter": 1.0},
         "interactions": [dict(species=["grain", "grain"], **law), dict(species=["grain", "glued"], **law)],
         "run": {"dt": DT, "steps": steps, "skin": 0.1},
         "output": {"series_every": 10, "snapshots_every": 0, "checkpoint_every": checkpoint_every}}
    return scene_from_dict(d, base_dir=tmp_path)


def by_id(sim, i):
    """The array row of the particle with id i (runs sort their particles)."""
    return int(np.flatnonzero(sim.state.ids == i)[0])


@pytest.mark.slow      # the fixed-particle step loop's own compile, about a minute cold (make test-slow, CI)
def test_ball_bounces_off_a_fixed_sphere_as_off_a_wall(tmp_path):
    """A fixed sphere has infinite mass: a head-on collision with it is a wall collision, so the
    free sphere leaves at −r v0 (the (r, t_c) law with m_eff = m of the free sphere, as for a wall;
    Luding's lecture, particle–wall contacts). Velocity Verlet at t_c/50 gives r within one step of
    damping, exp(±2η dt) − 1 = ±0.42 % at r = 0.9, depending on the contact's phase against the
    steps (measured over 64 phases in tests/test_collision.py); asserted to 0.5 %. The fixed sphere does not move by a single bit. Null: the same sphere free (mass m)
    takes half the momentum, and the incoming one leaves at (1 − r)/2 v0, far from −r v0."""
    x = [[-0.5037, 0.0, 0.0], [0.6, 0.0, 0.0]]              # a gap of 0.1037, closed at t = 0.1037
    v = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    sc = fixed_scene(tmp_path, x, v, ["grain", "glued"], True, steps=1200)
    sim = Simulation(sc).run()
    b, f = by_id(sim, 1), by_id(sim, 2)
    assert sim.state.v[b, 0] / 1.0 == pytest.approx(-R, rel=5e-3)
    assert np.array_equal(sim.state.x[f], np.array(x[1])) and not sim.state.v[f].any()
    assert sim.series["E_trans"][-1] == pytest.approx(0.5 * R ** 2, rel=2e-3)   # the free sphere's only
    free = fixed_scene(tmp_path, x, v, ["grain", "grain"], True, steps=1200, name="q.csv")
    null = Simulation(free).run()
    assert abs(null.state.v[by_id(null, 1), 0] + R) > 0.5


@pytest.mark.slow      # the fixed-particle step loop's own compile, about a minute cold (make test-slow, CI)
def test_moving_fixed_sphere_kicks_a_ball_at_rest_to_one_plus_r_times_its_speed(tmp_path):
    """A fixed sphere translating at u hits a free one at rest: in the fixed sphere's frame this is
    a wall collision, so the ball leaves at (1 + r) u (the dashpot sees the prescribed velocity;
    with the fixed sphere's velocity left at 0 in the dashpot it would not). The fixed sphere is at
    x0 + u t exactly."""
    u = 0.5
    x = [[0.4537, 0.0, 0.0], [-0.6, 0.0, 0.0]]              # a gap of 0.0537
    sc = fixed_scene(tmp_path, x, [[0.0] * 3, [0.0] * 3], ["grain", "glued"], {"velocity": [u, 0.0, 0.0]},
                     steps=1000)
    sim = Simulation(sc).run()
    b, f = by_id(sim, 1), by_id(sim, 2)
    assert sim.state.v[b, 0] == pytest.approx((1 + R) * u, rel=5e-3)       # the phase band above
    assert sim.state.x[f, 0] == pytest.approx(-0.6 + u * sim.time, abs=1e-12)
    assert np.array_equal(sim.state.v[f], [u, 0.0, 0.0])


def ring(n=16, radius=3.0):
    phi = 2 * np.pi * np.arange(n) / n
    return np.c_[radius * np.cos(phi), radius * np.sin(phi), np.zeros(n)]


@pytest.mark.slow      # the fixed-particle step loop's own compile, about a minute cold (make test-slow, CI)
def test_rotating_fixed_ring_follows_the_rigid_motion_exactly(tmp_path):
    """A ring of 16 fixed spheres (overlapping their neighbours: glued) turning about the z axis at
    Ω: after 3000 steps every one is at c + R(Ωt)(x0 − c) to rounding, moves at Ω × (x − c) and
    spins at Ω; the overlaps between fixed spheres are not contacts (none counted), and the free
    sphere far away keeps E_trans = 0 (fixed spheres' motion is not in the energies)."""
    om = 0.7
    xr = ring(16, 2.0)                                            # spacing 0.78 < d: glued
    x = np.vstack([xr, [[8.0, 8.0, 8.0]]])
    sp = ["glued"] * 16 + ["grain"]
    sc = fixed_scene(tmp_path, x, np.zeros_like(x), sp,
                     {"angular_velocity": [0.0, 0.0, om], "rotation_center": [0.0, 0.0, 0.0]}, steps=3000)
    sim = Simulation(sc, sort_every=700).run()
    ids = sim.state.ids
    k = ids < 17                                                  # the ring (ids 1..16)
    phi = om * sim.time
    rot = np.array([[math.cos(phi), -math.sin(phi), 0], [math.sin(phi), math.cos(phi), 0], [0, 0, 1]])
    want = xr[ids[k] - 1] @ rot.T
    assert np.max(np.abs(sim.state.x[k] - want)) < 1e-12
    vel = np.cross([0.0, 0.0, om], sim.state.x[k])
    assert np.max(np.abs(sim.state.v[k] - vel)) < 1e-12
    assert np.all(sim.state.omega[k] == [0.0, 0.0, om])
    assert max(sim.series["contacts"]) == 0 and max(sim.series["E_trans"]) == 0.0


@pytest.mark.slow      # the fixed-particle step loop's own compile, about a minute cold (make test-slow, CI)
def test_turning_fixed_ring_stirs_and_resumes_bit_for_bit(tmp_path):
    """Free spheres in a turning ring of fixed spheres under gravity onto a fixed bed: the run,
    stopped and resumed from its checkpoint (the fixed spheres' positions at t = 0 are in it), and
    sorted on the way, gives the uninterrupted run's series and state bit for bit; the ring drags
    the free spheres round (their mean angular momentum about z takes the ring's sign)."""
    om = 2.0
    xr = ring(24, 2.5)
    bed = np.array([[i * 0.9, j * 0.9, -0.9] for i in range(-3, 4) for j in range(-3, 4)])
    free = np.array([[i * 1.05, j * 1.05, 0.2] for i in range(-1, 2) for j in range(-1, 2)])
    x = np.vstack([xr, bed, free])
    sp = ["glued"] * (len(xr) + len(bed)) + ["grain"] * len(free)
    fx = {"angular_velocity": [0.0, 0.0, om], "rotation_center": [0.0, 0.0, 0.0]}
    sc = fixed_scene(tmp_path, x, np.zeros_like(x), sp, fx, steps=3000, gravity=[0.0, 0.0, -1.0],
                     checkpoint_every=1000)
    full = Simulation(sc, sort_every=400).run(out=tmp_path / "full")
    Simulation(sc, sort_every=400).run(steps=1300, out=tmp_path / "part")
    res = Simulation.resume(tmp_path / "part")
    res.sort_every = 400
    res.run(steps=3000, out=tmp_path / "part")
    for c in full.series:
        assert np.array_equal(full.series[c], res.series[c]), c
    assert np.array_equal(full.state.x, res.state.x) and np.array_equal(full.state.v, res.state.v)
    g = full.state.species == 0
    lz = np.cross(full.state.x[g], full.state.v[g])[:, 2]
    assert lz.mean() > 0.0 and max(full.series["contacts"]) > 0


@pytest.mark.slow
def test_fixed_particles_give_the_same_bits_on_two_threads(tmp_path):
    """The threaded step places each block's fixed particles itself: one and two threads give the
    same bits (the two-thread kernel compiles anew, hence slow)."""
    xr = ring(24, 2.5)
    free = np.array([[i * 1.05, j * 1.05, 0.2] for i in range(-1, 2) for j in range(-1, 2)])
    x = np.vstack([xr, free])
    sp = ["glued"] * len(xr) + ["grain"] * len(free)
    fx = {"angular_velocity": [0.0, 0.0, 2.0], "rotation_center": [0.0, 0.0, 0.0]}
    sc = fixed_scene(tmp_path, x, np.zeros_like(x), sp, fx, steps=2000, gravity=[1.0, 0.0, 0.0])
    one = Simulation(sc, sort_every=300).run()
    two = Simulation(sc, threads=2, sort_every=300).run()
    for c in one.series:
        assert np.array_equal(one.series[c], two.series[c]), c
    assert np.array_equal(one.state.x, two.state.x) and max(one.series["contacts"]) > 0


@pytest.mark.parametrize("fixed, msg", [
    ("yes", "species[1].fixed = \"yes\" must be true, false or a table"),
    ({"angular_velocity": [0, 0, 1.0]}, "missing required key species[1].fixed.rotation_center"),
    ({"spin": 1.0}, "species[1].fixed"),
    ({"servo": {"force": 1.0, "gain": 1.0}}, "species[1].fixed"),
    ({"velocity": [1.0, 0.0]}, "species[1].fixed.velocity"),
])
def test_bad_fixed_keys_are_refused_before_anything_runs(tmp_path, fixed, msg):
    with pytest.raises(SceneError) as e:
        fixed_scene(tmp_path, [[0.0, 0, 0], [2.0, 0, 0]], None, ["grain", "glued"], fixed, steps=10)
    assert msg in str(e.value)


def test_event_engine_refuses_fixed_particles(tmp_path):
    write_particles(tmp_path / "p.csv", [[0.0, 0, 0], [2.0, 0, 0]])
    d = {"scene": {"name": "e", "dimension": 3, "engine": "event", "seed": 1},
         "domain": {"lower": [-5.0] * 3, "upper": [5.0] * 3, "periodic": [True] * 3},
         "species": [{"name": "grain", "density": 1.0, "fixed": True}],
         "particles": {"file": "p.csv", "diameter": 1.0},
         "interactions": [{"species": ["grain", "grain"], "event": {"restitution": 0.9}}],
         "run": {"duration": 1.0}}
    with pytest.raises(SceneError, match="event engine .* has no fixed particles"):
        scene_from_dict(d, base_dir=tmp_path)
