"""Snapshot write time: the former hand-written VTU writer against meshio's, on the real sizes.

Until commit 09a0813 ``dem.io.write_vtu`` built the VTK XML itself (inline base64, uncompressed);
now meshio writes it (``dem.io.vtk``). This script times both in one process, interleaved repeat
by repeat (old, new, new zlib, new lzma, ...), on exactly the arrays the soft engine's run writer
passes (``dem/simulation.py``, ``Simulation.snapshot_arrays``: point data id, radius, velocity,
angular_velocity, species, mass; line cells with force, branch, contact_kind):

* settle: ``demos/scenes/settle_n10000.toml``, N = 10⁴ — the particle arrays of the scene's state;
  the contacts of the *settled* pile, which a snapshot of the run's end holds (docs/performance.md:
  4.8 contacts per particle, i.e. 2.4·10⁴ pairs, and the bottom layer on the floor). A fresh
  scene has no contacts yet, so the script makes that many: each particle's nearest neighbours up
  to 2.4·10⁴ pairs, forces and branch vectors of a unit packing (their values do not change the
  cost of raw base64; they change zlib's by a few per cent), and the 400 lowest grains on the floor;
* cooling: ``demos/scenes/cooling_n20000.toml``, N = 2·10⁴ — the scene's state and its own
  contacts (``Simulation.contacts()``; a dilute gas has few).

The old writer is taken from git history (``git show COMMIT:dem/io.py`` into a temporary module).
Each write is timed whole (``perf_counter`` around the call: encoding, writing, fsync, rename);
every file is read back with ``dem.io.read_vtu`` and checked equal to the arrays once.

    PYTHONPATH=. /usr/bin/python3 benchmarks/snapshot_write.py [--repeats 7] [--old-commit 09a0813]
        [--cases settle,cooling] [--compressions none,zlib,lzma] [--work DIR]

Prints the medians (and min–max) of the repeats, the file sizes and the ratios new/old as a
markdown table; writes DIR/snapshot_write.json (default benchmarks/work/). Results in docs/io.md.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dem import Simulation, load_scene  # noqa: E402
from dem.io import read_vtu, write_vtu  # noqa: E402

SCENES = {"settle": "settle_n10000.toml", "cooling": "cooling_n20000.toml"}
#: the settled pile's pair contacts per particle (docs/performance.md, settle_compare: 4.8 counted
#: twice per pair, as LAMMPS' compute contact/atom does)
SETTLED_PAIRS_PER_PARTICLE = 2.4


def old_writer(commit: str):
    """``write_vtu`` of dem/io.py at ``commit`` (git history), loaded as a temporary module."""
    src = subprocess.run(["git", "show", f"{commit}:dem/io.py"], check=True, capture_output=True, text=True,
                         cwd=ROOT).stdout
    folder = Path(tempfile.mkdtemp(prefix="old_io_"))
    path = folder / f"old_io_{commit}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.write_vtu


def settled_contacts(x: np.ndarray, lower, upper, periodic, seed: int = 17) -> dict:
    """Contacts of the settled pile's count: nearest-neighbour pairs (minimum image), the lowest
    grains on the floor (wall 0), forces of a unit packing."""
    from scipy.spatial import cKDTree
    n = len(x)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    L = upper - lower
    box = np.where(periodic, L, 0.0)
    xs = x - lower
    xs[:, periodic] %= L[periodic]
    tree = cKDTree(xs, boxsize=np.where(periodic, L, 10.0 * L.max()))
    target = int(round(SETTLED_PAIRS_PER_PARTICLE * n))
    k = 2
    while True:
        _, nb = tree.query(xs, k=k + 1)
        pairs = np.unique(np.sort(np.stack([np.repeat(np.arange(n), k), nb[:, 1:].reshape(-1)], 1), axis=1), axis=0)
        if len(pairs) >= target:
            break
        k += 1
    rng = np.random.default_rng(seed)
    pairs = pairs[np.sort(rng.choice(len(pairs), target, replace=False))]
    b = x[pairs[:, 0]] - x[pairs[:, 1]]
    b -= box * np.round(b / np.where(box > 0, box, 1.0))
    f = rng.uniform(0.0, 2.0, (target, 1)) * b / np.linalg.norm(b, axis=1)[:, None]
    floor = np.argsort(x[:, 2])[: int(round(L[0] * L[1]))]
    bw = np.zeros((len(floor), 3))
    bw[:, 2] = x[floor, 2]
    fw = np.zeros((len(floor), 3))
    fw[:, 2] = rng.uniform(0.0, 30.0, len(floor))
    return dict(ij=np.concatenate([pairs, np.stack([floor, floor], 1)]).astype(np.int64),
                force=np.concatenate([f, fw]), branch=np.concatenate([b, bw]),
                kind=np.concatenate([np.zeros(target, np.int64), np.ones(len(floor), np.int64)]))


def snapshot_case(name: str) -> dict:
    """write_vtu's arguments for one case, as the run writer builds them."""
    from dem.state import wrapped_positions
    sc = load_scene(ROOT / "demos" / "scenes" / SCENES[name])
    sim = Simulation(sc)
    p = sim.state
    d = sc.dimension
    lower = list(sc.lower) + [0.0] * (3 - d)
    upper = list(sc.upper) + [1.0] * (3 - d)
    periodic = np.array(list(sc.periodic) + [False] * (3 - d))
    xw = wrapped_positions(p.x, np.array(lower, float), np.array(upper, float), periodic)
    c = settled_contacts(xw, lower, upper, periodic) if name == "settle" else sim.contacts()
    return dict(points=xw, point_data=dict(id=p.ids, radius=p.radius, velocity=p.v, angular_velocity=p.omega,
                                           species=p.species, mass=p.mass),
                lines=c["ij"], cell_data=dict(force=c["force"], branch=c["branch"], contact_kind=c["kind"]))


