"""The continuum solver layer: what every continuum physics shares (docs/continuum.md).

* :class:`Domain` — a box mesh with named faces ``"x-" … "z+"`` and periodic axes;
* :class:`Physics`, :class:`Field`, :class:`Dirichlet` — what a physics supplies: its unknowns,
  its weak residual (and Jacobian, if not UFL's derivative), its strong boundary conditions, its
  row scales, range checks and error scales;
* :class:`Problem` — a physics on a domain: spaces, facet measures, boundary conditions,
  periodic identification, PETSc SNES, backward Euler / BDF2 with fixed or adaptive steps,
  pseudo-transient continuation to steady states and parameter continuation;
* :mod:`continuum.solver.stepping` — the time-stepping arithmetic (no dolfinx).

A new physics is one subclass of :class:`Physics` (kinetic theory: :class:`continuum.kinetic.
balance.KineticTheory`). This package imports dolfinx through :mod:`continuum._fem` only.
"""
from continuum.solver.domain import FACE_TAGS, FACES, Domain
from continuum.solver.physics import Dirichlet, Field, OutOfRange, Physics
from continuum.solver.problem import Problem
from continuum.solver.stepping import SCHEMES, RunLog, StepFailed

__all__ = ["Domain", "FACES", "FACE_TAGS", "Physics", "Field", "Dirichlet", "OutOfRange", "Problem",
           "SCHEMES", "RunLog", "StepFailed"]
