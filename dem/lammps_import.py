"""Importing a LAMMPS run (data file, dumps, log or input) into a grainbridge run folder: the reverse
of :func:`dem.lammps.export_lammps` / :func:`dem.lammps.run_lammps` (issue #21).

Public API
----------
``import_lammps(data, out, dumps=(), local_dumps=(), log=None, input=None, force=False) -> ImportReport``
``ImportReport``            what was mapped, what was not (command, where, why), the files written
``read_commands(path, kind)``  the commands of an input script (``kind="input"``) or of the echo in a
                            ``log.lammps`` (``kind="log"``), as ``(where, line)``

What maps (each the exact inverse of the exporter's mapping, docs/lammps.md "Importing a LAMMPS
run"): ``units`` si, lj, cgs, micro, nano (consistent unit sets: the numbers are taken as they are;
real, metal, electron are refused), ``dimension``, ``boundary`` (p periodic, f not; s and m are
listed and treated as f), the box and the particles of the data file, ``timestep``, ``run`` (the
steps summed), ``neighbor`` (the skin), atom types → species (density from each atom's mass and
radius), ``pair_style gran/hooke`` and ``gran/hooke/history`` (kn, kt, gamma_n, gamma_t, xmu,
dampflag; the dashpot γ = γ_n · m_eff, exact only when a type pair has one m_eff, i.e. its types
have one mass each, otherwise listed), ``pair_style granular`` with ``hooke k γ damping velocity``
(or ``mass_velocity`` with one m_eff), ``hertz k_n e' damping tsuji`` / ``hertz/material E e' ν
damping tsuji`` (E* and r exactly; with k_n, ν = 0 and E = 2E*), ``tangential linear_history k_t x μ``
/ ``linear_nohistory 0 0``, ``neigh_modify exclude type``, ``group ... type``, ``fix gravity``
(``vector``), ``fix wall/gran`` ``xplane``/``yplane``/``zplane`` (``shear`` too) → plane walls,
``fix nve/sphere`` (``disc`` in 2D; on the free types when others are frozen), ``fix enforce2d``,
``fix freeze`` and ``fix move linear`` / ``rotate`` on frozen types (fixed species: the exporter's
fixed particles), ``thermo`` and the dump intervals. Every
other command — fixes, computes, regions, other pair styles or models — is listed with its line
and the reason. The run folder is what :func:`dem.lammps.run_lammps` writes: scene.toml (+
particles.csv), series.csv, snapshots/*.vtu + particles.pvd (one per dump frame), plus
import_report.md.
"""
from __future__ import annotations

import math
import os
import re
import shutil
import types as _types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from . import io as dio
from .errors import SceneError
from .io.lammps import (LAMMPS_4PI3, _box3, _is_number, _number, _wrap_with_images, dump_positions, read_data,
                        read_dump, read_local_dump)
from .laws.hertz import tsuji_alpha
from .lammps import _Frames, _frame_rows
from .run import RUN_FILES, RunWriter
from .scene import scene_from_dict
from .state import ParticleState

__all__ = ["import_lammps", "ImportReport", "read_commands", "REPORT_NAME", "CONSISTENT_UNITS"]

REPORT_NAME = "import_report.md"
#: LAMMPS unit styles in which every quantity is in one consistent set of base units (mass, length,
#: time): grainbridge takes the numbers as they are
CONSISTENT_UNITS = ("si", "lj", "cgs", "micro", "nano")
#: LAMMPS input commands (for telling the echoed commands of a log from its other output)
_COMMANDS = frozenset("""
angle_coeff angle_style atom_modify atom_style balance bond_coeff bond_style boundary box change_box clear
comm_modify comm_style compute compute_modify create_atoms create_bonds create_box delete_atoms
delete_bonds dielectric dihedral_style dimension displace_atoms dump dump_modify dynamical_matrix echo fix
fix_modify group group2ndx hyper improper_style include info jump kim kspace_modify kspace_style label
lattice log mass message min_modify min_style minimize minimize/kk molecule neb neigh_modify neighbor
newton next package pair_coeff pair_modify pair_style pair_write partition plugin prd print processors
python quit read_data read_dump read_restart region replicate rerun reset_atom_ids reset_mol_ids
reset_timestep restart run run_style server set shell special_bonds suffix tad temper thermo thermo_modify
thermo_style third_order timer timestep uncompute undump unfix units variable velocity write_coeff
write_data write_dump write_restart
""".split())
#: commands that only shape LAMMPS' own output or bookkeeping: nothing to map, listed as such
_OUTPUT_ONLY = {"compute": "output only (series.csv computes E_trans, E_rot from the dump frames)",
                "variable": "a variable (its uses are read where they occur)",
                "thermo_style": "LAMMPS' screen output", "thermo_modify": "LAMMPS' screen output",
                "dump_modify": "dump format", "print": "printed text", "log": "LAMMPS' log file",
                "echo": "LAMMPS' echo", "atom_modify": "atom bookkeeping (map)",
                "comm_modify": "communication (comm_modify vel yes is what granular runs need)",
                "newton": "communication", "processors": "MPI layout", "undump": "output",
                "write_data": "output", "write_restart": "output", "write_dump": "output", "restart": "output",
                "reset_timestep": "the step counter", "uncompute": "output", "package": "acceleration",
                "suffix": "acceleration", "timer": "timing", "info": "output"}


#: commands that change the physics: after a run they are not applied (the scene is one run)
_SETUP = frozenset(("units", "dimension", "boundary", "atom_style", "pair_style", "pair_coeff", "fix", "unfix",
                    "timestep", "neighbor", "neigh_modify", "group", "velocity", "set", "displace_atoms",
                    "change_box", "read_data"))
#: why other common commands are not mapped
_COMMAND_REASONS = {
    "include": "the included file is not read by this importer: give the log (--log), whose echo has its commands",
    "jump": "a loop or jump in the input: give the log (--log), which echoes what ran",
    "label": "a loop label: give the log (--log), which echoes what ran",
    "next": "a loop: give the log (--log), which echoes what ran",
    "read_restart": "a restart file is LAMMPS' binary state: the particles are those of the DATA file given",
    "create_atoms": "atoms created by the input: the particles are those of the DATA file given",
    "delete_atoms": "atoms deleted by the input: the particles are those of the DATA file given",
    "create_box": "a box made by the input: the box is the DATA file's",
    "lattice": "a lattice for create_atoms",
    "minimize": "an energy minimisation, which grainbridge does not run",
    "kspace_style": "long-range electrostatics, which granular scenes have not",
    "bond_style": "bonds, which grainbridge's particles have not",
    "special_bonds": "bonds, which grainbridge's particles have not",
}
#: why common fixes are not mapped
_FIX_REASONS = {
    "langevin": "a thermostat (random and drag forces), which grainbridge's scenes have not",
    "viscous": "a drag force on every particle, which grainbridge's scenes have not",
    "move": "prescribed motion of atoms that are not frozen (fix freeze): LAMMPS' contacts take their own mass in "
            "m_eff, grainbridge's fixed species an infinite one, so it is not the same physics",
    "setforce": "forces overridden", "addforce": "an added force", "aveforce": "averaged forces",
    "deform": "a deforming box (grainbridge's domain is fixed)",
    "pour": "atoms inserted during the run (grainbridge's particles are those of the start)",
    "wall/gran/region": "a region wall: regions are not inverted by this importer",
    "rigid": "rigid bodies", "rigid/small": "rigid bodies", "spring": "a spring force",
    "heat": "heat", "temp/rescale": "a thermostat", "temp/berendsen": "a thermostat",
    "nve": "point particles' integration without rotation (grainbridge integrates rotation: fix nve/sphere)",
    "nve/limit": "a capped integrator",
}


