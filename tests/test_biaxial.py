"""The walled bi-axial box (dem.biaxial): the lecture's element test with plane walls."""
import numpy as np
import pytest

from dem.biaxial import BiaxialBox, prepare, load

pytestmark = pytest.mark.slow        # a 2D run with servo walls: its own compile (about a minute cold)


def virial(sim):
    """σ (compression positive) of the packing from its contacts: (1/A) [Σ_pairs f ⊗ (x_i − x_j) +
    Σ_walls f ⊗ (x_i − x_c)], A = H W (the box). In static equilibrium it equals the stress the
    walls carry (Σ_i x_i ⊗ F_i = 0), an independent measurement of the same tensor."""
    c = sim.contacts()
    g = sim.wall_points()
    A = (g[3, 1] - g[1, 1]) * (g[2, 0] - g[0, 0])
    f, b = c["force"][:, :2], c["branch"][:, :2]
    full = np.einsum("ci,cj->ij", f, b) / A
    pair = c["kind"] == 0
    only_pairs = np.einsum("ci,cj->ij", f[pair], b[pair]) / A
    return full, only_pairs


def test_biaxial_box_holds_its_side_stress_and_its_walls_carry_the_packings_stress(tmp_path):
    """64 disks, prepared isotropically at p0 = 10 by servo walls, then the top wall compresses by
    the lecture's cosine (ε = 2 %) with the side wall servo-held at σ_xx = p0 over the current
    height (servo span): (1) σ_xx stays within 2.5 % of p0 over the whole loading and within 1 %
    on average (the servo lags a moving target by v/G: 2 % measured at the fastest point of this
    loading, period 600, relax 5 t_c; a stiffer servo, relax 2 t_c, made the box blow up); (2) the stress the
    walls carry equals the contact virial of the packing within 1.5 % at the end (static
    equilibrium; the null — the virial of the pair contacts only, which misses the wall contacts'
    lever arms — is 5 % or more off); (3) the loading is quasi-static, I < 1e-3; (4) the packing
    shears: τ grows to at least 5 % of p, its largest value in the second half of the loading
    (64 disks slip in events: τ is not monotonic)."""
    box = BiaxialBox(count=64, strain=0.02, period=600.0, row_every=1000)
    sim = prepare(box, tmp_path)
    c = load(box, sim, tmp_path)
    dev = c["sigma_xx"][1:] / box.pressure - 1.0
    assert np.max(np.abs(dev)) < 0.025 and abs(np.mean(dev)) < 0.01
    full, pairs = virial(sim)
    assert full[1, 1] == pytest.approx(c["sigma_zz"][-1], rel=0.015)
    assert full[0, 0] == pytest.approx(c["sigma_xx"][-1], rel=0.015)
    assert abs(pairs[1, 1] / c["sigma_zz"][-1] - 1.0) > 0.05
    assert np.max(c["inertial"]) < 1e-3
    assert c["tau"][-1] > 0.05 * c["p"][-1] and np.argmax(c["tau"]) > 0.5 * len(c["tau"])
    assert (tmp_path / "curves.csv").read_text().splitlines()[0].startswith("mode,step,eps_v,gamma,p,tau")
