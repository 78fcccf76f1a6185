"""Output files: atomic writes, CSV time series, VTK XML snapshots, HDF5 checkpoints.

Every writer here is atomic: the bytes go to a temporary file in the destination folder, which is
flushed, ``fsync``-ed and then renamed over the destination with ``os.replace``. A reader therefore
sees either the old complete file or the new complete file, never a partial one, also when the
writer is killed or raises half way. The formats are described in ``docs/io.md``.

Public API
----------
``atomic_write(path, mode="w")``               context manager yielding a file object
``atomic_write_text(path, text)``              write a whole text file atomically
``write_series_csv(path, columns, rows)``      CSV time series; numbers round-trip exactly
``read_series_csv(path) -> {column: array}``
``write_vtu(path, points, point_data, lines=None, cell_data=None)``
                                               VTK XML UnstructuredGrid: particles as vertex cells,
                                               contacts as line cells (ParaView, meshio)
``write_pvd(path, entries)``                   ParaView collection (time series of .vtu files)
``write_checkpoint(path, arrays, attrs)``      HDF5 (h5py), bit-identical round trip
``read_checkpoint(path) -> (arrays, attrs)``
"""
from __future__ import annotations

import base64
import contextlib
import math
import numbers
import os
import tempfile
from typing import Iterable, Mapping, Optional, Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["atomic_write", "atomic_write_text", "write_series_csv", "read_series_csv", "write_vtu",
           "write_pvd", "write_checkpoint", "read_checkpoint"]


# --------------------------------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------------------------------
def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(folder: str) -> None:
    """Make a rename durable (best effort: not every file system lets a folder be fsync-ed)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _final_mode(path: str) -> int:
    """Permissions of the file being replaced, or the usual 0666 & ~umask for a new file."""
    try:
        return os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        return 0o666 & ~_current_umask()


@contextlib.contextmanager
def atomic_write(path, mode: str = "w"):
    """Open a temporary file beside ``path`` for writing; on success it replaces ``path``.

    ``mode`` is ``"w"`` (text, UTF-8, ``\\n`` line ends) or ``"wb"`` (bytes). If the ``with`` block
    raises, the temporary file is removed, ``path`` keeps its previous content (or stays absent)
    and the exception propagates. On success the data are flushed and fsync-ed before the rename,
    and the new file gets the permissions of the file it replaces (or 0666 & ~umask).
    """
    if mode not in ("w", "wt", "wb"):
        raise ValueError(f"atomic_write mode = {mode!r}: allowed 'w', 'wt' (text) or 'wb' (binary)")
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"cannot write {path!r}: folder {folder!r} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        if mode == "wb":
            f = os.fdopen(fd, "wb")
        else:
            f = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _final_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(folder)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w") as f:
        f.write(text)


def _atomic_tmp_path(path: str) -> str:
    """A fresh temporary path beside ``path`` (for writers such as HDF5 that need a file name)."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"cannot write {path!r}: folder {folder!r} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    os.close(fd)
    return tmp


# --------------------------------------------------------------------------------------------------
# CSV time series
# --------------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------------
# VTK XML UnstructuredGrid (.vtu) and collections (.pvd)
# --------------------------------------------------------------------------------------------------
VTK_VERTEX = 1
VTK_LINE = 3

_VTK_TYPES = {
    np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32",
    np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32", np.dtype(np.int16): "Int16",
    np.dtype(np.int8): "Int8", np.dtype(np.uint64): "UInt64", np.dtype(np.uint32): "UInt32",
    np.dtype(np.uint16): "UInt16", np.dtype(np.uint8): "UInt8",
}


def _vtk_array(values: np.ndarray) -> tuple[str, np.ndarray]:
    """(VTK type name, little-endian contiguous array) for a numeric array."""
    a = np.asarray(values)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"array of dtype {a.dtype} cannot be written to VTK (numbers only)")
    le = a.dtype.newbyteorder("<")
    if np.dtype(le.name) not in _VTK_TYPES:
        a = a.astype(np.float64)
        le = a.dtype.newbyteorder("<")
    a = np.ascontiguousarray(a, dtype=le)
    return _VTK_TYPES[np.dtype(le.name)], a


