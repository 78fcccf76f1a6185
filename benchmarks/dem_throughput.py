"""Throughput of grainbridge's soft-sphere engine beside LAMMPS, in one command.

    PYTHONPATH=. /usr/bin/python3 benchmarks/dem_throughput.py [--repeats 3] [--settle-steps N]
    PYTHONPATH=. /usr/bin/python3 benchmarks/dem_throughput.py --scenes pile [--repeats 3]

Scenes (the reference scenes bundled in dem/data/scenes/ and the peers' LAMMPS inputs in
benchmarks/peers/lammps/, same initial state from the peers' gen_init.py):

  cooling  N = 20000, the first 20000 steps (frictionless, periodic; LAMMPS cooling.in, contacts 0)
  settle   N = 10000, the whole 75000 steps (friction, gravity, floor; LAMMPS settle.in)
  pile     the settle scene's settled pile alone (not in the default list): the settle scene run
           its 75000 steps once by grainbridge (2 threads; kept in <work>/pile_n10000/, reused),
           then both codes continue that same state (LAMMPS from a data file of its positions,
           velocities and spins: its tangential springs start from zero) for --pile-steps steps.
           The loop rate is the difference of a long and a short run (--pile-short steps), so
           start-up, the first list build and LAMMPS' re-established springs drop out:
           N (long - short) / (t_long - t_short).

Pairings timed side by side, each run in its own fresh process: grainbridge 1 thread vs LAMMPS
1 rank, grainbridge 2 threads vs LAMMPS 2 MPI ranks (mpirun -np 2). The repeats are interleaved
(gb-1, lmp-1, gb-2, lmp-2, next scene, next repeat), so slow phases of a noisy machine hit all of
them alike. Reported: median particle-steps/s of each and the ratio grainbridge/LAMMPS.

What is timed: grainbridge ``Simulation.advance(steps)`` on a fresh Simulation, after a warm-up
Simulation + advance(10) in the same process has loaded (or compiled) the kernels; LAMMPS the
"Loop time" of its log (the run loop, without read_data and setup). Both exclude start-up; the whole
process wall time of both is recorded too. Compile time is measured separately: first
Simulation() + advance(10) in a fresh process with an empty Numba cache (cold) and with the warm
on-disk cache.

Physics check while timing: E_trans at the end of the cooling run (grainbridge vs LAMMPS, relative
difference) and <z> at the end of the settle run.

Writes benchmarks/work/throughput.json and benchmarks/work/throughput.md (work dir: --work).
Uses only the public API of dem (load_scene, Simulation).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PEERS = Path(os.environ.get("GRAINBRIDGE_PEERS", Path(__file__).resolve().parent / "peers"))
SCENES = REPO / "dem" / "data" / "scenes"   # dem.data.scene_dir(), without importing numba before main()
sys.path.insert(0, str(REPO))
PY = "/usr/bin/python3" if Path("/usr/bin/python3").exists() else sys.executable

SCENE_DEF = {
    "cooling": dict(toml="cooling_n20000.toml", n=20000, steps=20000, lmp_in="cooling.in"),
    "settle": dict(toml="settle_n10000.toml", n=10000, steps=75000, lmp_in="settle.in"),
    "pile": dict(toml="settle_n10000.toml", n=10000, steps=10000, short=1000, prep=75000, lmp_in="settle.in"),
}


# ---------------------------------------------------------------------------------------- helpers
def ensure_lmp() -> str:
    exe = shutil.which("lmp")
    if exe is None:
        print("lmp not found: apt-get install -y lammps", file=sys.stderr)
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        subprocess.run(["apt-get", "update", "-qq"], check=False, env=env)
        subprocess.run(["apt-get", "install", "-y", "-qq", "lammps"], check=True, env=env)
        exe = shutil.which("lmp")
        if exe is None:
            raise SystemExit("apt-get install lammps did not provide lmp")
    return exe


def lmp_version(exe: str) -> str:
    out = subprocess.run([exe, "-h"], capture_output=True, text=True).stdout
    m = re.search(r"Simulator - (.+)", out)
    return m.group(1).strip() if m else "unknown"


def machine_info() -> dict:
    info = {"nproc": os.cpu_count()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for key in ("Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket", "Socket(s)",
                    "Hypervisor vendor", "L2 cache", "L3 cache"):
            m = re.search(rf"^{re.escape(key)}:\s*(.+)$", out, re.M)
            if m:
                info[key] = m.group(1).strip()
    except OSError:
        pass
    try:
        info["os"] = Path("/etc/debian_version").read_text().strip()
    except OSError:
        pass
    return info


def code_version() -> dict:
    """Git commit if any, else the time; plus a hash of the kernel sources (they change while tuning)."""
    head = subprocess.run(["git", "-C", str(REPO), "log", "-1", "--format=%h"], capture_output=True,
                          text=True).stdout.strip()
    h = hashlib.sha256()
    for src in sorted((REPO / "dem" / "_kernels").glob("*.py")):
        h.update(src.name.encode())
        h.update(src.read_bytes())
    now = _dt.datetime.now().strftime("%Y-%m-%d %H:%M:%S")
    return {"commit": head or None, "label": head or f"working tree of {now}",
            "kernels_sha256": h.hexdigest()[:12], "time": now}


def gen_data(work: Path, scene: str, n: int) -> Path:
    """The peers' data file (gen_init.py, seed of the scene file) in the work dir, made once."""
    path = work / f"{scene}_n{n}.data"
    if not path.exists():
        subprocess.run([PY, str(PEERS / "tools" / "gen_init.py"), scene, "--n", str(n), "--out-dir",
                        str(work)], check=True)
    return path


