"""Plane Couette flow of a granular gas: continuum → particles → continuum.

A gas of smooth inelastic spheres (restitution r, mean volume fraction ν̄) between two walls
z = 0 and z = H moving along ±x at U/2. Kinetic theory (Lun et al. 1984; docs/continuum.md)
gives its steady profiles from the balances of momentum and granular temperature,

    d/dz (μ du/dz) = 0,    P(ν, T) = const,    d/dz (κ dT/dz) + μ (du/dz)² − Γ(ν, T) = 0,

with Johnson–Jackson walls. The demo (docs/exchange.md):

1. solves the continuum (``continuum.kinetic.problems.couette_steady``);
2. draws particles from its (ν, u, T) — positions from ν, Maxwellian velocities around u with
   temperature T (``coupling.exchange.particles_from_continuum``) — and runs them with the
   event-driven engine between rough walls (``coupling.couette``), so the particles start
   close to the steady state;
3. coarse-grains the particles back onto the continuum's mesh (``cg_to_functions``: the kernel at
   the P1 degrees of freedom) and measures the L2 / max differences in the bulk;
4. solves the continuum again on the bulk only, with the particles' u and T at its edges
   (``coupling.couette.compare_bulk``): the comparison that does not depend on the wall model.

    python demos/couette.py [--quick] [--out DIR]

writes DIR/couette.png (profiles) and DIR/couette.csv, and prints where they are.
"""
import argparse
import os
from pathlib import Path

import numpy as np

from coupling.cli import out_folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter sampling (about 300 collisions per particle)")
    ap.add_argument("--out", type=out_folder, default="out/demo-couette",
                    help="output folder (made if missing; default out/demo-couette)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    from continuum import fields
    from continuum.kinetic.problems import couette_steady
    from coupling import exchange as ex
    from coupling.couette import CouetteSetup, compare_bulk, run_couette

    # 1. The continuum: gap 10 d, ν̄ = 0.1, r = 0.9, walls at ∓1 (Johnson–Jackson, φ = 0.5).
    s = CouetteSetup(gap=10.0, length=10.0, nu=0.1, restitution=0.9, wall_restitution=0.9, wall_speed=2.0)
    kt = couette_steady(s.gap, s.nu, s.restitution, d=s.diameter, rho_p=s.density, wall_speed=0.5 * s.wall_speed,
                        walls="johnson-jackson", specularity=0.5, n_cells=64)

    # The profiles as P1 Functions on a mesh of the gap (z = the mesh coordinate).
    m = fields.create_mesh([0.0], [s.gap], [64])
    V = fields.scalar_space(m, "P1")
    zd = fields.dof_coordinates(V)[:, 0]
    F = {name: fields.function(V, np.interp(zd, kt.z, vals), name=name)
         for name, vals in (("nu", kt.nu), ("u_x", kt.u), ("T", kt.T))}

    # 2. Particles from the continuum state, then the event-driven run between rough walls.
    start = ex.particles_from_continuum(F["nu"], {"x": F["u_x"]}, F["T"], [0, 0, 0], [s.length, s.length, s.gap],
                                        [True, True, False], diameter=s.diameter, seed=s.seed, axes="z")
    start.write_csv(out / "start.csv")
    print(f"{start.n} particles drawn from the continuum (∫ν dV / V_p = {start.expected_counts.sum():.1f})")
    omega = 0.5                     # collisions per particle per unit time, roughly, at this T
    t_sample = (300 if a.quick else 3000) / omega
    p = run_couette(s, "event", t_settle=50 / omega, t_sample=t_sample, sample_interval=0.5 if a.quick else 2.0,
                    particles_csv=out / "start.csv", keep_frames=True)
    print(f"event run: {p.events['collisions']} collisions, {p.events['collision_rate']:.3f} per particle "
          f"per unit time, {p.wall_time:.1f} s")

    # 3. Particles back onto the mesh; differences in the bulk z ∈ [2.5, 7.5].
    margin = 2.5
    G = ex.cg_to_functions(p.frames, V, fields=("nu", "u_x", "T"), width=p.width, axes="z")
    print("particles vs continuum with Johnson–Jackson walls, bulk:")
    for name in ("nu", "u_x", "T"):
        n = ex.error_norms(G[name], F[name], region={0: (margin, s.gap - margin)})
        print(f"  {name:4s} L2_rel = {n['L2_rel']:.3f}   max_rel = {n['max_rel']:.3f}")

    # 4. The continuum on the bulk with the particles' edge values.
    c = compare_bulk(p, margin)
    e = c.errors()
    print(f"continuum on the bulk with the particle edge data: max errors ν {e['nu']:.1%}, u {e['u']:.1%}, "
          f"T {e['T']:.1%}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.8))
    for ax, key, yp, yk, yc, lab in ((axs[0], "nu", p.nu, kt.nu, c.nu_c, "ν"), (axs[1], "u", p.u, kt.u, c.u_c, "u_x"),
                                     (axs[2], "T", p.T, kt.T, c.T_c, "T")):
        ax.plot(p.z, yp, ".", ms=3, color="tab:red", label="event engine (CG)")
        ax.plot(kt.z, yk, "-", color="k", lw=1, label="kinetic theory, Johnson–Jackson walls")
        ax.plot(c.z, yc, "--", color="tab:blue", lw=1.5, label="kinetic theory, bulk with particle edge data")
        ax.axvspan(0, margin, color="0.92")
        ax.axvspan(s.gap - margin, s.gap, color="0.92")
        ax.set_xlabel("z / d")
        ax.set_ylabel(lab)
    axs[0].legend(fontsize=7)
    fig.suptitle(f"plane Couette, ν̄ = {s.nu}, r = {s.restitution}, walls at ∓{0.5 * s.wall_speed:g}")
    fig.tight_layout()
    png = out / "couette.png"
    tmp = out / ".couette.tmp.png"          # written beside, then renamed: no half-written picture
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, png)
    plt.close(fig)
    from dem.io import write_series_csv
    write_series_csv(out / "couette.csv", ["z", "nu_particles", "u_particles", "T_particles", "nu_kt", "u_kt", "T_kt"],
                     [[z, a1, b1, c1, np.interp(z, kt.z, kt.nu), np.interp(z, kt.z, kt.u), np.interp(z, kt.z, kt.T)]
                      for z, a1, b1, c1 in zip(p.z, p.nu, p.u, p.T)])
    print(f"picture: {png}")
    print(f"data:    {out / 'couette.csv'}")
    return {"png": png, "errors": e, "n": start.n}


if __name__ == "__main__":
    main()
