"""Private Numba kernels: plain functions of arrays, no defaults, no I/O.

The public API (dem.simulation, dem.neighbors) validates input and orchestrates; nothing outside
``dem`` should import from here. JIT flags are defined once in :mod:`dem._kernels._config`.
"""
