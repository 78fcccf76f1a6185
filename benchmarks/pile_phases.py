"""Per-phase clocks of the thread team on the settled pile: where the second thread's time goes
(docs/performance.md, "The settled pile on several threads").

    PYTHONPATH=. /usr/bin/python3 benchmarks/pile_phases.py [--steps 1500] [--repeats 2] [--work benchmarks/work]

The clocks are not in the product's kernels: this script exports the checkout's ``dem`` package
(``git archive HEAD``) into ``<work>/phases-tree/``, adds a ``clock_gettime`` (``sync.monotonic``)
around each phase and each barrier of ``soft._team_steps`` and around the serial recut of the
blocks in ``soft.run_steps_parallel`` (the edits are the ``EDITS`` below, applied by exact text
replacement: the script stops if the kernel's text no longer matches), compiles that copy (its own
Numba cache, a minute or two the first time) and runs the settled pile of
``dem_throughput.py --scenes pile`` (made when missing) on 2 threads: 1000 steps of warm-up, then
``--steps`` steps with the clocks on. Printed per thread, in µs per step: the pair phase, the wait
at the first barrier, the gather (walls, kick), the wait at the second barrier, the thread's own
pairs and ghost pairs; and the recut's cost per step. Also the same pile on one thread (the serial
kernel, unmodified) for the work inflation: the threads' busy time summed over the one thread's.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

EDITS = [
    ("def _team_steps(s0, nsteps, stop, check, acc0, dt, t0, law, mono, ps, box, tabs, walls, lists, whist, team, fixed):",
     "def _team_steps(s0, nsteps, stop, check, acc0, dt, t0, law, mono, ps, box, tabs, walls, lists, whist, team, fixed, prof):"),
    ("""            spent += monotonic() - c0
            barrier(bar, nt)
            c0 = monotonic()
            _thread_gather(""", """            c1 = monotonic()
            spent += c1 - c0
            prof[t, 0] += c1 - c0
            barrier(bar, nt)
            c0 = monotonic()
            prof[t, 1] += c0 - c1
            _thread_gather("""),
    ("""                           wmot, wtab, whist, wload, tnow, dt, s == nsteps - 1, wbuf, mono, cmax, fixed)
            spent += monotonic() - c0
            barrier(bar, nt)
            s += 1""", """                           wmot, wtab, whist, wload, tnow, dt, s == nsteps - 1, wbuf, mono, cmax, fixed)
            c1 = monotonic()
            spent += c1 - c0
            prof[t, 2] += c1 - c0
            barrier(bar, nt)
            prof[t, 3] += monotonic() - c1
            prof[t, 4] += 1
            s += 1"""),
    ("def run_steps_parallel(nsteps, dt, t0, law, mono, hgrid, ps, box, tabs, walls, nl, hists, work, fixed, team, share):",
     "def run_steps_parallel(nsteps, dt, t0, law, mono, hgrid, ps, box, tabs, walls, nl, hists, work, fixed, team, share, prof):"),
    ("""            _team_steps(s, nsteps, stop, check, nlist[0], dt, t0, law, mono, ps, box, tabs, walls,
                        (ptr, nbr, prow, shift, hist, pk, wp), whist,
                        (rows, gch, ghosts, fbuf, tbuf, sbi, sbo, srow, spair, cmax, bar, out, busy), fixed)""",
     """            e0 = monotonic()
            _team_steps(s, nsteps, stop, check, nlist[0], dt, t0, law, mono, ps, box, tabs, walls,
                        (ptr, nbr, prow, shift, hist, pk, wp), whist,
                        (rows, gch, ghosts, fbuf, tbuf, sbi, sbo, srow, spair, cmax, bar, out, busy), fixed, prof)
            e1 = monotonic()
            prof[0, 5] += e1 - e0"""),
    ("""                if not np.array_equal(nrows, rows):
                    rows = nrows
                    gch = _gather_chunks(rows, per)
                    ghosts = _ghosts(ptr, nbr, shift, hist, rows)
                check = True""", """                if not np.array_equal(nrows, rows):
                    rows = nrows
                    gch = _gather_chunks(rows, per)
                    ghosts = _ghosts(ptr, nbr, shift, hist, rows)
                prof[1, 5] += monotonic() - e1
                for tt in range(nthreads):
                    prof[tt, 6] = ghosts[0][tt, n] - ghosts[0][tt, 0]
                    prof[tt, 7] = ptr[rows[tt + 1]] - ptr[rows[tt]]
                check = True"""),
]
SIM_EDITS = [
    ("*out, team = ksoft.run_steps_parallel(*args, self._team, self._share)",
     "*out, team = ksoft.run_steps_parallel(*args, self._team, self._share, self._prof)"),
    ("        self._share = None  #", "        self._prof = np.zeros((64, 8))\n        self._share = None  #"),
]


def export_tree(work: Path) -> Path:
    tree = work / "phases-tree"
    tmp = work / "phases-tree.tmp"
    subprocess.run(["rm", "-rf", str(tmp)], check=True)
    tmp.mkdir(parents=True)
    arch = subprocess.run(["git", "-C", str(REPO), "archive", "HEAD", "dem"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=arch, check=True)
    for rel, edits in (("dem/_kernels/soft.py", EDITS), ("dem/simulation.py", SIM_EDITS)):
        p = tmp / rel
        s = p.read_text()
        for a, b in edits:
            if s.count(a) != 1:
                raise SystemExit(f"{rel}: the kernel's text changed (an edit of pile_phases.py no longer applies):\n{a}")
            s = s.replace(a, b)
        p.write_text(s)
    old = tree.with_suffix(".old")
    if tree.exists():
        tree.rename(old)
    tmp.rename(tree)
    subprocess.run(["rm", "-rf", str(old)], check=True)
    return tree


def worker(spec: dict) -> dict:
    import time
    import numpy as np
    from dem import Simulation
    sim = Simulation.resume(spec["pile"], threads=spec["threads"])
    sim.advance(1000)
    if spec["threads"] > 1:
        sim._prof[:] = 0
    t0 = time.perf_counter()
    sim.advance(spec["steps"])
    wall = time.perf_counter() - t0
    res = dict(threads=spec["threads"], us_per_step=1e6 * wall / spec["steps"], team=bool(getattr(sim, "_team", True)))
    if spec["threads"] > 1:
        p = sim._prof
        st = p[0, 4]
        res["threads_"] = [dict(pair=1e6 * p[t, 0] / st, barrier1=1e6 * p[t, 1] / st, gather=1e6 * p[t, 2] / st,
                                barrier2=1e6 * p[t, 3] / st, own_pairs=int(p[t, 7]), ghosts=int(p[t, 6]))
                           for t in range(spec["threads"])]
        res["recut_us_per_step"] = 1e6 * p[1, 5] / spec["steps"]
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(json.loads(a.worker))))
        return
    import dem_throughput as dt
    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    dt.prepare_pile(work)
    tree = export_tree(work)
    for rep in range(a.repeats):
        for threads, root in ((1, REPO), (2, tree)):
            env = dict(os.environ, PYTHONPATH=str(root), NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1")
            spec = dict(pile=str(dt.pile_dir(work)), threads=threads, steps=a.steps)
            p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)],
                               capture_output=True, text=True, env=env)
            if p.returncode != 0:
                raise SystemExit(p.stderr[-3000:])
            r = json.loads(p.stdout.strip().splitlines()[-1])
            print(f"[{rep + 1}/{a.repeats}] {threads} thread(s): {r['us_per_step']:.0f} µs per step"
                  + ("" if r["team"] else " (the team was refused: the threads ran one after another)"), flush=True)
            if threads > 1:
                busy = 0.0
                for t, q in enumerate(r["threads_"]):
                    busy += q["pair"] + q["gather"]
                    print(f"    thread {t}: pair {q['pair']:.0f}, wait 1 {q['barrier1']:.0f}, gather {q['gather']:.0f}, "
                          f"wait 2 {q['barrier2']:.0f} µs/step; own pairs {q['own_pairs']}, ghosts {q['ghosts']}")
                print(f"    recut {r['recut_us_per_step']:.1f} µs/step; threads' busy time summed {busy:.0f} µs/step "
                      f"(work inflation = that over the one thread's step)", flush=True)


if __name__ == "__main__":
    main()
