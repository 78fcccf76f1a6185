"""The settle scene (N = 10000) with grainbridge and with LAMMPS: packing and surface height.

    PYTHONPATH=. /usr/bin/python3 benchmarks/settle_compare.py [--threads 2] [--ranks 2] [--steps 75000]

Runs the reference scene settle_n10000 (the whole 75000 steps unless --steps) with grainbridge and
benchmarks/peers/lammps/settle.in (same initial state, from the peers' gen_init.py, with a
``final`` dump), then analyses both with the *same code*: the functions of
benchmarks/peers/tools/analyze.py (imported, not modified; ``cmd_settle`` itself is called on
both and its printout kept). For grainbridge the script writes what LAMMPS writes: a time series
every 250 steps (step t E_trans E_rot <z> z_max contacts-per-atom-sum, as settle.in's ave/time) and
a final ``dump custom`` (dem.lammps.write_dump).

Printed: for both codes the bulk volume fraction (slab 2 < z < 12), the surface height (mean over
10x10 columns of the highest particle top), <z>, the settling time and contacts per particle, and
the relative differences grainbridge/LAMMPS - 1 (target |diff| < 1 %).
Writes benchmarks/work/settle_compare.{json,md}; run files in benchmarks/work/settle/.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from argparse import Namespace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
PEERS = Path(os.environ.get("GRAINBRIDGE_PEERS", Path(__file__).resolve().parent / "peers"))
PY = "/usr/bin/python3" if Path("/usr/bin/python3").exists() else sys.executable
N = 10000
EVERY = 250


def load_analyze():
    spec = importlib.util.spec_from_file_location("peers_analyze", PEERS / "tools" / "analyze.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def settle_numbers(analyze, ts: Path, final: Path) -> dict:
    """analyze.cmd_settle on (ts, final), its printout, and the numbers parsed from it."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        analyze.cmd_settle(Namespace(ts=str(ts), final=str(final), n=N, threshold=1e-3))
    text = buf.getvalue()

    def grab(pattern):
        m = re.search(pattern, text)
        return float(m.group(1)) if m else float("nan")

    return dict(text=text,
                phi_bulk=grab(r"phi_bulk \(slab 2<z<12\) = ([0-9.eE+-]+|nan)"),
                surface=grab(r"surface height \(10x10 columns\) = ([0-9.eE+-]+)"),
                surface_sd=grab(r"surface height \(10x10 columns\) = [0-9.eE+-]+ \+- ([0-9.eE+-]+)"),
                zavg=grab(r"<z> = ([0-9.eE+-]+)"),
                ztop=grab(r"z_top\(max\) = ([0-9.eE+-]+)"),
                h_eq=grab(r"H_eq = N V_p/\(A phi_bulk\) = ([0-9.eE+-]+)"),
                t_settle=grab(r"t_s = ([0-9.eE+-]+|nan)"),
                contacts_per_particle=grab(r"contacts/particle = ([0-9.eE+-]+)"),
                ekin_end=grab(r"E_kin\(trans\+rot\) at end = ([0-9.eE+-]+)"),
                vmax_end=grab(r"max \|v\| at end = ([0-9.eE+-]+)"))


def run_grainbridge(work: Path, steps: int, threads: int) -> dict:
    """Runs in this process (NUMBA_NUM_THREADS is set by main() before numba is imported)."""
    from dem import Simulation, load_scene, reference_scene
    from dem.lammps import write_dump
    sc = load_scene(reference_scene("settle_n10000")).with_steps(steps)
    t0 = time.perf_counter()
    Simulation(sc, threads=threads).advance(10)          # load (or compile) the kernels: not timed
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = Simulation(sc, threads=threads)
    ts = work / "settle_grainbridge.ts"
    rows = []

    def sample():
        p = sim.state
        et = 0.5 * float(np.sum(p.mass * np.einsum("ij,ij->i", p.v, p.v)))
        er = 0.5 * float(np.sum(p.inertia * np.einsum("ij,ij->i", p.omega, p.omega)))
        c = sim.contacts()
        if isinstance(c, dict):              # {"ij", "force", "branch", "kind"}: kind 0 = particle pair
            npairs = int(np.count_nonzero(np.asarray(c["kind"]) == 0))
        else:                                # older API: (pairs, forces), particle pairs only
            npairs = len(c[0])
        # as LAMMPS compute contact/atom summed over atoms: 2 per touching pair, walls not counted
        rows.append((sim.step_count, sim.time, et, er, float(p.x[:, 2].mean()), float(p.x[:, 2].max()),
                     2.0 * npairs))

    sample()
    while sim.step_count < steps:
        sim.advance(min(EVERY, steps - sim.step_count))
        sample()
    wall = time.perf_counter() - t0
    with open(ts, "w") as f:
        f.write("# grainbridge settle_n10000, written by benchmarks/settle_compare.py like settle.in's ave/time\n"
                "# step v_t c_ke c_rot c_zavg c_zmax c_cnsum\n")
        for r in rows:
            f.write(f"{r[0]} {r[1]:.10g} {r[2]:.10g} {r[3]:.10g} {r[4]:.10g} {r[5]:.10g} {r[6]:.10g}\n")
    final = work / "settle_grainbridge.final"
    write_dump(final, sim.step_count, sim.state, sc.lower, sc.upper, sc.periodic)
    return dict(ts=ts, final=final, wall=wall, first=t_first, pst=N * steps / wall, threads=threads,
                rebuilds=sim.rebuilds)


