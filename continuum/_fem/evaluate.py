"""Version-specific dolfinx calls for moving values between numpy and Functions.

Behind :mod:`continuum.fields` (the public API that :mod:`coupling.exchange` and the demos use);
three operations:

* the coordinates of the degrees of freedom of a space (P1: the mesh vertices; DG0: the cell
  midpoints) and writing values at them into a Function (``dof_coordinates``, ``set_values``);
* parallel-safe point evaluation of a Function at arbitrary points (``eval_at_points``);
* the small spaces and norms the exchange works with (``scalar_space``, ``integrate``).

dolfinx changed the geometry API between Debian 12's 0.5.2 and 0.8:

==========================  ==================================  ===========================================
operation                   0.5.2                               ≥ 0.8
==========================  ==================================  ===========================================
cell tree                   ``geometry.BoundingBoxTree(m, d)``  ``geometry.bb_tree(m, d)``
candidate cells of points   ``geometry.compute_collisions``     ``geometry.compute_collisions_points``
cells containing points     ``geometry.compute_colliding_cells(mesh, candidates, x)`` (both)
function space              ``fem.FunctionSpace(m, ("CG", 1))`` ``fem.functionspace(m, ("Lagrange", 1))``
==========================  ==================================  ===========================================

Point evaluation under MPI: every rank passes the points it wants values at (any number, also
none). The points of all ranks are gathered; each rank evaluates the points that lie in one of
the cells it *owns* (cell index < ``index_map(tdim).size_local``: ghost cells are skipped, so a
point is never counted twice); the owner of a point is the lowest rank holding it (points on a
partition boundary are in cells of two ranks); one ``Allreduce`` of the owners' values gives every
rank the values of all points, and each rank returns those of its own points. Points outside the
mesh get NaN. Same answer for any number of ranks.
"""
from __future__ import annotations

import numpy as np
import dolfinx
from dolfinx import fem, geometry
from mpi4py import MPI

#: (major, minor) of the installed dolfinx.
DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
_NEW_API = DOLFINX_VERSION >= (0, 8)

_TREES: dict = {}


def scalar_space(mesh, kind: str = "P1"):
    """The scalar space ``"P1"`` (continuous piecewise linear) or ``"DG0"`` (cellwise constant)."""
    families = {"P1": (("Lagrange", 1), ("CG", 1)), "DG0": (("DG", 0), ("DG", 0))}
    if kind not in families:
        raise ValueError(f"space kind = {kind!r}: allowed 'P1' or 'DG0'")
    new, old = families[kind]
    if _NEW_API:
        return fem.functionspace(mesh, new)
    return fem.FunctionSpace(mesh, old)


def geometric_dimension(mesh) -> int:
    return int(mesh.geometry.dim)


def dof_coordinates(V) -> np.ndarray:
    """Coordinates (n_local_nodes, 3) of the space's nodes on this rank (owned and ghost); for a
    blocked (vector) space each node carries ``block_size(V)`` values."""
    return np.asarray(V.tabulate_dof_coordinates(), dtype=np.float64).reshape(-1, 3)


def block_size(V) -> int:
    return int(V.dofmap.index_map_bs)


def num_owned_nodes(V) -> int:
    return int(V.dofmap.index_map.size_local)


def set_values(f, values) -> None:
    """Write values at the nodes of ``dof_coordinates(f.function_space)`` into f (all local nodes,
    ghosts included: the values are the same on every rank that holds a node) and update ghosts."""
    bs = block_size(f.function_space)
    vals = np.asarray(values, dtype=np.float64).reshape(-1)
    if vals.size != f.x.array.size:
        raise ValueError(f"{vals.size} values for a function with {f.x.array.size // bs} local nodes "
                         f"× block size {bs}")
    f.x.array[:] = vals
    f.x.scatter_forward()


def _tree(mesh):
    key = id(mesh)
    hit = _TREES.get(key)
    if hit is not None and hit[0] is mesh:
        return hit[1]
    tdim = mesh.topology.dim
    tree = geometry.bb_tree(mesh, tdim) if _NEW_API else geometry.BoundingBoxTree(mesh, tdim)
    _TREES[key] = (mesh, tree)
    return tree


