"""Generated particle populations: size distributions, random placement, initial velocities.

A generated ``[particles]`` table (``docs/scenes.md``) is turned into arrays here. The loader
(:mod:`dem.scene`) validates the table first and calls these functions with resolved values.

Randomness comes from one seed (``[scene].seed``): ``numpy.random.SeedSequence(seed).spawn(3)``
gives three independent streams, for the sizes, the placement and the velocities
(:func:`rng_streams`). The same scene and seed give the same particles bit for bit; changing the
velocity law does not move the particles, changing the count of one stream does not change the
others.

Placement is random sequential addition (RSA): particles are placed one size class at a time,
largest first; each trial position is uniform in the region where the particle fits (inside the
domain on non-periodic axes, on the positive side of every wall) and is accepted when it overlaps
no particle placed before. Trials are vectorised in rounds (many proposals per pending particle,
the first free one wins, conflicts between winners of the same round go to the larger particle)
and checked against ``scipy.spatial.cKDTree`` trees of the placed particles, so 10^5 particles at
volume fraction 0.25 take a few seconds. When the trial budget is spent the loader gives up with a
:class:`dem.errors.SceneError` that names the count and the volume fraction.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from dem.errors import SceneError

#: Distributions of ``[particles].size`` and the keys each one takes.
SIZE_DISTRIBUTIONS = {
    "mono": ("diameter",),
    "bidisperse": ("diameters", "number_fractions"),
    "uniform-size": ("min", "max"),
    "uniform-volume": ("min", "max"),
    "lognormal": ("median", "sigma"),
}

#: Kinds of ``[particles].velocity`` and the keys each one takes (besides ``kind``).
VELOCITY_KINDS = {"maxwell": ("rms",), "rest": ()}

#: Placement methods.
PLACEMENTS = ("random",)

#: Trial positions checked per placement round (memory and speed trade-off).
_PROPOSALS_PER_ROUND = 1 << 16


def rng_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators (sizes, placement, velocities) spawned from one seed."""
    sizes, placement, velocities = np.random.SeedSequence(seed).spawn(3)
    return (np.random.default_rng(sizes), np.random.default_rng(placement),
            np.random.default_rng(velocities))


