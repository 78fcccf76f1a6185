"""The split-bottom comparison (coupling.shearcell, docs/shearcell.md) on run folders written from
the continuum, whose parameters are known: the μ(I) fit and the amplitude fit recover them, the
issue's cross-check passes the non-local model and fails a step and a straight line.

The cell: R_i = 4, R_s = 12, R_o = 20 d, Ω = 0.1 √(g/d), φ = 0.6 (lengths in d, d = ρ = g = 1);
the "DEM" is the non-local model with μ_s = 0.38, b = 0.9, A = 0.6 (or local μ(I) with μ_s =
0.38, μ_2 = 0.64, I_0 = 0.28) at 2 cells per d.
"""
import math

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from continuum.rheology.problems import split_bottom  # noqa: E402
from coupling.shearcell import (SHEAR_BAND_COLUMNS, band_mask, compare_cells, cross_check, fit_amplitude,  # noqa: E402
                                fit_mu_I, line_model, read_cell, solve_continuum, step_model, write_continuum_cell)

R_I, R_S, R_O, OMEGA = 4.0, 12.0, 20.0, 0.1
TRUE_LOCAL = dict(mu_s=0.38, mu_2=0.64, I_0=0.28)
TRUE_NONLOCAL = dict(mu_s=0.38, b=0.9, A=0.6)


def _cell(folder, H, model, cells_per_d=2.0):
    kw = dict(TRUE_LOCAL) if model == "local" else dict(mu_s=0.38, b=0.9, A=0.6)
    sol = split_bottom(H, R_S, R_I, R_O, Omega=OMEGA, cells_per_d=cells_per_d, **kw)
    return write_continuum_cell(folder, sol)


@pytest.fixture(scope="module")
def cells(tmp_path_factory):
    base = tmp_path_factory.mktemp("shearcell")
    return {(m, H): _cell(base / f"{m}_H{H}", H, m) for m in ("local", "nonlocal") for H in (5.4, 7.2)}


def test_read_cell_refuses_bad_folders(cells, tmp_path):
    good = cells[("local", 5.4)]
    c = read_cell(good)
    assert c.fields["mu"].shape == (c.z.size, c.r.size) and c.H == pytest.approx(5.4)
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(good, bad)
    txt = (bad / "cell.toml").read_text()
    (bad / "cell.toml").write_text("\n".join(ln for ln in txt.splitlines() if not ln.startswith("phi_bulk")))
    with pytest.raises(ValueError, match="phi_bulk"):
        read_cell(bad)
    (bad / "cell.toml").write_text(txt.replace("r_split = 12.0", "r_split = 30.0"))
    with pytest.raises(ValueError, match="r_split = 30.0 outside the allowed range"):
        read_cell(bad)
    (bad / "cell.toml").write_text(txt)
    f = (bad / "fields.csv").read_text().splitlines()
    (bad / "fields.csv").write_text("\n".join(f[:-1]) + "\n")           # one point short of the grid
    with pytest.raises(ValueError, match="not a regular"):
        read_cell(bad)
    (bad / "fields.csv").write_text("\n".join([f[0], f[1].replace(",mu,", ",mu_x,")] + f[2:]) + "\n")
    with pytest.raises(ValueError, match="missing column"):
        read_cell(bad)
    with pytest.raises(ValueError, match="rate_fraction"):
        band_mask(c, rate_fraction=1.5)


