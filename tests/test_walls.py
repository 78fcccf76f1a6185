"""Walls as geometry: cylinders (inside and outside, any axis), rotating and servo-controlled walls,
in the soft and the event-driven engine, against closed forms.

* A collision with a cylinder is a collision with a flat, infinitely massive wall at the contact
  point (validation case 3: m_eff = m): restitution r and contact time t_c of the wall contact, at a
  cylinder with a tilted axis, from inside and from outside.
* A wall's surface velocity at the contact point is u + Ω × (c − c(t)): the dashpot of a particle
  at rest on a spinning cylinder is γ_t Ω R along the surface, exactly.
* A ball rolling on a turntable (a plane spinning about its normal at Ω) circles at (2/7) Ω,
  whatever its start (Weltner, Am. J. Phys. 47 (1979) 984; the factor is q/(1 + q), q = 2/5).
* A servo-controlled lid settles where the particles carry its target load; under gravity the
  floor then carries the target plus the weight.
* Event engine: the collision time with a cylinder (a quadratic in the radial plane) and the
  collision rule in the wall's frame (validation cases 14, 15): v_n' = −r v_n, and with a spinning
  wall the tangential impulse m_t (1 + β) u_w, m_t = (2/7) m.
"""
import math

import numpy as np
import pytest

from dem import SceneError, Simulation, scene_from_dict
from dem.event import EventSimulation

from conftest import RHO_UNIT_MASS, scene_dict, write_particles

K = 1.0e5


def analytic_wall(r, k=K, m=1.0):
    """(γ, t_c) of a linear (k, γ) wall contact of restitution r on mass m (case 1 with m_eff = m)."""
    beta = -math.log(r) / math.pi
    w = math.sqrt(k / m) / math.sqrt(1 + beta * beta)
    return 2 * beta * w * m, math.pi / w


def cylinder_scene(walls, dt, steps, normal, tangential=None, dimension=3, periodic=None, gravity=None,
                   lower=None, upper=None, series_every=1):
    d = scene_dict(dimension=dimension, dt=dt, steps=steps, walls=walls, normal=normal,
                   tangential=tangential, periodic=periodic, gravity=gravity, series_every=series_every,
                   lower=lower if lower is not None else [-10.0] * dimension,
                   upper=upper if upper is not None else [10.0] * dimension)
    d["interactions"] = d["interactions"][1:]          # one particle: only the wall pair
    return d


def one_particle(tmp_path, d, x, v, omega=None):
    write_particles(tmp_path / "p.csv", [x], [v], None if omega is None else [omega])
    d = dict(d)
    d["particles"] = {"file": "p.csv", "species": "grain", "diameter": 1.0}
    return scene_from_dict(d, base_dir=tmp_path)


# ------------------------------------------------------------------------------------------ geometry
def test_cylinder_gap_is_the_distance_from_the_surface():
    """The kernel's overlap and normal against the geometry written out, for a tilted axis,
    from inside and outside."""
    from dem.walls import cylinder
    from dem.walls.geometry import NG
    rng = np.random.default_rng(5)
    e = np.array([1.0, 2.0, 2.0]) / 3.0
    p = np.array([0.3, -0.2, 0.1])
    for side in (-1.0, 1.0):
        g = np.zeros((1, NG))
        g[0, 0:3], g[0, 3:6], g[0, 6], g[0, 7] = p, e, 2.0, side
        for x in rng.uniform(-4, 4, (50, 3)):
            delta, n0, n1, n2, dist = cylinder.gap(g, 0, x[0], x[1], x[2], 0.5)
            r = x - p
            d = r - (r @ e) * e
            rho = np.linalg.norm(d)
            assert dist == pytest.approx(side * (rho - 2.0), abs=1e-13)
            assert delta == pytest.approx(0.5 - dist, abs=1e-13)
            assert np.allclose([n0, n1, n2], side * d / rho, atol=1e-13)