@dataclass
class ImportReport:
    """What :func:`import_lammps` did. ``mapped``: (where, command, what it became);
    ``unmapped``: (where, command, why not); ``ignored``: (where, command, why nothing to map);
    ``notes``: about the series and snapshots; ``scene_loads``: scene.toml loads with
    :func:`dem.load_scene` (else ``scene_error`` says why)."""
    out: Path
    mapped: list = field(default_factory=list)
    unmapped: list = field(default_factory=list)
    ignored: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    scene_loads: bool = False
    scene_error: Optional[str] = None
    frames: int = 0
    files: dict = field(default_factory=dict)

    def text(self) -> str:
        L = [f"# Import of a LAMMPS run into {self.out}", ""]
        if self.scene_loads:
            L.append("scene.toml loads with dem.load_scene: the physics listed as mapped below is the LAMMPS run's.")
        else:
            L.append(f"scene.toml does NOT load with dem.load_scene: {self.scene_error}")
        L.append(f"{self.frames} dump frame(s) became series.csv rows and snapshots/*.vtu (particles.pvd).")
        L += ["", f"## Mapped ({len(self.mapped)})", ""]
        L += [f"- `{c}` ({w}): {what}" for w, c, what in self.mapped] or ["- nothing"]
        L += ["", f"## Not mapped ({len(self.unmapped)})", ""]
        L += [f"- `{c}` ({w}): {why}" for w, c, why in self.unmapped] or ["- nothing: every command was mapped"]
        L += ["", f"## Nothing to map ({len(self.ignored)})", ""]
        L += [f"- `{c}` ({w}): {why}" for w, c, why in self.ignored] or ["- none"]
        L += ["", "## Notes", ""]
        L += [f"- {n}" for n in self.notes] or ["- none"]
        return "\n".join(L) + "\n"


# --------------------------------------------------------------------------------------------------
# commands of an input script or of a log's echo
# --------------------------------------------------------------------------------------------------
def _strip_hash(line: str) -> str:
    """The line without its comment ('#' outside quotes)."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return line[:k]
    return line


def _joined(path: str) -> list[tuple[str, str]]:
    """(``path:line``, text) with '&' continuations joined and comments removed."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{path}: not found" if not p.exists() else f"{path}: not a file")
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file (byte {exc.start}); a LAMMPS input or log is text") from None
    out, buf, start = [], "", 0
    for lineno, raw in enumerate(lines, 1):
        s = _strip_hash(raw).rstrip()
        if not buf:
            start = lineno
        if s.endswith("&"):
            buf += s[:-1] + " "
            continue
        buf += s
        if buf.strip():
            out.append((f"{path}:{start}", buf.strip()))
        buf = ""
    if buf.strip():
        out.append((f"{path}:{start}", buf.strip()))
    return out


_VAR = re.compile(r"\$\{([A-Za-z0-9_]+)\}|\$([A-Za-z0-9_])")


def read_commands(path, kind: str = "input") -> list[tuple[str, str]]:
    """The commands LAMMPS ran, as (``path:line``, line).

    ``kind="log"``: the echo in ``log.lammps`` (LAMMPS echoes each input line, and again after
    substituting its variables: lines still holding ``$`` are skipped, their substituted echo
    follows); lines whose first word is not a LAMMPS command are output and skipped.
    ``kind="input"``: an input script, with ``index``/``string`` variables and ``equal`` variables
    of a plain number substituted (``-var`` overrides of the command line cannot be known: a line
    with an unknown variable is kept as it is, and then listed as not mapped).
    """
    if kind not in ("input", "log"):
        raise ValueError(f"kind = {kind!r}: allowed 'input' or 'log'")
    path = os.fspath(path)
    out = []
    variables: dict[str, str] = {}
    for where, line in _joined(path):
        words = line.split()
        if words[0] not in _COMMANDS:
            if kind == "input":
                out.append((where, line))            # listed as an unknown command
            continue
        if kind == "log":
            if "$" in line or words[1:3] == ["CPU", "="]:    # before substitution; read_data's own output
                continue
            out.append((where, line))
            continue
        if words[0] == "variable" and len(words) >= 4 and words[2] in ("index", "string", "equal"):
            value = " ".join(words[3:]).strip("\"'")
            if words[2] == "index" and words[1] in variables:
                pass                                  # LAMMPS: an index variable is not redefined
            elif words[2] != "equal" or _is_number(value):
                variables[words[1]] = value
        line = _VAR.sub(lambda m: variables.get(m.group(1) or m.group(2), m.group(0)), line)
        out.append((where, line))
    return out


# --------------------------------------------------------------------------------------------------
# the mapping
# --------------------------------------------------------------------------------------------------
class _Bad(ValueError):
    """A command that is understood but cannot be mapped (its reason)."""


class _Refused(ValueError):
    """A command that makes the whole run impossible to import (units metal, another atom style)."""


def _float(word: str, what: str) -> float:
    """A finite float of a command's word, or _Bad (the command is listed, not mapped)."""
    try:
        return _number(word, "command", what)
    except ValueError as exc:
        raise _Bad(str(exc).removeprefix("command: ")) from None


def _types_of(spec: str, ntypes: int) -> list[int]:
    """LAMMPS type ranges: ``3``, ``*``, ``2*``, ``*4``, ``2*4``."""
    if "*" not in spec:
        k = int(spec)
        if not 1 <= k <= ntypes:
            raise _Bad(f"atom type {k} outside 1..{ntypes}")
        return [k]
    a, b = spec.split("*", 1)
    lo = int(a) if a else 1
    hi = int(b) if b else ntypes
    return list(range(max(lo, 1), min(hi, ntypes) + 1))


