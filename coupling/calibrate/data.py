"""Element-test curves: the CSV of ``grainbridge calibrate --data`` and the loading path each curve
was run on.

The CSV has the columns ``mode, step, eps_v, gamma, p, tau`` (named exactly so; other columns are
ignored and named in the report): the mode (0–4, as in ``continuum.constitutive.path``), the step
number, volumetric and deviatoric strain (compression positive) and isotropic and deviatoric stress
in the eigen-system, in the conventions of ``continuum.constitutive.law`` (stresses in any one
unit). Consecutive rows of one mode with increasing step form one curve; a new curve starts where
the mode changes or the step does not increase. An optional column ``label`` names the curves (the
element test each row came from, as ``grainbridge calibrate CONFIG.toml`` writes it): a new curve
also starts where it changes, and the curve takes it as its label (else ``mode M #k``). A row with
an empty, NaN or infinite value is reported (line number) and dropped.

Which path a curve ran on is read from its mode and checked on the curve (:func:`infer_controls`):
a mode that holds a stress (3: the lateral σ2, 4: p) is replayed with that stress held at its mean
value, when the curve bears it out (standard deviation below 2 % of the curve's mean p); any other
curve is replayed with both its measured strains.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from continuum.constitutive.path import COEFFICIENTS, MODES

COLUMNS = ("mode", "step", "eps_v", "gamma", "p", "tau")
#: the optional column naming each row's curve
LABEL = "label"
#: the conjugate of each control: what the model predicts where the control is given
CONJUGATE = {"eps_v": "p", "gamma": "tau", "e1": "sigma1", "e2": "sigma2",
             "p": "eps_v", "tau": "gamma", "sigma1": "e1", "sigma2": "e2"}
#: relative standard deviation (of the curve's mean |p|) under which a stress counts as held
HELD = 0.02
#: fewest rows a curve needs to be fitted
MIN_ROWS = 5


@dataclass
class CurveData:
    """One measured curve (rows in step order)."""
    mode: int
    label: str
    first_line: int
    step: np.ndarray
    eps_v: np.ndarray
    gamma: np.ndarray
    p: np.ndarray
    tau: np.ndarray
    dropped: list = field(default_factory=list)   # line numbers of dropped NaN rows

    def __len__(self):
        return len(self.step)

    def quantity(self, name: str, dim: int) -> np.ndarray:
        """Any control quantity (eps_v, gamma, e1, e2, p, tau, sigma1, sigma2) of the rows."""
        c = COEFFICIENTS[dim][name]
        if name in ("eps_v", "gamma", "e1", "e2"):
            return c[0] * self.eps_v + c[1] * self.gamma
        return c[0] * self.p + c[1] * self.tau


@dataclass
class Curves:
    """What the CSV held: the curves, the dropped rows and the ignored columns."""
    curves: list
    dropped: list            # (line, reason)
    ignored_columns: list
    source: str


def _cell(v: str, line: int, col: str, path) -> float:
    s = v.strip()
    if s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise ValueError(f"{path}: line {line}, column {col} = {s!r}: not a number "
                         f"(empty, nan or inf mark a missing value)") from None


def read_curves(path) -> Curves:
    """Read the curves CSV (module docstring); a ValueError names what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--data {str(path)!r}: no such file")
    with open(path, newline="", encoding="utf-8-sig") as f:       # -sig: a spreadsheet's byte-order mark
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty; need a header {', '.join(COLUMNS)} and rows")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; the header is {', '.join(header)!s}, "
                         f"need exactly the columns {', '.join(COLUMNS)}")
    idx = [header.index(c) for c in COLUMNS]
    lab = header.index(LABEL) if LABEL in header else None
    ignored = [h for h in header if h not in COLUMNS and h != LABEL]
    recs, dropped = [], []
    for n, row in enumerate(rows[1:], start=2):
        if not any(x.strip() for x in row):
            continue
        if len(row) < len(header):
            raise ValueError(f"{path}: line {n} has {len(row)} values for {len(header)} columns")
        vals = [_cell(row[i], n, c, path) for i, c in zip(idx, COLUMNS)]
        bad = [c for c, v in zip(COLUMNS, vals) if not math.isfinite(v)]
        if bad:
            dropped.append((n, f"{', '.join(bad)} not finite"))
            continue
        mode = vals[0]
        if mode != int(mode) or int(mode) not in MODES:
            raise ValueError(f"{path}: line {n}, mode = {row[idx[0]].strip()}: allowed "
                             f"{', '.join(str(m) for m in MODES)}")
        recs.append((n, int(mode), *vals[1:], row[lab].strip() if lab is not None else ""))
    if not recs:
        raise ValueError(f"{path}: no finite rows" + (f" ({len(dropped)} dropped)" if dropped else ""))
    curves, start = [], 0
    for i in range(1, len(recs) + 1):
        if (i == len(recs) or recs[i][1] != recs[i - 1][1] or recs[i][2] <= recs[i - 1][2]
                or recs[i][-1] != recs[i - 1][-1]):
            block = np.array([r[2:-1] for r in recs[start:i]], dtype=float)
            first, last = recs[start][0], recs[i - 1][0]
            curves.append(CurveData(recs[start][1], recs[start][-1], first, block[:, 0], block[:, 1],
                                    block[:, 2], block[:, 3], block[:, 4],
                                    [ln for ln, _ in dropped if first <= ln <= last]))
            start = i
    for c in curves:                                  # unlabelled: by mode
        c.label = c.label or f"mode {c.mode}"
    count = {}
    for c in curves:
        count[c.label] = count.get(c.label, 0) + 1
    seen = {}
    for c in curves:                                  # a label twice: numbered
        seen[c.label] = seen.get(c.label, 0) + 1
        if count[c.label] > 1:
            c.label = f"{c.label} #{seen[c.label]}"
    return Curves(curves, dropped, ignored, str(path))