def draw_diameters(size: dict, count: int, dimension: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` diameters [length] from a resolved ``[particles].size`` table.

    mono: all ``diameter``. bidisperse: exactly round(x · count) particles of ``diameters[0]``, the
    rest ``diameters[1]``, in random order. uniform-size: d uniform in [min, max]. uniform-volume:
    d^D uniform in [min^D, max^D] (D = dimension: volume in 3D, area in 2D). lognormal:
    ln d normal with mean ln(median) and standard deviation sigma (mean d = median · exp(σ²/2)).
    """
    dist = size["distribution"]
    if dist == "mono":
        return np.full(count, float(size["diameter"]))
    if dist == "bidisperse":
        a, b = size["diameters"]
        n_a = int(round(size["number_fractions"][0] * count))
        d = np.concatenate([np.full(n_a, float(a)), np.full(count - n_a, float(b))])
        return rng.permutation(d)
    if dist == "uniform-size":
        return rng.uniform(size["min"], size["max"], count)
    if dist == "uniform-volume":
        lo, hi = size["min"] ** dimension, size["max"] ** dimension
        return rng.uniform(lo, hi, count) ** (1.0 / dimension)
    if dist == "lognormal":
        return size["median"] * np.exp(size["sigma"] * rng.standard_normal(count))
    raise SceneError(f"particles.size.distribution = \"{dist}\" is not a known distribution; "
                     f"allowed: {', '.join(repr(k) for k in SIZE_DISTRIBUTIONS)}")


def draw_velocities(velocity: dict, mass: np.ndarray, dimension: int,
                    rng: np.random.Generator) -> np.ndarray:
    """(N, dimension) velocities [length/time] from a resolved ``[particles].velocity`` table.

    rest: zeros. maxwell: Gaussian components, shifted so that the total momentum Σ m v is zero
    and scaled so that the mean over particles of |v|² equals rms² (to rounding).
    """
    n = int(mass.shape[0])
    if velocity["kind"] == "rest":
        return np.zeros((n, dimension))
    v = rng.standard_normal((n, dimension))
    v -= (mass[:, None] * v).sum(axis=0) / mass.sum()
    mean_sq = float(np.mean(np.einsum("ij,ij->i", v, v)))
    v *= velocity["rms"] / math.sqrt(mean_sq)
    return v


class PeriodicBox:
    """Coordinates for cKDTree in a domain with periodic and non-periodic axes.

    Periodic axes are folded into [0, L) with boxsize L; non-periodic axes are shifted to start
    at 0 inside a box so wide (L + 2·reach + 1) that no wrapped distance is ever within ``reach``.
    Positions must lie in [lower, upper] along non-periodic axes.
    """

    def __init__(self, lower, upper, periodic, reach: float):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.length = np.asarray(upper, dtype=np.float64) - self.lower
        self.periodic = np.asarray(periodic, dtype=bool)
        self.boxsize = np.where(self.periodic, self.length, self.length + 2.0 * reach + 1.0)

    def fold(self, x: np.ndarray) -> np.ndarray:
        t = x - self.lower
        for a in np.flatnonzero(self.periodic):
            L = self.length[a]
            col = np.mod(t[:, a], L)
            col[col >= L] = 0.0
            t[:, a] = col
        return t

    def tree(self, x: np.ndarray) -> cKDTree:
        return cKDTree(self.fold(x), boxsize=self.boxsize, balanced_tree=False, compact_nodes=False)

    def separation(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """|x_j − x_i| with the minimum image along periodic axes."""
        dx = xj - xi
        for a in np.flatnonzero(self.periodic):
            L = self.length[a]
            dx[:, a] -= L * np.round(dx[:, a] / L)
        return np.sqrt(np.einsum("ij,ij->i", dx, dx))


class _PlacedClass:
    """Placed particles of one size class, with a cKDTree rebuilt only when the class grew."""

    def __init__(self, box: PeriodicBox):
        self.box = box
        self.x: list[np.ndarray] = []
        self.r: list[np.ndarray] = []
        self._tree = None
        self._x_all = None
        self._r_all = None

    def add(self, x: np.ndarray, r: np.ndarray) -> None:
        if len(r):
            self.x.append(x)
            self.r.append(r)
            self._tree = None

    def _build(self) -> None:
        self._x_all = np.concatenate(self.x)
        self._r_all = np.concatenate(self.r)
        self._tree = self.box.tree(self._x_all)

    def overlapping(self, cand: np.ndarray, rc: np.ndarray) -> np.ndarray:
        """True for candidates (centres ``cand``, radii ``rc``) that overlap a member."""
        if not self.r:
            return np.zeros(len(rc), dtype=bool)
        if self._tree is None:
            self._build()
        rmin, rmax = float(self._r_all.min()), float(self._r_all.max())
        folded = self.box.fold(cand)
        dist, j = self._tree.query(folded, k=1, distance_upper_bound=float(rc.max()) + rmax)
        found = np.isfinite(dist)
        over = np.zeros(len(rc), dtype=bool)
        over[found] = dist[found] < rc[found] + self._r_all[j[found]]
        # The nearest centre may not be the one that overlaps when radii differ: check exactly.
        unsure = ~over & found & (dist < rc + rmax) & (rmax > rmin)
        if unsure.any():
            idx = np.flatnonzero(unsure)
            sub = cKDTree(folded[idx], boxsize=self.box.boxsize)
            pairs = sub.sparse_distance_matrix(self._tree, float(rc[idx].max()) + rmax,
                                               output_type="ndarray")
            hit = pairs["v"] < rc[idx][pairs["i"]] + self._r_all[pairs["j"]]
            over[idx[pairs["i"][hit]]] = True
        return over


def _first_come_first_kept(x: np.ndarray, r: np.ndarray, box: PeriodicBox) -> np.ndarray:
    """Keep mask for candidates that must not overlap each other: in index order, a candidate is
    dropped when it overlaps one kept before it."""
    keep = np.ones(len(r), dtype=bool)
    if len(r) < 2:
        return keep
    tree = box.tree(x)
    pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return keep
    i, j = pairs[:, 0], pairs[:, 1]
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    clash = box.separation(x[lo], x[hi]) < r[lo] + r[hi]
    lo, hi = lo[clash], hi[clash]
    order = np.lexsort((lo, hi))
    for a, b in zip(lo[order].tolist(), hi[order].tolist()):
        if keep[a] and keep[b]:
            keep[b] = False
    return keep


def volume_fraction(diameters: np.ndarray, dimension: int, lower, upper) -> float:
    """Σ particle volume / domain volume (disks: area / area)."""
    domain = float(np.prod(np.asarray(upper, float) - np.asarray(lower, float)))
    if dimension == 3:
        return float(np.sum(np.pi / 6.0 * diameters ** 3)) / domain
    return float(np.sum(np.pi / 4.0 * diameters ** 2)) / domain


def place_random(diameters: np.ndarray, dimension: int, lower: Sequence[float],
                 upper: Sequence[float], periodic: Sequence[bool],
                 walls: Sequence[tuple[Sequence[float], Sequence[float]]],
                 rng: np.random.Generator, max_trials: int | None = None,
                 surfaces: Sequence = ()) -> np.ndarray:
    """Random sequential addition of non-overlapping particles; returns (N, dimension) centres
    in the order of ``diameters``.

    Each particle lies inside the domain on non-periodic axes (lower + a ≤ x ≤ upper − a), in
    [lower, upper) on periodic axes, and at distance ≥ a on the positive side of every wall
    (``walls``: (point, unit normal) pairs of plane walls) and of every other wall (``surfaces``:
    functions giving the signed distance of centres (M, dimension) from the wall's surface,
    positive on the particles' side). Size classes (radius ratio √2) are placed largest first. ``max_trials`` (default max(2·10^6, 500 N)) bounds the number of trial positions; when
    it is spent a :class:`SceneError` names the count and the volume fraction.
    """
    d = np.asarray(diameters, dtype=np.float64)
    n = int(d.shape[0])
    radius = 0.5 * d
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    periodic = np.asarray(periodic, dtype=bool)
    out = np.zeros((n, dimension))
    if n == 0:
        return out
    phi = volume_fraction(d, dimension, lower, upper)
    budget = max(2_000_000, 500 * n) if max_trials is None else int(max_trials)

    def give_up(placed: int, trials: int, why: str) -> SceneError:
        return SceneError(
            f"particles.count = {n}: random sequential addition cannot place the particles "
            f"(volume fraction {phi:.4g} of the domain): {why}; placed {placed} of {n} after "
            f"{trials} trial positions. Lower particles.count or the sizes, or enlarge the domain.")

    if phi >= 1.0:
        raise give_up(0, 0, "the particles fill more than the domain")
    for a in np.flatnonzero(~periodic):
        if upper[a] - lower[a] < d.max():
            raise give_up(0, 0, f"a particle of diameter {d.max():.6g} does not fit between "
                                f"domain.lower[{a}] = {lower[a]!r} and domain.upper[{a}] = {upper[a]!r}")
    wall_p = np.array([w[0] for w in walls], dtype=np.float64).reshape(-1, dimension)
    wall_n = np.array([w[1] for w in walls], dtype=np.float64).reshape(-1, dimension)

    box = PeriodicBox(lower, upper, periodic, reach=float(d.max()))
    size_class = np.floor(2.0 * np.log2(radius.max() / radius) + 1e-12).astype(np.int64)
    order = np.lexsort((-radius, size_class))  # class 0 (largest) first, larger first within
    classes: dict[int, _PlacedClass] = {}
    trials = placed = 0
    start = 0
    while start < n:
        stop = start + int(np.searchsorted(size_class[order[start:]], size_class[order[start]], "right"))
        klass = classes.setdefault(int(size_class[order[start]]), _PlacedClass(box))
        pending = order[start:stop]
        per = 1
        while pending.size:
            chunk = pending[: max(1, _PROPOSALS_PER_ROUND // per)]
            rc = radius[chunk]
            m = len(chunk)
            u = rng.random((m, per, dimension))
            lo = np.where(periodic, lower, lower + rc[:, None])[:, None, :]
            width = np.where(periodic, upper - lower, upper - lower - 2.0 * rc[:, None])[:, None, :]
            cand = (lo + u * width).reshape(m * per, dimension)
            cand_r = np.repeat(rc, per)
            free = np.ones(m * per, dtype=bool)
            if len(wall_n):
                # signed distance of each candidate centre from each wall plane, (M, walls)
                s = cand @ wall_n.T - np.einsum("wk,wk->w", wall_n, wall_p)
                free &= np.all(s >= cand_r[:, None], axis=1)
            for distance in surfaces:
                free &= distance(cand) >= cand_r
            for other in classes.values():
                idx = np.flatnonzero(free)
                if idx.size:
                    free[idx[other.overlapping(cand[idx], cand_r[idx])]] = False
            trials += m * per
            free = free.reshape(m, per)
            has = free.any(axis=1)
            first = free.argmax(axis=1)
            winners = np.flatnonzero(has)
            wx = cand.reshape(m, per, dimension)[winners, first[winners]]
            keep = _first_come_first_kept(wx, rc[winners], box)
            accepted = chunk[winners[keep]]
            out[accepted] = wx[keep]
            klass.add(wx[keep], radius[accepted])
            placed += len(accepted)
            done = np.zeros(m, dtype=bool)
            done[winners[keep]] = True
            pending = np.concatenate([chunk[~done], pending[len(chunk):]])
            if pending.size and trials > budget:
                raise give_up(placed, trials, "the trial budget is spent")
            p = float(free.sum()) / free.size
            per = int(min(_PROPOSALS_PER_ROUND, math.ceil(1.0 / max(p, 1.0 / (2.0 * free.size)))))
        start = stop
    return out