class _Import:
    """The state built command by command."""

    def __init__(self, data: dict, report: ImportReport):
        self.data = data
        self.r = report
        self.ntypes = int(max(data["ntypes"], int(data["type"].max()) if data["natoms"] else 1))
        self.units = None
        self.dim = 3
        self.boundary = ["p", "p", "p"]      # LAMMPS' default
        self.boundary_given = False
        self.dt = None
        self.steps = 0
        self.skin = None
        self.gravity = np.zeros(3)
        self.pair = None            # {(a, b): (normal dict, tangential dict or None)} per type pair
        self.pair_style = None
        self.excluded: set = set()
        self.groups: dict[str, Optional[set]] = {"all": None}
        self.walls: list[dict] = []  # {"wall": dict, "normal": ..., "tangential": ..., "types": set, "fix": id}
        self.integrated = False
        self.frozen: set = set()     # types under fix freeze (fixed species; set by _frozen_types first)
        self.moves: dict = {}        # type → the species' fixed motion (fix move linear / rotate)
        self.integrated_types = None  # types of fix nve/sphere on a group (None: all)
        self.dumps: list[dict] = []  # {"id", "style", "every", "file", "columns"}
        self.computes: dict[str, tuple[str, list[str]]] = {}
        self.thermo = None
        self.changed_state = False
        self.ran = False
        # masses per type (LAMMPS: density · 4/3 π r³ in 2D and 3D alike)
        r = 0.5 * data["diameter"]
        self.lmass = data["density"] * (LAMMPS_4PI3 * r * r * r)
        self.mass_of_type = {}
        for t in range(1, self.ntypes + 1):
            m = self.lmass[data["type"] == t]
            if m.size:
                self.mass_of_type[t] = (float(m.min()), float(m.max()), int(m.size))

    # ---- helpers
    def meff_pair(self, a: int, b: int):
        """The one m_eff of type pair (a, b), None if no pair exists; _Bad if there are several."""
        if a not in self.mass_of_type or b not in self.mass_of_type:
            return None
        if a in self.frozen or b in self.frozen:       # fix freeze: m_eff = the free atom's mass
            if a in self.frozen and b in self.frozen:
                return None                            # frozen pairs: no force acts on either
            return self.meff_wall(b if a in self.frozen else a)
        (ma0, ma1, na), (mb0, mb1, nb) = self.mass_of_type[a], self.mass_of_type[b]
        if a == b and na < 2:
            return None
        if ma0 != ma1 or mb0 != mb1:
            raise _Bad(f"types {a} and {b} hold atoms of different masses ({ma0!r}..{ma1!r}, {mb0!r}..{mb1!r}): "
                       f"LAMMPS damps per unit reduced mass (m_eff gamma_n), grainbridge's dashpot is one gamma "
                       f"per species pair, so gamma = gamma_n m_eff exists only with one m_eff per type pair")
        return ma0 * mb0 / (ma0 + mb0)

    def meff_wall(self, a: int):
        if a not in self.mass_of_type:
            return None
        m0, m1, _ = self.mass_of_type[a]
        if m0 != m1:
            raise _Bad(f"type {a} holds atoms of different masses ({m0!r}..{m1!r}): a wall's m_eff is the "
                       f"particle's mass, so gamma = gamma_n m_eff is not one number for the species")
        return m0

    def present_pairs(self):
        ts = sorted(self.mass_of_type)
        return [(a, b) for i, a in enumerate(ts) for b in ts[i:]
                if not (a == b and self.mass_of_type[a][2] < 2) and not (a in self.frozen and b in self.frozen)]

    # ---- gran/hooke coefficients → (normal, tangential) dicts for one m_eff
    @staticmethod
    def gran_words(words: list[str], what: str):
        if len(words) < 6:
            raise _Bad(f"{what}: expected kn kt gamma_n gamma_t xmu dampflag, found {' '.join(words)!r}")
        kn = _float(words[0], "kn")
        gn = _float(words[2], "gamma_n")
        kt = 2.0 / 7.0 * kn if words[1] == "NULL" else _float(words[1], "kt")
        gt = 0.5 * gn if words[3] == "NULL" else _float(words[3], "gamma_t")
        xmu = _float(words[4], "xmu")
        damp = words[5]
        if damp not in ("0", "1"):
            raise _Bad(f"dampflag {damp!r}: allowed 0 or 1")
        return kn, kt, gn, gt, xmu, int(damp), words[6:]

    @staticmethod
    def gran_laws(style: str, c, meff, label: str):
        kn, kt, gn, gt, xmu, damp, _ = c
        if gn != 0.0 and meff is None:
            raise _Bad(f"{label}: no particles to take m_eff from")
        normal = {"law": "linear", "stiffness": kn, "damping": gn * meff if gn != 0.0 else 0.0}
        gt_eff = gt if damp == 1 else 0.0
        if style == "hooke":
            if gt_eff != 0.0 and xmu != 0.0:
                raise _Bad(f"{label}: gran/hooke with gamma_t = {gt!r}, xmu = {xmu!r} is a tangential dashpot "
                           f"without a spring, which no grainbridge tangential law is")
            return normal, None
        if gt_eff != 0.0 and meff is None:
            raise _Bad(f"{label}: no particles to take m_eff from")
        tang = {"stiffness": kt, "damping": gt_eff * meff if gt_eff != 0.0 else 0.0, "friction": xmu}
        return normal, tang

    # ---- commands
    def command(self, where: str, line: str) -> None:
        words = line.split()
        cmd = words[0]
        if self.ran and cmd in _SETUP:
            self.r.unmapped.append((where, line, "after a run: the imported scene is the setup of the first run; "
                                                 "a change between runs is not mapped"))
            return
        try:
            handler = getattr(self, "c_" + cmd.replace("/", "_"), None)
            if handler is not None:
                handler(where, line, words[1:])
            elif cmd in _COMMAND_REASONS:
                self.r.unmapped.append((where, line, _COMMAND_REASONS[cmd]))
            elif cmd == "region":
                self.r.unmapped.append((where, line, "a region: the geometry of other commands (region walls, "
                                                     "inserts, groups), not inverted by this importer"))
            elif cmd in _OUTPUT_ONLY:
                self.r.ignored.append((where, line, _OUTPUT_ONLY[cmd]))
            elif cmd not in _COMMANDS:
                self.r.unmapped.append((where, line, f"{cmd!r} is not a LAMMPS command this importer knows"))
            else:
                self.r.unmapped.append((where, line, f"the command {cmd!r} has no grainbridge counterpart in "
                                                     f"this importer"))
        except _Refused:
            raise
        except _Bad as exc:
            self.r.unmapped.append((where, line, str(exc)))
        except (ValueError, IndexError) as exc:
            self.r.unmapped.append((where, line, f"cannot be read: {exc}"))

    def mapped(self, where, line, what):
        self.r.mapped.append((where, line, what))

    def c_units(self, where, line, a):
        if a[0] not in CONSISTENT_UNITS:
            raise _Refused(f"{where}: units {a[0]} cannot be imported: its quantities are not in one consistent "
                             f"set of base units (e.g. metal: time in ps, energy in eV, mass in g/mol), which "
                             f"grainbridge's numbers are; allowed: {', '.join(CONSISTENT_UNITS)}")
        self.units = a[0]
        self.mapped(where, line, f"consistent units: the numbers are taken as they are ({a[0]})")

    def c_dimension(self, where, line, a):
        if a[0] not in ("2", "3"):
            raise _Bad(f"dimension {a[0]!r}: allowed 2 or 3")
        self.dim = int(a[0])
        self.mapped(where, line, f"scene.dimension = {self.dim}")

    def c_boundary(self, where, line, a):
        if len(a) != 3:
            raise _Bad("expected 3 boundary flags")
        self.boundary = a
        self.boundary_given = True
        self.mapped(where, line, "domain.periodic = " + str([f == "p" for f in a]).lower())
        odd = [f"{'xyz'[k]} {f}" for k, f in enumerate(a) if f != "p" and set(f) - {"f"}]
        if odd:
            self.r.unmapped.append((where, line, f"shrink-wrapped boundaries ({', '.join(odd)}): grainbridge's "
                                                 f"domain is fixed; treated as f (the data file's box)"))

    def c_atom_style(self, where, line, a):
        if a[0] != "sphere":
            raise _Refused(f"{where}: atom_style {a[0]}: the importer reads atom_style sphere (granular) "
                             f"runs only")
        self.mapped(where, line, "spheres: radius and mass per atom")

    def c_read_data(self, where, line, a):
        if self.ran:
            raise _Bad("read_data after a run: the particles are those of the DATA file given to the importer")
        self.mapped(where, line, "the particles and the box: from the data file given to the importer")

    def c_timestep(self, where, line, a):
        self.dt = _float(a[0], "timestep")
        self.mapped(where, line, f"run.dt = {self.dt!r}")

    def c_run(self, where, line, a):
        n = int(float(a[0]))
        if any(w in ("upto", "start", "stop", "every") for w in a[1:]):
            raise _Bad("run with upto/start/stop/every: the steps are not counted")
        self.steps += n
        self.ran = True
        self.mapped(where, line, f"run.steps: {n} (total {self.steps})")

    def c_thermo(self, where, line, a):
        self.thermo = int(a[0])
        self.mapped(where, line, "the thermo interval (series.csv rows come from the dump frames)")

    def c_neighbor(self, where, line, a):
        skin = _float(a[0], "skin")
        if a[1:2] != ["bin"] and a[1:2] != ["nsq"]:
            raise _Bad(f"neighbor style {a[1:2]!r}")
        self.skin = skin
        self.mapped(where, line, f"run.skin = {self.skin!r}")

    def c_neigh_modify(self, where, line, a):
        k = 0
        while k < len(a):
            if a[k] == "exclude" and a[k + 1] == "type":
                i, j = sorted((int(a[k + 2]), int(a[k + 3])))
                self.excluded.add((i, j))
                self.mapped(where, line, f"types {i} and {j}: no interaction")
                k += 4
            elif a[k] in ("delay", "every", "check", "one", "page", "binsize"):
                k += 2
            elif a[k] == "exclude":
                raise _Bad("neigh_modify exclude other than 'type I J'")
            else:
                k += 1
        if not any(w == "exclude" for w in a):
            self.r.ignored.append((where, line, "neighbour list bookkeeping (grainbridge checks the skin itself)"))

    def c_group(self, where, line, a):
        if len(a) >= 3 and a[1] == "type":
            ts = set()
            for w in a[2:]:
                ts.update(_types_of(w, self.ntypes))
            self.groups[a[0]] = ts
            self.mapped(where, line, f"group {a[0]}: types {sorted(ts)}")
        else:
            self.groups[a[0]] = "unknown"
            raise _Bad("only groups of atom types ('group NAME type ...') are understood; fixes on this group "
                       "are not mapped")

    def c_mass(self, where, line, a):
        self.r.ignored.append((where, line, "atom_style sphere takes each atom's mass from its density"))

    def c_velocity(self, where, line, a):
        self.changed_state = True
        raise _Bad("sets velocities after read_data: the scene's particles are then the first dump frame at "
                   "step 0 if there is one (else the data file's)")

    def c_set(self, where, line, a):
        self.changed_state = True
        raise _Bad("changes atoms after read_data: the scene's particles are then the first dump frame at step "
                   "0 if there is one (else the data file's)")

    def c_displace_atoms(self, where, line, a):
        self.c_set(where, line, a)

    def c_pair_style(self, where, line, a):
        style = a[0]
        if self.pair_style is not None:
            self.pair = None
        self.pair_style = style
        if style == "none":
            self.pair = {}
            self.mapped(where, line, "no particle-particle interaction")
            return
        if style in ("gran/hooke", "gran/hooke/history"):
            c = self.gran_words(a[1:], style)
            if c[6]:
                raise _Bad(f"extra arguments {' '.join(c[6])!r} (limit_damping?) are not mapped")
            kind = "hooke" if style == "gran/hooke" else "history"
            pair = {}
            for (ta, tb) in self.present_pairs():
                label = f"types {ta} {tb}"
                pair[(ta, tb)] = self.gran_laws(kind, c, self.meff_pair(ta, tb) if (c[2] or c[3]) else 1.0, label)
            self.pair = pair
            self.mapped(where, line, "linear normal law k = kn, gamma = gamma_n m_eff per type pair"
                        + ("; tangential spring k_t = kt, gamma_t = gamma_t m_eff (dampflag 1, else 0), friction "
                           "= xmu" if kind == "history" else ""))
            if kind == "history":
                self.r.notes.append("tangential kinematics: LAMMPS' relative tangential velocity takes the radii as "
                                    "the spin's lever arms (grainbridge: a - delta/2), the same approximation the "
                                    "exporter names")
            return
        if style == "granular":
            self.pair = {}
            self.mapped(where, line, "per type pair: the pair_coeff lines below")
            return
        raise _Bad(f"pair_style {style}: the importer maps gran/hooke, gran/hooke/history, granular and none")

    def granular_laws(self, words: list[str], meff, label: str):
        """``hooke k γ damping velocity|mass_velocity`` + ``tangential linear_history|linear_nohistory``."""
        model = words[0] if words else ""
        if model not in ("hooke", "hertz", "hertz/material"):
            raise _Bad(f"{label}: normal model {model!r}: only hooke, hertz and hertz/material are inverted (dmt, jkr "
                       f"have no grainbridge counterpart)")
        nargs = 3 if model == "hertz/material" else 2
        if len(words) < 1 + nargs:
            raise _Bad(f"{label}: {model} needs {nargs} numbers")
        k = _float(words[1], f"{model} k")
        g = _float(words[2], f"{model} damping")
        nu = _float(words[3], "hertz/material poisson ratio") if model == "hertz/material" else None
        rest = words[1 + nargs:]
        damping = "viscoelastic"
        tang = None
        i = 0
        seen_t = False
        while i < len(rest):
            w = rest[i]
            if w == "damping":
                damping = rest[i + 1]
                i += 2
            elif w == "tangential":
                seen_t = True
                tmodel = rest[i + 1]
                if tmodel == "linear_nohistory" and _float(rest[i + 2], "x") == 0.0 and \
                        _float(rest[i + 3], "mu") == 0.0:
                    tang = None
                    i += 4
                elif tmodel == "linear_history":
                    tang = (_float(rest[i + 2], "k_t"), _float(rest[i + 3], "x"), _float(rest[i + 4], "mu"))
                    i += 5
                else:
                    raise _Bad(f"{label}: tangential {tmodel} {' '.join(rest[i + 2:i + 4])}: only linear_history and "
                               f"linear_nohistory 0 0 are mapped")
            else:
                raise _Bad(f"{label}: {w!r} (rolling, twisting, limit_damping ...) is not mapped by this importer")
        if not seen_t:
            raise _Bad(f"{label}: no tangential model")
        if model != "hooke":
            return self.hertz_laws(model, k, g, nu, damping, tang, label)
        if g == 0.0:
            gamma = 0.0                                  # no dashpot, whatever the damping model
        elif damping == "velocity":
            gamma = g
        elif damping == "mass_velocity":
            if g != 0.0 and meff is None:
                raise _Bad(f"{label}: no particles to take m_eff from")
            gamma = g * meff if g != 0.0 else 0.0
        else:
            raise _Bad(f"{label}: damping {damping}: only velocity and mass_velocity are linear dashpots")
        normal = {"law": "linear", "stiffness": k, "damping": gamma}
        if tang is None:
            return normal, None
        return normal, {"stiffness": tang[0], "damping": tang[1] * gamma, "friction": tang[2]}

    def hertz_laws(self, model, k, g, nu, damping, tang, label):
        """The inverse of Hertz.lammps_granular: F = k_n a δ − α(e') √(m_eff k_n a) v_n (a = √(R* δ))
        is grainbridge's Hertz with K = k_n √R* = 4/3 E* √R* and D = α(e') = √5 |β(r)|."""
        if g == 0.0:
            r = 1.0
        elif damping == "tsuji":
            b = tsuji_alpha(g) / math.sqrt(5.0)
            if not 0.0 <= b < 1.0:
                raise _Bad(f"{label}: damping tsuji {g!r} gives D = {tsuji_alpha(g)!r}, beyond the critical sqrt(5) "
                           f"of a restitution in (0, 1]")
            r = math.exp(-math.pi * b / math.sqrt(1.0 - b * b))
        else:
            raise _Bad(f"{label}: {model} with damping {damping}: only tsuji (grainbridge's Hertz dashpot) is "
                       f"inverted")
        if model == "hertz/material":
            normal = {"law": "hertz", "youngs_modulus": k, "poisson_ratio": nu, "restitution": r}
        else:
            # k_n = 4/3 E*: E and nu are not told apart; nu = 0 keeps E* (the force law) exact
            normal = {"law": "hertz", "youngs_modulus": 1.5 * k, "poisson_ratio": 0.0, "restitution": r}
            note = ("hertz k_n: LAMMPS' k_n = 4/3 E* does not tell E and nu apart; imported as poisson_ratio = 0, "
                    "youngs_modulus = 2 E* = 3/2 k_n (the force law is exact; the Rayleigh-time dt check uses E, nu)")
            if note not in self.r.notes:
                self.r.notes.append(note)
        if tang is None:
            return normal, None
        if tang[1] != 0.0:
            raise _Bad(f"{label}: a tangential damping x = {tang[1]!r} times Hertz's overlap-dependent normal damping "
                       f"is no grainbridge sliding law (its dashpot is a constant gamma_t)")
        return normal, {"stiffness": tang[0], "damping": 0.0, "friction": tang[2]}

    def c_pair_coeff(self, where, line, a):
        if self.pair_style in ("gran/hooke", "gran/hooke/history", "none"):
            if a[:2] != ["*", "*"] or len(a) > 2:
                raise _Bad("gran pair styles take 'pair_coeff * *'")
            self.r.ignored.append((where, line, "the gran pair style's one coefficient set"))
            return
        if self.pair_style != "granular":
            raise _Bad(f"pair_coeff of pair_style {self.pair_style}")
        ta, tb = _types_of(a[0], self.ntypes), _types_of(a[1], self.ntypes)
        keys = sorted({(min(i, j), max(i, j)) for i in ta for j in tb})
        done = []
        try:
            for key in keys:
                if key not in self.present_pairs():
                    self.pair.pop(key, None)
                    continue
                label = f"types {key[0]} {key[1]}"
                needs = "mass_velocity" in a
                meff = self.meff_pair(*key) if needs else None
                self.pair[key] = self.granular_laws(a[2:], meff, label)
                done.append(key)
        except _Bad:
            for key in keys:                  # an earlier pair_coeff's law no longer holds for these pairs
                self.pair.pop(key, None)
            raise
        if done:
            self.mapped(where, line, f"type pair(s) {done}: linear law (and tangential spring)")

    def c_fix(self, where, line, a):
        fid, group, style, args = a[0], a[1], a[2], a[3:]
        if style == "gravity":
            if group != "all":
                raise _Bad("gravity on a group other than all")
            mag = _float(args[0], "magnitude")
            if len(args) != 5 or args[1] != "vector":
                raise _Bad("fix gravity other than 'MAG vector x y z' (chute, spherical, variables)")
            vec = np.array([_float(w, "vector") for w in args[2:5]])
            n = float(np.linalg.norm(vec))
            if n == 0.0:
                raise _Bad("zero gravity vector")
            self.gravity = self.gravity + mag * vec / n
            self.mapped(where, line, f"domain.gravity = {[float(v) for v in self.gravity]}")
            return
        if style == "freeze":
            ts = self.group_types(group, "fix freeze")
            self.mapped(where, line, f"types {sorted(ts)}: fixed species (not integrated; a contact with a free "
                                     f"particle takes its mass as m_eff, as grainbridge's infinite mass does)")
            return
        if style == "move":
            self.fix_move(where, line, group, args)
            return
        if style == "nve/sphere":
            if group != "all":
                ts = self.group_types(group, "fix nve/sphere")
                rest = set(self.mass_of_type) - ts
                if rest - self.frozen:
                    raise _Bad(f"integrates only types {sorted(ts)}: types {sorted(rest - self.frozen)} would stand "
                               f"still without being frozen (fix freeze), which is not mapped")
                self.integrated_types = ts
            extra = [w for w in args if w not in ("disc", "update", "dipole", "dipole/dlm")]
            if extra or "update" in args:
                raise _Bad(f"nve/sphere options {' '.join(args)!r}")
            if "disc" in args and self.dim != 2:
                raise _Bad("disc in 3D")
            if self.dim == 2 and "disc" not in args:
                self.r.unmapped.append((where, line, "2D without disc: LAMMPS integrates spheres' inertia "
                                                     "(2/5 m a^2), grainbridge's disks have 1/2 m a^2"))
            self.integrated = True
            self.mapped(where, line, "velocity Verlet of translation and rotation (grainbridge's integrator)")
            return
        if style == "enforce2d":
            self.mapped(where, line, "2D (disks in the x-y plane)")
            return
        if style in ("wall/gran",):
            self.fix_wall(where, line, fid, group, args)
            return
        if style in ("ave/time", "print", "ave/atom", "ave/chunk", "ave/histo"):
            self.r.ignored.append((where, line, "output only"))
            return
        why = _FIX_REASONS.get(style, "no grainbridge counterpart in this importer")
        raise _Bad(f"fix {style}: {why} (only gravity, nve/sphere, enforce2d and wall/gran planes are mapped)")

    def group_types(self, group: str, what: str) -> set:
        ts = self.groups.get(group)
        if group == "all":
            return set(range(1, self.ntypes + 1))
        if not isinstance(ts, set):
            raise _Bad(f"{what} on group {group!r}, which is not a group of atom types")
        return ts

    def fix_move(self, where, line, group, args):
        """``fix move linear vx vy vz`` / ``rotate Px Py Pz Rx Ry Rz period`` on frozen types → their
        species' fixed motion (the exporter's mapping, inverted)."""
        ts = self.group_types(group, "fix move")
        if not ts <= self.frozen:
            raise _Bad(f"fix move on types {sorted(ts - self.frozen)} that are not frozen (fix freeze): "
                       + _FIX_REASONS["move"])
        if args and args[0] == "linear" and len(args) == 4 and "NULL" not in args:
            u = [_float(w, "velocity") for w in args[1:4]]
            motion = {"velocity": u[:self.dim]}
        elif args and args[0] == "rotate" and len(args) == 8:
            c = [_float(w, "point") for w in args[1:4]]
            ax = np.array([_float(w, "axis") for w in args[4:7]])
            period = _float(args[7], "period")
            n = float(np.linalg.norm(ax))
            if n == 0.0 or period == 0.0:
                raise _Bad("a zero rotation axis or period")
            om = (2.0 * math.pi / period) * ax / n
            if self.dim == 2:
                if abs(om[0]) > 0.0 or abs(om[1]) > 0.0:
                    raise _Bad("2D: a rotation about an axis other than z")
                motion = {"angular_velocity": float(om[2]), "rotation_center": c[:2]}
            else:
                motion = {"angular_velocity": [float(o) for o in om], "rotation_center": c}
        else:
            raise _Bad("fix move other than 'linear vx vy vz' (no NULL) or 'rotate Px Py Pz Rx Ry Rz period' "
                       "(wiggle, variable, transrot: no grainbridge motion)")
        for t in ts:
            if t in self.moves:
                raise _Bad(f"type {t} already has a fix move")
            self.moves[t] = motion
        self.mapped(where, line, f"types {sorted(ts)}: fixed = {motion}")

    def fix_wall(self, where, line, fid, group, args):
        gtypes = self.groups.get(group, "missing")
        if gtypes == "missing":
            raise _Bad(f"group {group!r} is not defined")
        if gtypes == "unknown":
            raise _Bad(f"group {group!r} is not a group of types")
        types_ = sorted(self.mass_of_type) if gtypes is None else sorted(t for t in gtypes if t in self.mass_of_type)
        model = args[0]
        if model in ("hooke", "hooke/history"):
            c = self.gran_words(args[1:], f"wall/gran {model}")
            rest = c[6]

            def laws(t):
                return self.gran_laws("hooke" if model == "hooke" else "history", c,
                                      self.meff_wall(t) if (c[2] or c[3]) else 1.0, f"{fid} with type {t}")
        elif model == "granular":
            k = next((i for i, w in enumerate(args) if w in ("xplane", "yplane", "zplane", "zcylinder", "region")),
                     None)
            if k is None:
                raise _Bad("no wall style")
            mw = args[1:k]
            rest = args[k:]
            needs = "mass_velocity" in mw

            def laws(t):
                return self.granular_laws(mw, self.meff_wall(t) if needs else None, f"{fid} with type {t}")
        else:
            raise _Bad(f"wall/gran {model}: the importer maps hooke, hooke/history and granular")
        if not rest or rest[0] not in ("xplane", "yplane", "zplane"):
            raise _Bad(f"wall style {rest[0] if rest else ''!r}: only axis-aligned planes (xplane, yplane, zplane) "
                       f"are mapped (cylinders and regions are not)")
        axis = "xyz".index(rest[0][0])
        lo, hi = rest[1], rest[2]
        opts = rest[3:]
        vel = [0.0, 0.0, 0.0]
        contacts = False
        i = 0
        while i < len(opts):
            if opts[i] == "shear":
                vel["xyz".index(opts[i + 1])] = _float(opts[i + 2], "shear velocity")
                i += 3
            elif opts[i] == "contacts":
                contacts = True
                i += 1
            elif opts[i] == "wiggle":
                raise _Bad("wiggle: an oscillating plane is not mapped")
            else:
                raise _Bad(f"wall/gran option {opts[i]!r}")
        planes = []
        for place, sign in ((lo, 1.0), (hi, -1.0)):
            if place == "NULL":
                continue
            p = [0.0, 0.0, 0.0]
            p[axis] = _float(place, "plane position")
            nrm = [0.0, 0.0, 0.0]
            nrm[axis] = sign
            planes.append((p, nrm))
        if self.boundary[axis] == "p":
            raise _Bad("a plane normal to a periodic axis")
        entry = {"fix": fid, "planes": planes, "velocity": vel, "contacts": contacts,
                 "laws": {t: laws(t) for t in types_}}
        self.walls.append(entry)
        self.mapped(where, line, f"{len(planes)} plane wall(s) normal to {'xyz'[axis]}"
                    + (f", moving at {vel}" if any(vel) else "") + f", laws with types {types_}")

    def c_dump(self, where, line, a):
        did, group, style, every, fname = a[0], a[1], a[2], int(a[3]), a[4]
        if style not in ("custom", "local", "atom"):
            raise _Bad(f"dump style {style}: the importer reads custom, atom and local text dumps")
        self.dumps.append({"id": did, "style": style, "every": every, "file": fname, "columns": a[5:]})
        self.mapped(where, line, f"dump {style} every {every} steps ({fname})")

    def c_compute(self, where, line, a):
        self.computes[a[0]] = (a[2], a[3:])
        self.r.ignored.append((where, line, _OUTPUT_ONLY["compute"] if a[2] not in ("property/local", "pair/local")
                               else "names the columns of a dump local (read with the contacts)"))


