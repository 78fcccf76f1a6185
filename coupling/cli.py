"""The ``grainbridge`` command: ``run``, ``export``, ``import``, ``demo``, ``cg``, ``calibrate``. The commands' synopsis and
the exit codes are :data:`EPILOG` (what ``grainbridge --help`` prints after the options).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

log = logging.getLogger("grainbridge")


class Progress:
    """A tqdm bar on stderr, shown only on a terminal and only once a run has lasted 2 s."""

    def __init__(self, enabled: bool = True, delay: float = 2.0, desc: str = "steps"):
        self.enabled = enabled and sys.stderr.isatty()
        self.delay = delay
        self.desc = desc
        self.t0 = time.monotonic()
        self.bar = None

    def __call__(self, step: int, total: int):
        if not self.enabled:
            return
        if self.bar is None:
            if time.monotonic() - self.t0 < self.delay:
                return
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=step, desc=self.desc, unit="step", unit_scale=True,
                            file=sys.stderr, dynamic_ncols=True)
        self.bar.update(step - self.bar.n)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _cmd_run_lammps(a) -> int:
    """``grainbridge run SCENE --on lammps``: the scene on LAMMPS, the run folder in our format."""
    a.ranks = 1 if a.ranks is None else a.ranks
    a.lmp = a.lmp or "lmp"
    if a.ranks < 1:
        raise ValueError(f"--ranks = {a.ranks}: allowed an integer >= 1")
    from dem import load_scene
    from dem.data import scene_path
    from dem.lammps import run_lammps
    from dem.run import RUN_FILES
    if a.resume:
        raise ValueError("--resume continues a native run from its checkpoint; a run folder written "
                         "--on lammps has none (run it again, with --force)")
    if a.threads != 1:
        raise ValueError(f"--threads = {a.threads} sets the native engine's threads; with --on lammps give "
                         f"--ranks N (MPI ranks of lmp)")
    if not a.scene or not a.out:
        raise ValueError("`grainbridge run --on lammps` needs SCENE and --out DIR")
    _check_out_dir(a.out)
    held = [f for f in RUN_FILES if (Path(a.out) / f).exists()]
    if held and not a.force:
        raise ValueError(f"--out = {a.out!r} holds a run already ({', '.join(held)}): give --force to replace it")
    scene = load_scene(scene_path(a.scene))
    if a.steps is not None:
        scene = scene.with_steps(a.steps)
    if a.snapshots_every is not None:
        scene = scene.with_snapshots(a.snapshots_every)
    t0 = time.perf_counter()
    bar = Progress(enabled=not a.quiet, desc="lammps steps")
    try:
        res = run_lammps(scene, a.out, ranks=a.ranks, lmp=a.lmp, progress=bar)
    finally:
        bar.close()
    el = time.perf_counter() - t0
    from dem.io import read_series_csv
    s = read_series_csv(res["series"])
    n = scene.particles.n
    print(f"{scene.name} on LAMMPS ({a.ranks} rank{'s' if a.ranks > 1 else ''}): {int(s['step'][-1])} steps, "
          f"t = {s['t'][-1]:g}, N = {n}, {el:.1f} s wall ({n * max(int(s['step'][-1]), 1) / max(el, 1e-9):.3g} "
          f"particle-steps/s incl. output); E_trans = {s['E_trans'][-1]:.6g}, contacts = {int(s['contacts'][-1])}")
    for note in res["approximations"]:
        print(f"approximation: {note}")
    for note in res["notes"]:
        print(f"note: {note}")
    out = Path(a.out)
    print(f"wrote {out / 'series.csv'}, {out / 'scene.toml'}"
          + (f", {out / 'particles.pvd'} ({res['snapshots']} snapshots)" if res["snapshots"] else "")
          + f"; LAMMPS' files in {out / 'lammps'}")
    return 0


def _cmd_run(a) -> int:
    from dem import load_scene, resume_run, simulation_for
    from dem.data import scene_path
    from dem.run import RUN_FILES
    if a.on == "lammps":
        return _cmd_run_lammps(a)
    if a.ranks is not None or a.lmp is not None:
        raise ValueError("--ranks and --lmp are for --on lammps (the native engine takes --threads)")
    t0 = time.perf_counter()             # the wall time includes building the engine (compilation)
    if a.resume:
        if a.scene:
            raise ValueError("give either SCENE or --resume DIR, not both")
        if a.snapshots_every is not None:
            raise ValueError(f"--snapshots-every sets a new run's output; a resumed run keeps its own "
                             f"(output.snapshots_every in {Path(a.resume) / 'scene.toml'})")
        sim = resume_run(a.resume, threads=a.threads)
        out = Path(a.resume)
        total = a.steps if a.steps is not None else sim.scene.run.steps
        if total is None:            # event-driven scenes run to run.duration
            print(f"resuming {out} at t = {sim.time:g} of run.duration = {sim.scene.run.duration:g}")
        else:
            print(f"resuming {out} at step {sim.step_count} of {total}")
    else:
        if not a.scene or not a.out:
            raise ValueError("`grainbridge run` needs SCENE and --out DIR (or --resume DIR)")
        _check_out_dir(a.out)
        held = [f for f in RUN_FILES if (Path(a.out) / f).exists()]
        if held and not a.force:
            raise ValueError(f"--out = {a.out!r} holds a run already ({', '.join(held)}): continue it with "
                             f"--resume {a.out}, or give --force to replace it")
        scene = load_scene(scene_path(a.scene))      # a file, else a bundled scene's name
        if a.steps is not None:
            scene = scene.with_steps(a.steps)
        if a.snapshots_every is not None:
            scene = scene.with_snapshots(a.snapshots_every)
        out = Path(a.out)
        total = scene.run.steps
        sim = simulation_for(scene, threads=a.threads)
    bar = Progress(enabled=not a.quiet)
    start, t_start = sim.step_count, sim.time
    coll0 = sim.counters["collisions"] if hasattr(sim, "counters") else 0
    try:
        sim.run(steps=total, out=out, progress=bar)
    finally:
        bar.close()
    el = time.perf_counter() - t0
    s = sim.series
    done = sim.step_count - start            # what this process ran (a resumed run counts from its checkpoint)
    if a.resume and done == 0 and sim.time == t_start:
        more = "raise run.duration in its scene.toml" if total is None else f"give --steps larger than {total}"
        print(f"{out}: the run is complete at {sim.COUNTER} {sim.step_count}, t = {sim.time:g}; nothing ran. "
              f"To extend it, {more}.")
        return 0
    ran = f" for the {done} {sim.COUNTER}s run now" if a.resume else ""     # a resume reports its own share
    if "collisions" in s:        # event-driven: steps are events
        print(f"{sim.scene.name}: {sim.step_count} events, t = {sim.time:g}, N = {sim.state.n}, "
              f"{el:.1f} s wall{ran} ({(sim.counters['collisions'] - coll0) / max(el, 1e-9):.3g} collisions/s incl. compilation "
              f"and output); E_trans = {s['E_trans'][-1]:.6g}, collisions = {s['collisions'][-1]}")
    else:
        print(f"{sim.scene.name}: {sim.step_count} steps, t = {sim.time:g}, N = {sim.state.n}, "
              f"{el:.1f} s wall{ran} ({sim.state.n * max(done, 1) / max(el, 1e-9):.3g} particle-steps/s "
              f"incl. compilation and output); E_trans = {s['E_trans'][-1]:.6g}, contacts = {s['contacts'][-1]}")
    print(f"wrote {out / 'series.csv'}, {out / 'scene.toml'}, {out / 'checkpoint.h5'}"
          + (f", {out / 'particles.pvd'}" if sim.scene.output.snapshots_every else ""))
    return 0


def _check_out_dir(out) -> None:
    """--out names a folder (made if missing): refuse an existing file before anything runs."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out = {out!r} is an existing file; give a folder (it is made if missing)")


