"""grainbridge's continuum side. Never imports ``dem``.

``continuum.kinetic`` holds kinetic-theory closures as pure functions of (ν, T, r, d); the FEniCSx
solvers build on them.
"""
