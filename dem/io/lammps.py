"""LAMMPS (and LIGGGHTS) files: data files and dump files, each reader beside its writer.

Everything here targets ``atom_style sphere`` of LAMMPS 29 Sep 2021 (Debian 12's ``lmp``); the
formats are described in docs/io.md. The export of a scene as a LAMMPS *input* (pair styles,
fixes, the damping conversion) is :func:`dem.lammps.export_lammps`, which writes its data file with
:func:`write_data` from here.

``read_data(path) -> dict``                        data file (Atoms/Velocities, atom_style sphere)
``write_data(path, state, lower, upper, ...)``     the same, from a ParticleState (atomic)
``lammps_density(mass, radius)``                   the data-file density that gives LAMMPS ``mass``
``read_dump(path) -> [frame, ...]``                ``dump custom`` text files, any number of frames
``dump_positions(frame, unwrap=True)``             (N, 3) positions of a dump frame
``write_dump(path, step, state, lower, upper, periodic, contacts=None)``
                                                   one ``dump custom`` frame (+ its contacts file)
``read_local_dump(path) -> [frame, ...]``          ``dump local`` files (per-contact values)
``contacts_path(path)``                            the companion contacts file of write_dump
"""
from __future__ import annotations

import gzip
import math
import os
import re
from typing import Optional, Sequence

import numpy as np

from .atomic import atomic_write_text

__all__ = ["read_data", "write_data", "read_dump", "read_local_dump", "dump_positions", "write_dump",
           "contacts_path", "lammps_density", "LAMMPS_4PI3"]

#: the sphere-volume factor of LAMMPS 29 Sep 2021 (atom_vec_sphere.cpp: ``4.0*MY_PI/3.0 * r*r*r``;
#: checked against Debian's lmp). Later LAMMPS versions use the literal MY_4PI3, one ulp larger, which
#: changes a data-file mass by at most one ulp.
LAMMPS_4PI3 = 4.0 * math.pi / 3.0

#: dump columns that hold integers
_INT_COLUMNS = {"id", "type", "mol", "proc", "procp1", "ix", "iy", "iz", "patom1", "patom2",
                "ptype1", "ptype2", "batom1", "batom2", "btype", "index"}


