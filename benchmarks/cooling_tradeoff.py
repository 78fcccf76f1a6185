"""What a cooling run costs and what it gives: the event-driven engine against the soft-sphere
engine at several contact times and time steps, on the cooling scene, in one command.

    PYTHONPATH=. /usr/bin/python3 benchmarks/cooling_tradeoff.py [--seeds 101,202,303]
        [--contact-times 0.02,0.01,0.005,0.002,0.001] [--work DIR] [--figure docs/figures/cooling_tradeoff.png]

The gas: N = 2000 spheres (d = m = 1), ν = 0.25, r = 0.9, periodic, random placement and Maxwell
velocities (⟨v²⟩ = 1), eight seeds (the scene of tests/test_cooling.py); every engine runs to the
same t = 2τ (τ = 7.7904, Haff's law with the Enskog collision frequency, validation case 18). Runs
from the same start decorrelate after a few collisions (the dynamics is chaotic), so every number
carries the sampling noise of the seeds: the standard error of the mean fitted τ is given.

- event: ``dem.event.EventSimulation``, r = 0.9 (instantaneous collisions).
- soft: ``dem.Simulation``, linear spring–dashpot given as (r = 0.9, contact time t_c) for each
  ``--contact-times`` at dt = t_c/50, and at t_c = 0.005 (the reference scene) also dt = t_c/20
  and t_c/10.

Timed: the run of each engine in this process after a warm-up run (no compilation, no scene
loading), wall and CPU time, one thread. Accuracy of each configuration (mean curve of the seeds):

- against Haff's law with the Enskog τ: the fitted τ (``coupling.compare.fit_haff_tau``, mean
  over the seeds) relative to the Enskog τ, and the largest |E/E_Haff − 1| over t < 2τ;
- against the event-driven result (hard spheres, the t_c → 0 limit of the soft engine): the
  fitted τ relative to the event-driven one, and the largest |E/E_event − 1| over t < 2τ.

Writes benchmarks/work/cooling_tradeoff.{json,md} and the figure (cost against accuracy).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TAU = None  # filled from the scene


def scenes(seed: int, t_c: float, dt: float, duration: float):
    from dem import scene_from_dict
    n = 2000
    L = (n * math.pi / 6 / 0.25) ** (1 / 3)
    d = {"scene": {"name": "cooling-tradeoff", "dimension": 3, "seed": seed},
         "domain": {"lower": [0.0] * 3, "upper": [L] * 3, "periodic": [True] * 3},
         "species": [{"name": "grain", "density": 6.0 / math.pi}],
         "particles": {"count": n, "size": {"distribution": "mono", "diameter": 1.0},
                       "velocity": {"kind": "maxwell", "rms": 1.0}},
         "interactions": [{"species": ["grain", "grain"],
                           "normal": {"restitution": 0.9, "contact_time": t_c}}],
         "run": {"dt": dt, "duration": duration, "skin": 0.1},
         "output": {"series_interval": 0.05}}
    soft = scene_from_dict(d)
    d["scene"]["engine"] = "event"
    d["run"] = {"duration": duration}
    return soft, scene_from_dict(d)


def timed(run):
    w, c = time.perf_counter(), time.process_time()
    sim = run()
    return sim, time.perf_counter() - w, time.process_time() - c


def curve(sim, rot=True):
    t = np.asarray(sim.series["t"])
    e = np.asarray(sim.series["E_trans"]) + (np.asarray(sim.series["E_rot"]) if rot else 0.0)
    return t, e / e[0]


def main(argv=None):
    from continuum.kinetic import haff_energy_ratio, haff_tau
    from coupling.compare import fit_haff_tau
    from dem import Simulation
    from dem.event import EventSimulation

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="101,202,303,404,505,606,707,808")
    ap.add_argument("--contact-times", default="0.02,0.01,0.005,0.002,0.001")
    ap.add_argument("--work", default=str(REPO / "benchmarks" / "work"))
    ap.add_argument("--figure", default=str(REPO / "docs" / "figures" / "cooling_tradeoff.png"))
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    tcs = [float(s) for s in a.contact_times.split(",")]
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    tau = haff_tau(0.25, 0.9, 1.0 / 3.0, 1.0, 1.0)
    T = 2.0 * tau
    configs = [("event", None, None)] + [("soft", tc, tc / 50) for tc in tcs]
    if 0.005 in tcs:
        configs += [("soft", 0.005, 0.005 / 20), ("soft", 0.005, 0.005 / 10)]
    # warm-up: load or compile the kernels of both engines
    s, e = scenes(1, 0.005, 1e-4, 0.05)
    Simulation(s).run()
    EventSimulation(e).run()
    results = []
    for kind, tc, dt in configs:
        walls, cpus, curves, taus = [], [], [], []
        for seed in seeds:
            soft, ev = scenes(seed, tc or 0.005, dt or 1e-4, T)
            if kind == "event":
                sim, w, c = timed(lambda: EventSimulation(ev).run())
                t, r = curve(sim, rot=False)
            else:
                sim, w, c = timed(lambda: Simulation(soft).run())
                t, r = curve(sim)
            walls.append(w)
            cpus.append(c)
            curves.append((t, r))
            taus.append(fit_haff_tau(t, r, t_max=T))
        t0 = curves[0][0]
        mean = np.mean([np.interp(t0, t, r) for t, r in curves], axis=0)
        res = dict(engine=kind, t_c=tc, dt=dt, dt_over_tc=(tc / dt) if tc else None,
                   wall=statistics.median(walls), cpu=statistics.median(cpus), t=t0.tolist(),
                   E=mean.tolist(), tau_fit=float(np.mean(taus)), tau_fit_seeds=taus,
                   tau_sem=float(np.std(taus, ddof=1) / math.sqrt(len(taus))) if len(taus) > 1 else 0.0,
                   collisions=getattr(sim, "counters", {}).get("collisions"))
        sel = t0 < T
        res["haff_dev"] = float(np.max(np.abs(mean[sel] / haff_energy_ratio(t0[sel], tau) - 1)))
        results.append(res)
        label = "event-driven" if kind == "event" else f"soft t_c = {tc:g}, dt = t_c/{tc / dt:.0f}"
        print(f"{label:34s} wall {res['wall']:7.2f} s  CPU {res['cpu']:7.2f} s  τ_fit/τ_Enskog − 1 = "
              f"{res['tau_fit'] / tau - 1:+.4f} ± {res['tau_sem'] / tau:.4f}  max|E/E_Haff − 1| = "
              f"{res['haff_dev']:.4f}", flush=True)
    ev = results[0]
    te, ee = np.asarray(ev["t"]), np.asarray(ev["E"])
    for res in results:
        t, e = np.asarray(res["t"]), np.asarray(res["E"])
        sel = t < T
        res["event_dev"] = float(np.max(np.abs(e[sel] / np.interp(t[sel], te, ee) - 1)))
    lines = [f"Cooling, N = 2000, ν = 0.25, r = 0.9, to t = 2τ = {T:.3f} (τ = {tau:.4f}, Enskog); "
             f"seeds {', '.join(map(str, seeds))}; median wall and CPU time of one run, one thread.", "",
             "| engine | t_c | dt | wall s | CPU s | CPU / event's | τ_fit/τ_Enskog − 1 | τ_fit/τ_event − 1 | max \\|E/E_Haff − 1\\| | max \\|E/E_event − 1\\| |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        lines.append(
            f"| {res['engine']} | {'—' if res['t_c'] is None else format(res['t_c'], 'g')} | "
            f"{'—' if res['dt'] is None else 't_c/' + format(res['dt_over_tc'], '.0f')} | {res['wall']:.2f} | "
            f"{res['cpu']:.2f} | {res['cpu'] / ev['cpu']:.0f}× | {res['tau_fit'] / tau - 1:+.2%} ± "
            f"{res['tau_sem'] / tau:.2%} | {res['tau_fit'] / ev['tau_fit'] - 1:+.2%} | "
            f"{res['haff_dev']:.2%} | {res['event_dev']:.2%} |")
    md = "\n".join(lines)
    print()
    print(md)
    (work / "cooling_tradeoff.json").write_text(json.dumps(dict(tau=tau, results=results), indent=1))
    (work / "cooling_tradeoff.md").write_text(md + "\n")
    _figure(Path(a.figure), results, tau, T)
    print(f"\nwrote {work / 'cooling_tradeoff.json'}, {work / 'cooling_tradeoff.md'} and {a.figure}")
    return 0


def _figure(path: Path, results, tau, T):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from continuum.kinetic import haff_energy_ratio

    fig, axs = plt.subplots(1, 2, figsize=(12.5, 4.6), dpi=110)
    ax = axs[0]
    ev = results[0]
    for res in results:
        x = res["cpu"]
        err = res["tau_sem"] / tau
        if res["engine"] == "event":
            ax.errorbar(x, res["tau_fit"] / tau - 1, yerr=err, fmt="s", color="tab:green", ms=9,
                        label="event-driven: τ_fit/τ_Enskog − 1")
            continue
        ax.errorbar(x, res["tau_fit"] / tau - 1, yerr=err, fmt="o", color="tab:blue", ms=6)
        ax.errorbar(x, res["tau_fit"] / ev["tau_fit"] - 1, yerr=math.hypot(err, ev["tau_sem"] / tau),
                    fmt="^", color="tab:orange", ms=6)
        ax.annotate(f"t_c = {res['t_c']:g}, dt = t_c/{res['dt_over_tc']:.0f}",
                    (x, res["tau_fit"] / ev["tau_fit"] - 1), fontsize=7, xytext=(5, -3),
                    textcoords="offset points")
    ax.errorbar([], [], fmt="o", color="tab:blue", label="soft: τ_fit/τ_Enskog − 1")
    ax.errorbar([], [], fmt="^", color="tab:orange", label="soft: τ_fit/τ_event − 1")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("CPU time to t = 2τ [s], one thread")
    ax.set_ylabel("relative error of the fitted Haff τ")
    ax.set_title("Cost and accuracy, N = 2000 cooling gas (mean of the seeds)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax = axs[1]
    t = np.asarray(results[0]["t"])
    ax.plot(t / tau, np.asarray(results[0]["E"]) / haff_energy_ratio(t, tau), "-", color="tab:green",
            lw=2, label="event-driven")
    for res in results[1:]:
        tt = np.asarray(res["t"])
        ax.plot(tt / tau, np.asarray(res["E"]) / haff_energy_ratio(tt, tau), "-", lw=1,
                label=f"soft t_c = {res['t_c']:g}, dt = t_c/{res['dt_over_tc']:.0f}")
    ax.axhline(1.0, color="k", ls="--", lw=1)
    ax.set_xlabel("t / τ")
    ax.set_ylabel("E / E_Haff (Enskog τ)")
    ax.set_title("Departure from Haff's law (mean of the seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
