"""coupling.exchange: particles ↔ continuum fields on a dolfinx mesh (docs/exchange.md).

The round trip continuum state → particles → coarse-grained fields → mesh is checked against
the statistics of the sampling itself (derived in docs/exchange.md, "Round trip"):

* ν̂(z) = (V_p/A) Σ_i φ(z − z_i). With the stratified counts (E N_k = λ_k, Var N_k = p_k(1 − p_k))
  and positions in bin k distributed as ν there, E ν̂ = (φ ∗ ν)(z) and
  Var ν̂ = (V_p/A)² Σ_k [λ_k Var_k φ + p_k(1 − p_k)(E_k φ)²].
* Given the positions, velocities are independent normals: with w_i = φ_i/Σ_j φ_j,
  E[û] = Σ w_i u(z_i), Var û = Σ w_i² T(z_i);
  E[T̂] = Σ w_i T_i − Σ w_i² T_i + (1/D) Σ w_i |u_i − Σ_j w_j u_j|², Var T̂ ≈ (2/D) Σ w_i² T_i².

Each field must lie within 4σ of its expectation at every DOF (33 correlated points) and the mean
squared z-score must be of order one; a sampler that ignored ν, u or T fails by tens of σ.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.fem

# the FE side through the public continuum.fields (FEniCSx is part of the stack: without it these
# tests fail, not skip)
from continuum import fields  # noqa: E402
from coupling import exchange as ex  # noqa: E402
from coupling.cg import kernel_value  # noqa: E402
from conftest import run_mpi  # noqa: E402

RHO = 6.0 / math.pi
H, LX, W = 16.0, 14.0, 1.0
K = 2 * math.pi / H


def profile_nu(z):
    return 0.12 * (1 + 0.4 * np.cos(K * z))


def profile_u(z):
    return 0.5 * np.sin(K * z)


def profile_T(z):
    return 0.2 * (1 + 0.3 * np.cos(K * z))


def function(V, vals, name=None):
    return fields.function(V, vals, name=name)


@pytest.fixture(scope="module")
def state():
    m = fields.create_mesh([0.0], [H], [32])
    V = fields.scalar_space(m, "P1")
    z = fields.dof_coordinates(V)[:, 0]
    return m, V, z, function(V, profile_nu(z)), function(V, profile_u(z)), function(V, profile_T(z))


@pytest.fixture(scope="module")
def round_trip(state):
    m, V, z, nu, ux, T = state
    start = ex.particles_from_continuum(nu, {"x": ux}, T, [0, 0, 0], [LX, LX, H], [True] * 3,
                                        diameter=1.0, seed=20261212, axes="z")
    frame = ex.frame_from_start(start, RHO)
    F = ex.cg_to_functions(frame, V, fields=("nu", "u_x", "T"), width=W, axes="z")
    return start, F


def phi(dz):
    dz = dz - H * np.round(dz / H)
    return kernel_value("gaussian", 1, W, np.abs(dz))


def test_error_norms_against_integrals():
    """f = 1 + x, g = 1 on [0, 2]: L2 = (∫ x² dx)^½ = √(8/3), max = 2; in the region [1, 2]:
    L2 = √(7/3), L2_rel = √(7/3); on DG0 the max is the last midpoint's."""
    m = fields.create_mesh([0.0], [2.0], [20])
    for kind, mx in (("P1", 2.0), ("DG0", 1.95)):
        V = fields.scalar_space(m, kind)
        x = fields.dof_coordinates(V)[:, 0]
        f, g = function(V, 1 + x), function(V, np.ones_like(x))
        n = ex.error_norms(f, g)
        l2 = math.sqrt(8 / 3) if kind == "P1" else math.sqrt(np.sum(0.1 * (np.arange(20) * 0.1 + 0.05) ** 2))
        assert n["L2"] == pytest.approx(l2, rel=1e-12)
        assert n["max"] == pytest.approx(mx, rel=1e-12) and n["max_rel"] == pytest.approx(mx, rel=1e-12)
        if kind == "P1":
            nb = ex.error_norms(f, g, region={0: (1.0, 2.0)})
            assert nb["L2"] == pytest.approx(math.sqrt(7 / 3), rel=1e-12)
            assert nb["L2_rel"] == pytest.approx(math.sqrt(7 / 3), rel=1e-12)