def test_mu_I_fit_of_a_flat_quasi_static_band_keeps_mu_s_and_I_0_in_the_data():
    """A band whose μ does not depend on I (quasi-static: the full-size cell's, μ ≈ 0.40 for
    I = 0.002–0.03) cannot tell μ_s from μ_2: the unbounded fit ran to μ_s = 0, I_0 = 1e-4, a law
    that jumps from 0 to μ_2 below the data and stalled the continuum solves. With I_0 ≥ the band's
    smallest I the fit keeps μ_s near the band's μ (> 0.3) and μ(I) within 0.02 of it over the band.
    Null: a law of the unbounded kind (μ_s = 0, μ_2 the band's mean, I_0 a hundredth of the smallest
    I) fits the same points as well (rms within 5 %), so the data alone do not decide; the bound does."""
    from types import SimpleNamespace
    from continuum.rheology.laws import mu_of_I
    rng = np.random.default_rng(3)
    I = np.geomspace(0.0023, 0.03, 200)
    mu = 0.40 + rng.normal(0.0, 0.005, I.size)
    fake = SimpleNamespace(fields={"I": I[None, :], "mu": mu[None, :], "p": np.ones((1, I.size)),
                                   "nu": np.full((1, I.size), 0.59)})
    f = fit_mu_I([fake], [np.ones((1, I.size), bool)])
    assert f.I_0 >= I.min() * (1 - 1e-12) and f.mu_s > 0.3, (f.mu_s, f.mu_2, f.I_0)
    assert np.max(np.abs(mu_of_I(I, f.mu_s, f.mu_2, f.I_0) - 0.40)) < 0.02
    rms_free = np.sqrt(np.mean((mu_of_I(I, 0.0, mu.mean(), I.min() / 100) - mu) ** 2))   # μ_s = 0, I_0 below the data
    assert abs(rms_free / f.rms - 1.0) < 0.05, (rms_free, f.rms)

def test_layer_surface_and_nested_fit_toml(cells, tmp_path):
    """coupling.splitbottom's fit.toml (a [surface] table with z_from, z_to) and a surface.csv with
    NaN and wall samples: the layer is read, the samples within cg_width of the cylinders and the
    NaN left out, and a model's surface is its mean over the layer (checked against the rows
    averaged by hand); an empty layer at z = H gives back the z = H row."""
    import shutil
    folder = tmp_path / "layer"
    shutil.copytree(cells[("nonlocal", 5.4)], folder)
    (folder / "fit.toml").write_text('law = "erf"\n[surface]\nz_from = 3.4\nz_to = 5.4\nR_c = 10.4\nW = 3.9\n'
                                     'fit_rms = 0.01\n')
    (folder / "cell.toml").write_text((folder / "cell.toml").read_text() + "cg_width = 1.0\n")
    lines = (folder / "surface.csv").read_text().splitlines()
    lines[5] = lines[5].split(",")[0] + ",nan"
    (folder / "surface.csv").write_text("\n".join(lines) + "\n")
    c = read_cell(folder)
    assert c.surface_layer == (3.4, 5.4) and c.R_c == 10.4
    assert np.all(np.isfinite(c.omega_surface))
    assert c.r_surface.min() >= R_I + 1.0 - 1e-9 and c.r_surface.max() <= R_O - 1.0 + 1e-9
    assert c.r_surface.size == 2 * 16 + 1 - 4 - 1             # 33 nodes, 2 + 2 near the walls, 1 NaN
    sol = solve_continuum(c, "nonlocal", params=TRUE_NONLOCAL, cells_per_d=1.0)
    from coupling.shearcell import model_surface
    w = model_surface(c, sol)
    rows = (sol.z >= 3.4 - 1e-9)
    rn = np.unique(np.round(sol.r, 9))
    by_hand = np.interp(c.r_surface, rn, [np.mean(sol.omega[rows][np.isclose(sol.r[rows], rr)]) for rr in rn])
    assert np.allclose(w, by_hand, atol=1e-12)
    at_top = np.interp(c.r_surface, sol.r_surface, sol.omega_surface)
    assert np.max(np.abs(w - at_top)) > 1e-3                   # the layer mean is not the top row


def test_mu_I_parameters_recovered_from_the_band(cells):
    """μ(I) fitted on the band of two local cells, with noise of std 0.005 added to μ (seeded):
    μ_s, μ_2, I_0 within 3 σ of the fit (and σ small enough to mean something). Null model: a
    rate-independent μ (Mohr–Coulomb, μ = const) leaves an rms > 2× the noise."""
    cs = [read_cell(cells[("local", H)]) for H in (5.4, 7.2)]
    rng = np.random.default_rng(7)
    for c in cs:
        c.fields["mu"] = c.fields["mu"] + rng.normal(0.0, 0.005, c.fields["mu"].shape)
    masks = [band_mask(c) for c in cs]
    f = fit_mu_I(cs, masks)
    assert f.n > 60
    for k, v in TRUE_LOCAL.items():
        got, s = getattr(f, k), f.std[k]
        assert abs(got - v) <= 3.0 * s, (k, got, v, s)
        assert s < 0.25 * v, (k, s)
    assert f.rms < 0.0058                                     # the noise, 0.005
    const = np.sqrt(np.mean((f.mu - f.mu.mean()) ** 2))
    assert const > 2.0 * 0.005, const
    assert f.b > 0


