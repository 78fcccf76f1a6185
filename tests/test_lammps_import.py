"""grainbridge import lammps (dem.lammps_import, issue #21): a LAMMPS run back into a run folder.

Round trip: a small scene exported with dem.lammps.export_lammps (with the run back end's frame
dumps: dump custom with masses and the wall's contacts, dump local of the pair contacts) is run by
Debian's lmp, then imported from its data file, dumps and log. The imported scene's physics must
equal the original's, the series the energies LAMMPS printed, the coarse-graining the one of the
dump itself. Every output goes to tmp_path.
"""
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dem import load_scene, scene_from_dict
from dem import lammps_import as li
from dem.io import read_series_csv
from dem.lammps import export_lammps

LMP = shutil.which("lmp")
needs_lmp = pytest.mark.skipif(LMP is None, reason="Debian's lmp is not installed")
STEPS, EVERY = 400, 100


def _scene_dict(tmp: Path) -> dict:
    """27 spheres of mass 1 on a floor, periodic in x and y, with gravity, velocities and friction:
    pair m_eff = 1/2, wall m_eff = 1 — so the damping conversion is told apart from one mass."""
    rng = np.random.default_rng(3)
    rows = ["id,x,y,z,vx,vy,vz"]
    k = 1
    for i in range(3):
        for j in range(3):
            for layer in range(3):
                v = rng.uniform(-1.0, 1.0, 3)
                rows.append(f"{k},{1 + 1.5 * i},{1 + 1.5 * j},{0.5 + layer},"
                            + ",".join(repr(float(c)) for c in v))
                k += 1
    (tmp / "p.csv").write_text("\n".join(rows) + "\n")
    return {"scene": {"name": "rt", "dimension": 3, "engine": "soft", "seed": 1},
            "domain": {"lower": [0.0, 0.0, 0.0], "upper": [4.5, 4.5, 8.0], "periodic": [True, True, False],
                       "gravity": [0.0, 0.0, -9.81]},
            "species": [{"name": "g", "density": 1.9098593171027443}, {"name": "floor", "density": 1.0}],
            "particles": {"file": "p.csv", "species": "g", "diameter": 1.0},
            "walls": [{"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "species": "floor"}],
            "interactions": [
                {"species": ["g", "g"], "normal": {"law": "linear", "stiffness": 1e4, "damping": 2.0},
                 "tangential": {"stiffness": 3e3, "damping": 1.0, "friction": 0.4}},
                {"species": ["g", "floor"], "normal": {"law": "linear", "stiffness": 1.5e4, "damping": 4.0},
                 "tangential": {"stiffness": 2e3, "damping": 0.5, "friction": 0.3}}],
            "run": {"dt": 1e-4, "steps": STEPS, "skin": 0.1},
            "output": {"series_every": EVERY, "snapshots_every": EVERY}}


def _run(folder: Path, scene) -> dict:
    out = export_lammps(scene, folder, frames_every=EVERY)
    subprocess.run([LMP, "-in", Path(out["input"]).name, "-log", "log.lammps", "-screen", "none"], cwd=folder,
                   check=True, env=dict(os.environ, OMP_NUM_THREADS="1"), timeout=120)
    out["log"] = folder / "log.lammps"
    return out


@pytest.fixture(scope="module")
def lammps_run(tmp_path_factory):
    if LMP is None:
        pytest.skip("Debian's lmp is not installed")
    tmp = tmp_path_factory.mktemp("lammps_run")
    scene = scene_from_dict(_scene_dict(tmp), base_dir=tmp)
    return scene, _run(tmp / "lmp", scene)


def _import(run, out, **kw):
    return li.import_lammps(run["data"], out, dumps=[run["frames"]], local_dumps=[run["frame_contacts"]],
                            log=run["log"], **kw)


def _physics(scene, rename) -> dict:
    """The numbers of a scene's physics, keyed by species names mapped through ``rename``."""
    d = scene.to_dict()
    out = {"dt": d["run"]["dt"], "skin": d["run"]["skin"], "steps": d["run"]["steps"],
           "box": d["domain"]["lower"] + d["domain"]["upper"], "periodic": d["domain"]["periodic"],
           "gravity": d["domain"]["gravity"], "dimension": d["scene"]["dimension"]}
    for it in d["interactions"]:
        key = tuple(sorted(rename.get(s, s) for s in it["species"]))
        out[key] = (it["normal"]["law"], it["normal"]["stiffness"], it["normal"]["damping"],
                    it["tangential"]["stiffness"], it["tangential"]["damping"], it["tangential"]["friction"])
    out["walls"] = [(w["kind"], w["point"], w["normal"], w["velocity"], rename.get(w["species"], w["species"]))
                    for w in d["walls"]]
    return out


def _same(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if k == "walls":
            if len(x) != len(y) or any(p[0] != q[0] or p[4] != q[4] for p, q in zip(x, y)):
                return False
            x = [c for w in x for c in (*w[1], *w[2], *w[3])]
            y = [c for w in y for c in (*w[1], *w[2], *w[3])]
        if isinstance(x, tuple) and isinstance(x[0], str):
            if x[0] != y[0]:
                return False
            x, y = x[1:], y[1:]
        x, y = np.atleast_1d(np.asarray(x, dtype=float)), np.atleast_1d(np.asarray(y, dtype=float))
        if x.shape != y.shape or not np.allclose(x, y, rtol=1e-12, atol=0.0):
            return False
    return True


RENAME = {"type1": "g", "wall_wall0": "floor"}


@needs_lmp
def test_round_trip_physics_series_and_cg(lammps_run, tmp_path):
    scene, run = lammps_run
    rep = _import(run, tmp_path / "imp")
    assert rep.scene_loads, rep.scene_error
    assert rep.unmapped == [] and rep.frames == STEPS // EVERY + 1
    imported = load_scene(tmp_path / "imp" / "scene.toml")
    # the physics: k, gamma (= gamma_n m_eff), tangential k_t, gamma_t, friction, walls, gravity, dt, box
    assert _same(_physics(imported, RENAME), _physics(scene, {}))
    assert imported.particles.n == scene.particles.n
    assert np.allclose(imported.particles.mass, scene.particles.mass, rtol=1e-15, atol=0.0)
    assert np.array_equal(imported.particles.x, scene.particles.x)
    assert np.array_equal(imported.particles.v, scene.particles.v)
    # the series: E_trans and E_rot as LAMMPS' own compute ke / erotate/sphere printed them (17 digits)
    s = read_series_csv(tmp_path / "imp" / "series.csv")
    ref = np.loadtxt(run["series"])
    assert np.array_equal(s["step"], ref[:, 0].astype(int))
    assert np.allclose(s["E_trans"], ref[:, 2], rtol=1e-10, atol=0.0)
    assert np.allclose(s["E_rot"], ref[:, 3], rtol=1e-10, atol=1e-300)
    assert s["E_rot"][-1] > 0.0 and s["contacts"][1:].min() > 0 and s["max_overlap"][-1] > 0.0   # step 0: δ = 0
    assert np.all(np.isfinite(s["E_el"]))
    # cg of the imported run folder = cg of the dump itself
    from coupling.cg import coarse_grain
    kw = dict(fields="density,velocity", width=0.5, grid="z=0:4:9")
    a = coarse_grain([tmp_path / "imp"], **kw)
    b = coarse_grain([run["frames"]], dt=1e-4, contacts=run["frame_contacts"],
                     contact_columns=dict(i="c_gbprop[1]", j="c_gbprop[2]", fx="c_gbpair[2]", fy="c_gbpair[3]",
                                          fz="c_gbpair[4]"), **kw)
    assert a.nframes == b.nframes == STEPS // EVERY + 1
    for f in ("density", "velocity"):
        fa, fb = np.asarray(a.fields[f]), np.asarray(b.fields[f])
        assert fa.shape == fb.shape and np.nanmax(np.abs(fb)) > 0.0
        assert np.allclose(fa, fb, rtol=1e-12, atol=1e-12 * np.nanmax(np.abs(fb)), equal_nan=True)
    text = (tmp_path / "imp" / li.REPORT_NAME).read_text()
    assert "## Not mapped (0)" in text and "gran/hooke/history" in text


@needs_lmp
def test_null_check_damping_with_one_mass_fails(lammps_run, tmp_path, monkeypatch):
    """The physics comparison can fail: γ = γ_n · m (one particle's mass) instead of γ_n · m_eff."""
    scene, run = lammps_run
    monkeypatch.setattr(li._Import, "meff_pair", lambda self, a, b: self.mass_of_type[a][0])
    rep = _import(run, tmp_path / "wrong")
    wrong = load_scene(tmp_path / "wrong" / "scene.toml") if rep.scene_loads else None
    assert wrong is not None
    assert not _same(_physics(wrong, RENAME), _physics(scene, {}))
    assert wrong.interaction_for("type1", "type1").normal.damping == pytest.approx(4.0, rel=1e-14)


@needs_lmp
def test_input_script_instead_of_log(lammps_run, tmp_path):
    """The input script (its index variables substituted) gives the same scene as the log's echo."""
    scene, run = lammps_run
    rep = li.import_lammps(run["data"], tmp_path / "in", dumps=[run["frames"]], input=run["input"])
    assert rep.scene_loads and rep.unmapped == []
    assert _same(_physics(load_scene(tmp_path / "in" / "scene.toml"), RENAME), _physics(scene, {}))
    s = read_series_csv(tmp_path / "in" / "series.csv")
    assert np.all(np.isnan(s["contacts"])) and "no dump local" in rep.text()


@needs_lmp
def test_granular_pair_style_round_trip(tmp_path):
    """Unlike coefficients per species pair: the exporter writes pair_style granular (hooke ... damping
    velocity, tangential linear_history k_t x mu); the import inverts it exactly."""
    d = _scene_dict(tmp_path)
    rows = (tmp_path / "p.csv").read_text().splitlines()
    rows[0] += ",species"
    rows[1:] = [r + ("," + ("g" if k % 2 else "h")) for k, r in enumerate(rows[1:])]
    (tmp_path / "p.csv").write_text("\n".join(rows) + "\n")
    d["particles"] = {"file": "p.csv", "diameter": 1.0}
    d["species"].insert(1, {"name": "h", "density": 1.0})
    lin = {"law": "linear", "stiffness": 2e4, "damping": 3.0}
    tang = {"stiffness": 1e3, "damping": 1.5, "friction": 0.2}
    d["interactions"] += [{"species": ["g", "h"], "normal": lin, "tangential": tang},
                          {"species": ["h", "h"], "normal": lin, "tangential": tang},
                          {"species": ["h", "floor"], "normal": lin, "tangential": tang}]
    scene = scene_from_dict(d, base_dir=tmp_path)
    run = _run(tmp_path / "lmp", scene)
    assert "pair_style      granular" in Path(run["input"]).read_text()
    rep = _import(run, tmp_path / "imp")
    assert rep.scene_loads, rep.scene_error
    assert rep.unmapped == []
    imported = load_scene(tmp_path / "imp" / "scene.toml")
    rename = {"type1": "g", "type2": "h"}
    rename["wall_wall0_0"] = "floor"
    got, want = _physics(imported, rename), _physics(scene, {})
    want.pop("walls")
    walls = got.pop("walls")
    assert _same(got, want)
    assert {w[4] for w in walls} == {"floor"}
    s = read_series_csv(tmp_path / "imp" / "series.csv")
    assert np.allclose(s["E_trans"], np.loadtxt(run["series"])[:, 2], rtol=1e-10, atol=0.0)


# ------------------------------------------------------------------ refusals and the list of what is not mapped
def _tiny(tmp: Path, extra: str = "", units: str = "si") -> tuple[Path, Path]:
    data = tmp / "tiny.data"
    data.write_text("tiny\n\n2 atoms\n1 atom types\n\n0 4 xlo xhi\n0 4 ylo yhi\n0 4 zlo zhi\n\n"
                    "Atoms # sphere\n\n1 1 1.0 1.9098593171027443 1 1 1\n2 1 1.0 1.9098593171027443 3 1 1\n\n"
                    "Velocities\n\n1 1 0 0 0 0 0\n2 -1 0 0 0 0 0\n")
    inp = tmp / "in.tiny"
    inp.write_text(f"units {units}\natom_style sphere\nboundary p p f\nread_data tiny.data\n"
                   "pair_style gran/hooke 1e4 0 0 0 0 0\npair_coeff * *\n"
                   f"{extra}fix 2 all nve/sphere\ntimestep 1e-4\nrun 10\n")
    return data, inp


def test_unmappable_fixes_are_listed_with_their_reason(tmp_path):
    data, inp = _tiny(tmp_path, extra="fix 1 all langevin 1.0 1.0 0.1 12345\nregion r block 0 1 0 1 0 1\n"
                                       "fix mv all move linear 0.0 0.0 0.1\nfix 9 all wall/gran hooke 1e4 0 0 0 0 0 "
                                       "zcylinder 2.0\nboundary p p s\n")
    rep = li.import_lammps(data, tmp_path / "out", input=inp)
    listed = {line.split()[0] + " " + (line.split()[3] if line.startswith("fix") else ""): why
              for _, line, why in rep.unmapped}
    assert "fix langevin" in listed and "fix langevin: a thermostat" in listed["fix langevin"]
    assert "prescribed motion" in listed["fix move"]
    assert "fix move" in listed and "wall/gran" in " ".join(listed)
    assert "only axis-aligned planes" in listed["fix wall/gran"]
    assert any(line.startswith("region") for _, line, _ in rep.unmapped)
    assert any("shrink-wrapped" in why for _, _, why in rep.unmapped)
    text = (tmp_path / "out" / li.REPORT_NAME).read_text()
    assert "fix 1 all langevin 1.0 1.0 0.1 12345" in text and "fix mv all move linear" in text
    # the rest is mapped and the scene loads (the particles' own laws, no time-step issue)
    assert rep.scene_loads, rep.scene_error
    assert load_scene(tmp_path / "out" / "scene.toml").run.steps == 10


def test_units_metal_is_refused_and_missing_files_named(tmp_path):
    data, inp = _tiny(tmp_path, units="metal")
    with pytest.raises(ValueError, match=r"in.tiny:1: units metal cannot be imported.*allowed: si, lj"):
        li.import_lammps(data, tmp_path / "out", input=inp)
    assert not (tmp_path / "out").exists()                      # refused before anything is written
    with pytest.raises(FileNotFoundError, match=r"data file '.*nope.data' not found"):
        li.import_lammps(tmp_path / "nope.data", tmp_path / "out")
    with pytest.raises(FileNotFoundError, match=r"log file '.*log.nope' not found"):
        li.import_lammps(data, tmp_path / "out", log=tmp_path / "log.nope")
    data, inp = _tiny(tmp_path)
    li.import_lammps(data, tmp_path / "out", input=inp)
    with pytest.raises(ValueError, match=r"is not empty: give --force"):
        li.import_lammps(data, tmp_path / "out", input=inp)
    li.import_lammps(data, tmp_path / "out", input=inp, force=True)
    (tmp_path / "frames.lammpstrj").write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n0\n")
    with pytest.raises(ValueError, match=r"a LAMMPS dump file .*not a data file: give the data file"):
        li.import_lammps(tmp_path / "frames.lammpstrj", tmp_path / "o4")      # a dump given as the data file


def test_dump_without_velocities_and_masses_of_a_type_that_differ(tmp_path):
    """Missing velocity columns: E_trans is NaN and said so. Two masses in one type: the gran
    dashpot cannot be one γ, the pair style is listed, the scene does not load (no laws)."""
    data, inp = _tiny(tmp_path)
    (tmp_path / "d.lammpstrj").write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n"
                                          "0 4\n0 4\n0 4\nITEM: ATOMS id type x y z\n1 1 1 1 1\n2 1 3 1 1\n")
    rep = li.import_lammps(data, tmp_path / "out", dumps=[tmp_path / "d.lammpstrj"], input=inp)
    s = read_series_csv(tmp_path / "out" / "series.csv")
    assert np.isnan(s["E_trans"][0]) and "no velocities" in rep.text()
    text = data.read_text().replace("2 1 1.0 1.9098593171027443", "2 1 1.0 3.0")
    data.write_text(text)
    (tmp_path / "in.tiny").write_text(inp.read_text().replace("gran/hooke 1e4 0 0 0 0 0", "gran/hooke 1e4 0 10 0 0 0"))
    rep = li.import_lammps(data, tmp_path / "out2", input=inp)
    assert any(line.startswith("pair_style") and "different masses" in why for _, line, why in rep.unmapped)
    assert any("densities" in cmd for _, cmd, _ in rep.unmapped)
    assert not rep.scene_loads and "does NOT load" in rep.text()


def test_cli_import_lammps(tmp_path, capsys):
    from coupling.cli import main
    data, inp = _tiny(tmp_path, extra="fix 1 all langevin 1.0 1.0 0.1 12345\n")
    assert main(["import", "lammps", str(data), "--out", str(tmp_path / "out"), "--input", str(inp)]) == 0
    out = capsys.readouterr().out
    assert "## Not mapped (1)" in out and "langevin" in out and "wrote scene:" in out
    assert main(["import", "lammps", str(tmp_path / "nope.data"), "--out", str(tmp_path / "o2")]) == 2
    assert "data file" in capsys.readouterr().err
    data, inp = _tiny(tmp_path, units="real")
    assert main(["import", "lammps", str(data), "--out", str(tmp_path / "o3"), "--input", str(inp)]) == 2
    assert "units real cannot be imported" in capsys.readouterr().err
    assert main(["import", "lammps", str(data), "--out", str(tmp_path / "out"), "--input", str(inp)]) == 2
    assert "--force" in capsys.readouterr().err


@needs_lmp
def test_import_of_a_run_lammps_folder_equals_that_folder(lammps_run, tmp_path):
    """`grainbridge run --on lammps` and `grainbridge import lammps` of its LAMMPS files write the same
    series and snapshots: one frames adapter and row function for both."""
    from dem.io import read_vtu
    from dem.lammps import FRAME_CONTACTS_NAME, FRAMES_NAME, run_lammps
    scene, _ = lammps_run
    run_lammps(scene, tmp_path / "rl")
    w = tmp_path / "rl" / "lammps"
    rep = li.import_lammps(w / "scene.data", tmp_path / "imp", dumps=[w / FRAMES_NAME],
                           local_dumps=[w / FRAME_CONTACTS_NAME], log=w / "log.lammps")
    assert rep.scene_loads and rep.unmapped == []
    a, b = read_series_csv(tmp_path / "rl" / "series.csv"), read_series_csv(tmp_path / "imp" / "series.csv")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    for f in sorted((tmp_path / "rl" / "snapshots").glob("*.vtu")):
        pa, da, la, ca = read_vtu(f)
        pb, db, lb, cb = read_vtu(tmp_path / "imp" / "snapshots" / f.name)
        assert np.array_equal(pa, pb) and np.array_equal(la, lb)
        assert da.keys() == db.keys() and all(np.array_equal(da[k], db[k]) for k in da)
        assert ca.keys() == cb.keys() and all(np.array_equal(ca[k], cb[k]) for k in ca)


@needs_lmp
def test_2d_disks_round_trip(tmp_path):
    """Disks: LAMMPS' densities (mass = rho 4/3 pi r^3 even in 2D) give back one species density and
    our disk masses (pi a^2 rho); nve/sphere disc and enforce2d map; two planes of one axis."""
    (tmp_path / "d.csv").write_text("x,y,vx,vy,wz,diameter\n2,5,1,0.2,3,1.0\n4,5,-1,0,-1,0.8\n"
                                    "6,2,0,0.5,0.5,1.2\n8,8,0.3,-0.4,0,1.0\n")
    law = {"law": "linear", "stiffness": 1e4, "damping": 0.0}
    tang = {"stiffness": 1e3, "damping": 0.0, "friction": 0.3}
    d = {"scene": {"name": "disks", "dimension": 2, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0], "upper": [10.0, 10.0], "periodic": [True, False], "gravity": [0.0, -1.0]},
         "species": [{"name": "g", "density": 1.0}, {"name": "wall", "density": 1.0}],
         "particles": {"file": "d.csv", "species": "g"},
         "walls": [{"kind": "plane", "point": [0.0, 0.0], "normal": [0.0, 1.0], "species": "wall"},
                   {"kind": "plane", "point": [0.0, 10.0], "normal": [0.0, -1.0], "species": "wall"}],
         "interactions": [{"species": ["g", "g"], "normal": law, "tangential": tang},
                          {"species": ["g", "wall"], "normal": law, "tangential": tang}],
         "run": {"dt": 1e-4, "steps": STEPS, "skin": 0.1},
         "output": {"series_every": EVERY, "snapshots_every": EVERY}}
    scene = scene_from_dict(d, base_dir=tmp_path)
    run = _run(tmp_path / "lmp", scene)
    rep = _import(run, tmp_path / "imp")
    assert rep.scene_loads and rep.unmapped == []
    imported = load_scene(tmp_path / "imp" / "scene.toml")
    rename = {"type1": "g", "wall_wall0": "wall", "wall_wall1": "wall"}
    got, want = _physics(imported, rename), _physics(scene, {})
    assert _same(got, want)            # both walls map to "wall": their laws are the same entry
    assert np.allclose(imported.particles.mass, scene.particles.mass, rtol=1e-15, atol=0.0)
    s, ref = read_series_csv(tmp_path / "imp" / "series.csv"), np.loadtxt(run["series"])
    assert np.allclose(s["E_trans"], ref[:, 2], rtol=1e-10, atol=0.0) and s["E_rot"][0] > 0.0
    assert np.allclose(s["E_rot"], ref[:, 3], rtol=1e-10, atol=0.0)


@needs_lmp
def test_hertz_round_trip(tmp_path):
    """pair_style granular hertz k_n e' damping tsuji (Hertz.lammps_granular) inverted: E* = 3/4 k_n and
    r from D = alpha(e') = sqrt(5)|beta(r)|, so the force law (E*, r) is the original's."""
    (tmp_path / "two.csv").write_text("id,x,y,z,vx,vy,vz\n1,2.0,3.0,3.0,1.0,0.0,0.0\n2,3.0,3.0,3.0,-1.0,0.0,0.0\n")
    d = {"scene": {"name": "hz", "dimension": 3, "engine": "soft", "seed": 1},
         "domain": {"lower": [0.0, 0.0, 0.0], "upper": [6.0, 6.0, 6.0], "periodic": [True, True, True],
                    "gravity": [0.0, 0.0, 0.0]},
         "species": [{"name": "g", "density": 1.9098593171027443}],
         "particles": {"file": "two.csv", "species": "g", "diameter": 1.0},
         "interactions": [{"species": ["g", "g"], "normal": {"law": "hertz", "youngs_modulus": 1e7,
                                                               "poisson_ratio": 0.3, "restitution": 0.5},
                           "tangential": {"stiffness": 1e3, "damping": 0.0, "friction": 0.3}}],
         "run": {"dt": 1e-5, "steps": STEPS, "skin": 0.1},
         "output": {"series_every": EVERY, "snapshots_every": EVERY}}
    scene = scene_from_dict(d, base_dir=tmp_path)
    run = _run(tmp_path / "lmp", scene)
    assert "hertz" in Path(run["input"]).read_text()
    rep = _import(run, tmp_path / "imp")
    assert rep.scene_loads and rep.unmapped == [], (rep.scene_error, rep.unmapped)
    assert any("poisson_ratio = 0" in n for n in rep.notes)
    got = load_scene(tmp_path / "imp" / "scene.toml").interaction_for("type1", "type1")
    want = scene.interactions[0]
    assert got.normal.law == "hertz"
    assert got.normal.effective_modulus == pytest.approx(want.normal.effective_modulus, rel=1e-12)
    assert got.normal.restitution == pytest.approx(0.5, rel=1e-12)
    assert (got.tangential.stiffness, got.tangential.damping, got.tangential.friction) == (1e3, 0.0, 0.3)
    s, ref = read_series_csv(tmp_path / "imp" / "series.csv"), np.loadtxt(run["series"])
    assert np.allclose(s["E_trans"], ref[:, 2], rtol=1e-10, atol=0.0) and s["contacts"].max() == 1


@needs_lmp
def test_data_and_dumps_only(lammps_run, tmp_path):
    """Without log or input: the particles, the box and the dump's periodic axes are imported, the
    series still has LAMMPS' energies, and the report says the scene cannot load (no laws, no dt)."""
    scene, run = lammps_run
    rep = li.import_lammps(run["data"], tmp_path / "imp", dumps=[run["frames"]], local_dumps=[run["frame_contacts"]])
    assert not rep.scene_loads and "dt" in rep.scene_error
    assert any("box flags (pp pp ff)" in n for n in rep.notes)
    text = (tmp_path / "imp" / "scene.toml").read_text()
    assert text.startswith("# scene written by grainbridge import lammps; it does not load")
    s = read_series_csv(tmp_path / "imp" / "series.csv")
    assert np.allclose(s["E_trans"], np.loadtxt(run["series"])[:, 2], rtol=1e-10, atol=0.0)
    assert np.all(np.isnan(s["E_el"])) and np.array_equal(s["t"], s["step"])
    # the local dump's c_gbprop/c_gbpair columns are named by the input's computes, unknown here
    assert np.all(np.isnan(s["contacts"][1:])) and "are not found: no contacts" in rep.text()
    assert (tmp_path / "imp" / "particles.pvd").exists()


def test_granular_models_that_do_not_map_are_listed(tmp_path):
    """A granular pair_coeff with rolling resistance is listed, and the pair loses the law of the
    earlier '* *' line: the scene then says it cannot load instead of running without rolling."""
    data, inp = _tiny(tmp_path)
    inp.write_text(inp.read_text().replace(
        "pair_style gran/hooke 1e4 0 0 0 0 0\npair_coeff * *\n",
        "pair_style granular\npair_coeff * * hooke 1e4 0.0 damping velocity tangential linear_nohistory 0 0\n"
        "pair_coeff 1 1 hooke 1e4 0.5 damping velocity tangential linear_history 1e3 0 0.3 rolling sds 1 1 1\n"))
    rep = li.import_lammps(data, tmp_path / "out", input=inp)
    why = {line.split()[0] + line.split()[1]: w for _, line, w in rep.unmapped}
    assert "'rolling'" in why["pair_coeff1"] and "not mapped" in why["pair_coeff1"]
    assert any("no mapped law" in w for w in why.values())
    assert not rep.scene_loads and "no entry for the species pair" in rep.scene_error


def test_changes_between_runs_are_listed(tmp_path):
    data, inp = _tiny(tmp_path)
    inp.write_text(inp.read_text() + "fix 3 all viscous 0.1\ntimestep 2e-4\nrun 5\n")
    rep = li.import_lammps(data, tmp_path / "out", input=inp)
    after = [line for _, line, why in rep.unmapped if why.startswith("after a run")]
    assert after == ["fix 3 all viscous 0.1", "timestep 2e-4"]
    sc = load_scene(tmp_path / "out" / "scene.toml")
    assert sc.run.steps == 15 and sc.run.dt == 1e-4


@needs_lmp
def test_fixed_particles_round_trip(tmp_path):
    """The exporter's fixed particles (fix freeze + fix move rotate / linear, nve/sphere on the free
    group) import back as fixed species with the same motion, the contact law of a free–fixed pair
    with m_eff = the free particle's mass (k and γ of the (r, t_c) law at m_eff = m = 1), and the
    series of run_lammps bit for bit (energies of the free particles only)."""
    import math
    from conftest import RHO_UNIT_MASS  # noqa: F401  (the scene's unit-mass density)
    from test_fixed import TC, R, fixed_scene, ring
    from dem.lammps import FRAME_CONTACTS_NAME, FRAMES_NAME, run_lammps
    from dem import species as dsp
    xr = ring(16, 2.0)
    x = np.vstack([xr, [[0.95, 0.0, 0.0]]])           # a ball inside the turning ring, 0.05 from it
    v = np.zeros_like(x)
    v[-1] = [1.0, 0.3, 0.0]
    motion = {"angular_velocity": [0.0, 0.0, 0.7], "rotation_center": [0.0, 0.0, 0.0]}
    for name, mot in (("rot", motion), ("lin", {"velocity": [0.1, -0.2, 0.05]})):
        sc = fixed_scene(tmp_path, x, v, ["glued"] * 16 + ["grain"], mot, steps=600, name=f"{name}.csv")
        run_lammps(sc, tmp_path / name)
        w = tmp_path / name / "lammps"
        rep = li.import_lammps(w / "scene.data", tmp_path / f"{name}-imp", dumps=[w / FRAMES_NAME],
                               local_dumps=[w / FRAME_CONTACTS_NAME], log=w / "log.lammps")
        assert rep.scene_loads, rep.scene_error
        assert not [u for u in rep.unmapped if "freeze" in u[1] or "move" in u[1] or "nve/sphere" in u[1]], \
            rep.unmapped
        imp = load_scene(tmp_path / f"{name}-imp" / "scene.toml")
        fx = imp.species[1].fixed
        assert imp.species[0].fixed is None and fx is not None
        if name == "rot":
            assert np.allclose(fx.angular_velocity, [0.0, 0.0, 0.7], rtol=1e-12, atol=0.0)
            assert np.allclose(fx.rotation_center, [0.0, 0.0, 0.0], atol=0.0)
        else:
            assert np.array_equal(fx.velocity, [0.1, -0.2, 0.05])
        k, g = dsp.stiffness_damping_per_meff(R, TC)
        it = [i for i in imp.interactions if set(i.species) == {"type1", "type2"}][0]
        assert it.normal.stiffness == pytest.approx(k * 1.0, rel=1e-12)       # m_eff = the ball's mass 1
        assert it.normal.damping == pytest.approx(g * 1.0, rel=1e-12)
        a = read_series_csv(tmp_path / name / "series.csv")
        b = read_series_csv(tmp_path / f"{name}-imp" / "series.csv")
        assert all(np.array_equal(a[c], b[c]) for c in a)
        assert a["contacts"].max() > 0                # the ball met the ring
