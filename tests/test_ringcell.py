"""The 2D ring shear cell (coupling.ringcell, docs/ringcell.md) and the 2D polar grids of the
coarse-graining it uses.

One small cell is run once for the file (R_i = 5 d, R_o = 12 d, 316 polydisperse frictional
disks, ν = 0.78, Ω R_i = 0.3 d/T) to the steady-state criterion and sampled for 80 T; every check
reads that run. Its laws (2D, linear (r, t_c), sliding friction) are those of the fuzz tests' 2D
gas, so the step loop's compiled kernel is shared."""
import math

import numpy as np
import pytest

from coupling.cg import coarse_grain, frame_from_arrays
from coupling.cli import main
from coupling.ringcell import (RingSetup, angle_between, demo_ring_cell, fit_decay, major_angle, pack_annulus,
                               run_ring)

SMALL = dict(setup=dict(r_inner=5.0, r_outer=12.0, omega=0.06, nu=0.78), t_max=300.0, window=40.0,
             t_sample=80.0, sample_interval=0.5)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    out = tmp_path_factory.mktemp("ring")
    return out, demo_ring_cell(out, size=SMALL)


@pytest.mark.slow      # the cell's DEM run: a 2D kernel of its own, about 80 s cold (make test-slow, CI)
def test_steady_state_is_reached(cell):
    """The criterion (torque on the inner ring and kinetic energy: the means of the last two
    windows of 40 T within 5 %) holds before t_max."""
    _, res = cell
    assert res["steady"] and res["t_steady"] < SMALL["t_max"]


@pytest.mark.slow      # the cell's DEM run: a 2D kernel of its own, about 80 s cold (make test-slow, CI)
def test_torque_balance_r2_sigma_constant_and_equal_to_the_ring_torque(cell):
    """Steady azimuthal momentum balance of the coarse-grained stress, (1/r²) ∂(r² σ_φr)/∂r = 0
    (Luding, "From particle systems to continuum theory", the 2D ring cell's stress-equilibrium
    slide; Lätzel, Luding & Herrmann, Granular Matter 2 (2000) 123), and the value of r² σ_φr:
    the torque M the disks exert on the inner ring, summed over the contact forces on its fixed
    disks with the lever to each contact point, is −2π r² σ_φr (compression-positive stress).
    Two independent measurements: the CG of all contacts in the gap, and the contacts on the
    ring alone. In the bulk (2 d from the rings' surfaces, where the Gaussian of width d is
    whole) r² σ_φr varies by 3.1 % (measured; asserted < 8 %) and its mean is −M/(2π) to 1.6 %
    (asserted 10 %: the torque's standard error over the 160 samples is 5 %). Null: σ_φr
    itself (no r²) varies by 49 % over the same radii and fails the same check."""
    _, res = cell
    prof = res["profiles"]
    r, q, want = prof.torque_balance(margin=2.0)
    assert len(r) >= 5
    spread = (q.max() - q.min()) / abs(q.mean())
    assert spread < 0.08, spread
    assert q.mean() / want == pytest.approx(1.0, abs=0.10)
    sig = q / r ** 2
    assert (sig.max() - sig.min()) / abs(sig.mean()) > 0.08
    assert want > 0 and prof.torque < 0                          # the disks brake the ring


@pytest.mark.slow      # the cell's DEM run: a 2D kernel of its own, about 80 s cold (make test-slow, CI)
def test_angular_velocity_decays_exponentially_from_the_inner_ring(cell):
    """Shear localises at the inner ring: ω(r)/Ω = A exp(−(r − r_a)/λ) fits the CG profile with an
    rms residual below 0.01 (measured 0.0013) and λ = 1.8 d (measured), between 1 and 10 mean
    diameters (Lätzel et al. 2000: a band a few diameters wide). Null: a linear (Couette) profile
    ω/Ω = (r_b − r)/(r_b − r_a) over the same radii fits with an rms of 0.039 and fails."""
    _, res = cell
    prof = res["profiles"]
    lam, A, rms = prof.decay_length()
    assert 1.0 <= lam <= 10.0 and rms < 0.01, (lam, rms)
    ra, rb = prof.setup.gap_bounds
    lam0, _, rms0 = fit_decay(prof.r, (rb - prof.r) / (rb - ra), prof.setup)
    assert not (1.0 <= lam0 <= 10.0 and rms0 < 0.01), (lam0, rms0)