def check_file(path: Path, case: dict) -> None:
    snap = read_vtu(path)
    assert np.array_equal(snap.points, case["points"])
    for k, v in case["point_data"].items():
        assert np.array_equal(snap.point_data[k], v), k
    assert np.array_equal(snap.lines, case["lines"])
    for k, v in case["cell_data"].items():
        assert np.array_equal(snap.cell_data[k], v), k


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--old-commit", default="09a0813")
    ap.add_argument("--cases", default="settle,cooling")
    ap.add_argument("--compressions", default="none,zlib,lzma")
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "work"))
    a = ap.parse_args(argv)
    cases = [c.strip() for c in a.cases.split(",") if c.strip()]
    for c in cases:
        if c not in SCENES:
            raise SystemExit(f"error: --cases {c!r} unknown; allowed: {', '.join(SCENES)}")
    comps = [None if c.strip() == "none" else c.strip() for c in a.compressions.split(",") if c.strip()]
    if a.repeats < 1:
        raise SystemExit(f"error: --repeats {a.repeats}: must be >= 1")
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    old = old_writer(a.old_commit)
    writers = {f"old ({a.old_commit}, hand-written)": lambda p, s: old(p, s["points"], s["point_data"], s["lines"],
                                                                       s["cell_data"])}
    for comp in comps:
        writers[f"meshio, compression={comp}"] = (lambda c: lambda p, s: write_vtu(
            p, s["points"], s["point_data"], s["lines"], s["cell_data"], compression=c))(comp)
    results = []
    with tempfile.TemporaryDirectory(dir=work) as tmp:
        for name in cases:
            case = snapshot_case(name)
            n, m = len(case["points"]), len(case["lines"])
            times = {w: [] for w in writers}
            sizes = {}
            for r in range(a.repeats):
                for k, (w, fn) in enumerate(writers.items()):
                    path = Path(tmp) / f"{name}_{k}_{r}.vtu"      # a new file each time, as in a run
                    t0 = time.perf_counter()
                    fn(path, case)
                    times[w].append(time.perf_counter() - t0)
                    if r == 0:
                        check_file(path, case)
                        sizes[w] = os.path.getsize(path)
                    os.unlink(path)
            for w in writers:
                t = np.array(times[w])
                results.append(dict(case=name, N=n, contacts=m, writer=w, median_s=float(np.median(t)),
                                    min_s=float(t.min()), max_s=float(t.max()), bytes=sizes[w], repeats=a.repeats))
                print(f"{name}: N = {n}, M = {m}, {w}: median {np.median(t) * 1e3:.1f} ms "
                      f"({t.min() * 1e3:.1f}–{t.max() * 1e3:.1f}), {sizes[w] / 1e6:.2f} MB", flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    info = dict(commit=commit, machine=platform.processor() or platform.machine(), load=os.getloadavg(),
                python=platform.python_version(), time=time.strftime("%Y-%m-%d %H:%M:%S"))
    try:
        import meshio
        info["meshio"] = meshio.__version__
    except ImportError:
        pass
    (work / "snapshot_write.json").write_text(json.dumps(dict(info=info, results=results), indent=1))
    print(f"\ncommit {commit}, {info['time']}, load {info['load'][0]:.2f}, meshio {info.get('meshio')}, "
          f"{a.repeats} repeats\n")
    print("| case | N | contacts | writer | median write [ms] | min–max [ms] | file [MB] | time / old | size / old |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        ref = next(q for q in results if q["case"] == r["case"] and q["writer"].startswith("old"))
        print(f"| {r['case']} | {r['N']} | {r['contacts']} | {r['writer']} | {r['median_s'] * 1e3:.1f} | "
              f"{r['min_s'] * 1e3:.1f}–{r['max_s'] * 1e3:.1f} | {r['bytes'] / 1e6:.2f} | "
              f"{r['median_s'] / ref['median_s']:.2f} | {r['bytes'] / ref['bytes']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