def check_same_start(data: Path, toml: Path) -> float:
    """max |x_data - x_scene| over particles: both codes must start from the same state."""
    import numpy as np
    from dem import load_scene
    from dem.lammps import read_data
    d = read_data(data)
    sc = load_scene(toml)
    order = np.argsort(d["id"])
    x = d["x"][order]
    v = d["v"][order]
    xs = sc.particles.x[np.argsort(sc.particles.ids)]
    vs = sc.particles.v[np.argsort(sc.particles.ids)]
    return float(max(np.abs(x - xs).max(), np.abs(v - vs).max()))


def pile_dir(work: Path) -> Path:
    return work / f"pile_n{SCENE_DEF['pile']['n']}"


def prepare_pile(work: Path) -> Path:
    """The settled pile (the settle scene after its 75000 steps, grainbridge on 2 threads) as a run
    folder, made once, and the LAMMPS data file of the same state (positions wrapped into the
    periodic box, velocities and spins; 17 digits)."""
    run = pile_dir(work)
    data = work / f"pile_n{SCENE_DEF['pile']['n']}.data"
    if not (run / "checkpoint.h5").exists():
        print(f"pile: settling the settle scene ({SCENE_DEF['pile']['prep']} steps, 2 threads) into {run} ...",
              flush=True)
        shutil.rmtree(run, ignore_errors=True)
        spec = dict(prepare=str(run), toml=str(SCENES / SCENE_DEF["pile"]["toml"]), steps=SCENE_DEF["pile"]["prep"],
                    threads=2)
        run_worker(spec, 2)
        data.unlink(missing_ok=True)
    if not data.exists():
        import h5py
        import numpy as np
        with h5py.File(run / "checkpoint.h5", "r") as f:
            x, v, w, ids = f["x"][:], f["v"][:], f["omega"][:], f["ids"][:]
            rad, mass = f["radius"][:], f["mass"][:]
        lo, hi = np.array([0.0, 0.0, 0.0]), np.array([20.0, 20.0, 50.0])   # settle_n10000.toml's domain
        xw = x.copy()
        xw[:, :2] = lo[:2] + np.mod(x[:, :2] - lo[:2], hi[:2] - lo[:2])
        o = np.argsort(ids)
        rho = mass / (4.0 / 3.0 * np.pi * rad ** 3)
        lines = [f"settled pile: {run.name}/checkpoint.h5 (benchmarks/dem_throughput.py)", "",
                 f"{len(x)} atoms", "1 atom types", ""]
        lines += [f"{lo[a]!r} {hi[a]!r} {c}lo {c}hi" for a, c in enumerate("xyz")]
        lines += ["", "Atoms", ""]
        lines += [f"{k} 1 {2 * rad[i]!r} {rho[i]!r} {xw[i, 0]!r} {xw[i, 1]!r} {xw[i, 2]!r}" for k, i in enumerate(o, 1)]
        lines += ["", "Velocities", ""]
        lines += [f"{k} {v[i, 0]!r} {v[i, 1]!r} {v[i, 2]!r} {w[i, 0]!r} {w[i, 1]!r} {w[i, 2]!r}"
                  for k, i in enumerate(o, 1)]
        tmp = data.with_suffix(".tmp")
        tmp.write_text("\n".join(lines) + "\n")
        tmp.replace(data)
    return data