def test_amplitude_recovered_from_one_height(tmp_path):
    """A of the non-local model recovered from the surface ω(r)/Ω of one cell (H = 5.4, 1 cell/d:
    the same mesh as the fit's, so the minimum is exact): within 5 % and within its std. A is a
    Constant of the forms, so the 6 trials share one compiled form: 2.2 s with the form compiled
    in the run, 1.6 s from the cache (5.7 s when every trial compiled its own)."""
    c = read_cell(_cell(tmp_path / "nl", 5.4, "nonlocal", cells_per_d=1.0))
    a = fit_amplitude(c, params=dict(mu_s=0.38, b=0.9), bounds=(0.3, 1.2), xatol=0.05, cells_per_d=1.0)
    assert abs(a.A - 0.6) < 0.05 * 0.6, a
    assert abs(a.A - 0.6) <= max(a.std, 1e-3), a
    assert a.misfit < 0.01
    far = [m for A, m in a.trials if abs(math.log(A / 0.6)) > 0.1]
    assert far and min(far) > max(10 * a.misfit, 2e-3), a.trials   # the surface does depend on A
    print(f"A = {a.A:.4f} ± {a.std:.3f}, misfit {a.misfit:.2e}, {len(a.trials)} solves, {a.seconds:.1f} s")


def test_cross_check_passes_nonlocal_fails_step_and_line(cells):
    """The issue's check (L2 ≤ 10 %, |ΔR_c| ≤ 2 d) at H = 7.2: the non-local model solved on a
    coarser mesh (1 cell/d) passes; the local μ(I) with the same μ_s and initial slope b has a
    band narrower than the reference's by > 20 %; a step at the reference's R_c and the least-
    squares straight line fail."""
    c = read_cell(cells[("nonlocal", 7.2)])
    non = solve_continuum(c, "nonlocal", params=dict(mu_s=0.38, b=0.9, A=0.6), cells_per_d=1.0)
    om = np.interp(c.r_surface, non.r_surface, non.omega_surface)
    ck = cross_check(c.r_surface, c.omega_surface, c.R_c, om, c.d)
    assert ck.passed, ck                                     # measured L2 4.3 %, |dR_c| 0.46 d
    loc = solve_continuum(c, "local", params=dict(mu_s=0.38, mu_2=0.38 + 0.9 * 0.28, I_0=0.28), cells_per_d=2.0)
    assert loc.W < 0.8 * c.W, (loc.W, c.W)
    for null in (step_model(c.r_surface, c.R_c), line_model(c.r_surface, c.omega_surface)):
        bad = cross_check(c.r_surface, c.omega_surface, c.R_c, null, c.d)
        assert not bad.passed and bad.l2 > 0.1, bad


@pytest.mark.slow
def test_compare_cells_chain_on_continuum_cells(cells, tmp_path):
    """The whole chain (compare_cells) on two non-local cells: μ(I) from their band, A from
    H = 5.4, H = 7.2 predicted within the check; shear_band.csv has exactly the issue's columns."""
    res = compare_cells([cells[("nonlocal", 5.4)], cells[("nonlocal", 7.2)]], tmp_path / "out", fit_height=0)
    header = (tmp_path / "out" / "shear_band.csv").read_text().splitlines()[0]
    assert tuple(header.split(",")) == SHEAR_BAND_COLUMNS
    c, ck = res["checks"][1]
    assert ck["nonlocal"].passed, ck
    assert not ck["step"].passed and not ck["line"].passed
    for k in ("fields", "surface", "laws", "constitutive"):
        assert res["pngs"][k].is_file()
    assert math.isfinite(res["amplitude"].A)
    # rate.csv: both models again at Ω/2 for each height, the verdict max |Δω/Ω| < RATE_TOL
    import csv
    from coupling.shearcell import RATE_TOL
    rate = list(csv.DictReader(open(tmp_path / "out" / "rate.csv")))
    assert [(float(q["H"]), q["model"]) for q in rate] == [(cc.H, m) for cc in res["cells"] for m in ("local", "nonlocal")]
    for q in rate:
        assert 0.0 < float(q["max_domega"]) < 1.0 and int(q["passed"]) == int(float(q["max_domega"]) < RATE_TOL), q
    # the same fields for ParaView: every XDMF point carries its CSV row
    import h5py
    import xml.etree.ElementTree as ET
    tag = f"H{c.H:.3g}"
    grid = ET.parse(tmp_path / "out" / "fields" / f"{tag}_on_dem_grid.xdmf").getroot().find(".//Grid")
    names = [a.get("Name") for a in grid.iter("Attribute")]
    assert names == ["omega_dem", "omega_local", "omega_nonlocal", "band"]
    lines = [ln for ln in (tmp_path / "out" / "fields" / f"{tag}_on_dem_grid.csv").read_text().splitlines()
             if not ln.startswith("#")]
    cols = lines[0].split(",")
    table = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    with h5py.File(tmp_path / "out" / "fields" / f"{tag}_on_dem_grid.h5") as f:
        geo = f["geometry"][()].reshape(-1, 3)
        assert np.allclose(geo[:, 0], table[:, cols.index("r")]) and np.allclose(geo[:, 2], table[:, cols.index("z")])
        for nm in names:
            assert np.allclose(f[f"fields/{nm}"][()].ravel(), table[:, cols.index(nm)], rtol=1e-7, equal_nan=True), nm


