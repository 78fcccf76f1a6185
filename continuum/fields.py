"""Finite-element fields as numpy: the public API for code outside ``continuum`` (coupling, demos).

Meshes, the scalar spaces P1 (continuous piecewise linear, nodes at the vertices) and DG0
(cellwise constant, nodes at the cell midpoints), Functions written from and read into numpy
arrays, parallel-safe point evaluation and integrals — without importing dolfinx, UFL or PETSc.
Every dolfinx call behind these functions is in the compat layer :mod:`continuum._fem` (one
branch per dolfinx version, 0.5.2 … 0.10).

Values and coordinates are per *local node* in the order of :func:`dof_coordinates` (owned nodes
first, then ghosts under MPI); a vector space carries ``block_size(V)`` values per node.

    from continuum import fields
    m = fields.create_mesh([0.0], [10.0], [64])          # a 1D mesh of [0, 10], 64 cells
    V = fields.scalar_space(m, "P1")
    z = fields.dof_coordinates(V)[:, 0]
    f = fields.function(V, np.sin(z), name="f")          # a P1 Function with these nodal values
    fields.eval_at_points(f, [[2.5], [7.0]])             # values at points (NaN outside the mesh)
    fields.integrate(f * f, m, region={0: (2.0, 8.0)})   # ∫ f² dx over 2 ≤ x ≤ 8
"""
from __future__ import annotations

from typing import Mapping, Optional

import numpy as np

from continuum import _fem
from continuum._fem import evaluate as _ev

__all__ = ["create_mesh", "scalar_space", "function", "constant", "dof_coordinates", "set_values", "values",
           "owned_values", "block_size", "num_owned_nodes", "geometric_dimension", "space_of", "mesh_of",
           "same_space",
           "is_function", "eval_at_points", "gather", "integrate", "region_indicator", "DOLFINX_VERSION"]

#: (major, minor) of the installed dolfinx
DOLFINX_VERSION = _fem.DOLFINX_VERSION


def create_mesh(lower, upper, n, comm=None, cell=None):
    """The box [lower, upper] [length] with n cells per axis (len(n) = dimension 1, 2 or 3):
    intervals, triangles (2D) or tetrahedra (3D) unless ``cell`` = "quadrilateral" / "hexahedron".
    ``comm``: the MPI communicator (default COMM_WORLD)."""
    return _fem.create_mesh(comm, lower, upper, n, cell=cell)


def scalar_space(mesh, kind: str = "P1"):
    """The scalar space ``"P1"`` (continuous piecewise linear) or ``"DG0"`` (cellwise constant)."""
    return _ev.scalar_space(mesh, kind)


def function(V, values=None, name: Optional[str] = None):
    """A Function on V: zero, or ``values`` at the nodes of :func:`dof_coordinates` (an array of
    all local nodes × block size, or a number for all), named ``name``."""
    f = _fem.function(V, name)
    if values is not None:
        if np.isscalar(values):
            values = np.full(_ev.local_values(f).size, float(values))
        _ev.set_values(f, values)
    return f


def constant(mesh, value):
    """A Constant on the mesh (a number or an array of numbers), to change later through
    ``.value`` without recompiling the forms it appears in."""
    return _fem.constant(mesh, value)


def dof_coordinates(V) -> np.ndarray:
    """Coordinates (n_local_nodes, 3) [length] of the nodes of V on this rank (owned, then ghosts)."""
    return _ev.dof_coordinates(V)


def set_values(f, values) -> None:
    """Write the values at all local nodes (:func:`dof_coordinates` order) into f; ghosts updated."""
    _ev.set_values(f, values)


def values(f) -> np.ndarray:
    """A copy of f's values at all local nodes (owned and ghost) × block size."""
    return _ev.local_values(f)


def owned_values(f) -> np.ndarray:
    """A copy of f's values at the nodes this rank owns × block size (no node twice over ranks)."""
    V = _ev.space_of(f)
    return values(f)[: _ev.num_owned_nodes(V) * _ev.block_size(V)]


def block_size(V) -> int:
    """Values per node (1 for a scalar space)."""
    return _ev.block_size(V)


def num_owned_nodes(V) -> int:
    """Nodes of V this rank owns (the first ones of :func:`dof_coordinates`)."""
    return _ev.num_owned_nodes(V)


def geometric_dimension(mesh) -> int:
    """Coordinates per point of the mesh (1, 2 or 3)."""
    return _ev.geometric_dimension(mesh)


def space_of(f):
    """The function space of a Function."""
    return _ev.space_of(f)


def mesh_of(obj):
    """The mesh of a Function or a function space."""
    return _ev.mesh_of(obj)


def same_space(a, b) -> bool:
    """True when the Functions a and b live on the same function space."""
    return _ev.same_space(a, b)


def is_function(obj) -> bool:
    """True for a Function (nodal values), False for other expressions (a UFL expression of
    Functions, a number)."""
    return _ev.is_function(obj)


def eval_at_points(f, points, comm=None, replicated: bool = False) -> np.ndarray:
    """Values (P, value_size) of the Function f at this rank's P points ((P, gdim) or (P, 3) mesh
    coordinates [length]); NaN outside the mesh. Collective over ``comm`` (default the mesh's);
    ``replicated=True``: every rank passes the same points (docs/exchange.md, point evaluation)."""
    return _ev.eval_at_points(f, points, comm=comm, replicated=replicated)


def gather(f, component=None):
    """(coordinates [n, 3], values [n] or [n, block size]) of the owned nodes of a Function on a
    collapsed or plain space, gathered on rank 0 (``(None, None)`` on the other ranks);
    ``component``: one column of a vector Function."""
    return _fem.gather_dofs(f, component=component)


def region_indicator(mesh, region: Optional[Mapping[int, tuple]]):
    """χ = 1 inside the box ``region`` = {mesh coordinate index: (lo, hi)} and 0 outside (an
    expression to multiply an integrand with); 1.0 for no region."""
    return _ev.box_indicator(mesh, region) if region else 1.0


def integrate(expr, mesh, region: Optional[Mapping[int, tuple]] = None) -> float:
    """∫_Ω' expr dx, summed over all ranks: Ω' the whole mesh or the box ``region`` (see
    :func:`region_indicator`); ``expr`` a Function or an expression of Functions (``f * g``,
    ``(f - g) ** 2``)."""
    return _ev.integrate(region_indicator(mesh, region) * expr, mesh)
