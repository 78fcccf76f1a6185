"""Speed of coarse-graining (coupling.cg): particles + contacts onto grid points.

The issue's target: 10^5 particles with their contacts onto 10^4 points with a Gaussian of
w = d in under 2 s on one core after compilation. The packing is synthetic (its physics does not
change the cost): an FCC crystal of nearest-neighbour distance d = 1 with positions jittered by
±0.03 d, contacts between the pairs closer than d (about 3 per particle) with a linear repulsion,
a floor at z = 0 touched by the lowest layer, x and y periodic. Measured:

* compilation (first call on an empty Numba cache, in a fresh process when --cold) and the
  warm time of density + velocity + stress (kinetic, contact, wall) — the issue's case;
* growth with N at a fixed grid spacing (1.9 d, points ≈ N/9) and with the number of
  points at N = 10^5 (10^4 points is the coarsest grid w = d allows: spacing ≤ 2w);
* the split between the particle sums and the contact line integrals.

    PYTHONPATH=. /usr/bin/python3 benchmarks/cg_speed.py [--repeats 3] [--work DIR] [--cold]

writes DIR/cg_speed.json and docs/figures/cg_speed.png and prints a table. One thread: the
kernels are serial (``numba.njit``); the machine is shared, so take the minimum of the repeats.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coupling import cg  # noqa: E402


def fcc_packing(n_target: int, seed: int = 5, jitter: float = 0.03):
    """A jittered FCC packing of about ``n_target`` unit spheres with its contacts (a Frame)."""
    from scipy.spatial import cKDTree
    a = np.sqrt(2.0)                               # cubic cell for nearest-neighbour distance 1
    m = max(2, int(round((n_target / 4) ** (1 / 3))))
    nz = max(2, int(round(n_target / (4 * m * m))))
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.stack(np.meshgrid(np.arange(m), np.arange(m), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    x = ((g[:, None, :] + base[None, :, :]).reshape(-1, 3)) * a
    rng = np.random.default_rng(seed)
    x += rng.uniform(-jitter, jitter, x.shape)
    x[:, 2] += 0.5
    L = np.array([m * a, m * a, nz * a + 1.0])
    x[:, :2] %= L[:2]
    tree = cKDTree(x, boxsize=[L[0], L[1], 1e9])
    pairs = tree.query_pairs(1.0, output_type="ndarray")
    b = x[pairs[:, 0]] - x[pairs[:, 1]]
    b[:, :2] -= L[:2] * np.round(b[:, :2] / L[:2])
    dist = np.linalg.norm(b, axis=1)
    f = (1e3 * (1.0 - dist))[:, None] * b / dist[:, None]
    bottom = np.flatnonzero(x[:, 2] < 0.5)
    bw = np.zeros((len(bottom), 3))
    bw[:, 2] = x[bottom, 2]
    fw = np.zeros((len(bottom), 3))
    fw[:, 2] = 1e3 * (0.5 - x[bottom, 2])
    ij = np.concatenate([pairs, np.stack([bottom, bottom], 1)])
    contacts = dict(ij=ij, force=np.concatenate([f, fw]), branch=np.concatenate([b, bw]),
                    kind=np.concatenate([np.zeros(len(pairs), int), np.ones(len(bottom), int)]))
    v = rng.normal(0.0, 0.01, x.shape)
    fr = cg.frame_from_arrays(x, [0, 0, 0], L, [True, True, False], radius=0.5, mass=1.0, v=v,
                              omega=np.zeros_like(x), contacts=contacts)
    return fr, L


def grid_for(L, spacing: float) -> str:
    """A 3D grid over the packing (x, y periodic, z over the grains) with at most ``spacing``
    between neighbouring points."""
    nx = max(2, int(np.ceil(L[0] / spacing)))
    ny = max(2, int(np.ceil(L[1] / spacing)))
    ext = L[2] - 1.0
    nz = max(2, int(np.ceil(ext / spacing)) + 1)
    return (f"x=0:{L[0] * (1 - 1 / nx)!r}:{nx},y=0:{L[1] * (1 - 1 / ny)!r}:{ny},"
            f"z=0.5:{0.5 + ext!r}:{nz}")


def timed(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run_case(frame, L, spacing, fields, repeats, width=1.0):
    grid = grid_for(L, spacing)
    t, res = timed(lambda: cg.coarse_grain(frame, fields, kernel="gaussian", width=width, grid=grid), repeats)
    return dict(N=frame.n, contacts=int(len(frame.contacts["ij"])), points=int(np.prod(res.grid.shape)),
                grid=grid, fields=list(fields), seconds=t)


def cold_compile_seconds() -> float:
    """Seconds of the first call in a fresh process with an empty Numba cache (small input)."""
    code = ("import time,sys; sys.path.insert(0, %r); t0=time.perf_counter();"
            "from benchmarks.cg_speed import fcc_packing; from coupling import cg;"
            "fr,L=fcc_packing(2000); t1=time.perf_counter();"
            "cg.coarse_grain(fr,['density','velocity','stress'],width=1.0,grid='z=1:5:9');"
            "print(time.perf_counter()-t1)" % str(ROOT))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=str(ROOT))
    if r.returncode != 0:
        raise RuntimeError(r.stderr)
    return float(r.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "work"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "cg_speed.png"))
    ap.add_argument("--cold", action="store_true", help="also time the compilation on an empty Numba cache")
    a = ap.parse_args(argv)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    out = {}
    if a.cold:
        out["cold_compile_s"] = cold_compile_seconds()
        print(f"compilation on an empty cache (first call, small input): {out['cold_compile_s']:.1f} s")
    main_fields = ["density", "velocity", "stress"]
    big, Lb = fcc_packing(100_000)
    cg.coarse_grain(big, main_fields, width=1.0, grid="z=1:5:9")         # compile / load the cache
    head = run_case(big, Lb, 1.9, main_fields, a.repeats)       # 11132 points
    dens = run_case(big, Lb, 1.9, ["density", "velocity", "kinetic_stress"], a.repeats)
    cont = dict(head, seconds=head["seconds"] - dens["seconds"])
    out["target"] = head
    out["particles_only"] = dens
    print(f"N = {head['N']}, {head['contacts']} contacts -> {head['points']} points, Gaussian w = d: "
          f"{head['seconds']:.2f} s (particle sums {dens['seconds']:.2f} s, contact line integrals "
          f"{cont['seconds']:.2f} s); target < 2 s")
    rows_n = []
    for n in (10_000, 30_000, 100_000, 300_000):
        fr, L = (big, Lb) if n == 100_000 else fcc_packing(n)
        # the same grid spacing (≈ 1.9 d) for every N: points ∝ N
        rows_n.append(run_case(fr, L, 1.9, main_fields, a.repeats))
        print(f"  N = {rows_n[-1]['N']:>6}: {rows_n[-1]['seconds']:.3f} s for {rows_n[-1]['points']} points")
    rows_p = []
    for h in (1.9, 1.3, 0.87):
        # N = 10^5, finer grids (w = d needs a spacing ≤ 2d: ~10^4 points is the coarsest grid)
        rows_p.append(run_case(big, Lb, h, main_fields, a.repeats))
        print(f"  points = {rows_p[-1]['points']:>6}: {rows_p[-1]['seconds']:.3f} s for N = {rows_p[-1]['N']}")
    out["vs_N"] = rows_n
    out["vs_points"] = rows_p
    (work / "cg_speed.json").write_text(json.dumps(out, indent=1))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    ax[0].loglog([r["N"] for r in rows_n], [r["seconds"] for r in rows_n], "o-", label="density+velocity+stress")
    nn = np.array([r["N"] for r in rows_n], float)
    ax[0].loglog(nn, rows_n[-1]["seconds"] * nn / nn[-1], "k:", label="∝ N")
    ax[0].set_xlabel("particles N (grid spacing 1.9 d: points ≈ N/9)")
    ax[0].set_ylabel("wall time [s], 1 core")
    ax[0].legend(fontsize=8)
    ax[1].loglog([r["points"] for r in rows_p], [r["seconds"] for r in rows_p], "o-")
    pp = np.array([r["points"] for r in rows_p], float)
    ax[1].loglog(pp, rows_p[-1]["seconds"] * pp / pp[-1], "k:", label="∝ points")
    ax[1].axhline(2.0, color="r", lw=0.8, label="target 2 s")
    ax[1].set_xlabel("grid points (N = 10^5)")
    ax[1].legend(fontsize=8)
    fig.suptitle("coarse-graining cost, Gaussian w = d, 3D grid (benchmarks/cg_speed.py)", fontsize=9)
    fig.tight_layout()
    Path(a.figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.figure, dpi=110)
    print(f"figure: {a.figure}\ndata:   {work / 'cg_speed.json'}")
    return out


if __name__ == "__main__":
    main()
