"""Version-specific dolfinx calls for a state stored at quadrature points (the FEM material of
:mod:`continuum.constitutive.fem`).

A quadrature space holds n values at each quadrature point of each cell (a blocked space of block
size n); its Functions enter UFL forms as coefficients, integrated with the same rule
(:func:`quadrature_measure`). Values are moved between such a Function and numpy arrays of shape
(cells, points, n) through the space's cell → node map, and UFL expressions of the unknowns (the
strain of a displacement) are evaluated at the same points with ``fem.Expression``:

==========================  ===================================================  ===========================================
operation                   0.5.2                                                ≥ 0.8 (0.9.0 tested)
==========================  ===================================================  ===========================================
quadrature element          ``ufl.VectorElement("Quadrature", cell, q, dim=n,    ``basix.ufl.quadrature_element(cell,
                            quad_scheme="default")``                             value_shape=(n,), scheme="default", degree=q)``
function space              ``fem.FunctionSpace(mesh, element)``                 ``fem.functionspace(mesh, element)``
cell → node map             ``dofmap.list`` (an AdjacencyList: ``.array``)       ``dofmap.list`` (a 2D array; since 0.7)
evaluate an Expression      ``Expression.eval(cells)``                           ``Expression.eval(mesh, cells)``
==========================  ===================================================  ===========================================

The reference points are ``basix.make_quadrature(cell, q)`` (the default scheme of degree q, the
same rule the quadrature element and the measure with ``quadrature_degree = q`` use, in every
version). ``Function.interpolate`` into a quadrature space is not used: dolfinx 0.5.2 refuses it
("no Basix element available"). Values are computed on all local cells, owned and ghost, so a
rank's ghost quadrature values equal their owner's without a scatter.
"""
from __future__ import annotations

import basix
import numpy as np
import ufl

import dolfinx
import dolfinx.fem

from continuum._fem import NEW_ELEMENTS, _space

EXPRESSION_EVAL_MESH = tuple(int(p) for p in dolfinx.__version__.split(".")[:2]) >= (0, 8)

__all__ = ["quadrature_space", "quadrature_points", "quadrature_measure", "QuadratureEvaluator",
           "set_quadrature_values", "quadrature_values", "local_cells"]


def _basix_cell(msh):
    """basix's cell type of the mesh (``basix.CellType.<name>``: both versions; basix 0.9 has no
    ``basix.cell.string_to_type``)."""
    return getattr(basix.CellType, msh.topology.cell_type.name)


def quadrature_points(msh, degree):
    """(points [npts, tdim], weights [npts]) of the default rule of ``degree`` on the reference cell."""
    pts, wts = basix.make_quadrature(_basix_cell(msh), int(degree))
    return np.asarray(pts, dtype=float), np.asarray(wts, dtype=float)


def quadrature_space(msh, degree, n):
    """The space of n values at each point of the default quadrature rule of ``degree``."""
    if NEW_ELEMENTS:
        import basix.ufl
        el = basix.ufl.quadrature_element(msh.basix_cell(), value_shape=(int(n),), scheme="default",
                                          degree=int(degree))
    else:
        el = ufl.VectorElement("Quadrature", msh.ufl_cell(), degree=int(degree), dim=int(n),
                               quad_scheme="default")
    return _space(msh, el)


def quadrature_measure(msh, degree):
    """The cell measure ``dx`` with the quadrature rule of the quadrature spaces of ``degree``."""
    return ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": int(degree),
                                                    "quadrature_scheme": "default"})


def local_cells(msh):
    """Indices of all local cells (owned and ghost)."""
    im = msh.topology.index_map(msh.topology.dim)
    return np.arange(im.size_local + im.num_ghosts, dtype=np.int32)


def _cell_nodes(V, ncells):
    lst = V.dofmap.list
    arr = np.asarray(lst) if isinstance(lst, np.ndarray) else np.asarray(lst.array)
    return arr.reshape(ncells, -1)


class QuadratureEvaluator:
    """A UFL expression (a vector of n components, e.g. the strain components of a displacement)
    compiled once and evaluated at the quadrature points of ``degree`` in every local cell:
    ``evaluate()`` returns an array (cells, points, n)."""

    def __init__(self, expr, msh, degree):
        self.mesh = msh
        self.points, _ = quadrature_points(msh, degree)
        self.cells = local_cells(msh)
        self.n = int(np.prod(expr.ufl_shape)) if expr.ufl_shape else 1
        self.expr = dolfinx.fem.Expression(expr, self.points)

    def evaluate(self):
        if EXPRESSION_EVAL_MESH:
            vals = self.expr.eval(self.mesh, self.cells)
        else:
            vals = self.expr.eval(self.cells)
        return np.asarray(vals, dtype=float).reshape(len(self.cells), len(self.points), self.n)


def set_quadrature_values(f, values):
    """Write values (cells, points, n) of all local cells into a Function of a quadrature space."""
    V = f.function_space
    msh = V.mesh
    ncells = len(local_cells(msh))
    bs = V.dofmap.index_map_bs
    vals = np.asarray(values, dtype=float)
    nodes = _cell_nodes(V, ncells)
    if vals.shape != (ncells, nodes.shape[1], bs):
        raise ValueError(f"quadrature values of shape {vals.shape}: need {(ncells, nodes.shape[1], bs)}")
    f.x.array.reshape(-1, bs)[nodes] = vals


def quadrature_values(f):
    """A copy of a quadrature Function's values, shape (cells, points, n), all local cells."""
    V = f.function_space
    ncells = len(local_cells(V.mesh))
    bs = V.dofmap.index_map_bs
    nodes = _cell_nodes(V, ncells)
    return np.array(f.x.array.reshape(-1, bs)[nodes], dtype=float)
