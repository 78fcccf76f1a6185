"""JIT flags, defined once for every kernel (cf. PySDM's backends/impl_numba/conf.py).

fastmath is restricted to flags that never change a result between two code paths ('nnan',
'ninf', 'nsz', 'arcp'): no reassociation or FMA contraction, so a run split into chunks, resumed
from a checkpoint, or run on another number of threads gives the same bits.

Numba's on-disk cache checks only the timestamp of a function's own file, not of the kernels it
calls from other files; :func:`_drop_stale_cache` clears this package's cache whenever any kernel
source changed, so a stale compiled kernel can never run.
"""
import hashlib
import os
from pathlib import Path

import numba

FASTMATH = {"nnan", "ninf", "nsz", "arcp"}
#: serial kernels: cached on disk, no bounds checks
JIT = dict(cache=True, nogil=True, fastmath=FASTMATH, error_model="numpy", boundscheck=False)
#: parallel kernels (prange); compiled only when a run asks for more than one thread
JIT_PARALLEL = dict(JIT, parallel=True)
#: small helpers called from kernels (LLVM inlines them; Numba-IR inlining compiled far slower)
INLINE = dict(fastmath=FASTMATH, error_model="numpy", boundscheck=False)
#: the contact-force functions, inlined at the Numba IR level: with friction they are too large
#: for LLVM to inline, and a call per pair passing a dozen arrays cost 10× the force itself
FORCE_INLINE = dict(INLINE, inline="always")

njit = numba.njit
prange = numba.prange

#: GNU OpenMP spins this many times at a barrier before it sleeps (its default, 300000, is
#: milliseconds): on a machine shared with other processes a spinning thread held its core for
#: whole time slices while the thread it waited for sat preempted. Measured (cooling N = 20000,
#: 2 threads, one competing CPU-bound process, when the step opened 2 regions per step): 1000 steps
#: 3.0–5.2 s with the default, 0.33 s with 1000; on an idle machine the same (0.44 s). The step now
#: meets OpenMP's barriers only at the list rebuilds (the steps in between wait at
#: :func:`.sync.barrier`, which spins briefly and then yields).
GOMP_SPINCOUNT = "1000"


def prefer_short_spin():
    """Before the first threaded kernel of a process: GOMP_SPINCOUNT (if the user has not set it;
    no effect once libgomp is loaded). Called only when more than one thread is asked for, so a
    serial process and the programs it starts keep their environment."""
    os.environ.setdefault("GOMP_SPINCOUNT", GOMP_SPINCOUNT)


def _drop_stale_cache():
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for src in sorted(here.glob("*.py")):
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    stamp_value = digest.hexdigest()
    cache_dirs = [here / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        cache_dirs.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    for d in cache_dirs:
        stamp = d / "grainbridge-kernels.sha256"
        try:
            if stamp.exists() and stamp.read_text() == stamp_value:
                continue
            d.mkdir(parents=True, exist_ok=True)
            for f in list(d.rglob("*.nbi")) + list(d.rglob("*.nbc")):
                if d == here / "__pycache__" or "_kernels" in f.name or "dem" in str(f.parent):
                    f.unlink(missing_ok=True)
            stamp.write_text(stamp_value)
        except OSError:
            pass  # read-only install: Numba then compiles in memory


_drop_stale_cache()