@pytest.mark.parametrize("kind", ["P1", "DG0"])
def test_particle_fields_on_dofs_conserve_mass(kind):
    """A random gas in a periodic box: ∫ ν̂ dz over the mesh = N V_p / A (the kernel integrates to
    one; P1 integrates by the trapezoid rule, DG0 by the midpoint rule; for the Gaussian cut at
    c = 3w both sums are exact but for the jump J = φ(c) at the cut: |error| ≤ h J per particle,
    h = w/8 here), and the momentum ∫ ρ̂ V̂ dz = Σ m v_x / A to the same bound."""
    rng = np.random.default_rng(3)
    n = 400
    x = rng.random((n, 3)) * [LX, LX, H]
    v = rng.standard_normal((n, 3))
    from coupling.cg import frame_from_arrays
    fr = frame_from_arrays(x, [0, 0, 0], [LX, LX, H], [True] * 3, radius=0.5, mass=1.0, v=v)
    m = fields.create_mesh([0.0], [H], [128])
    V = fields.scalar_space(m, kind)
    F = ex.cg_to_functions(fr, V, fields=("nu", "rho", "u_x"), width=W, axes="z")
    vp = math.pi / 6
    bound = (H / 128) * kernel_value("gaussian", 1, W, np.array([3 * W * (1 - 1e-12)]))[0]
    assert bound < 6e-4
    total = fields.integrate(F["nu"], m) if kind == "DG0" else _trapezoid_periodic(F["nu"], V)
    assert abs(total - n * vp / LX ** 2) <= bound * n * vp / LX ** 2
    j = _trapezoid_periodic(F["rho"], V, weight=F["u_x"]) if kind == "P1" else fields.integrate(F["rho"] * F["u_x"], m)
    assert abs(j - v[:, 0].sum() / LX ** 2) <= bound * np.abs(v[:, 0]).sum() / LX ** 2


def _trapezoid_periodic(f, V, weight=None):
    """Σ h f_i over the nodes of a periodic profile (the node at H is the node at 0)."""
    z = fields.dof_coordinates(V)[:, 0]
    vals = fields.values(f) if weight is None else fields.values(f) * fields.values(weight)
    keep = z < H - 1e-12
    return float(np.sum(vals[keep]) * (H / 128))


def test_round_trip_counts(state, round_trip):
    start, F = round_trip
    lam = start.expected_counts.ravel()
    assert start.n == pytest.approx(lam.sum(), abs=4 * math.sqrt(np.sum((lam % 1) * (1 - lam % 1))) + 1)
    assert lam.sum() == pytest.approx(0.12 * LX * LX * H / (math.pi / 6), rel=1e-6)
    # no overlaps: the particles can start a hard-sphere run
    from scipy.spatial import cKDTree
    L = np.array([LX, LX, H])
    tree = cKDTree(np.mod(start.x, L), boxsize=L)
    assert len(tree.query_pairs(1.0 - 1e-12)) == 0


def test_round_trip_nu_within_sampling_error(state, round_trip):
    m, V, z, nu, ux, T = state
    start, F = round_trip
    vp, A = math.pi / 6, LX * LX
    edges = start.bin_edges["z"]
    lam = start.expected_counts.ravel()
    p = lam - np.floor(lam)
    zq = np.linspace(0.0, H, 16001)[:-1] + H / 32000          # fine midpoint quadrature
    nq = profile_nu(zq)
    mean = np.zeros_like(z)
    var = np.zeros_like(z)
    for i, zp in enumerate(z):
        ph = phi(zp - zq)
        mean[i] = np.sum(nq * ph) * (H / 16000)                       # (φ ∗ ν)(z)
        for k in range(len(edges) - 1):
            s = (zq >= edges[k]) & (zq < edges[k + 1])
            wk = nq[s] / nq[s].sum()
            e1 = np.sum(wk * ph[s])
            e2 = np.sum(wk * ph[s] ** 2)
            var[i] += lam[k] * (e2 - e1 ** 2) + p[k] * (1 - p[k]) * e1 ** 2
    sigma = vp / A * np.sqrt(var)
    zs = (fields.values(F["nu"]) - mean) / sigma
    assert np.max(np.abs(zs)) < 4.0, zs
    assert 0.1 < np.mean(zs ** 2) < 3.0
    # a sampler ignoring ν (uniform at the mean) would be off by ≫ 4σ where ν deviates most
    assert np.max(np.abs(0.12 * np.ones_like(z) * 1.0 - mean) / sigma) > 10