# --------------------------------------------------------------------------------------------------
# local dumps: which columns are ids, distance, forces
# --------------------------------------------------------------------------------------------------
def _frozen_types(commands, ntypes: int) -> set:
    """The atom types under ``fix ID GROUP freeze`` (GROUP all or a group of types), read ahead of the
    laws: their contacts' m_eff is the free atom's mass (LAMMPS' GRANULAR pair styles with fix freeze)."""
    groups: dict = {"all": set(range(1, ntypes + 1))}
    frozen: set = set()
    for _, line in commands:
        w = line.split()
        try:
            if w[0] == "group" and len(w) >= 4 and w[2] == "type":
                ts = set()
                for word in w[3:]:
                    ts.update(_types_of(word, ntypes))
                groups[w[1]] = ts
            elif w[0] == "fix" and len(w) >= 4 and w[3] == "freeze" and w[2] in groups:
                frozen |= groups[w[2]]
        except (ValueError, IndexError, _Bad):
            continue
    return frozen


def _local_meaning(columns: Sequence[str], computes: dict) -> dict:
    """{meaning: column} for the meanings patom1, patom2, dist, fx, fy, fz, p1, p2, p3 (pair/local's
    svector: the tangential force) found among a dump local's columns; "total" True when fx fy fz
    are the whole force (grainbridge's write_dump: ``patom1 patom2 fx fy fz``)."""
    m = {}
    if {"patom1", "patom2", "fx", "fy", "fz"} <= set(columns):
        return dict(patom1="patom1", patom2="patom2", fx="fx", fy="fy", fz="fz", total=True)
    for col in columns:
        g = re.fullmatch(r"c_([^\[\]]+)(?:\[(\d+)\])?", col)
        if not g or g.group(1) not in computes:
            continue
        style, args = computes[g.group(1)]
        if style not in ("property/local", "pair/local"):
            continue
        names = [w for w in args if not w.startswith("cutoff") and w not in ("type", "radius")]
        k = int(g.group(2)) - 1 if g.group(2) else 0
        if 0 <= k < len(names):
            m.setdefault(names[k], col)
    m["total"] = False
    return m


