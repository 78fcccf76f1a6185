"""Orchestration: frames → sums → time average (or time smoothing) → fields on the grid.

``coarse_grain(inputs, fields, kernel, width, grid, ...) -> CGResult``   fields on a grid
``coarse_grain_points(inputs, fields, points, axes, ...) -> {name: array}``   at any points
``time_weights(frame_times, times, time_width)``                        the weights in time
``CGResult``                                                            fields + grid + settings

Per output time: the sums of every frame (:mod:`coupling.cg.sums`) are combined with the time
weights, then the fields are formed from the combined sums (:mod:`coupling.cg.fields`).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .fields import FIELDS, SIGN_CONVENTION, _derive, field_closure, field_sums
from .frame import Frame
from .grid import Grid, _make_plan, _Plan, check_grid, parse_grid
from .inputs import load_frames
from .sums import _frame_sums, _strain_sums

__all__ = ["CGResult", "coarse_grain", "coarse_grain_points", "time_weights"]

log = logging.getLogger(__name__)


@dataclass
class CGResult:
    """Coarse-grained fields on a grid.

    ``fields[name]``: array of shape ([T,] *grid.shape, [3 | 3, 3]) — scalars, vectors (components
    in ``labels``: x y z, or r θ z as "r t z" for cylindrical grids) and tensors (σ[..., a, b]);
    a leading time axis when ``times`` is set (time smoothing). ``coords`` maps each resolved
    axis to its coordinates. Stress is compression-positive (``sign_convention``).
    """
    grid: Grid
    fields: dict
    kernel: str
    width: float
    cutoff: float
    nframes: int
    dimension: int
    times: Optional[np.ndarray] = None
    frame_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sign_convention: str = SIGN_CONVENTION
    left_out: list = field(default_factory=list)   # fields='all': those the input did not allow, and why

    @property
    def coords(self) -> dict:
        return self.grid.coords

    @property
    def labels(self) -> str:
        return "rtz" if self.grid.system == "cylindrical" else "xyz"

    def components(self, name: str) -> list[tuple[str, np.ndarray]]:
        """[(column name, array over the grid)] of one field: ``name``, ``name_z``, ``name_zz``.
        A 2D simulation's fields keep only their x, y (polar: r, θ) components."""
        kind = FIELDS[name][0]
        a = self.fields[name]
        lab = self.labels
        nd = 3 if self.dimension == 3 else 2
        if kind == "scalar":
            return [(name, a)]
        if kind == "vector":
            return [(f"{name}_{lab[i]}", a[..., i]) for i in range(nd)]
        pairs = [(i, j) for i in range(nd) for j in range(nd) if kind == "tensor" or j >= i]
        return [(f"{name}_{lab[i]}{lab[j]}", a[..., i, j]) for i, j in pairs]


def time_weights(frame_times: np.ndarray, times: Optional[np.ndarray], time_width: Optional[float]) -> np.ndarray:
    """(T, S) weights of the S snapshots for each output time, rows summing to 1.

    No ``time_width``: one row of equal weights 1/S (the time average). Otherwise a Gaussian in
    time, g_s(t) ∝ exp(−(t − t_s)²/(2τ²)) with τ = ``time_width`` [T], cut at 3τ and normalised
    over the snapshots (default output times: the snapshot times).
    """
    ft = np.asarray(frame_times, dtype=np.float64)
    if time_width is None:
        if times is not None:
            raise ValueError("times given without time_width: time smoothing needs time_width > 0")
        return np.full((1, len(ft)), 1.0 / len(ft))
    tau = float(time_width)
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"time_width = {time_width!r} must be > 0 [time]")
    tt = ft if times is None else np.atleast_1d(np.asarray(times, dtype=np.float64))
    dt = tt[:, None] - ft[None, :]
    w = np.where(np.abs(dt) <= 3.0 * tau, np.exp(-0.5 * (dt / tau) ** 2), 0.0)
    s = w.sum(axis=1)
    bad = np.flatnonzero(s == 0)
    if bad.size:
        raise ValueError(f"time {tt[bad[0]]:g}: no snapshot within 3·time_width = {3 * tau:g} "
                         f"(snapshots at {ft.min():g} … {ft.max():g})")
    return w / s[:, None]