def out_folder(value: str) -> Path:
    """An argparse ``type`` for an output folder (the demos' ``--out``): an existing file is
    refused by argparse, with the usage, before anything runs."""
    try:
        _check_out_dir(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return Path(value)


def _cmd_export(a) -> int:
    from dem import load_scene
    from dem.data import scene_path
    from dem.lammps import export_lammps
    _check_out_dir(a.out)
    paths = export_lammps(load_scene(scene_path(a.scene)), a.out)
    for k in ("input", "data"):
        print(f"wrote {k}: {paths[k]}")
    later = [f"{k} {Path(paths[k]).name}" for k in ("series", "dump") if k in paths]
    print(f"run it in {a.out}: lmp -in {Path(paths['input']).name}  (lmp writes {', '.join(later)})")
    return 0


def _cmd_import(a) -> int:
    """``grainbridge import lammps DATA --out DIR``: a LAMMPS run as a run folder in our format."""
    from dem.lammps_import import import_lammps
    _check_out_dir(a.out)
    rep = import_lammps(a.data, a.out, dumps=a.dump or (), local_dumps=a.local_dump or (), log=a.log,
                        input=a.input, force=a.force)
    print(rep.text(), end="")
    for k, p in rep.files.items():
        print(f"wrote {k}: {p}")
    return 0


def _cmd_demo(a) -> int:
    _check_out_dir(a.out)
    out = Path(a.out)
    if out.is_dir() and any(out.iterdir()) and not a.force:
        raise ValueError(f"--out = {a.out!r} is not empty (an earlier demo's results?): give another folder, or "
                         f"--force to write over it")
    if a.name == "ring-cell":
        return _demo_ring_cell(a)
    if a.name == "shear-cell":
        return _demo_shear_cell(a)
    from .cooling import run_cooling
    bar = Progress(enabled=not a.quiet, desc="cooling")
    try:
        res = run_cooling(a.out, quick=a.quick, threads=a.threads, progress=bar)
    finally:
        bar.close()
    print(f"cooling, N = {res['N']}, {res['steps']} steps (soft spheres): τ_fit = {res['tau_fit']:.4f} (Haff's law "
          f"fitted over t < 2τ), Enskog τ = {res['tau_enskog']:.4f} ({res['tau_fit'] / res['tau_enskog'] - 1:+.2%})")
    if res.get("tau_fit_event") is not None:
        print(f"event-driven, same particles: τ_fit = {res['tau_fit_event']:.4f}")
    if res.get("long_N"):
        on = (f"leaves Haff's law by 10 % at t = {res['onset_t']:.3g} τ, C = {res['onset_C']:.0f} collisions per "
              f"particle" if res.get("onset_t") is not None else "stays within 10 % of Haff's law")
        print(f"long event-driven run, N = {res['long_N']}: {on} (clustering)")
    print(f"continuum (homogeneous reduction, Lun Γ): τ fit = {res['tau_fit_continuum']:.4f}, "
          f"max |E_continuum/E_haff − 1| = {res['continuum_vs_haff']:.1e}")
    print(f"picture: {res['png']}")
    if res.get("clusters_png"):
        print(f"picture: {res['clusters_png']}  (the long run at the onset and at its end)")
    print(f"data:    {res['csv']}  (run folder {res['run']})")
    if res.get("long_csv"):
        print(f"data:    {res['long_csv']}  (the long run)")
    return 0


def _demo_shear_cell(a) -> int:
    from .shearcell import demo_shear_cell
    # --quiet: no progress at all (a callable, even a silent one, turns on the workers' own lines)
    say = None if a.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    res = demo_shear_cell(a.out, "quick" if a.quick else "full", threads=a.threads, workers=2, progress=say)
    mu = res["mu"]
    print(f"shear cell: {len(res['cells'])} DEM cells in {res['dem_seconds']:.0f} s (2 processes), all in "
          f"{res['seconds']:.0f} s wall")
    print(f"mu(I) from {mu.n} band points: mu_s = {mu.mu_s:.3f} ± {mu.std['mu_s']:.2g}, mu_2 = {mu.mu_2:.3f} ± "
          f"{mu.std['mu_2']:.2g}, I_0 = {mu.I_0:.3g} ± {mu.std['I_0']:.2g}; b = {mu.b:.3g} ± {mu.std['b']:.2g}; "
          f"A from H = {res['cells'][res['fit_index']].H:.3g}")
    for label, rr in (("p from the DEM", res), ("p lithostatic", res["lithostatic"])):
        print(f"{label}: A = {rr['amplitude'].A:.3g} ± {rr['amplitude'].std:.2g}"
              + (" (at the bound of the search)" if rr["amplitude"].at_bound else ""))
        for row, (c, ck) in zip(rr["rows"], rr["checks"]):
            nl, ln = ck["nonlocal"], ck["line"]
            print(f"  H = {row['H']:.3g}: R_c DEM {row['Rc_dem']:.2f} local {row['Rc_local']:.2f} non-local "
                  f"{row['Rc_nonlocal']:.2f}; W DEM {row['W_dem']:.2f} local {row['W_local']:.2f} non-local "
                  f"{row['W_nonlocal']:.2f}; non-local check (L2 <= 10 %, |dR_c| <= 2 d): L2 {nl.l2:.1%}, "
                  f"|dR_c| {nl.dRc:.2f} -> {'pass' if nl.passed else 'FAIL'} (straight line: L2 {ln.l2:.1%}, "
                  f"{'pass' if ln.passed else 'fail'})")
    for k, p in res.get("pngs", {}).items():
        print(f"picture: {p}")
    print(f"data:    {res['csv']}  (fields/, checks.csv, depth_fits.csv, params.toml; the same with p lithostatic "
          f"in lithostatic/; DEM run folders in dem/)")
    return 0


def _demo_ring_cell(a) -> int:
    from .ringcell import demo_ring_cell
    say = (lambda msg: None) if a.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    res = demo_ring_cell(a.out, quick=a.quick, threads=a.threads, progress=say)
    print(f"ring cell, N = {res['N']} disks, {res['steps']} steps, {res['wall_time']:.0f} s wall; "
          + (f"steady at t = {res['t_steady']:.0f}" if res["steady"] else "NOT steady by t_max"))
    print(f"torque balance: r² σ_φr = {res['r2s_mean']:.4g} (spread {res['r2s_spread']:.1%} over the bulk), "
          f"−M/(2π) from the inner ring's contacts = {res['torque_over_2pi']:.4g}")
    print(f"angular velocity decay length λ = {res['decay_length']:.2f} mean diameters")
    for k in ("png", "constitutive_png", "snapshot_png"):
        print(f"picture: {res[k]}")
    print(f"data:    {res['csv']}  (run folder {res['run']}: particles.pvd for ParaView)")
    return 0


def _cmd_cg(a) -> int:
    from .cg import coarse_grain, parse_grid, parse_mapping, parse_numbers, parse_times, result_path, write_result
    origin = parse_numbers(a.origin, "--origin", 2)
    target = result_path(a.out, len(parse_grid(a.grid, origin).axes))    # before anything is computed
    if target.exists() and not a.force:
        raise ValueError(f"--out {target} exists (an earlier result?); give another name, or --force to replace it")
    opts = dict(dimension=a.dimension, dt=a.dt, contacts=a.contacts,
                contact_columns=parse_mapping(a.contact_columns, "--contact-columns"))
    if a.density is not None:
        opts["density"] = a.density
    res = coarse_grain(a.inputs, fields=a.fields, kernel=a.kernel, width=a.width, grid=a.grid,
                       origin=origin, time_width=a.time_width, times=parse_times(a.times),
                       t_from=a.t_from, t_to=a.t_to, **opts)
    paths = write_result(a.out, res)
    ft = res.frame_times
    when = f"t = {ft[0]:g}" if len(ft) == 1 else f"t = {ft.min():g} … {ft.max():g}"
    how = "time-smoothed" if a.time_width is not None else ("time-averaged" if len(ft) > 1 else "one snapshot")
    print(f"cg: {res.nframes} snapshot(s), {when} ({how}), grid {res.grid} ({res.grid.system}), {res.kernel} "
          f"w = {res.width:g} (cutoff {res.cutoff:g}), fields {', '.join(res.fields)}"
          + (f"; stress {res.sign_convention}" if any("stress" in f for f in res.fields) else ""))
    if res.left_out:
        print(f"cg: all = every field this input allows; left out: {'; '.join(res.left_out)}")
    for p in paths:
        print(f"wrote {p}")
    return 0


def _cmd_calibrate(a) -> int:
    from .calibrate import calibrate_data
    from .calibrate.fit import usability
    from .calibrate.fit import warnings as fit_warnings
    t0 = time.perf_counter()
    if (a.config is None) == (a.data is None):
        raise ValueError("give either CONFIG.toml (run the element tests it lists, then fit) or --data "
                         "CURVES.csv (fit curves already measured), not " + ("both" if a.config else "neither"))
    if a.config is not None:
        given = [o for o, v in (("--dim", a.dim), ("--leave-out", a.leave_out), ("--substeps", a.substeps),
                                ("--moduli", a.moduli), ("--p-ref", a.p_ref)) if v is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: with CONFIG.toml, set dim, leave_out, substeps, moduli, p_ref in "
                             f"its [calibrate] "
                             f"table (one file says how the calibration was made)")
        if a.resume and a.force:
            raise ValueError("--resume keeps the tests that finished in --out; --force starts over there: give one "
                             "of them, not both")
        from .calibrate import calibrate_config
        res = calibrate_config(a.config, a.out, executor=a.executor, workers=a.workers, force=a.force,
                               log=log.info, progress=lambda m: print(m, flush=True), resume=a.resume)
        dim = res["config"].dim
    else:
        if a.resume:
            raise ValueError("--resume continues the element tests of a CONFIG.toml; --data fits curves already "
                             "measured (run it again instead)")
        if a.executor != "auto" or a.workers is not None:
            raise ValueError("--executor and --workers run the element tests of a CONFIG.toml; --data fits "
                             "curves already measured")
        dim = 2 if a.dim is None else a.dim
        res = calibrate_data(a.data, a.out, dim=dim, leave_out=a.leave_out, force=a.force, log=log.info,
                             substeps=1 if a.substeps is None else a.substeps, moduli=a.moduli or "auto",
                             p_ref=a.p_ref)
    f = res["fit"]
    if f is None:                                     # [micro_macro] fit_law = false: the relations only
        for p in res["paths"]:
            print(f"wrote {p}")
        print(f"calibrate: {time.perf_counter() - t0:.1f} s")
        return 0
    print(f"calibrate: {len(f.used)} curve(s) fitted ({dim}D), s² = {f.s2:.3g}; "
          + ", ".join(f"{k} = {f.value(k):.4g} ± {f.std[k]:.2g}" for k in f.std))
    if not usability(f, dim)[0]:
        print("calibrate: the fitted law is NOT usable as it is (params.toml: usable = false): "
              + "; ".join(usability(f, dim)[1]))
    for w in fit_warnings(f, dim):
        print(f"calibrate: warning: {w}")
    for label, why in f.left_out:
        print(f"calibrate: {label} left out: {why}")
    if res["loo_fit"] is not None:
        for pr, _, errs in res["predictions"]:
            print(f"calibrate: {pr.curve.label} predicted by the fit without {res['loo_what']}: RMS error "
                  + ", ".join(f"{t} {e:.3g} ({rel:.1%} of its range)" for t, (e, rel) in zip(pr.targets, errs)))
    for p in res["paths"]:
        print(f"wrote {p}")
    print(f"calibrate: {time.perf_counter() - t0:.1f} s")
    return 0


def _version() -> str:
    """grainbridge's version (the installed distribution's) and the stack it runs on."""
    import importlib
    import importlib.metadata
    import platform

    import numba
    import numpy
    try:
        v = importlib.metadata.version("grainbridge")
    except importlib.metadata.PackageNotFoundError:
        v = f"(not installed: {Path(__file__).resolve().parents[1]})"
    stack = [f"Python {platform.python_version()}", f"NumPy {numpy.__version__}", f"Numba {numba.__version__}"]
    for name, mod in (("dolfinx", "dolfinx"), ("PETSc (petsc4py)", "petsc4py"), ("mpi4py", "mpi4py")):
        try:                         # the continuum's stack: optional for the DEM, named when present
            stack.append(f"{name} {importlib.import_module(mod).__version__}")
        except Exception:            # noqa: BLE001 - absent or broken: say so, --version must not fail
            stack.append(f"{name} not importable")
    return f"grainbridge {v} ({', '.join(stack)})"


class _VersionAction(argparse.Action):
    """--version, computed only when asked: naming dolfinx's version imports it, which no other
    command that does not use the continuum should pay for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(_version())
        parser.exit()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:           # not Linux
        return os.cpu_count() or 1


EPILOG = """\
commands:
  grainbridge run SCENE.toml|NAME --out DIR [--steps N] [--snapshots-every N] [--threads T] [--force] [--quiet]
  grainbridge run --resume DIR [--steps N] [--threads T] [--quiet]
  grainbridge run SCENE.toml|NAME --on lammps [--ranks N] [--lmp PATH] --out DIR [--steps N] [--snapshots-every N] [--force]
  grainbridge export lammps SCENE.toml|NAME --out DIR
  grainbridge import lammps DATA --out DIR [--dump FILE]... [--local-dump FILE]... [--log LOG | --input IN] [--force]
  grainbridge demo cooling [--quick] --out DIR [--threads T] [--quiet] [--force]
  grainbridge demo ring-cell [--quick] --out DIR [--threads T] [--quiet] [--force]
  grainbridge demo shear-cell [--quick] --out DIR [--threads T] [--quiet] [--force]
  grainbridge cg INPUT... --width W [--grid AXES] [--fields LIST] --out FILE [--force]
  grainbridge calibrate --data CURVES.csv --out DIR [--dim 2|3] [--leave-out MODE|none] [--substeps N] [--moduli auto|constant|power] [--p-ref P] [--force]
  grainbridge calibrate CONFIG.toml --out DIR [--executor auto|process|mpi|serial] [--workers N] [--force | --resume]

NAME is a bundled reference scene (grainbridge run --help lists them). Exit codes: 0 done;
2 bad input (the message names the key, the value and the allowed range); 3 the run could not
go on; 130 (SIGINT) or 143 (SIGTERM) interrupted after writing a checkpoint (continue with
--resume). Documentation: README.md and docs/ in the repository."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="grainbridge", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Granular matter from particles to continuum: soft-sphere and event-driven DEM,\n"
                    "coarse-graining, FEniCSx continuum models.")
    ap.add_argument("--version", action=_VersionAction, help="show the version and the stack it runs on, and exit")
    sub = ap.add_subparsers(dest="command", required=True)

    from dem.data import reference_scene_names
    r = sub.add_parser("run", help="run a scene file or a bundled reference scene (or continue a run with --resume)")
    r.add_argument("scene", nargs="?", help="scene file (TOML), or the name of a bundled reference scene: "
                   + ", ".join(reference_scene_names()))
    r.add_argument("--out", help="output folder: the run folder (made if missing)")
    r.add_argument("--steps", type=int, help="total number of steps (overrides run.steps)")
    r.add_argument("--snapshots-every", type=int, metavar="N",
                   help="a VTK snapshot every N steps (for ParaView and grainbridge cg; overrides "
                        "output.snapshots_every; 0: none)")
    r.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    r.add_argument("--threads", type=int, default=1, help="threads for the force loop (default 1)")
    r.add_argument("--force", action="store_true",
                   help="replace the run already in --out (its checkpoint, series and snapshots go)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--on", choices=["native", "lammps"], default="native",
                   help="the engine: native (default) or lammps (the scene exported and run by LAMMPS' lmp, "
                        "the run folder in grainbridge's format; docs/lammps.md)")
    r.add_argument("--ranks", type=int, help="--on lammps: MPI ranks (mpirun -np N lmp; default 1)")
    r.add_argument("--lmp", help="--on lammps: the lmp executable (default: lmp on PATH)")
    r.set_defaults(func=_cmd_run)

    e = sub.add_parser("export", help="write the scene for another code")
    e.add_argument("format", choices=["lammps"],
                   help="lammps: an input script and a data file for LAMMPS' lmp (docs/io.md)")
    e.add_argument("scene", help="scene file (TOML), or the name of a bundled reference scene")
    e.add_argument("--out", required=True, help="output folder (made if missing)")
    e.set_defaults(func=_cmd_export)

    im = sub.add_parser("import", help="read another code's run into a run folder (what could not be mapped is "
                                       "listed)")
    im.add_argument("format", choices=["lammps"],
                    help="lammps: a LAMMPS run (atom_style sphere): data file, dumps, log or input "
                         "(docs/lammps.md, 'Importing a LAMMPS run')")
    im.add_argument("data", help="the LAMMPS data file of the run's start (read_data)")
    im.add_argument("--out", required=True, help="the run folder to write (made if missing; refused if not "
                                                 "empty, unless --force)")
    im.add_argument("--dump", action="append", metavar="FILE",
                    help="a dump custom file of the particles (series.csv rows and snapshots); repeat for several")
    im.add_argument("--local-dump", action="append", metavar="FILE",
                    help="a dump local file of the pair contacts (compute property/local patom1 patom2 and "
                         "pair/local); repeat for several")
    src = im.add_mutually_exclusive_group()
    src.add_argument("--log", help="log.lammps of the run (its echo of the input commands gives the physics)")
    src.add_argument("--input", help="the input script (instead of --log)")
    im.add_argument("--force", action="store_true", help="replace what --out holds")
    im.set_defaults(func=_cmd_import)

    d = sub.add_parser("demo", help="run a demo study")
    d.add_argument("name", choices=["cooling", "ring-cell", "shear-cell"],
                   help="cooling: a homogeneous cooling gas, soft-sphere and event-driven DEM, the "
                        "continuum and Haff's law side by side (PNG, CSV); ring-cell: the 2D ring shear "
                        "cell to steady state, its coarse-grained profiles in r (CSV, PNG; docs/ringcell.md); "
                        "shear-cell: split-bottom DEM cells at three heights against local and non-local "
                        "FEniCSx (shear_band.csv, fields, PNGs; docs/shearcell.md)")
    d.add_argument("--quick", action="store_true", help="short version. cooling: N = 2000 to t = 2τ, and a long event-driven run of N = 20000 to the onset "
                   "of clustering (default: N = 10⁵ for both); ring-cell: R_i = 8 d, R_o = 18 d (default 20 d, 40 d); "
                   "shear-cell: R_i, R_s, R_o = 7.5, 20, 26 d on a 45° wedge, H/R_s = 0.2, 0.3, 0.4, a few minutes (default: the "
                   "lecture's quarter cell, 6, 36, 47 d on a 90° wedge, H/R_s = 0.2, 0.35, 0.5, about 30 minutes on 2 cores); "
                   "one thread per cell")
    d.add_argument("--out", required=True, help="output folder (made if missing)")
    d.add_argument("--threads", type=int, default=1, help="threads for the force loop (default 1; the shear "
                                                           "cell: 1, its wedges run on one thread)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    d.set_defaults(func=_cmd_demo)

    c = sub.add_parser("cg", help="coarse-grain snapshots or LAMMPS dumps into continuum fields")
    c.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="run folders (all snapshots, time-averaged), .pvd/.vtu snapshots or LAMMPS dump files")
    c.add_argument("--fields", default="density,velocity,stress",
                   help="comma-separated fields (see docs/cg.md), or 'all': every field the input allows; default density,velocity,stress")
    c.add_argument("--kernel", default="gaussian", help="gaussian (cut at 3w; the default), lucy or heaviside")
    c.add_argument("--width", type=float, required=True,
                   help="kernel width w [length]: Gaussian std, Lucy/Heaviside cutoff; >= half the grid spacing")
    c.add_argument("--grid", default="", help='resolved axes, e.g. "z=0:12:49" or "x=0:20:41,z=0:12:49" '
                   'or "r=5:20:31,z=0:10:21"; the other axes are averaged (empty: box averages)')
    c.add_argument("--out", required=True, help="FILE.csv for 1D profiles (+ FILE.png), FILE.h5 for 2D/3D (+ .xdmf)")
    c.add_argument("--force", action="store_true", help="replace --out FILE if it exists (refused otherwise)")
    c.add_argument("--origin", default="0,0", help="x0,y0 of the axis of cylindrical grids (default 0,0)")
    c.add_argument("--from", dest="t_from", type=float, metavar="T",
                   help="only the snapshots at t >= T [time] (e.g. after the grains have settled)")
    c.add_argument("--to", dest="t_to", type=float, metavar="T", help="only the snapshots at t <= T [time]")
    c.add_argument("--time-width", type=float, help="time smoothing: Gaussian width τ [time] (default: time average)")
    c.add_argument("--times", help="output times start:stop:count for --time-width (default: the snapshot times)")
    c.add_argument("--contacts", help="LAMMPS dump local file with the contacts (default: NAME.contacts.EXT if present)")
    c.add_argument("--contact-columns", help="contact columns i=...,j=...,fx=...,fy=...,fz=... of --contacts")
    c.add_argument("--density", type=float, help="particle material density [mass/length³] for dumps without a mass column")
    c.add_argument("--dimension", type=int, default=3, choices=[2, 3], help="dimension of LAMMPS dumps (default 3)")
    c.add_argument("--dt", type=float, default=1.0, help="LAMMPS time step: time = timestep × dt (default 1)")
    c.set_defaults(func=_cmd_cg)

    k = sub.add_parser("calibrate", help="fit the anisotropic law (Magnanimo & Luding 2011) to element-test curves "
                                         "(a CSV from any source, or the DEM tests a CONFIG.toml lists), with "
                                         "uncertainties",
                       description="Fit B, G, A0, A_max, beta_A, s_max of the anisotropic law to element-test "
                                   "curves: either run the DEM element tests CONFIG.toml lists (in parallel "
                                   "processes, or under mpirun -np K python -m mpi4py.futures -m coupling.cli; "
                                   "docs/calibrate.md), or fit --data CURVES.csv from any source (our tests, "
                                   "MercuryDPM, YADE, LAMMPS, the laboratory; no DEM is run). Writes params.toml "
                                   "(each key with <key>_std, usable, warnings), report.md and PNGs. "
                                   "docs/constitutive.md")
    k.add_argument("config", nargs="?", metavar="CONFIG.toml",
                   help="the element tests to run and fit ([calibrate], [defaults], [[tests]]: docs/calibrate.md)")
    k.add_argument("--data", metavar="CURVES.csv",
                   help="instead of CONFIG: curves with the columns mode, step, eps_v, gamma, p, tau (modes 0-4, "
                        "compression positive, the box's eigen-system; from any DEM code or experiment; "
                        "docs/constitutive.md)")
    k.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (made if missing): params.toml, report.md, PNGs (with CONFIG also "
                        "CURVES.csv, config.toml, tests/<label>/); refused if not empty, unless --force")
    k.add_argument("--dim", type=int, choices=[2, 3], help="--data: 2 (default: p = (σ1+σ2)/2) or 3 (axisymmetric)")
    k.add_argument("--leave-out", metavar="MODE",
                   help="--data: the mode (or a curve's label) left out of a second fit and predicted by it "
                        "(default: the highest mode in the data; none: no second fit)")
    k.add_argument("--substeps", type=int, metavar="N",
                   help="--data: model increments per CSV row (default 1; more for coarse curves: report.md "
                        "estimates the increments' error)")
    k.add_argument("--moduli", choices=["auto", "constant", "power"],
                   help="--data: B, G constant, or B (p/p_ref)^n_B, G (p/p_ref)^n_G with n_B, n_G fitted "
                        "(default auto: fitted when the curves' mean pressures are more than 1.5x apart)")
    k.add_argument("--p-ref", type=float, metavar="P",
                   help="--data: the power laws' reference pressure (default: the median of the curves' "
                        "mean p, two significant digits)")
    k.add_argument("--executor", choices=["auto", "process", "mpi", "serial"], default="auto",
                   help="CONFIG: where the tests run: process (a pool on this machine), mpi (mpi4py.futures' "
                        "workers), serial (this process); auto (default): mpi under python -m mpi4py.futures, "
                        "else process")
    k.add_argument("--workers", type=int, metavar="N",
                   help="CONFIG: processes for the tests (default: the config's workers, else min(tests, cores))")
    k.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    k.add_argument("--resume", action="store_true",
                   help="CONFIG: continue the run in --out (stopped, or made with another config): each test that "
                        "finished there as the same test is taken from its folder, the others run, then the fit")
    k.set_defaults(func=_cmd_calibrate)
    return ap


