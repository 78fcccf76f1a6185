"""dem.lammps: data/dump files, and exported scenes run with Debian's lmp against the peer inputs.

The peers' LAMMPS inputs and tools are in benchmarks/peers/; every output goes to tmp_path.
"""
import dataclasses
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dem import Simulation
from dem import lammps as lmp
from dem.laws.hertz import Hertz
from dem.data import scene_dir
from dem.scene import load_scene, scene_from_dict
from dem.state import ParticleState, kinetic_energies

ROOT = Path(__file__).resolve().parents[1]
SCENES = scene_dir()                       # the bundled reference scenes
PEERS = ROOT / "benchmarks" / "peers"      # the peers' LAMMPS inputs and tools (benchmarks/peers/README.md)
LMP = shutil.which("lmp")
needs_lmp = pytest.mark.skipif(LMP is None, reason="Debian's lmp is not installed")


def _run_lmp(cwd, infile, *var, log="log.lammps"):
    args = [LMP, "-in", str(infile), "-log", log, "-screen", "none"]
    for name, value in var:
        args += ["-var", name, str(value)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env, timeout=120)
    if r.returncode != 0:
        logtext = (Path(cwd) / log).read_text() if (Path(cwd) / log).exists() else ""
        raise AssertionError(f"lmp failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}\n{logtext[-3000:]}")
    return r


def _series(path):
    """LAMMPS fix ave/time file → (n, k) array."""
    return np.loadtxt(path, comments="#", ndmin=2)


def _with_output(scene, steps=None, **output):
    if steps is not None:
        scene = scene.with_steps(steps)
    return dataclasses.replace(scene, output=dataclasses.replace(scene.output, **output))


def _state(n=40, seed=5, dim=3):
    rng = np.random.default_rng(seed)
    x = rng.random((n, dim)) * 10.0
    radius = 0.3 + 0.4 * rng.random(n)
    species = rng.integers(0, 2, n)
    dens = np.array([1.909859317102744, 2.5])[species]
    return ParticleState.from_arrays(x, radius, dens, species, ids=np.arange(101, 101 + n),
                                     v=rng.standard_normal((n, dim)), omega=rng.standard_normal((n, 3)),
                                     dimension=dim)


# ------------------------------------------------------------------------------ data files
def test_data_round_trip(tmp_path):
    st = _state()
    lo, hi = np.zeros(3), np.full(3, 10.0)
    st.x[0] = [-3.7, 25.1, 4.0]           # outside the box along periodic x and y: wrapped + image flags
    st.x[1] = [10.0, -1e-17, 5.0]
    p = tmp_path / "a.data"
    lmp.write_data(p, st, lo, hi, title="round trip", periodic=[True, True, False])
    d = lmp.read_data(p)
    assert d["title"] == "round trip" and d["natoms"] == st.n and d["ntypes"] == 2
    assert np.array_equal(d["box"]["lo"], lo) and np.array_equal(d["box"]["hi"], hi)
    assert np.array_equal(d["id"], st.ids) and np.array_equal(d["type"], st.species + 1)
    assert np.array_equal(d["diameter"], 2.0 * st.radius)
    inside = np.ones(st.n, bool)
    inside[:2] = False
    assert np.array_equal(d["x"][inside], st.x[inside])             # bit for bit
    assert np.allclose(d["x"], st.x, rtol=0, atol=1e-13)            # wrapped + image·L
    assert d["image"][0].tolist() == [-1, 2, 0] and d["image"][1].tolist() == [1, 0, 0]
    assert np.array_equal(d["v"], st.v) and np.array_equal(d["omega"], st.omega)
    # LAMMPS' mass = density · (4π/3 r) r r reproduces our mass (to the last bit where a double exists)
    r = 0.5 * d["diameter"]
    m_lammps = d["density"] * (lmp.LAMMPS_4PI3 * r * r * r)
    assert np.all(np.abs(m_lammps - st.mass) <= np.spacing(st.mass))
    assert np.mean(m_lammps == st.mass) > 0.5
    # without periodic flags the stored (unwrapped) positions are written as they are
    lmp.write_data(p, st, lo, hi, species_types=[3, 1])
    d = lmp.read_data(p)
    assert np.array_equal(d["x"], st.x) and d["ntypes"] == 3
    assert np.array_equal(d["type"], np.array([3, 1])[st.species])


def test_read_data_formats_and_refusals(tmp_path):
    p = tmp_path / "h.data"
    p.write_text("""LAMMPS data file via write_data, version 29 Sep 2021, timestep = 0

3 atoms   # a comment
2 atom types
-1.0 1.0 xlo xhi
-2.0 2.0 ylo yhi
0 4 zlo zhi
0.5 0.0 0.0 xy xz yz

Masses

1 1.0
2 2.0

Atoms # sphere

3 2 1.0 2.0 0.5 0.5 1.0 0 0 0
1 1 1.0 1.0 0.1 0.2 0.3 1 -1 2   # trailing comment
2 1 0.5 1.5 -0.1 0.0 3.0 0 1 0

Velocities

1 1 2 3 4 5 6
""")
    d = lmp.read_data(p)
    assert d["id"].tolist() == [3, 1, 2] and d["type"].tolist() == [2, 1, 1]
    assert d["box"]["tilt"] == (0.5, 0.0, 0.0) and d["masses"] == {1: 1.0, 2: 2.0}
    # unwrapped with the triclinic image shift: x += ix Lx + iy xy + iz xz, y += iy Ly + iz yz, z += iz Lz
    assert np.allclose(d["x"][1], [0.1 + 2.0 - 0.5, 0.2 - 4.0, 0.3 + 8.0])
    assert np.allclose(d["x"][2], [-0.1 + 0.5, 4.0, 3.0])
    assert d["v"][1].tolist() == [1, 2, 3] and d["omega"][1].tolist() == [4, 5, 6]
    assert d["v"][0].tolist() == [0, 0, 0]                       # not listed → zero
    p.write_text("t\n\n1 atoms\n1 atom types\n\nAtoms # atomic\n\n1 1 0 0 0\n")
    with pytest.raises(ValueError, match="atom_style sphere"):
        lmp.read_data(p)
    p.write_text("t\n\n2 atoms\n1 atom types\n\nAtoms\n\n1 1 1 1 0 0 0\n")
    with pytest.raises(ValueError, match="2 atoms"):
        lmp.read_data(p)


def test_read_data_of_gen_init_matches_the_scene_csv(tmp_path):
    subprocess.run([sys.executable, str(PEERS / "tools" / "gen_init.py"), "cooling", "--n", "2000",
                    "--out-dir", str(tmp_path)], check=True, capture_output=True, timeout=120)
    d = lmp.read_data(tmp_path / "cooling_n2000.data")
    csv = np.loadtxt(SCENES / "init" / "cooling_n2000.csv", delimiter=",", comments="#", skiprows=3)
    assert d["natoms"] == 2000
    assert np.array_equal(d["id"], csv[:, 0].astype(int))
    assert np.array_equal(d["x"], csv[:, 1:4])                   # the same decimal strings: equal doubles
    assert np.array_equal(d["v"], csv[:, 4:7])
    scene = load_scene(SCENES / "cooling_n2000.toml")
    assert np.allclose(d["box"]["hi"], scene.upper, rtol=0, atol=1e-10)
    assert np.array_equal(d["x"], scene.particles.x)


# ------------------------------------------------------------------------------ dump files
def test_dump_round_trip_with_contacts(tmp_path):
    st = _state(n=30)
    st.x[3, 0] = 12.5                      # unwrapped beyond the periodic box
    lo, hi = np.zeros(3), np.full(3, 10.0)
    pairs = np.array([[0, 1], [2, 5], [7, 3]])
    forces = np.random.default_rng(1).standard_normal((3, 3))
    out = lmp.write_dump(tmp_path / "snap.lammpstrj", 500, st, lo, hi, [True, True, False],
                         contacts=(pairs, forces))
    assert out["contacts"] == str(tmp_path / "snap.contacts.lammpstrj")
    (fr,) = lmp.read_dump(out["particles"])
    assert fr["timestep"] == 500 and fr["n"] == 30 and fr["box"]["flags"] == ("pp", "pp", "ff")
    c = fr["columns"]
    assert list(c) == ["id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz",
                       "radius", "ix", "iy", "iz"]
    assert c["id"].dtype == np.int64 and np.array_equal(c["id"], st.ids)
    assert np.array_equal(c["type"], st.species + 1)
    assert 0.0 <= c["x"][3] < 10.0 and c["ix"][3] == 1
    assert np.allclose(lmp.dump_positions(fr), st.x, rtol=0, atol=1e-13)
    assert np.array_equal(np.stack([c["vx"], c["vy"], c["vz"]], 1), st.v)
    assert np.array_equal(np.stack([c["omegax"], c["omegay"], c["omegaz"]], 1), st.omega)
    assert np.array_equal(c["radius"], st.radius)
    (lf,) = lmp.read_local_dump(out["contacts"])
    assert lf["n"] == 3 and list(lf["columns"]) == ["patom1", "patom2", "fx", "fy", "fz"]
    assert np.array_equal(lf["columns"]["patom1"], st.ids[pairs[:, 0]])
    assert np.array_equal(np.stack([lf["columns"][k] for k in ("fx", "fy", "fz")], 1), forces)
    with pytest.raises(ValueError, match="read_local_dump"):
        lmp.read_dump(out["contacts"])
    with pytest.raises(ValueError, match="read_dump"):
        lmp.read_local_dump(out["particles"])


