"""Private Numba kernels: plain functions of arrays, no defaults, no I/O.

The public API (dem.simulation, dem.neighbors) validates input and orchestrates; nothing outside
``dem`` should import from here. JIT flags are defined once, in :mod:`dem.jit`.
"""
from pathlib import Path as _Path

from ..jit import guard_cache as _guard_cache

_HERE = _Path(__file__).resolve().parent
#: every source the cached step kernels here compile: a change to any drops their cache
KERNEL_SOURCES = sorted(_HERE.glob("*.py")) + [_HERE.parent / "jit.py"]
_guard_cache(_HERE, KERNEL_SOURCES)
