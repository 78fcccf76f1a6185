"""The only place with version-specific dolfinx calls.

Tested: dolfinx 0.5.2 (Debian 12, UFL 2022.2, PETSc 3.18; ``make test``) and dolfinx 0.9.0 (Debian 13,
UFL 2024.2, PETSc 3.22; ``make test-debian13``), the whole suite on each. The branches are selected
by ``dolfinx.__version__``; those for 0.8 and 0.10 alone (below) are written from the documented API
changes and are not run by any test (neither release ships them):

* 0.8:  ``ufl.FiniteElement/VectorElement/MixedElement`` → ``basix.ufl.element/mixed_element``;
        ``fem.FunctionSpace(mesh, ...)`` → ``fem.functionspace(mesh, ...)``;
        ``fem.form(..., jit_params=, form_compiler_params=)`` → ``jit_options=, form_compiler_options=``
        (renamed already in 0.6; we pass none).
* 0.9:  ``Function.vector`` → ``Function.x.petsc_vec``; ``apply_lifting(..., scale=)`` → ``alpha=``
        and ``set_bc(..., scale)`` → ``alpha`` (we pass both positionally). A blocked element of
        block size 1 (``shape=(1,)``, the velocity of a 1D mesh) has no C++ sub-element:
        ``FunctionSpace.sub(0)`` raises "There are no subsystems" (seen on 0.9.0; :func:`_sub`
        checks the element, not the version, and returns the space itself).
* 0.10: ``FiniteElement.interpolation_points()`` (method) → ``.interpolation_points`` (property);
        ``fem.petsc.create_vector(L)`` (a linear form) → ``create_vector(V)`` (a function space);
        ``fem.petsc.NonlinearProblem`` became a SNES wrapper — we do not use it: our own SNES
        callbacks below assemble with ``fem.petsc.assemble_vector/assemble_matrix``, which exist in all
        versions.

Periodic boundaries are our own restriction matrix (:class:`PeriodicRestriction`, petsc4py only),
not dolfinx_mpc: dolfinx_mpc 0.5.0 (Debian's python3-dolfinx-mpc) and ≥ 0.8 differ in their
constraint and assembly API, and the restriction needs nothing version-specific.

Everything else the solvers use (``mesh.create_interval/rectangle/box``, ``locate_entities_boundary``,
``locate_dofs_topological``, ``dirichletbc``, ``meshtags``, ``io.XDMFFile``, ``fem.Function``,
``Function.x.array``, ``x.scatter_forward``, ``fem.assemble_scalar``, ``fem.petsc.set_bc(b, bcs)``,
``FunctionSpace.sub(i).collapse()`` → ``(V, dofs)``, ``dofmap.index_map.size_local/size_global``,
``dofmap.index_map_bs``, ``mesh.geometry.x``) has the same signature in 0.5.2 … 0.10 (checked
against the 0.9 and 0.10 API reference: ``set_bc(b, bcs, x0=None, alpha=1)`` keeps its first two
positional arguments, ``collapse()`` returns the pair since 0.5).

A state at the quadrature points (the FEM material of :mod:`continuum.constitutive.fem`) has its
own version-specific calls (quadrature elements, the cell → node map, ``Expression.eval``) in
:mod:`continuum._fem.quadrature`; :class:`SNESSolver` takes an ``update`` callback that refreshes
such a state from each Newton iterate.

Users of the continuum never import this package: :mod:`continuum.solver` (the solver layer),
:mod:`continuum.fields` (meshes, spaces, Functions as numpy, point evaluation) and the physics
packages are the public API; only they call in here.
"""
from __future__ import annotations

import logging

import numpy as np

_root_handlers = list(logging.getLogger().handlers)
import ufl  # noqa: E402
from mpi4py import MPI  # noqa: E402
from petsc4py import PETSc  # noqa: E402

import dolfinx  # noqa: E402
import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import dolfinx.io  # noqa: E402
import dolfinx.mesh  # noqa: E402