def _colliding_cells(mesh, points: np.ndarray):
    tree = _tree(mesh)
    if _NEW_API:
        cand = geometry.compute_collisions_points(tree, points)
    else:
        cand = geometry.compute_collisions(tree, points)
    return geometry.compute_colliding_cells(mesh, cand, points)


def _pad3(points) -> np.ndarray:
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    if p.shape[1] > 3:
        raise ValueError(f"points of shape {p.shape}: at most 3 coordinates")
    out = np.zeros((p.shape[0], 3))
    out[:, : p.shape[1]] = p
    return out


def eval_at_points(f, points, comm=None, replicated: bool = False) -> np.ndarray:
    """Values (P, value_size) of the Function f at this rank's P points (coordinates of the mesh,
    (P, gdim) or (P, 3)); NaN outside the mesh. Collective over ``comm`` (default the mesh's).
    ``replicated=True``: every rank passes the same points (nothing is gathered)."""
    mesh = f.function_space.mesh
    comm = mesh.comm if comm is None else comm
    mine = _pad3(points) if np.size(points) else np.zeros((0, 3))
    if replicated:
        counts = [0] * comm.size
        counts[comm.rank] = mine.shape[0]
        everything = mine
    else:
        counts = comm.allgather(mine.shape[0])
        everything = np.concatenate(comm.allgather(mine), axis=0) if sum(counts) else np.zeros((0, 3))
    vs = int(np.prod(f.ufl_shape)) if f.ufl_shape else 1
    npts = everything.shape[0]
    values = np.zeros((npts, vs))
    if npts == 0:
        return values
    n_owned = mesh.topology.index_map(mesh.topology.dim).size_local
    cells = _colliding_cells(mesh, everything)
    # per point the lowest-numbered owned cell containing it (-1: none), vectorised over the
    # adjacency list (offsets, array); a sentinel keeps reduceat's indices in range
    arr = np.asarray(cells.array, dtype=np.int64)
    off = np.asarray(cells.offsets, dtype=np.int64)
    big = np.iinfo(np.int64).max
    arr = np.append(np.where(arr < n_owned, arr, big), big)
    first = np.minimum.reduceat(arr, off[:-1])
    first[np.diff(off) == 0] = big
    cell = np.where(first == big, -1, first).astype(np.int32)
    rank = comm.rank
    claim = np.where(cell >= 0, rank, comm.size).astype(np.int32)
    owner = np.empty_like(claim)
    comm.Allreduce(claim, owner, op=MPI.MIN)
    here = np.flatnonzero(owner == rank)
    if here.size:
        values[here] = np.asarray(f.eval(everything[here], cell[here]), dtype=np.float64).reshape(here.size, vs)
    total = np.empty_like(values)
    comm.Allreduce(values, total, op=MPI.SUM)
    total[owner == comm.size] = np.nan
    if replicated:
        return total
    start = int(np.sum(counts[:rank]))
    return total[start:start + mine.shape[0]]


def integrate(expr, mesh) -> float:
    """∫ expr dx over the whole mesh (summed over ranks)."""
    import ufl
    local = fem.assemble_scalar(fem.form(expr * ufl.dx(domain=mesh)))
    return float(mesh.comm.allreduce(local, op=MPI.SUM))


def box_indicator(mesh, region):
    """UFL χ = 1 where lo ≤ x_k ≤ hi for every {k: (lo, hi)} of ``region``, else 0."""
    import ufl
    xs = ufl.SpatialCoordinate(mesh)
    chi = 1.0
    for k, (lo, hi) in region.items():
        chi = chi * ufl.conditional(ufl.And(ufl.ge(xs[k], lo), ufl.le(xs[k], hi)), 1.0, 0.0)
    return chi


def local_values(f) -> np.ndarray:
    """A copy of a Function's values at all local nodes (owned and ghost) × block size."""
    return np.array(f.x.array, dtype=np.float64, copy=True)


def space_of(f):
    """The function space of a Function."""
    return f.function_space


def mesh_of(obj):
    """The mesh of a Function or a function space."""
    return getattr(obj, "function_space", obj).mesh


def is_function(obj) -> bool:
    """True for a dolfinx Function."""
    return isinstance(obj, fem.Function)


def same_space(a, b) -> bool:
    """True when two Functions live on the same function space."""
    return is_function(a) and is_function(b) and a.function_space == b.function_space