def env_for(threads: int, extra: dict | None = None, tree: Path = REPO) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["NUMBA_NUM_THREADS"] = str(threads)
    env["OMP_NUM_THREADS"] = "1"
    env.update(extra or {})
    return env


def run_worker(spec: dict, threads: int, extra_env: dict | None = None, tree: Path = REPO) -> dict:
    """One grainbridge run in a fresh process, with the package of ``tree`` (this checkout, or
    the exported tree of --baseline) first on its path; the worker uses the public API only."""
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run([PY, str(Path(__file__).resolve()), "--worker", json.dumps(spec)],
                       capture_output=True, text=True, env=env_for(threads, extra_env, tree))
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"grainbridge worker failed ({spec}):\n{p.stderr[-3000:]}")
    res = json.loads(p.stdout.strip().splitlines()[-1])
    res["process_wall"] = wall
    res["load_before"], res["load_after"] = load0, os.getloadavg()[0]
    return res


def last_loop_time(log: Path) -> tuple[float, int, int]:
    """(seconds, procs, steps) of the last 'Loop time of ...' line of a LAMMPS log."""
    txt = log.read_text()
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps", txt)
    if not m:
        raise RuntimeError(f"{log}: no 'Loop time' line (did lmp fail?)\n{txt[-2000:]}")
    s, p, n = m[-1]
    return float(s), int(p), int(n)


def load_cols(path: Path):
    import numpy as np
    rows = [[float(x) for x in s.split()] for s in path.read_text().splitlines()
            if s.strip() and not s.lstrip().startswith("#")]
    return np.array(rows)


def run_lammps_pile(exe: str, ranks: int, steps: int, short: int, data: Path, work: Path, tag: str) -> dict:
    """LAMMPS on the settled pile: a short and a long run from the same data file; the loop rate
    from their difference."""
    s = run_lammps(exe, "pile", ranks, short, data, work, tag + "_short")
    res = run_lammps(exe, "pile", ranks, steps, data, work, tag)
    dt = res["loop_time"] - s["loop_time"]
    res.update(short=short, loop_short=s["loop_time"], loop_long=res["loop_time"], loop_time=dt,
               pst=SCENE_DEF["pile"]["n"] * (steps - short) / dt, process_wall=res["process_wall"] + s["process_wall"])
    return res


def run_lammps(exe: str, scene: str, ranks: int, steps: int, data: Path, work: Path, tag: str) -> dict:
    d = SCENE_DEF[scene]
    out = work / f"{scene}_lammps_{tag}.txt"
    log = work / f"log.{scene}_lammps_{tag}"
    args = [exe, "-in", str(PEERS / "lammps" / d["lmp_in"]), "-var", "n", str(d["n"]),
            "-var", "steps", str(steps), "-var", "data", str(data), "-var", "out", str(out),
            "-log", str(log), "-screen", "none"]
    if scene == "cooling":
        args += ["-var", "contacts", "0"]
    else:
        args += ["-var", "final", str(work / f"{scene}_lammps_{tag}.final")]
    if ranks > 1:
        args = ["mpirun", "--allow-run-as-root", "-np", str(ranks)] + args
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, cwd=work, env=env_for(1))
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"lmp failed: {' '.join(args)}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    loop, procs, nsteps = last_loop_time(log)
    if procs != ranks or nsteps != steps:
        raise RuntimeError(f"{log}: ran {nsteps} steps on {procs} procs, expected {steps} on {ranks}")
    a = load_cols(out)
    res = dict(code="lammps", scene=scene, ranks=ranks, steps=steps, n=d["n"], loop_time=loop,
               process_wall=wall, pst=d["n"] * steps / loop, last_step=int(a[-1, 0]),
               load_before=load0, load_after=os.getloadavg()[0])
    if scene == "cooling":       # step t E_trans E_rot E/E0 ncont
        res["E_trans"] = float(a[-1, 2])
        res["E0"] = float(a[0, 2])
    else:                        # step t ke rot zavg zmax cn
        res["E_trans"] = float(a[-1, 2])
        res["zavg"] = float(a[-1, 4])
    res["cmd"] = " ".join(str(x) for x in args)
    return res


