"""The anisotropic law as a FEniCSx material (continuum.constitutive.fem) against the material point.

Source of the law: Magnanimo & Luding, Granular Matter 13 (2011) 225 (the incremental form in the
bi-axial box's eigen-system, continuum/constitutive/law.py). The homogeneous plane-strain bi-axial
specimen (rollers at the bottom and left, the top displacement-controlled, a constant side pressure
on the right) has a uniform strain and stress, exactly representable by P1 or P2 displacements:
its quadrature-point states must equal the material-point driver (continuum/constitutive/path.py,
mode 3: e1 driven, σ2 held) along the same path to round-off. Tolerance 1e-8 relative (to the
largest magnitude of each quantity over the path); null models — a wrong tangent under the same
Newton budget, the law without anisotropy (A0 = A_max = 0) — must miss it.
"""
import numpy as np
import pytest

from continuum.constitutive import fem, law, path

P = law.Params(B=100.0, G=40.0, A0=5.0, A_max=30.0, beta_A=20.0, s_max=0.4)
P_SIDE = 1.0
AMP, STEPS = 0.01, 5          # one cycle e1: 0 → a → −a → 0, 4·STEPS = 20 increments
TOL = 1e-8


def reference(params, cycles=1):
    """The material-point driver along mode 3 from the isotropic state p = p_side, A = A0."""
    return path.run_path(params, 2, 3, AMP, STEPS, cycles=cycles, p0=P_SIDE)


def mismatch(h, curve):
    """Largest difference, over the path and over every quadrature point, of p, τ, A and the lateral
    strain e2 from the material point's, each relative to that quantity's largest magnitude over
    the path."""
    n = len(h["eps_zz"])
    ref = {"p": curve.p[:n], "tau": curve.tau[:n], "A": curve.A[:n],
           "e2": 0.5 * (curve.eps_v[:n] - curve.gamma[:n])}
    out = {}
    for k in ("p", "tau", "A"):
        lo, hi = np.array(h[f"{k}_range"]).T
        out[k] = max(np.max(np.abs(lo - ref[k])), np.max(np.abs(hi - ref[k]))) / np.max(np.abs(ref[k]))
    out["e2"] = np.max(np.abs(np.array(h["eps_xx"]) - ref["e2"])) / np.max(np.abs(ref["e2"]))
    return out


@pytest.fixture(scope="module")
def cyclic():
    sp = fem.BiaxialSpecimen(P, p_side=P_SIDE, n=2)
    curve = reference(P)
    sp.load_path(path.mode_path(3, AMP, STEPS, 2, cycles=1, side=P_SIDE))
    return sp, curve


def test_homogeneous_specimen_equals_material_point(cyclic):
    """Loading, reversal into extension and back (20 increments, 2×2 P1): every quadrature point's
    p, τ, A and the lateral strain equal the material point to 1e-8; with the consistent tangent
    (and the predictor, which starts a reversal on the new sign of dγ) every increment converges
    in one Newton step: the law is linear in the increment for a fixed sign."""
    sp, curve = cyclic
    h = sp.history
    assert len(h["eps_zz"]) == len(curve.p) == 4 * STEPS + 1
    err = mismatch(h, curve)
    assert max(err.values()) < TOL, err
    assert np.ptp(curve.tau) > 0.5 and np.ptp(curve.A) > 20.0      # a path that exercises the law
    assert h["newton"][1:] == [1] * (4 * STEPS), h["newton"]


def test_null_wrong_tangent_fails_the_same_comparison(cyclic):
    """With one Newton step per increment the consistent tangent still meets 1e-8 on the monotonic
    part (the law is linear there); the isotropic elastic tangent (A = 0, S = 1) misses by far."""
    seg = path.mode_path(3, AMP, STEPS, 2, side=P_SIDE)
    curve = reference(P, cycles=0)
    good = fem.BiaxialSpecimen(P, p_side=P_SIDE, n=2, newton_steps=1).load_path(seg)
    bad = fem.BiaxialSpecimen(P, p_side=P_SIDE, n=2, newton_steps=1, tangent="elastic").load_path(seg)
    assert max(mismatch(good, curve).values()) < TOL
    assert max(mismatch(bad, curve).values()) > 1e3 * TOL


def test_null_no_anisotropy_fails_the_same_comparison(cyclic):
    """The specimen without anisotropy (A0 = A_max = 0) against the A ≠ 0 material point misses."""
    sp, curve = cyclic
    iso = fem.BiaxialSpecimen(P.replace(A0=0.0, A_max=0.0), p_side=P_SIDE, n=2)
    h = iso.load_path(path.mode_path(3, AMP, STEPS, 2, cycles=1, side=P_SIDE))
    err = mismatch(h, curve)
    assert err["A"] == pytest.approx(1.0) and err["p"] > 1e3 * TOL and err["e2"] > 1e3 * TOL


def test_p2_homogeneous_equals_material_point():
    """P2 displacement on a 1×1 mesh, the monotonic half: the same 1e-8."""
    seg = path.mode_path(3, AMP, STEPS, 2, side=P_SIDE)
    h = fem.BiaxialSpecimen(P, p_side=P_SIDE, n=1, degree=2).load_path(seg)
    assert max(mismatch(h, reference(P, cycles=0)).values()) < TOL