#: the averaged snapshots count as steady when the kinetic energy of their first and second half
#: differ by less than this fraction of the larger, and the contact count by less than the next
STEADY_KE, STEADY_CONTACTS = 0.2, 0.05
#: below this ratio of kinetic to elastic energy a packing is quasi-static: its kinetic energy
#: decaying further (a settled pile relaxing) does not count as drift
QUASI_STATIC = 1e-3


def select_window(frames: list[Frame], t_from: Optional[float] = None, t_to: Optional[float] = None) -> list[Frame]:
    """The snapshots with ``t_from ≤ t ≤ t_to`` (None: open); a ValueError naming the snapshots'
    times when none is left."""
    if t_from is None and t_to is None:
        return frames
    lo = -np.inf if t_from is None else float(t_from)
    hi = np.inf if t_to is None else float(t_to)
    if lo > hi:
        raise ValueError(f"the time window from {lo:g} to {hi:g} is empty (from > to)")
    tol = 1e-9 * max(1.0, abs(lo) if np.isfinite(lo) else 0.0, abs(hi) if np.isfinite(hi) else 0.0)
    kept = [fr for fr in frames if lo - tol <= fr.time <= hi + tol]
    if not kept:
        t = np.array([fr.time for fr in frames])
        raise ValueError(f"no snapshot in the time window [{lo:g}, {hi:g}]: the {len(frames)} snapshots "
                         f"are at t = {t.min():g} … {t.max():g}")
    return kept


def drift(frames: list[Frame]) -> Optional[str]:
    """Why the snapshots are not a steady state to time-average, or None: the kinetic energy or
    the contact count of their first half against their second half (:data:`STEADY_KE`,
    :data:`STEADY_CONTACTS`)."""
    if len(frames) < 2:
        return None
    h = len(frames) // 2
    first, second = frames[:h], frames[len(frames) - h:]
    said = []
    if all(fr.v is not None and fr.mass is not None for fr in frames):
        ke = [float(np.mean([0.5 * np.sum(fr.mass * np.sum(fr.v ** 2, axis=1)) for fr in part]))
              for part in (first, second)]
        el = [_elastic_energy(fr) for fr in frames]
        quasi_static = all(e is not None for e in el) and max(ke) < QUASI_STATIC * float(np.mean(el))
        if max(ke) > 0 and abs(ke[1] - ke[0]) > STEADY_KE * max(ke) and not quasi_static:
            said.append(f"kinetic energy {ke[0]:.4g} → {ke[1]:.4g}")
    if all(fr.contacts is not None for fr in frames):
        nc = [float(np.mean([len(fr.contacts["force"]) for fr in part])) for part in (first, second)]
        if max(nc) > 0 and abs(nc[1] - nc[0]) > STEADY_CONTACTS * max(nc):
            said.append(f"contacts {nc[0]:.0f} → {nc[1]:.0f}")
    if not said:
        return None
    return (f"the {len(frames)} averaged snapshots (t = {frames[0].time:g} … {frames[-1].time:g}) are not "
            f"steady: {', '.join(said)} from their first half to their second. The state is still changing: "
            f"start the average later (--from T), run longer, or smooth in time (--time-width)")


def _elastic_energy(fr: Frame) -> Optional[float]:
    """½ Σ |f_n| δ over the contacts (the linear spring's energy; the scale of a packing's
    elastic energy for any law), δ from the radii and the branch vectors; None without both."""
    if fr.contacts is None or fr.radius is None:
        return None
    c = fr.contacts
    if len(c["force"]) == 0:
        return 0.0
    b = np.asarray(c["branch"], dtype=float)
    dist = np.linalg.norm(b, axis=1)
    i, j = np.asarray(c["ij"]).T
    pair = np.asarray(c.get("kind", np.zeros(len(dist))), dtype=int) == 0
    reach = fr.radius[i] + np.where(pair, fr.radius[np.where(pair, j, i)], 0.0)
    delta = np.clip(reach - dist, 0.0, None)
    fn = np.abs(np.sum(np.asarray(c["force"], dtype=float) * b, axis=1)) / np.maximum(dist, 1e-300)
    return 0.5 * float(np.sum(fn * delta))