def _gb_local(local: dict, meaning: dict, index: dict, radius: np.ndarray, x3: np.ndarray, lo, hi, per):
    """The local frame in the columns :func:`dem.lammps._frame_rows` reads (c_gbprop[1..2], c_gbpair[1..7]),
    only the entries that touch (dist < r_i + r_j)."""
    c = local["columns"]
    ids_i = np.asarray(c[meaning["patom1"]], dtype=np.int64)
    ids_j = np.asarray(c[meaning["patom2"]], dtype=np.int64)
    i = np.array([index[int(k)] for k in ids_i], dtype=np.int64)
    j = np.array([index[int(k)] for k in ids_j], dtype=np.int64)
    if "dist" in meaning:
        dist = np.asarray(c[meaning["dist"]], dtype=np.float64)
    else:
        d = x3[i] - x3[j]
        L = hi - lo
        for a in range(3):
            if per[a]:
                d[:, a] -= L[a] * np.round(d[:, a] / L[a])
        dist = np.sqrt(np.sum(d * d, axis=1))
    keep = dist < radius[i] + radius[j]
    zero = np.zeros(ids_i.size)
    cols = {"c_gbprop[1]": ids_i[keep], "c_gbprop[2]": ids_j[keep], "c_gbpair[1]": dist[keep]}
    for k, name in enumerate(("fx", "fy", "fz")):
        cols[f"c_gbpair[{k + 2}]"] = np.asarray(c[meaning[name]], dtype=np.float64)[keep]
    for k, name in enumerate(("p1", "p2", "p3")):
        col = meaning.get(name)
        cols[f"c_gbpair[{k + 5}]"] = (np.asarray(c[col], dtype=np.float64) if col else zero)[keep]
    return dict(local, n=int(np.count_nonzero(keep)), columns=cols)