@pytest.mark.slow
def test_cross_check_on_a_small_dem_cell(tmp_path):
    """The issue's cross-check on DEM cells (coupling.splitbottom.SMALL, its contact defaults): a 45°
    wedge of R_i, R_s, R_o = 7.5, 20, 26 d at Ω = 0.005 √(g/d), filled to H = 4 and 7 d (H/R_s = 0.2,
    0.35; about 1,050 and 1,850 free + 260 glued spheres), each driven to the steady criterion and
    sampled over 120 √(d/g): 42 s and 64 s of DEM on one core. μ(I) from both bands, A from H = 4,
    the DEM's pressure. Measured (docs/shearcell.md, "A small DEM cell: the issue's cross-check"): at the predicted height
    H = 7 the non-local model's L2 2.3 %, |ΔR_c| 0.12 d; the straight line 18 %, the step 32 %; the
    local band 0.48 and 0.85 of the DEM's width. The tolerances are the issue's (10 % L2, 2 d);
    "measurably narrower" is W_local ≤ 0.8 W_DEM at the shallow height and < W_DEM at both, and the
    non-local band (1.02 and 1.02 of the DEM's) is the null that must fail it."""
    from coupling.splitbottom import SMALL, SplitBottomSetup, run_split_bottom
    folders = []
    for H in SMALL["heights"]:
        f = tmp_path / f"H{H:g}"
        run_split_bottom(SplitBottomSetup(**SMALL["setup"], height=H), f, snapshots=2, progress=None, **SMALL["run"])
        folders.append(f)
    res = compare_cells(folders, tmp_path / "out", fit_height=0, plots=False)
    header = (tmp_path / "out" / "shear_band.csv").read_text().splitlines()[0]
    assert tuple(header.split(",")) == SHEAR_BAND_COLUMNS
    assert res["mu"].n >= 50 and 0.1 < res["mu"].mu_s_lin < 0.6 and not res["amplitude"].at_bound
    assert len(res["checks"]) == 2 and not res["failed"]
    (c0, ck0), (c1, ck1) = res["checks"]
    numbers = "; ".join(f"H = {c.H:.3g}: " + ", ".join(f"{m} L2 {v.l2:.1%} |dR_c| {v.dRc:.2f} d" for m, v in ck.items())
                        for c, ck in res["checks"])
    # the height A was not fitted on: a prediction, within the 10 % L2 and 2 d
    assert ck1["nonlocal"].passed, numbers
    assert ck0["nonlocal"].passed, numbers
    # the nulls fail the same check at both heights: the check can tell a band from no band
    for ck in (ck0, ck1):
        assert not ck["line"].passed and not ck["step"].passed, numbers
    # the local band measurably narrower than the DEM's; the non-local band (the null) is not
    ratio = {m: [r[f"W_{m}"] / r["W_dem"] for r in res["rows"]] for m in ("local", "nonlocal")}

    def narrower(q):
        return q[0] <= 0.8 and max(q) < 1.0
    assert narrower(ratio["local"]), ratio
    assert not narrower(ratio["nonlocal"]), ratio