def _allowed_fields(frames: list[Frame], plan) -> tuple[list[str], list[str]]:
    """'all': every field these snapshots and this grid allow, and those left out with why."""
    keep, left = [], []
    for nm in FIELDS:
        clo = field_closure(nm)
        if "strain" in clo and len(frames) < 2:
            left.append(f"{nm} (needs two snapshots)")
        elif "velocity_gradient" in clo and plan.nres == 0:
            left.append(f"{nm} (needs a resolved grid axis)")
        elif not all(fr.has(q) for c in clo for q in FIELDS[c][2] for fr in frames):
            missing = sorted({q for c in clo for q in FIELDS[c][2] for fr in frames if not fr.has(q)})
            left.append(f"{nm} (the input has no {', '.join(missing)})")
        else:
            keep.append(nm)
    return keep, left


def _check_fields(fields) -> list[str]:
    if isinstance(fields, str):
        fields = [f.strip() for f in fields.split(",") if f.strip()]
    fields = list(fields)
    if not fields:
        raise ValueError(f"no field requested; allowed: {', '.join(FIELDS)} (or all)")
    if fields == ["all"]:
        return ["all"]
    for f in fields:
        if f not in FIELDS:
            raise ValueError(f"field {f!r} unknown; allowed: {', '.join(FIELDS)} (or all)")
    return list(dict.fromkeys(fields))


def _compute(frames: list[Frame], names: list[str], plan: _Plan, time_width, times):
    """Check what the fields need, sum every frame, combine the sums with the time weights and
    derive the fields: ([{name: (P, ...)} per output time], snapshot times, output times or None)."""
    needs = set()
    for nm in names:
        for q in FIELDS[nm][2]:
            for fr in (frames[:1] if nm == "strain" else frames):   # strain: the reference's contacts
                fr.require(q, nm)
        needs |= field_sums(nm)
    two_frames = any("strain" in field_closure(nm) for nm in names)
    if two_frames and len(frames) < 2:
        raise ValueError("field 'strain' needs two snapshots at least (the first is the reference)")
    if "stress" in names and not all(fr.has_walls for fr in frames):
        log.warning("stress: the input carries no wall contacts (LAMMPS dumps); the total stress "
                    "lacks the wall term near walls")
    if "velocity_gradient" in names and plan.nres == 0:
        raise ValueError("field 'velocity_gradient' needs at least one resolved grid axis")
    d0 = frames[0]
    for fr in frames[1:]:
        if fr.dimension != d0.dimension or not (np.allclose(fr.lower, d0.lower) and np.allclose(fr.upper, d0.upper)
                                                and np.array_equal(fr.periodic, d0.periodic)):
            raise ValueError(f"{fr.source}: its box differs from {d0.source}'s; snapshots averaged "
                             f"together must share one box")
    ftimes = np.array([fr.time for fr in frames])
    W = time_weights(ftimes, times, time_width)
    acc = None
    for s, fr in enumerate(frames):
        S = _frame_sums(fr, plan, needs)
        if acc is None:
            acc = [{k: np.zeros_like(v) for k, v in S.items()} for _ in range(W.shape[0])]
        for t in range(W.shape[0]):
            if W[t, s] != 0.0:
                for k, v in S.items():
                    acc[t][k] += W[t, s] * v
    results = []
    for t in range(W.shape[0]):
        strain = None
        if two_frames:
            last = len(frames) - 1 if time_width is None else int(np.argmax(W[t]))
            strain = _strain_sums(frames[0], frames[max(last, 1)], plan)
        results.append(_derive(acc[t], plan, names, strain))
    return results, ftimes, (None if time_width is None else (ftimes if times is None else np.atleast_1d(times)))


