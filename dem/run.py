"""One run loop for both engines: chunks, the output schedule, the run folder, progress, signals,
checkpoints and resuming.

An engine (:class:`dem.Simulation`, :class:`dem.event.EventSimulation`) supplies how it advances,
what a series row and a snapshot hold, and its checkpoint state; :func:`run` does the rest. The
loop, in the order it runs (every output is due on the engine's own counter: steps for the
soft-sphere engine, events for the event-driven one; series rows of the event engine on time)::

    the run folder: scene.toml (and the particle file) on a fresh run
    the row of the start, if due; a snapshot of the start, if due
    while not finished:
        n = min(chunk, steps or events to the next output or the end)
        advance n (the event engine also stops at the next row's time)
        chunk adapts so that one takes about 0.5 s (signals and progress stay responsive)
        a series row, if due; a snapshot, if due; a checkpoint, if due; series.csv every 2 s
        progress(count, total)
        on SIGINT/SIGTERM: a checkpoint, then RunInterrupted saying how to continue
    the last row (an events cap ends off the schedule); a checkpoint

What an engine provides (its ``_loop_*`` methods and attributes):

=============================  ==========================================================================
``series``, ``SERIES_COLUMNS``  the rows so far (lists per column), the columns in order;
``INTEGER_COLUMNS``            those holding integers
``step_count``, ``time``       its counter (steps or events) and its clock; ``COUNTER`` its name
``_loop_begin(total)``         validates ``total`` (before anything is written), returns it resolved
``_loop_first_row()``          records the start's row if it is due
``_loop_finished()``           whether the run is complete
``_loop_limit()``              counter value at which the next chunk must stop (next row, end)
``_loop_advance(n)``           advance at most n; True when it stopped at a series row's time (the
                               event engine's rows are on time), False after n
``_loop_after(at_time)``       records the row that is due after a chunk
``_loop_end()``                what the end of a run adds (the event engine: an off-schedule row)
``_resume_rows(series)``       which rows of a run folder's series.csv a resumed run keeps
``CHUNK``                      (first, smallest, largest) chunk
``snapshot_arrays()``          (wrapped positions, point data, contact lines or None, cell data)
``checkpoint_arrays()``        (arrays, attributes) from which it continues bit for bit
=============================  ==========================================================================
"""
from __future__ import annotations

import os
import shutil
import signal
import threading
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from . import io as dio
from .scene import load_scene

CHECKPOINT_NAME = "checkpoint.h5"
#: the files that make a folder a run folder (one of them is enough)
RUN_FILES = ("scene.toml", "series.csv", CHECKPOINT_NAME, "particles.pvd")
#: seconds between two writes of series.csv during a run
FLUSH_EVERY = 2.0
#: the chunk size aims at this many seconds
CHUNK_SECONDS = 0.5


class RunInterrupted(RuntimeError):
    """SIGINT/SIGTERM arrived; a checkpoint was written before stopping. ``signum`` is the
    signal's number (a command exits with 128 + signum, as a shell reports a process it stopped)."""

    def __init__(self, message: str, signum: int = int(signal.SIGINT)):
        super().__init__(message)
        self.signum = int(signum)


