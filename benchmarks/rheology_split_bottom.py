"""The split-bottom ring cell with local μ(I) in FEniCSx: R_c(H) and W(H) against Fenistein, van de
Meent & van Hecke, PRL 92 (2004) 094301, (R_s − R_c)/R_s = (H/R_s)^{5/2}; mesh and λ convergence.

Cell (grain diameter d = 1, ρ_s = 1, g = 1, φ = 0.6): R_i = 5, R_s = 20, R_o = 30, Ω = 0.01;
μ_s = 0.38, μ_2 = 0.64, I_0 = 0.28 (glass beads, Jop, Forterre & Pouliquen 2006). Heights
H/R_s = 0.2 … 0.6. For each: the surface ω(r)/Ω fitted with ½ + ½ erf((r − R_c)/W).

    PYTHONPATH=. /usr/bin/python3 benchmarks/rheology_split_bottom.py [--cells 1 2 4 8] [--work DIR]

Writes DIR/split_bottom_local.csv (H, Rs, cells_per_d, lam, Rc, W, fit_rms, Rc_fenistein, seconds),
DIR/split_bottom_fields_H8.csv (the (r, z) fields of H = 8 on the finest mesh) and
docs/figures/rheology_split_bottom.png. About 2 min on 2 cores with the default meshes.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from continuum.rheology import erf_profile, fenistein_centre  # noqa: E402
from continuum.rheology.problems import split_bottom  # noqa: E402

R_I, R_S, R_O, OMEGA = 5.0, 20.0, 30.0, 0.01


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0],
                    help="cells per grain diameter of the meshes (the sweep in H uses the last two)")
    ap.add_argument("--work", type=Path, default=ROOT / "benchmarks" / "work")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "rheology_split_bottom.png")
    a = ap.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    rows = []
    heights = [0.2 * R_S, 0.3 * R_S, 0.4 * R_S, 0.5 * R_S, 0.6 * R_S]
    runs = {}
    for c in a.cells:
        for H in (heights if c in a.cells[-2:] else [8.0]):
            for lam in ([1e-3 * OMEGA, 1e-4 * OMEGA] if (H == 8.0 and c == a.cells[-1]) else [1e-3 * OMEGA]):
                res = split_bottom(H, R_S, R_I, R_O, Omega=OMEGA, cells_per_d=c, lam=lam)
                rows.append(dict(H=H, Rs=R_S, cells_per_d=c, lam=lam, Rc=res.R_c, W=res.W, fit_rms=res.fit_rms,
                                 Rc_fenistein=float(fenistein_centre(H, R_S)), seconds=res.seconds))
                runs[(H, c, lam)] = res
                print(f"H = {H:5.1f}  cells/d = {c:3g}  lam = {lam:.0e}  R_c = {res.R_c:7.3f}  W = {res.W:6.3f}  "
                      f"rms = {res.fit_rms:.4f}  Fenistein R_c = {rows[-1]['Rc_fenistein']:7.3f}  "
                      f"({res.seconds:.1f} s)", flush=True)
    out = a.work / "split_bottom_local.csv"
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(float(v)) for k, v in r.items()})
    runs[(8.0, a.cells[-1], 1e-3 * OMEGA)].write_csv(a.work / "split_bottom_fields_H8.csv")
    print(f"wrote {out}")
    plot(runs, rows, heights, a.cells[-1], a.figure)


def plot(runs, rows, heights, c, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for H in heights:
        res = runs[(H, c, 1e-3 * OMEGA)]
        o = np.argsort(res.r_surface)
        (ln,) = ax[0].plot(res.r_surface[o], res.omega_surface[o], lw=1.5, label=f"H/R_s = {H / R_S:.1f}")
        rr = np.linspace(R_I, R_O, 400)
        ax[0].plot(rr, erf_profile(rr, res.R_c, res.W), ":", color=ln.get_color(), lw=1)
    ax[0].axvline(R_S, color="0.6", lw=0.8)
    ax[0].set_xlabel("r / d")
    ax[0].set_ylabel("surface ω/Ω")
    ax[0].set_title(f"(a) surface profiles, {c:g} cells/d\n(dotted: erf fits)")
    ax[0].legend(fontsize=8)
    hs = np.array(heights) / R_S
    for cc, mk in sorted({(r["cells_per_d"], None) for r in rows if r["H"] != 8.0 or len(heights) == 1}):
        sel = [r for r in rows if r["cells_per_d"] == cc and r["lam"] == 1e-3 * OMEGA]
        if len(sel) < len(heights):
            continue
        x = np.array([r["H"] for r in sel]) / R_S
        ax[1].plot(x, [(R_S - r["Rc"]) / R_S for r in sel], "o-", label=f"local μ(I), {cc:g} cells/d")
        ax[2].plot(x, [r["W"] for r in sel], "o-", label=f"local μ(I), {cc:g} cells/d")
    hh = np.linspace(0.15, 0.65, 100)
    ax[1].plot(hh, hh ** 2.5, "k--", label="(H/R_s)^{5/2} (Fenistein et al. 2004)")
    ax[1].set_xlabel("H / R_s")
    ax[1].set_ylabel("(R_s − R_c) / R_s")
    ax[1].set_title("(b) band centre at the surface")
    ax[1].legend(fontsize=8)
    ax[2].set_xlabel("H / R_s")
    ax[2].set_ylabel("W / d")
    ax[2].set_title("(c) band width at the surface")
    ax[2].legend(fontsize=8)
    fig.suptitle(f"Split-bottom cell, local μ(I) (μ_s = 0.38, μ_2 = 0.64, I_0 = 0.28), R_i, R_s, R_o = "
                 f"{R_I:g}, {R_S:g}, {R_O:g} d, Ω = {OMEGA:g} √(g/d), lithostatic P", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
