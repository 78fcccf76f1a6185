"""The width sweep: coarse-grained profiles of a settled packing against w/d from 0.1 to 5.

Scale separation means a range of kernel widths w where the fields do not depend on w: narrow
enough not to blur the gradients of the sample (the floor, the free surface, the hydrostatic
stress), wide enough to average over the grains (no layering, no single-contact noise). The
plateau is read off the bulk of a static packing (demos/cg_settle.py's, 1500 grains on a floor,
d̄ = 1): at mid-height, where the exact fields are linear (σ_zz) or constant (ν, C, K), we take

    ν_bulk, C_bulk, K = (σ_xx + σ_yy)/(2σ_zz)   averaged over the bulk layer z ∈ [z_m − 2, z_m + 2]
    ripple = std of ν(z) over that layer / ν_bulk          (layering: large at small w)

for Gaussian kernels of 16 widths (and Lucy at the same standard deviation per axis), and the
cost of each profile: a z-profile at spacing 0.05 d (fine enough for w = 0.1 d) with
density, volume fraction, stress (incl. the wall term) and fabric, and a 3D grid at the coarsest
spacing the width allows (h = 2w; at most 10^5 points; widths too large for the 10 d periodic box
are skipped). The plateau printed: the Gaussian widths whose bulk ν is within 0.5 % and K within
1 % of their values at w = d/2 (validation case 31's default) with a ripple below 2 %.

    PYTHONPATH=. /usr/bin/python3 benchmarks/cg_width.py [--run DIR] [--work DIR]

``--run`` reuses a run folder of demos/cg_settle.py (otherwise the packing is settled first,
~15 s plus compilation). Writes DIR/cg_width.json and docs/figures/cg_width.png.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from coupling import cg  # noqa: E402


def lucy_cutoff_for_std(std: float) -> float:
    """Cutoff c of the 1D Lucy kernel with standard deviation ``std`` (a z-profile is 1D)."""
    from scipy import integrate
    m2 = integrate.quad(lambda s: 2 * s * s * cg.kernel_value("lucy", 1, 1.0, s), 0, 1.0)[0]
    return std / math.sqrt(m2)


def settled_run(work: Path) -> Path:
    spec = importlib.util.spec_from_file_location("cg_settle", ROOT / "demos" / "cg_settle.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    return demo.run_demo(work / "cg_width_packing", quick=False)["run"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", help="a run folder of demos/cg_settle.py (default: settle one)")
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "work"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "cg_width.png"))
    a = ap.parse_args(argv)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    run = Path(a.run) if a.run else settled_run(work)
    snap = sorted((run / "snapshots").glob("particles_*.vtu"))[-1]
    fr = cg.read_snapshot(snap)
    d = 2 * float(fr.radius.mean())
    top = float(fr.x[:, 2].max())
    zm = 0.5 * top
    widths = np.geomspace(0.1, 5.0, 16) * d
    nz = int(math.ceil(top / 0.05)) + 1
    zgrid = {"z": (0.0, (nz - 1) * 0.05, nz)}
    z = np.linspace(0.0, (nz - 1) * 0.05, nz)
    bulk = np.abs(z - zm) <= 2.0
    fields = ["density", "volume_fraction", "stress", "fabric", "coordination"]
    cg.coarse_grain(fr, fields, width=1.0, grid=zgrid)           # compile / load the cache
    rows = []
    profiles = {}
    for kernel in ("gaussian", "lucy"):
        for w in widths:
            kw = w if kernel == "gaussian" else lucy_cutoff_for_std(w)
            t0 = time.perf_counter()
            res = cg.coarse_grain(fr, fields, kernel=kernel, width=kw, grid=zgrid)
            t_profile = time.perf_counter() - t0
            f = res.fields
            nu = f["volume_fraction"]
            s = f["stress"]
            K = 0.5 * (s[:, 0, 0] + s[:, 1, 1]) / s[:, 2, 2]
            h = 2.0 * kw if kernel == "gaussian" else kw
            L = fr.upper - fr.lower
            counts = [max(2, int(math.ceil(L[0] / h))), max(2, int(math.ceil(L[1] / h))),
                      max(2, int(math.ceil(top / h)) + 1)]
            while np.prod(counts) > 100_000 and counts[2] > 2:   # ≤ 10^5 points: a lower sub-box
                counts[2] = max(2, counts[2] // 2)
            g3 = {"x": (0.0, L[0] * (1 - 1 / counts[0]), counts[0]), "y": (0.0, L[1] * (1 - 1 / counts[1]), counts[1]),
                  "z": (0.0, (counts[2] - 1) * h, counts[2])}
            t3 = math.nan
            try:
                t0 = time.perf_counter()
                cg.coarse_grain(fr, ["density", "stress"], kernel=kernel, width=kw, grid=g3)
                t3 = time.perf_counter() - t0
            except ValueError:           # too wide for the periodic box (w > ~1.6 d for the Gaussian)
                pass
            row = dict(kernel=kernel, w_over_d=float(w / d), width=float(kw), nu_bulk=float(nu[bulk].mean()),
                       ripple=float(nu[bulk].std() / nu[bulk].mean()), C_bulk=float(np.nanmean(f["coordination"][bulk])),
                       K_bulk=float(K[bulk].mean()), t_profile=t_profile, points_3d=int(np.prod(counts)), t_3d=t3)
            rows.append(row)
            if kernel == "gaussian":
                profiles[float(w / d)] = nu.tolist()
            print(f"{kernel:8s} w/d = {row['w_over_d']:5.2f}: ν_bulk = {row['nu_bulk']:.4f} (ripple {row['ripple']:.1%}), "
                  f"C = {row['C_bulk']:.3f}, K = {row['K_bulk']:.3f}; profile {t_profile * 1e3:.0f} ms, "
                  f"3D grid {row['points_3d']} points {t3:.2f} s")
    g = [r for r in rows if r["kernel"] == "gaussian"]
    ref = min(g, key=lambda r: abs(r["w_over_d"] - 0.5))          # the recommended w = d/2
    plateau = [r["w_over_d"] for r in g if abs(r["nu_bulk"] / ref["nu_bulk"] - 1) < 0.005 and r["ripple"] < 0.02
               and abs(r["K_bulk"] / ref["K_bulk"] - 1) < 0.01]
    out = dict(snapshot=str(snap), d=d, bulk=[zm - 2, zm + 2], rows=rows,
               plateau=[min(plateau), max(plateau)] if plateau else None)
    (work / "cg_width.json").write_text(json.dumps(out, indent=1))
    if plateau:
        print(f"plateau (Gaussian; ν within 0.5 %, K within 1 % of w = d/2, ripple < 2 %): "
              f"w/d ∈ [{min(plateau):.2f}, {max(plateau):.2f}]")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for wd in (0.1, 0.25, 0.5, 1.0, 2.0, 5.0):
        k = min(profiles, key=lambda x: abs(math.log(x / wd)))
        ax[0].plot(profiles[k], z, label=f"w/d = {k:.2g}", lw=1)
    ax[0].axhspan(zm - 2, zm + 2, color="0.9")
    ax[0].set_xlabel("volume fraction ν(z)")
    ax[0].set_ylabel("z / d")
    ax[0].legend(fontsize=7)
    ax[0].set_title("Gaussian profiles (bulk layer shaded)", fontsize=9)
    for kernel, style in (("gaussian", "o-"), ("lucy", "s--")):
        rr = [r for r in rows if r["kernel"] == kernel]
        x = [r["w_over_d"] for r in rr]
        ax[1].semilogx(x, [r["nu_bulk"] / ref["nu_bulk"] for r in rr], style, ms=3, color="C0", label=f"ν_bulk ({kernel})")
        ax[1].semilogx(x, [r["K_bulk"] / ref["K_bulk"] for r in rr], style, ms=3, color="C1", label=f"K ({kernel})")
        ax[1].semilogx(x, [1 + r["ripple"] for r in rr], style, ms=3, color="C2", label=f"1 + ripple of ν ({kernel})")
    if plateau:
        ax[1].axvspan(min(plateau), max(plateau), color="C2", alpha=0.12, label="plateau (Gaussian)")
    ax[1].set_ylim(0.8, 1.25)
    ax[1].set_xlabel("w / d (Lucy: same standard deviation)")
    ax[1].set_ylabel("relative to the Gaussian at w = d/2")
    ax[1].legend(fontsize=6)
    ax[1].set_title("bulk values against the width", fontsize=9)
    for kernel, style in (("gaussian", "o-"), ("lucy", "s--")):
        rr = [r for r in rows if r["kernel"] == kernel]
        ax[2].loglog([r["w_over_d"] for r in rr], [r["t_profile"] for r in rr], style, ms=3, color="C0",
                     label=f"z-profile, {nz} points ({kernel})")
        ax[2].loglog([r["w_over_d"] for r in rr], [r["t_3d"] for r in rr], style, ms=3, color="C3",
                     label=f"3D grid, coarsest allowed h ({kernel})")
    ax[2].set_xlabel("w / d")
    ax[2].set_ylabel("wall time [s], 1 core")
    ax[2].legend(fontsize=6)
    ax[2].set_title(f"cost ({fr.n} grains, {len(fr.contacts['ij'])} contacts)", fontsize=9)
    fig.tight_layout()
    Path(a.figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.figure, dpi=110)
    print(f"figure: {a.figure}\ndata:   {work / 'cg_width.json'}")
    return out


if __name__ == "__main__":
    main()