def _quiet_builds(record: logging.LogRecord) -> bool:
    """FFCx's import calls ``logging.basicConfig()`` (a root handler), and its C builds (cffi
    through distutils, which logs on the root logger) lower the root level to 0: every form
    compiled on a cold cache would print the compiler's command lines. Drop the root logger's
    records below WARNING on that handler; named loggers and warnings pass."""
    return record.name != "root" or record.levelno >= logging.WARNING


for _h in logging.getLogger().handlers:
    if _h not in _root_handlers:        # the handler FFCx's import added, not the application's
        _h.addFilter(_quiet_builds)

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])
NEW_ELEMENTS = DOLFINX_VERSION >= (0, 8)     # basix.ufl elements, fem.functionspace
PETSC_VEC_ATTR = DOLFINX_VERSION >= (0, 9)   # Function.x.petsc_vec
INTERP_POINTS_PROPERTY = DOLFINX_VERSION >= (0, 10)
VECTOR_FROM_SPACE = DOLFINX_VERSION >= (0, 10)   # fem.petsc.create_vector(V) instead of (L)
TESTED_VERSIONS = ("0.5.2", "0.9.0")   # Debian 12, Debian 13
ScalarType = PETSc.ScalarType

__all__ = ["DOLFINX_VERSION", "TESTED_VERSIONS", "ScalarType", "create_mesh", "mesh_extent",
           "scalar_space", "vector_space", "mixed_space", "field_space", "sub_space", "collapse",
           "subspace_collapse", "function", "is_expression", "petsc_vector", "constant", "interpolate",
           "boundary_facets", "facet_tags", "dirichlet_bc", "apply_dirichlet", "SNESSolver",
           "XDMFWriter", "gather_dofs", "assemble_scalar", "assemble_form", "form", "global_size",
           "owned_size", "PeriodicRestriction"]


# --- meshes -----------------------------------------------------------------------------------------
def create_mesh(comm, lower, upper, n, cell=None):
    """Interval / rectangle / box mesh on [lower, upper] with n cells per axis (len(n) = dimension).

    2D uses triangles, 3D tetrahedra unless ``cell`` ("quadrilateral"/"hexahedron") is given.
    """
    comm = MPI.COMM_WORLD if comm is None else comm
    lower = [float(a) for a in np.atleast_1d(lower)]
    upper = [float(a) for a in np.atleast_1d(upper)]
    n = [int(k) for k in np.atleast_1d(n)]
    dim = len(n)
    if dim == 1:
        return dolfinx.mesh.create_interval(comm, n[0], [lower[0], upper[0]])
    CT = dolfinx.mesh.CellType
    if dim == 2:
        ct = CT.quadrilateral if cell == "quadrilateral" else CT.triangle
        return dolfinx.mesh.create_rectangle(comm, [np.array(lower), np.array(upper)], n, ct)
    if dim == 3:
        ct = CT.hexahedron if cell == "hexahedron" else CT.tetrahedron
        return dolfinx.mesh.create_box(comm, [np.array(lower), np.array(upper)], n, ct)
    raise ValueError(f"mesh dimension = {dim}: allowed 1, 2 or 3")


def mesh_extent(msh):
    """(lower, upper) corners of the mesh's bounding box over all ranks, arrays [gdim]."""
    comm = msh.comm
    gdim = msh.geometry.dim
    X = msh.geometry.x[:, :gdim]
    lo = np.array([comm.allreduce(X[:, k].min() if len(X) else np.inf, op=MPI.MIN) for k in range(gdim)])
    hi = np.array([comm.allreduce(X[:, k].max() if len(X) else -np.inf, op=MPI.MAX) for k in range(gdim)])
    return lo, hi


# --- function spaces --------------------------------------------------------------------------------
def element_degree(V):
    """Lagrange degree of a space (``ufl_element().degree()`` is a method before 0.8, a property of
    the basix.ufl element after)."""
    deg = V.ufl_element().degree
    return int(deg() if callable(deg) else deg)