# ---------------------------------------------------------------------------------------- worker
def worker(spec: dict) -> dict:
    """Runs inside a fresh process with NUMBA_NUM_THREADS set by the caller."""
    t_imp = time.perf_counter()
    from dem import Simulation, load_scene
    import numpy as np
    if spec.get("prepare"):
        sim = Simulation(load_scene(spec["toml"]), threads=spec["threads"])
        sim.run(steps=spec["steps"], out=spec["prepare"])
        return dict(code="grainbridge", prepared=spec["prepare"], step=sim.step_count)
    if spec.get("resume"):
        return pile_worker(spec, t_imp)
    t0 = time.perf_counter()
    sc = load_scene(spec["toml"]).with_steps(spec["steps"])
    t1 = time.perf_counter()
    warm = Simulation(sc, threads=spec["threads"])
    warm.advance(10)
    t2 = time.perf_counter()
    res = dict(code="grainbridge", threads=spec["threads"], steps=spec["steps"], n=warm.state.n,
               import_time=t0 - t_imp, load_time=t1 - t0, first_time=t2 - t1)
    if spec.get("compile_only"):
        return res
    del warm
    sim = Simulation(sc, threads=spec["threads"])
    t3 = time.perf_counter()
    sim.advance(spec["steps"])
    t4 = time.perf_counter()
    row = sim.record()
    res.update(setup_time=t3 - t2, run_time=t4 - t3, pst=sim.state.n * spec["steps"] / (t4 - t3),
               step=sim.step_count, rebuilds=sim.rebuilds, E_trans=row["E_trans"], E_rot=row["E_rot"],
               zavg=float(np.mean(sim.state.x[:, 2])), contacts=row["contacts"],
               team=bool(getattr(sim, "_team", True)))  # False: the threads ran one after another
    return res


def pile_worker(spec: dict, t_imp: float) -> dict:
    """The settled pile: a warm-up resume + advance(10), then a short and a long run, each on a
    fresh resume of the pile's checkpoint; the loop rate from their difference."""
    from dem import Simulation
    import numpy as np
    t0 = time.perf_counter()
    warm = Simulation.resume(spec["resume"], threads=spec["threads"])
    warm.advance(10)
    t1 = time.perf_counter()
    res = dict(code="grainbridge", threads=spec["threads"], steps=spec["steps"], short=spec["short"],
               n=warm.state.n, import_time=t0 - t_imp, first_time=t1 - t0)
    del warm
    times = {}
    team = True
    for n in (spec["short"], spec["steps"]):
        sim = Simulation.resume(spec["resume"], threads=spec["threads"])
        ta = time.perf_counter()
        sim.advance(n)
        times[n] = time.perf_counter() - ta
        team = team and bool(getattr(sim, "_team", True))
    dt = times[spec["steps"]] - times[spec["short"]]
    row = sim.record()
    res.update(run_time=dt, time_short=times[spec["short"]], time_long=times[spec["steps"]],
               pst=sim.state.n * (spec["steps"] - spec["short"]) / dt, step=sim.step_count, rebuilds=sim.rebuilds,
               E_trans=row["E_trans"], E_rot=row["E_rot"], zavg=float(np.mean(sim.state.x[:, 2])),
               contacts=row["contacts"], team=team)
    return res


