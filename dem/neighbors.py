"""Neighbour search: linked cells, the hierarchical grid, brute force — one list, three methods.

Every method builds the same half Verlet list (CSR rows i < j sorted by j, minimum-image shifts, a
pair listed when |x_i − x_j| < a_i + a_j + skin); they differ only in cost (docs/neighbors.md):

``"cells"``   linked cells of edge ≥ 2 a_max + skin (:mod:`dem._kernels.cells`). Best for
              narrow size distributions; with a wide one a cell holds (a_max/a_min)^d small
              particles and every small particle tests them all.
``"hgrid"``   the hierarchical grid of Ogarko & Luding (2012), levels of cells by particle size
              (:mod:`dem._kernels.hgrid`); cost ~ monodisperse linked cells at any size ratio.
``"brute"``   every pair tested, O(N²): for verification and tiny scenes (the hierarchical-grid
              kernel with a single level of one cell).
``"auto"``    ``"cells"`` when a_max < :data:`AUTO_MIN_RATIO` a_min; otherwise ``"hgrid"`` when
              the cost model (:func:`cells_cost`, :func:`hgrid_cost`) predicts it at least
              :data:`AUTO_SPEEDUP` times faster than linked cells, else ``"cells"`` (so a
              monodisperse or narrow scene always gets linked cells).

Public API
----------
``plan(radius, skin, L, dimension, method="auto") -> NeighborPlan``     the method and its levels
``build_list(x, radius, skin, lo, L, periodic, dimension, method="auto", threads=1)``
``check_method(value, key="method") -> str``                             validates a method name
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import jit
from ._kernels import cells as kcells
from ._kernels import hgrid as khgrid

METHODS = ("auto", "cells", "hgrid", "brute")
#: "auto" takes the hierarchical grid when the cost model predicts it this many times faster
AUTO_SPEEDUP = 1.5
#: below this size ratio a_max/a_min "auto" takes linked cells without evaluating the model (the
#: hierarchical grid never wins there: the measured break-even is near 1:3)
AUTO_MIN_RATIO = 2.0
#: ratios of successive level sizes tried by the planner (the cost model picks the best)
LEVEL_RATIOS = (1.6, 2.0, 2.5, 3.0, 4.0, 6.0, 10.0, math.inf)
#: cost-model constants per dimension, in units of one distance test of the linked-cell loop
#: (~3.8 ns in 3D, ~2.8 ns in 2D here): (per particle of a linked-cell build (binning, sorted copy,
#: CSR); per distance test, per visited (level, cell) (hash lookup) and per particle of a
#: hierarchical-grid build). Least-squares fits to measured build times,
#: ``benchmarks/hgrid_poly.py --calibrate [--dim 2]`` (2-core Xeon, 2026-12-12; the model then
#: predicts each of 10 populations' build time to ~10 % in 3D, ~15 % in 2D; docs/neighbors.md)
COST_CONSTANTS = {3: (56.0, 4.1, 3.7, 25.0), 2: (32.0, 2.6, 3.8, 78.0)}


def check_method(value, key: str = "method") -> str:
    """``value`` if it is one of :data:`METHODS`, else ValueError naming key, value, choices."""
    if not isinstance(value, str) or value not in METHODS:
        allowed = ", ".join(f'"{m}"' for m in METHODS)
        raise ValueError(f"{key} = {value!r} is not an allowed neighbour-search method; allowed: "
                         f"{allowed}")
    return value


@dataclass(frozen=True)
class NeighborPlan:
    method: str                          # "cells", "hgrid" or "brute" (never "auto")
    level_size: Optional[np.ndarray]     # cell edges of the levels (None for "cells")
    cost_cells: float                    # predicted cost of a build, linked cells [tests]
    cost_hgrid: float                    # predicted cost of a build, hierarchical grid [tests]
    requested: str = "auto"

    @property
    def kernel_arg(self) -> Optional[np.ndarray]:
        """What the compiled step loops take: None (linked cells) or the level sizes."""
        return self.level_size


def _box(L, dimension):
    L = np.asarray(L, dtype=float)[:dimension]
    return L, float(np.prod(L))


def cells_terms(radius, skin: float, L, dimension: int) -> tuple[float, float]:
    """(distance tests, particles) of one linked-cell build: tests = N ρ Π_a (k_a c_a) / 2 with
    ρ = N/V, c_a the cell edge (≥ 2 a_max + skin) and k_a = min(3, cells along a) the stencil."""
    n = len(radius)
    if n < 2:
        return 0.0, float(n)
    Ld, V = _box(L, dimension)
    cut = 2.0 * float(np.max(radius)) + skin
    nc = np.maximum(1, np.floor(Ld / cut))
    cs = Ld / nc
    span = np.prod(np.minimum(3, nc) * cs)
    return 0.5 * n * (n / V) * span, float(n)


def cells_cost(radius, skin: float, L, dimension: int) -> float:
    """Predicted cost of one linked-cell build [distance tests of the linked-cell loop]."""
    tests, n = cells_terms(radius, skin, L, dimension)
    return tests + COST_CONSTANTS[dimension][0] * n


def hgrid_terms(radius, skin: float, L, dimension: int, level_size) -> tuple[float, float, float]:
    """(distance tests, visited cells, particles) of one hierarchical-grid build: for a particle p
    on level h and each level l ≥ h, ρ_l Π_a min(2 e + c_l, L_a) tests and Π_a min(2 e / c_l + 1,
    n_l,a) cells (both halved on l = h: the half stencil), e = a_p + a_max,l + skin (an interval
    of length 2e overlaps 2e/c + 1 cells of edge c on average)."""
    radius = np.asarray(radius, dtype=float)
    n = len(radius)
    if n < 2:
        return 0.0, 0.0, float(n)
    Ld, V = _box(L, dimension)
    sizes = np.asarray(level_size, dtype=float)
    lev = _levels(radius, skin, sizes)
    tests = 0.0
    visits = 0.0
    for l in range(len(sizes)):
        on = lev == l
        nl = int(on.sum())
        if nl == 0:
            continue
        rmax = float(radius[on].max())
        nc = np.maximum(1, np.floor(Ld / sizes[l])) if np.isfinite(sizes[l]) else np.ones(dimension)
        cs = Ld / nc
        src = lev <= l
        e = radius[src][:, None] + rmax + skin
        half = np.where(lev[src] == l, 0.5, 1.0)
        tests += float(np.sum(half * (nl / V) * np.prod(np.minimum(2 * e + cs, Ld), axis=1)))
        visits += float(np.sum(half * np.prod(np.minimum(2 * e / cs + 1, nc), axis=1)))
    return tests, visits, float(n)


def hgrid_cost(radius, skin: float, L, dimension: int, level_size) -> float:
    """Predicted cost of one hierarchical-grid build [distance tests of the linked-cell loop]."""
    tests, visits, n = hgrid_terms(radius, skin, L, dimension, level_size)
    _, a_test, a_cell, a_part = COST_CONSTANTS[dimension]
    return a_test * tests + a_cell * visits + a_part * n


def _levels(radius, skin, sizes):
    """NumPy twin of dem._kernels.hgrid.levels_of (no compilation for planning)."""
    return np.minimum(np.searchsorted(sizes, 2.0 * radius + skin, side="left"), len(sizes) - 1)


def level_sizes(radius, skin: float, ratio: float) -> np.ndarray:
    """Levels for a size ratio q between successive levels: particles binned by their extent
    e = 2a + skin in [e_min q^k, e_min q^(k+1)); each non-empty bin becomes a level whose cell
    edge is its largest extent (so no level is larger than its particles need). q = inf: one
    level (linked cells on the hash grid)."""
    e = 2.0 * np.asarray(radius, dtype=float) + skin
    emin = float(e.min())
    if not math.isfinite(ratio):
        return np.array([float(e.max())])
    k = np.floor(np.log(e / emin) / math.log(ratio)).astype(np.int64)
    k = np.maximum(k, 0)
    sizes = [float(e[k == b].max()) for b in np.unique(k)]
    return np.array(sorted(sizes), dtype=float)


def plan(radius, skin: float, L, dimension: int, method: str = "auto") -> NeighborPlan:
    """The method (``"auto"`` resolved) and, for the hierarchical grid, the level sizes that
    minimise :func:`hgrid_cost` over :data:`LEVEL_RATIOS`. Radii never change during a run, so
    this runs once per simulation."""
    check_method(method)
    radius = np.asarray(radius, dtype=float)
    c_cells = cells_cost(radius, skin, L, dimension)
    if method == "brute":
        return NeighborPlan("brute", np.array([np.inf]), c_cells, float("nan"), method)
    if method == "cells" or len(radius) < 2:
        return NeighborPlan("cells", None, c_cells, float("nan"), method)
    if method == "auto" and float(radius.max()) < AUTO_MIN_RATIO * float(radius.min()):
        return NeighborPlan("cells", None, c_cells, float("nan"), method)
    best = None
    for q in LEVEL_RATIOS:
        sizes = level_sizes(radius, skin, q)
        c = hgrid_cost(radius, skin, L, dimension, sizes)
        if best is None or c < best[0]:
            best = (c, sizes)
    c_h, sizes = best
    if method == "hgrid" or c_cells > AUTO_SPEEDUP * c_h:
        return NeighborPlan("hgrid", sizes, c_cells, c_h, method)
    return NeighborPlan("cells", None, c_cells, c_h, method)


def build_list(x, radius, skin, lo, L, periodic, dimension, method="auto", threads: int = 1,
               neighbor_plan: Optional[NeighborPlan] = None):
    """Half Verlet list (ptr, nbr, shift) with the given method (any method: the same list).
    x (N, 3) unwrapped positions, lo / L / periodic of length 3 (padded in 2D)."""
    x = np.ascontiguousarray(x, dtype=float)
    radius = np.ascontiguousarray(radius, dtype=float)
    lo = np.asarray(lo, dtype=float)
    L = np.asarray(L, dtype=float)
    periodic = np.asarray(periodic, dtype=np.bool_)
    pl = neighbor_plan if neighbor_plan is not None else plan(radius, skin, L, dimension, method)
    if threads > 1:
        jit.prefer_short_spin()
    if pl.level_size is None:
        cutoff = 2.0 * float(radius.max()) + skin if len(radius) else 1.0
        f = kcells.build_list_parallel if threads > 1 else kcells.build_list
        return f(x, radius, float(skin), lo, L, periodic, cutoff, dimension)
    f = khgrid.build_list_hgrid_parallel if threads > 1 else khgrid.build_list_hgrid
    return f(x, radius, float(skin), lo, L, periodic, pl.level_size, dimension)