def test_read_dump_several_frames_triclinic_and_scaled(tmp_path):
    p = tmp_path / "multi.dump"
    p.write_text("""ITEM: TIMESTEP
0
ITEM: NUMBER OF ATOMS
2
ITEM: BOX BOUNDS pp pp pp
0.0000000000000000e+00 1.0000000000000000e+01
0.0000000000000000e+00 1.0000000000000000e+01
0.0000000000000000e+00 1.0000000000000000e+01
ITEM: ATOMS id type xs ys zs
1 1 0.1 0.2 0.3
2 1 0.5 0.5 0.5
ITEM: TIMESTEP
100
ITEM: NUMBER OF ATOMS
1
ITEM: BOX BOUNDS xy xz yz pp pp ff
-1.0 11.0 1.0
0.0 10.0 0.0
0.0 10.0 0.0
ITEM: ATOMS id x y z fx
7 1.5 2.5 3.5 -2e-3
""")
    f0, f1 = lmp.read_dump(p)
    assert f0["timestep"] == 0 and f1["timestep"] == 100
    assert np.allclose(lmp.dump_positions(f0), [[1, 2, 3], [5, 5, 5]])
    assert f1["box"]["tilt"] == (1.0, 0.0, 0.0)
    assert np.allclose(f1["box"]["lo"], [-1.0, 0, 0]) and np.allclose(f1["box"]["hi"], [10.0, 10, 10])
    assert f1["columns"]["id"].tolist() == [7] and f1["columns"]["fx"].tolist() == [-2e-3]
    p.write_text(p.read_text().rsplit("\n", 2)[0] + "\n")
    with pytest.raises(ValueError, match="truncated"):
        lmp.read_dump(p)