# --------------------------------------------------------------------------------------------------
# the import
# --------------------------------------------------------------------------------------------------
def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out = {str(out)!r} is an existing file; give a folder (it is made if missing)")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ValueError(f"--out = {str(out)!r} is not empty: give --force to replace the run folder in it")


def _require_file(path, what: str) -> str:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{what} {str(p)!r} not found")
    if not p.is_file():
        raise FileNotFoundError(f"{what} {str(p)!r} is not a file")
    return os.fspath(p)


def _fmt(x) -> str:
    return repr(float(x))


def import_lammps(data, out, dumps: Sequence = (), local_dumps: Sequence = (), log=None, input=None,
                  force: bool = False, name: Optional[str] = None) -> ImportReport:
    """Import a LAMMPS run (atom_style sphere) into the run folder ``out`` (module docstring).

    ``data``: the data file of the run's start; ``dumps``: ``dump custom`` files (frames sorted by
    step, duplicates dropped); ``local_dumps``: ``dump local`` files of the pair contacts (ids and
    forces; matched to the frames by step); ``log`` (log.lammps, whose echo gives the commands) or
    ``input`` (the input script). Without either, only the particles and the box are imported (and
    the scene cannot load: no time step, no laws). Refuses a non-empty ``out`` unless ``force``.
    A missing file is FileNotFoundError, a bad one or units that are not consistent ValueError,
    both naming the file (and line). Returns an :class:`ImportReport`, also written to
    ``out/import_report.md``.
    """
    if log is not None and input is not None:
        raise ValueError("give the log (--log) or the input script (--input), not both")
    out = Path(out)
    data = _require_file(data, "data file")
    dumps = [_require_file(p, "dump file") for p in dumps]
    local_dumps = [_require_file(p, "dump local file") for p in local_dumps]
    cmd_path = None
    if log is not None:
        cmd_path, kind = _require_file(log, "log file"), "log"
    elif input is not None:
        cmd_path, kind = _require_file(input, "input script"), "input"
    _check_out(out, force)
    d = read_data(data)
    report = ImportReport(out=out)
    imp = _Import(d, report)
    commands = read_commands(cmd_path, kind) if cmd_path else []
    if cmd_path and kind == "log":
        with open(cmd_path, encoding="utf-8", errors="replace") as f:
            first = f.readline().strip()
        if first.startswith("LAMMPS ("):
            report.notes.append(f"the log was written by {first}")
    imp.frozen = _frozen_types(commands, imp.ntypes)   # before the laws: m_eff of a frozen type's contacts
    for where, line in commands:
        imp.command(where, line)          # units metal etc. raise here, before anything is written
    if not commands:
        report.notes.append("no log or input: the commands (units, laws, walls, gravity, time step) are unknown; "
                            "only the particles and the box are imported")
    if imp.units is None and commands:
        report.notes.append("no units command: LAMMPS' default, lj (consistent), is assumed")

    frames = []
    for p in dumps:
        frames += read_dump(p)
    seen = {}
    for fr in frames:
        seen.setdefault(int(fr["timestep"]), fr)
    frames = [seen[s] for s in sorted(seen)]
    local = {}
    for p in local_dumps:
        for lf in read_local_dump(p):
            local.setdefault(int(lf["timestep"]), lf)

    # ---- particles of the scene: the data file, or the step-0 frame if commands changed them
    dim = imp.dim
    ids = d["id"]
    nat = int(d["natoms"])
    if nat == 0:
        raise ValueError(f"{data}: no atoms")
    x = d["x"].copy()
    v = d["v"].copy()
    w = d["omega"].copy()
    radius = 0.5 * d["diameter"]
    lo, hi = d["box"]["lo"].copy(), d["box"]["hi"].copy()
    if d["box"]["tilt"] is not None:
        raise ValueError(f"{data}: a triclinic box (xy xz yz) cannot be imported: grainbridge's domain is a box")
    if not imp.boundary_given and frames and frames[0]["box"] is not None:
        imp.boundary = ["p" if f == "pp" else "f" for f in frames[0]["box"]["flags"]]
        report.notes.append(f"no boundary command: the periodic axes are the dump's box flags "
                            f"({' '.join(frames[0]['box']['flags'])})")
    per3 = [f == "p" for f in imp.boundary]
    from_dump = False
    if imp.changed_state:
        f0 = seen.get(0)
        if f0 is not None:
            pos = dump_positions(f0, unwrap=True)
            order = np.argsort(np.asarray(f0["columns"]["id"]))
            back = np.argsort(np.argsort(ids))
            cols = f0["columns"]
            x = pos[order][back]
            for arr, names in ((v, ("vx", "vy", "vz")), (w, ("omegax", "omegay", "omegaz"))):
                if all(nm in cols for nm in names):
                    arr[:] = np.stack([np.asarray(cols[nm], np.float64) for nm in names], axis=1)[order][back]
            from_dump = True
            report.notes.append("the scene's particles are the dump frame at step 0, with the digits the dump has "
                                "(LAMMPS' default %g keeps 6; dump_modify ID format float %.17g keeps them all) "
                                "(the commands changed the data "
                                "file's atoms before the run)")
        else:
            report.notes.append("the commands changed the atoms after read_data and no dump frame of step 0 was "
                                "given: the scene's particles are the data file's, not the run's start")
    xw, _ = _wrap_with_images(x, lo, hi, per3)
    # every frame checked (ids, atom count, columns) before anything is written
    completed = [_complete_frame(fr, radius, ids, imp.dim, data) for fr in frames]

    # ---- species: one per atom type, density from each atom's LAMMPS mass
    ntypes = imp.ntypes
    types = d["type"]
    vol = (4.0 / 3.0) * np.pi * radius ** 3 if dim == 3 else np.pi * radius ** 2
    rho_atom = imp.lmass / vol
    species = []
    for t in range(1, ntypes + 1):
        r_t = rho_atom[types == t]
        if r_t.size == 0:
            species.append({"name": f"type{t}", "density": 1.0})
            report.notes.append(f"atom type {t} has no atoms: species type{t} is kept (density 1.0, not used) so "
                                f"that species index + 1 = LAMMPS type")
            continue
        rho = float(r_t[0])
        if not np.allclose(r_t, rho, rtol=1e-12, atol=0.0):
            report.unmapped.append((data, f"type {t} densities", f"the atoms of type {t} have densities "
                                    f"{float(r_t.min())!r}..{float(r_t.max())!r} (grainbridge: one per species); "
                                    f"species type{t} takes their mean, the masses are not the run's"))
            rho = float(np.mean(r_t))
        sp = {"name": f"type{t}", "density": rho}
        if t in imp.frozen:
            sp["fixed"] = imp.moves.get(t, True)
            if imp.integrated_types is None and commands and t not in imp.moves:
                moving = np.any(v[types == t] != 0.0) or np.any(w[types == t] != 0.0)
                if moving:
                    report.unmapped.append(("fix freeze", f"type {t}", "frozen atoms that fix nve/sphere on all "
                                            "also integrates drift at their start velocity; the fixed species is "
                                            "at rest"))
        species.append(sp)
    names = [s["name"] for s in species]
    if dim == 2:
        if np.any(np.abs(xw[:, 2]) > 0.0) or np.any(v[:, 2] != 0.0):
            report.notes.append("2D: z positions and velocities of the data file are dropped")

    # ---- particles.csv (exact floats)
    out.mkdir(parents=True, exist_ok=True)
    if force:
        for nm in (*RUN_FILES, "particles.csv", REPORT_NAME):
            (out / nm).unlink(missing_ok=True)
        shutil.rmtree(out / "snapshots", ignore_errors=True)
    if dim == 3:
        head = "id,x,y,z,vx,vy,vz,wx,wy,wz,diameter,species"
        cols = [xw[:, 0], xw[:, 1], xw[:, 2], v[:, 0], v[:, 1], v[:, 2], w[:, 0], w[:, 1], w[:, 2]]
    else:
        head = "id,x,y,vx,vy,wz,diameter,species"
        cols = [xw[:, 0], xw[:, 1], v[:, 0], v[:, 1], w[:, 2]]
    rows = [head]
    for k in range(nat):
        rows.append(",".join([str(int(ids[k]))] + [_fmt(c[k]) for c in cols]
                             + [_fmt(2.0 * radius[k]), names[int(types[k]) - 1]]))
    source = ("the step-0 frame of the dump" if from_dump else "the LAMMPS data file " + _comment(data))
    dio.atomic_write_text(out / "particles.csv", "# particles of " + source + "\n"
                          + "\n".join(rows) + "\n")

    # ---- walls and interactions
    walls, interactions = [], []
    wall_ids = []
    # fixes on the same planes (the exporter writes one per group of types with the same law) are one
    # wall whose species has each group's law
    merged: dict = {}
    for entry in imp.walls:
        key = (repr(entry["planes"]), repr(entry["velocity"]))
        if key not in merged:
            merged[key] = {"fixes": [], "planes": entry["planes"], "velocity": entry["velocity"], "laws": {}}
        m = merged[key]
        m["fixes"].append(entry)
        for t, law in entry["laws"].items():
            if t in m["laws"]:
                report.unmapped.append((entry["fix"], f"fix {entry['fix']} wall/gran", f"type {t} meets this plane "
                                        f"through two wall/gran fixes (two forces); only the first is mapped"))
                continue
            m["laws"][t] = law
    for m in merged.values():
        wname = f"wall_{m['fixes'][0]['fix']}"
        species.append({"name": wname, "density": 1.0})
        for p, nrm in m["planes"]:
            if len(m["planes"]) == 1:
                wall_ids.extend((len(walls), e["fix"]) for e in m["fixes"] if e["contacts"])
            walls.append({"kind": "plane", "point": p[:dim], "normal": nrm[:dim], "species": wname,
                          "velocity": m["velocity"][:dim]})
        for t, (normal, tang) in sorted(m["laws"].items()):
            it = {"species": [names[t - 1], wname], "normal": normal}
            if tang is not None:
                it["tangential"] = tang
            interactions.append(it)
        free = sorted(set(imp.mass_of_type) - set(m["laws"]))
        if free:
            report.unmapped.append((m["fixes"][0]["fix"], "fix " + " / ".join(e["fix"] for e in m["fixes"]),
                                    f"atoms of types {free} pass through this wall (no wall/gran fix on them); a "
                                    f"grainbridge wall meets every species"))
    if imp.pair is not None:
        for (a, b), (normal, tang) in sorted(imp.pair.items()):
            if (a, b) in imp.excluded:
                continue
            it = {"species": [names[a - 1], names[b - 1]], "normal": normal}
            if tang is not None:
                it["tangential"] = tang
            interactions.append(it)
        missing = [pr for pr in imp.present_pairs() if pr not in imp.pair and pr not in imp.excluded]
        if missing:
            report.unmapped.append(("pair_coeff", "type pairs " + str(missing), "no mapped law for these type pairs"))
    if commands and not imp.integrated:
        report.unmapped.append(("fixes", "(no fix nve/sphere on all)", "the particles are not integrated as "
                                "grainbridge integrates them"))
    every = 0
    dump_every = [dd["every"] for dd in imp.dumps if dd["style"] in ("custom", "atom")]
    if frames:
        steps_seen = [int(f["timestep"]) for f in frames]
        diffs = np.diff(steps_seen)
        every = int(dump_every[0]) if dump_every else (int(diffs[0]) if diffs.size else max(steps_seen[0], 1))
    total_steps = imp.steps if commands else (int(frames[-1]["timestep"]) if frames else 0)
    skin = imp.skin if imp.skin is not None else None
    scene = {"scene": {"name": name or Path(data).stem, "dimension": dim, "engine": "soft", "seed": 0},
             "domain": {"lower": [float(c) for c in lo[:dim]], "upper": [float(c) for c in hi[:dim]],
                        "periodic": per3[:dim], "gravity": [float(g) for g in imp.gravity[:dim]]},
             "species": species,
             "particles": {"file": "particles.csv"},
             "run": {"steps": int(total_steps)},
             "output": {"series_every": max(every, 1), "snapshots_every": int(every)}}
    if walls:
        scene["walls"] = walls
    if interactions:
        scene["interactions"] = interactions
    if imp.dt is not None:
        scene["run"]["dt"] = imp.dt
    if skin is not None:
        scene["run"]["skin"] = skin
    if dim == 2 and imp.gravity[2] != 0.0:
        report.unmapped.append(("fix gravity", "z component", "2D: gravity along z is dropped"))
    try:
        sc = scene_from_dict(scene, base_dir=out, source=str(out / "scene.toml"))
        report.scene_loads = True
    except SceneError as exc:
        sc = None
        report.scene_error = str(exc)
        if imp.dt is None:
            report.scene_error += " (and there is no timestep)"
        report.scene_error += (" — the series, snapshots and grainbridge cg of this folder do not need the scene; to "
                               "run it natively, edit scene.toml (or the LAMMPS input) where the message says")
    import tomli_w
    if sc is None:
        dio.atomic_write_text(out / "scene.toml", "# scene written by grainbridge import lammps; it does not load: "
                              + _comment(report.scene_error) + "\n" + tomli_w.dumps(scene))
        scene_obj = _stand_in(scene, d, xw, v, w, radius, types, species, dim)
    else:
        scene_obj = sc

    # ---- series and snapshots: run_lammps' frames adapter and row function
    adapter = _Frames(scene_obj)
    writer = RunWriter(out, adapter)
    if sc is not None:
        writer.start()                    # scene.toml resolved (every default), particles.csv kept
    dt = float(imp.dt) if imp.dt is not None else 1.0
    if imp.dt is None:
        report.notes.append("no timestep: t in series.csv and the snapshots' times are the step numbers (dt = 1, "
                            "as grainbridge cg --dt takes by default)")
    n_local = 0
    notes = set()
    st = scene_obj.particles
    index = {int(i): k for k, i in enumerate(st.ids)}
    for fr, (fr2, missing) in zip(frames, completed):
        s = int(fr["timestep"])
        notes.update(missing)
        lf = local.get(s)
        lf2 = None
        if lf is not None and lf["n"]:
            meaning = _local_meaning(list(lf["columns"]), imp.computes)
            if not all(k in meaning for k in ("patom1", "patom2", "fx", "fy", "fz")):
                notes.add(f"dump local columns {' '.join(lf['columns'])}: the atom ids and forces (compute "
                          f"property/local patom1 patom2, compute pair/local ... fx fy fz) are not found: no contacts")
                lf = None
            else:
                if not meaning["total"] and not all(k in meaning for k in ("p1", "p2", "p3")):
                    notes.add("dump local without pair/local p1 p2 p3: the contact forces are the normal part only")
                x3 = np.zeros((st.n, 3))
                cpos = np.stack([np.asarray(fr2["columns"][c], np.float64) for c in ("x", "y", "z")], axis=1)
                x3[[index[int(i)] for i in fr2["columns"]["id"]]] = cpos
                r_sc = np.asarray(st.radius)
                lo3, hi3 = _box3(scene_obj.lower, scene_obj.upper)
                per = list(scene_obj.periodic) + ([True] if dim == 2 else [])
                lf2 = _gb_local(lf, meaning, index, r_sc, x3, lo3, hi3, per)
                n_local += 1
        elif lf is not None:
            lf2 = lf                       # no entries: no contacts
        elif local_dumps:
            notes.add(f"no dump local frame at step {s}: its contacts are unknown (NaN)")
        wid = [(wi, fid) for wi, fid in wall_ids if all(f"f_{fid}[{k}]" in fr2["columns"] for k in range(1, 9))]
        row, arrays = _frame_rows(scene_obj, fr2, lf2, wid)
        if "vx" in _missing_cols(fr):
            row["E_trans"] = float("nan")
        if "omegax" in _missing_cols(fr):
            row["E_rot"] = float("nan")
        if lf2 is None:
            row["contacts"] = float("nan")
            row["max_overlap"] = float("nan")
            row["E_el"] = float("nan")
        elif not report.scene_loads:
            row["E_el"] = float("nan")
        adapter.step_count, adapter.time = s, s * dt
        for c, val in dict(step=s, t=s * dt, **row).items():
            adapter.series[c].append(val)
        adapter._snapshot = arrays
        writer.snapshot()
    writer.write_series()
    report.frames = len(frames)
    if not frames:
        report.notes.append("no dump frames: series.csv has no rows and there are no snapshots")
    if not local_dumps and frames:
        report.notes.append("no dump local: contacts, max_overlap and E_el are NaN, the snapshots have no contacts")
    if wall_ids and frames and not any(f"f_{fid}[1]" in frames[0]["columns"] for _, fid in wall_ids):
        report.notes.append("the dumps have no wall/gran contacts columns (f_ID[1..8]): wall contacts are not in "
                            "the series or snapshots, so the coarse-grained stress has no wall term (for them: "
                            "add the keyword contacts to each fix wall/gran and f_ID[1] ... f_ID[8] to the dump "
                            "custom)")
    elif any(e["contacts"] is False for e in imp.walls) and frames:
        report.notes.append("wall contacts are known only for fix wall/gran ... contacts dumped as f_ID[1..8] (add "
                            "the keyword contacts to the fix and the columns to the dump custom)")
    if report.scene_loads and any(it.get("tangential") for it in interactions):
        report.notes.append("E_el in series.csv is the normal springs' energy only (LAMMPS does not dump the "
                            "tangential springs' stretch)")
    if not report.scene_loads and frames:
        report.notes.append("E_el is NaN: scene.toml does not load (above), so no contact law stands behind the "
                            "overlaps; the energies, contacts and snapshots are the dumps' all the same")
    report.notes.extend(sorted(notes))
    report.files = {"scene": out / "scene.toml", "particles": out / "particles.csv", "series": out / "series.csv",
                    "report": out / REPORT_NAME}
    if frames:
        report.files["pvd"] = out / "particles.pvd"
    dio.atomic_write_text(out / REPORT_NAME, report.text())
    return report