def test_round_trip_velocity_and_temperature_within_sampling_error(state, round_trip):
    m, V, z, nu, ux, T = state
    start, F = round_trip
    zi = start.x[:, 2]
    ui = ex.sample_at_particles(ux, start.x, axes="z")
    Ti = ex.sample_at_particles(T, start.x, axes="z")
    # the P1 interpolation error of 0.5 sin(kz) at h = 0.5: ≤ h²/8 · max|u''| = h²/8 · 0.5 k²
    np.testing.assert_allclose(ui, profile_u(zi), rtol=0, atol=0.5 ** 2 / 8 * 0.5 * K ** 2 * (1 + 1e-9))
    zs_u, zs_T = [], []
    for i, zp in enumerate(z):
        w = phi(zp - zi)
        w = w / w.sum()
        ubar = np.sum(w * ui)
        su = math.sqrt(np.sum(w ** 2 * Ti))
        Tm = np.sum(w * Ti) - np.sum(w ** 2 * Ti) + np.sum(w * (ui - ubar) ** 2) / 3
        sT = math.sqrt(2 / 3 * np.sum(w ** 2 * Ti ** 2))
        zs_u.append((fields.values(F["u_x"])[i] - ubar) / su)
        zs_T.append((fields.values(F["T"])[i] - Tm) / sT)
    zs_u, zs_T = np.array(zs_u), np.array(zs_T)
    assert np.max(np.abs(zs_u)) < 4.0, zs_u
    assert np.max(np.abs(zs_T)) < 4.0, zs_T
    assert 0.1 < np.mean(zs_u ** 2) < 3.0 and 0.1 < np.mean(zs_T ** 2) < 3.0
    # and the fields do follow the continuum: relative L2 errors at the level of 1/√(N per kernel)
    n_kernel = start.n * (2 * math.sqrt(math.pi) * W) / H       # particles within the kernel's "width"
    assert ex.error_norms(F["u_x"], ux)["L2_rel"] < 4 * math.sqrt(0.2 / 0.125) / math.sqrt(n_kernel)
    assert ex.error_norms(F["T"], T)["L2_rel"] < 4 * math.sqrt(2 / 3) / math.sqrt(n_kernel)


