"""grainbridge's continuum side. Never imports ``dem``; this top level imports nothing heavy.

* ``continuum.solver`` — the solver layer every continuum physics shares (domain and faces,
  boundary conditions, SNES, BE/BDF2 with adaptive steps, pseudo-transient and parameter
  continuation); a physics is a residual on it (docs/continuum.md);
* ``continuum.fields`` — the public FE API for code outside ``continuum`` (meshes, spaces,
  Functions as numpy, point evaluation, integrals);
* ``continuum.kinetic`` — kinetic theory: closures as pure functions of (ν, T, e, d) and closure
  sets by paper, the homogeneous reduction, and the (ν, u, T) balance as a physics on the layer;
* ``continuum._fem`` — private: the only place with dolfinx calls (0.5.2 … 0.10).

``continuum.kinetic.closures`` and ``continuum.kinetic.haff`` need no FEniCSx; the solver layer,
``fields`` and the balance do.
"""