# ------------------------------------------------------------------------------ export: refusals
def _two_species_scene(tmp_path):
    (tmp_path / "p.csv").write_text("x,y,z,species,diameter\n1,1,1,a,1.0\n3,1,1,a,1.0\n"
                                    "5,1,1,b,1.0\n7,1,1,b,1.0\n")
    law = {"law": "linear", "stiffness": 1e4, "damping": 1.0}
    wall_law = {"law": "linear", "stiffness": 1e4, "damping": 2.0}
    d = {
        "scene": {"name": "t", "dimension": 3, "engine": "soft", "seed": 1},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [10.0, 10.0, 10.0], "periodic": [True, True, False],
                   "gravity": [0.0, 0.0, -1.0]},
        "species": [{"name": "a", "density": 1.0}, {"name": "b", "density": 1.0},
                    {"name": "floor", "density": 1.0}],
        "particles": {"file": "p.csv"},
        "walls": [{"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}],
        "interactions": [{"species": ["a", "a"], "normal": law}, {"species": ["a", "b"], "normal": law},
                         {"species": ["b", "b"], "normal": law},
                         {"species": ["a", "floor"], "normal": wall_law},
                         {"species": ["b", "floor"], "normal": wall_law}],
        "run": {"dt": 1e-4, "steps": 10, "skin": 0.1},
        "output": {"series_every": 5},
    }
    return scene_from_dict(d, base_dir=tmp_path)


def moving(wall, velocity):
    """The wall translating at velocity (its motion replaced)."""
    return dataclasses.replace(wall, motion=dataclasses.replace(wall.motion, velocity=velocity))


def test_export_gran_or_granular_route_and_wall_regions(tmp_path):
    """Route 1 (gran/hooke, one global set) when it represents the scene; pair_style granular per
    type pair, regions for tilted or moving planes otherwise; approximations named and printed."""
    sc = _two_species_scene(tmp_path)
    text = Path(lmp.export_lammps(sc, tmp_path / "ok")["input"]).read_text()
    assert "pair_style      gran/hooke 10000.0 0.0 " in text and "exclude" not in text
    assert "fix             wall0 all wall/gran hooke 10000.0 0.0 " in text
    assert "gamma_n(LAMMPS) = gamma / m_eff" in text
    it = {tuple(i.species): i for i in sc.interactions}
    # a scene built in code may leave pairs without interaction: excluded from the neighbour list,
    # and a wall fix on the group of the species that touch the wall
    few = dataclasses.replace(sc, interactions=(it[("a", "a")], it[("a", "floor")]))
    text = Path(lmp.export_lammps(few, tmp_path / "few")["input"]).read_text()
    assert "neigh_modify    exclude type 1 2" in text and "neigh_modify    exclude type 2 2" in text
    assert "group           wall0_g0 type 1" in text and "wall0 wall0_g0 wall/gran hooke " in text

    # per-pair coefficients, a Hertz pair and unlike masses: no longer gran/hooke, but pair_style
    # granular with one pair_coeff per type pair, and the reason named in the header
    stiff = dataclasses.replace(it[("b", "b")], normal=dataclasses.replace(it[("b", "b")].normal, stiffness=2e4))
    text = Path(lmp.export_lammps(dataclasses.replace(sc, interactions=tuple(
        stiff if k == ("b", "b") else v for k, v in it.items())), tmp_path / "stiff")["input"]).read_text()
    assert "pair_coeff      2 2 hooke 20000.0 1.0 damping velocity tangential linear_nohistory 0.0 0.0" in text
    assert "pair_coeff      1 1 hooke 10000.0 1.0 damping velocity" in text
    assert "global set of coefficients" in text and "No approximation" in text
    hertz = dataclasses.replace(it[("a", "a")], normal=Hertz(stiffness=1e5, restitution=0.9))
    text = Path(lmp.export_lammps(dataclasses.replace(sc, interactions=(hertz,) + sc.interactions[1:]),
                                  tmp_path / "hertz")["input"]).read_text()
    assert "pair_coeff      1 1 hertz 200000.0 " in text and "damping tsuji" in text   # K/sqrt(R*), R* = 1/4
    st = sc.particles.copy()
    st.radius[1] = 0.4
    st.mass[1] = 4.0 / 3.0 * math.pi * 0.4 ** 3
    st.inertia[:] = 0.4 * st.mass * st.radius ** 2
    text = Path(lmp.export_lammps(dataclasses.replace(sc, particles=st), tmp_path / "mass")["input"]).read_text()
    assert "pair_coeff      1 2 hooke 10000.0 1.0 damping velocity" in text
    hertz_ab = dataclasses.replace(it[("a", "b")], normal=hertz.normal)
    with pytest.raises(ValueError, match=r"interactions\[1\] \['a', 'b'\]: normal.stiffness = 100000.0 .*R\* here "
                                         r"spans 0.2222"):
        lmp.export_lammps(dataclasses.replace(sc, particles=st, interactions=tuple(
            hertz_ab if k == ("a", "b") else v for k, v in it.items())), tmp_path / "x")

    w = sc.walls[0]
    text = Path(lmp.export_lammps(dataclasses.replace(sc, walls=(dataclasses.replace(w, normal=(0.6, 0.0, 0.8)),)),
                                  tmp_path / "tilted")["input"]).read_text()
    assert "region          wall0 plane 0.0 0.0 0.0 0.6 0.0 0.8 side in units box" in text
    assert "wall/gran/region granular hooke 10000.0 2.0 damping velocity" in text
    text = Path(lmp.export_lammps(dataclasses.replace(sc, walls=(moving(w, (0.1, 0.2, 0.3)),)),
                                  tmp_path / "lift")["input"]).read_text()
    assert "variable        wall0_dz equal 0.3*step*dt" in text
    assert "side in units box move v_wall0_dx v_wall0_dy v_wall0_dz" in text
    assert "APPROXIMATION: walls[0] (species 'floor'): LAMMPS gives a moving region the velocity" in text
    assert 'print           "grainbridge APPROXIMATION: walls[0]' in text
    out = lmp.export_lammps(dataclasses.replace(sc, walls=(moving(w, (0.0, -0.5, 0.0)),)),
                            tmp_path / "shear")
    assert "zplane 0.0 NULL shear y -0.5" in Path(out["input"]).read_text()
    with pytest.raises(ValueError, match="engine"):
        lmp.export_lammps(dataclasses.replace(sc, engine="event"), tmp_path / "x")
    assert not (tmp_path / "x").exists()                  # refused before anything was written


@pytest.mark.lammps
@needs_lmp
def test_pairs_without_interaction_pass_through(tmp_path):
    """Species a and b without an a-b interaction (neigh_modify exclude): a head-on pair crosses."""
    sc = _two_species_scene(tmp_path)
    st = sc.particles.copy()
    st.x[:] = [[4.0, 5.0, 5.0], [9.0, 5.0, 5.0], [6.0, 5.0, 5.0], [1.0, 5.0, 5.0]]
    st.v[:] = [[1.0, 0, 0], [0, 0, 0], [-1.0, 0, 0], [0, 0, 0]]
    it = {tuple(i.species): i for i in sc.interactions}
    sc = dataclasses.replace(sc, particles=st, walls=(), gravity=(0.0, 0.0, 0.0),
                             interactions=(it[("a", "a")], it[("b", "b")]))
    sc = _with_output(sc, steps=20000, series_every=20000, snapshots_every=20000)
    out = lmp.export_lammps(sc, tmp_path / "run")
    _run_lmp(tmp_path / "run", out["input"])
    c = lmp.read_dump(out["dump"])[-1]["columns"]
    assert c["vx"].tolist() == [1.0, 0.0, -1.0, 0.0]
    assert lmp.dump_positions(lmp.read_dump(out["dump"])[-1])[:, 0] == pytest.approx([6.0, 9.0, 4.0, 1.0])


# ------------------------------------------------------------------------------ export: runs with lmp
@pytest.mark.lammps
@needs_lmp
def test_lammps_reads_our_masses_and_positions(tmp_path):
    """lmp's masses from write_data's densities are ours (bit for bit, or within one ulp where no
    density gives them), in 3D and for 2D disks; unwrapped positions survive the image flags."""
    for dim in (3, 2):
        st = _state(n=500, seed=9, dim=dim)
        st.x[0, 0] = 23.0
        lo, hi = [0.0] * dim, [10.0] * dim
        lmp.write_data(tmp_path / "m.data", st, lo, hi, periodic=[True] * dim)
        (tmp_path / "m.in").write_text(
            f"units si\ndimension {dim}\natom_style sphere\nboundary p p p\nread_data m.data\n"
            "write_dump all custom m.dump id mass radius x y z ix iy iz modify sort id format float %.17g\n")
        _run_lmp(tmp_path, "m.in")
        (fr,) = lmp.read_dump(tmp_path / "m.dump")
        order = np.argsort(st.ids)
        m = fr["columns"]["mass"]
        assert np.array_equal(fr["columns"]["id"], st.ids[order])
        assert np.all(np.abs(m - st.mass[order]) <= np.spacing(st.mass[order])), dim
        assert np.mean(m == st.mass[order]) > 0.85, dim
        assert np.array_equal(fr["columns"]["radius"], st.radius[order])
        assert np.allclose(lmp.dump_positions(fr), st.x[order], rtol=0, atol=1e-13)


@pytest.mark.lammps
@needs_lmp
def test_cooling_export_matches_peer_input(tmp_path):
    steps, every = 1000, 100
    subprocess.run([sys.executable, str(PEERS / "tools" / "gen_init.py"), "cooling", "--n", "2000",
                    "--out-dir", str(tmp_path)], check=True, capture_output=True, timeout=120)
    _run_lmp(tmp_path, PEERS / "lammps" / "cooling.in", ("n", 2000), ("steps", steps), ("nout", every),
             ("contacts", 0), ("data", "cooling_n2000.data"), ("out", 'peer.ke format " %.17g"'),
             log="log.peer")
    scene = _with_output(load_scene(SCENES / "cooling_n2000.toml"), steps=steps, series_every=every)
    out = lmp.export_lammps(scene, tmp_path / "export")
    assert "pair_style      gran/hooke 197614.1047869808 0.0 42.14420626313052" in Path(out["input"]).read_text()
    _run_lmp(tmp_path / "export", out["input"])
    peer = _series(tmp_path / "peer.ke")
    ours = _series(out["series"])
    assert ours.shape == (steps // every + 1, 4) and np.array_equal(ours[:, 0], peer[:, 0])
    rel = np.max(np.abs(ours[:, 2] / peer[:, 2] - 1.0))
    print(f"cooling N=2000, {steps} steps: max |E_trans(export)/E_trans(peer) - 1| = {rel:.2e}")
    assert rel < 1e-10
    assert ours[-1, 2] < 0.99 * ours[0, 2]                      # it did cool
    et, er = kinetic_energies(scene.particles)
    assert ours[0, 2] == pytest.approx(et, rel=1e-15) and ours[0, 3] == 0.0


@pytest.mark.lammps
@needs_lmp
def test_collision_export_restitution(tmp_path):
    scene = load_scene(SCENES / "collision_r09.toml")
    scene = _with_output(scene, snapshots_every=scene.run.steps)
    out = lmp.export_lammps(scene, tmp_path)
    _run_lmp(tmp_path, out["input"])
    first, last = lmp.read_dump(out["dump"])
    assert first["timestep"] == 0 and last["timestep"] == scene.run.steps
    v_in = first["columns"]["vx"][1] - first["columns"]["vx"][0]
    v_out = last["columns"]["vx"][1] - last["columns"]["vx"][0]
    r = -v_out / v_in
    print(f"collision r=0.9 exported: effective restitution {r:.6f} (peers: 0.8997)")
    assert abs(r - 0.8997) <= 2e-4
    s = _series(out["series"])
    assert math.sqrt(s[-1, 2] / s[0, 2]) == pytest.approx(r, rel=1e-12)


@pytest.mark.lammps
@needs_lmp
def test_read_what_lammps_writes(tmp_path):
    """LAMMPS' own write_data, dump custom and dump local (property/local + pair/local) files."""
    scene = load_scene(SCENES / "collision_r09.toml").with_steps(380)    # contact from step ~356
    scene = _with_output(scene, snapshots_every=1)
    out = lmp.export_lammps(scene, tmp_path)
    text = Path(out["input"]).read_text().replace("run             ${steps}", """\
compute         prop all property/local patom1 patom2
compute         pl all pair/local dist force
dump            c all local 1 contacts.dump c_prop[1] c_prop[2] c_pl[1] c_pl[2]
dump_modify     c format float %.17g
write_data      back.data
run             ${steps}""")
    (tmp_path / "in.local").write_text(text)
    _run_lmp(tmp_path, "in.local")
    back = lmp.read_data(tmp_path / "back.data")
    st = scene.particles
    assert np.array_equal(back["x"], st.x) and np.array_equal(back["v"], st.v)
    r = 0.5 * back["diameter"]
    assert np.allclose(back["density"] * (lmp.LAMMPS_4PI3 * r * r * r), st.mass, rtol=1e-15)
    frames = lmp.read_dump(out["dump"])
    local = lmp.read_local_dump(tmp_path / "contacts.dump")
    assert len(frames) == len(local) == 381
    touching = [k for k, f in enumerate(local) if f["n"] > 0]
    assert touching and touching[-1] == 380 and local[0]["n"] == 0
    for k in touching:
        c = local[k]["columns"]
        assert sorted([c["c_prop[1]"][0], c["c_prop[2]"][0]]) == [1.0, 2.0]
        x = lmp.dump_positions(frames[k])
        assert c["c_pl[1]"][0] == pytest.approx(x[1, 0] - x[0, 0], rel=1e-14)
        assert c["c_pl[2]"][0] > 0.0


@pytest.mark.lammps
@needs_lmp
def test_settle_export_matches_peer_input(tmp_path):
    steps, every = 2500, 250
    scene = _with_output(load_scene(SCENES / "settle_n10000.toml"), steps=steps, series_every=every)
    out = lmp.export_lammps(scene, tmp_path)
    text = Path(out["input"]).read_text()
    assert "boundary        p p f" in text and "wall/gran hooke/history" in text and "zplane 0.0 NULL" in text
    _run_lmp(tmp_path, out["input"])
    # the peer input on the same data file
    _run_lmp(tmp_path, PEERS / "lammps" / "settle.in", ("n", 10000), ("steps", steps), ("nout", every),
             ("data", "scene.data"), ("out", 'peer.ts format " %.17g"'), ("final", "peer.final"),
             log="log.peer")
    peer = _series(tmp_path / "peer.ts")
    ours = _series(out["series"])
    assert np.array_equal(ours[:, 0], peer[:, 0])
    rel_t = np.max(np.abs(ours[:, 2] - peer[:, 2])) / np.max(peer[:, 2])
    rel_r = np.max(np.abs(ours[:, 3] - peer[:, 3])) / np.max(peer[:, 3])
    print(f"settle N=10000, {steps} steps: E_trans rel. diff {rel_t:.2e}, E_rot rel. diff {rel_r:.2e}")
    assert rel_t < 1e-10 and rel_r < 1e-8
    assert np.max(peer[:, 3]) > 0.0                               # friction and the floor were active


@pytest.mark.lammps
@needs_lmp
def test_2d_export_masses_inertia_and_plane(tmp_path):
    """Disks: LAMMPS gets our masses (π a² ρ) and rotational energy (I = m a²/2), stays in the plane."""
    (tmp_path / "d.csv").write_text("x,y,vx,vy,wz,diameter\n2,5,1,0.2,3,1.0\n4,5,-1,0,-1,0.8\n"
                                    "6,2,0,0.5,0.5,1.2\n8,8,0.3,-0.4,0,1.0\n")
    d = {"scene": {"name": "disks", "dimension": 2, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0], "upper": [10.0, 10.0], "periodic": [True, False],
                    "gravity": [0.0, -1.0]},
         "species": [{"name": "g", "density": 1.0}, {"name": "wall", "density": 1.0}],
         "particles": {"file": "d.csv", "species": "g"},
         "walls": [{"kind": "plane", "point": [0.0, 0.0], "normal": [0.0, 1.0], "species": "wall"},
                   {"kind": "plane", "point": [0.0, 10.0], "normal": [0.0, -1.0], "species": "wall"}],
         "interactions": [
             {"species": ["g", "g"], "normal": {"law": "linear", "restitution": 0.8, "contact_time": 0.01},
              "tangential": {"stiffness": 1e3, "damping": 0.0, "friction": 0.3}},
             {"species": ["g", "wall"], "normal": {"law": "linear", "restitution": 0.8, "contact_time": 0.01},
              "tangential": {"stiffness": 1e3, "damping": 0.0, "friction": 0.3}}],
         "run": {"dt": 1e-4, "steps": 3000, "skin": 0.1},
         "output": {"series_every": 1000, "snapshots_every": 3000}}
    (tmp_path / "g.csv").write_text("x,y\n1,1\n3,1\n")
    with pytest.raises(ValueError, match=r"interactions\[0\] \['g', 'g'\]: normal = \{restitution = 0.8, .*m_eff here spans"):
        lmp.export_lammps(scene_from_dict(d, base_dir=tmp_path), tmp_path / "x")
    d["interactions"] = [dict(it, normal={"law": "linear", "stiffness": 1e4, "damping": 0.0})
                         for it in d["interactions"]]
    scene = scene_from_dict(d, base_dir=tmp_path)
    out = lmp.export_lammps(scene, tmp_path / "run")
    text = Path(out["input"]).read_text()
    assert "dimension       2" in text and "nve/sphere disc" in text and "enforce2d" in text
    assert "boundary        p f p" in text and "yplane 0.0 NULL" in text and "yplane NULL 10.0" in text
    _run_lmp(tmp_path / "run", out["input"])
    s = _series(out["series"])
    et, er = kinetic_energies(scene.particles)
    assert s[0, 2] == pytest.approx(et, rel=1e-14) and s[0, 3] == pytest.approx(er, rel=1e-14)
    last = lmp.read_dump(out["dump"])[-1]
    assert np.all(last["columns"]["z"] == 0.0) and np.all(last["columns"]["omegax"] == 0.0)


@pytest.mark.lammps
@needs_lmp
def test_shearing_floor_drags_a_sphere_to_rolling(tmp_path):
    """A sphere at rest on a floor moving at v_w ends up rolling with v = (2/7) v_w: checks the
    exported wall shear keyword, friction and the wall damping conversion together."""
    (tmp_path / "one.csv").write_text("x,y,z\n5,5,0.5\n")
    d = {"scene": {"name": "belt", "dimension": 3, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0, 0.0], "upper": [10.0, 10.0, 10.0], "periodic": [True, True, False],
                    "gravity": [0.0, 0.0, -1.0]},
         "species": [{"name": "g", "density": 1.909859317102744}, {"name": "belt", "density": 1.0}],
         "particles": {"file": "one.csv", "species": "g", "diameter": 1.0},
         "walls": [{"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "belt",
                    "velocity": [0.7, 0.0, 0.0]}],
         "interactions": [{"species": ["g", "belt"],
                           "normal": {"law": "linear", "stiffness": 1e4, "damping": 20.0},
                           "tangential": {"stiffness": 3e3, "damping": 10.0, "friction": 0.5}}],
         "run": {"dt": 2e-4, "steps": 10000, "skin": 0.1},
         "output": {"series_every": 10000, "snapshots_every": 10000}}
    out = lmp.export_lammps(scene_from_dict(d, base_dir=tmp_path), tmp_path / "run")
    assert "shear x 0.7" in Path(out["input"]).read_text()
    _run_lmp(tmp_path / "run", out["input"])
    c = lmp.read_dump(out["dump"])[-1]["columns"]
    assert c["vx"][0] == pytest.approx(0.2, rel=2e-3)
    assert c["omegay"][0] * 0.5 == pytest.approx(-0.5, rel=2e-3)   # v - ω a = v_w at the contact


