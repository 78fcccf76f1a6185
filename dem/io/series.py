"""CSV time series (``series.csv``): numbers that round-trip exactly.

``write_series_csv(path, columns, rows)``  a header row, then one comma-separated row per output
                                           step; ints as ints, floats as their shortest exact repr
``read_series_csv(path) -> {column: array}``  int64 columns where every entry is an integer
                                           literal, float64 otherwise (the exact floats written)

The format is described in docs/io.md; the soft engine's columns are
``dem.simulation.SERIES_COLUMNS``.
"""
from __future__ import annotations

import numbers
import os
from typing import Iterable, Sequence

import numpy as np

from .atomic import atomic_write_text

__all__ = ["write_series_csv", "read_series_csv"]


def _csv_token(value, column: str) -> str:
    """Integers as integers; floats as Python's shortest repr that round-trips exactly."""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    raise ValueError(f"series column {column!r}: value {value!r} of type {type(value).__name__} "
                     f"is not a number (int or float)")


def write_series_csv(path, columns: Sequence[str], rows: Iterable[Sequence]) -> None:
    """Write a header row and one line per row, atomically.

    Integers (Python or NumPy) are written as integers, floats with ``repr`` — the shortest decimal
    that parses back to the same float64 (at most 17 significant digits, ``%.17g`` precision) — so
    :func:`read_series_csv` returns the exact numbers. ``inf``/``nan`` are written as such.
    """
    columns = [str(c) for c in columns]
    for c in columns:
        if not c or any(ch in c for ch in ",\n\r\"") or c != c.strip():
            raise ValueError(f"series column name {c!r}: must be non-empty, without commas, quotes, "
                             f"line breaks or surrounding spaces")
    if len(set(columns)) != len(columns):
        raise ValueError(f"series columns {columns}: names must be unique")
    lines = [",".join(columns)]
    for k, row in enumerate(rows):
        row = list(row)
        if len(row) != len(columns):
            raise ValueError(f"series row {k} has {len(row)} values, the header {len(columns)} columns")
        lines.append(",".join(_csv_token(v, c) for v, c in zip(row, columns)))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _parse_column(tokens: list[str]) -> np.ndarray:
    if not tokens:
        return np.zeros(0, dtype=np.float64)
    arr = np.array(tokens)
    try:
        return arr.astype(np.int64)
    except (ValueError, OverflowError):
        return arr.astype(np.float64)


def read_series_csv(path) -> dict[str, np.ndarray]:
    """Read a CSV series: ``{column: array}`` in header order.

    Lines starting with ``#`` and blank lines are skipped. A column whose every entry is an integer
    literal is returned as int64, any other as float64 (exactly the floats that were written).
    """
    path = os.fspath(path)
    header = None
    cols: list[list[str]] = []
    with open(path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = [p.strip() for p in s.split(",")]
            if header is None:
                header = parts
                cols = [[] for _ in header]
                continue
            if len(parts) != len(header):
                raise ValueError(f"{path}:{lineno}: {len(parts)} values, the header has {len(header)} "
                                 f"columns")
            for c, p in zip(cols, parts):
                c.append(p)
    if header is None:
        raise ValueError(f"{path}: no header row (empty file)")
    out = {}
    for name, toks in zip(header, cols):
        try:
            out[name] = _parse_column(toks)
        except ValueError as e:
            raise ValueError(f"{path}: column {name!r} holds a value that is not a number ({e})") from None
    return out