def test_update_is_hooke_in_any_orientation(monkeypatch):
    """A = 0 from an isotropic stress (s = 0, so S = 1): the update is isotropic linear elasticity
    σ' = σ + λ tr(Δε) 1 + 2μ Δε with λ + μ = 2B, μ = 2G (law.py's conventions), for increments of
    any orientation, to 1e-12; and the tangent is its stiffness. Null: the law applied in the
    specimen's axes without the increment's frame (θ = 0) keeps σ_xy and fails."""
    rng = np.random.default_rng(3)
    p0 = law.Params(B=100.0, G=40.0, s_max=0.4)
    n = 50
    sig = np.tile([2.0, 2.0, 0.0], (n, 1))
    de = 1e-3 * rng.standard_normal((n, 3))
    mu, lam = 2.0 * p0.G, 2.0 * p0.B - 2.0 * p0.G
    tr = de[:, 0] + de[:, 1]
    hooke = sig + np.c_[lam * tr + 2 * mu * de[:, 0], lam * tr + 2 * mu * de[:, 1], 2 * mu * de[:, 2]]
    new, A, C, _ = fem.update(sig, np.zeros(n), de, p0)
    assert np.max(np.abs(new - hooke)) < 1e-12 * np.max(np.abs(hooke))
    stiff = np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, 2 * mu]])
    assert np.max(np.abs(C - stiff)) < 1e-10 * (lam + 2 * mu)
    monkeypatch.setattr(fem, "_frame", lambda d: (np.zeros(len(d)), np.ones(len(d))))
    new0, _, _, _ = fem.update(sig, np.zeros(n), de, p0)
    assert np.max(np.abs(new0 - hooke)) > 1e-3 * np.max(np.abs(hooke))


def test_consistent_tangent_is_the_derivative_of_the_update():
    """Coaxial increments (Δε_xy = 0) of either sign of dγ, with A ≠ 0 and s ≠ 0: the update is
    affine in the increment for a fixed sign, and C equals its finite-difference derivative
    (normal components) to 1e-7."""
    sig = np.array([[1.0, 1.5, 0.0], [1.0, 1.5, 0.0]])
    A = np.array([8.0, 8.0])
    de = np.array([[-2e-3, 3e-3, 0.0], [2e-3, -3e-3, 0.0]])        # dγ > 0, dγ < 0
    new, _, C, sign = fem.update(sig, A, de, P)
    assert list(sign) == [1.0, -1.0]
    h = 1e-7
    for j in (0, 1):
        dp = de.copy()
        dp[:, j] += h
        fd = (fem.update(sig, A, dp, P)[0] - new) / h
        assert np.allclose(fd[:, :2], C[:, :2, j], rtol=1e-6, atol=1e-7 * P.B)


def test_bad_input_is_refused_before_compute():
    """One-line errors naming the key, the value (a plain number, also for NumPy scalars) and the
    allowed range."""
    with pytest.raises(ValueError, match=r"p_side = -1\.0 outside the allowed range \(0, inf\)"):
        fem.BiaxialSpecimen(P, p_side=np.float64(-1.0))
    with pytest.raises(ValueError, match=r"height = 0\.0 outside the allowed range \(0, inf\)"):
        fem.BiaxialSpecimen(P, p_side=1.0, height=0.0)
    with pytest.raises(ValueError, match="n = 0 outside the allowed range 1 … 64"):
        fem.BiaxialSpecimen(P, p_side=1.0, n=0)
    with pytest.raises(ValueError, match="degree = 3: allowed 1 or 2"):
        fem.BiaxialSpecimen(P, p_side=1.0, degree=3)
    with pytest.raises(ValueError, match="tangent = 'secant': allowed"):
        fem.BiaxialSpecimen(P, p_side=1.0, tangent="secant")
    with pytest.raises(ValueError, match="params = .*must be a continuum.constitutive.law.Params"):
        fem.BiaxialSpecimen({"B": 1.0}, p_side=1.0)


def test_bad_load_is_refused(cyclic):
    sp, _ = cyclic
    with pytest.raises(ValueError, match=r"eps_zz = nan outside the allowed range \(-0.5, 0.5\)"):
        sp.step(np.float64("nan"))
    with pytest.raises(ValueError, match="segment 0: controls = .*sigma2 held at p_side = 1.0"):
        sp.axial_strains(path.mode_path(4, 0.01, 2, 2, p=1.0))


def test_demo_biaxial_fem_quick(tmp_path, capsys):
    """demos/biaxial_fem.py --quick: its FEM and material point agree to 1e-8 and it says where its
    picture and data are."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "demo_biaxial_fem", Path(__file__).resolve().parent.parent / "demos" / "biaxial_fem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    diff = mod.main(["--quick", "--out", str(tmp_path)])
    assert max(diff.values()) < TOL, diff
    out = capsys.readouterr().out
    assert str(tmp_path / "biaxial_fem.png") in out and str(tmp_path / "biaxial_fem.csv") in out
    assert (tmp_path / "biaxial_fem.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (tmp_path / "biaxial_fem.csv").read_text().splitlines()
    assert rows[0].startswith("eps_zz,eps_xx_fem") and len(rows) == 1 + 41


def test_power_law_moduli_homogeneous_specimen_equals_material_point():
    """B = B (p/p_ref)^n_B, G = G (p/p_ref)^n_G (n_B = 0.5, n_G = 0.7, p_ref = 1; docs/constitutive.md):
    the homogeneous specimen equals the material point to 1e-8 along the monotonic half of mode 3,
    each increment in one Newton step (the moduli are those of the increment's start state, as in
    the explicit law: the tangent stays exact); the constant-moduli material point (n = 0, the
    null) misses by more than 1e-4."""
    Pn = P.replace(n_B=0.5, n_G=0.7, p_ref=1.0)
    seg = path.mode_path(3, AMP, STEPS, 2, side=P_SIDE)
    h = fem.BiaxialSpecimen(Pn, p_side=P_SIDE, n=1).load_path(seg)
    assert max(mismatch(h, reference(Pn, cycles=0)).values()) < TOL
    assert h["newton"][1:] == [1] * STEPS
    assert max(mismatch(h, reference(P, cycles=0)).values()) > 1e-4
