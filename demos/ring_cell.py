"""The 2D ring shear cell: disks between a turning inner ring and a resting outer ring of glued
disks, run to steady state and coarse-grained in r (docs/ringcell.md).

Shear localises at the inner ring: the angular velocity ω(r) decays exponentially over about one
to two mean diameters, and the coarse-grained shear stress obeys the steady torque balance
∂(r² σ_φr)/∂r = 0 with 2π r² σ_φr equal to the torque the disks exert on the inner ring
(Lätzel, Luding & Herrmann, Granular Matter 2 (2000) 123).

    python demos/ring_cell.py [--quick] [--out DIR]

writes DIR/profiles.csv, DIR/profiles.png, DIR/constitutive.png (μ and ν against I),
DIR/snapshot.png (force chains, kinetic energy, spins) and the run folder DIR/run.
``grainbridge demo ring-cell`` runs the same code.
"""
import argparse
import sys

from coupling.cli import out_folder
from coupling.ringcell import demo_ring_cell


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="R_i = 8 d, R_o = 18 d (default: 20 d, 40 d)")
    ap.add_argument("--out", type=out_folder, default="out/demo-ring-cell",
                    help="output folder (made if missing; default out/demo-ring-cell)")
    ap.add_argument("--threads", type=int, default=1, help="threads for the force loop (default 1)")
    a = ap.parse_args(argv)
    res = demo_ring_cell(a.out, quick=a.quick, threads=a.threads,
                         progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(f"N = {res['N']} disks, {res['steps']} steps, {res['wall_time']:.0f} s")
    print(f"r² σ_φr = {res['r2s_mean']:.4g} (spread {res['r2s_spread']:.1%}), −M/(2π) = {res['torque_over_2pi']:.4g}")
    print(f"decay length λ = {res['decay_length']:.2f} d")
    for k in ("png", "constitutive_png", "snapshot_png"):
        print(f"picture: {res[k]}")
    print(f"data:    {res['csv']}")
    return res


if __name__ == "__main__":
    main()
