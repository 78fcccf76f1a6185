"""DEM element tests in a homogeneously deformed periodic cell (dem.element, Simulation.deform_box).

Fast: the refusals (before anything runs). Slow (make test-slow): one 2D packing of 150 disks,
prepared once for the module (isotropic servo compression to p0 = 10), then each test from a
bit-identical copy of it (``dem.element.clone``)."""
import dataclasses
import logging
import math

import numpy as np
import pytest

from dem.element import ElementTest, clone, columns, driven_strain, load, measure, prepare, settled, settled_energy
from dem.io.checkpoint import read_checkpoint, write_checkpoint
from dem.scene import scene_from_dict
from dem.simulation import Simulation


# ---------------------------------------------------------------------- fast: refusals
@pytest.mark.parametrize("kw, words", [
    (dict(dim=4), "ElementTest.dim = 4: allowed an integer 2 … 3"),
    (dict(mode=6), "ElementTest.mode = 6: allowed an integer 0 … 5"),
    (dict(mode=1.0), "ElementTest.mode = 1.0"),
    (dict(count=True), "ElementTest.count = True"),
    (dict(rate=-1e-3), "ElementTest.rate = -0.001: allowed 1e-12 … 10"),
    (dict(strain=0.0), "ElementTest.strain = 0.0: allowed |strain| 1e-07 … 0.5"),
    (dict(strain="0.1"), "ElementTest.strain = '0.1'"),
    (dict(friction=math.nan), "ElementTest.friction = nan"),
    (dict(cycles=1.5), "ElementTest.cycles = 1.5: allowed 0.5 (monotonic) or a whole number"),
    (dict(phi_target=0.2), "ElementTest.phi_target = 0.2: allowed 0 (prepare to the pressure) or above phi_start"),
    (dict(row_every=105), "ElementTest.row_every = 105: allowed a multiple of chunk = 10"),
    (dict(chunk=20), "ElementTest.chunk = 20: the servo needs chunk · dt ≤ relax · t_c"),
    (dict(rate=0.01), "ElementTest.rate = 0.01: the strain per chunk"),
])
def test_bad_element_values_are_refused_with_key_value_and_range(kw, words):
    with pytest.raises(ValueError) as e:
        ElementTest(**kw)
    assert words in str(e.value)


def test_driven_strain_paths():
    """Monotonic: 0 → a, then held; cyclic: 0 → a → −a → 0 per cycle (path.mode_path's order)."""
    m = ElementTest(strain=0.01, rate=1e-3)
    assert [driven_strain(m, t) for t in (0.0, 5.0, 10.0, 50.0)] == pytest.approx([0.0, 0.005, 0.01, 0.01])
    c = ElementTest(strain=0.01, rate=1e-3, cycles=2)
    ts = (5.0, 10.0, 20.0, 30.0, 35.0, 40.0, 50.0, 80.0, 200.0)
    assert [driven_strain(c, t) for t in ts] == pytest.approx([0.005, 0.01, 0.0, -0.01, -0.005, 0.0, 0.01, 0.0, 0.0],
                                                              abs=1e-15)
    u = ElementTest(strain=-0.01, rate=1e-3)
    assert driven_strain(u, 5.0) == pytest.approx(-0.005)


