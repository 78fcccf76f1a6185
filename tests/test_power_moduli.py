"""Pressure-dependent moduli of the anisotropic law, B = B (p/p_ref)^n_B and G = G (p/p_ref)^n_G
(continuum.constitutive.law.moduli; docs/constitutive.md), in the material-point driver and in the
fit (coupling.calibrate.fit: n_B, n_G fitted with the six when the curves span more than one
pressure). The law is that of Magnanimo & Luding, Granular Matter 13 (2011) 225; the power form of
the moduli is our choice (the usual one for granular stiffness, p^(1/3) to p^(1/2)), not the paper's.

Checks: n = 0 is the constant-moduli law (an independent loop of its equations, to 1e-12);
isotropic compression with n_B = 1/2 and 0.3 follows the closed form of dp = 2 B (p/p_ref)^n dε_v,
p^(1−n) = p0^(1−n) + 2 (1−n) B p_ref^(−n) ε_v, to 1e-6; the fit recovers known n_B, n_G and the
six others from noisy law-generated curves at three pressures within 3 reported standard
deviations, and its null — the same curves fitted with n held at 0 — has a residual several times
its noise and misses B(p) at the ends of the range. Each test takes under 3 s.
"""
import numpy as np
import pytest

from continuum.constitutive.law import PARAM_KEYS, Params, initial_state
from continuum.constitutive.path import drive_steps, mode_path, run_path
from coupling.calibrate import calibrate_data, read_params, read_status
from coupling.calibrate.config import parse_config
from coupling.calibrate.element_tests import Outcome
from coupling.calibrate.element_tests import tests_section as _tests_section
from coupling.calibrate.example import TRUTH, rows_csv, synthetic_rows
from coupling.calibrate.fit import POWER_KEYS, fit_curves, fit_keys, predict, pressure_span, reference_pressure

#: pressure-dependent truth (stress unit of p): the example's law with n_B = 0.5, n_G = 0.7 about p_ref = 1
TRUTH_N = TRUTH.replace(n_B=0.5, n_G=0.7, p_ref=1.0)
#: modes 0, 2, 4 at p0 = 0.5, 1, 2, 60 steps each (mode, amplitude, steps, p0)
THREE_P = tuple((m, a, 60, p0) for p0 in (0.5, 1.0, 2.0) for m, a in ((0, 0.01), (2, 0.1), (4, 0.1)))


def _curves(tmp_path, rows):
    from coupling.calibrate import read_curves
    path = tmp_path / "curves.csv"
    path.write_text(rows_csv(rows))
    return read_curves(path).curves


def _stress_rms(f):
    """The RMS of model − data of each fitted curve's predicted stresses (p, τ), unweighted."""
    i, out = len(f.keys), []
    for pr in f.used:
        u = f.x[i:i + pr.nfree]
        i += pr.nfree
        _, ys = predict(pr, f.params, 2, u)
        out += [float(np.sqrt(np.mean((y - d) ** 2))) for t, y, d in zip(pr.targets, ys, pr.data) if t in ("p", "tau")]
    return np.array(out)


def test_n_zero_is_the_constant_moduli_law():
    """n_B = n_G = 0 (any p_ref) gives the states of an independent loop of the constant-moduli
    equations dp = 2B dε_v + A S dγ, dτ = A dε_v + 2G S dγ, dA = β_A (A_max − A)|dγ| to 1e-12, along
    a cyclic constant-volume path with a compression superposed; a tiny n (1e-15, the power-law
    branch of the code) agrees to 1e-12 too; n_B = 0.5 does not (null)."""
    P = Params(B=80.0, G=30.0, A0=3.0, A_max=20.0, beta_A=50.0, s_max=0.35, n_B=0.0, n_G=0.0, p_ref=7.0)
    segs = mode_path(2, 0.02, 50, 2, cycles=1)
    dev = 2e-3 / 200
    ev, g, p, tau, A = 0.0, 0.0, 1.0, 0.0, P.A0
    ref = [(p, tau, A)]
    dgs = []
    for s in segs:
        dgs += [s.controls["gamma"] / s.steps] * s.steps
    for dg in dgs:
        sm = P.s_max if dg >= 0 else -P.s_max
        S = 1.0 - (tau / p) / sm
        dp = 2.0 * P.B * dev + A * S * dg
        dt = A * dev + 2.0 * P.G * S * dg
        A = A + P.beta_A * ((P.A_max if dg >= 0 else -P.A_max) - A) * abs(dg)
        p, tau = p + dp, tau + dt
        ref.append((p, tau, A))
    ref = np.array(ref)
    names, vals = ("eps_v", "gamma"), (np.full(len(dgs), dev), np.array(dgs))
    for Q in (P, P.replace(n_B=1e-15, n_G=1e-15)):
        c = drive_steps(Q, 2, initial_state(Q, p0=1.0), names, vals)
        got = np.stack([c.p, c.tau, c.A], axis=1)
        assert np.max(np.abs(got - ref) / np.max(np.abs(ref), axis=0)) < 1e-12
    c = drive_steps(P.replace(n_B=0.5, p_ref=1.0), 2, initial_state(P, p0=1.0), names, vals)
    assert np.max(np.abs(c.p - ref[:, 0])) > 1e-3