def test_demo_shear_cell_refusals(tmp_path, capsys):
    """The CLI refuses, before any compute: either size (90° and 45° wedges) on more than one thread, naming
    the value and what is allowed; the demo's API a size it does not define. The full size's cells
    are the quarter cell of coupling.splitbottom.FULL, the quick ones the cross-check's SMALL cell, both
    at H/R_s between 0.2 and 0.6 (the issue's range)."""
    from coupling import splitbottom
    from coupling.cli import main
    from coupling.shearcell import DEMO, demo_cells, demo_shear_cell
    assert main(["demo", "shear-cell", "--out", str(tmp_path / "o"), "--threads", "2"]) == 2
    err = capsys.readouterr().err
    assert "threads = 2" in err and "90° wedges" in err and "allowed 1" in err, err
    assert main(["demo", "shear-cell", "--quick", "--out", str(tmp_path / "o"), "--threads", "2"]) == 2
    err = capsys.readouterr().err
    assert "threads = 2" in err and "45° wedges" in err and "allowed 1" in err, err
    assert main(["demo", "shear-cell", "--quick", "--out", str(tmp_path / "o"), "--threads", "0"]) == 2
    assert "--threads = 0: allowed an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match="size = 'huge': allowed quick, full"):
        demo_shear_cell(tmp_path / "o", "huge")
    for size, ref in (("full", splitbottom.FULL), ("quick", splitbottom.SMALL)):
        heights = DEMO[size]["heights"]
        setup, run = demo_cells(size)
        # the quick cells are the cross-check's (test_cross_check_on_a_small_dem_cell), with its drive
        assert setup == ref["setup"] and {k: run[k] for k in ref["run"]} == ref["run"], size
        assert len(heights) >= 3 and 0.2 <= min(heights) and max(heights) <= 0.6, size



@pytest.mark.slow
def test_a_rate_solve_that_does_not_converge_is_reported_not_fatal(cells, tmp_path, monkeypatch):
    """A continuum solve at Ω/2 that does not reach its steady state (as the full-size cell's
    non-local one at H = 17.7 did once) leaves a rate.csv row with converged 0, nan and passed 0;
    the comparison goes on. The CLI turns a RuntimeError into one line and exit code 3."""
    import csv
    from coupling import shearcell
    real = shearcell.solve_continuum
    c0 = read_cell(cells[("nonlocal", 5.4)])

    def failing(c, model, **kw):
        if model == "nonlocal" and c.Omega < c0.Omega:
            raise RuntimeError("steady state not reached in max_steps = 300 pseudo-time steps")
        return real(c, model, **kw)
    monkeypatch.setattr(shearcell, "solve_continuum", failing)
    compare_cells([cells[("nonlocal", 5.4)]], tmp_path / "out", fit_height=0, plots=False)
    rows = list(csv.DictReader(open(tmp_path / "out" / "rate.csv")))
    assert [(q["model"], q["converged"], q["passed"]) for q in rows] == [("local", "1", "1"), ("nonlocal", "0", "0")]
    assert rows[1]["max_domega"] == "nan" and (tmp_path / "out" / "shear_band.csv").is_file()


def test_cli_reports_a_run_that_cannot_go_on_in_one_line(tmp_path, capsys, monkeypatch):
    from coupling import shearcell
    from coupling.cli import main

    def stops(*a, **kw):
        raise RuntimeError("steady state not reached in max_steps = 300 pseudo-time steps")
    monkeypatch.setattr(shearcell, "demo_shear_cell", stops)
    assert main(["demo", "shear-cell", "--quick", "--out", str(tmp_path / "o")]) == 3
    err = capsys.readouterr().err
    assert err == "error: the run could not go on: steady state not reached in max_steps = 300 pseudo-time steps\n"

def test_compare_cells_refuses_bad_options(cells, tmp_path):
    with pytest.raises(ValueError, match="pressure = 'hydro'"):
        compare_cells([cells[("nonlocal", 5.4)]], tmp_path / "o", pressure="hydro")
    with pytest.raises(ValueError, match="fit_height = 3 outside the allowed range"):
        compare_cells([cells[("nonlocal", 5.4)]], tmp_path / "o", fit_height=3)
