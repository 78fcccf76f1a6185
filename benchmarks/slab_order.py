"""The cut of the threads' blocks: slabs across x (the former sort order) against slabs across the
axis of smallest faces (``dem._kernels.cells.slab_axis``), on the settled pile, in one process.

    PYTHONPATH=. /usr/bin/python3 benchmarks/slab_order.py [--threads 2] [--rounds 14] [--start 30000]

The settle scene (the bundled reference scene settle_n10000) runs to step --start on --threads threads. Then
each round times --steps steps (a multiple of the 1000-step sort schedule, so each begins with a
sort in its own order) once with every sort across x and once across the slab axis, after
--steps steps of warm-up in that order; the two alternate which goes first. A noisy machine
changes speed from second to second, so the comparison is the median of the per-round ratios
(slab axis / x), not a ratio of medians of separate runs. The sort order changes the bits of the
run, not its physics; both orders give the same bits on any number of threads.

This compares grainbridge with itself; speed against LAMMPS comes from dem_throughput.py.
Writes benchmarks/work/slab_order.json (work dir: --work).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import dem._kernels.cells as kcells  # noqa: E402
from dem import Simulation, load_scene, reference_scene  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2, help="threads (default 2)")
    ap.add_argument("--rounds", type=int, default=14, help="interleaved rounds (default 14)")
    ap.add_argument("--start", type=int, default=30000, help="step the timing starts at (default 30000)")
    ap.add_argument("--steps", type=int, default=1000, help="timed steps per run (multiple of 1000)")
    ap.add_argument("--work", type=Path, default=REPO / "benchmarks" / "work")
    a = ap.parse_args(argv)
    for key, val, low in (("--threads", a.threads, 1), ("--rounds", a.rounds, 1), ("--start", a.start, 0),
                          ("--steps", a.steps, 1000)):
        if val < low:
            ap.error(f"{key} = {val}: must be ≥ {low}")
    if a.steps % 1000 or a.start % 1000:
        ap.error(f"--start = {a.start}, --steps = {a.steps}: both must be multiples of the 1000-step sort schedule")

    slab = kcells.slab_axis
    mode = {"x": False}
    kcells.slab_axis = lambda *args: 0 if mode["x"] else slab(*args)

    scene = load_scene(reference_scene("settle_n10000"))
    sim = Simulation(scene, threads=a.threads)
    t0 = time.perf_counter()
    sim.advance(a.start)
    print(f"settle to step {a.start} on {a.threads} threads: {time.perf_counter() - t0:.1f} s "
          f"(slab axis {slab(sim.state.x, sim._L, sim._periodic, 3)})", flush=True)
    times = {"x": [], "slab": []}
    for r in range(a.rounds):
        for name in (("x", "slab") if r % 2 == 0 else ("slab", "x")):
            mode["x"] = name == "x"
            sim.advance(a.steps)
            t = time.perf_counter()
            sim.advance(a.steps)
            times[name].append((time.perf_counter() - t) / a.steps * 1e6)
        print(f"round {r + 1}/{a.rounds}: x {times['x'][-1]:.0f} µs/step, slab axis {times['slab'][-1]:.0f} "
              f"µs/step, ratio {times['slab'][-1] / times['x'][-1]:.3f}", flush=True)
    ratios = [s / x for s, x in zip(times["slab"], times["x"])]
    res = dict(threads=a.threads, rounds=a.rounds, start=a.start, steps=a.steps,
               us_per_step_x=times["x"], us_per_step_slab=times["slab"], ratios=ratios,
               median_ratio=statistics.median(ratios), below_one=sum(q < 1 for q in ratios))
    print(f"slab axis / x: median {res['median_ratio']:.3f} ({res['below_one']} of {a.rounds} rounds below 1); "
          f"medians {statistics.median(times['slab']):.0f} / {statistics.median(times['x']):.0f} µs/step")
    a.work.mkdir(parents=True, exist_ok=True)
    out = a.work / "slab_order.json"
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=1))
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
