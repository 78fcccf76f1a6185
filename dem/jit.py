"""The JIT configuration of every grainbridge kernel, dem's and coupling's, defined once (cf.
PySDM's backends/impl_numba/conf.py).

fastmath is restricted to flags that never change a finite result between two compiled copies of
the same code ('nnan', 'ninf', 'nsz'): no reassociation, no FMA contraction and no reciprocal
rewrites, so a run split into chunks, resumed from a checkpoint, or run on another number of
threads gives the same bits. 'arcp' was in this set until it was caught breaking that: it lets
LLVM turn a/b into a·(1/b) where it sees fit, and it saw fit differently in the serial step loop
and in the threaded one, so the settle scene on 1 and on 2 threads parted at step 530 (the first
frictional contact with the floor) and ended in different piles (tests/test_run.py now checks
this scene). The kernels that want a reciprocal write it out.

Numba's on-disk cache checks only the timestamp of a function's own file, not of the functions it
calls from other files (the contact laws and wall kinds inline theirs into the step loops);
:func:`guard_cache` clears a kernel package's cache whenever any of the sources its kernels are
compiled from changed, so a stale compiled kernel can never run.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterable

import numba

FASTMATH = {"nnan", "ninf", "nsz"}
#: serial kernels: cached on disk, no bounds checks
JIT = dict(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy", boundscheck=False)
#: parallel kernels (prange); compiled only when a run asks for more than one thread
JIT_PARALLEL = dict(JIT, parallel=True)
#: small helpers called from kernels (LLVM inlines them; Numba-IR inlining compiled far slower)
INLINE = dict(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
#: functions inlined at the Numba IR level: with friction the contact force is too large for
#: LLVM to inline, and a call per pair passing a dozen arrays cost 10× the force itself
FORCE_INLINE = dict(INLINE, inline="always")

njit = numba.njit
prange = numba.prange

#: GNU OpenMP spins this many times at a barrier before it sleeps (its default, 300000, is
#: milliseconds): on a machine shared with other processes a spinning thread held its core for
#: whole time slices while the thread it waited for sat preempted. Measured (cooling N = 20000,
#: 2 threads, one competing CPU-bound process, when the step opened 2 regions per step): 1000 steps
#: 3.0–5.2 s with the default, 0.33 s with 1000; on an idle machine the same (0.44 s). The step now
#: meets OpenMP's barriers only at the list rebuilds (the steps in between wait at
#: :func:`dem._kernels.sync.barrier`, which spins briefly and then yields).
GOMP_SPINCOUNT = "1000"


def prefer_short_spin():
    """Before the first threaded kernel of a process: GOMP_SPINCOUNT (if the user has not set it;
    no effect once libgomp is loaded). Called only when more than one thread is asked for, so a
    serial process and the programs it starts keep their environment."""
    os.environ.setdefault("GOMP_SPINCOUNT", GOMP_SPINCOUNT)


def guard_cache(cache_folder: Path, sources: Iterable[Path]) -> None:
    """Drop the Numba cache files of the kernels defined in ``cache_folder`` (its ``__pycache__``,
    and under ``NUMBA_CACHE_DIR`` the folder Numba names after it) unless ``sources`` — every file
    whose code those kernels compile — are byte for byte what they were when the cache was
    written."""
    given = Path(cache_folder)
    cache_folder = given.resolve()
    digest = hashlib.sha256()
    for src in sorted({Path(s).resolve() for s in sources}):
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    stamp_value = digest.hexdigest()
    cache_dirs = [cache_folder / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        # Numba's user-provided cache locator files a source folder's kernels under
        # <folder name>_<sha1 of the folder's absolute path> (as imported, or with links resolved)
        for folder in {os.path.abspath(str(given)), str(cache_folder)}:
            sub = os.path.basename(folder) + "_" + hashlib.sha1(folder.encode()).hexdigest()
            cache_dirs.append(Path(os.environ["NUMBA_CACHE_DIR"]) / sub)
    for d in cache_dirs:
        stamp = d / "grainbridge-kernels.sha256"
        try:
            if stamp.exists() and stamp.read_text() == stamp_value:
                continue
            d.mkdir(parents=True, exist_ok=True)
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
            stamp.write_text(stamp_value)
        except OSError:
            pass  # read-only install: Numba then compiles in memory