def install_interrupt_flag(engine) -> Optional[Callable[[], None]]:
    """Make SIGINT/SIGTERM set ``engine._interrupt`` (the signal's name) instead of stopping the
    process, so that the run loop can write a checkpoint first. Returns the function that puts
    the previous handlers back (None outside the main thread, where signals cannot be caught)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    old = {}

    def handler(signum, frame):
        engine._interrupt = signal.Signals(signum).name

    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)

    def restore():
        for sig, h in old.items():
            signal.signal(sig, h)

    return restore


def stop_if_interrupted(engine, writer, where: str) -> None:
    """After a chunk: if a signal arrived (``engine._interrupt``), write the checkpoint and raise
    :class:`RunInterrupted` saying where the run stopped and how to continue it."""
    if getattr(engine, "_interrupt", None) is None:
        return
    if writer is not None:
        writer.checkpoint()
    raise RunInterrupted(
        f"{engine._interrupt} at {where} (t = {engine.time:g}); checkpoint written to "
        f"{writer.dir / CHECKPOINT_NAME if writer else '(none)'}; continue with "
        f"`grainbridge run --resume {writer.dir if writer else 'DIR'}`", signal.Signals[engine._interrupt])


class RunWriter:
    """Writes an engine's run folder, every file atomically: ``scene.toml`` (the resolved scene)
    and the particle file, ``series.csv``, VTK snapshots under ``snapshots/`` with their series
    ``particles.pvd`` (ParaView), and ``checkpoint.h5``."""

    def __init__(self, out: Path, engine):
        self.dir = Path(out)
        self.engine = engine
        self.dir.mkdir(parents=True, exist_ok=True)
        _remove_stale_temporaries(self.dir)
        self._pvd = self.dir / "particles.pvd"
        self._snapshots: list[tuple[float, str, int]] = []
        if self._pvd.exists():
            self._snapshots = [(t, name, _snapshot_step(name)) for t, name in dio.read_pvd(self._pvd)]

    def start(self):
        """A fresh run: the folder's earlier run, if any, goes (its checkpoint, which a resume
        would otherwise continue under the new scene, and its snapshots and their index), then
        the resolved scene and its particle file are written."""
        import tomli_w
        for _, name, step in self._snapshots:
            if step >= 0 and Path(name).parent == Path("snapshots"):   # only files this writer names
                (self.dir / name).unlink(missing_ok=True)
        self._snapshots = []
        for name in RUN_FILES:                                 # scene.toml is written again below
            if name != "scene.toml":
                (self.dir / name).unlink(missing_ok=True)
        sc = self.engine.scene
        pfile = sc.particles_spec.get("file") if sc.particles_spec else None
        if pfile:
            shutil.copyfile(pfile, self.dir / "particles.csv.tmp")
            os.replace(self.dir / "particles.csv.tmp", self.dir / "particles.csv")
            d = sc.to_dict(particle_file="particles.csv")
        else:
            d = sc.to_dict()
        # the method this run uses (Simulation(neighbor_method=...) may override the scene's): a
        # resumed run then sorts its particles in the same order, so it continues bit for bit
        plan = getattr(self.engine, "neighbor_plan", None)     # the event engine has none
        if plan is not None:
            d["run"]["neighbor_method"] = plan.requested
        dio.atomic_write_text(self.dir / "scene.toml",
                              "# resolved scene written by grainbridge (every default filled in)\n"
                              + tomli_w.dumps(d))

    def has_snapshot(self, step: int) -> bool:
        return any(s == step for _, _, s in self._snapshots)

    def write_series(self):
        s = self.engine.series
        cols = self.engine.SERIES_COLUMNS
        dio.write_series_csv(self.dir / "series.csv", cols, list(zip(*[s[c] for c in cols])))

    def snapshot(self):
        eng = self.engine
        (self.dir / "snapshots").mkdir(exist_ok=True)
        name = f"snapshots/particles_{eng.step_count:09d}.vtu"
        points, point_data, lines, cell_data = eng.snapshot_arrays()
        dio.write_vtu(self.dir / name, points, point_data, lines=lines, cell_data=cell_data)
        self._snapshots = [e for e in self._snapshots if e[2] != eng.step_count]
        self._snapshots.append((eng.time, name, eng.step_count))
        dio.write_pvd(self._pvd, [(t, nm) for t, nm, _ in self._snapshots])

    def checkpoint(self):
        arrays, attrs = self.engine.checkpoint_arrays()
        self.write_series()
        dio.write_checkpoint(self.dir / CHECKPOINT_NAME, arrays, attrs)


def _remove_stale_temporaries(folder: Path) -> None:
    """Remove the temporary files (``.NAME.<random>.tmp``, :mod:`dem.io.atomic`) of the files a run
    writes that a process killed mid-write (SIGKILL, power loss) left behind; the files they were
    to replace are complete (the old version)."""
    names = [*RUN_FILES, "particles.csv"]
    for tmp in [*folder.glob(".*.tmp"), *(folder / "snapshots").glob(".particles_*.vtu.*.tmp")]:
        base = tmp.name[1:].rsplit(".", 2)[0]
        if tmp.parent == folder and base not in names:
            continue
        tmp.unlink(missing_ok=True)


def _snapshot_step(name: str) -> int:
    """The counter a snapshot was written at, from its file name (particles_000001234.vtu)."""
    stem = Path(name).stem
    tail = stem.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else -1


def run(engine, total: Optional[int], out=None, progress: Optional[Callable] = None,
        handle_signals: bool = True):
    """Run ``engine`` until its run is complete (``total``: the counter to reach, None for the
    engine's own end): the loop of the module docstring. Returns the engine."""
    total = engine._loop_begin(total)
    o = engine.scene.output
    writer = RunWriter(Path(out), engine) if out is not None else None
    if writer is not None and engine.step_count == 0 and not engine.series["step"]:
        writer.start()
    engine._loop_first_row()
    if writer is not None and o.snapshots_every and engine.step_count % o.snapshots_every == 0 \
            and not writer.has_snapshot(engine.step_count):
        writer.snapshot()
    restore = install_interrupt_flag(engine) if (handle_signals and writer is not None) else None
    try:
        chunk, smallest, largest = engine.CHUNK
        last_flush = time.monotonic()
        while not engine._loop_finished():
            s = engine.step_count
            nxt = [s + chunk, engine._loop_limit()]
            if o.snapshots_every:
                nxt.append((s // o.snapshots_every + 1) * o.snapshots_every)
            if o.checkpoint_every:
                nxt.append((s // o.checkpoint_every + 1) * o.checkpoint_every)
            n = min(nxt) - s
            t0 = time.perf_counter()
            at_time = engine._loop_advance(n)
            el = time.perf_counter() - t0
            done = engine.step_count - s
            if not at_time:
                chunk = max(smallest, min(largest, int(chunk * 2 if el < 0.5 * CHUNK_SECONDS else
                                                       max(1, done * CHUNK_SECONDS / max(el, 1e-9)))))
            engine._loop_after(at_time)
            st = engine.step_count
            if writer is not None:
                if o.snapshots_every and st % o.snapshots_every == 0 and not writer.has_snapshot(st):
                    writer.snapshot()
                if o.checkpoint_every and st % o.checkpoint_every == 0 and done:
                    writer.checkpoint()
                if time.monotonic() - last_flush > FLUSH_EVERY:
                    writer.write_series()
                    last_flush = time.monotonic()
            if progress is not None:
                progress(st, total)
            stop_if_interrupted(engine, writer, f"{engine.COUNTER} {st}")
        engine._loop_end()
        if writer is not None:
            writer.checkpoint()
    except BaseException:
        if writer is not None and not isinstance(getattr(engine, "_interrupt", None), str):
            try:
                writer.write_series()        # what was computed is kept (the checkpoint stays the last one)
            except Exception:
                pass
        raise
    finally:
        if restore is not None:
            restore()
    return engine


def run_folder_scene(run_dir) -> Path:
    """The resolved scene.toml of the run folder ``run_dir``, once it is checked to be one that can
    be resumed (a folder holding scene.toml and checkpoint.h5); FileNotFoundError otherwise."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist" if not run_dir.exists()
                                else f"{run_dir} is a file, not a run folder")
    missing = [name for name in ("scene.toml", CHECKPOINT_NAME) if not (run_dir / name).is_file()]
    if len(missing) == 2:
        raise FileNotFoundError(f"{run_dir} is not a run folder (it holds no scene.toml and no "
                                f"{CHECKPOINT_NAME}); give the --out folder of an earlier run")
    if missing == [CHECKPOINT_NAME] and (run_dir / "lammps").is_dir():
        raise FileNotFoundError(f"{run_dir} is a run on LAMMPS (grainbridge run --on lammps), which writes no "
                                f"checkpoint: it cannot be resumed; run it again with --force")
    if missing:
        raise FileNotFoundError(f"{run_dir / missing[0]} not found: nothing to resume in {run_dir}")
    return run_dir / "scene.toml"


def resume(cls, run_dir, threads: int = 1, **kwargs):
    """An engine of class ``cls`` continuing the run in ``run_dir``: its resolved scene.toml, its
    checkpoint and the series rows written up to the checkpoint (``cls._resume_rows`` picks
    them)."""
    run_dir = Path(run_dir)
    scene = load_scene(run_folder_scene(run_dir))
    arrays, attrs = dio.read_checkpoint(run_dir / CHECKPOINT_NAME)
    engine = cls(scene, threads=threads, _state=dict(arrays=arrays, attrs=attrs), **kwargs)
    sp = run_dir / "series.csv"
    if sp.exists():
        old = dio.read_series_csv(sp)
        keep = engine._resume_rows(old)
        for c in engine.SERIES_COLUMNS:
            vals = np.asarray(old[c])[keep]
            engine.series[c] = ([int(v) for v in vals] if c in engine.INTEGER_COLUMNS
                                else [float(v) for v in vals])
    return engine