def run_lammps(work: Path, steps: int, ranks: int) -> dict:
    exe = shutil.which("lmp")
    if exe is None:
        subprocess.run(["apt-get", "install", "-y", "-qq", "lammps"], check=True,
                       env=dict(os.environ, DEBIAN_FRONTEND="noninteractive"))
        exe = shutil.which("lmp")
    data = work / f"settle_n{N}.data"
    if not data.exists():
        subprocess.run([PY, str(PEERS / "tools" / "gen_init.py"), "settle", "--n", str(N), "--out-dir",
                        str(work)], check=True)
    ts, final, log = work / "settle_lammps.ts", work / "settle_lammps.final", work / "log.settle_lammps"
    args = [exe, "-in", str(PEERS / "lammps" / "settle.in"), "-var", "n", str(N), "-var", "steps", str(steps),
            "-var", "data", str(data), "-var", "out", str(ts), "-var", "final", str(final),
            "-log", str(log), "-screen", "none"]
    if ranks > 1:
        args = ["mpirun", "--allow-run-as-root", "-np", str(ranks)] + args
    t0 = time.perf_counter()
    subprocess.run(args, check=True, cwd=work, env=dict(os.environ, OMP_NUM_THREADS="1"))
    wall = time.perf_counter() - t0
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs", log.read_text())
    return dict(ts=ts, final=final, wall=wall, loop=float(m[-1][0]), ranks=ranks,
                cmd=" ".join(args), data=data)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=75000, help="default: the whole run (75000)")
    ap.add_argument("--threads", type=int, default=2, help="grainbridge threads (default 2)")
    ap.add_argument("--ranks", type=int, default=2, help="LAMMPS MPI ranks (default 2)")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"))
    a = ap.parse_args(argv)
    os.environ["NUMBA_NUM_THREADS"] = str(a.threads)
    work = Path(a.work).resolve() / "settle"
    work.mkdir(parents=True, exist_ok=True)
    analyze = load_analyze()
    head = subprocess.run(["git", "-C", str(REPO), "log", "-1", "--format=%h"], capture_output=True,
                          text=True).stdout.strip()
    label = head or time.strftime("working tree of %Y-%m-%d %H:%M")

    lm = run_lammps(work, a.steps, a.ranks)
    print(f"LAMMPS ({a.ranks} rank(s)): {a.steps} steps, loop {lm['loop']:.1f} s", flush=True)
    gb = run_grainbridge(work, a.steps, a.threads)
    print(f"grainbridge ({a.threads} thread(s)): {a.steps} steps, {gb['wall']:.1f} s "
          f"(with the sampling every {EVERY} steps; kernel load/compile before it {gb['first']:.1f} s)", flush=True)

    res = {"meta": dict(label=label, time=time.strftime("%Y-%m-%d %H:%M:%S"), steps=a.steps,
                        threads=a.threads, ranks=a.ranks, lammps_cmd=lm["cmd"])}
    for code, r in (("grainbridge", gb), ("lammps", lm)):
        res[code] = settle_numbers(analyze, r["ts"], r["final"])
        print(f"\n== {code} (analyze.py cmd_settle)\n{res[code]['text']}", end="")
    keys = [("phi_bulk", "bulk volume fraction φ (slab 2 < z < 12)", "{:.4f}"),
            ("surface", "surface height (10×10 columns)", "{:.4f}"),
            ("zavg", "<z>", "{:.4f}"),
            ("h_eq", "H_eq = N V_p / (A φ_bulk)", "{:.4f}"),
            ("contacts_per_particle", "contacts per particle", "{:.3f}"),
            ("t_settle", "settling time t_s (E_kin running mean < 1e-3 N m g d)", "{:g}")]
    L = [f"Settle N = 10000, {a.steps} steps (t = {a.steps * 4e-4:g}); grainbridge {label}, {a.threads} "
         f"thread(s); LAMMPS 29 Sep 2021, {a.ranks} rank(s); both analysed with analyze.py cmd_settle.", "",
         "| quantity | grainbridge | LAMMPS | grainbridge/LAMMPS − 1 |", "|---|---|---|---|"]
    diffs = {}
    for k, name, f in keys:
        g, l = res["grainbridge"][k], res["lammps"][k]
        d = g / l - 1 if (l and math.isfinite(g) and math.isfinite(l)) else float("nan")
        diffs[k] = d
        L.append(f"| {name} | {f.format(g)} | {f.format(l)} | {d:+.2%} |")
    res["rel_diff"] = diffs
    ok = abs(diffs["phi_bulk"]) < 0.01 and abs(diffs["surface"]) < 0.01
    L += ["", f"Target |difference| < 1 % for φ_bulk and the surface height: "
              f"{'met' if ok else 'NOT met'} (φ {diffs['phi_bulk']:+.2%}, surface {diffs['surface']:+.2%})."]
    md = "\n".join(L) + "\n"
    out = Path(a.work).resolve()
    (out / "settle_compare.md").write_text(md)
    (out / "settle_compare.json").write_text(json.dumps(res, indent=1, default=str))
    print()
    print(md)
    print(f"wrote {out / 'settle_compare.md'} and {out / 'settle_compare.json'}")


if __name__ == "__main__":
    main()