def test_start_is_deterministic_and_runs_as_event_scene(state, round_trip, tmp_path):
    """Same seed → same particles; the CSV is a valid scene particle file for the event engine."""
    m, V, z, nu, ux, T = state
    start, _ = round_trip
    again = ex.particles_from_continuum(nu, {"x": ux}, T, [0, 0, 0], [LX, LX, H], [True] * 3,
                                        diameter=1.0, seed=20261212, axes="z")
    assert np.array_equal(start.x, again.x) and np.array_equal(start.v, again.v)
    start.write_csv(tmp_path / "start.csv")
    from dem import scene_from_dict
    sc = scene_from_dict({
        "scene": {"name": "from-continuum", "dimension": 3, "engine": "event", "seed": 1},
        "domain": {"lower": [0, 0, 0], "upper": [LX, LX, H], "periodic": [True] * 3, "gravity": [0, 0, 0]},
        "species": [{"name": "grain", "density": RHO}],
        "particles": {"file": "start.csv", "species": "grain"},
        "interactions": [{"species": ["grain", "grain"], "event": {"restitution": 1.0}}],
        "run": {"duration": 0.1}, "output": {"series_interval": 0.1}}, base_dir=tmp_path)
    np.testing.assert_allclose(sc.particles.x, start.x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(sc.particles.v, start.v, rtol=0, atol=1e-15)


def test_bad_inputs_are_refused(state):
    m, V, z, nu, ux, T = state
    with pytest.raises(ValueError, match=r"nu .*allowed 0.0 ≤ nu ≤ 0.3"):
        ex.particles_from_continuum(function(V, 0.5 + 0 * z), None, T, [0, 0, 0], [LX, LX, H],
                                    [True] * 3, axes="z")
    with pytest.raises(ValueError, match=r"T .*allowed 0.0 ≤ T"):
        ex.particles_from_continuum(nu, None, function(V, -1 + 0 * z), [0, 0, 0], [LX, LX, H],
                                    [True] * 3, axes="z")
    with pytest.raises(ValueError, match="axes"):
        ex.mesh_axes(m, "xy")
    with pytest.raises(ValueError, match="field 'p' unknown"):
        ex.cg_at_points(None, np.zeros((1, 1)), "z", fields=("p",), width=1.0)


def test_wall_velocity_from_continuum(state):
    """u_x(z) = 0.5 sin(kz) sampled at walls z = 4 (u = 0.5) and z = 12 (u = −0.5); the normal
    part is dropped."""
    m, V, z, nu, ux, T = state
    walls = [{"kind": "plane", "point": [0.0, 0.0, 4.0], "normal": [0.0, 0.0, 1.0], "species": "wall"},
             {"kind": "plane", "point": [0.0, 0.0, 12.0], "normal": [0.0, 0.0, -1.0], "species": "wall"}]
    out = ex.drive_walls({"walls": walls}, {"x": ux, "z": ux}, axes="z")
    np.testing.assert_allclose(out["walls"][0]["velocity"], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out["walls"][1]["velocity"], [-0.5, 0.0, 0.0], atol=1e-12)
    assert "velocity" not in walls[0]


MPI_SCRIPT = r"""
import numpy as np
from mpi4py import MPI
from continuum import fields
m = fields.create_mesh([0.0, 0.0], [1.0, 1.0], [9, 7], comm=MPI.COMM_WORLD)
V = fields.scalar_space(m, "P1")
xy = fields.dof_coordinates(V)
f = fields.function(V, 1 + 2 * xy[:, 0] - 3 * xy[:, 1])
rng = np.random.default_rng(MPI.COMM_WORLD.rank)
mine = rng.random((5 + MPI.COMM_WORLD.rank, 2)) * 1.2 - 0.1     # some outside the unit square
vals = fields.eval_at_points(f, mine)[:, 0]
inside = np.all((mine >= 0) & (mine <= 1), axis=1)
exact = 1 + 2 * mine[:, 0] - 3 * mine[:, 1]
assert np.all(np.isnan(vals[~inside]))
assert np.allclose(vals[inside], exact[inside], atol=1e-12)
rep = fields.eval_at_points(f, np.array([[0.5, 0.5], [0.0, 1.0]]), replicated=True)[:, 0]
assert np.allclose(rep, [0.5, -2.0], atol=1e-12)
from coupling import exchange as ex
start = sampled_start()
line = f"ok {MPI.COMM_WORLD.size} {start.n} {float(np.sum(start.x * [1, 2, 3]) + np.sum(start.v))!r}"
lines = MPI.COMM_WORLD.gather(line, root=0)     # one writer: the ranks' own prints can interleave
if MPI.COMM_WORLD.rank == 0:
    print("\n".join(lines), flush=True)
"""

SAMPLED_START = r"""
import numpy as np
from mpi4py import MPI


def sampled_start():
    from continuum import fields
    from coupling import exchange as ex
    m = fields.create_mesh([0.0], [8.0], [24], comm=MPI.COMM_WORLD)
    V = fields.scalar_space(m, "P1")
    z = fields.dof_coordinates(V)[:, 0]
    fs = []
    for vals in (0.1 + 0.02 * z / 8, 0.3 * (z / 8 - 0.5), 0.1 + 0.05 * z / 8):
        fs.append(fields.function(V, vals))
    return ex.particles_from_continuum(fs[0], {"x": fs[1]}, fs[2], [0, 0, 0], [6.0, 6.0, 8.0],
                                       [True, True, False], seed=7, axes="z")
"""


@pytest.mark.mpi
def test_point_evaluation_under_mpi(tmp_path):
    """Each of 2 ranks evaluates its own points (some outside the mesh: NaN) and gets exact
    values of a P1 function that is linear (exactly representable); a particle start drawn on
    2 ranks is the serial one, bit for bit (walls in z: centres ≥ d/2 from them)."""
    script = tmp_path / "eval_mpi.py"
    script.write_text(SAMPLED_START + MPI_SCRIPT)
    ns = {}
    exec(SAMPLED_START, ns)
    serial = ns["sampled_start"]()
    assert serial.x[:, 2].min() >= 0.5 and serial.x[:, 2].max() <= 7.5
    key = f"ok 2 {serial.n} {float(np.sum(serial.x * [1, 2, 3]) + np.sum(serial.v))!r}"
    r = run_mpi(script, 2, timeout=300)
    assert r.stdout.count(key) == 2, (key, r.stdout)
