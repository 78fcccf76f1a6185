"""Calibration of the anisotropic law (``continuum.constitutive``) on element-test curves.

``calibrate_data(csv, out, dim, leave_out, force)`` is ``grainbridge calibrate --data``: read the
curves (``data``), fit the six parameters with uncertainties (``fit``), fit again without one mode
(or one labelled curve) and predict it, write params.toml, report.md and the PNGs (``report``).
``calibrate_config(config, out)`` is ``grainbridge calibrate CONFIG.toml``: it runs the DEM element
tests a config lists (``config``, ``element_tests``) and hands their curves to ``calibrate_data``.
``example`` writes an example CSV from the law itself. The equations, the fit and its uncertainty:
docs/constitutive.md; the config: docs/calibrate.md.
"""
from __future__ import annotations

from pathlib import Path

from continuum.constitutive.law import check_dim

from .data import CurveData, Curves, read_curves
from .fit import Fit, check_moduli, check_p_ref, check_substeps, fit_curves, prediction_error
from .report import read_params, read_status, write_report

__all__ = ["calibrate_data", "calibrate_config", "load_config", "read_curves", "fit_curves", "read_params",
           "read_status", "Fit", "Curves", "CurveData", "check_out"]


def calibrate_config(*args, **kw):
    """``grainbridge calibrate CONFIG.toml``: :func:`coupling.calibrate.element_tests.calibrate_config`."""
    from .element_tests import calibrate_config as run
    return run(*args, **kw)


def load_config(path):
    """Read and check a CONFIG.toml: :func:`coupling.calibrate.config.load_config`."""
    from .config import load_config as load
    return load(path)


def check_out(out, force: bool) -> Path:
    """--out: a folder, made if missing; an existing non-empty one only with --force."""
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out = {str(out)!r} is an existing file; give a folder (it is made if missing)")
    if p.is_dir() and any(p.iterdir()) and not force:
        raise ValueError(f"--out = {str(out)!r} is not empty (an earlier calibration?); give another folder, "
                         f"or --force to write over it")
    return p


def _leave_out(curves, leave_out):
    """What --leave-out leaves out of the validation fit: None, ("mode", m) or ("curve", label) — a
    mode of the data, or a curve's label (curves named by a ``label`` column: an element test)."""
    modes = sorted({c.mode for c in curves})
    named = [c.label for c in curves if not c.label.startswith("mode ")]
    if leave_out in (None, "auto"):
        return ("mode", modes[-1]) if len(modes) >= 2 else None
    if str(leave_out).lower() == "none":
        return None
    allowed = f"allowed a mode of the data ({', '.join(map(str, modes))})" + \
        (f", a curve's label ({', '.join(named)})" if named else "") + " or none"
    if str(leave_out) in [c.label for c in curves]:
        if len(curves) < 2:
            raise ValueError(f"--leave-out = {leave_out!r}: the data hold that curve only; nothing would be left to fit")
        return ("curve", str(leave_out))
    try:
        m = int(leave_out)
    except ValueError:
        raise ValueError(f"--leave-out = {leave_out!r}: {allowed}") from None
    if m not in modes:
        raise ValueError(f"--leave-out = {leave_out!r}: {allowed}")
    if len(modes) < 2:
        raise ValueError(f"--leave-out = {leave_out!r}: the data hold mode {m} only; nothing would be left to fit")
    return ("mode", m)


def calibrate_data(data, out, dim: int = 2, leave_out=None, force: bool = False, log=None,
                   substeps: int = 1, source=None, notes=None, moduli: str = "auto", p_ref=None) -> dict:
    """Fit the law to the curves CSV ``data`` and write the results into the folder ``out``.
    ``leave_out``: a mode, a curve's label, "auto" (None) or "none" (module docstring). ``source``
    names the data in the outputs (default the file's name); ``notes``: Markdown lines report.md
    carries after its title (``grainbridge calibrate CONFIG.toml``: the element tests run).
    Returns {fit, loo_mode, loo_what, loo_fit, predictions, paths, curves}; ``loo_what`` is what was
    left out ("mode 4", "p20") or None, ``loo_mode`` that mode (None for a curve left out).
    ``moduli`` ("auto", "constant", "power") and ``p_ref``: the pressure-dependent moduli
    (:func:`coupling.calibrate.fit.fit_keys`, :func:`~coupling.calibrate.fit.reference_pressure`),
    chosen once from all curves: the validation fit has the same keys and p_ref."""
    say = log or (lambda m: None)
    dim = check_dim(dim)
    substeps = check_substeps(substeps)
    check_moduli(moduli)
    p_ref = check_p_ref(p_ref)
    outp = check_out(out, force)
    curves = read_curves(data)                         # every input checked before any output
    sel = _leave_out(curves.curves, leave_out)
    what = None if sel is None else (f"mode {sel[1]}" if sel[0] == "mode" else sel[1])

    def left(c):
        return c.mode == sel[1] if sel[0] == "mode" else c.label == sel[1]

    for n, why in curves.dropped:
        say(f"line {n}: dropped ({why})")
    say(f"{len(curves.curves)} curve(s): " + ", ".join(f"{c.label} ({len(c)} rows)" for c in curves.curves))
    fit = fit_curves(curves.curves, dim, log=say, substeps=substeps, moduli=moduli, p_ref=p_ref)
    loo = None
    if sel is not None:
        rest = [c for c in curves.curves if not left(c)]
        try:
            lfit = fit_curves(rest, dim, log=lambda m: say(f"without {what}: {m}"), substeps=substeps,
                              p_ref=fit.params.p_ref, keys=fit.keys)
            kept = {id(p.curve) for p in fit.used}
            preds = [prediction_error(lfit, c, dim) for c in curves.curves if left(c) and id(c) in kept]
            loo = (what, lfit, preds)
        except ValueError as e:                        # nothing left to fit without that mode
            say(f"no validation fit without {what}: {e}")
    outp.mkdir(parents=True, exist_ok=True)
    paths = write_report(outp, curves, fit, loo, dim, source or Path(data).name, notes=notes)
    return dict(fit=fit, loo_mode=sel[1] if sel and sel[0] == "mode" else None, loo_what=what,
                loo_fit=loo[1] if loo else None, predictions=loo[2] if loo else [], paths=paths, curves=curves)
