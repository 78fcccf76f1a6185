"""Files grainbridge reads and writes, one module per format, each reader beside its writer.

============================  ====================================================================
module                        holds
============================  ====================================================================
:mod:`dem.io.atomic`          ``atomic_write``, ``atomic_write_text``, ``atomic_path``: every file
                              below is written to a temporary file and renamed over its name
:mod:`dem.io.series`          ``write_series_csv`` / ``read_series_csv``: CSV time series whose
                              numbers round-trip exactly
:mod:`dem.io.vtk`             ``write_vtu`` / ``read_vtu`` (meshio): particles as vertex cells,
                              contacts as line cells; ``write_pvd`` / ``read_pvd``: the series
:mod:`dem.io.checkpoint`      ``write_checkpoint`` / ``read_checkpoint``: HDF5 (h5py), bit for bit
:mod:`dem.io.lammps`          LAMMPS data files (``write_data`` / ``read_data``) and dump files
                              (``write_dump`` / ``read_dump``, ``read_local_dump``, ...)
============================  ====================================================================

A new file format is one module here with its reader beside its writer, re-exported below. The
formats are described in docs/io.md. Every name is importable from :mod:`dem.io` itself.
"""
from __future__ import annotations

from .atomic import _atomic_tmp_path, _current_umask, _final_mode, _fsync_dir, atomic_path, atomic_write, \
    atomic_write_text
from .checkpoint import _attr_to_python, _check_attr, read_checkpoint, write_checkpoint
from .lammps import (LAMMPS_4PI3, contacts_path, dump_positions, lammps_density, read_data, read_dump,
                     read_local_dump, write_data, write_dump)
from .series import _csv_token, _parse_column, read_series_csv, write_series_csv
from .vtk import (VTK_LINE, VTK_VERTEX, VTU_COMPRESSIONS, VtuSnapshot, _VTK_TYPES, _field, _vtk_array, read_pvd,
                  read_vtu, write_pvd, write_vtu)

__all__ = ["atomic_write", "atomic_write_text", "atomic_path", "write_series_csv", "read_series_csv",
           "write_vtu", "read_vtu", "VtuSnapshot", "write_pvd", "read_pvd", "write_checkpoint",
           "read_checkpoint", "read_data", "write_data", "read_dump", "read_local_dump", "dump_positions",
           "write_dump", "contacts_path", "lammps_density", "LAMMPS_4PI3"]
