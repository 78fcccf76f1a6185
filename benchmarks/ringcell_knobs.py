"""The 2D ring cell's speed–accuracy knobs (docs/ringcell.md): cell size (N), Ω (through the
inertial number I), the averaging window and the CG width, each moved alone from the quick cell
(R_i = 8 d, R_o = 18 d, ν = 0.82, Ω R_i = 0.3 d/T, sampled 100 T every 0.5 T, width d).

    PYTHONPATH=. /usr/bin/python3 benchmarks/ringcell_knobs.py [--work DIR]

For every variant: N, steps, wall time (packing + DEM to the steady-state criterion + sampling +
CG; one core, shared machine: ±20 %), the time of steady state, the torque balance (the spread
of r² σ_φr over the bulk 2 d from the rings, and its mean against −M/(2π) of the ring's
contacts), the standard error of the mean torque, the decay length λ of ω(r)/Ω (exponential
fit) and μ, I at the first bulk point (2 d from the inner ring). The window and width variants
re-use one run's samples (the CG alone is redone), so they cost no DEM time.
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from coupling.ringcell import RingProfiles, RingSetup, cg_profiles, run_ring

QUICK = RingSetup(r_inner=8.0, r_outer=18.0, omega=0.3 / 8.0, nu=0.82)
RUN = dict(t_max=400.0, window=40.0, t_sample=100.0, sample_interval=0.5)


def row(name, prof: RingProfiles, wall):
    r, q, want = prof.torque_balance(2.0)
    lam, _, rms = prof.decay_length()
    ra = prof.setup.gap_bounds[0]
    k = int(np.argmin(np.abs(prof.r - (ra + 2 * prof.setup.diameter))))
    se = np.std(prof.torque_series) / math.sqrt(max(len(prof.torque_series), 1)) / abs(prof.torque)
    print(f"| {name} | {prof.count} | {prof.steps} | {wall:.0f} | {prof.t_steady:.0f} | "
          f"{np.ptp(q) / abs(q.mean()):.1%} | {q.mean() / want - 1:+.1%} | {se:.1%} | {lam:.2f} | "
          f"{prof.mu[k]:.3f} | {prof.inertial[k]:.2g} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="benchmarks/work/ringcell", help="scratch folder (particle files)")
    a = ap.parse_args(argv)
    work = Path(a.work)
    print("| variant | N | steps | wall [s] | t_steady [T] | r²σ spread | r²σ/(−M/2π) − 1 | SE(M) | λ [d] | μ | I |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    t0 = time.perf_counter()
    base = run_ring(QUICK, work / "base", keep_frames=True, **RUN)
    row("quick cell (reference)", base, time.perf_counter() - t0)
    fr = base.frames
    for n_keep, label in ((len(fr) // 4, "window 25 T (last quarter)"), (len(fr) // 2, "window 50 T")):
        t0 = time.perf_counter()
        sub = replace(base, **cg_profiles(QUICK, fr[-n_keep:], 1.0),
                      torque_series=base.torque_series[-n_keep:], torque=float(np.mean(base.torque_series[-n_keep:])))
        row(label, sub, time.perf_counter() - t0)
    for w in (0.5, 2.0):
        t0 = time.perf_counter()
        row(f"CG width {w:g} d", replace(base, **cg_profiles(QUICK, fr, w)), time.perf_counter() - t0)
    for om, label in ((QUICK.omega / 2, "Ω / 2"), (QUICK.omega * 2, "Ω × 2")):
        t0 = time.perf_counter()
        s = replace(QUICK, omega=om)
        row(label, run_ring(s, work / label.replace(" ", ""), **dict(RUN, t_max=RUN["t_max"] * QUICK.omega / om,
                                                                       window=RUN["window"] * QUICK.omega / om,
                                                                       t_sample=RUN["t_sample"] * QUICK.omega / om)),
            time.perf_counter() - t0)
    t0 = time.perf_counter()
    small = RingSetup(r_inner=5.0, r_outer=12.0, omega=0.06, nu=0.78)
    row("test cell R_i 5 d, R_o 12 d, ν 0.78", run_ring(small, work / "small", t_max=300.0, window=40.0,
                                                        t_sample=80.0, sample_interval=0.5), time.perf_counter() - t0)


if __name__ == "__main__":
    main()