def _scalar_element(msh, degree):
    if NEW_ELEMENTS:
        import basix.ufl
        return basix.ufl.element("Lagrange", msh.basix_cell(), degree)
    return ufl.FiniteElement("Lagrange", msh.ufl_cell(), degree)


def _vector_element(msh, degree, dim):
    if NEW_ELEMENTS:
        import basix.ufl
        return basix.ufl.element("Lagrange", msh.basix_cell(), degree, shape=(dim,))
    return ufl.VectorElement("Lagrange", msh.ufl_cell(), degree, dim=dim)


def _space(msh, element):
    if NEW_ELEMENTS:
        return dolfinx.fem.functionspace(msh, element)
    return dolfinx.fem.FunctionSpace(msh, element)


def scalar_space(msh, degree=1):
    """Continuous Lagrange P_degree."""
    return _space(msh, _scalar_element(msh, degree))


def vector_space(msh, degree=1, dim=None):
    """Continuous Lagrange vector space with ``dim`` components (default: geometric dimension)."""
    dim = msh.geometry.dim if dim is None else int(dim)
    return _space(msh, _vector_element(msh, degree, dim))


def mixed_space(msh, degree, vector_dim):
    """P_a × [P_b]^vector_dim × P_c for (ν, u, T); ``degree`` = k (all equal) or (a, b, c)."""
    a, b, c = (degree,) * 3 if np.isscalar(degree) else degree
    elems = [_scalar_element(msh, a), _vector_element(msh, b, vector_dim), _scalar_element(msh, c)]
    if NEW_ELEMENTS:
        import basix.ufl
        return _space(msh, basix.ufl.mixed_element(elems))
    return _space(msh, ufl.MixedElement(elems))


def field_space(msh, fields):
    """The space of a list of fields [(degree, components)] (components 0: scalar, n ≥ 1: a
    vector of n components): the plain Lagrange space for one field, the mixed space of all
    fields otherwise (the elements in the order given)."""
    elems = [_scalar_element(msh, k) if n == 0 else _vector_element(msh, k, n) for k, n in fields]
    if len(elems) == 1:
        return _space(msh, elems[0])
    if NEW_ELEMENTS:
        import basix.ufl
        return _space(msh, basix.ufl.mixed_element(elems))
    return _space(msh, ufl.MixedElement(elems))


def _sub(V, i):
    """V.sub(i); for component 0 of a blocked element of block size 1 (a vector of one component,
    as in 1D), V itself: dolfinx ≥ 0.8 builds no C++ sub-element for it (``.sub(0)`` raises
    "There are no subsystems"), and the component's dofs are all of V's. dolfinx 0.5.2's
    VectorElement(dim=1) has the sub-element."""
    if (NEW_ELEMENTS and int(i) == 0 and V.element.num_sub_elements == 0
            and V.ufl_element().num_sub_elements == 1):
        return V
    return V.sub(int(i))


def sub_space(W, path):
    """The sub-space of W along ``path`` (indices of .sub(), e.g. (1, 0)); W itself for ()."""
    sub = W
    for i in path:
        sub = _sub(sub, i)
    return sub


def _local_dofs(V):
    im = V.dofmap.index_map
    return np.arange((im.size_local + im.num_ghosts) * V.dofmap.index_map_bs, dtype=np.int32)


def collapse(W, path):
    """(collapsed space, local dof indices into W) of the sub-space along ``path``; for () the
    space W itself and all its local dofs (dolfinx refuses collapse() of a space that is no
    sub-space)."""
    sub = sub_space(W, path)
    if sub is W:
        return W, _local_dofs(W)
    V, dofs = sub.collapse()
    return V, np.asarray(dofs, dtype=np.int32)


def subspace_collapse(W, i):
    """(collapsed space, dof map into W) of sub-space i (same return shape in 0.5 … 0.10)."""
    return collapse(W, (i,))


def function(V, name=None):
    """A Function on V, zero."""
    f = dolfinx.fem.Function(V)
    if name is not None:
        f.name = name
    return f


def is_expression(value):
    """True for a UFL expression (a Function, Constant or anything built from them)."""
    return isinstance(value, ufl.core.expr.Expr)


