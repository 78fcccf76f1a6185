"""Parsing the ``grainbridge cg`` options that are not plain numbers (used by :mod:`coupling.cli`).

``parse_numbers("a,b", option, count)``, ``parse_times("start:stop:count")``,
``parse_mapping("i=patom1,j=patom2", option)``; each a ``ValueError`` naming the option and the
expected form. The grid spec is :func:`coupling.cg.grid.parse_grid`.
"""
from __future__ import annotations

import re
from typing import Optional

import numpy as np

__all__ = ["parse_numbers", "parse_times", "parse_mapping"]


def parse_numbers(text: Optional[str], option: str, count: int) -> tuple:
    """``"a,b"`` → (a, b): exactly ``count`` comma-separated numbers."""
    parts = [p.strip() for p in (text or "").split(",") if p.strip()]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{option} = {text!r}: expected {count} comma-separated numbers") from None
    if len(vals) != count:
        raise ValueError(f"{option} = {text!r}: expected {count} comma-separated numbers")
    return vals


def parse_times(text: Optional[str]) -> Optional[np.ndarray]:
    """``"start:stop:count"`` → the output times (None when not given)."""
    if text is None:
        return None
    m = re.match(r"^\s*([^:]+):([^:]+):([^:]+)\s*$", text)
    try:
        a, b, n = float(m.group(1)), float(m.group(2)), int(m.group(3))
    except (AttributeError, ValueError):
        raise ValueError(f"--times = {text!r}: expected start:stop:count, e.g. 0:10:21") from None
    if n < 1:
        raise ValueError(f"--times = {text!r}: count must be >= 1")
    return np.linspace(a, b, n)


def parse_mapping(text: Optional[str], option: str) -> Optional[dict]:
    """``"i=patom1,j=patom2"`` → {"i": "patom1", "j": "patom2"} (None when not given)."""
    if text is None:
        return None
    out = {}
    for part in text.split(","):
        k, sep, v = part.partition("=")
        if not sep or not k.strip() or not v.strip():
            raise ValueError(f"{option} = {text!r}: expected key=value pairs separated by commas")
        out[k.strip()] = v.strip()
    return out
