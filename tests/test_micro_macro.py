"""Micro–macro relations (coupling.calibrate.micro_macro): the fits and plots on synthetic data
(fast), the ElementTest luding fields' refusals (fast), and DEM checks (slow)."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from coupling.calibrate import micro_macro as mm
from dem.element import ElementTest


def test_locus_exact_line_and_std():
    p = np.array([1.0, 3.0, 6.0])
    tau = 0.7 + 0.25 * p
    L = mm.fit_locus(p, tau, [0.01, 0.01, 0.01])
    assert L.c == pytest.approx(0.7, abs=1e-12) and L.mu == pytest.approx(0.25, abs=1e-12)
    # exact data: χ² = 0, so the std is that of the stated errors, (AᵀWA)⁻¹
    A = np.stack([np.ones(3), p], 1) / 0.01
    cov = np.linalg.inv(A.T @ A)
    assert L.c_std == pytest.approx(math.sqrt(cov[0, 0]), rel=1e-12)
    assert L.mu_std == pytest.approx(math.sqrt(cov[1, 1]), rel=1e-12)
    assert L.dof == 1 and L.chi2 == pytest.approx(0.0, abs=1e-18)


def test_locus_std_matches_scatter():
    # many noisy loci: the fitted std is the spread of the estimates (within 15 %)
    rng = np.random.default_rng(3)
    p = np.array([1.0, 2.0, 4.0, 8.0])
    cs, mus, sc, sm = [], [], [], []
    for _ in range(400):
        tau = 0.5 + 0.1 * p + rng.normal(0, 0.05, p.size)
        L = mm.fit_locus(p, tau, [0.05] * 4)
        cs.append(L.c), mus.append(L.mu), sc.append(L.c_std), sm.append(L.mu_std)
    assert np.mean(mus) == pytest.approx(0.1, abs=3 * np.std(mus) / 20)
    assert np.std(cs) == pytest.approx(np.median(sc), rel=0.15)
    assert np.std(mus) == pytest.approx(np.median(sm), rel=0.15)
    # equal weights: s² (AᵀA)⁻¹; two points only: undetermined std (inf), not a fake 0
    L = mm.fit_locus(p, 0.5 + 0.1 * p + np.array([0.01, -0.01, 0.01, -0.01]))
    assert math.isfinite(L.c_std) and L.c_std > 0
    L2 = mm.fit_locus([1.0, 2.0], [0.6, 0.7])
    assert L2.mu == pytest.approx(0.1) and math.isinf(L2.mu_std)


def test_locus_refusals():
    with pytest.raises(ValueError, match="2 or more different pressures"):
        mm.fit_locus([5.0], [1.0], [0.1])
    with pytest.raises(ValueError, match="2 or more different pressures; got 2 point"):
        mm.fit_locus([5.0, 5.0], [1.0, 1.1], [0.1, 0.1])
    with pytest.raises(ValueError, match="tau_std"):
        mm.fit_locus([1.0, 2.0], [1.0, 1.1], [0.1, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        mm.fit_locus([1.0, np.nan], [1.0, 1.1])


def test_critical_state_and_refusal():
    g = np.linspace(0.0, 0.2, 101)
    tau = np.where(g < 0.05, 40 * g, 2.0) + 0.01 * np.sin(50 * g)
    st = mm.critical_state(g, np.full_like(g, 5.0), tau, steady_from=0.5)
    assert st.rows == int(np.sum(g >= 0.1)) and st.p == 5.0 and st.p_std == 0.0
    assert st.tau == pytest.approx(2.0, abs=0.01) and 0 < st.tau_std < 0.01
    with pytest.raises(ValueError, match="holds 3 rows; allowed at least 10"):
        mm.critical_state(g[:6], g[:6], g[:6])


def test_cohesion_fit_and_null():
    x = np.array([0.0727, 0.1333, 0.2286])
    c = 3.0 * x
    C = mm.fit_cohesion(np.r_[0.0, x], np.r_[0.01, c], [0.02] * 4)
    assert C.c0 == pytest.approx(3.0, rel=1e-12) and C.c0_std == pytest.approx(0.02 / math.sqrt(np.sum(x ** 2)))
    assert C.ratios == pytest.approx((3.0, 3.0, 3.0))
    # null: c independent of kc (constant) is not c0 x: χ² far above its dof
    N = mm.fit_cohesion(x, np.full(3, 0.4), [0.02] * 3)
    assert N.chi2 / N.dof > 10 and max(N.ratios) / min(N.ratios) > 3
    with pytest.raises(ValueError, match="no adhesive group"):
        mm.fit_cohesion([0.0, 0.0], [0.1, 0.2], [0.1, 0.1])


def test_adhesion_factor():
    assert mm.adhesion_factor("luding", 5.0, 1.0) == pytest.approx(0.8 / 6.0)
    assert mm.adhesion_factor("luding", 5.0, 0.0) == 0.0 and mm.adhesion_factor("linear", 5.0, 1.0) == 0.0
    # exactly −f_min/(k2 δ_max) of one contact at δ_max = δ* (the law's own kernel, case 12)
    from dem.laws.luding import hysteresis
    k1, r, rc, phi, a12 = 1e4, 5.0, 1.0, 0.05, 0.5
    k2, kc = r * k1, rc * k1
    dsf = k2 / (k2 - k1) * phi
    dstar = dsf * a12
    d0 = phi * a12
    dmin = d0 * k2 / (k2 + kc)
    f, _ = hysteresis(k1, k2, kc, phi, dsf, dmin * (1 - 1e-9), a12, dstar)
    assert -f / (k2 * dstar) == pytest.approx(mm.adhesion_factor("luding", r, rc), rel=1e-6)


def _synthetic_items(c0=2.0, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    items = []
    g = np.linspace(0, 0.2, 81)
    for mu in (0.0, 0.5):
        for p0 in (2.0, 6.0):
            box = ElementTest(mode=4, friction=mu, pressure=p0)
            tau = (0.1 + 0.3 * mu) * p0 * np.minimum(g / 0.02, 1.0) + noise * rng.normal(size=g.size)
            items.append((f"mu{mu}_p{p0}", box, dict(gamma=g, p=np.full_like(g, p0), tau=tau)))
    for kc in (0.5, 1.0, 2.0):
        box0 = dict(mode=4, friction=0.5, law="luding", k2_ratio=5.0, kc_ratio=kc, plasticity_depth=0.002)
        x = mm.adhesion_factor("luding", 5.0, kc)
        for p0 in (1.0, 3.0, 6.0):
            tau = (c0 * x + 0.25 * p0) * np.minimum(g / 0.02, 1.0) + noise * rng.normal(size=g.size)
            items.append((f"kc{kc}_p{p0}", ElementTest(pressure=p0, **box0), dict(gamma=g, p=np.full_like(g, p0),
                                                                                  tau=tau)))
    items.append(("lonely", ElementTest(mode=4, friction=0.3, pressure=4.0),
                  dict(gamma=g, p=np.full_like(g, 4.0), tau=0.1 * np.ones_like(g))))
    return items


def test_analyse_writes_csv_pngs_and_section(tmp_path):
    res, lines, paths = mm.run(tmp_path, _synthetic_items(noise=1e-3))
    names = sorted(p.name for p in paths)
    assert names == ["cohesion.png", "macro_friction.png", "micro_macro.csv", "yield_loci.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    fr = res["friction"]
    assert [r[0] for r in fr] == [0.0, 0.5]
    assert fr[0][1] == pytest.approx(0.1, abs=0.01) and fr[1][1] == pytest.approx(0.25, abs=0.01)
    assert res["cohesion"].c0 == pytest.approx(2.0, rel=0.05)
    # the one-pressure group is refused, said so, not raised
    assert any("lonely" in e or "2 or more different pressures" in e for e in res["errors"])
    text = "\n".join(lines)
    assert text.startswith("## Micro–macro relations") and "c0 = " in text and "yield_loci.png" in text
    rows = list(csv.DictReader(open(tmp_path / "micro_macro.csv")))
    assert sum(r["row"] == "test" for r in rows) == 14 and rows[-1]["row"] == "c0"


def test_options_and_wanted():
    assert mm.options(None) == {"enabled": "auto", "fit_law": True, "steady_from": 0.5}
    for t, msg in (({"steady_from": 1.5}, "steady_from = 1.5: allowed a number in"),
                   ({"enabled": "yes"}, "enabled = 'yes'"), ({"fit_law": 1}, "fit_law = 1"),
                   ({"stedy": 1}, "unknown key 'stedy'")):
        with pytest.raises(ValueError, match=msg):
            mm.options(t)

    class T:
        def __init__(self, **kw):
            self.element, self.box = "periodic", ElementTest(**kw)
    same = [T(pressure=2.0), T(pressure=4.0)]
    assert not mm.wanted(same, mm.options(None)) and mm.wanted(same, mm.options({"enabled": True}))
    assert mm.wanted([T(friction=0.1), T(friction=0.2)], mm.options(None))


@pytest.mark.parametrize("kw, msg", [
    (dict(law="hertz"), "ElementTest.law = 'hertz': allowed 'linear', 'luding'"),
    (dict(law="luding", k2_ratio=0.5), r"ElementTest.k2_ratio = 0.5: allowed 1 … 100"),
    (dict(law="luding", kc_ratio=-1.0), r"ElementTest.kc_ratio = -1.0: allowed 0 … 100"),
    (dict(law="luding", plasticity_depth=0.0), r"ElementTest.plasticity_depth = 0.0: allowed"),
    (dict(law="luding", k2_ratio=40.0), r"ElementTest.k2_ratio = 40.0: .*t_c/10"),
    (dict(kc_ratio=1.0), r"ElementTest.law = 'linear' with .*kc_ratio = 1.0"),
    (dict(preconsolidation=5.0, pressure=10.0), r"ElementTest.preconsolidation = 5.0: allowed 0 .* ≥ pressure"),
    (dict(preconsolidation=20.0, phi_target=0.8), r"ElementTest.preconsolidation = 20.0"),
    (dict(settle_ratio=0.5), r"ElementTest.settle_ratio = 0.5: allowed 1e-12 … 0.1"),
])
def test_element_luding_refusals(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ElementTest(**kw)


def test_element_luding_scene():
    t = ElementTest(law="luding", k2_ratio=3.0, kc_ratio=0.5, plasticity_depth=0.002)
    n = t._scene(10.0, 100)["interactions"][0]["normal"]
    k1 = t.stiffness()
    assert n == {"law": "luding", "k1": k1, "k2_max": 3.0 * k1, "kc": 0.5 * k1, "phi_f": 0.002,
                 "damping": t.damping()}
    assert ElementTest()._scene(10.0, 100)["interactions"][0]["normal"]["law"] == "linear"


# ---------------------------------------------------------------------- DEM (slow)
def _critical(tmp_path, label, **kw):
    """One isobaric shear (mode 4) of 200 disks to γ = 0.1; its critical state (γ ≥ 0.05)."""
    from dem.element import run
    base = dict(dim=2, count=200, mode=4, strain=0.1, rate=1e-3, chunk=15, servo_cap=5.0, row_every=240,
                settle_ratio=1e-3)
    base.update(kw)
    t = ElementTest(**base)
    c = run(t, tmp_path / label, progress=None)
    return mm.critical_state(c["gamma"], c["p"], c["tau"], 0.5), t


@pytest.mark.slow
def test_macro_friction_grows_with_micro_friction(tmp_path):
    """μ_macro = τ_c/p_c of the linear law (no adhesion, c = 0: the locus passes through 0) at μ = 0
    and 0.5, p = 10. Frictionless: μ_macro ≈ 0.1 (Peyneau & Roux, PRE 78 (2008) 011307: 0.10 for
    frictionless spheres; Kumar & Luding for frictionless disks); tolerance 0.05 … 0.15, the
    literature's 0.1 ± 50 % for the spread between definitions (simple shear τ/σ_n, bi-axial sin φ),
    dimension and polydispersity — not set from our number. Null: a constant μ_macro, which the
    increase beyond 3 std refuses."""
    s = {}
    for mu in (0.0, 0.5):
        st, _ = _critical(tmp_path, f"mu{mu}", friction=mu, pressure=10.0)
        s[mu] = (st.tau / st.p, math.hypot(st.tau_std / st.p, st.tau * st.p_std / st.p ** 2))
    print("mu_macro:", {k: (round(v[0], 4), round(v[1], 4)) for k, v in s.items()})
    assert 0.05 <= s[0.0][0] <= 0.15
    assert s[0.5][0] - s[0.0][0] > 3.0 * math.hypot(s[0.0][1], s[0.5][1]), s


@pytest.mark.slow
def test_macro_cohesion_grows_with_contact_adhesion(tmp_path):
    """Luding's law, k̂2 = 5 k1, φ_f = 0.0016, μ = 0.5, pre-consolidated at 20 and sheared at p = 2 (the
    lowest pressure carries the cohesion): kc/k1 = 5 (x = 0.4) against kc/k1 = 0.5 (x = 0.073), two
    packings (seeds) each. With τ_c = c0 x + μ_macro p and μ_macro the same, τ_c(kc = 5) −
    τ_c(kc = 0.5) = c0 Δx > 0: required beyond 3 std, the std of each mean the larger of the block
    errors and the two packings' difference (packing-to-packing scatter). Null: a cohesion
    independent of kc (Δτ_c = 0), which that refuses. (The ratio c/x across combinations is not
    tested: the 200-disk loci do not resolve it, docs/micro-macro.md.)"""
    mean, sd = {}, {}
    for kc in (0.5, 5.0):
        sts = [_critical(tmp_path, f"kc{kc}_s{seed}", law="luding", friction=0.5, k2_ratio=5.0, kc_ratio=kc,
                         plasticity_depth=0.0016, preconsolidation=20.0, pressure=2.0, seed=seed)[0]
               for seed in (1, 2)]
        assert all(abs(st.p - 2.0) < 0.05 for st in sts), sts
        mean[kc] = 0.5 * (sts[0].tau + sts[1].tau)
        sd[kc] = max(0.5 * math.hypot(sts[0].tau_std, sts[1].tau_std), 0.5 * abs(sts[0].tau - sts[1].tau))
    d, s = mean[5.0] - mean[0.5], math.hypot(sd[5.0], sd[0.5])
    dx = mm.adhesion_factor("luding", 5.0, 5.0) - mm.adhesion_factor("luding", 5.0, 0.5)
    print(f"tau_c: {mean}, std {sd}; difference {d:.4g} +- {s:.2g}; c0 ~ {d / dx:.4g}")
    assert d > 3.0 * s


def _law_runner(test, folder, progress=None):
    """Synthetic mode-4 curves: τ = (c0 x + μ_m p) after γ = 0.02, μ_m = 0.1 + 0.3 μ (no DEM)."""
    b = test.box
    g = np.linspace(0.0, 0.12, 61)
    x = mm.adhesion_factor(b.law, b.k2_ratio, b.kc_ratio)
    tau = (2.0 * x + (0.1 + 0.3 * b.friction) * b.pressure) * np.minimum(g / 0.02, 1.0)
    tau = tau + 1e-3 * np.sin(37.0 * g + b.pressure)
    return dict(mode=np.full(g.size, 4.0), step=np.arange(g.size) * 100.0, eps_v=np.zeros(g.size), gamma=g,
                p=np.full(g.size, b.pressure), tau=tau)


def test_calibrate_config_writes_the_section(tmp_path):
    from coupling.calibrate import calibrate_config
    cfg = tmp_path / "mm.toml"
    tests = "".join(f'[[tests]]\nlabel = "mu{mu}_p{p}"\nfriction = {mu}\npressure = {p}\n\n'
                    for mu in (0.0, 0.5) for p in (5.0, 10.0))
    tests += "".join(f'[[tests]]\nlabel = "kc{kc}_p{p}"\nlaw = "luding"\nkc_ratio = {kc}\npressure = {p}\n'
                     f'preconsolidation = 20.0\n\n' for kc in (0.5, 2.0) for p in (2.0, 10.0))
    cfg.write_text('[calibrate]\ndim = 2\n\n[micro_macro]\nfit_law = false\n\n[defaults]\nelement = "periodic"\n'
                   'mode = 4\nstrain = 0.12\n\n' + tests)
    res = calibrate_config(cfg, tmp_path / "out", runner=_law_runner, executor="serial")
    rep = (tmp_path / "out" / "report.md").read_text()
    assert "## Micro–macro relations" in rep and "## Element tests" in rep
    assert not (tmp_path / "out" / "params.toml").exists() and res["fit"] is None
    r = res["micro_macro"]
    assert [f[1] for f in r["friction"]] == pytest.approx([0.1, 0.25], abs=1e-3)
    assert r["cohesion"].c0 == pytest.approx(2.0, rel=0.02)
    for name in ("micro_macro.csv", "yield_loci.png", "macro_friction.png", "cohesion.png"):
        assert (tmp_path / "out" / name).is_file()
    # a [micro_macro] key that does not exist is refused before anything runs
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace("fit_law = false", "fitlaw = false"))
    with pytest.raises(ValueError, match=r"\[micro_macro\]: unknown key 'fitlaw'"):
        calibrate_config(bad, tmp_path / "out2", runner=_law_runner, executor="serial")
    assert not (tmp_path / "out2").exists()


def test_shipped_config_loads():
    """micro_macro_quick.toml parses (every test checked) and asks for the relations only."""
    from pathlib import Path

    from coupling.calibrate.config import load_config
    cfg = load_config(Path(__file__).resolve().parents[1] / "coupling" / "calibrate" / "configs"
                      / "micro_macro_quick.toml")
    assert len(cfg.tests) == 20 and cfg.micro_macro == {"enabled": True, "fit_law": False, "steady_from": 0.5}
    lud = [t.box for t in cfg.tests if t.box.law == "luding"]
    # the same k̂2 δ*/a12 = k1 r²/(r − 1) φ_f for every combination (the pre-consolidation c0 stands for)
    f = {round(b.k2_ratio ** 2 / (b.k2_ratio - 1.0) * b.plasticity_depth, 12) for b in lud}
    assert f == {0.01} and all(b.preconsolidation == 20.0 for b in lud)


def test_shipped_cohesion_config_loads():
    """micro_macro_cohesion.toml (docs/micro-macro.md, "Resolved"): 24 tests of 1000 disks, Luding's
    law with k̂2 δ* = 0.01 k1 a12 pre-consolidated at 20, x = 0, 0.133, 0.4, 0.64 at p = 2, 5, 10, two
    packings (different seeds) per point."""
    from pathlib import Path

    from coupling.calibrate.config import load_config
    from coupling.calibrate.micro_macro import adhesion_factor
    cfg = load_config(Path(__file__).resolve().parents[1] / "coupling" / "calibrate" / "configs"
                      / "micro_macro_cohesion.toml")
    assert len(cfg.tests) == 24 and cfg.micro_macro == {"enabled": True, "fit_law": False, "steady_from": 0.5}
    boxes = [t.box for t in cfg.tests]
    assert all(b.law == "luding" and b.count == 1000 and b.mode == 4 and b.preconsolidation == 20.0 for b in boxes)
    assert {round(b.k2_ratio ** 2 / (b.k2_ratio - 1.0) * b.plasticity_depth, 12) for b in boxes} == {0.01}
    points = {}
    for b in boxes:
        points.setdefault((round(adhesion_factor(b.law, b.k2_ratio, b.kc_ratio), 4), b.pressure), set()).add(b.seed)
    assert sorted({x for x, _ in points}) == [0.0, 0.1333, 0.4, 0.64]
    assert sorted({p for _, p in points}) == [2.0, 5.0, 10.0]
    assert all(len(seeds) == 2 for seeds in points.values())
