"""The threaded step's blocks on the settled pile for 1 … 32 threads, without running them: the
inputs of the scaling model in docs/performance.md ("The settled pile on several threads").

    PYTHONPATH=. /usr/bin/python3 benchmarks/pile_blocks.py [--work benchmarks/work]

For the settled pile of benchmarks/dem_throughput.py (``--scenes pile`` makes it; this script
makes it too when it is missing: the settle scene's 75000 steps, about 1.5 min on 2 threads),
after 1000 further steps (the first spatial sort), it cuts the Verlet list into nt blocks of
equal pair shares exactly as the threaded kernel does (``soft._pair_blocks``, ``soft._ghosts``:
the blocks of its first list interval, before any rebalancing) and reports for each nt

- the ghost pairs (pairs from rows below a block into it, computed a second time by the block's
  thread) and their fraction of the listed pairs;
- the largest block's work (own pairs + ghosts) over P/nt, and the pair phase's speed-up bound
  P / max work (equal shares) and nt / (1 + ghost fraction) (shares balanced on work);
- the serial cost of one recut of the blocks (``_ghosts``), done at every list rebuild and every
  ``soft.REBALANCE_EVERY`` steps, per step;
- the bytes per thread of the arrays a step streams (particle rows over the block's particles,
  pair arrays over its pairs), against the 512 KiB L2 of one Zen 2/3 core.

It runs no thread team, so it measures the same on any machine; its figures are the model's
inputs, the 2-thread run (dem_throughput.py --scenes pile) is the check.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"), help="work folder (the pile's home)")
    ap.add_argument("--threads", default="1,2,4,8,16,32", help="block counts (default 1,2,4,8,16,32)")
    a = ap.parse_args(argv)
    import dem_throughput as dt
    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    dt.prepare_pile(work)

    import numpy as np
    from dem import Simulation
    from dem._kernels.soft import REBALANCE_EVERY, _ghosts, _pair_blocks

    sim = Simulation.resume(dt.pile_dir(work), threads=1)
    sim.advance(1000)
    ptr, nbr, shift, hist = sim._ptr, sim._nbr, sim._shift, sim._hist
    n = ptr.shape[0] - 1
    P = int(ptr[n])
    touching = sim.record()["contacts"]
    # bytes a step streams: per particle the packed rows (x, v_pred, a, m), omega_pred, v, omega, a,
    # alpha (read and written by the gather), the force and torque buffer rows and the wall history;
    # per listed pair its neighbour index, its row, its image shift and its contact history
    per_particle = 8 * (sim._pk.shape[1] + sim._wp.shape[1] + 5 * 3 + 2 * 3 + 3)
    per_pair = nbr.itemsize + 8 + shift.shape[1] * shift.itemsize + hist.shape[1] * hist.itemsize
    print(f"settled pile: N = {n}, listed pairs P = {P}, touching {touching}; a step streams "
          f"{per_particle} B per particle and {per_pair} B per listed pair: "
          f"{(n * per_particle + P * per_pair) / 2**20:.2f} MiB in all")
    rows_out = []
    print("| threads | ghost pairs | ghosts / P | largest block's work / (P/nt) | pair-phase bound, equal shares "
          "| bound, balanced: nt/(1+g) | recut (serial) per step [µs] | streamed per thread [KiB] |")
    print("|---|---|---|---|---|---|---|---|")
    for nt in [int(t) for t in a.threads.split(",")]:
        share = np.full(nt, 1.0 / nt)
        rows = _pair_blocks(ptr, n, share)
        _ghosts(ptr, nbr, shift, hist, rows)          # compile / warm
        reps = []
        for _ in range(5):
            t0 = time.perf_counter()
            g = _ghosts(ptr, nbr, shift, hist, rows)
            reps.append(time.perf_counter() - t0)
        gptr = g[0]
        gh = np.array([gptr[k, n] - gptr[k, 0] for k in range(nt)])
        work_ = np.diff(ptr[rows]) + gh
        frac = gh.sum() / P
        per_thread = (n / nt * per_particle + work_.max() * per_pair) / 1024
        recut = 1e6 * float(np.median(reps)) / REBALANCE_EVERY
        rows_out.append((nt, int(gh.sum()), frac, work_.max() / (P / nt), P / work_.max(), nt / (1 + frac), recut,
                         per_thread))
        print(f"| {nt} | {gh.sum()} | {frac:.2%} | {work_.max() / (P / nt):.3f} | {P / work_.max():.2f} | "
              f"{nt / (1 + frac):.2f} | {recut:.1f} | {per_thread:.0f} |", flush=True)
    return rows_out


if __name__ == "__main__":
    main()
