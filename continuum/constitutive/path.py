"""Loading paths and the material-point driver of the anisotropic law (``law``).

A loading path is a sequence of :class:`Segment`\\ s. Each segment holds two *controls* for a number
of steps; a control names one quantity of the box's eigen-system and is

* strain-controlled — ``eps_v``, ``gamma``, ``e1`` or ``e2`` — with the total change over the
  segment, applied in equal increments; or
* stress-controlled — ``p``, ``tau``, ``sigma1`` or ``sigma2`` — with the value to reach at the end
  of the segment, approached linearly from its value at the segment's start (constant: held).

``e2`` and ``sigma2`` are the lateral direction (in 3D the two equal lateral ones, e2 = e3). Every
quantity is a linear combination of (ε_v, γ) or of (p, τ) (``COEFFICIENTS``, from the maps of
``law``). This is the description the DEM element test uses too: one loading path, two scales.

The modes of the bi-axial box (Magnanimo & Luding 2011), by :func:`mode_path`:

====  ===================================  ===============================
mode  what                                 controls
====  ===================================  ===============================
0     isotropic compression                ``eps_v`` driven, ``gamma`` = 0
1     uni-axial (lateral strain fixed)     ``e1`` driven, ``e2`` = 0
2     deviatoric, constant volume          ``eps_v`` = 0, ``gamma`` driven
3     bi-axial, controlled side stress     ``e1`` driven, ``sigma2`` held
4     isobaric                             ``p`` held, ``gamma`` driven
====  ===================================  ===============================

Monotonic: one segment. Cyclic: ``cycles`` times the driven strain goes +a, −2a, +a (from 0 to a,
to −a, back to 0), so every cycle ends where it began and the drift of the other strain per cycle
is the ratcheting.

The driver (:func:`drive`) integrates a path with the explicit increments of ``law.increment``.
Within one increment the law is linear in (dε_v, dγ) for a fixed sign of dγ (``law.tangent``), so
the two controls are two linear equations, solved exactly: a strain control c·dε = δ; a stress
control c·(σ + M dε) = target. The sign of dγ is tried as in the previous step first, then the
other; a stress target is then met to round-off at every step. The explicit step is first-order
accurate in the step size: halving the steps halves the error of the curves (the tests measure it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple

import numpy as np

from .law import Params, State, _num, check_dim, initial_state, principal_stress

__all__ = ["Segment", "Curve", "COEFFICIENTS", "STRAINS", "STRESSES", "MODES", "mode_path", "drive",
           "drive_steps", "run_path"]

STRAINS = ("eps_v", "gamma", "e1", "e2")
STRESSES = ("p", "tau", "sigma1", "sigma2")

#: each quantity as c·(ε_v, γ) or c·(p, τ), per dimension (law's module docstring)
COEFFICIENTS = {
    2: {"eps_v": (1.0, 0.0), "gamma": (0.0, 1.0), "e1": (0.5, 0.5), "e2": (0.5, -0.5),
        "p": (1.0, 0.0), "tau": (0.0, 1.0), "sigma1": (1.0, 1.0), "sigma2": (1.0, -1.0)},
    3: {"eps_v": (1.0, 0.0), "gamma": (0.0, 1.0), "e1": (1.0 / 3.0, 2.0 / 3.0), "e2": (1.0 / 3.0, -1.0 / 3.0),
        "p": (1.0, 0.0), "tau": (0.0, 1.0), "sigma1": (1.0, 4.0 / 3.0), "sigma2": (1.0, -2.0 / 3.0)},
}

MODES = {0: "isotropic", 1: "uni-axial", 2: "deviatoric (constant volume)",
         3: "bi-axial (controlled side stress)", 4: "isobaric (p constant)"}


@dataclass(frozen=True)
class Segment:
    """Two controls held for ``steps`` increments: {name: total change (strain) or end value (stress)}."""
    controls: Mapping[str, float]
    steps: int

    def __post_init__(self):
        c = dict(self.controls)
        if len(c) != 2:
            given = ", ".join(f"{k!r}: {_num(v)}" for k, v in c.items())
            raise ValueError(f"Segment: controls = {{{given}}}: need exactly two "
                             f"(one of {', '.join(STRAINS + STRESSES)} each)")
        for k, v in c.items():
            if k not in STRAINS + STRESSES:
                raise ValueError(f"Segment: control {k!r}: allowed {', '.join(STRAINS + STRESSES)}")
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise ValueError(f"Segment: {k} = {_num(v)}: must be a finite number")
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) or self.steps < 1:
            raise ValueError(f"Segment: steps = {self.steps!r}: must be an integer >= 1")
        object.__setattr__(self, "controls", {k: float(v) for k, v in c.items()})


class Curve(NamedTuple):
    """A driven path: one entry per state (the start and every step)."""
    eps_v: np.ndarray
    gamma: np.ndarray
    p: np.ndarray
    tau: np.ndarray
    A: np.ndarray
    s: np.ndarray


def mode_path(mode: int, amplitude: float, steps: int, dim: int = 2, cycles: int = 0,
              p: float | None = None, side: float | None = None) -> list[Segment]:
    """The segments of one mode (table in the module docstring).

    amplitude  the driven strain's change (ε_v for mode 0, e1 for 1 and 3, γ for 2 and 4);
               monotonic: over the whole path; cyclic: the cycle's amplitude a
    steps      increments per amplitude a (a cycle has 4·steps)
    cycles     0: monotonic; n ≥ 1: n cycles +a, −2a, +a
    p          mode 4: the pressure held (required)
    side       mode 3: the lateral stress held (required)
    """
    check_dim(dim)
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}: allowed {', '.join(f'{k} ({v})' for k, v in MODES.items())}")
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 0:
        raise ValueError(f"cycles = {cycles!r}: must be an integer >= 0 (0: monotonic)")
    if not (isinstance(amplitude, (int, float, np.integer, np.floating)) and math.isfinite(amplitude)) or amplitude == 0:
        raise ValueError(f"amplitude = {_num(amplitude)}: must be a finite non-zero number")
    if mode == 4 and p is None:
        raise ValueError("mode 4 (isobaric): give p, the pressure held")
    if mode == 3 and side is None:
        raise ValueError("mode 3 (bi-axial): give side, the lateral stress held")
    driven, other, ov = {0: ("eps_v", "gamma", 0.0), 1: ("e1", "e2", 0.0), 2: ("gamma", "eps_v", 0.0),
                         3: ("e1", "sigma2", side), 4: ("gamma", "p", p)}[mode]
    if cycles == 0:
        return [Segment({driven: amplitude, other: ov}, steps)]
    out = []
    for _ in range(cycles):
        for f, n in ((1.0, steps), (-2.0, 2 * steps), (1.0, steps)):
            out.append(Segment({driven: f * amplitude, other: ov}, n))
    return out


def _solve(M, rows, rhs):
    """(dε_v, dγ) from two rows: strain rows c·dε = b, stress rows (c M)·dε = b (None if singular)."""
    (c0, st0), (c1, st1) = rows
    if st0:
        a00, a01 = c0[0] * M[0][0] + c0[1] * M[1][0], c0[0] * M[0][1] + c0[1] * M[1][1]
    else:
        a00, a01 = c0
    if st1:
        a10, a11 = c1[0] * M[0][0] + c1[1] * M[1][0], c1[0] * M[0][1] + c1[1] * M[1][1]
    else:
        a10, a11 = c1
    det = a00 * a11 - a01 * a10
    if not (abs(det) > 1e-300 and math.isfinite(det)):
        return None
    return ((rhs[0] * a11 - a01 * rhs[1]) / det, (a00 * rhs[1] - rhs[0] * a10) / det)


def _float_moduli(p, params):
    B, G = params.B, params.G
    if params.n_B or params.n_G:
        x = p / params.p_ref
        if x < 0.0:
            return math.nan, math.nan
        if params.n_B:
            B = B * x ** params.n_B
        if params.n_G:
            G = G * x ** params.n_G
    return B, G


def _ratio(p, tau):
    if p > 0.0:
        return tau / p
    return 0.0 if (p == 0.0 and tau == 0.0) else math.nan


def drive_steps(params: Params, dim: int, start: State, names, values) -> Curve:
    """Integrate a path given per step: ``names`` the two controls, ``values`` two arrays of one
    entry per step — the increment of a strain control, the value after the step of a stress
    control. The data-driven form (the calibration replays a measured curve's controls with it).

    Returns the :class:`Curve` (start and one state per step). Non-finite states (NaN from p ≤ 0
    under shear, or overflow) are carried as NaN from where they arise: check the result.
    """
    d = check_dim(dim)
    coef = COEFFICIENTS[d]
    (n1, n2) = names
    v1 = np.asarray(values[0], dtype=float)
    v2 = np.asarray(values[1], dtype=float)
    if v1.shape != v2.shape or v1.ndim != 1:
        raise ValueError(f"values: two 1-D arrays of one length needed, got shapes {v1.shape} and {v2.shape}")
    v1, v2 = v1.tolist(), v2.tolist()
    stress = [n in STRESSES for n in (n1, n2)]
    if n1 == n2 or any(n not in coef for n in (n1, n2)):
        raise ValueError(f"controls ({n1!r}, {n2!r}): two different ones of {', '.join(STRAINS + STRESSES)}")
    rows = [(coef[n1], stress[0]), (coef[n2], stress[1])]
    n = len(v1)
    out = []
    ev, g, p, tau, A = (float(x) for x in start)
    sm, am, bA = params.s_max, params.A_max, params.beta_A
    const = not (params.n_B or params.n_G)
    B, G = params.B, params.G
    dB = d * B
    strain_only = not any(stress)
    if strain_only:                              # two strain controls: the increments directly
        (a00, a01), (a10, a11) = coef[n1], coef[n2]
        det = a00 * a11 - a01 * a10
        if det == 0.0:
            raise ValueError(f"controls ({n1!r}, {n2!r}): not independent")
        x1, x2 = np.asarray(v1), np.asarray(v2)
        devs = ((x1 * a11 - a01 * x2) / det).tolist()
        dgs = ((a00 * x2 - x1 * a10) / det).tolist()
    sign = 1.0
    for k in range(n + 1):
        if p > 0.0:
            s = tau / p
        elif p == 0.0 and tau == 0.0:
            s = 0.0
        else:
            s = math.nan
        out.append((ev, g, p, tau, A, s))
        if k == n:
            break
        if not const:
            B, G = _float_moduli(p, params)
            dB = d * B
        if strain_only:
            dev, dg = devs[k], dgs[k]
        else:
            rhs = [v - (c[0] * p + c[1] * tau) if is_stress else v
                   for (c, is_stress), v in zip(rows, (v1[k], v2[k]))]
            sol = None
            for sg in (sign, -sign):
                S = 1.0 - s / (sg * sm)
                trial = _solve(((dB, A * S), (A, 2.0 * G * S)), rows, rhs)
                if trial is None:
                    continue
                if trial[1] == 0.0 or (trial[1] > 0.0) == (sg > 0.0):
                    sol = trial
                    sign = sg if trial[1] != 0.0 else sign
                    break
                if sol is None or abs(trial[1]) < abs(sol[1]):
                    sol = trial        # no consistent sign (a step across dγ = 0): the smaller dγ
            if sol is None:
                out += [(math.nan,) * 6] * (n - k)
                break
            dev, dg = sol
        S = 1.0 + s / sm if dg < 0.0 else 1.0 - s / sm        # s_max with the sign of dγ
        dp = dB * dev + A * S * dg
        dtau = A * dev + 2.0 * G * S * dg
        A = A + bA * ((am if dg >= 0.0 else -am) - A) * abs(dg)
        ev, g, p, tau = ev + dev, g + dg, p + dp, tau + dtau
        if not (math.isfinite(p) and math.isfinite(tau) and math.isfinite(A)):
            out += [(math.nan,) * 6] * (n - k)
            break
    out = np.array(out).T
    return Curve(*out)


def drive(params: Params, dim: int, segments, start: State | None = None) -> Curve:
    """Integrate a path given as segments from ``start`` (default: the unloaded state, A = A0)."""
    d = check_dim(dim)
    if start is None:
        start = initial_state(params)
    segments = list(segments)
    if not segments:
        raise ValueError("segments: empty; need at least one Segment")
    curves = []
    st = start
    for seg in segments:
        names = tuple(seg.controls)
        vals = []
        for nm in names:
            v = seg.controls[nm]
            if nm in STRAINS:
                vals.append(np.full(seg.steps, v / seg.steps))
            else:
                c = COEFFICIENTS[d][nm]
                now = c[0] * st.p + c[1] * st.tau
                vals.append(now + (v - now) * np.arange(1, seg.steps + 1) / seg.steps)
        cv = drive_steps(params, d, st, names, vals)
        curves.append(cv if not curves else Curve(*(x[1:] for x in cv)))
        st = State(cv.eps_v[-1], cv.gamma[-1], cv.p[-1], cv.tau[-1], cv.A[-1])
    return Curve(*(np.concatenate(parts) for parts in zip(*curves)))


def run_path(params: Params, dim: int, mode: int, amplitude: float, steps: int, cycles: int = 0,
             p0: float = 0.0, tau0: float = 0.0, side: float | None = None) -> Curve:
    """One mode from the state (p0, τ0) with A = A0: :func:`mode_path` then :func:`drive`.
    Mode 4 holds p0, mode 3 holds the lateral stress of the start (``side`` overrides it)."""
    d = check_dim(dim)
    params.check_stable(d)
    if side is None and mode == 3:
        side = float(principal_stress(p0, tau0, d)[1])
    segs = mode_path(mode, amplitude, steps, d, cycles, p=p0 if mode == 4 else None, side=side)
    return drive(params, d, segs, initial_state(params, p0=p0, tau0=tau0))

