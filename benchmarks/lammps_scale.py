"""The cooling scene at 10^5 and 10^6 particles: grainbridge's native threads against LAMMPS ranks.

    PYTHONPATH=. /usr/bin/python3 benchmarks/lammps_scale.py            # the full run (see docs/lammps-scale.md)
    PYTHONPATH=. /usr/bin/python3 benchmarks/lammps_scale.py --quick    # smoke test: N = 20000, 1 repeat

Scene: the bundled cooling reference scene (dem/data/scenes/cooling_n20000.toml: frictionless
linear spring-dashpot spheres, d = 1, m = 1, volume fraction 0.25, periodic cube, dt = 1e-4),
scaled to N particles at the same volume fraction (box edge L0 (N/N0)^(1/3)); the laws, time step
and skin are the reference scene's. Initial state: a jittered simple-cubic lattice (spacing > d,
jitter < (spacing - d)/2 along each axis, so no two spheres overlap), a random subset of its sites
in random order; Gaussian velocities with zero momentum scaled to sum |v|^2 = N. Written once per
size as WORK/scale_n<N>/scene.toml + particles.csv: both back ends load that file.

Back ends, each run a fresh process:
  native   dem.Simulation(scene, threads=T).advance(steps), NUMBA_NUM_THREADS=T
  LAMMPS   the input of dem.lammps.export_lammps (what `grainbridge run --on lammps` runs, without
           its frame dumps: the series file only), `lmp` or `mpirun -np R lmp`, OMP_NUM_THREADS=1

Rate: particle-steps/s of the loop from the difference of a long and a short run,
N (steps_long - steps_short) / (t_long - t_short), with t the run loop's own timer (LAMMPS' "Loop
time" from its log, the wall time of advance() natively), so what both do once per run (start-up,
first neighbour list, loading compiled kernels) drops out. Repeats are interleaved (every engine
and core count once, then the next repeat) and the median is reported. Memory: max RSS of each
process (native: getrusage in the worker; LAMMPS: /usr/bin/time -f %M around each rank, summed).

Physics check while timing: E_trans at the end of each run, native against LAMMPS at the same
number of steps. The two integrators damp with different velocities (LAMMPS' velocity Verlet the
half-step one, docs/lammps.md "Time discretisation"), so E_trans differs by ~1e-5 relative after
1000 steps, and the energy dissipated since step 0 by ~1e-3 relative; that second number is the
check: another scene (volume fraction, laws, time step) changes the dissipation at order 1, and the
script flags a difference above 1e-2.

Writes WORK/lammps_scale.json and WORK/lammps_scale.md (WORK: --work, default benchmarks/work).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from dem_throughput import (PY, REPO, SCENES, check_same_start, code_version, ensure_lmp, env_for,  # noqa: E402
                            last_loop_time, lmp_version, load_cols, machine_info)

BASE_SCENE = SCENES / "cooling_n20000.toml"
TIME = "/usr/bin/time"
QUICK = dict(sizes=[20000], repeats=1, short=500, long=1500)
#: default steps: short and long runs of 3e8 and 1e9 particle-steps (1e6: 300 and 1000 steps;
#: 1e5: 3000 and 10000), i.e. about 10-60 s per long run on one core at 1e6
PST_SHORT, PST_LONG = 3e8, 1e9
#: native vs LAMMPS, energy dissipated since step 0: ~1e-3 apart from the integrators alone
LOSS_TOL = 1e-2


# ---------------------------------------------------------------------------------------- the scene
def scaled_steps(n: int, pst: float) -> int:
    return max(10, int(round(pst / n, -1 if pst / n >= 100 else 0)))


def build_scene(n: int, folder: Path, series_every: int, steps: int) -> tuple[Path, dict]:
    """WORK/scale_n<n>/scene.toml + particles.csv: the reference cooling scene with n particles."""
    import numpy as np
    import tomllib
    import tomli_w
    base = tomllib.loads(BASE_SCENE.read_text())
    n0 = sum(1 for s in (BASE_SCENE.parent / base["particles"]["file"]).read_text().splitlines()
             if s.strip() and not s.startswith("#")) - 1
    lo = np.array(base["domain"]["lower"], dtype=float)
    edge0 = float(base["domain"]["upper"][0] - lo[0])
    edge = edge0 * (n / n0) ** (1.0 / 3.0)
    d = float(base["particles"]["diameter"])
    m = max(1, round(n ** (1.0 / 3.0)))
    while m ** 3 < n:
        m += 1
    a = edge / m
    if not a > d:
        raise SystemExit(f"N = {n}: lattice spacing {a:.4f} <= d = {d}; the volume fraction is too high")
    seed = int(base["scene"]["seed"]) + n
    rng = np.random.default_rng(seed)
    sites = rng.choice(m ** 3, size=n, replace=False)          # a random subset, in random order
    ijk = np.stack(np.unravel_index(sites, (m, m, m)), axis=1).astype(float)
    jit = 0.5 * (a - d) * (1.0 - 1e-6)
    x = lo + (ijk + 0.5) * a + rng.uniform(-jit, jit, size=(n, 3))
    v = rng.standard_normal((n, 3))
    v -= v.mean(axis=0)
    v *= math.sqrt(n / float(np.sum(v * v)))
    folder.mkdir(parents=True, exist_ok=True)
    phi = n * math.pi / 6.0 * d ** 3 / edge ** 3
    with open(folder / "particles.csv", "w") as f:
        f.write(f"# grainbridge benchmarks/lammps_scale.py: cooling scene N={n} phi={phi:.6g} L={edge!r} "
                f"seed={seed}; jittered simple-cubic lattice m={m} spacing={a!r}\n")
        f.write("id,x,y,z,vx,vy,vz\n")
        np.savetxt(f, np.column_stack([np.arange(1, n + 1), x, v]), delimiter=",",
                   fmt=["%d"] + ["%.17g"] * 6)
    sc = dict(base)
    sc["scene"] = dict(base["scene"], name=f"cooling-scale-n{n}", seed=seed)
    sc["domain"] = dict(base["domain"], upper=[float(lo[k] + edge) for k in range(3)])
    sc["particles"] = dict(base["particles"], file="particles.csv")
    sc["run"] = dict(base["run"], steps=int(steps))
    sc["output"] = dict(base["output"], series_every=int(series_every), snapshots_every=0, checkpoint_every=0)
    toml = folder / "scene.toml"
    toml.write_text(f"# {BASE_SCENE.name} scaled to N = {n} at the same volume fraction "
                    f"(benchmarks/lammps_scale.py)\n" + tomli_w.dumps(sc))
    return toml, dict(n=n, n0=n0, edge=edge, phi=phi, lattice=m, spacing=a, seed=seed)


# ---------------------------------------------------------------------------------------- runs
def worker(spec: dict) -> dict:
    """One native run, in a fresh process with NUMBA_NUM_THREADS set by the caller."""
    t0 = time.perf_counter()
    from dem import Simulation, load_scene
    t1 = time.perf_counter()
    sc = load_scene(spec["toml"]).with_steps(spec["steps"])
    t2 = time.perf_counter()
    sim = Simulation(sc, threads=spec["threads"])
    t3 = time.perf_counter()
    sim.advance(spec["steps"])
    t4 = time.perf_counter()
    row = sim.diagnostics()
    return dict(import_time=t1 - t0, load_time=t2 - t1, setup_time=t3 - t2, loop_time=t4 - t3,
                step=sim.step_count, rebuilds=sim.rebuilds, E_trans=row["E_trans"], contacts=row["contacts"],
                team=bool(getattr(sim, "_team", True)),
                rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)


def run_native(toml: Path, threads: int, steps: int) -> dict:
    spec = dict(toml=str(toml), steps=steps, threads=threads)
    t0 = time.perf_counter()
    p = subprocess.run([PY, str(Path(__file__).resolve()), "--worker", json.dumps(spec)],
                       capture_output=True, text=True, env=env_for(threads))
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"native worker failed ({spec}):\n{p.stderr[-3000:]}")
    res = json.loads(p.stdout.strip().splitlines()[-1])
    if res["step"] != steps:
        raise RuntimeError(f"native worker ran {res['step']} steps, expected {steps}")
    res.update(engine="native", cores=threads, steps=steps, process_wall=wall)
    return res


def lammps_command(input_path: str, ranks: int, exe: str) -> list[str]:
    """The command `grainbridge run --on lammps --ranks R` runs (dem.lammps._run_command)."""
    try:
        from dem.lammps import _run_command
    except ImportError:                          # renamed since: the same command, spelt out
        root = ["--allow-run-as-root"] if os.geteuid() == 0 else []
        cmd = [exe, "-in", input_path, "-log", "log.lammps"]
        return cmd if ranks == 1 else ["mpirun"] + root + ["-np", str(ranks)] + cmd
    return _run_command(input_path, ranks, exe, "mpirun")


def run_lmp(exe: str, paths: dict, ranks: int, steps: int, rundir: Path) -> dict:
    rundir.mkdir(parents=True, exist_ok=True)
    series, rss = rundir / "lammps_series.txt", rundir / "rss_kb.txt"
    for f in (series, rss, rundir / "log.lammps"):
        f.unlink(missing_ok=True)
    cmd = lammps_command(str(Path(paths["input"]).resolve()), ranks, exe)
    cmd += ["-var", "steps", str(steps), "-var", "data", str(Path(paths["data"]).resolve()),
            "-var", "series", str(series)]
    timed = Path(TIME).exists()
    if timed:                                    # one /usr/bin/time per rank, appending its max RSS (KB)
        i = cmd.index(exe)
        cmd[i:i] = [TIME, "-a", "-o", str(rss), "-f", "%M"]
    t0 = time.perf_counter()
    with open(rundir / "screen.txt", "w") as screen:
        p = subprocess.run(cmd, cwd=rundir, stdout=screen, stderr=subprocess.STDOUT, env=env_for(1))
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"lmp failed: {' '.join(cmd)} (in {rundir})\n{(rundir / 'screen.txt').read_text()[-2000:]}")
    loop, procs, nsteps = last_loop_time(rundir / "log.lammps")
    if procs != ranks or nsteps != steps:
        raise RuntimeError(f"{rundir}/log.lammps: ran {nsteps} steps on {procs} procs, expected {steps} on {ranks}")
    a = load_cols(series)                        # step t E_trans E_rot
    if int(a[-1, 0]) != steps:
        raise RuntimeError(f"{series}: last row is step {int(a[-1, 0])}, expected {steps}")
    per_rank = [int(s) for s in rss.read_text().split() if s.isdigit()] if timed else []
    return dict(engine="lammps", cores=ranks, steps=steps, loop_time=loop, process_wall=wall,
                E_trans=float(a[-1, 2]), E0=float(a[0, 2]) if int(a[0, 0]) == 0 else float("nan"),
                rss_mb=sum(per_rank) / 1024.0 if per_rank else float("nan"),
                rss_per_rank_mb=[k / 1024.0 for k in per_rank], cmd=" ".join(cmd))


# ---------------------------------------------------------------------------------------- main
def per_size(values: str | None, sizes: list[int], rule: float, name: str) -> dict[int, int]:
    if values is None:
        return {n: scaled_steps(n, rule) for n in sizes}
    v = [int(float(s)) for s in values.split(",")]
    if len(v) == 1:
        v = v * len(sizes)
    if len(v) != len(sizes):
        raise SystemExit(f"--{name}: one value, or one per size ({len(sizes)})")
    return dict(zip(sizes, v))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e5,1e6", help="particle counts, comma list (default 1e5,1e6)")
    ap.add_argument("--steps-short", help="steps of the short run: one value or one per size "
                    f"(default {PST_SHORT:.0e}/N: 300 at 1e6, 3000 at 1e5)")
    ap.add_argument("--steps-long", help="steps of the long run: one value or one per size "
                    f"(default {PST_LONG:.0e}/N: 1000 at 1e6, 10000 at 1e5)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (median; default 3)")
    ap.add_argument("--threads", default="1,2", help="native threads = LAMMPS ranks (default 1,2)")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"), help="work/output folder")
    ap.add_argument("--quick", action="store_true",
                    help=f"smoke test: N = {QUICK['sizes'][0]}, {QUICK['short']} and {QUICK['long']} steps, 1 repeat")
    ap.add_argument("--write-only", action="store_true",
                    help="write the scenes (scene.toml, particles.csv) and their LAMMPS inputs into WORK/scale_n<N>/ "
                         "and stop, e.g. for a cluster (docs/lammps-scale.md)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker))))
        return

    sizes = QUICK["sizes"] if a.quick else [int(float(s)) for s in a.sizes.split(",")]
    repeats = QUICK["repeats"] if a.quick else a.repeats
    short = per_size(a.steps_short if a.steps_short or not a.quick else str(QUICK["short"]), sizes, PST_SHORT, "steps-short")
    long_ = per_size(a.steps_long if a.steps_long or not a.quick else str(QUICK["long"]), sizes, PST_LONG, "steps-long")
    for n in sizes:
        if not long_[n] > short[n] > 0:
            raise SystemExit(f"N = {n}: need steps-long > steps-short > 0 (got {long_[n]}, {short[n]})")
    cores = [int(t) for t in a.threads.split(",")]
    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    exe = ensure_lmp()
    if any(c > 1 for c in cores) and shutil.which("mpirun") is None:
        raise SystemExit("mpirun not found (apt-get install openmpi-bin) for LAMMPS with more than one rank")
    command = "PYTHONPATH=. /usr/bin/python3 benchmarks/lammps_scale.py" + "".join(
        f" {s}" for s in (argv if argv is not None else sys.argv[1:]))
    meta = dict(machine=machine_info(), code_start=code_version(), lammps=lmp_version(exe),
                python=sys.version.split()[0], repeats=repeats, sizes=sizes, cores=cores,
                steps_short=short, steps_long=long_, command=command, quick=a.quick,
                rss_method="native: getrusage(RUSAGE_SELF).ru_maxrss of the worker; LAMMPS: "
                           + ("/usr/bin/time -f %M per rank, summed" if Path(TIME).exists() else "not measured"))
    import numba
    import numpy
    meta["numba"], meta["numpy"] = numba.__version__, numpy.__version__
    print(f"command: {command}", flush=True)
    print(f"machine: {meta['machine'].get('Model name')} ({meta['machine'].get('CPU(s)')} CPUs); "
          f"LAMMPS {meta['lammps']}; code {meta['code_start']['label']}", flush=True)
    todo = sum(2 * 2 * len(cores) for _ in sizes) * repeats
    est = sum((short[n] + long_[n]) * n for n in sizes) * repeats
    if not a.write_only:
        print(f"{todo} timed runs, {est:.2e} particle-steps per engine and core count in all", flush=True)

    # ---- the scenes, and their LAMMPS inputs (the exporter's, frames off: series only)
    from dem import load_scene
    from dem.lammps import export_lammps
    scenes = {}
    for n in sizes:
        t0 = time.perf_counter()
        folder = work / f"scale_n{n}"
        toml, info = build_scene(n, folder, series_every=math.gcd(short[n], long_[n]), steps=long_[n])
        paths = export_lammps(load_scene(toml), folder / "lammps")
        diff = check_same_start(Path(paths["data"]), toml)
        if diff > 1e-9:
            raise SystemExit(f"N = {n}: scene.data and scene.toml do not hold the same initial state ({diff:.2g})")
        info.update(toml=str(toml), lammps_input=paths["input"], same_start=diff)
        scenes[n] = (toml, paths, info)
        print(f"N = {n}: box edge {info['edge']:.4f}, phi = {info['phi']:.4f}, lattice {info['lattice']}^3 spacing "
              f"{info['spacing']:.4f}; {toml} and {paths['input']} written in {time.perf_counter() - t0:.1f} s; "
              f"max |state(scene.data) - state(scene.toml)| = {diff:.2g}", flush=True)
    meta["scenes"] = {str(n): s[2] for n, s in scenes.items()}
    if a.write_only:
        return

    # ---- warm the Numba cache (untimed), so no timed run compiles
    n0 = min(sizes)
    for t in cores:
        t0 = time.perf_counter()
        run_native(scenes[n0][0], t, 10)
        print(f"warm-up: native {t} thread(s), N = {n0}, 10 steps, {time.perf_counter() - t0:.1f} s", flush=True)

    # ---- timed runs, interleaved
    runs = []
    k = 0
    for rep in range(repeats):
        for n in sizes:
            toml, paths, _ = scenes[n]
            for c in cores:
                lengths = [short[n], long_[n]] if rep % 2 == 0 else [long_[n], short[n]]
                for steps in lengths:
                    for engine in ("native", "lammps"):
                        k += 1
                        if engine == "native":
                            r = run_native(toml, c, steps)
                        else:
                            r = run_lmp(exe, paths, c, steps, work / f"scale_n{n}" / f"run_np{c}_s{steps}_r{rep}")
                        r.update(n=n, repeat=rep, load=os.getloadavg()[0])
                        runs.append(r)
                        warn = "" if r.get("team", True) else " WARNING: the threads did not run as a team"
                        print(f"[{k}/{todo}] rep {rep + 1} N={n} {engine} {c} {'thr' if engine == 'native' else 'rank'} "
                              f"{steps} steps: loop {r['loop_time']:.2f} s (process {r['process_wall']:.1f} s), "
                              f"{n * steps / r['loop_time']:.3g} pst/s incl. once-per-run costs, E_trans "
                              f"{r['E_trans']:.10g}, RSS {r['rss_mb']:.0f} MB, load {r['load']:.1f}{warn}", flush=True)
                by = {(r["engine"], r["steps"]): r for r in runs if r["n"] == n and r["cores"] == c and r["repeat"] == rep}
                nat, lmp = by[("native", long_[n])], by[("lammps", long_[n])]
                rel = nat["E_trans"] / lmp["E_trans"] - 1.0
                loss = (lmp["E0"] - nat["E_trans"]) / (lmp["E0"] - lmp["E_trans"]) - 1.0
                rates = {e: n * (long_[n] - short[n]) / (by[(e, long_[n])]["loop_time"] - by[(e, short[n])]["loop_time"])
                         for e in ("native", "lammps")}
                print(f"    N={n} {c} core(s), repeat {rep + 1}: loop rate native {rates['native']:.3g}, LAMMPS "
                      f"{rates['lammps']:.3g} particle-steps/s (ratio {rates['native'] / rates['lammps']:.2f}); "
                      f"at step {long_[n]} native/LAMMPS - 1: E_trans {rel:+.2e}, energy dissipated {loss:+.2e}"
                      + (" WARNING: not the same scene?" if abs(loss) > LOSS_TOL else ""), flush=True)

    result = dict(meta=meta, summary=summarise(runs, sizes, cores, short, long_), runs=runs)
    result["meta"]["code_end"] = code_version()
    (work / "lammps_scale.json").write_text(json.dumps(result, indent=1))
    md = markdown(result)
    (work / "lammps_scale.md").write_text(md)
    print()
    print(md)
    print(f"wrote {work / 'lammps_scale.json'} and {work / 'lammps_scale.md'}")
    print(f"command: {command}")


def summarise(runs, sizes, cores, short, long_) -> list[dict]:
    rows = []
    for n in sizes:
        for engine in ("native", "lammps"):
            for c in cores:
                mine = [r for r in runs if r["n"] == n and r["engine"] == engine and r["cores"] == c]
                reps = sorted({r["repeat"] for r in mine})
                pick = {(r["repeat"], r["steps"]): r for r in mine}
                dn = n * (long_[n] - short[n])
                loop = [dn / (pick[(q, long_[n])]["loop_time"] - pick[(q, short[n])]["loop_time"]) for q in reps]
                wall = [dn / (pick[(q, long_[n])]["process_wall"] - pick[(q, short[n])]["process_wall"]) for q in reps]
                rows.append(dict(n=n, engine=engine, cores=c, steps_short=short[n], steps_long=long_[n],
                                 pst=statistics.median(loop), pst_all=loop, pst_process_wall=statistics.median(wall),
                                 rss_mb=max(r["rss_mb"] for r in mine),
                                 E_trans_long=[pick[(q, long_[n])]["E_trans"] for q in reps],
                                 E_trans_short=[pick[(q, short[n])]["E_trans"] for q in reps],
                                 E0=mine[0].get("E0", float("nan")),
                                 load=statistics.mean(r["load"] for r in mine)))
    for r in rows:
        same = {(x["engine"], x["cores"]): x for x in rows if x["n"] == r["n"]}
        other = same[("lammps" if r["engine"] == "native" else "native", r["cores"])]
        r["ratio_native_lammps"] = (r["pst"] / other["pst"]) if r["engine"] == "native" else (other["pst"] / r["pst"])
        r["wins"] = "native" if r["ratio_native_lammps"] > 1 else "LAMMPS"
        one = same.get((r["engine"], 1))
        r["speedup"] = r["pst"] / one["pst"] if one else float("nan")
        if r["engine"] == "native":
            mine, theirs = r["E_trans_long"] + r["E_trans_short"], other["E_trans_long"] + other["E_trans_short"]
            r["E_rel_diff"] = [x / y - 1.0 for x, y in zip(mine, theirs)]
            r["loss_rel_diff"] = [(other["E0"] - x) / (other["E0"] - y) - 1.0 for x, y in zip(mine, theirs)]
            r["E0"] = other["E0"]                  # the same initial state (checked against scene.data)
    return rows


def markdown(res: dict) -> str:
    m = res["meta"]
    L = [f"Measured {m['code_end']['time']} on {m['machine'].get('Model name')} ({m['machine'].get('CPU(s)')} CPUs), "
         f"code {m['code_start']['label']}, LAMMPS {m['lammps']}; median of {m['repeats']} interleaved repeat(s)"
         + (" (**--quick smoke test**)" if m.get("quick") else "") + ".", "",
         f"Command: `{m['command']}`", "",
         "Rate: N (steps_long − steps_short) / (t_long − t_short), t = LAMMPS' Loop time, native advance() wall time.", "",
         "| N | steps short / long | engine | threads / ranks | median particle-steps/s (repeats) | native/LAMMPS at these cores "
         "| speed-up 1→2 | max RSS | wins at these cores | mean load |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["summary"]:
        allr = ", ".join(f"{x:.3g}" for x in r["pst_all"])
        rss = f"{r['rss_mb']:.0f} MB" if r["rss_mb"] == r["rss_mb"] else "—"
        sp = f"{r['speedup']:.2f}" if r["cores"] != 1 and r["speedup"] == r["speedup"] else "—"
        L.append(f"| {r['n']} | {r['steps_short']} / {r['steps_long']} | {r['engine']} | {r['cores']} | "
                 f"{r['pst']:.3g} ({allr}) | {r['ratio_native_lammps']:.2f} | {sp} | {rss} | {r['wins']} | {r['load']:.1f} |")
    L += ["", "Fastest on this machine per N (any core count):", ""]
    for n in m["sizes"]:
        best = max((r for r in res["summary"] if r["n"] == n), key=lambda r: r["pst"])
        L.append(f"- N = {n}: {best['engine']} with {best['cores']} "
                 f"{'thread(s)' if best['engine'] == 'native' else 'rank(s)'}, {best['pst']:.3g} particle-steps/s")
    L += ["", "Physics check, native / LAMMPS − 1 at the end of the long runs, then the short runs (per repeat): "
          "E_trans, and the energy dissipated since step 0 (the integrators alone: ~1e-3; flagged above "
          f"{LOSS_TOL:g}):", ""]
    for r in res["summary"]:
        if r["engine"] == "native":
            rel = ", ".join(f"{x:+.1e}" for x in r["E_rel_diff"])
            loss = ", ".join(f"{x:+.1e}" for x in r["loss_rel_diff"])
            bad = any(abs(x) > LOSS_TOL for x in r["loss_rel_diff"])
            L.append(f"- N = {r['n']}, {r['cores']} core(s): E_trans at step {r['steps_long']} native "
                     f"{r['E_trans_long'][0]:.10g} (E0 {r['E0']:.10g}); E_trans {rel}; "
                     f"dissipated {loss}" + (" — **NOT the same scene?**" if bad else ""))
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    main()
