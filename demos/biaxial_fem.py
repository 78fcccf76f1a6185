"""The plane-strain bi-axial specimen in FEniCSx against the material point: one loading path, two solvers.

The anisotropic law of Magnanimo & Luding (Granular Matter 13 (2011) 225) as a FEniCSx material
(``continuum.constitutive.fem``): a unit square, bottom and left on rollers, the top
displacement-controlled, the right side under the constant side pressure p_side, one cycle of
axial strain ε_zz: 0 → a → −a → 0 (compression positive). The same path (mode 3, e1 driven, σ2
held) goes through the material-point driver (``continuum.constitutive.path``). The specimen is
homogeneous, so every quadrature point should carry the material point's p, τ and A.

    python demos/biaxial_fem.py [--quick] [--out DIR]

Default: a 4 × 4 mesh of P2 triangles, a = 0.01 in 50 increments per a (200 increments);
``--quick``: 2 × 2 P1, 10 per a. Writes DIR/biaxial_fem.png (p, τ and A against ε_zz, FEM and
material point, and the material point without anisotropy, A0 = A_max = 0, for contrast) and
DIR/biaxial_fem.csv; prints the largest relative differences.
"""
import argparse
import csv
from pathlib import Path

import numpy as np

from continuum.constitutive import law, path
from continuum.constitutive.fem import BiaxialSpecimen
from coupling.cli import out_folder

#: the law's parameters (stress unit: that of p_side)
PARAMS = law.Params(B=100.0, G=40.0, A0=5.0, A_max=30.0, beta_A=20.0, s_max=0.4)
P_SIDE = 1.0
AMPLITUDE = 0.01


def run(n, degree, steps, params=PARAMS):
    """(specimen history, material-point curve, material point with A0 = A_max = 0)."""
    segs = path.mode_path(3, AMPLITUDE, steps, 2, cycles=1, side=P_SIDE)
    h = BiaxialSpecimen(params, p_side=P_SIDE, n=n, degree=degree).load_path(segs)
    mp = path.run_path(params, 2, 3, AMPLITUDE, steps, cycles=1, p0=P_SIDE)
    iso = path.run_path(params.replace(A0=0.0, A_max=0.0), 2, 3, AMPLITUDE, steps, cycles=1, p0=P_SIDE)
    return h, mp, iso


def differences(h, mp):
    """Largest |FEM − material point| over the path and every quadrature point, relative to the
    quantity's largest magnitude: p, τ, A and the lateral strain e2."""
    out = {}
    for k, ref in (("p", mp.p), ("tau", mp.tau), ("A", mp.A)):
        lo, hi = np.array(h[f"{k}_range"]).T
        out[k] = max(np.max(np.abs(lo - ref)), np.max(np.abs(hi - ref))) / np.max(np.abs(ref))
    e2 = 0.5 * (mp.eps_v - mp.gamma)
    out["e2"] = np.max(np.abs(np.array(h["eps_xx"]) - e2)) / np.max(np.abs(e2))
    return out


def plot(h, mp, iso, title, png: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    e1 = 1e3 * 0.5 * (mp.eps_v + mp.gamma)
    ez = 1e3 * np.array(h["eps_zz"])
    every = max(1, len(ez) // 50)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 5.4))
    for key, c, name in (("p", "C0", "p"), ("tau", "C3", "τ")):
        a1.plot(e1, getattr(mp, key), color=c, lw=1.2, label=f"{name}: material point")
        a1.plot(ez[::every], np.array(h[key])[::every], ls="none", marker="o", ms=4, mfc="none", mec=c,
                label=f"{name}: FEM specimen (mean; every point equal)")
        a1.plot(1e3 * 0.5 * (iso.eps_v + iso.gamma), getattr(iso, key), color=c, lw=0.8, ls=":",
                label=f"{name}: material point, A0 = A_max = 0")
    a1.set_xlabel("axial strain ε_zz × 10³ (compression positive)")
    a1.set_ylabel("stress (unit of p_side)")
    a1.set_title("(a) p = (σ_zz + σ_xx)/2 and τ = (σ_zz − σ_xx)/2", fontsize=10)
    a1.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    a2.plot(e1, mp.A, color="C2", lw=1.2, label="material point")
    a2.plot(ez[::every], np.array(h["A"])[::every], ls="none", marker="o", ms=4, mfc="none", mec="C2",
            label="FEM specimen")
    a2.axhline(PARAMS.A_max, color="0.6", lw=0.6, ls="--")
    a2.axhline(-PARAMS.A_max, color="0.6", lw=0.6, ls="--")
    a2.set_xlabel("axial strain ε_zz × 10³ (compression positive)")
    a2.set_ylabel("anisotropy modulus A (unit of p_side)")
    a2.set_title("(b) A; dashed: ±A_max", fontsize=10)
    a2.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    tmp = png.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(png)
    plt.close(fig)
    return png


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 × 2 P1 mesh, 10 increments per amplitude "
                    "(default 4 × 4 P2, 50)")
    ap.add_argument("--out", type=out_folder, default="out/demo-biaxial-fem",
                    help="output folder (made if missing; default out/demo-biaxial-fem)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    n, degree, steps = (2, 1, 10) if a.quick else (4, 2, 50)
    h, mp, iso = run(n, degree, steps)
    diff = differences(h, mp)
    with open(out / "biaxial_fem.csv.tmp", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["eps_zz", "eps_xx_fem", "eps_xx_mp", "p_fem", "p_mp", "tau_fem", "tau_mp", "A_fem", "A_mp"])
        e2 = 0.5 * (mp.eps_v - mp.gamma)
        for k in range(len(h["eps_zz"])):
            w.writerow([repr(float(x)) for x in (h["eps_zz"][k], h["eps_xx"][k], e2[k], h["p"][k], mp.p[k],
                                                 h["tau"][k], mp.tau[k], h["A"][k], mp.A[k])])
    (out / "biaxial_fem.csv.tmp").replace(out / "biaxial_fem.csv")
    pr = PARAMS
    title = (f"Plane-strain bi-axial specimen, {n} × {n} P{degree}, {len(h['eps_zz']) - 1} increments: "
             f"B = {pr.B:g}, G = {pr.G:g}, A0 = {pr.A0:g}, A_max = {pr.A_max:g}, β_A = {pr.beta_A:g}, "
             f"s_max = {pr.s_max:g}, p_side = {P_SIDE:g}")
    png = plot(h, mp, iso, title, out / "biaxial_fem.png")
    print(f"{n} × {n} P{degree}, {len(h['eps_zz']) - 1} increments, Newton iterations per increment "
          f"{min(h['newton'][1:])}–{max(h['newton'][1:])}")
    print("largest |FEM − material point| / max|material point| over the path and all quadrature points: "
          + ", ".join(f"{k} {v:.1e}" for k, v in diff.items()))
    print(f"picture: {png}")
    print(f"data:    {out / 'biaxial_fem.csv'}")
    return diff


if __name__ == "__main__":
    main()