# ---------------------------------------------------------------------------------------- main
def fmt(x: float) -> str:
    return f"{x:.3g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats per run (median; default 3)")
    ap.add_argument("--settle-steps", type=int, default=SCENE_DEF["settle"]["steps"],
                    help="steps of the settle scene (default: the whole run, 75000)")
    ap.add_argument("--cooling-steps", type=int, default=SCENE_DEF["cooling"]["steps"],
                    help="steps of the cooling scene (default 20000)")
    ap.add_argument("--pile-steps", type=int, default=SCENE_DEF["pile"]["steps"],
                    help="steps of the long pile run (default 10000)")
    ap.add_argument("--pile-short", type=int, default=SCENE_DEF["pile"]["short"],
                    help="steps of the short pile run, subtracted (default 1000)")
    ap.add_argument("--scenes", default="cooling,settle",
                    help="comma list of cooling, settle, pile (default cooling,settle)")
    ap.add_argument("--threads", default="1,2", help="grainbridge threads = LAMMPS ranks (default 1,2)")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"), help="work/output folder")
    ap.add_argument("--no-cold-compile", action="store_true", help="skip the cold-cache compile timing")
    ap.add_argument("--baseline", metavar="REV",
                    help="also time the grainbridge of git revision REV (exported into the work dir), "
                         "interleaved with this checkout and LAMMPS: the ratios to LAMMPS before and after")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker))))
        return

    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    exe = ensure_lmp()
    scenes = [s.strip() for s in a.scenes.split(",") if s.strip()]
    threads = [int(t) for t in a.threads.split(",")]
    unknown = [s for s in scenes if s not in SCENE_DEF]
    if unknown:
        raise SystemExit(f"--scenes: unknown scene(s) {', '.join(unknown)}; allowed: {', '.join(SCENE_DEF)}")
    if "pile" in scenes and not 0 < a.pile_short < a.pile_steps:
        raise SystemExit(f"--pile-short = {a.pile_short}, --pile-steps = {a.pile_steps}: need 0 < short < steps")
    steps = {"cooling": a.cooling_steps, "settle": a.settle_steps, "pile": a.pile_steps}
    meta = dict(machine=machine_info(), code_start=code_version(), lammps=lmp_version(exe),
                python=sys.version.split()[0], repeats=a.repeats, steps=steps,
                command=" ".join([Path(sys.executable).name] + sys.argv))
    try:
        import numba
        import numpy
        meta["numba"], meta["numpy"] = numba.__version__, numpy.__version__
    except ImportError:
        pass
    print(f"machine: {meta['machine'].get('Model name')} ({meta['machine'].get('CPU(s)')} CPUs); "
          f"LAMMPS {meta['lammps']}; code {meta['code_start']['label']} "
          f"(kernels {meta['code_start']['kernels_sha256']})", flush=True)

    base = None
    if a.baseline:
        rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", a.baseline], capture_output=True,
                             text=True, check=True).stdout.strip()
        base = work / f"tree-{rev}"
        if not base.exists():
            tmp = work / f"tree-{rev}.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            arch = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", str(tmp)], input=arch, check=True)
            tmp.rename(base)
        meta["baseline"] = dict(rev=rev, tree=str(base))
        print(f"baseline: {a.baseline} = {rev}, exported to {base}", flush=True)

    data = {}
    for s in scenes:
        d = SCENE_DEF[s]
        if s == "pile":
            data[s] = prepare_pile(work)
            print(f"pile: {pile_dir(work).name}/checkpoint.h5 and {data[s].name}", flush=True)
            continue
        data[s] = gen_data(work, s, d["n"])
        diff = check_same_start(data[s], SCENES / d["toml"])
        print(f"{s}: data file {data[s].name}; max |state(data) - state(scene)| = {diff:.2g}", flush=True)
        if diff > 1e-9:
            raise SystemExit(f"{s}: LAMMPS data file and scene file do not hold the same initial state")

    # ---- compile time (cold: an empty Numba cache; warm: the on-disk cache)
    compile_rows = []
    trees = [("grainbridge", REPO)] + ([("baseline", base)] if base is not None else [])
    for s in scenes:
        for t in threads:
            for code, tree in trees:
                spec = dict(toml=str(SCENES / SCENE_DEF[s]["toml"]), steps=10, threads=t, compile_only=True)
                row = dict(scene=s, threads=t, code=code)
                if not a.no_cold_compile:
                    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cold:
                        r = run_worker(spec, t, {"NUMBA_CACHE_DIR": cold}, tree=tree)
                    row["cold"] = r["first_time"]
                    row["import"] = r["import_time"]
                run_worker(spec, t, tree=tree)                 # make sure the project cache is warm
                r = run_worker(spec, t, tree=tree)
                row["warm"] = r["first_time"]
                compile_rows.append(row)
                print(f"compile {code} {s} threads={t}: first Simulation()+advance(10) cold "
                      f"{row.get('cold', float('nan')):.2f} s, warm cache {row['warm']:.2f} s", flush=True)

    # ---- timed runs, interleaved
    runs = []
    for rep in range(a.repeats):
        for s in scenes:
            d = SCENE_DEF[s]
            for t in threads:
                spec = dict(toml=str(SCENES / d["toml"]), steps=steps[s], threads=t)
                if s == "pile":
                    spec.update(resume=str(pile_dir(work)), short=a.pile_short)
                order = trees if rep % 2 == 0 else trees[::-1]     # alternate which tree runs first
                got = {}
                for code, tree in order:
                    r = run_worker(spec, t, tree=tree)
                    r.update(scene=s, repeat=rep, code=code)
                    runs.append(r)
                    got[code] = r
                g = got["grainbridge"]
                for code, r in got.items():
                    if t > 1 and not r.get("team", True):
                        print(f"[{rep + 1}/{a.repeats}] {s} {t} thr: WARNING {code}'s threads could not run as a "
                              "team (a preemption longer than the join wait): this repeat ran on one thread",
                              flush=True)
                if "baseline" in got:
                    b = got["baseline"]
                    same = b["E_trans"] == g["E_trans"] and b["zavg"] == g["zavg"]
                    print(f"[{rep + 1}/{a.repeats}] {s} {t} thr: baseline {fmt(b['pst'])} pst/s ({b['run_time']:.2f} s), "
                          f"this tree {fmt(g['pst'])} ({g['run_time']:.2f} s), ratio {g['pst'] / b['pst']:.3f}; "
                          f"final E_trans and <z> {'identical' if same else 'DIFFER'}", flush=True)
                if s == "pile":
                    lm = run_lammps_pile(exe, t, steps[s], a.pile_short, data[s], work, f"np{t}_r{rep}")
                else:
                    lm = run_lammps(exe, s, t, steps[s], data[s], work, f"np{t}_r{rep}")
                lm.update(repeat=rep)
                runs.append(lm)
                extra = ""
                if s == "cooling":
                    extra = f"; E_trans gb {g['E_trans']:.6f} lmp {lm['E_trans']:.6f} rel.diff {g['E_trans'] / lm['E_trans'] - 1:+.2e}"
                else:
                    extra = f"; <z> gb {g['zavg']:.4f} lmp {lm['zavg']:.4f}"
                print(f"[{rep + 1}/{a.repeats}] {s} {t} thr/rank: grainbridge {fmt(g['pst'])} pst/s "
                      f"({g['run_time']:.2f} s), LAMMPS {fmt(lm['pst'])} pst/s ({lm['loop_time']:.2f} s), "
                      f"ratio {g['pst'] / lm['pst']:.2f}{extra}; load avg {g['load_before']:.1f}", flush=True)

    # ---- summary
    summary = []
    for s in scenes:
        for t in threads:
            g = [r for r in runs if r["code"] == "grainbridge" and r["scene"] == s and r["threads"] == t]
            g.sort(key=lambda r: r["repeat"])
            lm = [r for r in runs if r["code"] == "lammps" and r["scene"] == s and r["ranks"] == t]
            gp = statistics.median(r["pst"] for r in g)
            lp = statistics.median(r["pst"] for r in lm)
            per = [x["pst"] / y["pst"] for x, y in zip(g, lm)]
            row = dict(scene=s, n=SCENE_DEF[s]["n"], steps=steps[s], threads=t, gb_pst=gp, lmp_pst=lp,
                       ratio=gp / lp, ratio_min=min(per), ratio_max=max(per),
                       gb_all=[r["pst"] for r in g], lmp_all=[r["pst"] for r in lm],
                       gb_rebuilds=g[0]["rebuilds"],
                       load=statistics.mean([r["load_before"] for r in g + lm] + [r["load_after"] for r in g + lm]))
            bl = [r for r in runs if r["code"] == "baseline" and r["scene"] == s and r["threads"] == t]
            if bl:
                bp = statistics.median(r["pst"] for r in bl)
                row.update(base_pst=bp, base_ratio=bp / lp, base_all=[r["pst"] for r in bl],
                           change=(gp / lp) / (bp / lp) - 1.0,
                           change_per_repeat=[x["pst"] / y["pst"] - 1.0 for x, y in zip(g, bl)],
                           identical=all(x["E_trans"] == y["E_trans"] and x["zavg"] == y["zavg"]
                                         for x, y in zip(g, bl)))
            if s == "cooling":
                rel = [x["E_trans"] / y["E_trans"] - 1 for x, y in zip(g, lm)]
                row.update(E_trans_gb=g[0]["E_trans"], E_trans_lmp=[y["E_trans"] for y in lm],
                           E_rel_diff=rel, E0_lmp=lm[0]["E0"])
            else:
                row.update(zavg_gb=g[0]["zavg"], zavg_lmp=[y["zavg"] for y in lm])
            summary.append(row)
    # parallel speed-up of each code
    for s in scenes:
        base = {r["threads"]: r for r in summary if r["scene"] == s}
        if 1 in base:
            for r in summary:
                if r["scene"] == s:
                    r["gb_speedup"] = r["gb_pst"] / base[1]["gb_pst"]
                    r["lmp_speedup"] = r["lmp_pst"] / base[1]["lmp_pst"]

    meta["code_end"] = code_version()
    if meta["code_end"]["kernels_sha256"] != meta["code_start"]["kernels_sha256"]:
        print("WARNING: the kernel sources changed during the benchmark; the repeats may mix versions",
              flush=True)
    result = dict(meta=meta, compile=compile_rows, summary=summary, runs=runs)
    (work / "throughput.json").write_text(json.dumps(result, indent=1))
    md = markdown(result)
    (work / "throughput.md").write_text(md)
    print()
    print(md)
    print(f"wrote {work / 'throughput.json'} and {work / 'throughput.md'}")