@pytest.mark.slow      # the cell's DEM run: a 2D kernel of its own, about 80 s cold (make test-slow, CI)
def test_outputs_profiles_csv_pngs_and_run_folder(cell):
    """profiles.csv has the columns with units in its header, finite values in the bulk, and
    μ = τ/p and I = |γ̇| d/√(p/ρ_p) consistent with its own columns; the PNGs and the run folder
    (PVD for ParaView) are written."""
    out, res = cell
    lines = (out / "profiles.csv").read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    assert any("units" in ln for ln in head)
    data = [ln for ln in lines if not ln.startswith("#")]
    cols = data[0].split(",")
    for c in ("r", "omega", "nu", "p", "tau_rphi", "mu", "shear_rate", "I", "spin"):
        assert c in cols
    a = np.array([[float(v) for v in ln.split(",")] for ln in data[1:]])
    col = {c: a[:, k] for k, c in enumerate(cols)}
    prof = res["profiles"]
    assert np.allclose(col["mu"], col["tau"] / col["p"], rtol=1e-6)
    assert np.allclose(col["I"], np.abs(col["shear_rate"]) / np.sqrt(col["p"] / prof.setup.density), rtol=1e-6)
    assert np.all(np.isfinite(a)) and 0.7 < col["nu"].max() < 0.86
    for k in ("png", "constitutive_png", "snapshot_png"):
        assert res[k].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "run" / "particles.pvd").exists() and (out / "run" / "series.csv").exists()


@pytest.mark.slow      # reads the cell's DEM run (make test-slow, CI)
def test_fabric_alignment_and_eigen_rotation_of_the_steady_shear(cell):
    """The lecture's relations beyond μ(I): in the sheared zone (the first 4 d from the inner ring)
    the strain rate's compressive axis is at 45° from e_r (simple shear, v_r = 0: kinematics,
    within 3°); the stress's major axis is within 10° of it (measured 2–3°: nearly coaxial) and the
    fabric's in the same, compressive, quadrant (measured 61–67°: 16–22° ahead of the strain rate,
    the quick demo's cell 47–55°), more than 45° from the tensile axis (−45°, the null, which is 90°
    off); the fabric is anisotropic (F_D/(tr F/2) > 0.02); ω* = ω − W_rφ is
    in the CSV and smaller than the vorticity where the shear is (the disks turn with the flow)."""
    out, res = cell
    prof = res["profiles"]
    ra = prof.setup.gap_bounds[0]
    x = (prof.r - ra) / prof.setup.diameter
    m = (x >= 2 * prof.width) & (x <= 4.0)
    assert m.sum() >= 3
    print("stress", np.round(prof.angle_stress[m], 1), "fabric", np.round(prof.angle_fabric[m], 1), "-D",
          np.round(prof.angle_strain[m], 1))
    assert np.all(angle_between(prof.angle_strain[m], 45.0) < 3.0)
    assert np.all(angle_between(prof.angle_stress[m], prof.angle_strain[m]) < 10.0)
    for a in (prof.angle_stress, prof.angle_fabric):
        assert np.all(angle_between(a[m], -45.0) > 45.0)          # the compressive quadrant, not the tensile axis
    assert np.all(prof.fabric_dev[m] / (0.5 * prof.fabric_trace[m]) > 0.02)
    assert np.all(np.abs(prof.eigen_rotation[m]) < np.abs(prof.half_vorticity[m]))
    head = [ln for ln in (out / "profiles.csv").read_text().splitlines() if not ln.startswith("#")][0].split(",")
    for c in ("eigen_rotation", "fabric_trace", "fabric_dev", "angle_stress", "angle_fabric", "angle_strain"):
        assert c in head