def _data_array(name: str, values: np.ndarray, ncomp: int) -> bytes:
    """One <DataArray> in VTK's inline "binary" format: base64 of (UInt64 byte count + raw data)."""
    vtype, a = _vtk_array(values)
    raw = a.tobytes()
    payload = base64.b64encode(np.array([len(raw)], dtype="<u8").tobytes() + raw)
    comp = f' NumberOfComponents="{ncomp}"' if ncomp != 1 else ""
    head = f'<DataArray type="{vtype}" Name={quoteattr(name)}{comp} format="binary">'
    return head.encode() + payload + b"</DataArray>\n"


def _field(name: str, values, n: int, where: str) -> tuple[np.ndarray, int]:
    a = np.asarray(values)
    if a.ndim == 1 and a.shape[0] == n:
        return a, 1
    if a.ndim == 2 and a.shape[0] == n and a.shape[1] >= 1:
        return a, a.shape[1]
    raise ValueError(f"{where} field {name!r} has shape {a.shape}: expected ({n},) or ({n}, k)")


def write_vtu(path, points, point_data: Optional[Mapping[str, np.ndarray]] = None,
              lines: Optional[np.ndarray] = None,
              cell_data: Optional[Mapping[str, np.ndarray]] = None) -> None:
    """Write particles (and optionally contacts) as a VTK XML UnstructuredGrid, atomically.

    points : (N, 3) or (N, 2) positions [length]; 2D points get z = 0.
    point_data : {name: (N,) or (N, k)} per-particle fields (radius, velocity, ...), written as
        VTK PointData, so ParaView shows them on the particles.
    lines : (M, 2) integer indices into ``points`` (0-based) — one VTK_LINE cell per contact — or None.
    cell_data : {name: (M,) or (M, k)} per-contact fields (force, ...); requires ``lines``.

    Cells: N VTK_VERTEX cells (one per particle, cell i = point i) followed by the M VTK_LINE cells.
    VTK needs every cell field to cover all N + M cells: the contact fields are written with zeros
    on the N vertex cells, and an extra UInt8 cell field ``cell_kind`` (0 = particle vertex,
    1 = contact line) lets ParaView's Threshold filter keep only the contacts.

    Encoding: XML ``format="binary"`` (inline base64, uncompressed, ``header_type="UInt64"``,
    little endian) — read by ParaView/VTK and meshio; ~1.4 bytes of file per byte of data.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points have shape {pts.shape}: expected (N, 3) or (N, 2)")
    n = pts.shape[0]
    if pts.shape[1] == 2:
        p3 = np.zeros((n, 3))
        p3[:, :2] = pts
        pts = p3
    point_data = dict(point_data or {})
    cell_data = dict(cell_data or {})
    if lines is None:
        if cell_data:
            raise ValueError(f"cell_data {sorted(cell_data)} given without lines: cell fields "
                             f"belong to the contact line cells")
        ln = np.zeros((0, 2), dtype=np.int64)
    else:
        ln = np.asarray(lines)
        if ln.size == 0:
            ln = np.zeros((0, 2), dtype=np.int64)
        if ln.ndim != 2 or ln.shape[1] != 2 or ln.dtype.kind not in "iu":
            raise ValueError(f"lines have shape {ln.shape} and dtype {ln.dtype}: expected an (M, 2) "
                             f"integer array of point indices")
        ln = ln.astype(np.int64)
        if ln.size and (ln.min() < 0 or ln.max() >= n):
            raise ValueError(f"lines refer to point indices {ln.min()}..{ln.max()}, "
                             f"allowed 0..{n - 1}")
    m = ln.shape[0]
    if "cell_kind" in cell_data:
        raise ValueError("cell field name 'cell_kind' is reserved (0 = particle vertex, 1 = contact)")

    connectivity = np.concatenate([np.arange(n, dtype=np.int64), ln.reshape(-1)])
    offsets = np.concatenate([np.arange(1, n + 1, dtype=np.int64), n + 2 * np.arange(1, m + 1, dtype=np.int64)])
    types = np.concatenate([np.full(n, VTK_VERTEX, np.uint8), np.full(m, VTK_LINE, np.uint8)])

    parts = [b'<?xml version="1.0"?>\n',
             b'<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
             b'header_type="UInt64">\n<UnstructuredGrid>\n',
             f'<Piece NumberOfPoints="{n}" NumberOfCells="{n + m}">\n'.encode()]
    parts.append(b"<PointData>\n")
    for name, vals in point_data.items():
        a, k = _field(name, vals, n, "point")
        parts.append(_data_array(str(name), a, k))
    parts.append(b"</PointData>\n<CellData>\n")
    parts.append(_data_array("cell_kind", np.concatenate([np.zeros(n, np.uint8), np.ones(m, np.uint8)]), 1))
    for name, vals in cell_data.items():
        a, k = _field(name, vals, m, "cell")
        _, a = _vtk_array(a)
        full = np.zeros((n + m,) + a.shape[1:], dtype=a.dtype)
        full[n:] = a
        parts.append(_data_array(str(name), full, k))
    parts.append(b"</CellData>\n<Points>\n")
    parts.append(_data_array("Points", pts, 3))
    parts.append(b"</Points>\n<Cells>\n")
    parts.append(_data_array("connectivity", connectivity, 1))
    parts.append(_data_array("offsets", offsets, 1))
    parts.append(_data_array("types", types, 1))
    parts.append(b"</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n")
    with atomic_write(path, "wb") as f:
        f.writelines(parts)


def write_pvd(path, entries: Sequence[tuple[float, str]]) -> None:
    """Write a ParaView collection listing ``(time, relative_vtu_filename)`` entries, atomically.

    Opening the .pvd in ParaView loads the .vtu files as one time series (file names relative to
    the .pvd's folder).
    """
    rows = []
    for k, entry in enumerate(entries):
        try:
            t, name = entry
        except (TypeError, ValueError):
            raise ValueError(f"pvd entry {k} = {entry!r}: expected (time, filename)") from None
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"pvd entry {k}: time {t!r} must be finite")
        rows.append(f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(os.fspath(name))}/>\n')
    text = ('<?xml version="1.0"?>\n'
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            '  <Collection>\n' + "".join(rows) + '  </Collection>\n</VTKFile>\n')
    atomic_write_text(path, text)


# --------------------------------------------------------------------------------------------------
# HDF5 checkpoints
# --------------------------------------------------------------------------------------------------
def _check_attr(name: str, value):
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, numbers.Integral):
        return np.int64(value)
    if isinstance(value, numbers.Real):
        return np.float64(value)
    if isinstance(value, str):
        return value
    raise ValueError(f"checkpoint attribute {name!r} = {value!r}: allowed types str, int, float, bool")


def _attr_to_python(value):
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def write_checkpoint(path, arrays: Mapping[str, np.ndarray], attrs: Mapping[str, object]) -> None:
    """Write numeric arrays and scalar attributes to an HDF5 file (h5py), atomically.

    Each array is a dataset at the file's root named by its key (uncompressed, same dtype and shape,
    so the round trip is bit-identical); attributes (str, int, float, bool) are attributes of the
    root group. The file is written under a temporary name in the same folder, fsync-ed and renamed.
    """
    import h5py

    path = os.fspath(path)
    checked = {}
    for name, a in arrays.items():
        if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
            raise ValueError(f"checkpoint array name {name!r}: must be a non-empty string without '/'")
        arr = np.asarray(a)
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"checkpoint array {name!r} has dtype {arr.dtype}: only numeric or "
                             f"boolean arrays are stored")
        checked[name] = arr
    attr_vals = {}
    for name, v in attrs.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"checkpoint attribute name {name!r}: must be a non-empty string")
        attr_vals[name] = _check_attr(name, v)
    tmp = _atomic_tmp_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            for name, arr in checked.items():
                f.create_dataset(name, data=arr)
            for name, v in attr_vals.items():
                f.attrs[name] = v
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, _final_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(os.path.dirname(os.path.abspath(path)))


def read_checkpoint(path) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read a file written by :func:`write_checkpoint`: ``(arrays, attrs)``.

    Arrays come back with their stored dtype and shape (bit-identical); attributes as Python
    str / int / float / bool.
    """
    import h5py

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path} not found")
    arrays: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        for name, obj in f.items():
            if isinstance(obj, h5py.Dataset):
                arrays[name] = np.asarray(obj[()])
        attrs = {name: _attr_to_python(v) for name, v in f.attrs.items()}
    return arrays, attrs
