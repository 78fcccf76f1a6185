"""Homogeneous cooling of a granular gas: Haff's law from the soft-sphere DEM.

A gas of N inelastic spheres (restitution r) in a periodic box loses kinetic energy at every
collision. While it stays homogeneous, kinetic theory gives the granular temperature T(t):

    dT/dt = −(1 − r²) ω_E(T) T / 3,   ω_E = 24 ν g0(ν) √(T/m) / (√π d)   (Enskog, 3D)

whose solution is Haff's law E(t)/E0 = (1 + t/τ)⁻² with
τ = √π d / (4 (1 − r²) ν g0(ν)) · √(m/T0) and g0 = (1 − ν/2)/(1 − ν)³ (Carnahan–Starling).

Here: the bundled reference scene cooling_n2000 (N = 2000, ν = 0.25, r = 0.9,
t_c = 0.005, dt = t_c/50), run with the soft engine; E(t)/E0 is compared with Haff's law and τ
fitted over t < 2τ. The gas cools about 4 % slower than the Enskog τ predicts (LAMMPS gives the
same); the event-driven hard spheres do too, so it is not the soft contacts but what the simple
theory leaves out (the Sonine correction of the velocity distribution and velocity correlations
of a dense gas; docs/event.md).

    python demos/cooling.py [--quick] [--out DIR]

writes DIR/cooling.png, DIR/cooling.csv and the run folder DIR/soft (series.csv, scene.toml,
checkpoint.h5). ``grainbridge demo cooling`` runs the same code.
"""
import argparse

from coupling.cli import out_folder
from coupling.cooling import run_cooling


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="stop at t = 2τ (about 160 000 steps)")
    ap.add_argument("--out", type=out_folder, default="out/demo-cooling",
                    help="output folder (made if missing; default out/demo-cooling)")
    ap.add_argument("--threads", type=int, default=1, help="threads for the force loop (default 1)")
    a = ap.parse_args(argv)

    # 1. Run the scene and compare with Haff's law (coupling.cooling does the work).
    res = run_cooling(a.out, quick=a.quick, threads=a.threads)

    # 2. What came out.
    print(f"N = {res['N']}, {res['steps']} steps")
    print(f"τ fitted over t < 2τ: {res['tau_fit']:.4f};  Enskog τ: {res['tau_enskog']:.4f} "
          f"({res['tau_fit'] / res['tau_enskog'] - 1:+.2%})")
    print(f"picture: {res['png']}")
    print(f"data:    {res['csv']}")
    return res


if __name__ == "__main__":
    main()
