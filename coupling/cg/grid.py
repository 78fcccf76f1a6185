"""Coordinates — MercuryCG's first choice: the grid of field points, the resolved and averaged
axes, periodic images, cylindrical coordinates, and the checks that refuse a grid the data cannot
support.

``Axis``, ``Grid``, ``parse_grid(spec, origin)``    ``"z=0:12:49"``, ``"x=0:20:41,z=0:12:49"``,
                                                   ``"r=5:20:31,z=0:10:21"``, a mapping or None
``check_grid(plan, frames)``                       ValueError naming the axis and the range
``_Plan`` / ``_make_plan``                         what the sums need that does not change
                                                   between frames (kernel, normalisation by the
                                                   averaged lengths, resolved coordinates)
``_resolved``, ``_basis``, ``_rot``                 positions → resolved coordinates; Cartesian →
                                                   local (r, θ, z) components
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from .frame import Frame
from .kernel import _kernel_id, kernel_cutoff, kernel_norm

__all__ = ["Axis", "Grid", "parse_grid", "check_grid", "MIN_WIDTH_PER_SPACING"]

#: the width must be at least this fraction of the grid spacing (see :func:`check_grid`)
MIN_WIDTH_PER_SPACING = 0.5
_CART_AXES = {"x": 0, "y": 1, "z": 2}
_GRID_ITEM = re.compile(r"^\s*([a-z]+)\s*=\s*([^:]+):([^:]+):([^:]+)\s*$")


@dataclass(frozen=True)
class Axis:
    """A resolved axis: ``count`` points from ``start`` to ``stop`` (both included) [L]."""
    name: str
    start: float
    stop: float
    count: int

    @property
    def coords(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.count)

    @property
    def spacing(self) -> float:
        return (self.stop - self.start) / (self.count - 1) if self.count > 1 else math.inf


@dataclass(frozen=True)
class Grid:
    """The resolved axes of a coarse-graining and its coordinate system.

    ``system`` "cartesian" (axes among x, y, z; the others are averaged over the box) or
    "cylindrical" (axes r and optionally z around the vertical axis through ``origin`` =
    (x0, y0); the angle — and z if not listed — averaged; a 2D simulation: polar, r only, the
    angle averaged). No axes: every direction averaged
    (box averages, as for a periodic cell).
    """
    system: str
    axes: tuple
    origin: tuple = (0.0, 0.0)

    @property
    def names(self) -> tuple:
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple:
        return tuple(a.count for a in self.axes)

    @property
    def coords(self) -> dict:
        return {a.name: a.coords for a in self.axes}

    def points(self) -> np.ndarray:
        """(P, D_k) grid points, the first axis varying slowest (C order of ``shape``)."""
        if not self.axes:
            return np.zeros((1, 0))
        mesh = np.meshgrid(*[a.coords for a in self.axes], indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)

    def __str__(self) -> str:
        return ",".join(f"{a.name}={a.start:g}:{a.stop:g}:{a.count}" for a in self.axes) or "(box average)"


def parse_grid(spec, origin: Sequence[float] = (0.0, 0.0)) -> Grid:
    """A :class:`Grid` from ``"z=0:12:49"`` (``axis=start:stop:count``, comma-separated for 2D/3D;
    x, y, z Cartesian, or r and z cylindrical), a mapping ``{"z": (0, 12, 49)}``, a Grid, or
    None / "" (box average)."""
    if isinstance(spec, Grid):
        return spec
    items: list[tuple[str, float, float, int]] = []
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        pass
    elif isinstance(spec, str):
        for part in spec.split(","):
            m = _GRID_ITEM.match(part)
            if not m:
                raise ValueError(f"grid item {part.strip()!r}: expected axis=start:stop:count, e.g. z=0:12:49")
            name, a, b, n = m.groups()
            try:
                start, stop = float(a), float(b)
            except ValueError:
                raise ValueError(f"grid axis {name}: start {a!r} and stop {b!r} must be numbers") from None
            try:
                count = int(n)
            except ValueError:
                raise ValueError(f"grid axis {name}: count {n!r} must be an integer >= 1") from None
            items.append((name, start, stop, count))
    elif isinstance(spec, Mapping):
        for name, v in spec.items():
            try:
                a, b, n = v
            except (TypeError, ValueError):
                raise ValueError(f"grid axis {name}: expected (start, stop, count), got {v!r}") from None
            items.append((str(name), float(a), float(b), int(n)))
    else:
        raise ValueError(f"grid = {spec!r}: give 'axis=start:stop:count[,...]', a mapping or None")
    names = [it[0] for it in items]
    if len(set(names)) != len(names):
        raise ValueError(f"grid {spec!r} names an axis twice ({', '.join(names)})")
    cyl = "r" in names
    allowed = ("r", "z") if cyl else ("x", "y", "z")
    for name, start, stop, count in items:
        if name not in allowed:
            what = "cylindrical (with r): r, z" if cyl else "x, y, z (Cartesian) or r, z (cylindrical)"
            raise ValueError(f"grid axis {name!r} unknown; allowed: {what}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"grid axis {name}: start and stop must be finite")
        if count < 1:
            raise ValueError(f"grid axis {name}: count = {count} must be >= 1")
        if count > 1 and not stop > start:
            raise ValueError(f"grid axis {name}: stop = {stop:g} must be greater than start = {start:g}")
    if cyl:
        items.sort(key=lambda it: it[0] != "r")    # r first
        origin = (float(origin[0]), float(origin[1]))
    return Grid("cylindrical" if cyl else "cartesian", tuple(Axis(*it) for it in items),
                tuple(origin) if cyl else (0.0, 0.0))


@dataclass
class _Plan:
    """Everything the kernels need that does not change between frames."""
    kernel: str
    kid: int
    width: float
    cutoff: float
    norm: float             # kernel prefactor / averaged lengths
    grid: Grid
    dimension: int
    cyl: bool
    dims: tuple             # Cartesian: indices (into x, y, z) of the resolved axes
    points3: np.ndarray     # (P, 3) resolved coordinates of the field points, padded with 0
    periodic3: np.ndarray   # (3,) periodic flags of the resolved coordinates
    box3: np.ndarray        # (3,) their periodic lengths
    lower3: np.ndarray      # (3,) the box's lower corner along the resolved coordinates
    r_points: Optional[np.ndarray]   # cylindrical: r of each field point
    labels: str             # component labels: "xyz" or "rtz"

    @property
    def nres(self) -> int:
        return len(self.grid.axes)


def _make_plan(grid: Grid, frame: Frame, kernel: str, width: float, points=None) -> _Plan:
    kid = _kernel_id(kernel)
    try:
        width = float(width)
    except (TypeError, ValueError):
        raise ValueError(f"width = {width!r} must be a number > 0 [length]") from None
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"width = {width!r} must be a number > 0 [length]")
    c = kernel_cutoff(kernel, width)
    d = frame.dimension
    cyl = grid.system == "cylindrical"
    if cyl:
        if d == 2 and "z" in grid.names:
            raise ValueError("a 2D simulation's polar grid has the axis r only (grid axis z: 3D only)")
        if frame.periodic[0] or frame.periodic[1]:
            raise ValueError("cylindrical coordinates (grid axis r) need x and y not periodic "
                             f"(periodic = {list(map(bool, frame.periodic))})")
    for name in grid.names:
        if not cyl and _CART_AXES[name] >= d:
            raise ValueError(f"grid axis {name!r}: this is a {d}D simulation (axes x, y only)")
    nres = len(grid.axes)
    pts = grid.points() if points is None else np.atleast_2d(np.asarray(points, dtype=np.float64))
    if pts.shape[1] != nres:
        raise ValueError(f"points have {pts.shape[1]} coordinates; the axes {grid.names} need {nres}")
    points3 = np.zeros((pts.shape[0], 3))
    points3[:, :nres] = pts
    periodic3 = np.zeros(3, dtype=bool)
    box3 = np.zeros(3)
    lower3 = np.zeros(3)
    L = frame.upper - frame.lower
    if cyl:
        dims = ()
        avg = 1.0
        if "z" in grid.names:
            periodic3[1] = frame.periodic[2]
            box3[1] = L[2]
            lower3[1] = frame.lower[2]
        elif d == 3:
            avg = L[2]
        r_points = pts[:, 0].copy()
        if np.any(r_points < 0):
            raise ValueError(f"grid axis r: r = {r_points.min():g} < 0; r is a distance from the axis")
        labels = "rtz"
    else:
        dims = tuple(_CART_AXES[nm] for nm in grid.names)
        for k, a in enumerate(dims):
            periodic3[k] = frame.periodic[a]
            box3[k] = L[a]
            lower3[k] = frame.lower[a]
        avg = float(np.prod([L[a] for a in range(d) if a not in dims])) if nres < d else 1.0
        r_points = None
        labels = "xyz"
    norm = kernel_norm(kernel, nres, width) / avg
    plan = _Plan(kernel, kid, width, c, norm, grid, d, cyl, dims, points3, periodic3, box3, lower3,
                 r_points, labels)
    _fold(plan, plan.points3)
    return plan


def _fold(plan: _Plan, y: np.ndarray) -> np.ndarray:
    """Resolved coordinates folded into [0, L) along periodic resolved axes (in place)."""
    for k in range(3):
        if plan.periodic3[k]:
            y[:, k] = np.mod(y[:, k] - plan.lower3[k], plan.box3[k]) + plan.lower3[k]
    return y


def _resolved(plan: _Plan, x: np.ndarray, fold: bool = True) -> np.ndarray:
    """(n, 3) resolved coordinates of positions x (n, 3), padded with zeros; folded into the box
    along periodic resolved axes unless ``fold`` is False."""
    out = np.zeros((x.shape[0], 3))
    if plan.cyl:
        x0, y0 = plan.grid.origin
        out[:, 0] = np.hypot(x[:, 0] - x0, x[:, 1] - y0)
        if "z" in plan.grid.names:
            out[:, 1] = x[:, 2]
    else:
        for k, a in enumerate(plan.dims):
            out[:, k] = x[:, a]
    return _fold(plan, out) if fold else out


def _basis(plan: _Plan, x: np.ndarray) -> Optional[np.ndarray]:
    """(n, 3, 3) rotations from Cartesian to local (r, θ, z) components at x (None if Cartesian)."""
    if not plan.cyl:
        return None
    x0, y0 = plan.grid.origin
    th = np.arctan2(x[:, 1] - y0, x[:, 0] - x0)
    c, s = np.cos(th), np.sin(th)
    R = np.zeros((x.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1] = c, s
    R[:, 1, 0], R[:, 1, 1] = -s, c
    R[:, 2, 2] = 1.0
    return R


def _rot(R, v):
    return v if R is None else np.einsum("nab,nb->na", R, v)


def check_grid(plan: _Plan, frames: Sequence[Frame]) -> None:
    """Refuse a grid outside the data and a width below the grid's resolution (ValueError).

    Cartesian axis a: the points must lie in the box, [lower, upper] on periodic axes and
    [lower − c, upper + c] on open ones, and reach the particles: [start, stop] must meet
    [min x_a − c, max x_a + c]. Cylindrical r: r ≥ 0 and [start, stop] meets the particles' radial
    range ± c. Resolution: w ≥ h/2 for every axis of spacing h (a Gaussian sampled at spacing 2w,
    or bins of width 2c, still see every particle); periodic resolved axes must be at least 2c plus
    the longest branch vector long, so that each contact has one image within reach.
    """
    f0 = frames[0]
    c = plan.cutoff
    pos = _resolved(plan, f0.x)
    for k, ax in enumerate(plan.grid.axes):
        if plan.cyl:
            lo_box, hi_box = 0.0, math.inf
        else:
            a = plan.dims[k]
            per = bool(f0.periodic[a])
            lo_box = f0.lower[a] - (0.0 if per else c)
            hi_box = f0.upper[a] + (0.0 if per else c)
        tol = 1e-12 * max([1.0] + [abs(v) for v in (lo_box, hi_box) if math.isfinite(v)])
        if ax.start < lo_box - tol or ax.stop > hi_box + tol:
            what = "periodic box" if (not plan.cyl and f0.periodic[plan.dims[k]]) else "box ± the kernel cutoff"
            raise ValueError(f"grid axis {ax.name} = {ax.start:g}:{ax.stop:g} lies outside the data: "
                             f"allowed {ax.name} ∈ [{lo_box:g}, {hi_box:g}] (the {what}, c = {c:g})")
        if f0.n:
            pmin, pmax = float(pos[:, k].min()), float(pos[:, k].max())
            if ax.stop < pmin - c or ax.start > pmax + c:
                raise ValueError(f"grid axis {ax.name} = {ax.start:g}:{ax.stop:g} lies outside the data: the "
                                 f"particles span {ax.name} ∈ [{pmin:g}, {pmax:g}] and the kernel reaches "
                                 f"c = {c:g} beyond them")
        h = ax.spacing
        if math.isfinite(h) and plan.width < MIN_WIDTH_PER_SPACING * h * (1.0 - 1e-12):
            cut = "std" if plan.kernel == "gaussian" else "cutoff"
            raise ValueError(f"width = {plan.width:g} is below the resolution of the grid: axis {ax.name} has "
                             f"spacing h = {h:g}, and the kernel needs width >= h/2 = {0.5 * h:g} "
                             f"({plan.kernel}: width = {cut}); use more points ({ax.name} count >= "
                             f"{int(math.ceil((ax.stop - ax.start) / (2 * plan.width))) + 1}) or a wider kernel")
        if plan.periodic3[k]:
            bmax = 0.0
            for fr in frames:
                if fr.contacts is not None and len(fr.contacts["branch"]):
                    col = 2 if plan.cyl else plan.dims[k]
                    bmax = max(bmax, float(np.abs(fr.contacts["branch"][:, col]).max()))
            need = 2.0 * c + bmax
            if plan.box3[k] < need:
                raise ValueError(f"width = {plan.width:g} is too wide for the periodic axis {ax.name} of length "
                                 f"{plan.box3[k]:g}: 2c + the longest branch vector = {need:g} must fit "
                                 f"(c = {c:g}); use width <= {(plan.box3[k] - bmax) / 2 / (c / plan.width):g}")