def markdown(res: dict) -> str:
    m = res["meta"]
    L = [f"Measured {m['code_end']['time']} on {m['machine'].get('Model name')} "
         f"({m['machine'].get('CPU(s)')} CPUs), code {m['code_start']['label']} "
         f"(kernel sources sha256 {m['code_start']['kernels_sha256']}"
         + ("" if m['code_end']['kernels_sha256'] == m['code_start']['kernels_sha256']
            else f" → {m['code_end']['kernels_sha256']}, CHANGED during the run") + "), "
         f"LAMMPS {m['lammps']}; median of {m['repeats']} interleaved repeats.", "",
         "| scene | N | steps | threads / ranks | grainbridge (particle-steps/s) | LAMMPS (particle-steps/s) "
         "| ratio gb/LAMMPS (min–max of repeats) | parallel speed-up gb / LAMMPS | mean 1-min load average |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in res["summary"]:
        sp = f"{r.get('gb_speedup', float('nan')):.2f} / {r.get('lmp_speedup', float('nan')):.2f}"
        L.append(f"| {r['scene']} | {r['n']} | {r['steps']} | {r['threads']} | {r['gb_pst']:.3g} | "
                 f"{r['lmp_pst']:.3g} | **{r['ratio']:.2f}** ({r['ratio_min']:.2f}–{r['ratio_max']:.2f}) | {sp} | {r['load']:.1f} |")
    if "baseline" in m:
        L += ["", f"Against the baseline {m['baseline']['rev']} (timed in the same command, interleaved, "
              f"alternating which tree runs first):", "",
              "| scene | threads / ranks | baseline gb/LAMMPS | this tree gb/LAMMPS | change (median; per repeat) "
              "| final state identical |", "|---|---|---|---|---|---|"]
        for r in res["summary"]:
            if "base_pst" in r:
                per = ", ".join(f"{x:+.1%}" for x in r["change_per_repeat"])
                L.append(f"| {r['scene']} | {r['threads']} | {r['base_ratio']:.2f} | {r['ratio']:.2f} | "
                         f"**{r['change']:+.1%}** ({per}) | {'yes' if r['identical'] else 'NO'} |")
    L += ["", "Compile time (first `Simulation()` + `advance(10)` in a fresh process):", "",
          "| code | scene | threads | cold (empty Numba cache) | warm (on-disk cache) |", "|---|---|---|---|---|"]
    for c in res["compile"]:
        L.append(f"| {c.get('code', 'grainbridge')} | {c['scene']} | {c['threads']} | "
                 f"{c.get('cold', float('nan')):.2f} s | {c['warm']:.2f} s |")
    L += ["", "Physics check while timing:", ""]
    for r in res["summary"]:
        if r["scene"] == "cooling":
            rel = ", ".join(f"{x:+.2e}" for x in r["E_rel_diff"])
            L.append(f"- cooling, {r['threads']} thread(s)/rank(s): E_trans at step {r['steps']} grainbridge "
                     f"{r['E_trans_gb']:.6f}, LAMMPS {', '.join(f'{x:.6f}' for x in r['E_trans_lmp'])} "
                     f"(E0 = {r['E0_lmp']:.6f}); relative difference per repeat {rel}")
        else:
            L.append(f"- {r['scene']}, {r['threads']} thread(s)/rank(s): <z> at step {r['steps']} grainbridge "
                     f"{r['zavg_gb']:.4f}, LAMMPS {', '.join(f'{x:.4f}' for x in r['zavg_lmp'])}")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    main()