def test_rotating_plane_turns_rigidly(tmp_path):
    """A plane spinning about an axis through a centre turns its point and normal by R(Ωt)."""
    om = np.array([0.3, 0.0, 0.0])
    wall = {"kind": "plane", "point": [0.0, 0.0, -5.0], "normal": [0.0, 0.0, 1.0], "species": "floor",
            "angular_velocity": list(om), "rotation_center": [0.0, 0.0, 0.0]}
    d = cylinder_scene([wall], 1e-3, 500, {"law": "linear", "stiffness": 1e4, "damping": 0.0})
    sim = Simulation(one_particle(tmp_path, d, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    sim.run()
    th = 0.3 * sim.time
    R = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    g, _ = sim.wall_geometry()
    assert np.allclose(g[0, 0:3], R @ [0.0, 0.0, -5.0], atol=1e-14)
    assert np.allclose(g[0, 3:6], R @ [0.0, 0.0, 1.0], atol=1e-14)


# ------------------------------------------------------------------------------------------ soft
@pytest.mark.parametrize("side, radius, rho0, vr", [("inside", 4.0, 3.0, 1.0), ("outside", 2.0, 4.0, -1.0)])
@pytest.mark.parametrize("r", [0.5, 0.9])
def test_cylinder_collision_is_a_wall_collision(tmp_path, side, radius, rho0, vr, r):
    """A sphere hitting a cylinder (axis (1, 2, 2)/3) head-on: restitution r and the wall contact's
    t_c = π/ω with m_eff = m (case 3), within the tolerances of the plane-wall test at t_c/50
    (0.5 %, 1 %)."""
    gamma, tc = analytic_wall(r)
    dt = tc / 50
    e = np.array([1.0, 2.0, 2.0]) / 3.0
    radial = np.array([2.0, -1.0, 0.0]) / math.sqrt(5.0)            # ⟂ e
    t_hit = abs((radius - 0.5 if side == "inside" else radius + 0.5) - rho0)
    wall = {"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": list(e), "radius": radius, "side": side,
            "species": "floor"}
    d = cylinder_scene([wall], dt, int(math.ceil((t_hit + 4 * tc) / dt)),
                       {"law": "linear", "stiffness": K, "damping": gamma})
    sim = Simulation(one_particle(tmp_path, d, rho0 * radial, vr * radial))
    sim.run()
    x, v = sim.state.x[0], sim.state.v[0]
    v_out = v @ radial
    assert abs(-v_out / vr / r - 1) < 0.005, (v_out, r)
    assert np.linalg.norm(v - v_out * radial) < 1e-12            # no sideways push from a curved wall
    rho = x @ radial
    contact = radius - 0.5 if side == "inside" else radius + 0.5
    t_out = sim.time - abs(rho - contact) / abs(v_out)
    assert abs((t_out - t_hit) / tc - 1) < 0.01


def test_spinning_cylinder_drags_along_its_surface(tmp_path):
    """A particle at rest touching the inside of a cylinder spinning at Ω about its axis: the wall
    moves at Ω × (c − p) at the contact point c (|c − p| = R), so the tangential dashpot pulls it
    with γ_t Ω R along the surface, and the normal spring pushes it with k δ to the axis."""
    om, R, delta = 0.5, 4.0, 1e-3
    wall = {"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius": R, "side": "inside",
            "species": "floor", "angular_velocity": [0.0, 0.0, om]}
    d = cylinder_scene([wall], 1e-4, 10, {"law": "linear", "stiffness": 1e4, "damping": 0.0},
                       tangential={"stiffness": 1.0, "damping": 10.0, "friction": 100.0})
    sim = Simulation(one_particle(tmp_path, d, [R - 0.5 + delta, 0.0, 0.0], [0.0, 0.0, 0.0]))
    c = sim.contacts()
    assert list(c["kind"]) == [1]
    assert c["force"][0] == pytest.approx([-1e4 * delta, 10.0 * om * R, 0.0], rel=1e-12, abs=1e-12)
    assert c["branch"][0] == pytest.approx([-(0.5 - delta), 0.0, 0.0], rel=1e-12)


def test_ball_on_a_turntable_circles_at_two_sevenths_of_its_spin(tmp_path):
    """A solid sphere set at rest on a plane spinning about its normal at Ω first slips, then rolls
    without slip on circles traversed at (2/7) Ω (Weltner 1979): the direction of its velocity
    turns at that rate. Linear contact (r = 0.5, t_c = 0.02), k_t = (2/7) k_n, μ = 0.5, Ω = 1,
    g = 1; measured over one period, 7π/Ω, after 5 time units of slip; 1 % (the spring compliance
    of the rolling contact)."""
    tc, om, g = 0.02, 1.0, 1.0
    kn = math.pi ** 2 / tc ** 2 + (math.log(0.5) / tc) ** 2
    floor = {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor",
             "angular_velocity": [0.0, 0.0, om], "rotation_center": [0.0, 0.0, 0.0]}
    d = cylinder_scene([floor], tc / 50, 0, {"law": "linear", "restitution": 0.5, "contact_time": tc},
                       tangential={"stiffness": 2.0 / 7.0 * kn, "damping": 0.0, "friction": 0.5},
                       gravity=[0.0, 0.0, -g], lower=[-50.0, -50.0, 0.0], upper=[50.0, 50.0, 5.0])
    sim = Simulation(one_particle(tmp_path, d, [2.0, 0.0, 0.5 - g / kn], [0.0, 0.0, 0.0]))
    sim.advance(int(round(5.0 / sim.dt)))
    angles, times = [], []
    every = int(round(0.1 / sim.dt))
    for _ in range(int(7 * math.pi / om / 0.1)):
        sim.advance(every)
        v = sim.state.v[0]
        angles.append(math.atan2(v[1], v[0]))
        times.append(sim.time)
    rate = np.polyfit(times, np.unwrap(angles), 1)[0]
    assert rate == pytest.approx(2.0 / 7.0 * om, rel=0.01)


def servo_scene(tmp_path, n_column, gravity, servo, dt=5e-4, steps=8000, periodic=(False, False, False),
                extra_walls=(), upper_x=2.0, lid_motion=None):
    lid = {"kind": "plane", "point": [0.0, 0.0, n_column + 0.2], "normal": [0.0, 0.0, -1.0], "species": "floor"}
    if servo is not None:
        lid["servo"] = servo
    lid.update(lid_motion or {})
    floor = {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}
    d = scene_dict(dt=dt, steps=steps, walls=[floor, lid] + list(extra_walls), gravity=[0.0, 0.0, -gravity],
                   series_every=100, normal={"law": "linear", "stiffness": 1e4, "damping": 50.0},
                   periodic=list(periodic), lower=[-2.0, -2.0, 0.0], upper=[upper_x, 2.0, n_column + 1.0])
    x = [[0.0, 0.0, 0.5 + k] for k in range(n_column)]
    write_particles(tmp_path / "p.csv", x)
    d["particles"] = {"file": "p.csv", "species": "grain", "diameter": 1.0}
    return scene_from_dict(d, base_dir=tmp_path)


def test_servo_lid_settles_at_its_target_load(tmp_path):
    """One sphere between a floor and a lid servo-controlled to F = 50 (no gravity): the lid moves
    down until the sphere carries F, both contacts then at δ = F/k: the lid at 1 − 2F/k, its load
    F (to 1e-6; the servo's rest point is exact, what remains is the settling)."""
    F, k = 50.0, 1e4
    sim = Simulation(servo_scene(tmp_path, 1, 0.0, {"force": F, "gain": 0.002}))
    sim.run()
    loads = sim.wall_loads()
    assert loads["force"][1, 2] == pytest.approx(F, rel=1e-6)            # the lid takes F along +z
    assert loads["servo"][1, 2] == pytest.approx(F, rel=1e-6)            # the servo's measured load
    assert loads["force"][0, 2] == pytest.approx(-F, rel=1e-6)           # the floor the opposite
    g, _ = sim.wall_geometry()
    assert g[1, 2] == pytest.approx(1.0 - 2 * F / k, abs=1e-7)


@pytest.mark.parametrize("servo", [{"force": 40.0, "gain": 0.002},
                                   {"stress": 2.5, "gain": 0.002},             # × the cross-section 16
                                   {"stress": 20.0, "area": 2.0, "gain": 0.002}])
def test_servo_column_floor_carries_target_plus_weight(tmp_path, servo):
    """A column of three unit masses under gravity g = 1 below a servo lid of target 40: the floor
    carries 40 + 3 m g (force balance, 1e-6), whether the target is a force or a stress × area
    (the domain's 4 × 4 cross-section when no area is given)."""
    sim = Simulation(servo_scene(tmp_path, 3, 1.0, servo, steps=12000, periodic=(True, True, False)))
    sim.run()
    loads = sim.wall_loads()
    assert loads["force"][1, 2] == pytest.approx(40.0, rel=1e-6)
    assert -loads["force"][0, 2] == pytest.approx(43.0, rel=1e-6)


def test_servo_stress_on_a_span_follows_the_moving_walls(tmp_path):
    """A lid servo-controlled to a stress σ = 2.5 over the area spanned by four side walls (the
    distance of walls 2–3 times that of 4–5), one of which moves out at u = 0.05: the target load
    σ A(t) grows with the area, and the lid carries it: the column's load 2.5 · 4 · (4 + u t) at
    the end within 0.5 % (the servo follows a ramping target one relaxation time 1/(G k_col) behind,
    k_col = k/3 for the three contacts in series: 0.15 time units, 0.17 % of the load; measured
    0.23 %). Null: the fixed-area target (2.5 · 16 = 40) is 9 % off at the end."""
    u = 0.05
    side = [{"kind": "plane", "point": [-2.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], "species": "floor"},
            {"kind": "plane", "point": [2.0, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0], "species": "floor",
             "velocity": [u, 0.0, 0.0]},
            {"kind": "plane", "point": [0.0, -2.0, 0.0], "normal": [0.0, 1.0, 0.0], "species": "floor"},
            {"kind": "plane", "point": [0.0, 2.0, 0.0], "normal": [0.0, -1.0, 0.0], "species": "floor"}]
    sc = servo_scene(tmp_path, 3, 0.0, {"stress": 2.5, "span": [[2, 3], [4, 5]], "gain": 0.002}, steps=15000,
                     extra_walls=side, upper_x=4.0)
    sim = Simulation(sc).run()
    want = 2.5 * 4.0 * (4.0 + u * sim.time)
    assert sim.wall_loads()["force"][1, 2] == pytest.approx(want, rel=5e-3)
    assert abs(40.0 / want - 1.0) > 0.05


def test_cosine_wall_follows_its_motion_exactly(tmp_path):
    """A lid on the lecture's cosine, z(t) = z0 + D (1 − cos ωt)/2 (D = −0.4, ω = 2): at every
    checked time its point and velocity are the closed form's to rounding."""
    D, om = -0.4, 2.0
    sc = servo_scene(tmp_path, 1, 0.0, None, steps=1, lid_motion={"cosine": {"displacement": [0.0, 0.0, D],
                                                                             "angular_frequency": om}})
    sim = Simulation(sc)
    z0 = sim.wall_points()[1, 2]
    for n in (100, 1000, 3000):
        sim.advance(n)
        g, vel = sim.wall_geometry()
        t = sim.time
        assert g[1, 2] == pytest.approx(z0 + D * (1 - math.cos(om * t)) / 2, abs=1e-12)
        assert vel[1, 2] == pytest.approx(D * om * math.sin(om * t) / 2, abs=1e-12)


def test_set_wall_motion_switches_a_servo_lid_to_a_cosine_and_resumes(tmp_path):
    """Simulation.set_wall_motion: the lid, servo-held first, then on a cosine from where it stood
    (0 displacement at the switch); a checkpoint after the switch resumes bit for bit."""
    sc = servo_scene(tmp_path, 3, 1.0, {"force": 40.0, "gain": 0.002}, steps=4000)
    def go(out, stop=None):
        sim = Simulation(sc)
        sim.run(steps=2000, out=out)
        z_s = sim.wall_points()[1, 2]
        sim.set_wall_motion(1, {"cosine": {"displacement": [0.0, 0.0, -0.002], "angular_frequency": 3.0}})
        assert sim.wall_points()[1, 2] == z_s
        sim.run(steps=stop or 4000, out=out)
        return sim, z_s
    full, z_s = go(tmp_path / "full")
    t = full.time - 2000 * full.dt
    assert full.wall_points()[1, 2] == pytest.approx(z_s - 0.002 * (1 - math.cos(3.0 * t)) / 2, abs=1e-12)
    go(tmp_path / "part", stop=3000)
    res = Simulation.resume(tmp_path / "part")
    res.run(steps=4000, out=tmp_path / "part")
    assert np.array_equal(full.state.x, res.state.x) and np.array_equal(full.wall_points(), res.wall_points())
    with pytest.raises(ValueError, match="allowed keys: velocity, cosine, servo"):
        full.set_wall_motion(1, {"angular_velocity": [0.0, 0.0, 1.0]})


def test_servo_resumes_bit_for_bit_and_on_two_threads(tmp_path):
    """The servo's state (offset, speed, last loads) is in the checkpoint: stopped and resumed, the
    run gives the uninterrupted series; two threads give the same bits."""
    sc = servo_scene(tmp_path, 3, 1.0, {"force": 40.0, "gain": 0.002}, steps=3000)
    full = Simulation(sc).run(out=tmp_path / "full")
    Simulation(sc).run(steps=1300, out=tmp_path / "part")
    res = Simulation.resume(tmp_path / "part")
    res.run(steps=3000, out=tmp_path / "part")
    two = Simulation(sc, threads=2).run()
    for k in full.series:
        assert np.array_equal(full.series[k], res.series[k]), k
        assert np.array_equal(full.series[k], two.series[k]), k
    assert np.array_equal(full.state.x, res.state.x) and np.array_equal(full.state.x, two.state.x)
    assert np.array_equal(full.wall_loads()["servo"], res.wall_loads()["servo"])


# ------------------------------------------------------------------------------------------ event
def event_scene(tmp_path, walls, x, v, duration, restitution=0.8, beta=-1.0, gravity=None):
    d = {"scene": {"name": "ev", "dimension": 3, "engine": "event"},
         "domain": {"lower": [-10.0] * 3, "upper": [10.0] * 3, "periodic": [False] * 3,
                    "gravity": gravity or [0.0, 0.0, 0.0]},
         "species": [{"name": "grain", "density": RHO_UNIT_MASS}, {"name": "floor", "density": 1.0}],
         "walls": walls,
         "interactions": [{"species": ["grain", "floor"],
                           "event": {"restitution": restitution, "tangential_restitution": beta}}],
         "run": {"duration": duration}, "output": {"series_interval": duration / 4}}
    write_particles(tmp_path / "p.csv", [x], [v])
    d["particles"] = {"file": "p.csv", "species": "grain", "diameter": 1.0}
    return scene_from_dict(d, base_dir=tmp_path)


@pytest.mark.parametrize("side, radius, x0, v0", [("inside", 4.0, [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
                                                 ("inside", 4.0, [0.0, 2.0, 0.0], [1.0, 0.0, 0.3]),
                                                 ("outside", 1.0, [4.0, 0.2, 0.0], [-1.0, 0.0, 0.0])])
def test_event_cylinder_collision_time_and_rule(tmp_path, side, radius, x0, v0):
    """The collision with a cylinder (axis z) comes when |d + u τ| = R ∓ a in the radial plane, and
    reverses r times the normal velocity there (case 15 with m_eff = m): the state after, to
    round-off, from the collision written out."""
    x0, v0 = np.array(x0), np.array(v0)
    rc = radius - 0.5 if side == "inside" else radius + 0.5
    a2, b, c = v0[0] ** 2 + v0[1] ** 2, x0[0] * v0[0] + x0[1] * v0[1], x0[0] ** 2 + x0[1] ** 2 - rc ** 2
    t_hit = (-b + math.sqrt(b * b - a2 * c)) / a2 if side == "inside" else (-b - math.sqrt(b * b - a2 * c)) / a2
    xc = x0 + v0 * t_hit
    n = np.array([xc[0], xc[1], 0.0]) / rc * (-1.0 if side == "inside" else 1.0)
    v1 = v0 - (1 + 0.8) * (v0 @ n) * n
    T = t_hit + 0.25
    wall = {"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius": radius, "side": side,
            "species": "floor"}
    sim = EventSimulation(event_scene(tmp_path, [wall], x0, v0, T)).run()
    assert sim.counters["wall_collisions"] == 1
    assert np.allclose(sim.state.v[0], v1, rtol=0, atol=1e-12)
    assert np.allclose(sim.state.x[0], xc + v1 * (T - t_hit), rtol=0, atol=1e-12)


def test_event_spinning_cylinder_gives_the_rough_impulse(tmp_path):
    """A sphere without spin hits a cylinder spinning at Ω (β = 0.5): the contact velocity's
    tangential part is −u_w = −Ω × c, so the impulse adds m_t (1 + β) u_w, m_t = (2/7) m: the
    sphere leaves with (3/7) u_w along the surface, and spins at −(a/I) n × Δp."""
    om = 0.5
    wall = {"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius": 4.0, "side": "inside",
            "species": "floor", "angular_velocity": [0.0, 0.0, om]}
    sim = EventSimulation(event_scene(tmp_path, [wall], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 4.0, beta=0.5)).run()
    uw = om * 4.0                               # Ω × c at c = (4, 0, 0), along +y
    v = sim.state.v[0]
    assert v[0] == pytest.approx(-0.8, abs=1e-12)
    assert v[1] == pytest.approx(2.0 / 7.0 * 1.5 * uw, rel=1e-12)
    dp = np.array([0.0, 2.0 / 7.0 * 1.5 * uw, 0.0])
    w = -(0.5 / (0.4 * 0.25)) * np.cross([-1.0, 0.0, 0.0], dp)
    assert np.allclose(sim.state.omega[0], w, atol=1e-12)


# ------------------------------------------------------------------------------------------ refusals
BASE_WALL = {"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius": 4.0,
             "side": "inside", "species": "floor"}


def refused_wall(tmp_path, wall, msg, periodic=None, dimension=3, engine="soft", gravity=None):
    d = cylinder_scene([wall], 1e-4, 10, {"law": "linear", "stiffness": 1e4, "damping": 0.0},
                       dimension=dimension, periodic=periodic, gravity=gravity)
    if engine == "event":
        d["scene"]["engine"] = "event"
        d["run"] = {"duration": 1.0}
        d["output"] = {}
    x = [0.0] * dimension
    with pytest.raises(SceneError) as err:
        write_particles(tmp_path / "p.csv", [x])
        d["particles"] = {"file": "p.csv", "species": "grain", "diameter": 1.0}
        scene_from_dict(d, base_dir=tmp_path)
    assert msg in str(err.value), str(err.value)


@pytest.mark.parametrize("edit, msg, kw", [
    ({"radius": None}, "missing required key walls[0].radius", {}),
    ({"side": "middle"}, 'walls[0].side = "middle" is not an allowed value; allowed: "inside", "outside"', {}),
    ({"axis": [0.0, 0.0, 0.0]}, "walls[0].axis = [0.0, 0.0, 0.0] is the zero vector", {}),
    ({"radius": -1.0}, "walls[0].radius = -1.0 is outside the allowed range (0, inf)", {}),
    ({"normal": [0.0, 0.0, 1.0]}, "unknown key walls[0].normal", {}),
    ({}, "crosses the periodic axis x", {"periodic": [True, False, False]}),
    ({"servo": {"force": 1.0, "gain": 1.0}}, "only plane walls can be servo-controlled", {}),
    ({"radius": 0.2}, "overlaps walls[0]", {}),
    ({"angular_velocity": [1.0, 0.0, 0.0]}, "turns the wall out of its plane", {"periodic": [False, False, True]}),
    ({}, "parallel to a cylinder wall's axis", {"engine": "event", "gravity": [0.0, -1.0, 0.0]}),
    ({"velocity": [0.1, 0.0, 0.0]}, "the event engine takes cylinder walls fixed in place", {"engine": "event"}),
])
def test_bad_cylinder_walls_are_refused(tmp_path, edit, msg, kw):
    wall = {k: v for k, v in {**BASE_WALL, **edit}.items() if v is not None}
    refused_wall(tmp_path, wall, msg, **kw)


PLANE = {"kind": "plane", "point": [0.0, 0.0, -5.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}


@pytest.mark.parametrize("edit, msg, kw", [
    ({"servo": {"force": 1.0, "stress": 1.0, "gain": 1.0}}, "give exactly one of force", {}),
    ({"servo": {"force": 1.0}}, "missing required key walls[0].servo.gain", {}),
    ({"servo": {"force": 0.0, "gain": 1.0}}, "walls[0].servo.force = 0.0 is outside the allowed range (0, inf)", {}),
    ({"servo": {"force": 1.0, "gain": 1.0, "gains": 2}}, "unknown key walls[0].servo.gains", {}),
    ({"servo": {"force": 1.0, "gain": 1.0}, "velocity": [0.0, 0.0, 0.1]}, "along the wall's normal", {}),
    ({"servo": {"force": 1.0, "gain": 1.0}, "angular_velocity": [0.0, 0.0, 1.0]}, "are both given", {}),
    ({"servo": {"stress": 1.0, "gain": 1.0}, "normal": [0.0, 0.6, 0.8]}, "needs walls[0].servo.area", {}),
    ({"servo": {"force": 1.0, "gain": 1.0}}, "has no servo-controlled walls", {"engine": "event"}),
    ({"angular_velocity": [1.0, 0.0, 0.0]}, "spin about their own normal only", {"engine": "event"}),
    ({"axis": [0.0, 0.0, 1.0]}, "unknown key walls[0].axis", {}),
    ({"cosine": {"displacement": [0.0, 0.0, 1.0]}}, "missing required key walls[0].cosine.angular_frequency", {}),
    ({"cosine": {"displacement": [0.0, 0.0, 1.0], "angular_frequency": -1.0}},
     "walls[0].cosine.angular_frequency = -1.0 is outside the allowed range", {}),
    ({"cosine": {"displacement": [0.0, 1.0], "angular_frequency": 1.0}}, "walls[0].cosine.displacement", {}),
    ({"cosine": {"displacement": [0.0, 0.0, 1.0], "angular_frequency": 1.0},
      "servo": {"force": 1.0, "gain": 1.0}}, "walls[0].cosine and walls[0].servo are both given", {}),
    ({"cosine": {"displacement": [0.0, 0.0, 1.0], "angular_frequency": 1.0}}, "walls[0].cosine: the event engine",
     {"engine": "event"}),
    ({"servo": {"stress": 1.0, "span": [[0, 1], [2, 3]], "gain": 1.0}}, "walls[0].servo.span names wall 0", {}),
    ({"servo": {"stress": 1.0, "span": [0, 1], "gain": 1.0}}, "walls[0].servo.span = [0, 1] must be [[i, j], [k, l]]", {}),
    ({"servo": {"force": 1.0, "span": [[1, 2], [3, 4]], "gain": 1.0}}, "gives the area of walls[0].servo.stress", {}),
])
def test_bad_plane_motions_are_refused(tmp_path, edit, msg, kw):
    refused_wall(tmp_path, {**PLANE, **edit}, msg, **kw)


def test_two_dimensional_cylinder_is_a_circle(tmp_path):
    """In 2D a cylinder wall is a circle about z (no axis key): a disk bouncing inside one."""
    refused_wall(tmp_path, {**BASE_WALL, "point": [0.0, 0.0]}, "in 2D a cylinder wall is a circle", dimension=2)
    wall = {k: v for k, v in BASE_WALL.items() if k != "axis"}
    wall["point"] = [0.0, 0.0]
    gamma, tc = analytic_wall(0.9)
    d = cylinder_scene([wall], tc / 50, int(3.0 / (tc / 50)), {"law": "linear", "stiffness": K, "damping": gamma},
                       dimension=2)
    d["species"][0]["density"] = 4.0 / math.pi                  # unit mass disks
    write_particles(tmp_path / "p.csv", [[1.0, 0.0]], [[1.0, 0.0]])
    d["particles"] = {"file": "p.csv", "species": "grain", "diameter": 1.0}
    sim = Simulation(scene_from_dict(d, base_dir=tmp_path)).run()
    assert sim.state.v[0, 0] == pytest.approx(-0.9, rel=0.005)


def test_lammps_export_of_a_cylinder(tmp_path):
    """A fixed cylinder along z through the origin with the particles inside is LAMMPS' zcylinder;
    one outside, off the axis or spinning becomes a `region cylinder` (side out, its centre,
    `rotate`) under `fix wall/gran/region` (docs/lammps.md); a tilted one is refused with the
    reason, before anything is written."""
    from pathlib import Path

    from dem.lammps import export_lammps
    d = cylinder_scene([BASE_WALL], 1e-4, 10, {"law": "linear", "stiffness": 1e4, "damping": 0.0})
    sc = one_particle(tmp_path, d, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    text = Path(export_lammps(sc, tmp_path / "ok")["input"]).read_text()
    assert "wall/gran hooke 10000.0 0.0 0.0 0.0 0.0 0 zcylinder 4.0" in text
    for k, (edit, region) in enumerate([({"side": "outside", "radius": 0.4}, "cylinder z 0.0 0.0 0.4 INF INF side out"),
                                        ({"point": [1.0, 0.0, 0.0]}, "cylinder z 1.0 0.0 4.0 INF INF side in"),
                                        ({"angular_velocity": [0.0, 0.0, 1.0]}, "side in units box rotate v_wall0_th")]):
        d = cylinder_scene([{**BASE_WALL, **edit}], 1e-4, 10, {"law": "linear", "stiffness": 1e4, "damping": 0.0})
        sc = one_particle(tmp_path, d, [3.0, 0.0, 0.0] if "side" in edit else [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        text = Path(export_lammps(sc, tmp_path / f"r{k}")["input"]).read_text()
        assert region in text and "wall/gran/region granular" in text, (edit, text[-600:])
    d = cylinder_scene([{**BASE_WALL, "axis": [1.0, 1.0, 0.0]}], 1e-4, 10, {"law": "linear", "stiffness": 1e4, "damping": 0.0})
    sc = one_particle(tmp_path, d, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="is not along x, y or z"):
        export_lammps(sc, tmp_path / "x")
    assert not (tmp_path / "x").exists()