def test_major_angle_of_rotated_tensors():
    """major_angle: the axis of the larger eigenvalue of diag(2, 1) turned by θ is θ (mod 180, in
    (−90, 90]); angle_between is the axis difference modulo 180."""
    th = np.radians(np.array([-80.0, -45.0, 0.0, 30.0, 45.0, 89.0]))
    c, s = np.cos(th), np.sin(th)
    t_rr, t_pp, t_rp = 2 * c * c + s * s, 2 * s * s + c * c, (2 - 1) * c * s
    assert np.allclose(major_angle(t_rr, t_pp, t_rp), np.degrees(th), atol=1e-12)
    assert major_angle(1.0, 2.0, 0.0) == pytest.approx(90.0)
    assert np.allclose(angle_between([10.0, 89.0, -89.0], [170.0, -89.0, 89.0]), [20.0, 2.0, 2.0])


def test_polar_grid_of_a_2d_rigid_rotation():
    """2D polar grid (r only, the angle averaged): disks in rigid rotation v = Ω e_z × x.
    ∫ ρ 2πr dr = Σ m (panel quadrature of the profile, 1e-3); the particles' spin Ω (1e-9), and
    v_φ/r = Ω up to the kernel's radial average of r_i (3 %) where the disks are; the fitted velocity gradient has L_φr = ∂v_φ/∂r = Ω and L_rφ = −v_φ/r
    = −Ω, so the shear rate r ∂(v_φ/r)/∂r = L_φr + L_rφ = 0 (1e-9). Null: a 3D grid axis z in a
    2D simulation is refused."""
    rng = np.random.default_rng(3)
    n = 400
    rr = np.sqrt(rng.uniform(9.0, 100.0, n))
    ph = rng.uniform(0, 2 * math.pi, n)
    x = np.c_[rr * np.cos(ph), rr * np.sin(ph)]
    om = 0.3
    v = om * np.c_[-x[:, 1], x[:, 0]]
    fr = frame_from_arrays(x, [-12.0, -12.0], [12.0, 12.0], [False, False], radius=0.2, mass=1.0, v=v,
                           omega=np.c_[np.zeros((n, 2)), np.full(n, om)], dimension=2)
    res = coarse_grain([fr], ["density", "velocity", "velocity_gradient", "eigen_rotation"], width=0.5,
                       grid="r=0.5:13:126")
    r = res.coords["r"]
    rho = res.fields["density"]
    from scipy.integrate import trapezoid
    assert trapezoid(rho * 2 * math.pi * r, r) == pytest.approx(n, rel=1e-3)
    inside = (r > 4.5) & (r < 9.5)
    # V = Σ m v φ/Σ m φ averages Ω r_i over the kernel: v_φ/r = Ω to O(w²/r) (measured 2 %)
    assert np.allclose(res.fields["velocity"][inside, 1] / r[inside], om, rtol=0.03)
    assert np.allclose(res.fields["eigen_rotation"][inside, 2], om, rtol=1e-9)
    L = res.fields["velocity_gradient"][inside]
    assert np.allclose(L[:, 1, 0], om, rtol=1e-6) and np.allclose(L[:, 0, 1], -om, rtol=1e-6)
    assert np.max(np.abs(L[:, 1, 0] + L[:, 0, 1])) < 1e-9
    with pytest.raises(ValueError, match="2D simulation's polar grid has the axis r only"):
        coarse_grain([fr], ["density"], width=0.5, grid="r=0.5:13:26,z=0:1:3")