@pytest.mark.parametrize("n", [0.5, 0.3])
def test_isotropic_compression_follows_the_closed_form(n):
    """dp = 2 B (p/p_ref)^n dε_v (mode 0, γ = 0) integrates to p^(1−n) = p0^(1−n) + 2(1−n) B
    p_ref^(−n) ε_v: the explicit driver (first order) meets it to 1e-6 relative at 400000 steps
    (the error falls with the step: ten times larger at 40000 steps, above 1e-6: the null); the
    constant-moduli law (n = 0) misses it by more than 1 %."""
    B, p0, pr, ev = 50.0, 1.0, 2.0, 0.02
    P = Params(B=B, G=20.0, n_B=n, n_G=n, p_ref=pr)
    exact = (p0 ** (1 - n) + 2.0 * (1 - n) * B * pr ** (-n) * ev) ** (1.0 / (1 - n))
    fine = run_path(P, 2, 0, ev, 400000, p0=p0).p[-1]
    coarse = run_path(P, 2, 0, ev, 40000, p0=p0).p[-1]
    assert abs(fine / exact - 1.0) < 1e-6
    assert abs(coarse / exact - 1.0) > 1e-6
    assert abs(coarse / exact - 1.0) == pytest.approx(10.0 * abs(fine / exact - 1.0), rel=0.05)
    const = run_path(P.replace(n_B=0.0, n_G=0.0), 2, 0, ev, 2000, p0=p0).p[-1]       # null: n = 0
    assert exact > 2.0 * p0 and abs(const / exact - 1.0) > 1e-2


def test_fit_recovers_power_law_moduli_at_three_pressures(tmp_path):
    """Noisy curves (noise 0.005) of modes 0, 2, 4 at p0 = 0.5, 1, 2 of the law with n_B = 0.5,
    n_G = 0.7 (B = 50, G = 10 at p = 1): moduli = "auto" fits the eight parameters (the curves span
    a factor 4 in p) about p_ref = 1.1 (the median of the curves' mean p, two digits); each lies
    within 3 of its reported standard deviations of the truth (B and G of the truth taken at that
    p_ref), n_B and n_G to better than 0.05, s² ≈ 1, and every curve's RMS stress residual within
    1.3 times the noise. The null, the same curves with n held at 0 (moduli = "constant"): its
    largest RMS stress residual is more than 10 times the noise (measured 0.15 = 30 times; s² stays
    ≈ 1 because the weights are the residuals' own RMS: it is the residual, not s², that shows it)
    and B(p) at p = 0.5 and 2 is off the truth by more than 10 %."""
    cs = _curves(tmp_path, synthetic_rows(TRUTH_N, 2, noise=0.005, seed=11, tests=THREE_P))
    assert pressure_span(cs) > 3.0 and fit_keys(cs) == PARAM_KEYS + POWER_KEYS
    assert reference_pressure(cs) == 1.1
    f = fit_curves(cs, 2)
    assert f.keys == PARAM_KEYS + POWER_KEYS and f.params.p_ref == 1.1 and not f.left_out
    assert 0.7 < f.s2 < 1.3
    truth = TRUTH_N.replace(B=TRUTH_N.B * 1.1 ** 0.5, G=TRUTH_N.G * 1.1 ** 0.7, p_ref=1.1)
    for k in PARAM_KEYS + POWER_KEYS:
        want, got, sd = getattr(truth, k), f.value(k), f.std[k]
        assert abs(got - want) < 3.0 * sd, (k, got, want, sd)
        assert 0.0 < sd < 0.2 * max(abs(want), 0.1), (k, sd)
    assert abs(f.value("n_B") - 0.5) < 0.05 and abs(f.value("n_G") - 0.7) < 0.05
    assert np.max(_stress_rms(f)) < 1.3 * 0.005
    null = fit_curves(cs, 2, moduli="constant")
    assert null.keys == PARAM_KEYS and null.params.n_B == 0.0
    assert np.max(_stress_rms(null)) > 10.0 * 0.005
    for p in (0.5, 2.0):
        true_B = TRUTH_N.B * p ** 0.5                     # B(p) of the truth; the null's B is constant
        assert abs(null.value("B") / true_B - 1.0) > 0.1


