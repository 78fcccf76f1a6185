"""Private Numba kernels: plain functions of arrays, no defaults, no I/O.

The public API (dem.simulation, dem.neighbors) validates input and orchestrates; nothing outside
``dem`` should import from here. JIT flags are defined once, in :mod:`dem.jit`.
"""
from pathlib import Path as _Path

from ..jit import guard_cache as _guard_cache

_HERE = _Path(__file__).parent
_DEM = _HERE.parent
#: every source the cached step kernels here compile — theirs, the JIT configuration, and the
#: contact laws' and wall kinds' own njit functions, which they inline: a change to any drops
#: their cache
KERNEL_SOURCES = (sorted(_HERE.glob("*.py")) + [_DEM / "jit.py"] + sorted((_DEM / "laws").glob("*.py"))
                  + sorted((_DEM / "walls").glob("*.py")))
_guard_cache(_HERE, KERNEL_SOURCES)
