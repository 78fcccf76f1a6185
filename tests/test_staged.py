"""The staged SIMD pair loop (dem/_kernels/staged.py) against the one-pair-at-a-time force.

A periodic lattice, half of it compressed (every neighbour pair touches: the branch-free dense
staging) and half of it loose (listed but apart pairs), with random velocities and spins; the
forces the step kernel computes at the start of a run (``Simulation._a`` = f/m, no gravity, no
walls) must equal the per-particle sums of ``Simulation.contacts()``, which evaluates each pair on
its own with ``soft._pair_force``. Three variants of the loop: one species and one size (no radii
or masses staged), one species of two sizes, and two species with their own parameters (a table
entry staged per pair); with and without the sliding spring (four of the six combinations, to
keep the compile time of the suite down).
"""
import numpy as np
import pytest

from dem import Simulation, scene_from_dict

from conftest import RHO_UNIT_MASS, write_particles

SPRING = {"stiffness": 3e4, "damping": 20.0, "friction": 0.4}


def lattice(rng, nx=12, ny=8, nz=8, tight=0.995, loose=1.06):
    gaps = np.where(np.arange(nx) < nx // 2, tight, loose)
    xs = np.concatenate([[0.0], np.cumsum(gaps)[:-1]])
    L = np.array([gaps.sum(), ny * tight, nz * tight])
    g = np.stack(np.meshgrid(xs, np.arange(ny) * tight, np.arange(nz) * tight, indexing="ij"), -1)
    x = g.reshape(-1, 3) + 0.2 + rng.uniform(-1e-3, 1e-3, size=(nx * ny * nz, 3))
    return x, L


def scene(tmp_path, variant, friction):
    rng = np.random.default_rng(11)
    x, L = lattice(rng)
    n = len(x)
    v = rng.normal(scale=0.3, size=(n, 3))
    w = rng.normal(scale=2.0, size=(n, 3))
    diam = np.ones(n) if variant == "mono" else rng.choice([0.998, 1.0], size=n)
    species = None
    names = ["grain"]
    if variant == "table":
        species = ["grain" if k % 3 else "glass" for k in range(n)]
        names = ["grain", "glass"]
    write_particles(tmp_path / "p.csv", x, v, w, diameter=diam, species=species)
    inter = []
    for a, (s1, s2) in enumerate([(p, q) for i, p in enumerate(names) for q in names[i:]]):
        it = {"species": [s1, s2], "normal": {"law": "linear", "stiffness": 1e5 * (1 + a), "damping": 10.0 + a}}
        if friction:
            it["tangential"] = dict(SPRING, stiffness=SPRING["stiffness"] * (1 + a), friction=0.4 + 0.1 * a)
        inter.append(it)
    d = {
        "scene": {"name": "staged", "dimension": 3, "engine": "soft", "seed": 3},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": list(L), "periodic": [True] * 3, "gravity": [0.0] * 3},
        "species": [{"name": s, "density": RHO_UNIT_MASS} for s in names],
        "particles": {"file": "p.csv", "species": "grain"},
        "interactions": inter,
        "run": {"dt": 2e-4, "steps": 10, "skin": 0.1},
        "output": {"series_every": 10, "snapshots_every": 0, "checkpoint_every": 0},
    }
    return scene_from_dict(d, base_dir=tmp_path)


@pytest.mark.parametrize("variant, friction", [("mono", False), ("mono", True), ("two-sizes", False),
                                               ("table", True)],
                         ids=["mono-frictionless", "mono-sliding", "two-sizes-frictionless", "table-sliding"])
def test_staged_forces_equal_one_pair_forces(tmp_path, variant, friction):
    sim = Simulation(scene(tmp_path, variant, friction))
    assert (sim._mono is not None) == (variant == "mono")
    assert (sim._pp_step.shape[0] == 1) == (variant != "table")
    c = sim.contacts()
    assert np.all(c["kind"] == 0)
    n = sim.state.n
    touching = len(c["ij"])
    listed = sim._nbr.shape[0]
    assert 2 * n < touching < listed                                  # dense half, loose half
    f = np.zeros((n, 3))
    # the kernel's order: pairs in increasing list order, +F on i and −F on j
    idx = np.stack([c["ij"][:, 0], c["ij"][:, 1]], 1).ravel()
    contrib = np.stack([c["force"], -c["force"]], 1).reshape(-1, 3)
    np.add.at(f, idx, contrib)
    fk = sim._a * sim.state.mass[:, None]
    scale = np.abs(f).max()
    assert scale > 0.0
    assert np.abs(fk - f).max() <= 1e-13 * scale
    if friction:
        assert np.abs(sim._alpha).max() > 0.0                        # the springs turn the grains