def owned_size(V):
    """Number of dofs (nodes × block size) this rank owns."""
    return V.dofmap.index_map.size_local * V.dofmap.index_map_bs


def global_size(V):
    """Number of dofs of V over all ranks."""
    return V.dofmap.index_map.size_global * V.dofmap.index_map_bs


def petsc_vector(f):
    """The PETSc Vec wrapping a Function's dofs."""
    return f.x.petsc_vec if PETSC_VEC_ATTR else f.vector


def constant(msh, value):
    return dolfinx.fem.Constant(msh, ScalarType(value) if np.isscalar(value)
                                else np.asarray(value, dtype=ScalarType))


def _interpolation_points(V):
    el = V.element
    return el.interpolation_points if INTERP_POINTS_PROPERTY else el.interpolation_points()


def interpolate(f, value):
    """Set Function ``f`` from a UFL expression, a callable ``x -> values`` or a number."""
    if isinstance(value, ufl.core.expr.Expr):
        f.interpolate(dolfinx.fem.Expression(value, _interpolation_points(f.function_space)))
    elif callable(value):
        f.interpolate(value)
    else:
        f.x.array[:] = value
    f.x.scatter_forward()


def form(a):
    return dolfinx.fem.form(a)


def assemble_scalar(a, comm):
    """Integral of a UFL functional summed over all ranks."""
    return comm.allreduce(dolfinx.fem.assemble_scalar(dolfinx.fem.form(a)), op=MPI.SUM)


def assemble_form(compiled, comm):
    """Value of a functional compiled once by :func:`form`, summed over all ranks."""
    return comm.allreduce(dolfinx.fem.assemble_scalar(compiled), op=MPI.SUM)


# --- boundaries -------------------------------------------------------------------------------------
def boundary_facets(msh, marker):
    """Facet indices (local) on the boundary where ``marker(x)`` is true."""
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    return dolfinx.mesh.locate_entities_boundary(msh, fdim, marker)


def facet_tags(msh, tagged):
    """MeshTags from {tag: facet indices}."""
    fdim = msh.topology.dim - 1
    if tagged:
        idx = np.concatenate([np.asarray(f, dtype=np.int32) for f in tagged.values()])
        val = np.concatenate([np.full(len(f), t, dtype=np.int32) for t, f in tagged.items()])
    else:
        idx = np.zeros(0, dtype=np.int32)
        val = np.zeros(0, dtype=np.int32)
    order = np.argsort(idx)
    return dolfinx.mesh.meshtags(msh, fdim, idx[order], val[order])


def dirichlet_bc(W_sub, V_collapsed, facets, value_function):
    """Dirichlet condition on a (sub-)space of a mixed space, value from a Function on the collapsed
    space. ``W_sub is V_collapsed`` (a plain space, no sub-space): the condition on the space itself."""
    fdim = V_collapsed.mesh.topology.dim - 1
    if W_sub is V_collapsed:
        dofs = dolfinx.fem.locate_dofs_topological(V_collapsed, fdim, facets)
        return dolfinx.fem.dirichletbc(value_function, dofs)
    dofs = dolfinx.fem.locate_dofs_topological((W_sub, V_collapsed), fdim, facets)
    return dolfinx.fem.dirichletbc(value_function, dofs, W_sub)


def apply_dirichlet(w, bcs):
    """Set the Dirichlet values of ``bcs`` in the Function w (owned dofs), then update ghosts."""
    dolfinx.fem.petsc.set_bc(petsc_vector(w), bcs)
    w.x.scatter_forward()