@pytest.mark.parametrize("kw, msg", [
    (dict(r_inner=1.0), "RingSetup.r_inner = 1.0: allowed 2 ≤ r_inner ≤ 1000"),
    (dict(r_inner=8.0, r_outer=10.0), "RingSetup.r_outer = 10.0: allowed r_inner + 4 = 12"),
    (dict(nu=0.9), "RingSetup.nu = 0.9: allowed 0.05 ≤ nu ≤ 0.86"),
    (dict(omega=0.0), "RingSetup.omega = 0"),
    (dict(polydispersity=0.7), "RingSetup.polydispersity = 0.7: allowed 0 ≤ polydispersity ≤ 0.5"),
    (dict(friction=-0.1), "RingSetup.friction = -0.1"),
    (dict(restitution=0.0), "RingSetup.restitution = 0.0"),
])
def test_bad_setup_is_refused_with_key_value_and_range(kw, msg):
    with pytest.raises(ValueError) as e:
        RingSetup(**kw)
    assert msg in str(e.value)


@pytest.mark.parametrize("kw, msg", [
    (dict(window=0.0), "window = 0.0: allowed window > 0"),
    (dict(t_sample=-1.0), "t_sample = -1.0: allowed t_sample > 0"),
    (dict(sample_interval=50.0, window=10.0), "sample_interval = 50.0: allowed ≤ window = 10.0"),
])
def test_bad_run_parameters_are_refused_before_anything_runs(tmp_path, kw, msg):
    with pytest.raises(ValueError) as e:
        run_ring(RingSetup(), tmp_path, **kw)
    assert msg in str(e.value) and not any(tmp_path.iterdir())


def test_too_dense_a_packing_is_refused():
    """ν = 0.86 (above 2D random close packing, ≈ 0.84) cannot be packed without overlaps: the
    message names the key and says what to do."""
    with pytest.raises(ValueError, match="RingSetup.nu = 0.86: no packing without overlaps"):
        pack_annulus(RingSetup(r_inner=3.0, r_outer=7.0, nu=0.86), max_iter=300)


def test_cli_demo_ring_cell_refuses_a_file_as_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["demo", "ring-cell", "--quick", "--out", str(f)]) == 2
    assert "is an existing file" in capsys.readouterr().err


@pytest.mark.slow      # the cell's DEM run: a 2D kernel of its own, about 80 s cold (make test-slow, CI)
def test_scene_with_rolling_resistance_and_glued_rings(tmp_path):
    """The scene the pipeline builds (no run): rolling resistance only when μ_r > 0; the rings'
    disks touch their neighbours (spacing 2πR/n ≤ d, so no free disk passes) and are fixed
    particles, the inner ones turning at Ω about the origin; the loader's own dt checks apply."""
    from dem import SceneError, scene_from_dict
    from coupling.ringcell import ring_scene, write_ring_particles
    s = RingSetup(r_inner=4.0, r_outer=9.0, nu=0.75, rolling_friction=0.1)
    write_ring_particles(s, tmp_path / "p.csv")
    d = ring_scene(s, "p.csv", 1.0)
    assert all("rolling" in it and it["rolling"]["friction"] == 0.1 for it in d["interactions"])
    assert "rolling" not in ring_scene(RingSetup(), "p.csv", 1.0)["interactions"][0]
    sc = scene_from_dict(d, base_dir=tmp_path)
    assert d["species"][1]["fixed"] == {"angular_velocity": s.omega, "rotation_center": [0.0, 0.0]}
    for R in (s.Ri, s.Ro):
        ring = s.ring(R)
        gap = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1)
        assert np.all(gap <= s.diameter + 1e-12) and np.allclose(np.hypot(*ring.T), R)
    assert sc.dimension == 2
    with pytest.raises(SceneError, match="run.dt = 0.01 is too large"):
        scene_from_dict(ring_scene(RingSetup(r_inner=4.0, r_outer=9.0, nu=0.75, dt_per_tc=10), "p.csv", 1.0),
                        base_dir=tmp_path)