# ------------------------------------------------------------------ pair_style granular: both back ends
MPIRUN = shutil.which("mpirun")
#: the native engine's result of a scene run on several rank counts (computed once)
_NATIVE = {}
RANKS = [1, pytest.param(2, marks=[pytest.mark.mpi,
                                   pytest.mark.skipif(MPIRUN is None, reason="mpirun is not installed")])]


def _run_ranks(cwd, infile, ranks):
    """lmp on `ranks` MPI ranks (``mpirun -np N lmp``; ``--allow-run-as-root`` when root)."""
    if ranks == 1:
        return _run_lmp(cwd, infile)
    args = [MPIRUN] + (["--allow-run-as-root"] if os.geteuid() == 0 else []) + ["-np", str(ranks), LMP, "-in",
                                                                                 str(infile), "-screen", "none"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, f"mpirun lmp failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return r


def _scene_with_particles(tmp_path, d, x, v, omega=None, diameter=1.0):
    from conftest import write_particles
    write_particles(tmp_path / "p.csv", x, v, omega)
    d = dict(d, particles={"file": "p.csv", "species": "grain", "diameter": diameter})
    return scene_from_dict(d, base_dir=tmp_path)


@pytest.mark.lammps
@needs_lmp
@pytest.mark.parametrize("ranks", RANKS)
def test_hertz_collision_same_restitution_on_both_back_ends(tmp_path, ranks):
    """Validation cases 5/6: glass spheres (E = 63 GPa, ν = 0.23, a = 1 mm) meeting head-on at 1 m/s
    with Hertz's law and the Tsuji-type damping D = √5 |β(r)| (Tsuji, Tanaka & Ishida, Powder
    Technol. 71 (1992) 239, in the form of Antypov & Elliott, EPL 94 (2011) 50004), r = 0.5, dt =
    t_c/200. The exported input (pair_style granular hertz, damping tsuji with the argument whose
    Tsuji polynomial is D) gives the native engine's restitution within 0.5 % (measured: 0.49980
    LAMMPS, 0.50044 native, 0.13 %; the same bits on 1 and 2 ranks); the null model — r passed as
    LAMMPS' tsuji argument, as its docs suggest — is refused by the same check (r = 0.616)."""
    from test_hertz import A, closed_form, hertz_scene
    v = 1.0
    dt = closed_form(v)[1] / 200
    d, x, vv, gap = hertz_scene(v, 0.5, dt)
    d["output"].update(snapshots_every=d["run"]["steps"], series_every=d["run"]["steps"])
    sc = _scene_with_particles(tmp_path, d, x, vv, diameter=2 * A)
    out = lmp.export_lammps(sc, tmp_path / "run")
    text = Path(out["input"]).read_text()
    assert "hertz 44345898004.434586 0.36665" in text and "damping tsuji" in text   # (4/3) E*
    assert "No approximation" in text

    def lammps_r(infile):
        _run_ranks(tmp_path / "run", infile, ranks)
        first, last = lmp.read_dump(out["dump"])
        c0, c1 = first["columns"], last["columns"]
        return -(c1["vx"][1] - c1["vx"][0]) / (c0["vx"][1] - c0["vx"][0])

    r_lmp = lammps_r(out["input"])
    if "hertz" not in _NATIVE:                     # the same scene for 1 and 2 ranks: run it once
        sim = Simulation(sc)
        sim.run()
        _NATIVE["hertz"] = (sim.state.v[1, 0] - sim.state.v[0, 0]) / v
    r_nat = _NATIVE["hertz"]
    print(f"hertz r = 0.5 at t_c/200: LAMMPS {r_lmp:.6f} ({ranks} ranks), native {r_nat:.6f}")
    assert r_lmp == pytest.approx(r_nat, rel=5e-3)
    assert r_nat == pytest.approx(0.5, rel=5e-3)
    if ranks > 1:
        return                                     # the null model once, on 1 rank
    null = re.sub(r"(hertz \S+) \S+ damping tsuji", r"\1 0.5 damping tsuji", text)
    (tmp_path / "run" / "in.null.lmp").write_text(null)
    r_null = lammps_r("in.null.lmp")
    print(f"null model (tsuji argument = r): {r_null:.6f}")
    assert r_null != pytest.approx(r_nat, rel=5e-3)


@pytest.mark.lammps
@needs_lmp
@pytest.mark.parametrize("ranks", RANKS)
def test_rolling_resistance_same_deceleration_on_both_back_ends(tmp_path, ranks):
    """Validation case 10.4: a sphere rolling on a floor with rolling friction μ_r = 0.02 decelerates
    at v̇ = −(5/7) μ_r g a'/a = −(10/7) μ_r g (a' = 2a at a wall; Luding, EJECE 12 (2008) 785). The
    export (fix wall/gran granular ... rolling sds 4k_r 4γ_r 2μ_r, twisting sds) gives the native
    engine's deceleration within 0.5 % (measured: −0.028575 LAMMPS, −0.028610 native, analytic
    −0.028571), and the null model — our coefficients passed unchanged to rolling sds, LAMMPS'
    lever being R* = a'/2 — fails the same check (half the deceleration). The grain–grain law (one
    grain: never used, not exported) keeps test_rolling's static friction, so the native run uses
    the engine variant that file compiles."""
    from test_rolling import KN, floor_scene
    mu_r, v0, g = 0.02, 1.0, 1.0
    d = floor_scene([0.0, 0.0, -g], 5000, rolling={"stiffness": 0.5 * KN, "damping": 0.0, "friction": mu_r})
    wall_it = d["interactions"][1]
    wall_it["tangential"] = {k: v for k, v in wall_it["tangential"].items() if k != "static_friction"}
    d["output"]["snapshots_every"] = 1000
    sc = _scene_with_particles(tmp_path, d, [[0.0, 0.0, 0.5 - g / KN]], [[v0, 0.0, 0.0]], [[0.0, v0 / 0.5, 0.0]])
    out = lmp.export_lammps(sc, tmp_path / "run")
    text = Path(out["input"]).read_text()
    assert f"rolling sds {lmp._num(2.0 * KN)} 0.0 0.04 twisting sds" in text

    def lammps_acc(infile):
        _run_ranks(tmp_path / "run", infile, ranks)
        frames = lmp.read_dump(out["dump"])
        return (frames[5]["columns"]["vx"][0] - frames[1]["columns"]["vx"][0]) / (4000 * sc.run.dt)

    acc_lmp = lammps_acc(out["input"])
    if "rolling" not in _NATIVE:
        sim = Simulation(sc)
        sim.run(steps=1000)
        v1, t1 = sim.state.v[0, 0], sim.time
        sim.run()
        _NATIVE["rolling"] = (sim.state.v[0, 0] - v1) / (sim.time - t1)
    acc_nat = _NATIVE["rolling"]
    print(f"rolling mu_r = 0.02: LAMMPS {acc_lmp:.7f} ({ranks} ranks), native {acc_nat:.7f}")
    assert acc_lmp == pytest.approx(acc_nat, rel=5e-3)
    assert acc_nat == pytest.approx(-10.0 / 7.0 * mu_r * g, rel=5e-3)
    if ranks > 1:
        return                                     # the null model once, on 1 rank
    null = text.replace(f"rolling sds {lmp._num(2.0 * KN)} 0.0 0.04", f"rolling sds {lmp._num(0.5 * KN)} 0.0 0.02")
    (tmp_path / "run" / "in.null.lmp").write_text(null)
    acc_null = lammps_acc("in.null.lmp")
    print(f"null model (coefficients unchanged): {acc_null:.7f}")
    assert acc_null != pytest.approx(acc_nat, rel=5e-3)


def test_unsupported_scenes_raise_naming_the_key(tmp_path):
    """What LAMMPS cannot represent is refused before anything is written, naming the key and why."""
    from conftest import scene_dict
    hertz = {"law": "hertz", "youngs_modulus": 1e7, "poisson_ratio": 0.3, "restitution": 0.7}
    floor = {"kind": "plane", "point": [0.0, 0.0, -4.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}
    cases = [
        (dict(normal={"law": "luding", "k1": 1e4, "k2_max": 5e4, "kc": 1e4, "phi_f": 0.05, "damping": 5.0}),
         r"interactions\[0\] \['grain', 'grain'\]: normal.law = 'luding' cannot be exported: no LAMMPS pair style"),
        (dict(normal=hertz, tangential={"stiffness": 1e3, "damping": 1.0, "friction": 0.5}),
         r"interactions\[0\] .*tangential.damping = 1.0 cannot be exported: .*depends on the overlap"),
        (dict(tangential={"stiffness": 1e3, "damping": 0.0, "friction": 0.5, "static_friction": 0.6}),
         r"interactions\[0\] .*tangential.static_friction = 0.6 differs from tangential.friction = 0.5"),
        (dict(walls=[dict(floor, servo={"force": 1.0, "gain": 1e-3})]),
         r"walls\[0\] \(species 'floor'\): a servo-controlled wall cannot be exported"),
        (dict(walls=[{"kind": "cylinder", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.6, 0.8], "radius": 4.0,
                      "side": "inside", "species": "floor"}]),
         r"walls\[0\] \(species 'floor'\): axis .* is not along x, y or z"),
    ]
    for i, (kw, msg) in enumerate(cases):
        d = scene_dict(dt=1e-5, steps=10, **kw)
        sc = _scene_with_particles(tmp_path, d, [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], None)
        with pytest.raises(ValueError, match=msg):
            lmp.export_lammps(sc, tmp_path / f"x{i}")
        assert not (tmp_path / f"x{i}").exists()
    with pytest.raises(ValueError, match=r"scene.engine = 'event'"):
        lmp.export_lammps(dataclasses.replace(sc, engine="event"), tmp_path / "x")


# ------------------------------------------------------------------ grainbridge run SCENE --on lammps
def _pile_scene(tmp_path, steps=1000, v=None, upper_z=10.0):
    """18 spheres in two layers on a floor, each pressed 0.005 into what is below it (the settle
    scene's laws and time step: the native engine variant the settle scene compiles)."""
    from conftest import write_particles
    x = [[0.65 + 1.3 * i, 0.65 + 1.3 * j, z] for z in (0.495, 1.49) for i in range(3) for j in range(3)]
    write_particles(tmp_path / "pile.csv", x, v)
    settle = load_scene(SCENES / "settle_n10000.toml").to_dict()
    d = dict(settle, scene=dict(settle["scene"], name="pile"),
             domain=dict(settle["domain"], upper=[3.9, 3.9, upper_z]),
             particles={"file": "pile.csv", "species": "grain", "diameter": 1.0},
             run=dict(settle["run"], steps=steps),
             output=dict(settle["output"], series_every=100, snapshots_every=250))
    return scene_from_dict(d, base_dir=tmp_path)


@pytest.mark.lammps
@needs_lmp
def test_run_on_lammps_writes_a_run_folder_that_cg_reads_as_native(tmp_path):
    """`grainbridge run SCENE --on lammps --ranks 2` writes series.csv (the native columns),
    scene.toml and VTU snapshots with their contacts; `grainbridge cg` reads the folder, and at
    t = 0 (the same positions, at rest) its density and stress profiles equal the native run's to
    1e-10 (stress: contact forces kδ from LAMMPS' pair/local and wall contact dumps, through the
    same VTU writer)."""
    from coupling.cg import coarse_grain
    from coupling.cli import main
    from dem.io import read_series_csv
    import tomli_w
    sc = _pile_scene(tmp_path, steps=550)      # off the snapshots' schedule (250): the last frame too
    (tmp_path / "pile.toml").write_text(tomli_w.dumps(sc.to_dict(particle_file="pile.csv")))
    ranks = "2" if MPIRUN else "1"
    assert main(["run", str(tmp_path / "pile.toml"), "--on", "lammps", "--ranks", ranks, "--out",
                 str(tmp_path / "lmp"), "--quiet"]) == 0
    Simulation(sc).run(out=tmp_path / "nat")
    a, b = read_series_csv(tmp_path / "lmp" / "series.csv"), read_series_csv(tmp_path / "nat" / "series.csv")
    assert list(a) == list(b) and np.array_equal(a["step"], b["step"]) and np.array_equal(a["t"], b["t"])
    for c in ("E_trans", "E_rot", "E_el", "contacts", "max_overlap"):     # row 0: the same state
        assert a[c][0] == pytest.approx(b[c][0], rel=1e-12, abs=1e-15), c
    assert a["contacts"][0] == 18 and a["max_overlap"][0] == pytest.approx(0.01, rel=1e-9)
    assert a["E_trans"][-1] == pytest.approx(b["E_trans"][-1], rel=0.05)   # the pile springs apart alike
    assert sorted(p.name for p in (tmp_path / "lmp" / "snapshots").iterdir()) == \
        sorted(p.name for p in (tmp_path / "nat" / "snapshots").iterdir())
    opts = dict(kernel="gaussian", width=0.5, grid="z=0:3:13", t_to=0.0)
    r_l = coarse_grain([str(tmp_path / "lmp")], ["density", "stress"], **opts)
    r_n = coarse_grain([str(tmp_path / "nat")], ["density", "stress"], **opts)
    assert r_l.nframes == r_n.nframes == 1
    for f in ("density", "stress"):
        scale = np.max(np.abs(r_n.fields[f]))
        assert scale > 0 and np.max(np.abs(r_l.fields[f] - r_n.fields[f])) <= 1e-10 * scale, f
    assert main(["cg", str(tmp_path / "lmp"), "--width", "0.5", "--grid", "z=0:3:13", "--fields",
                 "density,stress", "--out", str(tmp_path / "cg.csv")]) == 0
    assert (tmp_path / "cg.csv").exists()


@pytest.mark.lammps
@needs_lmp
def test_run_on_lammps_failure_names_the_log_and_keeps_the_folder(tmp_path):
    """A LAMMPS run that fails (a sphere shot through the open top: 'Lost atoms') raises with the
    end of log.lammps; scene.toml and LAMMPS' folder stay; the CLI exits with 3."""
    from coupling.cli import main
    from dem.lammps import LammpsRunError, run_lammps
    sc = _pile_scene(tmp_path, v=[[0.0, 0.0, 400.0]] * 18, upper_z=3.0)
    with pytest.raises(LammpsRunError, match=r"(?s)LAMMPS failed \(exit status \d+.*end of log.lammps:.*Lost atoms"):
        run_lammps(sc, tmp_path / "out")
    assert (tmp_path / "out" / "scene.toml").exists() and (tmp_path / "out" / "lammps" / "log.lammps").exists()
    assert not (tmp_path / "out" / "series.csv").exists()
    import tomli_w
    (tmp_path / "shot.toml").write_text(tomli_w.dumps(sc.to_dict(particle_file="pile.csv")))
    assert main(["run", str(tmp_path / "shot.toml"), "--on", "lammps", "--out", str(tmp_path / "cli"),
                 "--quiet"]) == 3
    assert main(["run", str(tmp_path / "shot.toml"), "--ranks", "2", "--out", str(tmp_path / "n")]) == 2


@pytest.mark.lammps
@needs_lmp
def test_sphere_rolls_down_a_tilted_plane_region_on_both_back_ends(tmp_path):
    """A tilted plane (not axis-aligned: `region plane` + `fix wall/gran/region granular`) at
    θ = 0.3 with sliding friction μ = 0.5 > (2/7) tan θ: the sphere rolls without slipping down
    it at a = (5/7) g sin θ (a solid sphere, I = (2/5) m a²). LAMMPS and the native engine give the
    same acceleration within 0.5 %, and the native one the analytic one within 0.5 % (measured:
    0.211086 LAMMPS, 0.211077 native, analytic 0.211086; a frictionless slide, g sin θ = 0.2955,
    fails both). The settle scene's laws (its compiled engine variant)."""
    theta, g = 0.3, 1.0
    n = [math.sin(theta), 0.0, math.cos(theta)]
    settle = load_scene(SCENES / "settle_n10000.toml").to_dict()
    from conftest import write_particles
    k = settle["interactions"][1]["normal"]["stiffness"]
    d0 = g * math.cos(theta) / k                       # m = 1: the overlap that carries the normal load
    write_particles(tmp_path / "one.csv", [[(0.5 - d0) * c for c in n]])
    d = dict(settle, scene=dict(settle["scene"], name="incline"),
             domain=dict(settle["domain"], lower=[-3.0, -3.0, -5.0], upper=[5.0, 3.0, 3.0],
                         periodic=[False, True, False]),
             particles={"file": "one.csv", "species": "grain", "diameter": 1.0},
             walls=[{"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": n, "species": "floor"}],
             run=dict(settle["run"], steps=2500), output=dict(settle["output"], series_every=500, snapshots_every=500))
    sc = scene_from_dict(d, base_dir=tmp_path)
    out = lmp.export_lammps(sc, tmp_path / "run")
    text = Path(out["input"]).read_text()
    assert "region          wall0 plane 0.0 0.0 0.0 0.29552020666133955 0.0 0.955336489125606 side in" in text
    _run_lmp(tmp_path / "run", out["input"])
    frames = lmp.read_dump(out["dump"])
    tang = np.array([math.cos(theta), 0.0, -math.sin(theta)])

    def speed(v):
        return float(np.asarray(v) @ tang)

    acc_lmp = (speed([frames[5]["columns"][c][0] for c in ("vx", "vy", "vz")])
               - speed([frames[1]["columns"][c][0] for c in ("vx", "vy", "vz")])) / (2000 * sc.run.dt)
    sim = Simulation(sc)
    sim.run(steps=500)
    v1 = speed(sim.state.v[0])
    sim.run()
    acc_nat = (speed(sim.state.v[0]) - v1) / (2000 * sc.run.dt)
    print(f"incline: LAMMPS {acc_lmp:.6f}, native {acc_nat:.6f}, (5/7) g sin θ = {5 / 7 * g * math.sin(theta):.6f}")
    assert acc_lmp == pytest.approx(acc_nat, rel=5e-3)
    assert acc_nat == pytest.approx(5.0 / 7.0 * g * math.sin(theta), rel=5e-3)


@needs_lmp
def test_cosine_lid_squeezes_a_sphere_alike_on_both_back_ends(tmp_path):
    """A lid on the cosine z(t) = z0 + D (1 − cos ωt)/2 (a `region plane` moved by a variable in
    LAMMPS) comes down slowly onto a sphere on the floor, no gravity: at t = π/ω it stands at
    z0 + D = 1 − 2δ, and the sphere, squeezed between two walls of the same law, sits at
    z = 0.5 − δ with overlap δ on each side (quasi-static: ω ≪ the contact's frequency). LAMMPS and
    the native engine both put it there within 2 % of δ; a lid left in place (the cosine ignored)
    leaves the sphere at 0.5 and fails."""
    settle = load_scene(SCENES / "settle_n10000.toml").to_dict()
    from conftest import write_particles
    delta, gap = 0.002, 0.01
    om = 0.5
    write_particles(tmp_path / "one.csv", [[0.0, 0.0, 0.5]])
    lid = {"kind": "plane", "point": [0.0, 0.0, 1.0 + gap], "normal": [0.0, 0.0, -1.0], "species": "floor",
           "cosine": {"displacement": [0.0, 0.0, -(gap + 2 * delta)], "angular_frequency": om}}
    floor = {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}
    steps = int(round(math.pi / om / settle["run"]["dt"]))
    d = dict(settle, scene=dict(settle["scene"], name="cosine-lid"),
             domain=dict(settle["domain"], lower=[-3.0, -3.0, -1.0], upper=[3.0, 3.0, 2.0],
                         periodic=[True, True, False], gravity=[0.0, 0.0, 0.0]),
             particles={"file": "one.csv", "species": "grain", "diameter": 1.0},
             walls=[floor, lid], run=dict(settle["run"], steps=steps),
             output=dict(settle["output"], series_every=steps, snapshots_every=steps))
    sc = scene_from_dict(d, base_dir=tmp_path)
    out = lmp.export_lammps(sc, tmp_path / "run")
    assert "cos(" in Path(out["input"]).read_text()
    _run_lmp(tmp_path / "run", out["input"])
    z_lmp = lmp.read_dump(out["dump"])[-1]["columns"]["z"][0]
    sim = Simulation(sc).run()
    z_nat = sim.state.x[0, 2]
    print(f"cosine lid: (0.5 - z)/delta LAMMPS {(0.5 - z_lmp) / delta:.5f}, native {(0.5 - z_nat) / delta:.5f}")
    assert sim.wall_points()[1, 2] == pytest.approx(1.0 - 2 * delta, abs=1e-12)
    assert z_nat == pytest.approx(0.5 - delta, abs=0.02 * delta)
    assert z_lmp == pytest.approx(0.5 - delta, abs=0.02 * delta)
    assert abs(0.5 - (0.5 - delta)) > 0.02 * delta


def _fixed_run(tmp_path, x, v, species, fixed, steps, ranks=2, name="f", every=None, drop=None):
    """tests/test_fixed.py's scene (free 'grain' and fixed 'glued' spheres, m = 1, (r, t_c) law and
    a sliding spring) run by ``run_lammps``: (scene, series, last frame of the particle dump).
    ``drop``: a line of the exported input left out (the null checks)."""
    from test_fixed import fixed_scene
    from dem.io import read_series_csv
    sc = fixed_scene(tmp_path, x, v, species, fixed, steps=steps, name=f"{name}.csv")
    if every is not None:
        sc = _with_output(sc, series_every=every)
    ranks = ranks if MPIRUN else 1
    if drop is None:
        lmp.run_lammps(sc, tmp_path / name, ranks=ranks)
    else:
        work = tmp_path / name
        paths = lmp.export_lammps(sc, work, frames_every=steps)
        text = Path(paths["input"]).read_text()
        assert drop in text
        Path(paths["input"]).write_text("\n".join(ln for ln in text.splitlines() if drop not in ln) + "\n")
        _run_ranks(work, Path(paths["input"]).name, ranks)
        return sc, None, lmp.read_dump(paths["frames"])[-1]
    frames = lmp.read_dump(tmp_path / name / "lammps" / lmp.FRAMES_NAME)
    return sc, read_series_csv(tmp_path / name / "series.csv"), frames[-1]


def _dump_rows(frame, ids):
    c = frame["columns"]
    order = {int(i): k for k, i in enumerate(c["id"])}
    rows = [order[int(i)] for i in ids]
    pick = lambda *names: np.stack([np.asarray(c[n], dtype=float)[rows] for n in names], axis=1)   # noqa: E731
    return pick("x", "y", "z"), pick("vx", "vy", "vz"), pick("omegax", "omegay", "omegaz")


@pytest.mark.lammps
@needs_lmp
def test_ball_rebounds_off_a_fixed_sphere_on_lammps_as_natively(tmp_path):
    """A fixed sphere has infinite mass (tests/test_fixed.py): head-on, a ball rebounds off it at
    −r v0 (r = 0.9, the (r, t_c) law's m_eff being the ball's own mass). The export gives the fixed
    species `fix freeze` (LAMMPS' GRANULAR pair styles then take m_eff = the free particle's mass)
    and no integrator: on 2 ranks the rebound is −r v0 within 0.5 % (the native engine's measured
    −0.9036 at t_c/50, one step of damping: tests/test_fixed.py) and the fixed sphere has not moved
    by a bit. Null: the same input without `fix freeze` (m_eff = m/2, what LAMMPS does for plain
    particles; the sphere held by leaving it out of the integrator) rebounds at −0.93."""
    from test_fixed import R
    x, v0 = [[-0.6, 0.0, 0.0], [0.5, 0.0, 0.0]], 1.0
    sc, ser, fr = _fixed_run(tmp_path, x, [[v0, 0.0, 0.0], [0.0] * 3], ["grain", "glued"], True, steps=1200)
    text = (tmp_path / "f" / "lammps" / "in.fixed.lmp").read_text()
    assert "fix             gbfreeze gbfixed freeze" in text and "integ gbfree nve/sphere" in text
    xs, vs, _ = _dump_rows(fr, [1, 2])
    print(f"rebound off a fixed sphere, LAMMPS: {vs[0, 0] / v0:.5f} (-r = {-R})")
    assert vs[0, 0] / v0 == pytest.approx(-R, rel=0.005)
    assert np.array_equal(xs[1], [0.5, 0.0, 0.0]) and np.array_equal(vs[1], [0.0] * 3)
    assert ser["E_trans"][-1] == pytest.approx(0.5 * vs[0, 0] ** 2, rel=1e-12)    # the free ball's only
    _, _, fr0 = _fixed_run(tmp_path, x, [[v0, 0.0, 0.0], [0.0] * 3], ["grain", "glued"], True, steps=1200,
                           name="null", drop="gbfreeze")
    vnull = _dump_rows(fr0, [1])[1][0, 0] / v0
    print(f"null (no fix freeze, m_eff = m/2): {vnull:.5f}")
    assert abs(vnull + R) > 0.005 * R


@pytest.mark.lammps
@needs_lmp
def test_turning_and_translating_fixed_particles_follow_their_motion_on_lammps(tmp_path):
    """`fix move rotate` / `fix move linear`: a ring of 16 glued spheres turning at Ω about the z
    axis is on c + R(Ωt)(x0 − c) after 3000 steps, at v = Ω × (x − c) and ω = Ω, to 1e-12 (LAMMPS
    rotates x0 exactly, never accumulating); the glued overlaps are no contacts (fixed–fixed types
    excluded) and the free sphere far away keeps E_trans = 0 (energies of the free particles only,
    as natively). A translating fixed sphere is at x0 + u t. A fixed species that translates and
    turns at once is refused, naming the key."""
    from test_fixed import ring
    om = 0.7
    xr = ring(16, 2.0)
    x = np.vstack([xr, [[8.0, 8.0, 8.0]]])
    motion = {"angular_velocity": [0.0, 0.0, om], "rotation_center": [0.0, 0.0, 0.0]}
    sc, ser, fr = _fixed_run(tmp_path, x, np.zeros_like(x), ["glued"] * 16 + ["grain"], motion, steps=3000,
                             every=500)
    xs, vs, ws = _dump_rows(fr, range(1, 17))
    phi = om * 3000 * sc.run.dt
    rot = np.array([[math.cos(phi), -math.sin(phi), 0], [math.sin(phi), math.cos(phi), 0], [0, 0, 1]])
    assert np.max(np.abs(xs - xr @ rot.T)) < 1e-12
    assert np.max(np.abs(vs - np.cross([0.0, 0.0, om], xs))) < 1e-12
    assert np.max(np.abs(ws - [0.0, 0.0, om])) < 1e-15
    assert max(ser["contacts"]) == 0 and max(ser["E_trans"]) == 0.0 and max(ser["E_rot"]) == 0.0
    u = [0.3, -0.2, 0.1]
    sc, ser, fr = _fixed_run(tmp_path, [[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]], [[0.0] * 3] * 2, ["glued", "grain"],
                             {"velocity": u}, steps=1000, name="lin")
    xs, vs, _ = _dump_rows(fr, [1])
    assert np.max(np.abs(xs[0] - np.multiply(u, 1000 * sc.run.dt))) < 1e-12 and np.allclose(vs[0], u, rtol=1e-15)
    from test_fixed import fixed_scene
    both = fixed_scene(tmp_path, [[0.0] * 3, [5.0] * 3], [[0.0] * 3] * 2, ["glued", "grain"],
                       dict(motion, velocity=[0.1, 0.0, 0.0]), steps=10, name="both.csv")
    with pytest.raises(ValueError, match=r"species\[1\]\.fixed \('glued'\): velocity .* and angular_velocity"):
        lmp.export_lammps(both, tmp_path / "both")
    assert not (tmp_path / "both").exists()


def test_resume_of_a_lammps_run_folder_says_it_cannot_be(tmp_path):
    """A run folder of `run --on lammps` (scene.toml, lammps/, no checkpoint): --resume says why it
    cannot continue, not merely that a file is missing."""
    from dem.run import run_folder_scene
    (tmp_path / "lammps").mkdir()
    (tmp_path / "scene.toml").write_text("")
    with pytest.raises(FileNotFoundError, match="is a run on LAMMPS .* cannot be resumed; run it again with --force"):
        run_folder_scene(tmp_path)


# ------------------------------------------------------ reference scenes: native against --on lammps, 2 ranks
def _cooling_scene(steps, perm=None):
    """cooling_n2000 for `steps` steps, series every 500; ``perm``: the same positions with the
    velocities permuted among the particles (Σ v = 0 and Σ |v|² = N kept exactly): another
    realisation of the same gas, for the run's statistical error."""
    sc = _with_output(load_scene(SCENES / "cooling_n2000.toml"), steps=steps, series_every=500, snapshots_every=0)
    if perm is not None:
        st = sc.particles.copy()
        st.v[:] = st.v[np.random.default_rng(perm).permutation(st.n)]
        sc = dataclasses.replace(sc, particles=st)
    return sc


@pytest.mark.slow     # four native runs of 20000 steps and two LAMMPS runs, 12 s warm (make test-slow, CI)
@pytest.mark.lammps
@pytest.mark.mpi
@needs_lmp
def test_cooling_scene_native_against_lammps_on_2_ranks(tmp_path):
    """The cooling reference scene (N = 2000, r = 0.9; Haff's law), 20000 steps (E falls to 0.63 E0),
    `run --on lammps --ranks 2` against the native engine: the energy curves agree within 3σ at
    every row, σ(t) the statistical error of the run measured as the spread of E(t) over four
    native realisations of the same gas (the velocities permuted among the particles). The first
    rows agree to 1e-5 (not to round-off: LAMMPS damps with the half-step velocity, the native engine
    with the predicted one, docs/lammps.md "Time discretisation"). Null: the input with the classic
    export mistake, γ passed to gran/hooke unconverted (γ_n = γ, not γ/m_eff), misses by many σ."""
    from dem.io import read_series_csv
    steps = 20000
    sc = _cooling_scene(steps)
    lmp.run_lammps(sc, tmp_path / "lmp", ranks=2 if MPIRUN else 1)
    e_l = read_series_csv(tmp_path / "lmp" / "series.csv")["E_trans"]
    runs = [np.asarray(Simulation(_cooling_scene(steps, p)).run().series["E_trans"]) for p in (None, 1, 2, 3)]
    e_n = runs[0]
    sigma = np.std(np.stack(runs), axis=0, ddof=1)
    rows = np.arange(1, e_n.size)
    z = np.abs(e_l[rows] - e_n[rows]) / sigma[rows]
    print(f"cooling: E_trans(t_end) LAMMPS {e_l[-1]:.6g}, native {e_n[-1]:.6g} (E0 {e_n[0]:.6g}); "
          f"statistical sigma {sigma[-1]:.3g}; max |diff|/sigma {z.max():.2f}; row 1 rel diff "
          f"{abs(e_l[1] / e_n[1] - 1):.2e}")
    assert e_n[-1] < 0.7 * e_n[0]                       # it cooled
    assert abs(e_l[1] / e_n[1] - 1) < 1e-5
    assert np.all(z < 3.0), z
    # null: gamma_n = gamma (not gamma / m_eff = 2 gamma)
    paths = lmp.export_lammps(sc, tmp_path / "null")
    text = Path(paths["input"]).read_text()
    style = re.search(r"^pair_style\s+gran/hooke\s+(\S+) (\S+) (\S+) (\S+) (\S+) (\S+)$", text, re.M)
    kn, kt, gn, gt, mu, damp = style.groups()
    gamma = sc.interactions[0].normal.damping
    assert float(gn) == pytest.approx(gamma / 0.5, rel=1e-12)             # m_eff = m/2 = 0.5
    Path(paths["input"]).write_text(text.replace(style.group(0), f"pair_style      gran/hooke {kn} {kt} {gamma!r} "
                                                                 f"{gt} {mu} {damp}"))
    _run_ranks(tmp_path / "null", Path(paths["input"]).name, 2 if MPIRUN else 1)
    e_null = _series(Path(paths["series"]))[:, 2]
    z_null = np.abs(e_null[rows] - e_n[rows]) / sigma[rows]
    print(f"null (gamma unconverted): E_trans(t_end) {e_null[-1]:.6g}, max |diff|/sigma {z_null.max():.1f}")
    assert z_null.max() > 3.0


def _small_settle(tmp_path):
    """The settle reference scene cut to its lower half: the spheres released below z = 24 (about 4300 of
    10000, the same laws, floor, gravity, time step), in a box 24.5 high, 40000 steps (settled:
    E_kin per sphere below 1e-4 m g d)."""
    from conftest import write_particles
    sc = load_scene(SCENES / "settle_n10000.toml")
    x = sc.particles.x
    keep = x[:, 2] < 24.0
    write_particles(tmp_path / "half.csv", x[keep])
    d = sc.to_dict()
    d["domain"]["upper"] = [20.0, 20.0, 24.5]
    d["particles"] = {"file": "half.csv", "species": "grain", "diameter": 1.0}
    d["run"]["steps"] = 40000
    d["output"] = dict(d["output"], series_every=1000, snapshots_every=40000)
    return scene_from_dict(d, base_dir=tmp_path)


def _pile_numbers(folder, side=20.0, columns=10):
    """(bulk volume fraction, surface height) of a run folder's last snapshot: the surface height
    is the mean over columns × columns columns of the highest sphere top (as the peers' analyze.py
    cmd_settle), the volume fraction the spheres' exact volume inside the slab 2 < z < H − 2
    (2 diameters clear of the floor's layering and of the surface) over the slab's volume."""
    from dem.io.vtk import read_pvd, read_vtu
    snap = read_vtu(Path(folder) / read_pvd(Path(folder) / "particles.pvd")[-1][1])
    x, a = np.asarray(snap.points, dtype=float), np.asarray(snap.point_data["radius"], dtype=float)
    top = x[:, 2] + a
    cell = np.clip(np.floor(x[:, :2] / (side / columns)).astype(int), 0, columns - 1)
    h = float(np.mean([top[(cell[:, 0] == i) & (cell[:, 1] == j)].max()
                       for i in range(columns) for j in range(columns)]))
    z0, z1 = 2.0, h - 2.0
    lo, hi = np.clip(z0 - x[:, 2], -a, a), np.clip(z1 - x[:, 2], -a, a)
    vol = np.pi * (a * a * (hi - lo) - (hi ** 3 - lo ** 3) / 3.0)          # sphere ∩ slab
    return float(vol.sum() / (side * side * (z1 - z0))), h


@pytest.mark.slow     # about 2 min: 4300 spheres, 40000 steps on each back end (make test-slow, CI)
@pytest.mark.lammps
@pytest.mark.mpi
@needs_lmp
def test_settle_scene_native_against_lammps_on_2_ranks(tmp_path):
    """The settle reference scene's lower half (4300 frictional spheres falling onto the floor),
    `run --on lammps --ranks 2` against the native engine on 2 threads: the settled bulk volume
    fraction and the surface height agree within 1 % (issue #21; the whole scene with the peers'
    own LAMMPS input agrees within 0.4 %, docs/performance-history.md "Settled pile"). Null: a
    model without the friction (the frictionless limit, random close packing φ ≈ 0.64; Silbert et
    al., PRE 65 (2002) 031304) misses by far more than 1 %."""
    sc = _small_settle(tmp_path)
    assert sc.particles.n > 4000, sc.particles.n
    lmp.run_lammps(sc, tmp_path / "lmp", ranks=2 if MPIRUN else 1)
    sim = Simulation(sc, threads=2)
    sim.run(out=tmp_path / "nat")
    assert sim.series["E_trans"][-1] < 1e-4 * sc.particles.n         # settled: per sphere < 1e-4 m g d (m = g = d = 1)
    phi_l, h_l = _pile_numbers(tmp_path / "lmp")
    phi_n, h_n = _pile_numbers(tmp_path / "nat")
    print(f"settle (half): phi LAMMPS {phi_l:.4f}, native {phi_n:.4f} ({phi_n / phi_l - 1:+.2%}); surface "
          f"height LAMMPS {h_l:.4f}, native {h_n:.4f} ({h_n / h_l - 1:+.2%})")
    assert phi_n == pytest.approx(phi_l, rel=0.01)
    assert h_n == pytest.approx(h_l, rel=0.01)
    assert abs(0.64 / phi_l - 1) > 0.01
