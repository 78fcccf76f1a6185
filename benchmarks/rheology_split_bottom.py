"""The split-bottom ring cell in FEniCSx, local μ(I) and non-local fluidity: R_c(H) and W(H) against
Fenistein, van de Meent & van Hecke, PRL 92 (2004) 094301, (R_s − R_c)/R_s = (H/R_s)^{5/2}; mesh, λ,
g_min and wall-condition checks.

Cell (grain diameter d = 1, ρ_s = 1, g = 1, φ = 0.6): R_i = 5, R_s = 20, R_o = 30, Ω = 0.01;
μ_s = 0.38, μ_2 = 0.64, I_0 = 0.28 (glass beads, Jop, Forterre & Pouliquen 2006); non-local:
the same μ_s, b = (μ_2 − μ_s)/I_0, A = 0.48 (Henann & Kamrin 2013's glass-bead value), g_min = 0.1 Ω.
Heights H/R_s = 0.2 … 0.6. For each: the surface ω(r)/Ω fitted with ½ + ½ erf((r − R_c)/W).

    PYTHONPATH=. /usr/bin/python3 benchmarks/rheology_split_bottom.py [--cells 1 2 4 8] [--work DIR]

Writes DIR/split_bottom.csv (model, H, Rs, cells_per_d, lam, g_min, g_walls, Rc, W, fit_rms,
Rc_fenistein, seconds), DIR/split_bottom_fields_H8_{local,nonlocal}.csv (the (r, z) fields of
H = 8) and docs/figures/rheology_split_bottom.png. About 5 min on 2 cores with the default meshes.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from continuum.rheology import fenistein_centre  # noqa: E402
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
    cf, cm = a.cells[-1], a.cells[-2] if len(a.cells) > 1 else a.cells[-1]

    def run(model, H, c, lam=1e-3 * OMEGA, g_min=0.1 * OMEGA, g_walls="zero-flux"):
        kw = dict(A=0.48, g_min=g_min, g_walls=g_walls) if model == "nonlocal" else {}
        res = split_bottom(H, R_S, R_I, R_O, Omega=OMEGA, cells_per_d=c, lam=lam, **kw)
        rows.append(dict(model=model, H=H, Rs=R_S, cells_per_d=c, lam=lam,
                         g_min=g_min if model == "nonlocal" else float("nan"), g_walls=g_walls, Rc=res.R_c,
                         W=res.W, fit_rms=res.fit_rms, Rc_fenistein=float(fenistein_centre(H, R_S)),
                         seconds=res.seconds))
        runs[(model, H, c, lam, g_min, g_walls)] = res
        print(f"{model:8s} H = {H:5.1f}  cells/d = {c:3g}  lam = {lam:.0e}  g_min = {g_min:.0e}  {g_walls:9s}  "
              f"R_c = {res.R_c:7.3f}  W = {res.W:6.3f}  rms = {res.fit_rms:.4f}  "
              f"Fenistein R_c = {rows[-1]['Rc_fenistein']:7.3f}  ({res.seconds:.1f} s)", flush=True)
        return res

    for c in a.cells:                                   # mesh convergence at H = 8
        run("local", 8.0, c)
        run("nonlocal", 8.0, c)
    run("local", 8.0, cf, lam=1e-4 * OMEGA)             # λ
    for gm in (0.03 * OMEGA, 0.3 * OMEGA):              # g_min
        run("nonlocal", 8.0, cm, g_min=gm)
    for H in heights:                                   # the sweep
        for c in {cm, cf}:
            if H != 8.0:
                run("local", H, c)
        if H != 8.0 or cm not in a.cells:
            run("nonlocal", H, cm)
        run("nonlocal", H, cm, g_walls="zero")          # the wall condition on g
    out = a.work / "split_bottom.csv"
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (v if isinstance(v, str) else repr(float(v))) for k, v in r.items()})
    runs[("local", 8.0, cf, 1e-3 * OMEGA, 0.1 * OMEGA, "zero-flux")].write_csv(a.work / "split_bottom_fields_H8_local.csv")
    runs[("nonlocal", 8.0, cm, 1e-3 * OMEGA, 0.1 * OMEGA, "zero-flux")].write_csv(
        a.work / "split_bottom_fields_H8_nonlocal.csv")
    print(f"wrote {out}")
    plot(runs, heights, cm, cf, a.figure)


def plot(runs, heights, cm, cf, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lam, gm = 1e-3 * OMEGA, 0.1 * OMEGA
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    rr = np.linspace(R_I, R_O, 400)
    for H in (heights[0], heights[2], heights[4]):
        for model, c, ls in (("local", cf, "-"), ("nonlocal", cm, "--")):
            res = runs[(model, H, c, lam, gm, "zero-flux")]
            o = np.argsort(res.r_surface)
            (ln,) = ax[0].plot(res.r_surface[o], res.omega_surface[o], ls, lw=1.5,
                               label=f"{model}, H/R_s = {H / R_S:.1f}")
    ax[0].axvline(R_S, color="0.6", lw=0.8)
    ax[0].set_xlabel("r / d")
    ax[0].set_ylabel("surface ω/Ω")
    ax[0].set_title(f"(a) surface profiles (local {cf:g}, non-local {cm:g} cells/d)")
    ax[0].legend(fontsize=7)
    x = np.array(heights) / R_S
    for model, c, g_walls, mk in (("local", cm, "zero-flux", "o-"), ("local", cf, "zero-flux", "o-"),
                                  ("nonlocal", cm, "zero-flux", "s-"), ("nonlocal", cm, "zero", "s:")):
        sel = [runs[(model, H, c, lam, gm, g_walls)] for H in heights]
        lab = f"{model}, {c:g} cells/d" + (", g = 0 at walls" if g_walls == "zero" else "")
        ax[1].plot(x, [(R_S - r.R_c) / R_S for r in sel], mk, label=lab)
        ax[2].plot(x, [r.W for r in sel], mk, label=lab)
    hh = np.linspace(0.15, 0.65, 100)
    ax[1].plot(hh, hh ** 2.5, "k--", label="(H/R_s)^{5/2} (Fenistein et al. 2004)")
    ax[1].set_xlabel("H / R_s")
    ax[1].set_ylabel("(R_s − R_c) / R_s")
    ax[1].set_title("(b) band centre at the surface")
    ax[1].legend(fontsize=7)
    ax[2].set_xlabel("H / R_s")
    ax[2].set_ylabel("W / d")
    ax[2].set_title("(c) band width at the surface")
    ax[2].legend(fontsize=7)
    fig.suptitle(f"Split-bottom cell, R_i, R_s, R_o = {R_I:g}, {R_S:g}, {R_O:g} d, Ω = {OMEGA:g} √(g/d), lithostatic P; "
                 "local μ(I) (μ_s = 0.38, μ_2 = 0.64, I_0 = 0.28), non-local fluidity (b = 0.93, A = 0.48)",
                 fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