def _comment(s) -> str:
    return re.sub(r"[\n\r]", " ", str(s))


def _missing_cols(frame) -> set:
    cols = frame["columns"]
    miss = set()
    if not all(c in cols for c in ("vx", "vy", "vz")):
        miss.add("vx")
    if not all(c in cols for c in ("omegax", "omegay", "omegaz")):
        miss.add("omegax")
    return miss


def _complete_frame(frame, radius, ids, dim, data):
    """A copy of a dump frame with the columns _frame_rows reads: positions x y z folded into the box,
    velocities and spins (zeros where missing), radius (from the data file where missing)."""
    cols = dict(frame["columns"])
    notes = set()
    step = frame["timestep"]
    if "id" not in cols:
        raise ValueError(f"dump frame at step {step} has no id column: the atoms cannot be matched to the data file")
    if frame["n"] != ids.size or set(np.asarray(cols["id"]).tolist()) != set(ids.tolist()):
        raise ValueError(f"dump frame at step {step} has {frame['n']} atoms, not the {ids.size} atoms of the data file "
                         f"{data} (atoms lost or added are not imported)")
    if not all(c in cols for c in ("x", "y", "z")):
        pos = dump_positions(frame, unwrap=False)
        lo, hi = np.asarray(frame["box"]["lo"]), np.asarray(frame["box"]["hi"])
        per = [f == "pp" for f in frame["box"]["flags"]]
        pos, _ = _wrap_with_images(pos, lo, hi, per)
        cols["x"], cols["y"], cols["z"] = pos[:, 0], pos[:, 1], pos[:, 2]
    n = frame["n"]
    for names, what in ((("vx", "vy", "vz"), "velocities"), (("omegax", "omegay", "omegaz"), "angular velocities")):
        if not all(c in cols for c in names):
            notes.add(f"the dump has no {what} ({' '.join(names)}): they are 0 in the snapshots and "
                      f"{'E_trans' if what == 'velocities' else 'E_rot'} is NaN")
            for c in names:
                cols.setdefault(c, np.zeros(n))
    if "radius" not in cols:
        if "diameter" in cols:
            cols["radius"] = 0.5 * np.asarray(cols["diameter"], np.float64)
        else:
            by_id = dict(zip(ids.tolist(), radius.tolist()))
            cols["radius"] = np.array([by_id[int(i)] for i in cols["id"]])
            notes.add("the dump has no radius: the data file's radii are used")
    return dict(frame, columns=cols), notes


class _NaNNormal:
    """A normal law of unknown stiffness: its elastic energy is NaN."""
    law = "linear"
    stiffness = float("nan")


def _stand_in(scene: dict, d, xw, v, w, radius, types, species, dim):
    """What _frame_rows and RunWriter read of a scene, for a scene that does not load."""
    dens = np.array([s["density"] for s in species])
    st = ParticleState.from_arrays(xw[:, :dim], radius, dens[types - 1], (types - 1).astype(np.int32), ids=d["id"],
                                   v=v[:, :dim], omega=w, dimension=dim)
    names = [s["name"] for s in species]
    inter = [_types.SimpleNamespace(species=(a, b), normal=_NaNNormal()) for i, a in enumerate(names)
             for b in names[i:]]
    walls = tuple(_types.SimpleNamespace(species=wl["species"]) for wl in scene.get("walls", []))
    dom = scene["domain"]
    return _types.SimpleNamespace(particles=st, dimension=dim, lower=tuple(dom["lower"]), upper=tuple(dom["upper"]),
                                  periodic=tuple(dom["periodic"]), species=tuple(_types.SimpleNamespace(name=n)
                                                                                 for n in names),
                                  interactions=inter, walls=walls)

