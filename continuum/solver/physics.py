"""What a physics gives the solver layer: its unknowns, its residual, its boundary conditions.

A physics is a subclass of :class:`Physics` (docs/continuum.md, "How a physics plugs in"):

* :attr:`Physics.fields` — the unknowns, a sequence of :class:`Field` (name, Lagrange degree,
  scalar or vector with n components);
* :meth:`Physics.residual` — the weak form F(w; v) = 0 of one time step (UFL), written with the
  problem's unknowns, previous states, time derivatives, scaled test functions and measures;
* optionally :meth:`Physics.jacobian` (default: UFL's exact derivative dF/dw),
  :meth:`Physics.dirichlet` (strong conditions as :class:`Dirichlet`; weak boundary terms go into
  the residual through ``problem.ds_on(face)``), :meth:`Physics.validate` (checks against the
  domain before anything is built), :meth:`Physics.row_scales` (magnitudes of the balances, so
  that SNES tolerances are relative), :meth:`Physics.check_state` (the physical range of a
  solution) and :meth:`Physics.error_scales` (the magnitudes the adaptive step compares errors
  with).

The layer (:class:`continuum.solver.Problem`) builds the spaces, the face markers, the boundary
conditions, the periodic identification, the SNES solver, and runs the time stepping (backward
Euler, BDF2, adaptive), pseudo-transient continuation and parameter continuation.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

from continuum.solver.domain import FACES


class OutOfRange(ValueError):
    """A state outside the physical range of a physics. ``fatal=False``: a time step that went
    too far (the adaptive step retries smaller); ``fatal=True``: a limit of the model itself
    (e.g. random close packing of a granular gas): the run stops at the last accepted state."""

    def __init__(self, message, fatal=False):
        super().__init__(message)
        self.fatal = bool(fatal)


@dataclass(frozen=True)
class Field:
    """One unknown: ``name``, continuous Lagrange ``degree`` ≥ 1, ``components`` = 0 for a scalar,
    n ≥ 1 for a vector of n components (n may exceed the mesh dimension: the extra components
    vary along the mesh axes only)."""

    name: str
    degree: int = 1
    components: int = 0

    def __post_init__(self):
        if not (isinstance(self.degree, int) and self.degree >= 1):
            raise ValueError(f"field {self.name!r}: degree = {self.degree!r}, allowed an integer ≥ 1")
        if not (isinstance(self.components, int) and 0 <= self.components <= 3):
            raise ValueError(f"field {self.name!r}: components = {self.components!r}, allowed 0 "
                             "(scalar) or 1, 2, 3 (vector)")


@dataclass(frozen=True)
class Dirichlet:
    """A given value of ``field`` on ``face`` (a face name of :data:`FACES` or ``"all"``): a
    number, a tuple (all components of a vector field), or a callable ``(x, t) -> UFL expression``
    of the SpatialCoordinate and the time Constant (re-evaluated every step). ``component``: only
    that component of a vector field."""

    field: str
    face: str
    value: object
    component: Optional[int] = None

    def __post_init__(self):
        if self.face not in FACES and self.face != "all":
            raise ValueError(f"Dirichlet face = {self.face!r}: allowed {sorted(FACES)} or 'all'")
        if self.component is not None and not (isinstance(self.component, int) and 0 <= self.component < 3):
            raise ValueError(f"Dirichlet component = {self.component!r}: allowed None, 0, 1 or 2")


class Physics:
    """Base class of a physics on the solver layer (see the module docstring). Subclasses set
    :attr:`fields` and implement :meth:`residual`; everything else has a default."""

    #: the unknowns, in the order of the mixed space
    fields: Sequence[Field] = ()
    #: a short name (PETSc prefixes, messages)
    name: str = "physics"

    def validate(self, domain) -> None:
        """Refuse what does not fit the domain (faces it lacks, periodic faces with a condition,
        vector sizes below the mesh dimension) before anything is built."""

    def setup(self, problem) -> None:
        """Create what the residual needs beyond the layer's objects (dolfinx Constants of
        material parameters, ...); called once, before :meth:`dirichlet` and :meth:`residual`."""

    def dirichlet(self, problem) -> Sequence[Dirichlet]:
        """The strong boundary conditions (default: none: every face natural)."""
        return ()

    def residual(self, problem):
        """The weak residual F(w; v) of one time step, a UFL form (see :class:`continuum.solver.Problem`
        for what the problem offers: ``unknowns()``, ``previous(k)``, ``time_derivatives()``,
        ``tests()``, ``x``, ``t``, ``dx``, ``ds_on(face)``, ``facet_normal``)."""
        raise NotImplementedError(f"{type(self).__name__}.residual: a physics must define its residual")

    def jacobian(self, problem):
        """dF/dw as a UFL form, or None for UFL's exact derivative of :meth:`residual`."""
        return None

    def quadrature_degree(self, fields) -> int:
        """Default quadrature degree: 2 k_max + 2 (k_max the highest field degree)."""
        return 2 * max(f.degree for f in fields) + 2

    def row_scales(self, problem) -> Optional[Sequence[float]]:
        """Values of the row scales of the balances (one per field, multiplying its test
        function), set before each solve; None keeps them (initially 1)."""
        return None

    def check_state(self, problem, where: str) -> None:
        """Raise :class:`OutOfRange` when the current state has left the physical range."""

    def error_scales(self, problem, gmax) -> Sequence[float]:
        """Magnitudes the local error of each field is measured against, from ``gmax(name)`` =
        max |y| of the field over all ranks (default: that maximum, at least 1e-300)."""
        return [max(gmax(f.name), 1e-300) for f in self.fields]