#: the controls each mode is run with (continuum.constitutive.path.mode_path); a strain-controlled
#: curve is replayed with both measured strains
MODE_CONTROLS = {0: ("eps_v", "gamma"), 1: ("eps_v", "gamma"), 2: ("eps_v", "gamma"),
                 3: ("e1", "sigma2"), 4: ("gamma", "p")}


def infer_controls(c: CurveData, dim: int) -> tuple:
    """The two controls of a curve's path, as (names, why): its mode's (``MODE_CONTROLS``) when the
    curve bears them out — a held stress varies by less than 2 % of the mean p (standard deviation) —
    and otherwise, or for a strain-controlled mode, both measured strains replayed."""
    names = MODE_CONTROLS[c.mode]
    scale = max(float(np.mean(np.abs(c.p))), 1e-300)
    held = [n for n in names if n in ("p", "tau", "sigma1", "sigma2")]
    if not held:
        return names, "eps_v and gamma as measured (strain-controlled)"
    rel = float(np.std(c.quantity(held[0], dim))) / scale
    driven = [n for n in names if n not in held][0]
    if rel < HELD:
        return names, f"{held[0]} held (std {rel:.2%} of the mean p), {driven} as measured"
    return (("eps_v", "gamma"), f"mode {c.mode} holds {held[0]}, but it varies by {rel:.1%} of the mean p: "
                                f"replayed with eps_v and gamma as measured")


def screen(c: CurveData):
    """Why a curve cannot be fitted (too short; diverged), or None."""
    if len(c) < MIN_ROWS:
        return f"{len(c)} finite rows (need {MIN_ROWS})"
    for name in ("p", "tau"):
        x = np.abs(getattr(c, name))
        ref = float(np.median(np.abs(c.p[: max(2, len(c) // 4)])))
        if ref > 0 and float(np.max(x)) > 1e4 * ref:
            return f"{name} diverges (max |{name}| {float(np.max(x)):.3g} against {ref:.3g} at its start)"
    for name in ("eps_v", "gamma"):
        if float(np.max(np.abs(getattr(c, name)))) > 1.0:
            return f"{name} exceeds 1 (not a small-strain element test, or diverged)"
    if float(np.min(c.p)) <= 0.0:
        return "p ≤ 0 in a row (no tension in this law)"
    return None