# --- periodic boundaries: a restriction matrix ---------------------------------------------------------
class PeriodicRestriction:
    """Periodic identification of the dofs of a (mixed) Lagrange space on a box, as a PETSc matrix
    P [full dofs × reduced dofs] with one 1 per row: a periodic function is w = P w_r. The Galerkin
    system of the periodic problem is Pᵀ F(P w_r) = 0 with Jacobian Pᵀ J P — the periodic trial
    *and* test space, so the boundary integrals of the two faces of a periodic pair cancel.

    Version-independent (no dolfinx_mpc: its API changed in every release 0.5 … 0.9): it needs only
    ``W.sub(...).collapse()``, ``tabulate_dof_coordinates()`` of scalar collapsed spaces and the
    index map's ``size_local`` — the same in dolfinx 0.5.2 … 0.10 — and petsc4py.

    ``components``: paths of the scalar sub-spaces of W, e.g. ``[(0,), (1, 0), (1, 1), (2,)]``
    (``[()]`` for a plain scalar space, ``[(0,), (1,)]`` for a plain vector space);
    ``axes``: periodic mesh axes; ``lower/upper``: the box. A dof on an upper face x_a = upper_a is
    the *slave* of the dof of the same component at x_a = lower_a (corners and edges: all periodic
    coordinates reduced at once). Matching is geometric (tolerance ``tol``) over all ranks: the
    dofs on the lower faces are exchanged (allgather), so a slave may have its master on another
    rank. Works for any Lagrange degree (vertex and edge/face nodes alike).
    """

    def __init__(self, W, components, axes, lower, upper, tol):
        from scipy.spatial import cKDTree
        comm = W.mesh.comm
        self.comm = comm
        im = W.dofmap.index_map
        bs = W.dofmap.index_map_bs
        n_own = im.size_local * bs
        axes = [int(a) for a in axes]
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        slave_key = np.full(n_own, -1, dtype=np.int64)   # component of an owned slave dof
        canon = np.zeros((n_own, 3))
        on_lower = np.zeros(n_own, dtype=bool)
        comp_of = np.full(n_own, -1, dtype=np.int64)
        coords = np.zeros((n_own, 3))
        for c, path in enumerate(components):
            V, dofs = collapse(W, path)
            dofs = np.asarray(dofs, dtype=np.int64)
            X = V.tabulate_dof_coordinates()
            own = dofs < n_own
            d, X = dofs[own], X[own]
            comp_of[d] = c
            coords[d] = X
            Xc = X.copy()
            moved = np.zeros(len(d), dtype=bool)
            low = np.zeros(len(d), dtype=bool)
            for a in axes:
                hi = np.abs(X[:, a] - upper[a]) < tol
                Xc[hi, a] = lower[a]
                moved |= hi
                low |= np.abs(X[:, a] - lower[a]) < tol
            canon[d] = Xc
            slave_key[d[moved]] = c
            on_lower[d] = low & ~moved
        if np.any(comp_of < 0):
            raise RuntimeError("periodic restriction: components do not cover the space")
        master = slave_key < 0
        n_red = int(np.count_nonzero(master))
        offset = comm.exscan(n_red) or 0
        red = np.full(n_own, -1, dtype=np.int64)
        red[master] = offset + np.arange(n_red)
        # masters on lower faces, published to every rank
        pub = np.flatnonzero(master & on_lower)
        table = comm.allgather((comp_of[pub], coords[pub], red[pub]))
        pc = np.concatenate([t[0] for t in table])
        px = np.concatenate([t[1] for t in table]).reshape(-1, 3)
        pr = np.concatenate([t[2] for t in table])
        for c in range(len(components)):
            sl = np.flatnonzero(slave_key == c)
            if not len(sl):
                continue
            sel = pc == c
            if not np.any(sel):
                raise RuntimeError(f"periodic restriction: no master dofs for component {c}")
            dist, j = cKDTree(px[sel]).query(canon[sl])
            if np.any(dist > tol):
                raise RuntimeError(f"periodic restriction: {int(np.sum(dist > tol))} dofs of component "
                                   f"{c} have no periodic partner (is the mesh periodic along {axes}?)")
            red[sl] = pr[sel][j]
        self.n_full_local, self.n_red_local = n_own, n_red
        self.size = comm.allreduce(n_red)
        self.master_local = np.flatnonzero(master).astype(np.int32)   # reduced local j ↔ full local
        self.n_slaves = comm.allreduce(int(np.count_nonzero(~master)))
        csr = (np.arange(n_own + 1, dtype=PETSc.IntType), red.astype(PETSc.IntType),
               np.ones(n_own, dtype=PETSc.ScalarType))
        self.P = PETSc.Mat().createAIJ(((n_own, im.size_global * bs), (n_red, self.size)), csr=csr,
                                       comm=comm)
        self.P.assemble()

    def reduced_vector(self):
        return self.P.createVecRight()

    def restrict(self, w_vec, xr):
        """Reduced vector of a periodic full vector (the master values: injection, not Pᵀ)."""
        with w_vec.localForm() as wl:
            xr.array[:] = wl.array_r[self.master_local]

    def prolong(self, xr, w_vec):
        """w = P x_r, ghosts updated."""
        self.P.mult(xr, w_vec)
        w_vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def enforce(self, w_vec):
        """Make a full vector periodic: slaves take their master's value."""
        xr = self.reduced_vector()
        self.restrict(w_vec, xr)
        self.prolong(xr, w_vec)
        xr.destroy()

    def destroy(self):
        self.P.destroy()