def _gas_scene(tmp_path, periodic=True, walls=(), fixed=False, n=40, L=20.0):
    """A dilute periodic gas of disks (diameters 0.9, 1, 1.1: the element tests' compiled step loop) at
    rest on a grid (no contacts)."""
    k = int(math.ceil(math.sqrt(n)))
    pts = [((i % k + 0.5) * L / k, (i // k + 0.5) * L / k) for i in range(n)]
    (tmp_path / "gas.csv").write_text("id,x,y,diameter\n" + "".join(
        f"{i + 1},{float(x)!r},{float(y)!r},{0.9 + 0.2 * (i % 3) / 2}\n" for i, (x, y) in enumerate(pts)))
    law = {"normal": {"law": "linear", "restitution": 0.5, "contact_time": 0.05},
           "tangential": {"stiffness": 591.0, "damping": 0.0, "friction": 0.5}}
    sp = {"name": "grain", "density": 4.0 / math.pi}
    if fixed:
        sp["fixed"] = True
    d = {"scene": {"name": "gas", "dimension": 2, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0], "upper": [L, L], "gravity": [0.0, 0.0],
                    "periodic": list(periodic) if isinstance(periodic, list) else [periodic, periodic]},
         "species": [sp], "particles": {"file": "gas.csv", "species": "grain"},
         "walls": list(walls), "interactions": [dict(species=["grain", "grain"], **law)],
         "run": {"dt": 0.001, "steps": 10, "skin": 0.1}}
    return scene_from_dict(d, base_dir=tmp_path)


def _unbuilt(scene):
    """A Simulation object of the scene whose engine state is not built (deform_box validates
    before it touches any array: the refusals are checked without compiling a step loop)."""
    sim = Simulation.__new__(Simulation)
    sim.scene = scene
    sim._has_fixed = any(sp.fixed is not None for sp in scene.species)
    return sim


def test_deform_box_refuses_walls_open_axes_fixed_particles_and_bad_scales(tmp_path):
    wall = {"kind": "plane", "point": [0.0, 0.0], "normal": [0.0, 1.0], "species": "grain"}
    with pytest.raises(ValueError, match=r"not fully periodic \(periodic = \[False, False\], 0 walls\)"):
        _unbuilt(_gas_scene(tmp_path, periodic=False)).deform_box([1.0, 1.0])
    with pytest.raises(ValueError, match=r"not fully periodic \(periodic = \[True, False\], 1 walls\)"):
        _unbuilt(_gas_scene(tmp_path, periodic=[True, False], walls=[wall])).deform_box([1.0, 1.0])
    with pytest.raises(ValueError, match="has fixed particles"):
        _unbuilt(_gas_scene(tmp_path, fixed=True)).deform_box([1.0, 1.0])
    ok = _unbuilt(_gas_scene(tmp_path))
    for bad in ([1.0], [1.0, 3.0], [1.0, -1.0], [1.0, math.inf], "11", {"x": 1.0}, [None, 1.0]):
        with pytest.raises(ValueError, match="deform_box: scale = .*: need 2 finite factors, each 0.5 … 2"):
            ok.deform_box(bad)


# ---------------------------------------------------------------------- slow: physics
P0 = 10.0
BASE = ElementTest(count=150, strain=0.03, rate=1e-3, row_every=100, pressure=P0)


@pytest.fixture(scope="module")
def packing(tmp_path_factory):
    """150 disks, servo-compressed to σ_xx = σ_yy = p0 (within 1 %) and relaxed (E_kin < 1e-4 E_el)."""
    out = tmp_path_factory.mktemp("element")
    return prepare(BASE, out, progress=None), out


@pytest.mark.slow
def test_affine_remap_is_exact_and_the_list_shifts_follow_the_box(tmp_path):
    """A dilute gas at rest (no contacts): after deform_box(s) every position is exactly
    lo + (x − lo) s, the box's edges are s L, and every listed pair's shift is a whole multiple
    of the new edges (the images' separations n·L'); the particles then stay put (no velocity
    is added: peculiar velocities)."""
    sim = Simulation(_gas_scene(tmp_path, n=64, L=8 * 1.15))     # spacing 1.15: listed, not touching
    x0 = sim.state.x.copy()
    lo, L = sim.box
    s = np.array([1.07, 0.971])                       # the last column moves beyond the old x face
    Lnew = sim.deform_box(s)
    assert np.array_equal(Lnew, L[:2] * s) and np.array_equal(sim.box[1][:2], L[:2] * s)
    assert np.array_equal(sim.state.x[:, :2], lo[:2] + (x0[:, :2] - lo[:2]) * s)
    assert sim._shift.shape[0] > 0
    n = sim._shift[:, :2] / Lnew
    assert np.array_equal(n, np.round(n)) and np.any(n != 0)
    # every listed pair's minimum image is within the cutoff in the new box
    rows = np.repeat(np.arange(sim.state.n), np.diff(sim._ptr))
    r = sim.state.x[rows, :2] - sim.state.x[sim._nbr, :2] + sim._shift[:, :2]
    assert np.all(np.abs(r) <= 0.5 * Lnew + 1e-12)
    assert np.max(sim.state.x[:, 0]) > lo[0] + L[0]
    xw = sim.snapshot_arrays()[0]                     # VTK snapshots fold into the deformed box
    assert np.array_equal(xw[:, :2], sim.state.x[:, :2])
    x1 = sim.state.x[np.argsort(sim.state.ids)].copy()
    sim.advance(20)                                   # (the step-0 spatial sort reorders the arrays)
    assert np.array_equal(sim.state.x[np.argsort(sim.state.ids)], x1)


@pytest.mark.slow
def test_mode_2_keeps_the_volume_to_round_off_while_the_packing_shears(packing):
    """Mode 2 (γ to 3 %): ε_v = −ln(V/V0) stays 0 within 1e-12 (measured: 6e-15), the volume
    fraction is constant, τ grows to more than 5 % of p. Null: the same increments applied as linear
    factors (1 ∓ Δe) drift the volume by Σ Δe² = 3000 chunks · (5e-6)² = 7.5e-8, far outside 1e-12."""
    sim, out = packing
    t = dataclasses.replace(BASE, mode=2)
    c = load(t, clone(sim), out / "mode2", progress=None)
    assert np.max(np.abs(c["eps_v"])) < 1e-12
    assert c["gamma"][-1] == pytest.approx(0.03, rel=1e-9)
    assert np.ptp(c["phi"]) < 1e-12 * c["phi"][0]
    assert c["tau"][-1] > 0.05 * c["p"][-1]
    assert np.max(c["inertial"]) < 1e-3
    de = 0.5 * t.rate * t.chunk * t.dt
    nchunk = int(round(0.03 / t.rate / (t.chunk * t.dt)))
    null = -math.log((1.0 - de) ** nchunk * (1.0 + de) ** nchunk)
    assert abs(null) > 1e-8


@pytest.mark.slow
def test_mode_4_keeps_p_within_one_percent(packing):
    """Mode 4 (γ to 3 %, p servo at p0): p within 1 % of p0 after the first 5 % of the strain
    (measured: 0.15 %), while τ grows. Null: mode 2 from the same packing (the same shear, no p
    servo) leaves the 1 % band (p drops by 5.8 %)."""
    sim, out = packing
    c = load(dataclasses.replace(BASE, mode=4), clone(sim), out / "mode4", progress=None)
    after = c["gamma"] > 0.05 * 0.03
    dev = np.abs(c["p"][after] / P0 - 1.0)
    assert np.max(dev) < 0.01
    assert c["tau"][-1] > 0.1 * P0
    assert np.max(c["inertial"]) < 1e-3
    null = load(dataclasses.replace(BASE, mode=2), clone(sim), out / "mode4null", progress=None)
    assert np.max(np.abs(null["p"][after] / P0 - 1.0)) > 0.03


@pytest.mark.slow
def test_mode_3_holds_the_side_stress(packing):
    """Mode 3 (e1 to 3 %, lateral servo at p0): σ2 within 1 % of p0 after the first 5 % (0.52 %
    measured), σ1 grows. Null: mode 1 (lateral strain fixed) lets σ2 grow to 24.4 (+144 %)."""
    sim, out = packing
    c = load(dataclasses.replace(BASE, mode=3), clone(sim), out / "mode3", progress=None)
    after = c["e1"] > 0.05 * 0.03
    assert np.max(np.abs(c["sigma2"][after] / P0 - 1.0)) < 0.01
    assert c["sigma1"][-1] > 1.2 * P0
    null = load(dataclasses.replace(BASE, mode=1), clone(sim), out / "mode3null", progress=None)
    assert null["sigma2"][-1] > 1.5 * P0


@pytest.mark.slow
def test_isotropic_and_uniaxial_probes_give_the_same_bulk_modulus(packing):
    """K from mode 0 (Δε_v = 2e-4 loading, then held 2 time units) and K from a uni-axial probe
    (mode 1, Δe1 = 2e-4 = Δε_v; K = Δp/Δε_v combines the axial and the lateral stress) agree
    within 3 % (measured: 699.7 and 697.8, 0.3 %). Null: the uni-axial probe's axial stress alone,
    the constrained modulus M = Δσ1/Δe1 = K + G (917), is 30 % off. An unloading step (mode 0,
    −2e-4) gives 655 (−6 %): the packing still creeps at rest, Δp ≈ +0.005 over the hold, the
    same drift in all three probes; it cancels between the two loading probes, not in unloading
    (the central difference of loading and unloading gives 677)."""
    sim, out = packing
    probe = dataclasses.replace(BASE, strain=2e-4, hold=2.0)
    iso = load(dataclasses.replace(probe, mode=0), clone(sim), out / "K0", progress=None)
    uni = load(dataclasses.replace(probe, mode=1), clone(sim), out / "K1", progress=None)
    K0 = (iso["p"][-1] - iso["p"][0]) / iso["eps_v"][-1]
    K1 = (uni["p"][-1] - uni["p"][0]) / uni["eps_v"][-1]
    M = (uni["sigma1"][-1] - uni["sigma1"][0]) / uni["e1"][-1]
    assert iso["eps_v"][-1] == pytest.approx(2e-4, rel=1e-9) and uni["eps_v"][-1] == pytest.approx(2e-4, rel=1e-9)
    assert K1 == pytest.approx(K0, rel=0.03)
    assert abs(M / K0 - 1.0) > 0.2
    assert 100.0 < K0 < BASE.stiffness()      # softer than one contact (non-affine), not a gas


@pytest.mark.slow
def test_a_resumed_deforming_run_continues_bit_identically(packing, tmp_path):
    """The box is part of the state: a checkpoint written mid-way through a deforming run (mode 2
    increments), read back from HDF5 and continued, gives the same bits as the uninterrupted run.
    Null: the same checkpoint without its ``box_length`` (the scene's box) does not."""
    sim, _ = packing
    a = clone(sim)
    s = np.exp(-np.array([-5e-6, 5e-6]))
    for _ in range(30):
        a.deform_box(s)
        a.advance(10)
    write_checkpoint(tmp_path / "c.h5", *a.checkpoint_arrays())
    arrays, attrs = read_checkpoint(tmp_path / "c.h5")
    assert "box_length" in arrays
    b = Simulation(a.scene, _state=dict(arrays=arrays, attrs=attrs))
    nob = dict(arrays)
    del nob["box_length"]
    c = Simulation(a.scene, _state=dict(arrays=nob, attrs=attrs))
    for sim_ in (a, b, c):
        for _ in range(30):
            sim_.deform_box(s)
            sim_.advance(10)
    for k in ("x", "v", "omega"):
        assert np.array_equal(getattr(a.state, k), getattr(b.state, k)), k
    assert np.array_equal(a.box[1], b.box[1])
    assert not np.array_equal(a.state.x, c.state.x)


@pytest.mark.slow
def test_curves_csv_is_read_by_calibrate_and_a_fast_test_warns(packing, caplog):
    """curves.csv starts with mode, step, eps_v, gamma, p, tau and coupling.calibrate reads it; a
    test at I > 1e-3 warns (quasi-static check)."""
    from coupling.calibrate.data import read_curves
    sim, out = packing
    t = dataclasses.replace(BASE, mode=2, strain=0.002, rate=0.02, servo_cap=1.0, chunk=2, row_every=20)
    with caplog.at_level(logging.WARNING, logger="dem.element"):
        c = load(t, clone(sim), out / "fast", progress=None)
    assert np.max(c["inertial"]) > 1e-3
    assert any("not quasi-static" in r.getMessage() for r in caplog.records)
    header = (out / "fast" / "curves.csv").read_text().splitlines()[0].split(",")
    assert header == columns(2) and header[:6] == ["mode", "step", "eps_v", "gamma", "p", "tau"]
    data = read_curves(out / "fast" / "curves.csv")
    assert len(data.curves) == 1 and data.curves[0].mode == 2 and not data.dropped
    assert np.array_equal(data.curves[0].gamma, c["gamma"]) and np.array_equal(data.curves[0].p, c["p"])
    m = measure(sim, 2)
    assert np.trace(m["fabric"]) == pytest.approx(m["coordination"])


@pytest.mark.slow
def test_cyclic_isobaric_returns_gamma_and_holds_p(packing):
    """Mode 4, two cycles of γ 0 → 0.5 % → −0.5 % → 0: γ ends at 0 (1e-12), p within 1 % of p0
    throughout after the first 5 % of the first quarter cycle (measured 0.03 %), τ takes both signs;
    the volumetric strain left after the cycles is the ratcheting (reported, 1.5e-4 measured)."""
    sim, out = packing
    t = dataclasses.replace(BASE, mode=4, strain=0.005, cycles=2)
    c = load(t, clone(sim), out / "cyclic", progress=None)
    assert abs(c["gamma"][-1]) < 1e-12 and np.max(c["gamma"]) == pytest.approx(0.005, rel=1e-9)
    after = c["t"] > 0.05 * 0.005 / t.rate
    assert np.max(np.abs(c["p"][after] / P0 - 1.0)) < 0.01
    assert np.max(c["tau"]) > 0.05 * P0 and np.min(c["tau"]) < -0.05 * P0


@pytest.mark.slow
def test_prepare_to_a_volume_fraction(tmp_path):
    """phi_target = 0.84 (above jamming for these disks): strain-controlled isotropic compression
    lands on φ = 0.84 (to 1e-12) and relaxes to E_kin < 1e-4 E_el; the packing then carries a
    pressure (34-40 measured, anisotropic: the strain-controlled compression jams unevenly)."""
    t = dataclasses.replace(BASE, phi_target=0.84)
    sim = prepare(t, tmp_path, progress=None)
    m = measure(sim, 2)
    assert m["phi"] == pytest.approx(0.84, abs=1e-12)
    assert m["E_kin"] < 1e-4 * m["E_el"]
    assert np.all(np.diag(m["sigma"]) > P0)


@pytest.mark.slow
def test_the_spin_of_a_particle_that_touches_nothing_is_not_counted_by_the_settle_test(tmp_path):
    """Three disks: two touching (distance 0.995 < 1), one alone, all spinning (ω_z = 2, 3, 40).
    free_spin is ½ I ω² of the lone one only (I = ½ m a², m = ρ π a², a = ½); settled_energy is
    E_kin less it. Null: E_kin itself counts all three spins. settled(): E_kin below the limit, or
    the energy without the lone spin below a tenth of it."""
    (tmp_path / "three.csv").write_text("id,x,y,vx,vy,wz,diameter\n1,5.0,5.0,0,0,2.0,1.0\n"
                                        "2,5.995,5.0,0,0,3.0,1.0\n3,12.0,12.0,0,0,40.0,1.0\n")
    law = {"normal": {"law": "linear", "restitution": 0.5, "contact_time": 0.05},
           "tangential": {"stiffness": 591.0, "damping": 0.0, "friction": 0.5}}
    d = {"scene": {"name": "three", "dimension": 2, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0], "upper": [20.0, 20.0], "gravity": [0.0, 0.0], "periodic": [True, True]},
         "species": [{"name": "grain", "density": 4.0 / math.pi}], "particles": {"file": "three.csv", "species": "grain"},
         "interactions": [dict(species=["grain", "grain"], **law)], "run": {"dt": 0.001, "steps": 10, "skin": 0.1}}
    sim = Simulation(scene_from_dict(d, base_dir=tmp_path))
    m = measure(sim, 2)
    inertia = 0.5 * (4.0 / math.pi * math.pi * 0.25) * 0.25          # ½ m a², m = 1
    assert m["E_spin_free"] == pytest.approx(0.5 * inertia * 40.0 ** 2, rel=1e-12)
    assert m["E_kin"] == pytest.approx(0.5 * inertia * (2.0 ** 2 + 3.0 ** 2 + 40.0 ** 2), rel=1e-12)
    rest = 0.5 * inertia * (2.0 ** 2 + 3.0 ** 2)
    assert settled_energy(m) == pytest.approx(rest, rel=1e-12)
    # the limit ratio · E_el against E_kin (first branch) and against ten times the rest (second)
    for limit, want in ((1.01 * m["E_kin"], True), (10.1 * rest, True), (9.9 * rest, False), (5.0 * rest, False)):
        assert settled(dict(m, E_el=limit / 1e-4), 1e-4) is want, limit


@pytest.mark.slow
def test_a_cell_whose_rattler_spins_for_ever_still_settles(tmp_path):
    """1000 disks at p0 = 10 (the 1000-disk periodic_quick cell's mode-4 packing, seed 2749604155):
    on the AMD EPYC guest of 2026-12-25 one particle that touches nothing kept its spin, E_rot/E_el
    = 1.787e-4 from t = 120 on while E_trans/E_el fell below 1e-7, so with E_kin counting the spin
    the preparation ran to prep_max_time (2000, 305 s) and the test was left out of the calibration.
    With the test's second branch (the energy without that spin below a tenth of the limit,
    dem.element.settled) it settles (before t = 40 there). Another CPU
    rounds to another packing, which may have no such rattler; the test then checks only that the
    preparation settles, as it should."""
    t = ElementTest(count=1000, mode=4, pressure=P0, rate=1e-3, row_every=200, strain=0.1, seed=2749604155,
                    prep_max_time=400.0)
    sim = prepare(t, tmp_path, progress=None)
    m = measure(sim, 2)
    assert settled(m, 1e-4)
    assert np.all(np.abs(np.diag(m["sigma"]) / P0 - 1.0) < 0.01)
    assert sim.time < 400.0


@pytest.fixture(scope="module")
def packing3d(tmp_path_factory):
    """128 spheres, servo-compressed to p0 = 10 (the 3D step loop's own compile: about a minute cold)."""
    out = tmp_path_factory.mktemp("element3d")
    t = ElementTest(dim=3, count=128, strain=0.01, rate=1e-3, row_every=100)
    return t, prepare(t, out, progress=None), out


@pytest.mark.slow
def test_3d_modes_2_and_4(packing3d):
    """3D (path.py's conventions: ε_v = e1 + 2 e2, γ = e1 − e2, p = (σ1 + 2σ2)/3, τ = (σ1 − σ2)/2;
    e2 the mean of x and y): mode 2 keeps ε_v within 1e-12 (4e-14 measured) while τ grows; mode 4
    keeps p within 1 % of p0 (0.08 % measured)."""
    t, sim, out = packing3d
    c2 = load(dataclasses.replace(t, mode=2), clone(sim), out / "m2", progress=None)
    assert np.max(np.abs(c2["eps_v"])) < 1e-12 and c2["gamma"][-1] == pytest.approx(0.01, rel=1e-9)
    assert c2["eps_v"] == pytest.approx(c2["e1"] + 2.0 * c2["e2"], abs=1e-15)
    assert c2["p"] == pytest.approx((c2["sigma_xx"] + c2["sigma_yy"] + c2["sigma_zz"]) / 3.0, rel=1e-12)
    assert c2["tau"][-1] > 0.05 * c2["p"][-1]
    c4 = load(dataclasses.replace(t, mode=4), clone(sim), out / "m4", progress=None)
    after = c4["gamma"] > 0.05 * 0.01
    assert np.max(np.abs(c4["p"][after] / t.pressure - 1.0)) < 0.01
    assert np.max(c4["inertial"]) < 1e-3


@pytest.mark.slow
def test_the_demo_runs(tmp_path, capsys):
    """demos/element_test.py --quick: both curves in one curves.csv (two blocks for calibrate) and
    the PNG (200 disks: about 15 s warm)."""
    import importlib.util
    from pathlib import Path
    from coupling.calibrate.data import read_curves
    path = Path(__file__).resolve().parent.parent / "demos" / "element_test.py"
    spec = importlib.util.spec_from_file_location("demo_element_test", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    curves = mod.main(["--quick", "--out", str(tmp_path / "demo")])
    assert (tmp_path / "demo" / "element_test.png").stat().st_size > 10_000
    assert [c.mode for c in read_curves(tmp_path / "demo" / "curves.csv").curves] == [2, 4]
    assert np.max(np.abs(curves[2]["eps_v"])) < 1e-12
    assert "mode 4: p within" in capsys.readouterr().out
