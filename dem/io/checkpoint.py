"""HDF5 checkpoints (h5py): a bit-identical round trip of numeric arrays and scalar attributes.

``write_checkpoint(path, arrays, attrs)``       each array a root dataset named by its key
                                                (uncompressed, own dtype and shape); attributes
                                                (str, int, float, bool) on the root group; atomic
``read_checkpoint(path) -> (arrays, attrs)``

What the soft engine stores is listed by ``dem.simulation.Simulation.checkpoint_arrays``.
"""
from __future__ import annotations

import numbers
import os
from typing import Mapping

import numpy as np

from .atomic import atomic_path

__all__ = ["write_checkpoint", "read_checkpoint"]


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
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for name, arr in checked.items():
                f.create_dataset(name, data=arr)
            for name, v in attr_vals.items():
                f.attrs[name] = v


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
    try:
        with h5py.File(path, "r") as f:
            for name, obj in f.items():
                if isinstance(obj, h5py.Dataset):
                    arrays[name] = np.asarray(obj[()])
            attrs = {name: _attr_to_python(v) for name, v in f.attrs.items()}
    except OSError as exc:          # not HDF5, truncated, or unreadable
        raise ValueError(f"checkpoint {path} cannot be read: {exc}") from None
    return arrays, attrs