# --- nonlinear solves: PETSc SNES ---------------------------------------------------------------------
class SNESSolver:
    """Newton's method from PETSc SNES (``newtonls`` with a backtracking line search by default) on
    F(w; v) = 0 with Jacobian dF/dw; direct LU (MUMPS) for the linear steps unless overridden.

    ``options`` are PETSc options set under a private prefix, e.g. ``{"snes_rtol": 1e-10,
    "ksp_type": "gmres", "pc_type": "ilu"}``. ``update``: a callable run at each Newton iterate
    after the unknowns are synchronised and before F or J is assembled (a state at quadrature
    points that the forms read as coefficients: :mod:`continuum.constitutive.fem`).
    """

    _count = 0

    def __init__(self, F, w, bcs, options=None, J=None, restriction=None, update=None):
        self.w = w
        self.update = update
        self.bcs = bcs
        self.R = restriction
        du = ufl.TrialFunction(w.function_space)
        self.L = dolfinx.fem.form(F)
        self.a = dolfinx.fem.form(J if J is not None else ufl.derivative(F, w, du))
        self.b = dolfinx.fem.petsc.create_vector(w.function_space if VECTOR_FROM_SPACE else self.L)
        self.A = dolfinx.fem.petsc.create_matrix(self.a)
        self.x = self.b.duplicate()
        comm = w.function_space.mesh.comm
        SNESSolver._count += 1
        self.prefix = f"gb_continuum_{SNESSolver._count}_"
        opts = {"snes_type": "newtonls", "snes_linesearch_type": "bt", "snes_rtol": 1e-9,
                "snes_atol": 1e-12, "snes_stol": 0.0, "snes_max_it": 30, "ksp_type": "preonly",
                "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        opts.update(options or {})
        po = PETSc.Options()
        for k, v in opts.items():
            po[self.prefix + k] = v
        self.snes = PETSc.SNES().create(comm)
        self.snes.setOptionsPrefix(self.prefix)
        if self.R is None:
            self.snes.setFunction(self._F, self.b)
            self.snes.setJacobian(self._J, self.A)
        else:
            # periodic: SNES works on the reduced vector x_r, w = P x_r; F_r = Pᵀ F, J_r = Pᵀ J P
            self.xr = self.R.reduced_vector()
            self.br = self.xr.duplicate()
            petsc_vector(self.w).copy(self.x)
            self._J(self.snes, self.x, self.A, self.A)
            self.Ar = self.A.PtAP(self.R.P)
            self.snes.setFunction(self._Fr, self.br)
            self.snes.setJacobian(self._Jr, self.Ar)
        self.snes.setFromOptions()
        self.snes.getKSP().setFromOptions()
        for k in opts:
            del po[self.prefix + k]

    def _sync(self, x):
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        vec = petsc_vector(self.w)
        x.copy(vec)
        vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _F(self, snes, x, b):
        self._sync(x)
        if self.update is not None:
            self.update()
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self.L)
        dolfinx.fem.petsc.apply_lifting(b, [self.a], [self.bcs], [x], -1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        dolfinx.fem.petsc.set_bc(b, self.bcs, x, -1.0)

    def _J(self, snes, x, A, P):
        if self.update is not None:
            self._sync(x)
            self.update()
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self.a, bcs=self.bcs)
        A.assemble()

    def _Fr(self, snes, xr, br):
        self.R.prolong(xr, self.x)
        self._F(snes, self.x, self.b)
        self.R.P.multTranspose(self.b, br)

    def _Jr(self, snes, xr, Ar, Pr):
        self.R.prolong(xr, self.x)
        self._sync(self.x)
        self._J(snes, self.x, self.A, self.A)
        self.A.PtAP(self.R.P, result=Ar)

    def residual_norm(self):
        """‖F(w)‖₂ at the current state (Dirichlet rows included; periodic: ‖Pᵀ F‖₂)."""
        petsc_vector(self.w).copy(self.x)
        self._F(self.snes, self.x, self.b)
        if self.R is None:
            return self.b.norm()
        self.R.P.multTranspose(self.b, self.br)
        return self.br.norm()

    def solve(self):
        """Solve from the current w; returns (converged, iterations, reason)."""
        if self.R is None:
            petsc_vector(self.w).copy(self.x)
            self.snes.solve(None, self.x)
            x = self.x
        else:
            self.R.restrict(petsc_vector(self.w), self.xr)
            self.snes.solve(None, self.xr)
            self.R.prolong(self.xr, self.x)
            x = self.x
        reason = self.snes.getConvergedReason()
        its = self.snes.getIterationNumber()
        self._sync(x)
        return reason > 0, its, reason

    def destroy(self):
        extra = (self.xr, self.br, self.Ar) if self.R is not None else ()
        for o in (self.snes, self.A, self.b, self.x) + extra:
            o.destroy()


