"""Contact history of the new laws through checkpoints and spatial sorts: a run resumed from a
checkpoint reproduces the uninterrupted run bit for bit (δ_max of the Luding law; sliding,
rolling and torsion springs with their sliding flags), and the resolved scene.toml reloads to
the same scene. Same compiled variants as test_luding.py and test_rolling.py."""
import numpy as np
import pytest

from dem import Simulation, load_scene, scene_from_dict
from dem.io import read_series_csv

from conftest import scene_dict

FLOOR = {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}


def packing(normal, **tables):
    d = scene_dict(lower=[0.0, 0.0, 0.0], upper=[5.0, 5.0, 4.0], periodic=[True, True, False],
                   gravity=[0.0, 0.0, -1.0], dt=2e-4, steps=10000, series_every=250, walls=[FLOOR],
                   normal=normal,
                   particles={"count": 40, "species": "grain", "size": {"distribution": "mono", "diameter": 1.0},
                              "placement": "random", "velocity": {"kind": "maxwell", "rms": 1.0}})
    for it in d["interactions"]:
        it.update(tables)
    return d


LUDING = {"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": 1e4, "phi_f": 0.05, "damping": 5.0}
LINEAR = {"law": "linear", "restitution": 0.5, "contact_time": 0.01}
FRICTION = dict(tangential={"stiffness": 2e4, "damping": 0.0, "friction": 0.3, "static_friction": 0.4},
                rolling={"stiffness": 1e4, "damping": 0.0, "friction": 0.05},
                torsion={"stiffness": 1e4, "damping": 0.0, "friction": 0.05})


@pytest.mark.parametrize("normal, tables", [(LUDING, {}), (LINEAR, FRICTION)], ids=["luding", "rolling"])
def test_resume_with_new_history_is_bit_identical(tmp_path, normal, tables):
    sc = scene_from_dict(packing(normal, **tables))
    full = Simulation(sc).run(out=tmp_path / "full")                 # sorts every 1000 steps
    assert full.tables.history_width == (1 if normal is LUDING else 10)
    assert np.any(full._hist != 0.0) and np.any(full._whist != 0.0)    # contacts carry history
    Simulation(sc).run(steps=5370, out=tmp_path / "part")
    res = Simulation.resume(tmp_path / "part")
    assert res.step_count == 5370
    res.run(out=tmp_path / "part")
    a = read_series_csv(tmp_path / "full" / "series.csv")
    b = read_series_csv(tmp_path / "part" / "series.csv")
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert np.array_equal(full.state.x, res.state.x) and np.array_equal(full.state.omega, res.state.omega)
    # the resolved scene (every new key written out) loads to the same interactions
    again = load_scene(tmp_path / "full" / "scene.toml")
    assert again.interactions == sc.interactions


def test_momentum_conserved_with_size_ratio_100(tmp_path):
    """Size ratio 1:100 in one scene (a d = 10 sphere and d = 0.1 grains around it, plain linked
    cells, no walls, no gravity): the run goes through and conserves momentum."""
    rng = np.random.default_rng(5)
    big = np.array([[0.0, 0.0, 0.0]])
    u = rng.normal(size=(60, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    small = u * (5.0 + 0.05 + rng.uniform(0.005, 0.03, size=(60, 1)))
    x = np.vstack([big, small])
    v = np.vstack([[[0.0, 0.0, 0.0]], -u * 1.0])                    # grains thrown at the sphere
    diam = np.concatenate([[10.0], np.full(60, 0.1)])
    from conftest import write_particles
    write_particles(tmp_path / "p.csv", x, v, diameter=diam)
    d = scene_dict(lower=[-8.0] * 3, upper=[8.0] * 3, dt=1e-5, steps=6000, series_every=500,
                   normal={"law": "hertz", "stiffness": 1e5, "restitution": 0.8})
    d["particles"] = {"file": "p.csv", "species": "grain"}
    sc = scene_from_dict(d, base_dir=tmp_path)
    sim = Simulation(sc)
    p0 = sim.momentum()
    sim.run()
    p1 = sim.momentum()
    scale = np.sum(sc.particles.mass[1:] * 1.0)
    assert np.max(np.abs(p1 - p0)) < 1e-12 * scale
    assert max(sim.series["contacts"]) > 0                           # the grains did hit the sphere


def test_scene_compiles_only_declared_laws():
    """The LawSet the kernels compile names only the parts a scene declares (the kernels dispatch
    on its type, dem._kernels.laws); the history is sized by what it declares."""
    from dem.laws import LawSet, build_tables
    cases = [(LINEAR, {}, LawSet("linear"), 0),
             (LUDING, {}, LawSet("luding"), 1),
             ({"law": "hertz", "stiffness": 1e5, "restitution": 0.5}, {}, LawSet("hertz"), 0),
             (LINEAR, {"tangential": FRICTION["tangential"]}, LawSet("linear", "linear", static=True), 4),
             (LINEAR, FRICTION, LawSet("linear", "linear", rolling=True, torsion=True, static=True), 10)]
    for normal, tables, want, width in cases:
        t = build_tables(scene_from_dict(packing(normal, **tables)))
        assert t.laws == want
        assert t.history_width == width
        assert t.has_tangential == (want.sliding is not None)
    assert LawSet("linear").linear_family and LawSet("linear", "linear").linear_family
    assert not LawSet("linear", "linear", static=True).linear_family and not LawSet("hertz").linear_family
