"""The soft-sphere engine of this checkout against the one of another git revision, in one process,
in alternating rounds on the same trajectory: a self-comparison (not a claim against a peer) that
the machine's noise affects alike.

    PYTHONPATH=. /usr/bin/python3 benchmarks/ab_trees.py --baseline 9b88ee5 [--phase pile]
        [--threads 1] [--rounds 20] [--steps 500] [--work benchmarks/work]

The revision's ``dem`` package is exported (``git archive``) and imported as ``dem_base`` (its
imports of ``dem`` rewritten), so both engines compile in this process and share its threading
layer. Each builds its own Simulation of the same scene; they run the same trajectory bit for bit
(checked every round: the positions must be equal), so each round of ``--steps`` steps is the
same work for both. The rounds alternate which engine runs first. Reported: per-round times, the
median of the per-round ratios this/baseline with its interquartile range, and the ratio of the
summed times. On a 2-core machine shared with other work, whole runs in separate processes
(benchmarks/dem_throughput.py --baseline) spread by ±20 % on 2 threads; rounds a second long,
alternated in one process, see the same slow and fast phases of the host.

``--rounding``: for a change meant to alter results by rounding only (a compiler flag), the
engines part after a while; each round is then checked to be the same work to 1 % instead (the
contact count and the list rebuilds of the round), and the first round where they part is
reported.

Phases: ``cooling`` (the cooling scene, N = 20000, from its start), ``fall`` (the settle scene's
first steps: the dilute fall), ``pile`` (the settle scene's settled pile: both engines first run
its 75000 steps, then the rounds continue it).
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
PHASES = {"cooling": ("cooling_n20000.toml", 0), "fall": ("settle_n10000.toml", 0),
          "pile": ("settle_n10000.toml", 75000)}


def export_base(rev: str, work: Path) -> Path:
    """The revision's dem package as work/ab-<rev>/dem_base (imports of dem rewritten)."""
    rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    root = work / f"ab-{rev}"
    pkg = root / "dem_base"
    if pkg.exists():
        return root
    tmp = work / f"ab-{rev}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    arch = subprocess.run(["git", "-C", str(REPO), "archive", rev, "dem"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=arch, check=True)
    (tmp / "dem").rename(tmp / "dem_base")
    for f in (tmp / "dem_base").rglob("*.py"):
        s = f.read_text()
        s = re.sub(r"(?m)^(\s*)from dem(\.|\s)", r"\1from dem_base\2", s)
        s = re.sub(r"(?m)^(\s*)import dem(\.|\s|$)", r"\1import dem_base\2", s)
        f.write_text(s)
    tmp.rename(root)
    return root


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", required=True, help="git revision to compare with")
    ap.add_argument("--phase", default="pile", choices=list(PHASES))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--steps", type=int, default=500, help="steps per round")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"))
    ap.add_argument("--rounding", action="store_true",
                    help="the trees may differ by rounding: compare the work (contacts, rebuilds) to 1 %%, not the bits")
    a = ap.parse_args(argv)
    work = Path(a.work).resolve()
    root = export_base(a.baseline, work)
    sys.path.insert(0, str(root))
    import numpy as np
    import dem
    import dem_base
    toml, pre = PHASES[a.phase]
    scene_path = dem.reference_scene(toml.removesuffix(".toml"))
    sims = {"this": dem.Simulation(dem.load_scene(scene_path), threads=a.threads),
            "baseline": dem_base.Simulation(dem_base.load_scene(scene_path), threads=a.threads)}
    for name, sim in sims.items():
        t0 = time.perf_counter()
        sim.advance(pre + 10)                    # compiles, and runs up to the phase
        print(f"{name}: compiled and ran {pre + 10} steps in {time.perf_counter() - t0:.1f} s", flush=True)

    def same():
        a_, b_ = sims["this"].state, sims["baseline"].state
        return bool(np.array_equal(a_.x, b_.x) and np.array_equal(a_.v, b_.v) and np.array_equal(a_.omega, b_.omega))

    def contacts(sim):
        return int(sim.diagnostics()["contacts"])

    def same_work(rb):
        c = {k: contacts(s) for k, s in sims.items()}
        ok = abs(c["this"] - c["baseline"]) <= 0.01 * max(c.values(), default=0) + 1 and abs(rb[0] - rb[1]) <= max(
            1, 0.01 * max(rb))
        return ok, c

    parted = None
    if not same():
        if not a.rounding:
            raise SystemExit("the two engines are not on the same trajectory: the comparison would not be of "
                             "equal work (--rounding compares the work instead)")
        parted = 0
    times = {"this": [], "baseline": []}
    for r in range(a.rounds):
        order = ("this", "baseline") if r % 2 == 0 else ("baseline", "this")
        rb0 = {k: s.rebuilds for k, s in sims.items()}
        for name in order:
            t0 = time.perf_counter()
            sims[name].advance(a.steps)
            times[name].append(time.perf_counter() - t0)
        refused = [k for k, s in sims.items() if a.threads > 1 and not s._team]
        if refused:
            raise SystemExit(f"round {r}: the threads of {refused} could not run as a team (a preemption longer "
                             "than the join wait, dem/_kernels/sync.py) and now run one after another: the "
                             "comparison would be of 2 threads against 1; run again")
        if not same():
            if not a.rounding:
                raise SystemExit(f"round {r}: the trajectories differ")
            parted = r if parted is None else parted
            ok, c = same_work([sims[k].rebuilds - rb0[k] for k in ("this", "baseline")])
            if not ok:
                raise SystemExit(f"round {r}: not the same work: contacts {c}")
        print(f"round {r + 1}/{a.rounds}: this {times['this'][-1] * 1e3:.0f} ms, baseline "
              f"{times['baseline'][-1] * 1e3:.0f} ms, ratio {times['baseline'][-1] / times['this'][-1]:.3f}",
              flush=True)
    speed = [b / t for t, b in zip(times["this"], times["baseline"])]    # > 1: this tree faster
    q = statistics.quantiles(speed, n=4)
    res = dict(baseline=a.baseline, phase=a.phase, threads=a.threads, rounds=a.rounds, steps=a.steps,
               n=sims["this"].state.n, times=times, speed_median=statistics.median(speed), speed_q1=q[0],
               speed_q3=q[2], speed_total=sum(times["baseline"]) / sum(times["this"]),
               parted_at_round=parted, command=" ".join([Path(sys.executable).name] + sys.argv))
    out = work / f"ab_{a.phase}_t{a.threads}.json"
    out.write_text(json.dumps(res, indent=1))
    how = "same trajectory" if parted is None else f"trajectories parted at round {parted}, same work to 1 %"
    print(f"\n{a.phase}, N = {res['n']}, {a.threads} thread(s), {a.rounds} rounds of {a.steps} steps, {how}: "
          f"speed this/baseline median {res['speed_median']:.3f} (IQR {q[0]:.3f}–{q[2]:.3f}), "
          f"summed times {res['speed_total']:.3f}; ms per step this {statistics.median(times['this']) / a.steps * 1e3:.3f}, "
          f"baseline {statistics.median(times['baseline']) / a.steps * 1e3:.3f}. Wrote {out}")


if __name__ == "__main__":
    main()