_OURS = ("grainbridge", "dem", "coupling", "continuum")


class _Plain(logging.Formatter):
    """The message alone; warnings and errors say which they are."""

    def format(self, record):
        msg = record.getMessage()
        return msg if record.levelno < logging.WARNING else f"{record.levelname.lower()}: {msg}"


def _ours(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.WARNING or record.name.split(".")[0] in _OURS


def _log_to_stderr() -> None:
    """Our packages' log messages (INFO and up) and everyone's warnings on stderr, plain; not the
    libraries' INFO chatter (FFCx's C builds log every compiler command line through distutils)."""
    root = logging.getLogger()
    if not any(getattr(h, "_grainbridge", False) for h in root.handlers):
        h = logging.StreamHandler()
        h.setFormatter(_Plain())
        h.addFilter(_ours)
        h._grainbridge = True
        root.addHandler(h)
    root.setLevel(logging.INFO)


def main(argv=None) -> int:
    _log_to_stderr()
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    for arg in argv:
        # argparse (3.11) drops a value "--" given as --opt=-- and hands the option an empty list
        opt, eq, value = arg.partition("=")
        if opt.startswith("--") and eq and value == "--":
            ap.error(f"argument {opt}: expected a value, found '--'")
    a = ap.parse_args(argv)
    from dem import RunInterrupted, SceneError, SimulationError
    if getattr(a, "steps", None) is not None and a.steps < 0:
        print(f"error: --steps = {a.steps}: allowed an integer >= 0", file=sys.stderr)
        return 2
    if getattr(a, "snapshots_every", None) is not None and a.snapshots_every < 0:
        print(f"error: --snapshots-every = {a.snapshots_every}: allowed an integer >= 0 (0: no snapshots)", file=sys.stderr)
        return 2
    if getattr(a, "threads", 1) < 1:
        print(f"error: --threads = {a.threads}: allowed an integer >= 1", file=sys.stderr)
        return 2
    if getattr(a, "threads", 1) > _cores():
        print(f"warning: --threads = {a.threads} is more than the {_cores()} cores this process may use: "
              f"the threads share cores (slower; the results are the same)", file=sys.stderr)
    try:
        return a.func(a)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except RunInterrupted as exc:
        print(f"stopped: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except RuntimeError as exc:      # a solver that did not converge, a worker that died: no traceback
        print(f"error: the run could not go on: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:        # Ctrl-C outside a run's own handler (set-up, a fit): one line, no traceback
        print("stopped: SIGINT (Ctrl-C)", file=sys.stderr)
        return 128 + 2


if __name__ == "__main__":
    sys.exit(main())
