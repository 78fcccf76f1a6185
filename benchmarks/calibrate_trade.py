"""The speed–accuracy trade of element tests: one calibration at several cell sizes and strain rates.

    PYTHONPATH=. /usr/bin/python3 benchmarks/calibrate_trade.py [--counts 500,1000,2000]
        [--rates 3e-4,1e-3,3e-3] [--config coupling/calibrate/configs/periodic_2d_quick.toml]
        [--workers 1] [--only N:RATE,...] [--seeds 1,2,...] [--work benchmarks/work/calibrate_trade]

Each (N, rate) is the config (default: the quick 2D calibration, periodic_2d_quick.toml: modes 0,
2, 4 at p0 = 5, 10, 20, the pressure-dependent moduli fitted, one test left out and predicted) with
its ``[defaults] count`` and ``rate`` replaced, ``row_every`` scaled with 1/rate so that every
run has a row per Δγ = 5e-4 (the same curves' resolution), and ``chunk`` (steps between box
deformations, default 10) lowered where the element requires it (a chunk's largest strain,
rate · servo_cap · chunk · dt, at most 1e-4: chunk 3 at rate 3e-3). Everything else — seeds, strains,
pressures, the fit — is the config's. Each calibration runs through
``coupling.calibrate.calibrate_config`` on ``--workers`` processes (default 1: then the wall time
is the sum of the tests').

``--seeds``: each (N, rate) once per [calibrate] seed given (default: the config's own), so that
the packing-to-packing scatter of the fitted parameters is measured; a run folder's name then ends
in ``_seed<seed>``.

Per run: the wall time of the calibration, the sum of its tests' wall times (comparable across
worker counts), the particle-steps (Σ particles × steps, preparation and loading), the nominal
inertial number I = rate / sqrt(p0/ρ) at p0 = 10 (ρ = 4/π: a disk of diameter 1 has mass 1) and
the largest measured I of the loading rows of the shear tests (column ``inertial`` of their
curves.csv), the fitted B, G, s_max, n_B, n_G (± std), A0, the usable flag, the curves the fit left
out, and the left-out test's RMS prediction error relative to its range (each predicted quantity).

Writes ``WORK/trade.json`` and ``WORK/trade.md`` (the table docs/calibrate.md quotes) and each
run's calibration folder ``WORK/N<count>_rate<rate>/``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

RHO = 4.0 / math.pi
ROW_STRAIN = 5e-4          # strain between rows, as the quick config's 500 steps at rate 1e-3, dt 1e-3


def _floats(text, what):
    try:
        out = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"{what} = {text!r}: give numbers separated by commas") from None
    if not out or any(not (math.isfinite(v) and v > 0) for v in out):
        raise SystemExit(f"{what} = {text!r}: give positive numbers separated by commas")
    return out


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def write_config(base: dict, count: int, rate: float, path: Path, seed=None) -> None:
    """The base config with [defaults] count, rate and row_every replaced (module docstring), and
    [calibrate] seed when ``seed`` is given."""
    d = json.loads(json.dumps(base))
    if seed is not None:
        d.setdefault("calibrate", {})["seed"] = int(seed)
    dfl = d.setdefault("defaults", {})
    dt = dfl.get("contact_time", 0.05) / dfl.get("dt_fraction", 50.0)
    chunk = int(dfl.get("chunk", 10))
    # the element's limit: a chunk's strain rate · servo_cap · chunk · dt at most MAX_CHUNK_STRAIN
    from dem.element import MAX_CHUNK_STRAIN
    chunk = max(1, min(chunk, int(MAX_CHUNK_STRAIN / (rate * dfl.get("servo_cap", 10.0) * dt) + 1e-9)))
    row = max(chunk, int(round(ROW_STRAIN / (rate * dt) / chunk)) * chunk)
    dfl.update(count=int(count), rate=float(rate), row_every=row, chunk=chunk)
    lines = [f"# calibrate_trade: {count} particles, rate {rate:g}, row_every {row}, chunk {chunk}"]
    for sec in ("calibrate", "defaults"):
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in d.get(sec, {}).items()]
    for t in d["tests"]:
        lines.append("[[tests]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in t.items()]
    path.write_text("\n".join(lines) + "\n")


def max_inertial(folder: Path, labels) -> float:
    """The largest I of the loading rows of the shear tests (modes 2, 4) in their curves.csv."""
    worst = 0.0
    for lab in labels:
        f = folder / "tests" / lab / "curves.csv"
        if not f.exists():
            continue
        with open(f) as fh:
            for r in csv.DictReader(fh):
                if int(r["mode"]) in (2, 4):
                    worst = max(worst, float(r["inertial"]))
    return worst


def run_one(base, count, rate, work: Path, workers: int, seed=None) -> dict:
    from coupling.calibrate import calibrate_config
    name = f"N{count}_rate{rate:g}" + ("" if seed is None else f"_seed{seed}")
    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    cfg = folder.parent / f"{name}.toml"
    write_config(base, count, rate, cfg, seed)
    t0 = time.perf_counter()
    res = calibrate_config(cfg, folder / "calibration", executor="process" if workers > 1 else "serial",
                           workers=workers, force=True)
    wall = time.perf_counter() - t0
    f, outs = res["fit"], res["outcomes"]
    psteps = sum(o.cost.get("particles", 0) * o.cost.get("steps", 0) for o in outs if o.ok)
    row = dict(count=count, rate=rate, seed=int(seed if seed is not None else base.get("calibrate", {}).get("seed", 1)),
               wall=wall, test_seconds=sum(o.seconds for o in outs),
               particle_steps=psteps, I_nominal=rate / math.sqrt(10.0 / RHO),
               I_max=max_inertial(folder / "calibration", [o.label for o in outs if o.ok]),
               failed=[o.label for o in outs if not o.ok], left_out=[l for l, _ in f.left_out],
               keys=list(f.keys), s2=f.s2, p_ref=f.params.p_ref)
    for k in ("B", "G", "A0", "A_max", "beta_A", "s_max", "n_B", "n_G"):
        row[k] = f.value(k)
        row[k + "_std"] = f.std.get(k, 0.0)
    from coupling.calibrate.fit import usability
    row["usable"] = usability(f, res["config"].dim)[0]
    row["loo"] = res["loo_what"]
    row["loo_error"] = {t: rel for pr, _, errs in res["predictions"] for t, (_, rel) in zip(pr.targets, errs)}
    return row


def table(rows) -> str:
    L = ["| N | rate | seed | I nominal (p0 = 10) | I max (shear rows) | wall [s] | Σ tests [s] | particle-steps "
         "| B ± std | G ± std | s_max ± std | n_B ± std | n_G ± std | usable | curves left out | "
         "left-out test's error (of its range) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def pm(k, f=".3g"):
            return f"{r[k]:{f}} ± {r[k + '_std']:.2g}"
        err = ", ".join(f"{t} {v:.0%}" for t, v in r["loo_error"].items()) or "—"
        L.append(f"| {r['count']} | {r['rate']:g} | {r.get('seed', 1)} | {r['I_nominal']:.2g} | {r['I_max']:.2g} | {r['wall']:.0f} | "
                 f"{r['test_seconds']:.0f} | {r['particle_steps']:.3g} | {pm('B')} | {pm('G')} | "
                 f"{pm('s_max', '.3f')} | {pm('n_B', '.2f')} | {pm('n_G', '.2f')} | "
                 f"{'yes' if r['usable'] else 'no'} | {', '.join(r['left_out'] + r['failed']) or '—'} | "
                 f"{r['loo']}: {err} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(REPO / "coupling/calibrate/configs/periodic_2d_quick.toml"))
    ap.add_argument("--counts", default="500,1000,2000")
    ap.add_argument("--rates", default="3e-4,1e-3,3e-3")
    ap.add_argument("--only", default=None, help="N:RATE pairs to run instead of the full grid, e.g. 500:1e-3,1000:3e-3")
    ap.add_argument("--seeds", default=None, help="[calibrate] seeds, each (N, rate) run once per seed, e.g. 1,2,3 "
                                                  "(default: the config's)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--work", default=str(REPO / "benchmarks/work/calibrate_trade"))
    a = ap.parse_args(argv)
    if a.workers < 1:
        raise SystemExit(f"--workers = {a.workers}: allowed an integer >= 1")
    with open(a.config, "rb") as fh:
        base = tomllib.load(fh)
    if a.only:
        pairs = []
        for item in a.only.split(","):
            n, _, r = item.partition(":")
            try:
                pairs.append((int(n), float(r)))
            except ValueError:
                raise SystemExit(f"--only: {item!r}: give N:RATE, e.g. 500:1e-3") from None
    else:
        pairs = [(int(n), r) for n in _floats(a.counts, "--counts") for r in _floats(a.rates, "--rates")]
    seeds = [None]
    if a.seeds:
        try:
            seeds = [int(v) for v in a.seeds.split(",") if v.strip()]
        except ValueError:
            raise SystemExit(f"--seeds = {a.seeds!r}: give integers separated by commas") from None
        if not seeds or any(not (0 <= v < 2 ** 63) for v in seeds):
            raise SystemExit(f"--seeds = {a.seeds!r}: allowed integers 0 <= seed < 2**63, separated by commas")
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    load0 = os.getloadavg()[0]
    for n, r in pairs:
        for sd in seeds:
            print(f"calibrate_trade: N = {n}, rate = {r:g}" + ("" if sd is None else f", seed = {sd}") + " ...",
                  flush=True)
            rows.append(run_one(base, n, r, work, a.workers, sd))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
            (work / "trade.json").write_text(json.dumps(rows, indent=1))
    head = (f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {a.workers} worker(s), load average "
            f"{load0:.1f} at the start and {os.getloadavg()[0]:.1f} at the end\n\n")
    (work / "trade.md").write_text(head + table(rows))
    print(head + table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
