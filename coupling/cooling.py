"""The homogeneous-cooling study: a granular gas loses energy by inelastic collisions and
follows Haff's law E(t)/E0 = (1 + t/τ)⁻² while it stays homogeneous (shared validation case 18).

``grainbridge demo cooling [--quick] --out DIR`` runs the reference scene ``cooling_n2000``
(N = 2000, ν = 0.25, r = 0.9, linear spring–dashpot, t_c = 0.005, dt = t_c/50) with the soft
engine and writes

* ``DIR/cooling.csv`` — columns ``t, E_haff, E_soft`` (E as E/E0, E = E_trans + E_rot);
* ``DIR/cooling.png`` — E/E0 against t beside Haff's law with the Enskog τ;
* ``DIR/soft/`` — the run folder (series.csv, scene.toml, checkpoint.h5).

``--quick`` stops at t = 2τ (the fit window of the tests; about 160 000 steps); the full length is
the scene's own (t = 20).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from continuum.kinetic import haff_energy_ratio, haff_tau
from dem import Simulation, load_scene
from dem.io import atomic_write, write_series_csv

from .compare import fit_haff_tau
from .scenes import reference_scene


def gas_parameters(scene) -> dict:
    """ν, mean mass, mean diameter and T0 = Σ m v² / (D N) of a scene's particles."""
    p = scene.particles
    D = scene.dimension
    vol = float(np.prod(np.subtract(scene.upper, scene.lower)))
    vp = (4.0 / 3.0) * math.pi * p.radius ** 3 if D == 3 else math.pi * p.radius ** 2
    T0 = float(np.sum(p.mass * np.einsum("ij,ij->i", p.v, p.v))) / (D * p.n)
    return dict(nu=float(vp.sum() / vol), m=float(p.mass.mean()), d=float(2 * p.radius.mean()), T0=T0,
                dimension=D)


def restitution_of(scene) -> float:
    """The normal restitution of the (single) grain–grain interaction of a cooling scene."""
    from dem.species import reduced_mass, restitution_contact_time
    it = scene.interactions[0]
    if it.normal.restitution is not None:
        return float(it.normal.restitution)
    m = float(scene.particles.mass.mean())
    return restitution_contact_time(it.normal.stiffness, it.normal.damping, reduced_mass(m, m))[0]


def run_cooling(out, quick: bool = True, threads: int = 1, progress=None, scene=None) -> dict:
    """Run the cooling study; returns paths and the fitted / theoretical τ."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scene = scene if scene is not None else load_scene(reference_scene("cooling_n2000"))
    gp = gas_parameters(scene)
    r = restitution_of(scene)
    tau = haff_tau(gp["nu"], r, gp["T0"], gp["m"], gp["d"], gp["dimension"])
    every = scene.output.series_every
    if quick:
        steps = int(math.ceil(2.0 * tau / scene.run.dt / every)) * every
        scene = scene.with_steps(steps)
    sim = Simulation(scene, threads=threads).run(out=out / "soft", progress=progress)
    t = np.asarray(sim.series["t"])
    e = np.asarray(sim.series["E_trans"]) + np.asarray(sim.series["E_rot"])
    ratio = e / e[0]
    haff = haff_energy_ratio(t, tau)
    tau_fit = fit_haff_tau(t, ratio, t_max=2.0 * tau)
    csv = out / "cooling.csv"
    write_series_csv(csv, ["t", "E_haff", "E_soft"], list(zip(t, haff, ratio)))
    png = out / "cooling.png"
    _plot(png, t, ratio, haff, tau, tau_fit, gp, r, scene)
    return dict(csv=csv, png=png, run=out / "soft", tau_enskog=tau, tau_fit=tau_fit,
                steps=sim.step_count, N=scene.particles.n)


def _plot(png, t, ratio, haff, tau, tau_fit, gp, r, scene):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    ax.plot(t, ratio, "-", lw=2, label=f"soft-sphere DEM (N = {scene.particles.n})")
    ax.plot(t, haff, "k--", lw=1.5, label=f"Haff, Enskog τ = {tau:.3f}")
    ax.plot(t, haff_energy_ratio(t, tau_fit), ":", color="tab:red", lw=1.5,
            label=f"Haff fit, τ = {tau_fit:.3f} ({tau_fit / tau - 1:+.1%})")
    ax.set_xlabel("t  [d / v_rms(0)]")
    ax.set_ylabel("E(t) / E0")
    ax.set_title(f"Homogeneous cooling: ν = {gp['nu']:.3f}, r = {r:g}")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_write(png, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
