"""DEM element tests in a homogeneously deformed periodic cell: mode 2 (constant volume) and mode 4
(constant pressure) from one prepared packing (``dem.element``, docs/element.md).

Disks in a fully periodic box, no walls: prepared by isotropic servo compression to p0 = 10, then
sheared by a diagonal velocity gradient (ε̇_z = −ε̇_x in mode 2; in mode 4 the volumetric rate
servo-controlled so that p = p0). Writes DIR/mode2/curves.csv, DIR/mode4/curves.csv, both in
DIR/curves.csv (the columns ``mode, step, eps_v, gamma, p, tau`` first: ``grainbridge calibrate
--data`` reads it) and DIR/element_test.png (p and τ against γ, ε_v against γ).

    python demos/element_test.py [--quick] [--out DIR]

``--quick``: 200 disks, γ to 4 % (about a minute, most of it compiling); default: 800 disks, γ to
10 % (several minutes).
"""
import argparse
import csv
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from coupling.cli import out_folder
from dem.element import ElementTest, clone, load, prepare


def plot(curves: dict, test: ElementTest, png: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    fig.suptitle(f"Periodic cell, {test.count} disks (d = 1 ± {test.polydispersity}), μ = {test.friction:g}, "
                 f"p0 = {test.pressure:g}, γ̇ = {test.rate:g} (reduced units)")
    for mode, c in curves.items():
        g = 100 * c["gamma"]
        ls = "-" if mode == 2 else "--"
        ax[0].plot(g, c["p"], ls, color="C0", label=f"p, mode {mode}")
        ax[0].plot(g, c["tau"], ls, color="C1", label=f"τ, mode {mode}")
        ax[1].plot(g, 100 * c["eps_v"], ls, color="C2", label=f"mode {mode} (max I = {np.max(c['inertial']):.1e})")
    ax[0].set_xlabel("γ = e1 − e2 [%]")
    ax[0].set_ylabel("stress [force/length]")
    ax[0].set_title("p = (σ1 + σ2)/2, τ = (σ1 − σ2)/2")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("γ [%]")
    ax[1].set_ylabel("ε_v = e1 + e2 [%] (compression > 0)")
    ax[1].set_title("volumetric strain: 0 in mode 2, free in mode 4")
    ax[1].legend(fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="200 disks, γ to 4 %% (about a minute)")
    ap.add_argument("--out", default="out/element-test", help="output folder (default out/element-test)")
    a = ap.parse_args(argv)
    out = out_folder(a.out)
    test = (ElementTest(count=200, strain=0.04, rate=1e-3, row_every=200) if a.quick
            else ElementTest(count=800, strain=0.10, rate=1e-3, row_every=500))
    t0 = time.time()
    last = [0.0]

    def progress(phase, t, total):
        """On a terminal only: the phase's time, at most every half second."""
        now = time.time()
        if sys.stdout.isatty() and now - last[0] > 0.5:
            last[0] = now
            print(f"\r{phase}: t = {t:8.1f} / {total:g}", end="", flush=True)

    sim = prepare(test, out, progress)
    if sys.stdout.isatty():
        print()
    t_prep = time.time() - t0
    curves = {}
    for mode in (2, 4):
        curves[mode] = load(dataclasses.replace(test, mode=mode), clone(sim), out / f"mode{mode}", progress)
        if sys.stdout.isatty():
            print()
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        for k, mode in enumerate((2, 4)):
            rows = (out / f"mode{mode}" / "curves.csv").read_text().splitlines()
            for line in rows[(0 if k == 0 else 1):]:
                w.writerow(line.split(","))
    c2, c4 = curves[2], curves[4]
    after = c4["gamma"] > 0.05 * test.strain
    print(f"DEM: {test.count} disks, preparation {t_prep:.0f} s, both loadings {time.time() - t0 - t_prep:.0f} s")
    print(f"mode 2: max |eps_v| = {np.max(np.abs(c2['eps_v'])):.2g}, p from {c2['p'][0]:.4g} to {c2['p'][-1]:.4g}, "
          f"tau/p at the end {c2['tau'][-1] / c2['p'][-1]:.3f}")
    print(f"mode 4: p within {np.max(np.abs(c4['p'][after] / test.pressure - 1)):.2%} of p0, eps_v at the end "
          f"{c4['eps_v'][-1]:.3g}, tau/p {c4['tau'][-1] / c4['p'][-1]:.3f}; max inertial number "
          f"{max(np.max(c2['inertial']), np.max(c4['inertial'])):.2g}")
    png = plot(curves, test, out / "element_test.png")
    print(f"picture: {png}")
    print(f"data:    {out / 'curves.csv'}")
    return curves


if __name__ == "__main__":
    main()