def coarse_grain(inputs, fields, kernel: str = "gaussian", width: Optional[float] = None, grid=None,
                 origin: Sequence[float] = (0.0, 0.0), time_width: Optional[float] = None, times=None,
                 t_from: Optional[float] = None, t_to: Optional[float] = None,
                 **lammps_options) -> CGResult:
    """Coarse-grain snapshots onto a grid; time-average (or time-smooth) over the snapshots.

    inputs : run folder(s), .pvd/.vtu snapshots, LAMMPS dump files, Frame or Simulation objects.
    fields : names from :data:`FIELDS` (list or comma-separated string; "all").
    kernel : "gaussian" (cut at 3w), "lucy", "heaviside".  width : w [L] (Gaussian std; cutoff of
        Lucy and Heaviside); must be ≥ half the grid spacing.
    grid : "z=0:12:49" style spec (see :func:`parse_grid`); None: box averages.
    origin : (x0, y0) of the vertical axis of cylindrical grids.
    time_width, times : time smoothing (see :func:`time_weights`); default: the time average.
    t_from, t_to : only the snapshots with t_from ≤ t ≤ t_to (:func:`select_window`). A time
        average of snapshots that are not steady (:func:`drift`) logs a warning.
    lammps_options : density, dimension, dt, contacts, contact_columns (see :func:`read_lammps`).
    "all" fields: every field the snapshots and the grid allow (``CGResult.left_out`` says which not).
    """
    names = _check_fields(fields)
    if width is None:
        raise ValueError("width is required: the kernel width w [length] (e.g. half a particle diameter)")
    g = parse_grid(grid, origin)
    frames = select_window(load_frames(inputs, **lammps_options), t_from, t_to)
    plan = _make_plan(g, frames[0], kernel, width)
    check_grid(plan, frames)
    left_out: list[str] = []
    if names == ["all"]:
        names, left_out = _allowed_fields(frames, plan)
    if time_width is None and (msg := drift(frames)):
        log.warning(msg)
    results, ftimes, out_times = _compute(frames, names, plan, time_width, times)
    shape = g.shape
    fields_out = {}
    for nm in names:
        arrs = [r[nm].reshape(shape + r[nm].shape[1:]) for r in results]
        fields_out[nm] = arrs[0] if out_times is None else np.stack(arrs)
    return CGResult(grid=g, fields=fields_out, kernel=kernel, width=plan.width, cutoff=plan.cutoff,
                    nframes=len(frames), dimension=plan.dimension, times=out_times, frame_times=ftimes,
                    left_out=left_out)


def coarse_grain_points(inputs, fields, points, axes: Sequence[str], kernel: str = "gaussian",
                        width: Optional[float] = None, origin: Sequence[float] = (0.0, 0.0),
                        **lammps_options) -> dict:
    """The fields at arbitrary points (P, len(axes)) of the resolved ``axes`` (e.g. ("x", "z") or
    ("r", "z")), time-averaged over the inputs: {name: (P, ...)}. No grid-resolution check."""
    names = _check_fields(fields)
    if width is None:
        raise ValueError("width is required: the kernel width w [length]")
    spec = {a: (0.0, 1.0, 2) for a in axes}
    g = parse_grid(spec, origin)
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    if set(g.names) != set(axes) or len(axes) != pts.shape[1]:
        raise ValueError(f"points (P, {pts.shape[1]}) and axes {tuple(axes)} do not match")
    order = [list(axes).index(nm) for nm in g.names]
    frames = load_frames(inputs, **lammps_options)
    plan = _make_plan(g, frames[0], kernel, width, points=pts[:, order])
    if names == ["all"]:
        names, _ = _allowed_fields(frames, plan)
    results, _, _ = _compute(frames, names, plan, None, None)
    return results[0]