# --- output -----------------------------------------------------------------------------------------
class XDMFWriter:
    """XDMF (+HDF5) time series of P1 functions on one mesh, for ParaView. Written collectively;
    the file is complete after :meth:`close`."""

    def __init__(self, comm, path, msh):
        self.f = dolfinx.io.XDMFFile(comm, str(path), "w")
        self.f.write_mesh(msh)

    def write(self, functions, t):
        """Write Functions at time t; P_k>1 fields are interpolated to P1 (XDMF stores vertex
        values of the P1 mesh geometry)."""
        for fn in functions:
            if element_degree(fn.function_space) != 1:
                bs = fn.function_space.dofmap.index_map_bs
                V1 = scalar_space(fn.function_space.mesh, 1) if bs == 1 else \
                    vector_space(fn.function_space.mesh, 1, bs)
                g = dolfinx.fem.Function(V1)
                g.interpolate(fn)
                g.name = fn.name
                fn = g
            self.f.write_function(fn, float(t))

    def close(self):
        self.f.close()


def gather_dofs(f, component=None):
    """(coordinates [n, 3], values [n] or [n, bs]) of a collapsed P_k Function's owned dofs, gathered
    on rank 0 (None elsewhere). Values of a blocked space are [n, bs] (or column ``component``)."""
    V = f.function_space
    comm = V.mesh.comm
    n_own = V.dofmap.index_map.size_local
    bs = V.dofmap.index_map_bs
    try:
        X = V.tabulate_dof_coordinates()[:n_own]
    except RuntimeError:
        # blocked (vector) spaces: same node layout as the scalar space of the same degree
        X = scalar_space(V.mesh, element_degree(V)).tabulate_dof_coordinates()[:n_own]
    vals = f.x.array[: n_own * bs].reshape(n_own, bs)
    if component is not None:
        vals = vals[:, component]
    elif bs == 1:
        vals = vals[:, 0]
    allX = comm.gather(X, root=0)
    allv = comm.gather(vals, root=0)
    if comm.rank != 0:
        return None, None
    return np.concatenate(allX), np.concatenate(allv)
