"""Every demo runs (small) and says where its pictures are."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coupling.cli import main
from coupling.compare import fit_haff_tau
from dem.io import read_series_csv

ROOT = Path(__file__).resolve().parent.parent


def test_demo_cooling_quick(tmp_path, capsys):
    assert main(["demo", "cooling", "--quick", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "cooling.png") in out and str(tmp_path / "cooling.csv") in out
    png = (tmp_path / "cooling.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    s = read_series_csv(tmp_path / "cooling.csv")
    assert list(s) == ["t", "E_haff", "E_soft", "E_event", "E_continuum"]
    assert s["E_soft"][0] == 1.0 and s["E_haff"][0] == 1.0 and s["E_event"][0] == 1.0
    assert s["E_continuum"][0] == 1.0
    # the continuum model's homogeneous reduction (numerical Haff ODE with the Lun Γ) is Haff's law
    # with the Enskog τ (case 18 cross-check), to the ODE tolerance
    assert np.max(np.abs(s["E_continuum"] / s["E_haff"] - 1)) < 1e-7
    assert "continuum (homogeneous reduction" in out
    # the curves are Haff's law with a τ within 5 % of Enskog's (both engines: ~3–4 % slower)
    tau_enskog = 7.790363
    assert abs(fit_haff_tau(s["t"], s["E_soft"]) / tau_enskog - 1) < 0.05
    assert abs(fit_haff_tau(s["t"], s["E_event"]) / tau_enskog - 1) < 0.05
    assert np.max(np.abs(s["E_event"] / s["E_soft"] - 1)) < 0.05
    assert np.allclose(s["E_haff"], (1 + s["t"] / tau_enskog) ** -2, rtol=1e-6)
    assert (tmp_path / "cooling_clusters.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_script_runs(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "cooling.py"), "--quick", "--out", str(tmp_path)],
                       capture_output=True, text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "picture:" in r.stdout and (tmp_path / "cooling.png").exists()


def _demo(name):
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"demo_{name}", ROOT / "demos" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_demo_restitution_quick(tmp_path, capsys):
    """Three normal laws: linear and Hertz flat at r = 0.7, Luding rebound–stick–rebound, each
    point within 0.01 of its closed form (validation cases 1, 6, 11)."""
    rows = _demo("restitution").main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert str(tmp_path / "restitution.png") in out
    assert (tmp_path / "restitution.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (tmp_path / "restitution.csv").read_text().splitlines()[0]
    assert header == "law,v,e_dem,e_theory"
    assert len(rows) == 12 and max(abs(r[2] - r[3]) for r in rows) < 0.01
    lud = [r for r in rows if r[0] == "luding"]
    assert lud[0][2] > 0.5 and lud[2][2] == 0.0 and lud[3][2] > 0.5    # rebound, stick, rebound


def test_demo_agglomerate_quick(tmp_path, capsys):
    """Attraction + dissipation: the cohesive gas cools and its particles gather into clusters."""
    rows = _demo("agglomerate").main(["--quick", "--out", str(tmp_path)])
    assert str(tmp_path / "agglomerate.png") in capsys.readouterr().out
    assert (tmp_path / "agglomerate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t, e, nclusters, largest = zip(*rows)
    assert nclusters[0] == 150 and largest[0] == 1                    # a gas of single particles
    assert e[-1] < 0.5 and nclusters[-1] < 0.85 * 150 and max(largest) >= 3


def test_demo_walls_quick(tmp_path, capsys):
    """Walls as geometry: the servo lid comes to rest carrying σL and the floor carries σL plus the
    weight (force balance, to 0.1 %; measured 1e-5 and 1e-4); the drum, spinning anticlockwise,
    tilts its bed up on the rising side (+x) at an angle of repose of a frictional disk bed
    (20–45°; measured 34.7°). A lid without control (its load 0) or a smooth still drum (angle
    near 0) fails."""
    r = _demo("walls").main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    for png in ("servo.png", "drum.png"):
        assert str(tmp_path / png) in out
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = r["servo"]
    assert abs(s["lid"] / s["target"] - 1) < 1e-3
    assert abs(s["floor"] / (s["target"] + s["weight"]) - 1) < 1e-3
    assert (tmp_path / "servo.csv").read_text().splitlines()[0] == "t,lid_load,floor_load,lid_y"
    assert (tmp_path / "servo_run" / "particles.pvd").exists() and (tmp_path / "drum_run" / "particles.pvd").exists()
    assert 20.0 < r["drum"]["angle"] < 45.0


@pytest.mark.parametrize("name", ["agglomerate", "cg_settle", "cooling", "couette", "kinetic_continuum",
                                  "restitution", "walls"])
def test_demo_refuses_a_file_as_out(name, tmp_path, capsys):
    """A demo's --out naming an existing file: argparse's usage error (exit 2) before anything
    runs, the file untouched."""
    f = tmp_path / "afile"
    f.write_text("keep")
    with pytest.raises(SystemExit) as e:
        _demo(name).main(["--quick", "--out", str(f)])
    assert e.value.code == 2 and "is an existing file" in capsys.readouterr().err
    assert f.read_text() == "keep"