def _num(x) -> str:
    """A float in the shortest decimal that parses back to the same double (LAMMPS uses strtod)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"value {x!r} is not finite")
    return repr(x)


def _open_text(path):
    path = os.fspath(path)
    if path.endswith(".gz"):
        return gzip.open(path, "rt", encoding="utf-8")
    return open(path, encoding="utf-8")


def _pad3(values, fill: float = 0.0) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size > 3:
        raise ValueError(f"vector {tuple(v)} has more than 3 entries")
    out = np.full(3, fill)
    out[: v.size] = v
    return out


def _box3(lower, upper):
    """(lo, hi) as 3-vectors; a 2D box (two entries) gets z in [-0.5, 0.5] as LAMMPS 2D runs want."""
    lo = np.asarray(lower, dtype=np.float64).reshape(-1)
    hi = np.asarray(upper, dtype=np.float64).reshape(-1)
    if lo.size != hi.size or lo.size not in (2, 3):
        raise ValueError(f"box lower={tuple(lo)} upper={tuple(hi)}: need 2 or 3 entries each")
    if lo.size == 2:
        lo = np.array([lo[0], lo[1], -0.5])
        hi = np.array([hi[0], hi[1], 0.5])
    if not np.all(hi > lo):
        raise ValueError(f"box lower={tuple(lo)} upper={tuple(hi)}: need upper > lower on every axis")
    return lo, hi


def _periodic3(periodic) -> list[bool]:
    p = [bool(v) for v in periodic]
    if len(p) not in (2, 3):
        raise ValueError(f"periodic = {periodic!r}: need 2 or 3 entries")
    if len(p) == 2:
        p.append(True)  # LAMMPS 2D runs are periodic in z
    return p


def _wrap_with_images(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, periodic) -> tuple[np.ndarray, np.ndarray]:
    """Fold positions into [lo, hi) along periodic axes; returns (wrapped, image flags).

    Positions already inside the box are returned bit-for-bit unchanged (image 0), so the usual
    case round-trips exactly; the others satisfy wrapped + image·L = x up to rounding.
    """
    xw = np.array(x, dtype=np.float64, copy=True)
    img = np.zeros(xw.shape, dtype=np.int64)
    for a in range(3):
        if not periodic[a]:
            continue
        L = hi[a] - lo[a]
        col = xw[:, a]
        out = (col < lo[a]) | (col >= hi[a])
        if not np.any(out):
            continue
        k = np.floor((col[out] - lo[a]) / L)
        w = col[out] - k * L
        up = w >= hi[a]                     # rounding can land exactly on hi: fold once more and
        k[up] += 1.0                        # clamp to lo, as LAMMPS' Domain::remap does
        w[up] -= L
        col[out] = np.maximum(w, lo[a])
        img[out, a] = k.astype(np.int64)
    return xw, img


def lammps_density(mass, radius) -> np.ndarray:
    """Per-atom data-file density ρ such that LAMMPS' ``ρ · (4π/3 · r · r · r)`` equals ``mass``.

    LAMMPS ``atom_style sphere`` sets the mass from the data file's density with the sphere volume
    ``(4.0*MY_PI/3.0 * r) * r * r`` — in 2D too (checked with lmp 29 Sep 2021), so a disk of mass π a² ρ_2D (unit thickness) gets the
    density m / (4/3 π a³). Among the doubles next to m / V the one whose product rounds back to
    ``mass`` is chosen, so LAMMPS gets our mass bit for bit (or within one ulp where no double does).
    """
    m = np.asarray(mass, dtype=np.float64)
    r = np.asarray(radius, dtype=np.float64)
    vol = LAMMPS_4PI3 * r * r * r
    d0 = m / vol
    cands = np.stack([d0, np.nextafter(d0, np.inf), np.nextafter(d0, -np.inf)])
    err = np.abs(cands * vol - m)
    best = np.take_along_axis(cands, np.argmin(err, axis=0)[None, ...], axis=0)[0]
    return best


# --------------------------------------------------------------------------------------------------
# data files
# --------------------------------------------------------------------------------------------------
_HEADER_KEYS = ["atoms", "atom types", "bonds", "bond types", "angles", "angle types", "dihedrals",
                "dihedral types", "impropers", "improper types", "ellipsoids", "lines", "triangles",
                "bodies", "extra bond per atom", "extra angle per atom", "extra dihedral per atom",
                "extra improper per atom", "extra special per atom"]


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _strip_comment(line: str) -> tuple[str, str]:
    k = line.find("#")
    if k < 0:
        return line.strip(), ""
    return line[:k].strip(), line[k + 1:].strip()


def _number(word: str, where: str, what: str) -> float:
    """A finite float, or a ValueError naming the place (``path:line``) and what it is."""
    try:
        x = float(word)
    except ValueError:
        raise ValueError(f"{where}: {what} {word[:40]!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{where}: {what} {word[:40]!r} is not a finite number")
    return x


def _count(word: str, where: str, what: str) -> int:
    """A count: an integer ≥ 0."""
    try:
        n = int(word)
    except ValueError:
        raise ValueError(f"{where}: {what} {word[:40]!r} is not an integer") from None
    if n < 0:
        raise ValueError(f"{where}: {what} {n} is negative; allowed: an integer >= 0")
    return n


#: ids, types and image flags must be exact integers of this size at most (float64 holds them exactly)
_MAX_EXACT_INT = 2 ** 53


def _table(path, section: str, rows: list[tuple[int, str]], ncols: tuple[int, ...], names: str,
           integer_columns: tuple[int, ...] = ()) -> np.ndarray:
    """The rows of a data-file section as an (n, ncol) float array; every row the same number of
    columns (one of ``ncols``, that of the first row), every value a finite number, the
    ``integer_columns`` exact integers. A bad row is a ValueError naming its line."""
    if not rows:
        return np.zeros((0, ncols[0]))
    ncol = len(rows[0][1].split())
    if ncol not in ncols:
        raise ValueError(f"{path}:{rows[0][0]}: {section} line has {ncol} columns; expected "
                         f"{' or '.join(map(str, ncols))} ({names})")
    integer_columns = tuple(k for k in integer_columns if k < ncol)
    try:
        a = np.array(" ".join(r for _, r in rows).split(), dtype=np.float64)
        ok = a.size == len(rows) * ncol
    except ValueError:
        ok = False
    if ok:
        a = a.reshape(len(rows), ncol)
        ints = a[:, list(integer_columns)]
        ok = bool(np.all(np.isfinite(a)) and np.all(ints == np.round(ints))
                  and np.all(np.abs(ints) <= _MAX_EXACT_INT))
    if ok:
        return a
    for lineno, r in rows:                              # find the first bad row, and say what is wrong
        where = f"{path}:{lineno}"
        words = r.split()
        if len(words) != ncol:
            raise ValueError(f"{where}: {section} line has {len(words)} columns; the section's first "
                             f"line has {ncol} ({names})")
        for k, w in enumerate(words):
            x = _number(w, where, f"{section} column {k + 1}")
            if k in integer_columns and not (x == round(x) and abs(x) <= _MAX_EXACT_INT):
                raise ValueError(f"{where}: {section} column {k + 1} {w!r} is not an integer")
    raise AssertionError("unreachable")                  # pragma: no cover


def read_data(path) -> dict:
    """Read a LAMMPS data file of ``atom_style sphere``.

    Returns a dict with
      ``title`` (first line), ``natoms``, ``ntypes``,
      ``box``: ``{"lo": (3,), "hi": (3,), "tilt": (xy, xz, yz) or None}``,
      ``id`` (N,) int64, ``type`` (N,) int64, ``diameter`` (N,), ``density`` (N,) (mass/volume),
      ``x`` (N, 3) *unwrapped* positions (image flags applied: x + ix·Lx + iy·xy + iz·xz, ...),
      ``image`` (N, 3) int64 image flags (zeros when the file has none),
      ``v`` (N, 3), ``omega`` (N, 3) from the Velocities section (``id vx vy vz wx wy wz``;
      zeros for atoms it does not list), and ``masses`` ``{type: mass}`` if a Masses section exists.
    Rows are in the order of the Atoms section. ``# comments``, the header keywords (``N atoms``,
    ``N atom types``, ``xlo xhi``, ``ylo yhi``, ``zlo zhi``, ``xy xz yz``, ...) and an
    ``Atoms # sphere`` style hint are understood; another style hint is refused. A bad file is a
    ValueError naming its line (``path:line:``) or section; every number must be finite.
    """
    path = os.fspath(path)
    try:
        with _open_text(path) as f:
            lines = f.read().splitlines()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file (byte {exc.start}); a LAMMPS data file is text") from None
    except (OSError, EOFError) as exc:           # e.g. a truncated .gz
        raise ValueError(f"{path}: cannot be read: {exc}") from None
    if not lines:
        raise ValueError(f"{path}: empty file")
    if lines[0].startswith("ITEM: "):
        raise ValueError(f"{path}: a LAMMPS dump file (it starts with {lines[0][:20]!r}), not a data file: give the "
                         f"data file (write_data, or the one read_data read) here and the dump with --dump")
    title = lines[0].strip()
    header: dict[str, object] = {}
    lo = np.full(3, -0.5)          # LAMMPS' defaults when an axis line is absent
    hi = np.full(3, 0.5)
    tilt = None
    sections: dict[str, list[tuple[int, str]]] = {}
    hints: dict[str, str] = {}
    section_line: dict[str, int] = {}
    current = None
    for lineno, raw in enumerate(lines[1:], 2):
        s, comment = _strip_comment(raw)
        if not s:
            continue
        where = f"{path}:{lineno}"
        if s[0].isalpha():
            current = s
            if current in sections:
                raise ValueError(f"{where}: section {current!r} appears twice")
            sections[current] = []
            hints[current] = comment
            section_line[current] = lineno
            continue
        if current is not None:
            sections[current].append((lineno, s))
            continue
        # header line: numbers followed by a keyword
        words = s.split()
        axis = {"xlo xhi": 0, "ylo yhi": 1, "zlo zhi": 2}
        tail2 = " ".join(words[2:])
        if tail2 in axis:
            a = axis[tail2]
            lo[a] = _number(words[0], where, f"header {tail2}: lower bound")
            hi[a] = _number(words[1], where, f"header {tail2}: upper bound")
            if not hi[a] > lo[a]:
                raise ValueError(f"{where}: header {tail2}: {words[1]} is not greater than {words[0]}")
        elif " ".join(words[3:]) == "xy xz yz":
            tilt = tuple(_number(w, where, "header xy xz yz: tilt") for w in words[:3])
        else:
            nums = [w for w in words if _is_number(w)]
            key = " ".join(w for w in words if not _is_number(w))
            if not key or not nums:
                raise ValueError(f"{where}: header line {s[:60]!r} is not 'value(s) keyword'")
            if key in _HEADER_KEYS:
                header[key] = _count(nums[0], where, f"header '{key}':")
            else:
                header[key] = [_number(w, where, f"header '{key}':") for w in nums]
    natoms = int(header.get("atoms", 0))
    ntypes = int(header.get("atom types", 0))
    if "Atoms" not in sections:
        raise ValueError(f"{path}: no Atoms section")
    style = hints.get("Atoms", "").split()
    if style and style[0] != "sphere":
        raise ValueError(f"{path}:{section_line['Atoms']}: Atoms section is of style {style[0]!r}; "
                         f"read_data reads atom_style sphere")
    rows = sections["Atoms"]
    if len(rows) != natoms:
        raise ValueError(f"{path}:{section_line['Atoms']}: the header says {natoms} atoms, the Atoms "
                         f"section has {len(rows)} lines")
    a = _table(path, "Atoms", rows, (7, 10), "'id type diameter density x y z' and optionally 3 image "
               "flags ix iy iz", integer_columns=(0, 1, 7, 8, 9))
    ids = a[:, 0].astype(np.int64)
    types = a[:, 1].astype(np.int64)
    image = a[:, 7:10].astype(np.int64) if a.shape[1] == 10 else np.zeros((natoms, 3), dtype=np.int64)
    x = a[:, 4:7].copy()
    L = hi - lo
    if np.any(image):
        xy, xz, yz = tilt if tilt is not None else (0.0, 0.0, 0.0)
        x[:, 0] += image[:, 0] * L[0] + image[:, 1] * xy + image[:, 2] * xz
        x[:, 1] += image[:, 1] * L[1] + image[:, 2] * yz
        x[:, 2] += image[:, 2] * L[2]
        if not np.all(np.isfinite(x)):
            k = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
            raise ValueError(f"{path}:{rows[k][0]}: Atoms: the image flags {image[k].tolist()} put the atom "
                             f"at a position beyond the floating-point range")
    uniq, first, counts = np.unique(ids, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = uniq[counts > 1][0]
        at = [rows[k][0] for k in np.flatnonzero(ids == dup)[:2]]
        raise ValueError(f"{path}:{at[1]}: Atoms: atom id {dup} appears twice (lines {at[0]} and {at[1]}); "
                         f"atom ids are unique")
    if ntypes and natoms and (types.min() < 1 or types.max() > ntypes):
        k = int(np.flatnonzero((types < 1) | (types > ntypes))[0])
        raise ValueError(f"{path}:{rows[k][0]}: Atoms: atom type {types[k]} outside 1..{ntypes} (the "
                         f"header's atom types)")
    v = np.zeros((natoms, 3))
    omega = np.zeros((natoms, 3))
    if natoms and sections.get("Velocities"):
        vr = sections["Velocities"]
        b = _table(path, "Velocities", vr, (7,), "'id vx vy vz wx wy wz'", integer_columns=(0,))
        vid = b[:, 0].astype(np.int64)
        order = np.argsort(ids)
        pos = np.searchsorted(ids[order], vid)
        pos = np.minimum(pos, natoms - 1)
        if np.any(ids[order][pos] != vid):
            k = int(np.flatnonzero(ids[order][pos] != vid)[0])
            raise ValueError(f"{path}:{vr[k][0]}: Velocities lists atom id {vid[k]} that the Atoms section lacks")
        uv, cv = np.unique(vid, return_counts=True)
        if np.any(cv > 1):
            dup = uv[cv > 1][0]
            k = int(np.flatnonzero(vid == dup)[1])
            raise ValueError(f"{path}:{vr[k][0]}: Velocities lists atom id {dup} twice")
        idx = order[pos]
        v[idx] = b[:, 1:4]
        omega[idx] = b[:, 4:7]
    out = dict(title=title, natoms=natoms, ntypes=ntypes,
               box=dict(lo=lo, hi=hi, tilt=tilt),
               id=ids, type=types, diameter=a[:, 2].copy(), density=a[:, 3].copy(),
               x=x, image=image, v=v, omega=omega)
    if "Masses" in sections:
        m = _table(path, "Masses", sections["Masses"], (2,), "'type mass'", integer_columns=(0,))
        out["masses"] = {int(t): float(mass) for t, mass in m}
    return out


def _format_rows(fmt: str, columns: Sequence[np.ndarray]) -> str:
    """Rows of text from column arrays; ``fmt`` is a %-format for one row (no newline)."""
    if len(columns[0]) == 0:
        return ""
    rows = zip(*[c.tolist() for c in columns])
    return "\n".join(fmt % r for r in rows) + "\n"


def write_data(path, state, lower, upper, species_types: Optional[Sequence[int]] = None, title: str = "",
               periodic: Optional[Sequence[bool]] = None) -> None:
    """Write ``state`` as a LAMMPS data file (atom_style sphere), atomically.

    Atoms: ``id type diameter density x y z`` (+ ``ix iy iz`` when ``periodic`` is given);
    Velocities: ``id vx vy vz wx wy wz``. type = ``species_types[species]`` (default species index + 1;
    the header declares ``max(species_types)`` types). diameter = 2 · radius; density is chosen with
    :func:`lammps_density` so that LAMMPS computes the same mass as ``state.mass`` — also in 2D, where
    our disks weigh π a² ρ but LAMMPS always uses the sphere volume. ``periodic`` given: positions are
    folded into the box along periodic axes and the image flags written, so LAMMPS' unwrapped
    coordinates equal the state's; None: positions are written as stored. Numbers use the shortest
    exact decimal (17 significant digits at most). A 2D box (two entries) gets z in [-0.5, 0.5].
    """
    lo, hi = _box3(lower, upper)
    n = state.n
    radius = np.asarray(state.radius, dtype=np.float64)
    if n and not np.all(radius > 0.0):
        raise ValueError("write_data: every radius must be > 0 (LAMMPS treats diameter 0 as a point mass)")
    species = np.asarray(state.species, dtype=np.int64)
    if species_types is None:
        types = species + 1
        ntypes = int(types.max()) if n else 1
    else:
        st = np.asarray(species_types, dtype=np.int64)
        if n and (species.min() < 0 or species.max() >= st.size):
            raise ValueError(f"write_data: species indices {species.min()}..{species.max()} but "
                             f"species_types has {st.size} entries")
        if st.size and st.min() < 1:
            raise ValueError(f"write_data: species_types {st.tolist()} must be >= 1")
        types = st[species]
        ntypes = int(st.max()) if st.size else 1
    ids = np.asarray(state.ids, dtype=np.int64)
    dens = lammps_density(state.mass, radius) if n else np.zeros(0)
    x = np.asarray(state.x, dtype=np.float64)
    per = _periodic3(periodic) if periodic is not None else None
    cols = "id type diameter density x y z" + (" ix iy iz" if per is not None else "")
    lines = [(title or "grainbridge data file").replace("\n", " "),
             f"# Atoms: {cols}; Velocities: id vx vy vz wx wy wz",
             "# LAMMPS sets mass = density * 4/3 pi (diameter/2)^3; the densities here give the intended masses"
             + (" (2D disks: pi a^2 rho_2D, unit thickness)" if state.dimension == 2 else ""), "",
             f"{n} atoms", f"{ntypes} atom types", ""]
    for a, name in enumerate("xyz"):
        lines.append(f"{_num(lo[a])} {_num(hi[a])} {name}lo {name}hi")
    lines.append("")
    text = "\n".join(lines) + "\n"
    if per is not None:
        xw, img = _wrap_with_images(x, lo, hi, per)
        body = _format_rows("%d %d %r %r %r %r %r %d %d %d",
                            [ids, types, 2.0 * radius, dens, xw[:, 0], xw[:, 1], xw[:, 2],
                             img[:, 0], img[:, 1], img[:, 2]])
    else:
        body = _format_rows("%d %d %r %r %r %r %r",
                            [ids, types, 2.0 * radius, dens, x[:, 0], x[:, 1], x[:, 2]])
    text += "Atoms # sphere\n\n" + body
    v = np.asarray(state.v, dtype=np.float64)
    w = np.asarray(state.omega, dtype=np.float64)
    text += "\nVelocities\n\n" + _format_rows(
        "%d %r %r %r %r %r %r", [ids, v[:, 0], v[:, 1], v[:, 2], w[:, 0], w[:, 1], w[:, 2]])
    atomic_write_text(path, text)


# --------------------------------------------------------------------------------------------------
# dump files
# --------------------------------------------------------------------------------------------------
def _box_from_bounds(flags_words: list[str], rows: list[list[float]]) -> dict:
    """Dump BOX BOUNDS → {"lo", "hi", "tilt", "flags"}; triclinic bounds converted to lo/hi."""
    b = np.array(rows, dtype=np.float64)
    if flags_words[:3] == ["xy", "xz", "yz"]:
        flags = tuple(flags_words[3:6])
        xy, xz, yz = b[0, 2], b[1, 2], b[2, 2]
        lo = np.array([b[0, 0] - min(0.0, xy, xz, xy + xz), b[1, 0] - min(0.0, yz), b[2, 0]])
        hi = np.array([b[0, 1] - max(0.0, xy, xz, xy + xz), b[1, 1] - max(0.0, yz), b[2, 1]])
        return dict(lo=lo, hi=hi, tilt=(xy, xz, yz), flags=flags)
    return dict(lo=b[:, 0].copy(), hi=b[:, 1].copy(), tilt=None, flags=tuple(flags_words[:3]))


def _read_frames(path, kind: str) -> list[dict]:
    """Parse a LAMMPS text dump; kind = "ATOMS" (dump custom/atom) or "ENTRIES" (dump local).
    A bad file is a ValueError naming the line (``path:line:``) and the item."""
    path = os.fspath(path)
    try:
        with _open_text(path) as f:
            lines = f.read().splitlines()
    except (OSError, EOFError) as exc:           # e.g. a truncated .gz (UnicodeDecodeError: the caller's)
        raise ValueError(f"{path}: cannot be read: {exc}") from None
    frames = []
    i = 0
    nl = len(lines)
    frame: Optional[dict] = None
    count = None

    def value_line(i: int, item: str, what: str) -> str:
        """The first word of the line after ``ITEM: item`` (line i + 2, 1-based)."""
        words = lines[i + 1].split() if i + 1 < nl else []
        if not words or words[0].startswith("ITEM:"):
            found = "the end of the file" if i + 1 >= nl else repr(lines[i + 1][:60])
            raise ValueError(f"{path}:{i + 2}: expected {what} after 'ITEM: {item}', found {found}")
        return words[0]

    while i < nl:
        s = lines[i].strip()
        if not s:
            i += 1
            continue
        if not s.startswith("ITEM:"):
            raise ValueError(f"{path}:{i + 1}: expected an 'ITEM:' line, found {s[:60]!r}")
        item = s[5:].strip()
        if item == "TIMESTEP":
            w = value_line(i, item, "the timestep (an integer)")
            frame = dict(timestep=_count(w, f"{path}:{i + 2}", "ITEM: TIMESTEP: timestep"), box=None, columns={})
            frames.append(frame)
            count = None
            i += 2
            continue
        if frame is None:
            raise ValueError(f"{path}:{i + 1}: {item[:60]!r} before the first 'ITEM: TIMESTEP'")
        if item in ("NUMBER OF ATOMS", "NUMBER OF ENTRIES"):
            count = _count(value_line(i, item, "a count"), f"{path}:{i + 2}", f"ITEM: {item}:")
            frame["n"] = count
            i += 2
        elif item == "TIME":
            frame["time"] = _number(value_line(i, item, "a time"), f"{path}:{i + 2}", "ITEM: TIME:")
            i += 2
        elif item == "UNITS":
            frame["units"] = value_line(i, item, "a units name")
            i += 2
        elif item.startswith("BOX BOUNDS"):
            flags = item.split()[2:]
            tri = flags[:3] == ["xy", "xz", "yz"]
            bc = flags[3:] if tri else flags
            if len(bc) != 3 or not all(re.fullmatch(r"[pfsm]{2}", f) for f in bc):
                raise ValueError(f"{path}:{i + 1}: ITEM: {item[:60]}: expected 3 boundary flags (each "
                                 f"pp, ff, fs, fm, ss, sm, ..., e.g. 'ITEM: BOX BOUNDS pp pp ff'), found "
                                 f"{' '.join(bc)[:40]!r}")
            rows = []
            for k in range(3):
                where = f"{path}:{i + 2 + k}"
                words = lines[i + 1 + k].split() if i + 1 + k < nl else []
                if len(words) != (3 if tri else 2):
                    raise ValueError(f"{where}: ITEM: {item}: expected {'lo hi tilt' if tri else 'lo hi'} of "
                                     f"axis {'xyz'[k]}, found {(lines[i + 1 + k][:60] if words else 'nothing')!r}")
                rows.append([_number(w, where, f"ITEM: {item}: bound of axis {'xyz'[k]}") for w in words])
                if not rows[-1][1] > rows[-1][0]:
                    raise ValueError(f"{where}: ITEM: {item}: axis {'xyz'[k]} upper bound {words[1]} is not "
                                     f"greater than the lower {words[0]}")
            frame["box"] = _box_from_bounds(flags, rows)
            i += 4
        elif item.startswith("ATOMS") or item.startswith("ENTRIES"):
            this_kind, *names = item.split()
            if this_kind != kind:
                other = "read_local_dump" if this_kind == "ENTRIES" else "read_dump"
                raise ValueError(f"{path}:{i + 1}: 'ITEM: {this_kind}' — this is a "
                                 f"{'local' if this_kind == 'ENTRIES' else 'per-atom'} dump; use {other}")
            if count is None:
                raise ValueError(f"{path}:{i + 1}: ITEM: {this_kind} without a NUMBER OF ... line")
            if not names:
                raise ValueError(f"{path}:{i + 1}: ITEM: {this_kind} names no columns")
            if len(set(names)) != len(names):
                raise ValueError(f"{path}:{i + 1}: ITEM: {this_kind}: a column appears twice ({' '.join(names)})")
            block = lines[i + 1: i + 1 + count]
            stop = next((k for k, line in enumerate(block) if line.lstrip().startswith("ITEM:")), len(block))
            if stop != count:
                raise ValueError(f"{path}:{i + 2 + stop}: frame at step {frame['timestep']} is truncated "
                                 f"({stop} of {count} lines of ITEM: {this_kind})")
            rows = [(i + 2 + k, line) for k, line in enumerate(block)]
            ints = tuple(k for k, name in enumerate(names) if name in _INT_COLUMNS)
            data = _table(path, f"ITEM: {this_kind} (step {frame['timestep']})", rows, (len(names),),
                          " ".join(names), integer_columns=ints)
            cols = {}
            for k, name in enumerate(names):
                c = data[:, k]
                cols[name] = c.astype(np.int64) if name in _INT_COLUMNS else c.copy()
            frame["columns"] = cols
            i += 1 + count
        else:
            # an ITEM this reader does not interpret: keep its lines as text
            j = i + 1
            while j < nl and not lines[j].lstrip().startswith("ITEM:"):
                j += 1
            frame.setdefault("extra", {})[item] = lines[i + 1: j]
            i = j
    for fr in frames:
        if "n" not in fr:
            raise ValueError(f"{path}: frame at step {fr['timestep']} has no NUMBER OF ... item")
    return frames


def read_dump(path) -> list[dict]:
    """Read a LAMMPS text dump (``dump custom`` or ``dump atom``; ``.gz`` too), all frames.

    Each frame is a dict: ``timestep`` (int), ``n`` (atoms), ``box`` ``{"lo": (3,), "hi": (3,),
    "tilt": (xy, xz, yz) or None, "flags": ("pp", "pp", "ff")}`` (triclinic bounds are converted to
    lo/hi), optional ``time``/``units``, and ``columns``: ``{name: (n,) array}`` named as in the
    ``ITEM: ATOMS`` line (id, type, x, y, z, vx, ..., radius or diameter, omegax, ..., fx, ...);
    id, type, ix/iy/iz and other integer attributes are int64, the rest float64.
    """
    return _read_frames(path, "ATOMS")


def read_local_dump(path) -> list[dict]:
    """Read a LAMMPS ``dump local`` text file (e.g. of ``compute property/local patom1 patom2`` and
    ``compute pair/local``), all frames: like :func:`read_dump`, with ``columns`` named as in the
    ``ITEM: ENTRIES`` line (``c_prop[1]``, ``c_pl[2]``, or ``patom1 patom2 fx fy fz`` as written by
    :func:`write_dump`)."""
    return _read_frames(path, "ENTRIES")


def dump_positions(frame: dict, unwrap: bool = True) -> np.ndarray:
    """(n, 3) positions of a dump frame: from xu/yu/zu, or x/y/z (or scaled xs/ys/zs), with the
    image flags ix/iy/iz applied when present and ``unwrap`` is True."""
    cols = frame["columns"]
    box = frame["box"]
    lo, hi = np.asarray(box["lo"]), np.asarray(box["hi"])
    L = hi - lo
    n = frame["n"]
    if all(c in cols for c in ("xu", "yu", "zu")):
        return np.stack([cols["xu"], cols["yu"], cols["zu"]], axis=1).astype(np.float64)
    if all(c in cols for c in ("x", "y", "z")):
        x = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)
    elif all(c in cols for c in ("xs", "ys", "zs")):
        if box["tilt"] is not None:
            raise ValueError("scaled coordinates of a triclinic box are not converted; dump x y z")
        x = lo + np.stack([cols["xs"], cols["ys"], cols["zs"]], axis=1) * L
    else:
        raise ValueError(f"dump frame at step {frame['timestep']} has no position columns "
                         f"(x y z, xu yu zu or xs ys zs); it has {sorted(cols)}")
    if unwrap and all(c in cols for c in ("ix", "iy", "iz")) and n:
        xy, xz, yz = box["tilt"] if box["tilt"] is not None else (0.0, 0.0, 0.0)
        ix, iy, iz = cols["ix"], cols["iy"], cols["iz"]
        x[:, 0] += ix * L[0] + iy * xy + iz * xz
        x[:, 1] += iy * L[1] + iz * yz
        x[:, 2] += iz * L[2]
    return x


def _bounds_text(lo, hi, per) -> str:
    flags = " ".join("pp" if p else "ff" for p in per)
    rows = "".join(f"{_num(lo[a])} {_num(hi[a])}\n" for a in range(3))
    return f"ITEM: BOX BOUNDS {flags}\n{rows}"


def contacts_path(path) -> str:
    """The companion local-dump file name of :func:`write_dump`: ``a/b.lammpstrj`` → ``a/b.contacts.lammpstrj``."""
    root, ext = os.path.splitext(os.fspath(path))
    return root + ".contacts" + (ext or ".dump")


def write_dump(path, step: int, state, lower, upper, periodic, contacts=None) -> dict:
    """Write one frame of ``state`` as a LAMMPS ``dump custom`` text file, atomically.

    Columns ``id type x y z vx vy vz omegax omegay omegaz radius ix iy iz``: positions folded into
    the box along periodic axes with their image flags (so x + ix·Lx is the unwrapped position), type
    = species index + 1, box flags ``pp`` (periodic) / ``ff``; numbers in shortest exact decimal.
    ``contacts = (pairs, forces)``: ``pairs`` (M, 2) 0-based particle indices, ``forces`` (M, 3) the
    force on the first particle; written to the companion ``dump local`` file
    :func:`contacts_path` (``ITEM: ENTRIES patom1 patom2 fx fy fz``, atom ids).
    Returns ``{"particles": path}`` plus ``"contacts": path`` when contacts are given.
    A series of frames is a set of such files (``name.000500.lammpstrj``, ...), which OVITO and
    ParaView open as one time series.
    """
    lo, hi = _box3(lower, upper)
    per = _periodic3(periodic)
    x = np.asarray(state.x, dtype=np.float64)
    xw, img = _wrap_with_images(x, lo, hi, per)
    ids = np.asarray(state.ids, dtype=np.int64)
    types = np.asarray(state.species, dtype=np.int64) + 1
    v = np.asarray(state.v, dtype=np.float64)
    w = np.asarray(state.omega, dtype=np.float64)
    r = np.asarray(state.radius, dtype=np.float64)
    head = (f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ATOMS\n{state.n}\n" + _bounds_text(lo, hi, per)
            + "ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz radius ix iy iz\n")
    body = _format_rows("%d %d %r %r %r %r %r %r %r %r %r %r %d %d %d",
                        [ids, types, xw[:, 0], xw[:, 1], xw[:, 2], v[:, 0], v[:, 1], v[:, 2],
                         w[:, 0], w[:, 1], w[:, 2], r, img[:, 0], img[:, 1], img[:, 2]])
    out = {"particles": os.fspath(path)}
    if contacts is not None:
        try:
            pairs, forces = contacts
        except (TypeError, ValueError):
            raise ValueError("write_dump contacts must be a tuple (pairs (M, 2), forces (M, 3))") from None
        pairs = np.asarray(pairs)
        forces = np.asarray(forces, dtype=np.float64)
        if pairs.size == 0:
            pairs = np.zeros((0, 2), dtype=np.int64)
            forces = forces.reshape(0, 3)
        if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.dtype.kind not in "iu":
            raise ValueError(f"write_dump contact pairs have shape {pairs.shape}, dtype {pairs.dtype}: "
                             f"expected (M, 2) integer particle indices")
        if forces.shape != (pairs.shape[0], 3):
            raise ValueError(f"write_dump contact forces have shape {forces.shape}: expected "
                             f"({pairs.shape[0]}, 3)")
        if pairs.size and (pairs.min() < 0 or pairs.max() >= state.n):
            raise ValueError(f"write_dump contact pairs refer to particles {pairs.min()}..{pairs.max()}, "
                             f"allowed 0..{state.n - 1}")
        m = pairs.shape[0]
        chead = (f"ITEM: TIMESTEP\n{int(step)}\nITEM: NUMBER OF ENTRIES\n{m}\n" + _bounds_text(lo, hi, per)
                 + "ITEM: ENTRIES patom1 patom2 fx fy fz\n")
        cbody = _format_rows("%d %d %r %r %r", [ids[pairs[:, 0]], ids[pairs[:, 1]],
                                                 forces[:, 0], forces[:, 1], forces[:, 2]]) if m else ""
        cpath = contacts_path(path)
        atomic_write_text(cpath, chead + cbody)
        out["contacts"] = cpath
    atomic_write_text(path, head + body)
    return out
