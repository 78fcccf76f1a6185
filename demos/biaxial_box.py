"""The walled bi-axial box in DEM, then the anisotropic law calibrated on its curves: micro to macro.

Disks in a box of four smooth plane walls (``dem.biaxial``): prepared isotropically at p0 by servo
walls, then the top wall on the lecture's cosine z(t) = z_f + (z_0 − z_f)(1 + cos ωt)/2 and the side
wall servo-held at σ_xx = p0. The curves (``DIR/curves.csv``, the columns ``mode, step, eps_v,
gamma, p, tau`` that ``grainbridge calibrate --data`` reads) go through the calibration
(``coupling.calibrate``: B, G, A0, A_max, β_A, s_max with their uncertainties).

    python demos/biaxial_box.py [--quick] [--out DIR]

Default: 1000 disks, ε = 3 %, two cycles of period 600 (about 10 minutes on one core); ``--quick``:
200 disks, one cycle (about 2 minutes, most of it compiling). Writes DIR/curves.csv,
DIR/biaxial_box.png (p, τ and ε_v against γ; the force chains, the kinetic energy against time and
the disks' spins at the end), DIR/calibration/ (params.toml, report.md, PNGs) and prints the fit.
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

from coupling.calibrate import calibrate_data
from coupling.calibrate.fit import warnings as fit_warnings
from coupling.cli import out_folder
from dem.biaxial import BiaxialBox, load, prepare


def plot(c, sim, box, png: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    fig, ax = plt.subplots(2, 3, figsize=(13, 8.5))
    fig.suptitle(f"Walled bi-axial box: {box.count} disks (diameters 1 ± {box.polydispersity}), side stress p0 = "
                 f"{box.pressure:g}, μ = {box.friction:g}\ntop wall ε = {box.strain:.0%} by a cosine of period "
                 f"{box.period:g} ({box.cycles:g} cycle(s)); reduced units (mean diameter d, disk mass)")
    g = 100 * c["gamma"]
    ax[0, 0].plot(g, c["p"], label="p = (σ_zz + σ_xx)/2")
    ax[0, 0].plot(g, c["tau"], label="τ = (σ_zz − σ_xx)/2")
    ax[0, 0].plot(g, c["sigma_xx"], ":", label="σ_xx (servo target p0)")
    ax[0, 0].set_xlabel("γ = e_z − e_x [%]")
    ax[0, 0].set_ylabel("stress [force/length]")
    ax[0, 0].legend(fontsize=8)
    ax[0, 0].set_title("(a) stresses from the walls' loads")
    ax[0, 1].plot(g, 100 * c["eps_v"])
    ax[0, 1].set_xlabel("γ [%]")
    ax[0, 1].set_ylabel("ε_v = e_z + e_x [%] (compression > 0)")
    ax[0, 1].set_title("(b) volumetric strain: contraction, dilatancy")
    ax[0, 2].plot(c["t"], c["E_kin"] / np.maximum(c["E_el"], 1e-300))
    ax[0, 2].set_yscale("log")
    ax[0, 2].set_xlabel("t since the start of loading [time units]")
    ax[0, 2].set_ylabel("E_kin / E_el")
    ax[0, 2].set_title("(c) quasi-static check (max I = %.1e)" % np.max(c["inertial"]))
    p = sim.state
    cont = sim.contacts()
    pair = cont["kind"] == 0
    ij = cont["ij"][pair]
    fn = np.linalg.norm(cont["force"][pair], axis=1)
    seg = np.stack([p.x[ij[:, 0], :2], p.x[ij[:, 1], :2]], axis=1)
    lc = LineCollection(seg, linewidths=4 * fn / max(fn.max(), 1e-300), colors="k")
    ax[1, 0].add_collection(lc)
    ax[1, 0].set_aspect("equal")
    ax[1, 0].autoscale()
    ax[1, 0].set_xlabel("x [d]")
    ax[1, 0].set_ylabel("z [d]")
    ax[1, 0].set_title("(d) force chains at the end (width ∝ |f|)")
    ke = 0.5 * p.mass * np.einsum("ij,ij->i", p.v, p.v)
    for k, (val, name, unit) in enumerate(((np.log10(np.maximum(ke, 1e-300)), "(e) kinetic energy per disk",
                                            "log10 E_kin [force·d]"),
                                           (p.omega[:, 2], "(f) spin ω_z", "ω_z [1/time unit]"))):
        a = ax[1, 1 + k]
        sc = a.scatter(p.x[:, 0], p.x[:, 1], c=val, s=12, cmap="viridis" if k == 0 else "coolwarm")
        a.set_aspect("equal")
        a.set_xlabel("x [d]")
        a.set_ylabel("z [d]")
        a.set_title(name + " at the end")
        fig.colorbar(sc, ax=a, shrink=0.8, label=unit)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="200 disks, one cycle (about 2 minutes)")
    ap.add_argument("--out", default="out/biaxial-box", help="output folder (default out/biaxial-box)")
    a = ap.parse_args(argv)
    out = out_folder(a.out)
    box = BiaxialBox(count=200, cycles=1.0, period=600.0) if a.quick else BiaxialBox(count=1000, cycles=2.0,
                                                                                     period=600.0)
    t0 = time.time()

    last = [0.0]

    def progress(phase, t, total):
        """On a terminal, the run's time, at most every half second."""
        now = time.time()
        if sys.stdout.isatty() and now - last[0] > 0.5:
            last[0] = now
            print(f"\r{phase}: t = {t:8.1f} / {total:g}", end="", flush=True)

    sim = prepare(box, out, progress)
    t_prep = time.time() - t0
    c = load(box, sim, out, progress)
    print()
    print(f"DEM: {box.count} disks, preparation {t_prep:.0f} s, loading {time.time() - t0 - t_prep:.0f} s; "
          f"max inertial number {np.max(c['inertial']):.2g}, side stress within "
          f"{np.max(np.abs(c['sigma_xx'][1:] / box.pressure - 1)):.2%} of p0")
    png = plot(c, sim, box, out / "biaxial_box.png")
    res = calibrate_data(out / "curves.csv", out / "calibration", dim=2, leave_out="none", force=True)
    fit = res["fit"]
    print("calibrated on the DEM curve: " + ", ".join(f"{k} = {fit.value(k):.4g} ± {fit.std[k]:.2g}"
                                                      for k in ("B", "G", "A0", "A_max", "beta_A", "s_max")))
    for w in fit_warnings(fit, 2):
        print(f"warning: {w}")
    print(f"picture: {png}")
    print(f"data:    {out / 'curves.csv'}; calibration: {out / 'calibration' / 'report.md'}")
    return c, res


if __name__ == "__main__":
    main()
