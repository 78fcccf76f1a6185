"""The domain of a continuum problem: a box mesh, its named faces and its periodic axes.

Faces of the box are named by mesh axis and side, ``"x-", "x+", "y-", "y+", "z-", "z+"`` (lower /
upper face along mesh axis 0, 1, 2); ``"all"`` is the whole boundary. A face is found
geometrically: the boundary facets whose midpoints lie on the plane x_axis = lower_axis (or
upper_axis) of the mesh's bounding box, within 1e-10 of the largest box side. Each face carries a
fixed facet tag (:data:`FACE_TAGS`), so a physics integrates over a face with ``problem.ds_on(face)``
whatever the other faces carry.

``periodic=("x", ...)`` (or mesh axis numbers): the two faces of each listed axis are identified.
The identification itself (trial and test functions periodic, w = P w_r) is built by
:class:`continuum.solver.Problem` once the unknowns are known; a periodic face takes no other
condition (:meth:`Domain.check_face` refuses it).
"""
from __future__ import annotations

import numpy as np

from continuum import _fem

#: face name → (mesh axis, side: 0 lower, 1 upper)
FACES = {"x-": (0, 0), "x+": (0, 1), "y-": (1, 0), "y+": (1, 1), "z-": (2, 0), "z+": (2, 1)}
#: face name → facet tag in the measure ``ds`` of a problem
FACE_TAGS = {name: i + 1 for i, name in enumerate(FACES)}
AXIS_NAMES = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}


class Domain:
    """A box mesh with named faces (see the module docstring).

    ``mesh``: a dolfinx mesh of an axis-aligned box (:meth:`Domain.box` or
    :func:`continuum.fields.create_mesh` make one); ``periodic``: mesh axes ("x", "y", "z" or 0,
    1, 2) whose two faces are identified. Attributes: ``mesh``, ``comm``, ``gdim`` (geometric
    dimension), ``lower``, ``upper`` (box corners [length], arrays of gdim), ``periodic`` (sorted
    axis numbers), ``tol`` (geometric tolerance of the face search [length]).
    """

    def __init__(self, mesh, periodic=()):
        self.mesh = mesh
        self.comm = mesh.comm
        self.gdim = int(mesh.geometry.dim)
        pax = []
        for a in periodic:
            if a not in AXIS_NAMES or AXIS_NAMES[a] >= self.gdim:
                raise ValueError(f"periodic axis = {a!r}: allowed {['x', 'y', 'z'][: self.gdim]} "
                                 f"(the axes of the {self.gdim}D mesh)")
            pax.append(AXIS_NAMES[a])
        self.periodic = tuple(sorted(set(pax)))
        self._periodic_arg = periodic
        self.lower, self.upper = _fem.mesh_extent(mesh)
        lo, hi = self.lower, self.upper
        self.tol = 1e-10 * max(1.0, float(np.max(hi - lo)))
        tol = self.tol
        self._facets = {}
        for name, (ax, side) in FACES.items():
            if ax < self.gdim:
                val = hi[ax] if side else lo[ax]
                self._facets[name] = _fem.boundary_facets(
                    mesh, lambda x, ax=ax, val=val: np.abs(x[ax] - val) < tol)
        self._facets["all"] = _fem.boundary_facets(mesh, lambda x: np.full(x.shape[1], True))
        self.tags = _fem.facet_tags(mesh, {FACE_TAGS[f]: self._facets[f] for f in self.faces})

    @classmethod
    def box(cls, lower, upper, n, *, comm=None, cell=None, periodic=()):
        """The box [lower, upper] with n cells per axis (len(n) = dimension 1, 2 or 3; 2D
        triangles and 3D tetrahedra unless ``cell`` = "quadrilateral" / "hexahedron")."""
        return cls(_fem.create_mesh(comm, lower, upper, n, cell=cell), periodic=periodic)

    @property
    def faces(self):
        """Names of the faces this mesh has (``"x-", "x+"`` in 1D, ... ``"z+"`` in 3D)."""
        return [f for f, (ax, _) in FACES.items() if ax < self.gdim]

    def facets(self, face):
        """Local indices of the boundary facets of ``face`` (a face name or ``"all"``)."""
        if face not in self._facets:
            raise ValueError(f"face = {face!r} does not exist on a {self.gdim}D mesh: allowed "
                             f"{self.faces} or 'all'")
        return self._facets[face]

    def check_face(self, face, what="a condition"):
        """Refuse a face the mesh does not have, and a face (or ``"all"``) on a periodic axis:
        ``what`` names the condition in the message."""
        if face != "all" and (face not in FACES or FACES[face][0] >= self.gdim):
            raise ValueError(f"face = {face!r} of {what} does not exist on a {self.gdim}D mesh: "
                             f"allowed {self.faces} or 'all'")
        if face == "all" and self.periodic or face != "all" and FACES[face][0] in self.periodic:
            raise ValueError(f"face {face!r} carries {what} but its axis is periodic "
                             f"(periodic = {self._periodic_arg!r})")