def test_one_pressure_keeps_the_constant_law_and_params_toml_round_trip(tmp_path):
    """The example's curves (modes 0, 2, 4 about p = 1) are one pressure: auto keeps n = 0 (the
    fit of before, same keys); params.toml then says moduli = "constant", n_B = n_G = 0 with std 0,
    and reads back as the constant law. With moduli = "power" the same file gets n_B, n_G fitted
    and p_ref, read back into Params; a params.toml without the keys (written before them) reads
    as n = 0."""
    path = tmp_path / "c.csv"
    path.write_text(rows_csv(synthetic_rows(seed=3)))
    r = calibrate_data(path, tmp_path / "a", leave_out="none")
    assert r["fit"].keys == PARAM_KEYS
    text = (tmp_path / "a" / "params.toml").read_text()
    assert 'moduli = "constant"' in text and "n_B = 0.0\nn_B_std = 0.0" in text
    P, std = read_params(tmp_path / "a" / "params.toml")
    assert (P.n_B, P.n_G) == (0.0, 0.0) and set(std) == set(PARAM_KEYS + POWER_KEYS)
    path3 = tmp_path / "c3.csv"
    path3.write_text(rows_csv(synthetic_rows(TRUTH_N, 2, noise=0.005, seed=11, tests=THREE_P)))
    r = calibrate_data(path3, tmp_path / "b", leave_out="none", moduli="power", p_ref=1.0)
    assert r["fit"].keys == PARAM_KEYS + POWER_KEYS
    P, std = read_params(tmp_path / "b" / "params.toml", require_usable=True)
    assert P.p_ref == 1.0 and P.n_B == pytest.approx(r["fit"].value("n_B"), rel=1e-15)
    assert read_status(tmp_path / "b" / "params.toml")[0] is True
    rep = (tmp_path / "b" / "report.md").read_text()
    assert "| n_B |" in rep and "p_ref = 1" in rep
    old = "\n".join(l for l in text.splitlines() if not l.startswith(("n_", "p_ref", "moduli"))) + "\n"
    (tmp_path / "old.toml").write_text(old)
    P, std = read_params(tmp_path / "old.toml")
    assert (P.n_B, P.n_G, P.p_ref) == (0.0, 0.0, 1.0) and set(std) == set(PARAM_KEYS)


@pytest.mark.parametrize("cal, msg", [
    ('moduli = "powers"', "moduli = 'powers': allowed 'auto', 'constant', 'power'"),
    ("p_ref = -1.0", "p_ref = -1.0: allowed a finite number > 0"),
    ("p_ref = true", "p_ref = True: allowed a finite number > 0"),
])
def test_config_refuses_bad_moduli_keys(cal, msg):
    import tomllib
    d = tomllib.loads(f"[calibrate]\n{cal}\n[[tests]]\nlabel = 'a'\n")
    with pytest.raises(ValueError) as e:
        parse_config(d, "cal.toml")
    assert "cal.toml [calibrate]: " + msg in str(e.value)
    with pytest.raises(ValueError, match="moduli = 'x'"):
        fit_curves([], 2, moduli="x")


def test_config_moduli_keys_are_read():
    import tomllib
    c = parse_config(tomllib.loads("[calibrate]\nmoduli = 'power'\np_ref = 10\n[[tests]]\nlabel = 'a'\n"))
    assert (c.moduli, c.p_ref) == ("power", 10.0)
    c = parse_config(tomllib.loads("[[tests]]\nlabel = 'a'\n"))
    assert (c.moduli, c.p_ref) == ("auto", None)


def test_report_table_carries_each_tests_cost():
    """report.md's table of tests: wall time, particles, steps (prep + loading) and particle-steps/s
    = particles × steps / wall time (here 2000 × 30000 / 60 s = 1e6)."""
    import tomllib
    cfg = parse_config(tomllib.loads("[defaults]\nelement = 'periodic'\ncount = 2000\n[[tests]]\nlabel = 'a'\n"
                                     "[[tests]]\nlabel = 'b'\n"))
    rows = np.zeros((3, 6))
    o = [Outcome(0, "a", None, rows, 60.0, [], dict(particles=2000, steps=30000, prep_steps=10000)),
         Outcome(1, "b", "RuntimeError: x", None, 5.0)]
    assert o[0].particle_steps_per_s() == pytest.approx(1e6) and o[1].particle_steps_per_s() is None
    text = "\n".join(_tests_section(cfg, o, "run here"))
    assert "| particles | steps (prep + loading) | particle-steps/s |" in text
    assert "| 60 s | 2000 | 30000 (10000 + 20000) | 1e+06 |" in text
    assert "| 5.0 s | — | — | — |" in text


def test_shipped_quick_2d_config_is_valid():
    """periodic_2d_quick.toml (its measured run: docs/calibrate.md) parses: nine 2D periodic cells
    of 2000 disks, modes 0, 2, 4 at p0 = 5, 10, 20, two workers, m4_p10 left out, moduli auto (the
    curves span a factor 4 in p: n_B, n_G fitted)."""
    from pathlib import Path
    from coupling.calibrate.config import load_config
    c = load_config(Path(__file__).resolve().parents[1] / "coupling/calibrate/configs/periodic_2d_quick.toml")
    assert [(t.box.mode, t.box.pressure) for t in c.tests] == [(m, p) for p in (5.0, 10.0, 20.0) for m in (0, 2, 4)]
    assert all(t.box.count >= 2000 and t.box.dim == 2 and t.element == "periodic" for t in c.tests)
    assert c.workers == 2 and c.leave_out == "m4_p10" and c.moduli == "auto" and c.p_ref is None
