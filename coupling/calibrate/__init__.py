"""Calibration of the anisotropic law (``continuum.constitutive``) on element-test curves.

``calibrate_data(csv, out, dim, leave_out, force)`` is ``grainbridge calibrate --data``: read the
curves (``data``), fit the six parameters with uncertainties (``fit``), fit again without one mode
and predict it, write params.toml, report.md and the PNGs (``report``). ``example`` writes an example
CSV from the law itself. The equations, the fit and its uncertainty: docs/constitutive.md.
"""
from __future__ import annotations

from pathlib import Path

from continuum.constitutive.law import check_dim

from .data import CurveData, Curves, read_curves
from .fit import Fit, check_substeps, fit_curves, prediction_error
from .report import read_params, write_report

__all__ = ["calibrate_data", "read_curves", "fit_curves", "read_params", "Fit", "Curves", "CurveData",
           "check_out"]


def check_out(out, force: bool) -> Path:
    """--out: a folder, made if missing; an existing non-empty one only with --force."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out = {str(out)!r} is an existing file; give a folder (it is made if missing)")
    if p.is_dir() and any(p.iterdir()) and not force:
        raise ValueError(f"--out = {str(out)!r} is not empty (an earlier calibration?); give another folder, "
                         f"or --force to write over it")
    return p


def _leave_out_mode(curves, leave_out):
    modes = sorted({c.mode for c in curves})
    if leave_out in (None, "auto"):
        return modes[-1] if len(modes) >= 2 else None
    if str(leave_out).lower() == "none":
        return None
    try:
        m = int(leave_out)
    except ValueError:
        raise ValueError(f"--leave-out = {leave_out!r}: allowed a mode of the data "
                         f"({', '.join(map(str, modes))}) or none") from None
    if m not in modes:
        raise ValueError(f"--leave-out = {leave_out!r}: allowed a mode of the data ({', '.join(map(str, modes))}) or none")
    if len(modes) < 2:
        raise ValueError(f"--leave-out = {leave_out!r}: the data hold mode {m} only; nothing would be left to fit")
    return m


def calibrate_data(data, out, dim: int = 2, leave_out=None, force: bool = False, log=None,
                   substeps: int = 1) -> dict:
    """Fit the law to the curves CSV ``data`` and write the results into the folder ``out``.
    Returns {fit, loo_mode, loo_fit, predictions, paths, curves}."""
    say = log or (lambda m: None)
    dim = check_dim(dim)
    substeps = check_substeps(substeps)
    outp = check_out(out, force)
    curves = read_curves(data)                         # every input checked before any output
    mode = _leave_out_mode(curves.curves, leave_out)
    for n, why in curves.dropped:
        say(f"line {n}: dropped ({why})")
    say(f"{len(curves.curves)} curve(s): " + ", ".join(f"{c.label} ({len(c)} rows)" for c in curves.curves))
    fit = fit_curves(curves.curves, dim, log=say, substeps=substeps)
    loo = None
    if mode is not None:
        rest = [c for c in curves.curves if c.mode != mode]
        try:
            lfit = fit_curves(rest, dim, log=lambda m: say(f"without mode {mode}: {m}"), substeps=substeps)
            kept = {id(p.curve) for p in fit.used}
            preds = [prediction_error(lfit, c, dim) for c in curves.curves if c.mode == mode and id(c) in kept]
            loo = (mode, lfit, preds)
        except ValueError as e:                        # nothing left to fit without that mode
            say(f"no validation fit without mode {mode}: {e}")
    outp.mkdir(parents=True, exist_ok=True)
    paths = write_report(outp, curves, fit, loo, dim, Path(data).name)
    return dict(fit=fit, loo_mode=mode, loo_fit=loo[1] if loo else None, predictions=loo[2] if loo else [],
                paths=paths, curves=curves)

