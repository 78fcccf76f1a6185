"""Coarse-graining: particles to continuum fields (MercuryCG's three orthogonal choices).

A field Q at a point r is a kernel-weighted sum over particles (Luding's averaging formalism,
Q = (1/V) Σ_p w_V^p V^p Q^p, with the box function w_V replaced by a smooth kernel φ):

    number density   n(r)  = Σ_i φ(r − r_i)                                  [1/L³]
    mass density     ρ(r)  = Σ_i m_i φ(r − r_i)                              [M/L³]
    volume fraction  ν(r)  = Σ_i V_i φ(r − r_i)                              [-]
    momentum         j(r)  = Σ_i m_i v_i φ(r − r_i),   velocity V = j/ρ      [M/(L² T)], [L/T]
    kinetic stress   σ^k   = Σ_i m_i v'_i ⊗ v'_i φ(r − r_i),  v'_i = v_i − V(r)
    contact stress   σ^c   = Σ_(i<j) f_ij ⊗ r_ij ∫_0^1 φ(r − r_i + s r_ij) ds,  r_ij = r_i − r_j
    wall stress      σ^w   = Σ_(i,k) f_ik ⊗ b_ik ∫_0^1 φ(r − r_i + s b_ik) ds,  b_ik = r_i − c_ik
    total stress     σ     = σ^k + σ^c + σ^w                                  [M/(L T²)]

**Sign convention: compression-positive** (MercuryDPM, soil mechanics): f_ij is the force on i
from j, so a repulsive contact gives a positive σ^c, and a static column under gravity has
σ_zz(z) = |g| ∫_z^∞ ρ dz' > 0 — the weight above per unit area. Goldhirsch's tension-positive
stress (validation case 31) is −σ. The line integral splits each contact's contribution between
the two particles exactly as the kernel does (Goldhirsch, Granular Matter 12 (2010) 239), and the
wall term, from the particle to the contact point, makes the momentum balance hold down to the
wall (Weinhart, Thornton, Luding & Bokhove, Granular Matter 14 (2012) 289).

Micro-structure and kinematics (Luding, EJECE 12 (2008) 785; Lätzel, Luding & Herrmann,
Granular Matter 2 (2000) 123; validation case 33):

    fabric           F = Σ_p V_p φ(r − r_p) Σ_(c ∈ p) n_c ⊗ n_c,     tr F = ν C
    coordination     C = Σ_p V_p C_p φ / ν   (contacts per particle, walls counted)
    temperature      T = tr σ^k / (D n)      (energy units: T = m⟨v'²⟩/D)
    spin density     s = Σ_i I_i ω_i φ       [M/(L T)], eigen-rotation Ω = Σ_i V_i ω_i φ / ν  [1/T]
    velocity gradient      L = C_vd C_dd⁻¹, kernel-weighted least squares over particles
                           (weights m_i φ_i, d_i = r_i − r, C_vd = ⟨δv ⊗ δd⟩, C_dd = ⟨δd ⊗ δd⟩)
    contact velocity gradient  L_c = (Σ_c ψ_c Δv_c ⊗ l_c)(Σ_c ψ_c l_c ⊗ l_c)⁻¹,  strain rate sym L_c
    strain                 E = sym[(Σ_c ψ_c Δu_c ⊗ l_c)(Σ_c ψ_c l_c ⊗ l_c)⁻¹]  (contact deformations
                           Δu_c between the first and the last snapshot, contacts of the first)

Kernels (width w; cutoff c): Gaussian cut at c = 3w and renormalised, Lucy and Heaviside of
cutoff c = w (MercuryDPM's convention: a polynomial kernel's width is its cutoff), each
normalised in the D_k resolved dimensions (1, 2, 3). Coordinates: Cartesian with 0, 1 or 2
averaged axes (an averaged axis divides by its length), cylindrical r or r–z around a vertical
axis (averaged over the angle: the 2D kernel in the (r, z) plane divided by 2πr). Time: averaged
over the snapshots, or smoothed with a Gaussian in time.

::

    from coupling.cg import coarse_grain
    res = coarse_grain("out/settle", fields=["density", "stress"], kernel="gaussian",
                       width=0.5, grid="z=0:12:49")
    res.coords["z"], res.fields["stress"][:, 2, 2]

Inputs: run folders, ``particles.pvd``/``.vtu`` snapshots, LAMMPS/LIGGGHTS text dumps (with a
``dump local`` contact file), live :class:`dem.Simulation` objects or :class:`Frame` objects.
Outputs: :func:`write_profile_csv` + :func:`plot_profile` (1D), :func:`write_hdf5_xdmf` (2D/3D).
The equations, units and checks are in docs/cg.md.
"""
from __future__ import annotations

import base64
import logging
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from . import _cg_kernels as K

log = logging.getLogger(__name__)

SIGN_CONVENTION = "compression-positive"
KERNELS = {"gaussian": K.GAUSSIAN, "lucy": K.LUCY, "heaviside": K.HEAVISIDE}
#: Gaussian cutoff in units of its width (MercuryDPM: 3w)
GAUSSIAN_CUTOFF = 3.0
#: the width must be at least this fraction of the grid spacing (see :func:`check_resolution`)
MIN_WIDTH_PER_SPACING = 0.5
#: moment of inertia factor I = q m a² (solid sphere, solid disk), as in dem.state
INERTIA_FACTOR = {3: 2.0 / 5.0, 2: 1.0 / 2.0}

#: field name -> (tensor kind, units, what it needs from the data)
FIELDS = {
    "number_density": ("scalar", "1/L^3", ()),
    "density": ("scalar", "M/L^3", ("mass",)),
    "volume_fraction": ("scalar", "-", ("radius",)),
    "momentum": ("vector", "M/(L^2 T)", ("mass", "velocity")),
    "velocity": ("vector", "L/T", ("mass", "velocity")),
    "kinetic_stress": ("sym", "M/(L T^2)", ("mass", "velocity")),
    "contact_stress": ("tensor", "M/(L T^2)", ("contacts",)),
    "wall_stress": ("tensor", "M/(L T^2)", ("wall_contacts",)),
    "stress": ("tensor", "M/(L T^2)", ("mass", "velocity", "contacts")),
    "fabric": ("sym", "-", ("radius", "contacts")),
    "coordination": ("scalar", "-", ("radius", "contacts")),
    "temperature": ("scalar", "M L^2/T^2", ("mass", "velocity")),
    "spin_density": ("vector", "M/(L T)", ("mass", "radius", "omega")),
    "eigen_rotation": ("vector", "1/T", ("radius", "omega")),
    "velocity_gradient": ("tensor", "1/T", ("mass", "velocity")),
    "contact_velocity_gradient": ("tensor", "1/T", ("velocity", "contacts")),
    "strain_rate": ("sym", "1/T", ("velocity", "contacts")),
    "strain": ("sym", "-", ("contacts",)),
}
#: what each quantity is read from (for error messages)
_QUANTITY_COLUMNS = {
    "mass": "mass (or a particle density: density=... / --density)",
    "velocity": "vx, vy, vz",
    "omega": "omegax, omegay, omegaz",
    "radius": "radius or diameter",
    "contacts": "contacts (force and branch vectors: grainbridge snapshots carry them; for a LAMMPS "
                "dump give a dump local file with patom1 patom2 fx fy fz)",
    "wall_contacts": "wall contacts (only grainbridge snapshots carry them)",
}


# ================================================================================================
# kernels: cutoff and normalisation
# ================================================================================================
def kernel_cutoff(kernel: str, width: float) -> float:
    """Cutoff radius c [length] of a kernel of width w: Gaussian 3w, Lucy and Heaviside w."""
    _kernel_id(kernel)
    return GAUSSIAN_CUTOFF * width if kernel == "gaussian" else float(width)


def kernel_norm(kernel: str, dim: int, width: float) -> float:
    """Prefactor A with ∫ A f(|r|) d^D r = 1 over R^D for D = ``dim`` ∈ {0, 1, 2, 3} [1/L^D].

    Gaussian cut at c = 3w (MercuryDPM; validation case 31):
        1/A = √(2π) w erf(3/√2)                        (D = 1; mass inside 3w: 0.997300)
        1/A = 2π w² (1 − e^{−9/2})                      (D = 2)
        1/A = (2π w²)^{3/2} [erf(3/√2) − 3√(2/π) e^{−9/2}]   (D = 3; 0.970709)
    Lucy (1 + 3x)(1 − x)³, x = |r|/c:  A = 5/(4c), 5/(π c²), 105/(16π c³).
    Heaviside: A = 1/(2c), 1/(π c²), 3/(4π c³).  D = 0 (every axis averaged): A = 1.
    """
    kid = _kernel_id(kernel)
    if dim not in (0, 1, 2, 3):
        raise ValueError(f"kernel dimension = {dim!r}: allowed 0, 1, 2, 3")
    if dim == 0:
        return 1.0
    c = kernel_cutoff(kernel, width)
    if kid == K.GAUSSIAN:
        k = GAUSSIAN_CUTOFF
        w = float(width)
        if dim == 1:
            z = math.sqrt(2.0 * math.pi) * w * math.erf(k / math.sqrt(2.0))
        elif dim == 2:
            z = 2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * k * k))
        else:
            z = (2.0 * math.pi * w * w) ** 1.5 * (math.erf(k / math.sqrt(2.0))
                                                  - math.sqrt(2.0 / math.pi) * k * math.exp(-0.5 * k * k))
        return 1.0 / z
    if kid == K.LUCY:
        return {1: 5.0 / (4.0 * c), 2: 5.0 / (math.pi * c * c), 3: 105.0 / (16.0 * math.pi * c ** 3)}[dim]
    return {1: 1.0 / (2.0 * c), 2: 1.0 / (math.pi * c * c), 3: 3.0 / (4.0 * math.pi * c ** 3)}[dim]


def kernel_value(kernel: str, dim: int, width: float, distance) -> np.ndarray:
    """Normalised kernel φ(|r|) in ``dim`` dimensions at the given distances [1/L^D]."""
    d = np.asarray(distance, dtype=np.float64)
    c = kernel_cutoff(kernel, width)
    return kernel_norm(kernel, dim, width) * K.profile_numpy(_kernel_id(kernel), d * d, float(width), c)


def _kernel_id(kernel) -> int:
    if kernel not in KERNELS:
        raise ValueError(f"kernel = {kernel!r} unknown; allowed: {', '.join(KERNELS)}")
    return KERNELS[kernel]


# ================================================================================================
# frames: one snapshot of particles (and contacts)
# ================================================================================================
@dataclass
class Frame:
    """One snapshot: particles, their contacts and the domain.

    x (N, 3) positions [L] (any periodic image); v, omega (N, 3) [L/T], [1/T]; radius, mass (N,);
    ids (N,) int64; species (N,) int. Arrays the source does not have are None (``missing``
    names what would provide them). ``contacts``: dict ``ij`` (M, 2) particle indices, ``force``
    (M, 3) on the first from the second (normal + tangential), ``branch`` (M, 3) = x_i − x_j
    (minimum image) or x_i − contact point for wall contacts, ``kind`` (M,) 0 pair, 1 + w wall w;
    ``has_walls`` says whether wall contacts are recorded at all. lower, upper (3,), periodic (3,)
    bool, dimension 2 or 3 (2D: z unused, masses per unit thickness).
    """
    x: np.ndarray
    v: Optional[np.ndarray]
    omega: Optional[np.ndarray]
    radius: Optional[np.ndarray]
    mass: Optional[np.ndarray]
    ids: np.ndarray
    species: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    periodic: np.ndarray
    dimension: int = 3
    time: float = 0.0
    step: int = 0
    contacts: Optional[dict] = None
    has_walls: bool = False
    gravity: Optional[np.ndarray] = None
    source: str = "(memory)"
    columns: tuple = ()

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def has(self, quantity: str) -> bool:
        if quantity == "contacts":
            return self.contacts is not None
        if quantity == "wall_contacts":
            return self.contacts is not None and self.has_walls
        return getattr(self, {"velocity": "v"}.get(quantity, quantity)) is not None

    def require(self, quantity: str, field_name: str) -> None:
        """Raise ValueError naming the field, the missing columns and what the source has."""
        if self.has(quantity):
            return
        have = f" (it has the columns {' '.join(self.columns)})" if self.columns else ""
        raise ValueError(f"field {field_name!r} needs {_QUANTITY_COLUMNS[quantity]}: "
                         f"{self.source} has none{have}")

    @property
    def volume(self) -> np.ndarray:
        """Particle volumes 4/3 π a³ (3D) or areas π a² (2D) [L^D]."""
        a = self.radius
        return (4.0 / 3.0) * np.pi * a ** 3 if self.dimension == 3 else np.pi * a ** 2

    @property
    def inertia(self) -> np.ndarray:
        """Moments of inertia q m a² [M L²] (q = 2/5 spheres, 1/2 disks)."""
        return INERTIA_FACTOR[self.dimension] * self.mass * self.radius ** 2


def _pad3(v, fill=0.0) -> np.ndarray:
    out = np.full(3, fill, dtype=np.float64)
    v = list(v)
    out[: len(v)] = v
    return out


def _vec3(a, n) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    out = np.zeros((n, 3))
    out[:, : a.shape[1]] = a
    return out


def frame_from_arrays(x, lower, upper, periodic, radius=None, mass=None, v=None, omega=None,
                      contacts: Optional[Mapping] = None, dimension: int = 3, time: float = 0.0,
                      ids=None, has_walls: Optional[bool] = None, source: str = "(arrays)") -> Frame:
    """A :class:`Frame` from plain arrays (positions (N, D), box corners, periodic flags; radius,
    mass scalars or (N,); v, omega (N, D); contacts a dict ij, force, branch[, kind])."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    n = x.shape[0]
    if dimension not in (2, 3):
        raise ValueError(f"dimension = {dimension!r}: allowed 2 or 3")

    def per_particle(a, name):
        if a is None:
            return None
        a = np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()
        if np.any(~np.isfinite(a)) or np.any(a < 0):
            raise ValueError(f"{name} must be finite and >= 0")
        return a

    cont = None
    if contacts is not None:
        ij = np.asarray(contacts["ij"], dtype=np.int64).reshape(-1, 2)
        cont = dict(ij=ij, force=_vec3(np.reshape(contacts["force"], (len(ij), -1)), len(ij)),
                    branch=_vec3(np.reshape(contacts["branch"], (len(ij), -1)), len(ij)),
                    kind=np.asarray(contacts.get("kind", np.zeros(len(ij))), dtype=np.int64).reshape(-1))
        if ij.size and (ij.min() < 0 or ij.max() >= n):
            raise ValueError(f"contacts ij refer to particles {ij.min()}..{ij.max()}, allowed 0..{n - 1}")
    return Frame(x=_vec3(x, n), v=None if v is None else _vec3(np.atleast_2d(v), n),
                 omega=None if omega is None else _vec3(np.atleast_2d(omega), n),
                 radius=per_particle(radius, "radius"), mass=per_particle(mass, "mass"),
                 ids=np.arange(1, n + 1, dtype=np.int64) if ids is None else np.asarray(ids, np.int64),
                 species=np.zeros(n, np.int64), lower=_pad3(lower), upper=_pad3(upper, 1.0),
                 periodic=np.array(list(periodic) + [False] * (3 - len(periodic)), dtype=bool),
                 dimension=dimension, time=float(time), contacts=cont,
                 has_walls=(cont is not None) if has_walls is None else has_walls, source=source)


def frame_from_simulation(sim) -> Frame:
    """The current state of a :class:`dem.Simulation` (positions folded into the box, contacts
    from ``sim.contacts()``)."""
    from dem.state import wrapped_positions
    sc = sim.scene
    p = sim.state
    d = sc.dimension
    lower = _pad3(sc.lower)
    upper = _pad3(sc.upper, 1.0)
    periodic = np.array(list(sc.periodic) + [False] * (3 - d), dtype=bool)
    c = sim.contacts()
    contacts = dict(ij=np.asarray(c["ij"], dtype=np.int64).reshape(-1, 2),
                    force=np.asarray(c["force"], dtype=np.float64).reshape(-1, 3),
                    branch=np.asarray(c["branch"], dtype=np.float64).reshape(-1, 3),
                    kind=np.asarray(c["kind"], dtype=np.int64).reshape(-1))
    return Frame(x=wrapped_positions(p.x, lower, upper, periodic), v=p.v.copy(), omega=p.omega.copy(),
                 radius=p.radius.copy(), mass=p.mass.copy(), ids=p.ids.copy(),
                 species=p.species.copy(), lower=lower, upper=upper, periodic=periodic, dimension=d,
                 time=float(sim.time), step=int(sim.step_count), contacts=contacts, has_walls=True,
                 gravity=_pad3(sc.gravity), source=f"Simulation({sc.name!r}) at step {sim.step_count}")


# ------------------------------------------------------------------------------------------------
# our snapshots (.vtu / .pvd / run folders)
# ------------------------------------------------------------------------------------------------
_VTK_DTYPES = {"Float64": "<f8", "Float32": "<f4", "Int64": "<i8", "Int32": "<i4", "Int16": "<i2",
               "Int8": "i1", "UInt64": "<u8", "UInt32": "<u4", "UInt16": "<u2", "UInt8": "u1"}


def _decode_data_array(el, path, header_bytes) -> np.ndarray:
    name = el.get("Name", "?")
    vtype = el.get("type")
    if vtype not in _VTK_DTYPES:
        raise ValueError(f"{path}: DataArray {name!r} has type {vtype!r}; readable: {', '.join(_VTK_DTYPES)}")
    dt = np.dtype(_VTK_DTYPES[vtype])
    ncomp = int(el.get("NumberOfComponents", "1"))
    fmt = el.get("format", "ascii")
    text = (el.text or "").strip()
    if fmt == "ascii":
        a = np.array(text.split(), dtype=dt)
    elif fmt == "binary":
        raw = base64.b64decode(text)
        hdr = np.frombuffer(raw[:header_bytes], dtype="<u8" if header_bytes == 8 else "<u4")
        if len(hdr) == 1 and int(hdr[0]) == len(raw) - header_bytes:
            a = np.frombuffer(raw[header_bytes:], dtype=dt)
        else:  # header and data encoded separately (VTK's own writer)
            nh = 4 * ((header_bytes + 2) // 3)
            htype = "<u8" if header_bytes == 8 else "<u4"
            nbytes = int(np.frombuffer(base64.b64decode(text[:nh]), dtype=htype)[0])
            a = np.frombuffer(base64.b64decode(text[nh:])[:nbytes], dtype=dt)
    else:
        raise ValueError(f"{path}: DataArray {name!r} has format {fmt!r}; readable: ascii, binary "
                         f"(uncompressed; appended data is not read)")
    a = a.astype(dt.newbyteorder("="))
    return a.reshape(-1, ncomp) if ncomp > 1 else a


def _read_vtu(path: Path) -> tuple[np.ndarray, dict, dict, np.ndarray, np.ndarray]:
    """(points (N, 3), point_data, cell_data, connectivity, offsets) of a VTK XML unstructured grid."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path}: not a readable VTK XML file ({exc})") from None
    if root.get("type") != "UnstructuredGrid":
        raise ValueError(f"{path}: VTKFile type {root.get('type')!r}; expected UnstructuredGrid (.vtu)")
    if root.get("compressor"):
        raise ValueError(f"{path}: compressed VTK ({root.get('compressor')}) is not read; write it uncompressed")
    header_bytes = 8 if root.get("header_type", "UInt32") == "UInt64" else 4
    piece = root.find("UnstructuredGrid/Piece")
    if piece is None:
        raise ValueError(f"{path}: no UnstructuredGrid/Piece element")

    def arrays(tag):
        sec = piece.find(tag)
        return {} if sec is None else {el.get("Name"): _decode_data_array(el, path, header_bytes)
                                       for el in sec.findall("DataArray")}

    pts = arrays("Points")
    if not pts:
        raise ValueError(f"{path}: no Points")
    points = next(iter(pts.values())).reshape(-1, 3).astype(np.float64)
    cells = arrays("Cells")
    for key in ("connectivity", "offsets"):
        if key not in cells:
            raise ValueError(f"{path}: Cells have no {key!r} array")
    return points, arrays("PointData"), arrays("CellData"), cells["connectivity"].astype(np.int64), \
        cells["offsets"].astype(np.int64)


def _find_scene_toml(p: Path) -> Optional[Path]:
    for folder in (p.parent, p.parent.parent):
        cand = folder / "scene.toml"
        if cand.exists():
            return cand
    return None


def _domain_from_scene(scene_path: Path) -> dict:
    """lower, upper, periodic, dimension, gravity, dt of a resolved scene.toml."""
    import tomllib
    with open(scene_path, "rb") as f:
        t = tomllib.load(f)
    try:
        dim = int(t["scene"]["dimension"])
        dom = t["domain"]
        return dict(dimension=dim, lower=_pad3(dom["lower"]), upper=_pad3(dom["upper"], 1.0),
                    periodic=np.array(list(dom["periodic"]) + [False] * (3 - dim), dtype=bool),
                    gravity=_pad3(dom.get("gravity", [0.0] * dim)),
                    dt=float(t.get("run", {}).get("dt") or 0.0))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{scene_path}: not a resolved scene (missing or bad key {exc})") from None


def read_snapshot(path, scene=None, time: Optional[float] = None) -> Frame:
    """Read one of our ``particles_*.vtu`` snapshots.

    The domain (box, periodic axes, dimension, gravity) comes from ``scene`` (a path to a
    scene.toml or a :class:`dem.Scene`), else from the run folder's ``scene.toml`` (beside the
    file or one folder up). Point data id, radius, mass, velocity, angular_velocity, species;
    line cells with cell_kind = 1 are the contacts (force on the first point from the second,
    branch, contact_kind; wall contacts are lines (i, i)). ``time`` defaults to step × dt.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"snapshot {p} not found")
    if scene is None:
        sp = _find_scene_toml(p)
        if sp is None:
            raise FileNotFoundError(f"{p}: no scene.toml beside it or one folder up (the run folder's "
                                    f"resolved scene gives the box); pass scene=...")
        dom = _domain_from_scene(sp)
    elif isinstance(scene, (str, os.PathLike)):
        dom = _domain_from_scene(Path(scene))
    else:
        d = scene.dimension
        dom = dict(dimension=d, lower=_pad3(scene.lower), upper=_pad3(scene.upper, 1.0),
                   periodic=np.array(list(scene.periodic) + [False] * (3 - d), dtype=bool),
                   gravity=_pad3(scene.gravity), dt=float(scene.run.dt or 0.0))
    points, pdata, cdata, conn, offsets = _read_vtu(p)
    n = points.shape[0]
    for key in ("id", "radius", "mass", "velocity"):
        if key not in pdata:
            raise ValueError(f"{p}: point data {key!r} missing (a grainbridge snapshot has id, radius, "
                             f"mass, velocity, angular_velocity, species)")
    kind_cells = cdata.get("cell_kind")
    ncell = len(offsets)
    if kind_cells is None or len(kind_cells) != ncell:
        raise ValueError(f"{p}: cell data 'cell_kind' missing or of the wrong length")
    starts = np.concatenate([[0], offsets[:-1]])
    lines = np.flatnonzero(kind_cells == 1)
    if np.any(offsets[lines] - starts[lines] != 2):
        raise ValueError(f"{p}: contact cells (cell_kind = 1) must be lines of two points")
    ij = np.stack([conn[starts[lines]], conn[starts[lines] + 1]], axis=1).astype(np.int64)
    contacts = None
    if "force" in cdata and "branch" in cdata:
        kind = (cdata["contact_kind"][lines].astype(np.int64) if "contact_kind" in cdata
                else np.zeros(len(lines), np.int64))
        contacts = dict(ij=ij, force=np.asarray(cdata["force"], np.float64).reshape(-1, 3)[lines],
                        branch=np.asarray(cdata["branch"], np.float64).reshape(-1, 3)[lines], kind=kind)
    step_m = re.search(r"_(\d+)\.vtu$", p.name)
    step = int(step_m.group(1)) if step_m else 0
    if time is None:
        time = step * dom["dt"]
    vel = np.asarray(pdata["velocity"], np.float64).reshape(n, -1)
    om = pdata.get("angular_velocity")
    return Frame(x=points, v=_vec3(vel, n), omega=None if om is None else _vec3(np.reshape(om, (n, -1)), n),
                 radius=np.asarray(pdata["radius"], np.float64), mass=np.asarray(pdata["mass"], np.float64),
                 ids=np.asarray(pdata["id"], np.int64),
                 species=np.asarray(pdata.get("species", np.zeros(n)), np.int64),
                 lower=dom["lower"], upper=dom["upper"], periodic=dom["periodic"],
                 dimension=dom["dimension"], time=float(time), step=step, contacts=contacts,
                 has_walls=contacts is not None, gravity=dom["gravity"], source=str(p),
                 columns=tuple(pdata))


def read_pvd(path) -> list[tuple[float, Path]]:
    """(time, .vtu path) entries of a ParaView collection, in file order."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p} not found")
    out = []
    for m in re.finditer(r"<DataSet\b[^>]*>", p.read_text()):
        tag = m.group(0)
        t = re.search(r'timestep="([^"]*)"', tag)
        f = re.search(r'file="([^"]*)"', tag)
        if f is None:
            raise ValueError(f"{p}: DataSet without a file attribute: {tag}")
        out.append((float(t.group(1)) if t else 0.0, p.parent / f.group(1)))
    return out


def read_run(folder) -> list[Frame]:
    """Every snapshot of a run folder (``particles.pvd`` + ``snapshots/*.vtu`` + ``scene.toml``)."""
    d = Path(folder)
    pvd = d / "particles.pvd"
    if not pvd.exists():
        raise FileNotFoundError(f"{d} has no particles.pvd: run the scene with output.snapshots_every > 0 "
                                f"(or give .vtu files)")
    scene = d / "scene.toml"
    if not scene.exists():
        raise FileNotFoundError(f"{d} has no scene.toml (the resolved scene gives the box)")
    entries = read_pvd(pvd)
    if not entries:
        raise ValueError(f"{pvd} lists no snapshots")
    return [read_snapshot(f, scene=scene, time=t) for t, f in entries]


# ------------------------------------------------------------------------------------------------
# LAMMPS / LIGGGHTS text dumps
# ------------------------------------------------------------------------------------------------
#: default column names of a contact (dump local) file: first match wins
CONTACT_COLUMN_CANDIDATES = (
    dict(i="patom1", j="patom2", fx="fx", fy="fy", fz="fz"),        # dem.lammps.write_dump
    dict(i="id1", j="id2", fx="fx", fy="fy", fz="fz"),
    dict(i="c_prop[1]", j="c_prop[2]", fx="c_pl[1]", fy="c_pl[2]", fz="c_pl[3]"),
)


def _contact_columns(cols: Mapping, mapping: Optional[Mapping], path) -> dict:
    if mapping is not None:
        missing = [v for k, v in mapping.items() if v not in cols]
        if set(mapping) != {"i", "j", "fx", "fy", "fz"}:
            raise ValueError(f"contact_columns = {dict(mapping)!r}: give exactly the keys i, j, fx, fy, fz")
        if missing:
            raise ValueError(f"{path}: contact column(s) {', '.join(missing)} not found; the file has "
                             f"{' '.join(cols)}")
        return dict(mapping)
    for cand in CONTACT_COLUMN_CANDIDATES:
        if all(v in cols for v in cand.values()):
            return cand
    raise ValueError(f"{path}: cannot tell the contact columns from {' '.join(cols)}; expected "
                     f"patom1 patom2 fx fy fz (force on patom1 from patom2), or give "
                     f"contact_columns / --contact-columns i=...,j=...,fx=...,fy=...,fz=...")


def read_lammps(path, contacts=None, density: Optional[float] = None, dimension: int = 3,
                dt: float = 1.0, contact_columns: Optional[Mapping[str, str]] = None) -> list[Frame]:
    """Frames of a LAMMPS/LIGGGHTS ``dump custom`` text file (all frames; ``.gz`` too).

    Columns used: id, type, x y z (or xu yu zu, xs ys zs; image flags applied), vx vy vz,
    omegax omegay omegaz, radius or diameter, mass. Without a mass column, ``density`` [M/L³]
    gives m = density · 4/3 π a³ (2D: density · π a²). Periodic axes from the box flags (``pp``).
    ``contacts``: a ``dump local`` file (or a list, one per dump file) with the particle ids and
    the force on the first from the second (``patom1 patom2 fx fy fz`` as written by
    :func:`dem.lammps.write_dump`, or ``contact_columns`` naming them); default: the companion
    file :func:`dem.lammps.contacts_path` when it exists. Frames are matched by timestep; branch
    vectors are minimum images x_i − x_j. LAMMPS local dumps carry no wall contacts. Time: the
    dump's TIME item, else timestep × ``dt``.
    """
    from dem.lammps import contacts_path, dump_positions, read_dump, read_local_dump
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"dump file {p} not found")
    if dimension not in (2, 3):
        raise ValueError(f"dimension = {dimension!r}: allowed 2 or 3")
    frames = read_dump(p)
    if not frames:
        raise ValueError(f"{p}: no frames")
    if contacts is None:
        cp = Path(contacts_path(p))
        contacts = cp if cp.exists() else None
    cframes = {}
    if contacts is not None:
        cpath = Path(contacts)
        if not cpath.exists():
            raise FileNotFoundError(f"contact file {cpath} not found")
        for cf in read_local_dump(cpath):
            cframes[int(cf["timestep"])] = cf
    out = []
    for fr in frames:
        cols = fr["columns"]
        box = fr["box"]
        if box is None:
            raise ValueError(f"{p}: frame at step {fr['timestep']} has no BOX BOUNDS")
        if box["tilt"] is not None:
            raise ValueError(f"{p}: triclinic box (tilt {box['tilt']}): only orthogonal boxes are coarse-grained")
        if "id" not in cols:
            raise ValueError(f"{p}: dump has no column 'id' (it has {' '.join(cols)})")
        n = fr["n"]
        x = dump_positions(fr)
        lo = np.asarray(box["lo"], float)
        hi = np.asarray(box["hi"], float)
        periodic = np.array([f.startswith("p") for f in box["flags"]], dtype=bool)
        if dimension == 2:
            periodic[2] = False
        for a in range(3):
            if periodic[a]:
                x[:, a] = lo[a] + np.mod(x[:, a] - lo[a], hi[a] - lo[a])

        def vec(names):
            if not all(c in cols for c in names):
                return None
            return np.stack([cols[c] for c in names], axis=1).astype(np.float64)

        v = vec(("vx", "vy", "vz"))
        om = vec(("omegax", "omegay", "omegaz"))
        if om is None:
            om = vec(("wx", "wy", "wz"))
        if "radius" in cols:
            radius = np.asarray(cols["radius"], np.float64)
        elif "diameter" in cols:
            radius = 0.5 * np.asarray(cols["diameter"], np.float64)
        else:
            radius = None
        if "mass" in cols:
            mass = np.asarray(cols["mass"], np.float64)
        elif density is not None and radius is not None:
            mass = density * ((4.0 / 3.0) * np.pi * radius ** 3 if dimension == 3 else np.pi * radius ** 2)
        else:
            mass = None
        ids = np.asarray(cols["id"], np.int64)
        species = np.asarray(cols["type"], np.int64) - 1 if "type" in cols else np.zeros(n, np.int64)
        cont = None
        if contacts is not None:
            cf = cframes.get(int(fr["timestep"]))
            if cf is None:
                raise ValueError(f"{contacts}: no contact frame at timestep {fr['timestep']} of {p}")
            cc = _contact_columns(cf["columns"], contact_columns, contacts)
            index = {int(k): i for i, k in enumerate(ids)}
            try:
                ii = np.array([index[int(k)] for k in cf["columns"][cc["i"]]], dtype=np.int64)
                jj = np.array([index[int(k)] for k in cf["columns"][cc["j"]]], dtype=np.int64)
            except KeyError as exc:
                raise ValueError(f"{contacts}: contact refers to atom id {exc} absent from {p} at "
                                 f"step {fr['timestep']}") from None
            f = np.stack([cf["columns"][cc[k]] for k in ("fx", "fy", "fz")], axis=1).astype(np.float64)
            b = x[ii] - x[jj]
            for a in range(3):
                if periodic[a]:
                    L = hi[a] - lo[a]
                    b[:, a] -= L * np.round(b[:, a] / L)
            cont = dict(ij=np.stack([ii, jj], axis=1), force=f.reshape(-1, 3), branch=b.reshape(-1, 3),
                        kind=np.zeros(len(ii), np.int64))
        t = float(fr["time"]) if "time" in fr else fr["timestep"] * dt
        out.append(Frame(x=x, v=v, omega=om, radius=radius, mass=mass, ids=ids, species=species,
                         lower=lo, upper=hi, periodic=periodic, dimension=dimension, time=t,
                         step=int(fr["timestep"]), contacts=cont, has_walls=False, gravity=None,
                         source=str(p), columns=tuple(cols)))
    return out


def load_frames(inputs, **lammps_options) -> list[Frame]:
    """Frames from any mix of: run folders, ``.pvd``, ``.vtu``, LAMMPS dump files, :class:`Frame`
    and :class:`dem.Simulation` objects (a single one or a list). ``lammps_options`` go to
    :func:`read_lammps` (``contacts`` may be a list, one per dump file)."""
    if isinstance(inputs, (str, os.PathLike, Frame)) or hasattr(inputs, "contacts") and hasattr(inputs, "scene"):
        inputs = [inputs]
    inputs = list(inputs)
    if not inputs:
        raise ValueError("no input given: give run folders, snapshot files or dump files")
    contacts = lammps_options.pop("contacts", None)
    dumps = [i for i in inputs if isinstance(i, (str, os.PathLike)) and Path(i).is_file()
             and Path(i).suffix not in (".vtu", ".pvd")]
    if isinstance(contacts, (list, tuple)):
        if len(contacts) != len(dumps):
            raise ValueError(f"{len(contacts)} contact files for {len(dumps)} dump files: give one per dump")
        cmap = {id(d): c for d, c in zip(dumps, contacts)}
    else:
        if contacts is not None and len(dumps) > 1:
            raise ValueError("one contact file for several dump files: give one per dump")
        cmap = {id(d): contacts for d in dumps}
    frames: list[Frame] = []
    for item in inputs:
        if isinstance(item, Frame):
            frames.append(item)
        elif hasattr(item, "contacts") and hasattr(item, "scene"):
            frames.append(frame_from_simulation(item))
        else:
            p = Path(item)
            if p.is_dir():
                frames.extend(read_run(p))
            elif not p.exists():
                raise FileNotFoundError(f"input {p} not found (give run folders, .pvd, .vtu or LAMMPS dump files)")
            elif p.suffix == ".pvd":
                scene = p.parent / "scene.toml"
                frames.extend(read_snapshot(f, scene=scene if scene.exists() else None, time=t)
                              for t, f in read_pvd(p))
            elif p.suffix == ".vtu":
                frames.append(read_snapshot(p))
            else:
                frames.extend(read_lammps(p, contacts=cmap.get(id(item)), **lammps_options))
    return frames


# ================================================================================================
# grids and coordinates
# ================================================================================================
_CART_AXES = {"x": 0, "y": 1, "z": 2}
_GRID_ITEM = re.compile(r"^\s*([a-z]+)\s*=\s*([^:]+):([^:]+):([^:]+)\s*$")


@dataclass(frozen=True)
class Axis:
    """A resolved axis: ``count`` points from ``start`` to ``stop`` (both included) [L]."""
    name: str
    start: float
    stop: float
    count: int

    @property
    def coords(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.count)

    @property
    def spacing(self) -> float:
        return (self.stop - self.start) / (self.count - 1) if self.count > 1 else math.inf


@dataclass(frozen=True)
class Grid:
    """The resolved axes of a coarse-graining and its coordinate system.

    ``system`` "cartesian" (axes among x, y, z; the others are averaged over the box) or
    "cylindrical" (axes r and optionally z around the vertical axis through ``origin`` =
    (x0, y0); the angle — and z if not listed — averaged). No axes: every direction averaged
    (box averages, as for a periodic cell).
    """
    system: str
    axes: tuple
    origin: tuple = (0.0, 0.0)

    @property
    def names(self) -> tuple:
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple:
        return tuple(a.count for a in self.axes)

    @property
    def coords(self) -> dict:
        return {a.name: a.coords for a in self.axes}

    def points(self) -> np.ndarray:
        """(P, D_k) grid points, the first axis varying slowest (C order of ``shape``)."""
        if not self.axes:
            return np.zeros((1, 0))
        mesh = np.meshgrid(*[a.coords for a in self.axes], indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)

    def __str__(self) -> str:
        return ",".join(f"{a.name}={a.start:g}:{a.stop:g}:{a.count}" for a in self.axes) or "(box average)"


def parse_grid(spec, origin: Sequence[float] = (0.0, 0.0)) -> Grid:
    """A :class:`Grid` from ``"z=0:12:49"`` (``axis=start:stop:count``, comma-separated for 2D/3D;
    x, y, z Cartesian, or r and z cylindrical), a mapping ``{"z": (0, 12, 49)}``, a Grid, or
    None / "" (box average)."""
    if isinstance(spec, Grid):
        return spec
    items: list[tuple[str, float, float, int]] = []
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        pass
    elif isinstance(spec, str):
        for part in spec.split(","):
            m = _GRID_ITEM.match(part)
            if not m:
                raise ValueError(f"grid item {part.strip()!r}: expected axis=start:stop:count, e.g. z=0:12:49")
            name, a, b, n = m.groups()
            try:
                start, stop = float(a), float(b)
            except ValueError:
                raise ValueError(f"grid axis {name}: start {a!r} and stop {b!r} must be numbers") from None
            try:
                count = int(n)
            except ValueError:
                raise ValueError(f"grid axis {name}: count {n!r} must be an integer >= 1") from None
            items.append((name, start, stop, count))
    elif isinstance(spec, Mapping):
        for name, v in spec.items():
            try:
                a, b, n = v
            except (TypeError, ValueError):
                raise ValueError(f"grid axis {name}: expected (start, stop, count), got {v!r}") from None
            items.append((str(name), float(a), float(b), int(n)))
    else:
        raise ValueError(f"grid = {spec!r}: give 'axis=start:stop:count[,...]', a mapping or None")
    names = [it[0] for it in items]
    if len(set(names)) != len(names):
        raise ValueError(f"grid {spec!r} names an axis twice ({', '.join(names)})")
    cyl = "r" in names
    allowed = ("r", "z") if cyl else ("x", "y", "z")
    for name, start, stop, count in items:
        if name not in allowed:
            what = "cylindrical (with r): r, z" if cyl else "x, y, z (Cartesian) or r, z (cylindrical)"
            raise ValueError(f"grid axis {name!r} unknown; allowed: {what}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"grid axis {name}: start and stop must be finite")
        if count < 1:
            raise ValueError(f"grid axis {name}: count = {count} must be >= 1")
        if count > 1 and not stop > start:
            raise ValueError(f"grid axis {name}: stop = {stop:g} must be greater than start = {start:g}")
    if cyl:
        items.sort(key=lambda it: it[0] != "r")    # r first
        origin = (float(origin[0]), float(origin[1]))
    return Grid("cylindrical" if cyl else "cartesian", tuple(Axis(*it) for it in items),
                tuple(origin) if cyl else (0.0, 0.0))


@dataclass
class _Plan:
    """Everything the kernels need that does not change between frames."""
    kernel: str
    kid: int
    width: float
    cutoff: float
    norm: float             # kernel prefactor / averaged lengths
    grid: Grid
    dimension: int
    cyl: bool
    dims: tuple             # Cartesian: indices (into x, y, z) of the resolved axes
    points3: np.ndarray     # (P, 3) resolved coordinates of the field points, padded with 0
    periodic3: np.ndarray   # (3,) periodic flags of the resolved coordinates
    box3: np.ndarray        # (3,) their periodic lengths
    lower3: np.ndarray      # (3,) the box's lower corner along the resolved coordinates
    r_points: Optional[np.ndarray]   # cylindrical: r of each field point
    labels: str             # component labels: "xyz" or "rtz"

    @property
    def nres(self) -> int:
        return len(self.grid.axes)


def _make_plan(grid: Grid, frame: Frame, kernel: str, width: float, points=None) -> _Plan:
    kid = _kernel_id(kernel)
    try:
        width = float(width)
    except (TypeError, ValueError):
        raise ValueError(f"width = {width!r} must be a number > 0 [length]") from None
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"width = {width!r} must be a number > 0 [length]")
    c = kernel_cutoff(kernel, width)
    d = frame.dimension
    cyl = grid.system == "cylindrical"
    if cyl:
        if d != 3:
            raise ValueError("cylindrical coordinates (grid axis r) need a 3D simulation")
        if frame.periodic[0] or frame.periodic[1]:
            raise ValueError("cylindrical coordinates (grid axis r) need x and y not periodic "
                             f"(periodic = {list(map(bool, frame.periodic))})")
    for name in grid.names:
        if not cyl and _CART_AXES[name] >= d:
            raise ValueError(f"grid axis {name!r}: this is a {d}D simulation (axes x, y only)")
    nres = len(grid.axes)
    pts = grid.points() if points is None else np.atleast_2d(np.asarray(points, dtype=np.float64))
    if pts.shape[1] != nres:
        raise ValueError(f"points have {pts.shape[1]} coordinates; the axes {grid.names} need {nres}")
    points3 = np.zeros((pts.shape[0], 3))
    points3[:, :nres] = pts
    periodic3 = np.zeros(3, dtype=bool)
    box3 = np.zeros(3)
    lower3 = np.zeros(3)
    L = frame.upper - frame.lower
    if cyl:
        dims = ()
        avg = 1.0
        if "z" in grid.names:
            periodic3[1] = frame.periodic[2]
            box3[1] = L[2]
            lower3[1] = frame.lower[2]
        else:
            avg = L[2]
        r_points = pts[:, 0].copy()
        if np.any(r_points < 0):
            raise ValueError(f"grid axis r: r = {r_points.min():g} < 0; r is a distance from the axis")
        labels = "rtz"
    else:
        dims = tuple(_CART_AXES[nm] for nm in grid.names)
        for k, a in enumerate(dims):
            periodic3[k] = frame.periodic[a]
            box3[k] = L[a]
            lower3[k] = frame.lower[a]
        avg = float(np.prod([L[a] for a in range(d) if a not in dims])) if nres < d else 1.0
        r_points = None
        labels = "xyz"
    norm = kernel_norm(kernel, nres, width) / avg
    plan = _Plan(kernel, kid, width, c, norm, grid, d, cyl, dims, points3, periodic3, box3, lower3,
                 r_points, labels)
    _fold(plan, plan.points3)
    return plan


def _fold(plan: _Plan, y: np.ndarray) -> np.ndarray:
    """Resolved coordinates folded into [0, L) along periodic resolved axes (in place)."""
    for k in range(3):
        if plan.periodic3[k]:
            y[:, k] = np.mod(y[:, k] - plan.lower3[k], plan.box3[k]) + plan.lower3[k]
    return y


def _resolved(plan: _Plan, x: np.ndarray, fold: bool = True) -> np.ndarray:
    """(n, 3) resolved coordinates of positions x (n, 3), padded with zeros; folded into the box
    along periodic resolved axes unless ``fold`` is False."""
    out = np.zeros((x.shape[0], 3))
    if plan.cyl:
        x0, y0 = plan.grid.origin
        out[:, 0] = np.hypot(x[:, 0] - x0, x[:, 1] - y0)
        if "z" in plan.grid.names:
            out[:, 1] = x[:, 2]
    else:
        for k, a in enumerate(plan.dims):
            out[:, k] = x[:, a]
    return _fold(plan, out) if fold else out


def _basis(plan: _Plan, x: np.ndarray) -> Optional[np.ndarray]:
    """(n, 3, 3) rotations from Cartesian to local (r, θ, z) components at x (None if Cartesian)."""
    if not plan.cyl:
        return None
    x0, y0 = plan.grid.origin
    th = np.arctan2(x[:, 1] - y0, x[:, 0] - x0)
    c, s = np.cos(th), np.sin(th)
    R = np.zeros((x.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1] = c, s
    R[:, 1, 0], R[:, 1, 1] = -s, c
    R[:, 2, 2] = 1.0
    return R


def _rot(R, v):
    return v if R is None else np.einsum("nab,nb->na", R, v)


def check_grid(plan: _Plan, frames: Sequence[Frame]) -> None:
    """Refuse a grid outside the data and a width below the grid's resolution (ValueError).

    Cartesian axis a: the points must lie in the box, [lower, upper] on periodic axes and
    [lower − c, upper + c] on open ones, and reach the particles: [start, stop] must meet
    [min x_a − c, max x_a + c]. Cylindrical r: r ≥ 0 and [start, stop] meets the particles' radial
    range ± c. Resolution: w ≥ h/2 for every axis of spacing h (a Gaussian sampled at spacing 2w,
    or bins of width 2c, still see every particle); periodic resolved axes must be at least 2c plus
    the longest branch vector long, so that each contact has one image within reach.
    """
    f0 = frames[0]
    c = plan.cutoff
    pos = _resolved(plan, f0.x)
    for k, ax in enumerate(plan.grid.axes):
        if plan.cyl:
            lo_box, hi_box = 0.0, math.inf
        else:
            a = plan.dims[k]
            per = bool(f0.periodic[a])
            lo_box = f0.lower[a] - (0.0 if per else c)
            hi_box = f0.upper[a] + (0.0 if per else c)
        tol = 1e-12 * max([1.0] + [abs(v) for v in (lo_box, hi_box) if math.isfinite(v)])
        if ax.start < lo_box - tol or ax.stop > hi_box + tol:
            what = "periodic box" if (not plan.cyl and f0.periodic[plan.dims[k]]) else "box ± the kernel cutoff"
            raise ValueError(f"grid axis {ax.name} = {ax.start:g}:{ax.stop:g} lies outside the data: "
                             f"allowed {ax.name} ∈ [{lo_box:g}, {hi_box:g}] (the {what}, c = {c:g})")
        if f0.n:
            pmin, pmax = float(pos[:, k].min()), float(pos[:, k].max())
            if ax.stop < pmin - c or ax.start > pmax + c:
                raise ValueError(f"grid axis {ax.name} = {ax.start:g}:{ax.stop:g} lies outside the data: the "
                                 f"particles span {ax.name} ∈ [{pmin:g}, {pmax:g}] and the kernel reaches "
                                 f"c = {c:g} beyond them")
        h = ax.spacing
        if math.isfinite(h) and plan.width < MIN_WIDTH_PER_SPACING * h * (1.0 - 1e-12):
            cut = "std" if plan.kernel == "gaussian" else "cutoff"
            raise ValueError(f"width = {plan.width:g} is below the resolution of the grid: axis {ax.name} has "
                             f"spacing h = {h:g}, and the kernel needs width >= h/2 = {0.5 * h:g} "
                             f"({plan.kernel}: width = {cut}); use more points ({ax.name} count >= "
                             f"{int(math.ceil((ax.stop - ax.start) / (2 * plan.width))) + 1}) or a wider kernel")
        if plan.periodic3[k]:
            bmax = 0.0
            for fr in frames:
                if fr.contacts is not None and len(fr.contacts["branch"]):
                    col = 2 if plan.cyl else plan.dims[k]
                    bmax = max(bmax, float(np.abs(fr.contacts["branch"][:, col]).max()))
            need = 2.0 * c + bmax
            if plan.box3[k] < need:
                raise ValueError(f"width = {plan.width:g} is too wide for the periodic axis {ax.name} of length "
                                 f"{plan.box3[k]:g}: 2c + the longest branch vector = {need:g} must fit "
                                 f"(c = {c:g}); use width <= {(plan.box3[k] - bmax) / 2 / (c / plan.width):g}")


# ================================================================================================
# sums over particles and contacts (one frame)
# ================================================================================================
_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _sym6(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 6) components (xx, xy, xz, yy, yz, zz) of the symmetric part of a ⊗ b (n, 3)."""
    return np.stack([0.5 * (a[:, i] * b[:, j] + a[:, j] * b[:, i]) for i, j in _SYM], axis=1)


def _outer9(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[:, :, None] * b[:, None, :]).reshape(-1, 9)


def _from6(s: np.ndarray) -> np.ndarray:
    out = np.empty(s.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(_SYM):
        out[..., i, j] = s[..., k]
        out[..., j, i] = s[..., k]
    return out


#: linked cells have an edge of about reach / CELLS_PER_REACH (searched ± that many cells)
CELLS_PER_REACH = 2


def _cells(plan: _Plan, src: np.ndarray, reach: float):
    """Linked-cell parameters (lo, cell, ncell) for sources src (n, 3) with a given reach: edges
    of about reach/2 along the resolved axes (fewer candidates than edges of one reach), at most
    about 4 (sources + points) cells in all."""
    lo = np.zeros(3)
    cell = np.ones(3)
    ncell = np.ones(3, dtype=np.int64)
    npt = plan.points3.shape[0]
    budget = max(64, 4 * (src.shape[0] + npt))
    target = reach / CELLS_PER_REACH
    for k in range(plan.nres):
        if plan.periodic3[k]:
            L = plan.box3[k]
            nc = max(1, int(math.floor(L / target)))
            lo[k] = 0.0
            cell[k] = L / nc
        else:
            vals = np.concatenate([src[:, k], plan.points3[:, k]])
            lo[k] = float(vals.min())
            ext = float(vals.max()) - lo[k]
            nc = max(1, min(int(ext / target), budget))
            cell[k] = max(ext / nc, target)
        ncell[k] = nc
    while int(np.prod(ncell)) > budget:       # keep the cell array small
        k = int(np.argmax(ncell))
        ncell[k] = max(1, ncell[k] // 2)
        cell[k] = plan.box3[k] / ncell[k] if plan.periodic3[k] else cell[k] * 2.0
    return lo, cell, ncell


def _particle_sums(plan: _Plan, pos: np.ndarray, q: np.ndarray, moments: bool):
    q = np.ascontiguousarray(q, dtype=np.float64)
    npt = plan.points3.shape[0]
    if plan.nres == 0:
        out = np.broadcast_to(plan.norm * q.sum(axis=0), (npt, q.shape[1])).copy()
        return out, None, None
    if pos.shape[0] == 0:
        return np.zeros((npt, q.shape[1])), np.zeros((npt, q.shape[1], 3)), np.zeros((npt, 3, 3))
    lo, cell, ncell = _cells(plan, pos, plan.cutoff)
    out, m1, m2 = K.particle_sums(plan.kid, plan.width, plan.cutoff, plan.norm, np.ascontiguousarray(pos), q,
                                  plan.points3, lo, cell, ncell, plan.periodic3, plan.box3, moments)
    return out, (m1 if moments else None), (m2 if moments else None)


def _contact_sums(plan: _Plan, start: np.ndarray, seg: np.ndarray, g: np.ndarray) -> np.ndarray:
    g = np.ascontiguousarray(g, dtype=np.float64)
    npt = plan.points3.shape[0]
    if plan.nres == 0:
        return np.broadcast_to(plan.norm * g.sum(axis=0), (npt, g.shape[1])).copy()
    if start.shape[0] == 0:
        return np.zeros((npt, g.shape[1]))
    smax = float(np.sqrt(np.einsum("ia,ia->i", seg, seg)).max())
    lo, cell, ncell = _cells(plan, start + 0.5 * seg, plan.cutoff + 0.5 * smax)
    return K.contact_sums(plan.kid, plan.width, plan.cutoff, plan.norm, np.ascontiguousarray(start),
                          np.ascontiguousarray(seg), g, plan.points3, lo, cell, ncell, plan.periodic3, plan.box3)


def _segments(plan: _Plan, x: np.ndarray, ij: np.ndarray, branch: np.ndarray):
    """Segment starts (particle i) and vectors (to x_i − branch) in resolved coordinates, and the
    local basis at the segment midpoints."""
    xi = x[ij[:, 0]]
    start = _resolved(plan, xi)
    if plan.cyl:
        seg = _resolved(plan, xi - branch, fold=False) - _resolved(plan, xi, fold=False)
    else:
        seg = np.zeros_like(start)
        for k, a in enumerate(plan.dims):
            seg[:, k] = -branch[:, a]
    return start, seg, _basis(plan, xi - 0.5 * branch)


def _per_particle_contacts(frame: Frame, plan: _Plan):
    """(C_p (N,), Σ_c n_c ⊗ n_c (N, 6) in local components) over pair and wall contacts."""
    n = frame.n
    c = frame.contacts
    ij, b = c["ij"], c["branch"]
    nrm = np.linalg.norm(b, axis=1)
    ok = nrm > 0
    u = np.zeros_like(b)
    u[ok] = b[ok] / nrm[ok, None]
    pair = c["kind"] == 0
    count = np.bincount(ij[:, 0], minlength=n).astype(np.float64) + np.bincount(ij[pair, 1], minlength=n)
    fab = np.zeros((n, 6))
    R = _basis(plan, frame.x)
    for col, (a, bb) in enumerate(_SYM):
        w = u[:, a] * u[:, bb]
        fab[:, col] = np.bincount(ij[:, 0], weights=w, minlength=n) + \
            np.bincount(ij[pair, 1], weights=w[pair], minlength=n)
    if R is not None:   # rotate each particle's fabric into its local basis: R F Rᵀ
        F = np.einsum("nab,nbc,ndc->nad", R, _from6(fab), R)
        fab = np.stack([F[:, i, j] for i, j in _SYM], axis=1)
    return count, fab


def _frame_sums(frame: Frame, plan: _Plan, groups: set) -> dict:
    """The kernel sums one frame contributes (keys by group; see :func:`_derive`)."""
    x = frame.x
    pos = _resolved(plan, x)
    R = _basis(plan, x)
    blocks = {"base": [np.ones(frame.n), frame.mass if frame.mass is not None else np.zeros(frame.n),
                       frame.volume if frame.radius is not None else np.zeros(frame.n)]}
    if groups & {"mom", "mvv"}:
        vl = _rot(R, frame.v)
        blocks["mom"] = [frame.mass[:, None] * vl]
        if "mvv" in groups:
            blocks["mvv"] = [frame.mass[:, None] * _sym6(vl, vl)]
    if "spin" in groups:
        wl = _rot(R, frame.omega)
        blocks["spin"] = [frame.inertia[:, None] * wl, frame.volume[:, None] * wl]
    if "fabric" in groups:
        cnt, fab = _per_particle_contacts(frame, plan)
        blocks["fabric"] = [frame.volume * cnt, frame.volume[:, None] * fab]
    names, cols, slices, k = [], [], {}, 0
    for name, parts in blocks.items():
        arrs = [p[:, None] if p.ndim == 1 else p for p in parts]
        w = sum(a.shape[1] for a in arrs)
        slices[name] = slice(k, k + w)
        k += w
        cols.extend(arrs)
    out, _, _ = _particle_sums(plan, pos, np.concatenate(cols, axis=1), moments=False)
    S = {name: out[:, sl] for name, sl in slices.items()}
    if "lsv" in groups:
        vl = _rot(R, frame.v)
        q = np.concatenate([frame.mass[:, None], frame.mass[:, None] * vl], axis=1)
        s0, m1, m2 = _particle_sums(plan, pos, q, moments=True)
        S["lsv_s"] = s0                      # Σ m φ, Σ m v φ
        S["lsv_m1"] = m1.reshape(m1.shape[0], -1)   # Σ m φ d, Σ m v d φ
        S["lsv_m2"] = m2.reshape(m2.shape[0], -1)   # Σ m φ d d
    if groups & {"sigc", "sigw", "lsc"}:
        c = frame.contacts
        pair = c["kind"] == 0
        for key, sel in (("sigc", pair), ("sigw", ~pair)):
            if key not in groups:
                continue
            start, seg, Rc = _segments(plan, x, c["ij"][sel], c["branch"][sel])
            g = _outer9(_rot(Rc, c["force"][sel]), _rot(Rc, c["branch"][sel]))
            S[key] = _contact_sums(plan, start, seg, g)
        if "lsc" in groups:
            ij = c["ij"][pair]
            b = c["branch"][pair]
            start, seg, Rc = _segments(plan, x, ij, b)
            dv = _rot(Rc, frame.v[ij[:, 0]] - frame.v[ij[:, 1]])
            bl = _rot(Rc, b)
            S["lsc"] = _contact_sums(plan, start, seg, np.concatenate([_outer9(dv, bl), _sym6(bl, bl)], axis=1))
    if plan.cyl:   # the angle average: divide by the circumference 2πr of the field point
        with np.errstate(divide="ignore"):
            f = np.where(plan.r_points > 0, 1.0 / (2.0 * np.pi * plan.r_points), np.nan)
        S = {k: v * f[:, None] for k, v in S.items()}
    return S


def _strain_sums(ref: Frame, cur: Frame, plan: _Plan) -> np.ndarray:
    """Σ ψ Δu ⊗ l (9) and Σ ψ l ⊗ l (6) over the pair contacts of ``ref``, with the partners'
    displacements Δu = u_i − u_j from ``ref`` to ``cur`` (matched by id; minimum image on
    periodic axes), at the field points of ``plan``."""
    c = ref.contacts
    pair = c["kind"] == 0
    ij, b = c["ij"][pair], c["branch"][pair]
    index = {int(k): i for i, k in enumerate(cur.ids)}
    try:
        where = np.array([index[int(k)] for k in ref.ids], dtype=np.int64)
    except KeyError as exc:
        raise ValueError(f"field 'strain': particle id {exc} of {ref.source} is missing in {cur.source}") from None
    u = cur.x[where] - ref.x
    L = ref.upper - ref.lower
    for a in range(3):
        if ref.periodic[a]:
            u[:, a] -= L[a] * np.round(u[:, a] / L[a])
    start, seg, Rc = _segments(plan, ref.x, ij, b)
    du = _rot(Rc, u[ij[:, 0]] - u[ij[:, 1]])
    bl = _rot(Rc, b)
    s = _contact_sums(plan, start, seg, np.concatenate([_outer9(du, bl), _sym6(bl, bl)], axis=1))
    if plan.cyl:
        s = s / (2.0 * np.pi * np.where(plan.r_points > 0, plan.r_points, np.nan))[:, None]
    return s


# ================================================================================================
# fields from the sums
# ================================================================================================
_GROUPS = {
    "number_density": {"base"}, "density": {"base"}, "volume_fraction": {"base"},
    "momentum": {"mom"}, "velocity": {"mom"}, "kinetic_stress": {"mom", "mvv"},
    "contact_stress": {"sigc"}, "wall_stress": {"sigw"}, "stress": {"mom", "mvv", "sigc", "sigw"},
    "fabric": {"fabric"}, "coordination": {"fabric"}, "temperature": {"mom", "mvv"},
    "spin_density": {"spin"}, "eigen_rotation": {"spin"}, "velocity_gradient": {"mom", "lsv"},
    "contact_velocity_gradient": {"lsc"}, "strain_rate": {"lsc"}, "strain": set(),
}


def _divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0, a / np.where(b != 0, b, 1.0), np.nan)


def _lstsq_gradient(num: np.ndarray, den: np.ndarray, nd: int) -> np.ndarray:
    """L = num · den⁻¹ for num (P, 3, 3) and symmetric den (P, 3, 3), solved in the first ``nd``
    coordinates (the others give zero columns); NaN where den is singular."""
    P = num.shape[0]
    out = np.full((P, 3, 3), np.nan)
    if nd == 0:
        return out
    A = den[:, :nd, :nd]
    B = num[:, :, :nd]
    ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(B), axis=(1, 2))
    if ok.any():
        cond = np.full(P, np.inf)
        cond[ok] = np.linalg.cond(A[ok])
        ok &= cond < 1e12
    sol = np.zeros((P, 3, 3))
    if ok.any():
        # L A = B  ⇔  A Lᵀ = Bᵀ (A symmetric)
        sol[ok, :, :nd] = np.transpose(np.linalg.solve(A[ok], np.transpose(B[ok], (0, 2, 1))), (0, 2, 1))
    out[ok] = sol[ok]
    return out


def _derive(S: dict, plan: _Plan, names: Sequence[str], strain_sums: Optional[np.ndarray]) -> dict:
    """Fields (P, ...) from the (time-averaged) sums."""
    out = {}
    base = S["base"]
    n, rho, nu = base[:, 0], base[:, 1], base[:, 2]
    D = plan.dimension
    V = kin = None
    if "mom" in S:
        j = S["mom"]
        V = _divide(j, rho[:, None])
        Vs = np.where(np.isfinite(V), V, 0.0)
        if "mvv" in S:
            kin = _from6(S["mvv"]) - rho[:, None, None] * Vs[:, :, None] * Vs[:, None, :]
    for name in names:
        if name == "number_density":
            out[name] = n
        elif name == "density":
            out[name] = rho
        elif name == "volume_fraction":
            out[name] = nu
        elif name == "momentum":
            out[name] = S["mom"]
        elif name == "velocity":
            out[name] = V
        elif name == "kinetic_stress":
            out[name] = kin
        elif name == "contact_stress":
            out[name] = S["sigc"].reshape(-1, 3, 3)
        elif name == "wall_stress":
            out[name] = S["sigw"].reshape(-1, 3, 3)
        elif name == "stress":
            tot = kin + S["sigc"].reshape(-1, 3, 3)
            if "sigw" in S:
                tot = tot + S["sigw"].reshape(-1, 3, 3)
            out[name] = tot
        elif name == "fabric":
            out[name] = _from6(S["fabric"][:, 1:7])
        elif name == "coordination":
            out[name] = _divide(S["fabric"][:, 0], nu)
        elif name == "temperature":
            out[name] = _divide(np.trace(kin, axis1=1, axis2=2), D * n)
        elif name == "spin_density":
            out[name] = S["spin"][:, 0:3]
        elif name == "eigen_rotation":
            out[name] = _divide(S["spin"][:, 3:6], nu[:, None])
        elif name == "velocity_gradient":
            s, m1, m2 = S["lsv_s"], S["lsv_m1"].reshape(-1, 4, 3), S["lsv_m2"].reshape(-1, 3, 3)
            s0 = s[:, 0]
            dbar = _divide(m1[:, 0, :], s0[:, None])
            vbar = _divide(s[:, 1:4], s0[:, None])
            cdd = _divide(m2, s0[:, None, None]) - dbar[:, :, None] * dbar[:, None, :]
            cvd = _divide(m1[:, 1:4, :], s0[:, None, None]) - vbar[:, :, None] * dbar[:, None, :]
            L = _lstsq_gradient(cvd, cdd, plan.nres)
            if plan.cyl:   # the fitted velocity at the field point (d = 0): v̄ − L d̄
                v0 = vbar - np.einsum("pab,pb->pa", np.where(np.isfinite(L), L, 0.0), dbar)
                L = _cylindrical_gradient(L, v0, plan)
            else:          # column k of the fit is the resolved axis dims[k]
                Lp = np.zeros_like(L)
                for k, a in enumerate(plan.dims):
                    Lp[:, :, a] = L[:, :, k]
                Lp[~np.all(np.isfinite(L), axis=(1, 2))] = np.nan
                L = Lp
            out[name] = L
        elif name in ("contact_velocity_gradient", "strain_rate", "strain"):
            src = strain_sums if name == "strain" else S["lsc"]
            L = _lstsq_gradient(src[:, :9].reshape(-1, 3, 3), _from6(src[:, 9:15]), D if not plan.cyl else 3)
            out[name] = L if name == "contact_velocity_gradient" else 0.5 * (L + np.transpose(L, (0, 2, 1)))
    return out


def _cylindrical_gradient(L: np.ndarray, vbar: np.ndarray, plan: _Plan) -> np.ndarray:
    """Physical components of ∇v in (r, θ, z) from the fitted ∂/∂r (column 0) and ∂/∂z (column 1)
    of (v_r, v_θ, v_z) and the fitted velocity ``vbar`` at the field point, for an axisymmetric
    field: L_rθ = −v_θ/r and L_θθ = v_r/r (the metric terms), L_zθ = 0."""
    out = np.zeros_like(L)
    r = plan.r_points
    out[:, :, 0] = L[:, :, 0]
    if "z" in plan.grid.names:
        out[:, :, 2] = L[:, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        out[:, 0, 1] = -vbar[:, 1] / r
        out[:, 1, 1] = vbar[:, 0] / r
    return out


# ================================================================================================
# orchestration
# ================================================================================================
@dataclass
class CGResult:
    """Coarse-grained fields on a grid.

    ``fields[name]``: array of shape ([T,] *grid.shape, [3 | 3, 3]) — scalars, vectors (components
    in ``labels``: x y z, or r θ z as "r t z" for cylindrical grids) and tensors (σ[..., a, b]);
    a leading time axis when ``times`` is set (time smoothing). ``coords`` maps each resolved
    axis to its coordinates. Stress is compression-positive (``sign_convention``).
    """
    grid: Grid
    fields: dict
    kernel: str
    width: float
    cutoff: float
    nframes: int
    dimension: int
    times: Optional[np.ndarray] = None
    frame_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sign_convention: str = SIGN_CONVENTION

    @property
    def coords(self) -> dict:
        return self.grid.coords

    @property
    def labels(self) -> str:
        return "rtz" if self.grid.system == "cylindrical" else "xyz"

    def components(self, name: str) -> list[tuple[str, np.ndarray]]:
        """[(column name, array over the grid)] of one field: ``name``, ``name_z``, ``name_zz``.
        A 2D simulation's Cartesian fields keep only their x, y components."""
        kind = FIELDS[name][0]
        a = self.fields[name]
        lab = self.labels
        nd = 3 if (self.grid.system == "cylindrical" or self.dimension == 3) else 2
        if kind == "scalar":
            return [(name, a)]
        if kind == "vector":
            return [(f"{name}_{lab[i]}", a[..., i]) for i in range(nd)]
        pairs = [(i, j) for i in range(nd) for j in range(nd) if kind == "tensor" or j >= i]
        return [(f"{name}_{lab[i]}{lab[j]}", a[..., i, j]) for i, j in pairs]


def time_weights(frame_times: np.ndarray, times: Optional[np.ndarray], time_width: Optional[float]) -> np.ndarray:
    """(T, S) weights of the S snapshots for each output time, rows summing to 1.

    No ``time_width``: one row of equal weights 1/S (the time average). Otherwise a Gaussian in
    time, g_s(t) ∝ exp(−(t − t_s)²/(2τ²)) with τ = ``time_width`` [T], cut at 3τ and normalised
    over the snapshots (default output times: the snapshot times).
    """
    ft = np.asarray(frame_times, dtype=np.float64)
    if time_width is None:
        if times is not None:
            raise ValueError("times given without time_width: time smoothing needs time_width > 0")
        return np.full((1, len(ft)), 1.0 / len(ft))
    tau = float(time_width)
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"time_width = {time_width!r} must be > 0 [time]")
    tt = ft if times is None else np.atleast_1d(np.asarray(times, dtype=np.float64))
    dt = tt[:, None] - ft[None, :]
    w = np.where(np.abs(dt) <= 3.0 * tau, np.exp(-0.5 * (dt / tau) ** 2), 0.0)
    s = w.sum(axis=1)
    bad = np.flatnonzero(s == 0)
    if bad.size:
        raise ValueError(f"time {tt[bad[0]]:g}: no snapshot within 3·time_width = {3 * tau:g} "
                         f"(snapshots at {ft.min():g} … {ft.max():g})")
    return w / s[:, None]


def _check_fields(fields) -> list[str]:
    if isinstance(fields, str):
        fields = [f.strip() for f in fields.split(",") if f.strip()]
    fields = list(fields)
    if not fields:
        raise ValueError(f"no field requested; allowed: {', '.join(FIELDS)} (or all)")
    if fields == ["all"]:
        return list(FIELDS)
    for f in fields:
        if f not in FIELDS:
            raise ValueError(f"field {f!r} unknown; allowed: {', '.join(FIELDS)} (or all)")
    return list(dict.fromkeys(fields))


def _compute(frames: list[Frame], names: list[str], plan: _Plan, time_width, times):
    """Check what the fields need, sum every frame, combine the sums with the time weights and
    derive the fields: ([{name: (P, ...)} per output time], snapshot times, output times or None)."""
    needs = set()
    for nm in names:
        for q in FIELDS[nm][2]:
            for fr in (frames[:1] if nm == "strain" else frames):   # strain: the reference's contacts
                fr.require(q, nm)
        needs |= _GROUPS[nm]
    if "strain" in names and len(frames) < 2:
        raise ValueError("field 'strain' needs two snapshots at least (the first is the reference)")
    if "stress" in names and not all(fr.has_walls for fr in frames):
        log.warning("stress: the input carries no wall contacts (LAMMPS dumps); the total stress "
                    "lacks the wall term near walls")
    if "velocity_gradient" in names and plan.nres == 0:
        raise ValueError("field 'velocity_gradient' needs at least one resolved grid axis")
    d0 = frames[0]
    for fr in frames[1:]:
        if fr.dimension != d0.dimension or not (np.allclose(fr.lower, d0.lower) and np.allclose(fr.upper, d0.upper)
                                                and np.array_equal(fr.periodic, d0.periodic)):
            raise ValueError(f"{fr.source}: its box differs from {d0.source}'s; snapshots averaged "
                             f"together must share one box")
    ftimes = np.array([fr.time for fr in frames])
    W = time_weights(ftimes, times, time_width)
    acc = None
    for s, fr in enumerate(frames):
        S = _frame_sums(fr, plan, needs)
        if acc is None:
            acc = [{k: np.zeros_like(v) for k, v in S.items()} for _ in range(W.shape[0])]
        for t in range(W.shape[0]):
            if W[t, s] != 0.0:
                for k, v in S.items():
                    acc[t][k] += W[t, s] * v
    results = []
    for t in range(W.shape[0]):
        strain = None
        if "strain" in names:
            last = len(frames) - 1 if time_width is None else int(np.argmax(W[t]))
            strain = _strain_sums(frames[0], frames[max(last, 1)], plan)
        results.append(_derive(acc[t], plan, names, strain))
    return results, ftimes, (None if time_width is None else (ftimes if times is None else np.atleast_1d(times)))


def coarse_grain(inputs, fields, kernel: str = "gaussian", width: Optional[float] = None, grid=None,
                 origin: Sequence[float] = (0.0, 0.0), time_width: Optional[float] = None, times=None,
                 **lammps_options) -> CGResult:
    """Coarse-grain snapshots onto a grid; time-average (or time-smooth) over the snapshots.

    inputs : run folder(s), .pvd/.vtu snapshots, LAMMPS dump files, Frame or Simulation objects.
    fields : names from :data:`FIELDS` (list or comma-separated string; "all").
    kernel : "gaussian" (cut at 3w), "lucy", "heaviside".  width : w [L] (Gaussian std; cutoff of
        Lucy and Heaviside); must be ≥ half the grid spacing.
    grid : "z=0:12:49" style spec (see :func:`parse_grid`); None: box averages.
    origin : (x0, y0) of the vertical axis of cylindrical grids.
    time_width, times : time smoothing (see :func:`time_weights`); default: the time average.
    lammps_options : density, dimension, dt, contacts, contact_columns (see :func:`read_lammps`).
    """
    names = _check_fields(fields)
    if width is None:
        raise ValueError("width is required: the kernel width w [length] (e.g. half a particle diameter)")
    g = parse_grid(grid, origin)
    frames = load_frames(inputs, **lammps_options)
    plan = _make_plan(g, frames[0], kernel, width)
    check_grid(plan, frames)
    results, ftimes, out_times = _compute(frames, names, plan, time_width, times)
    shape = g.shape
    fields_out = {}
    for nm in names:
        arrs = [r[nm].reshape(shape + r[nm].shape[1:]) for r in results]
        fields_out[nm] = arrs[0] if out_times is None else np.stack(arrs)
    return CGResult(grid=g, fields=fields_out, kernel=kernel, width=plan.width, cutoff=plan.cutoff,
                    nframes=len(frames), dimension=plan.dimension, times=out_times, frame_times=ftimes)


def coarse_grain_points(inputs, fields, points, axes: Sequence[str], kernel: str = "gaussian",
                        width: Optional[float] = None, origin: Sequence[float] = (0.0, 0.0),
                        **lammps_options) -> dict:
    """The fields at arbitrary points (P, len(axes)) of the resolved ``axes`` (e.g. ("x", "z") or
    ("r", "z")), time-averaged over the inputs: {name: (P, ...)}. No grid-resolution check."""
    names = _check_fields(fields)
    if width is None:
        raise ValueError("width is required: the kernel width w [length]")
    spec = {a: (0.0, 1.0, 2) for a in axes}
    g = parse_grid(spec, origin)
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    if set(g.names) != set(axes) or len(axes) != pts.shape[1]:
        raise ValueError(f"points (P, {pts.shape[1]}) and axes {tuple(axes)} do not match")
    order = [list(axes).index(nm) for nm in g.names]
    frames = load_frames(inputs, **lammps_options)
    plan = _make_plan(g, frames[0], kernel, width, points=pts[:, order])
    results, _, _ = _compute(frames, names, plan, None, None)
    return results[0]


# ================================================================================================
# writers
# ================================================================================================
def profile_columns(res: CGResult) -> tuple[list[str], list[np.ndarray]]:
    """CSV columns of a 1D profile (or a box average): [t,] coordinate, then ``<field>`` or
    ``<field>_<component>``; one row per grid point (and output time)."""
    if len(res.grid.axes) > 1:
        raise ValueError(f"grid {res.grid} has {len(res.grid.axes)} axes: a CSV profile needs one (or none)")
    names, cols = [], []
    nt = 1 if res.times is None else len(res.times)
    npts = int(np.prod(res.grid.shape)) if res.grid.axes else 1
    if res.times is not None:
        names.append("t")
        cols.append(np.repeat(res.times, npts))
    for ax in res.grid.axes:
        names.append(ax.name)
        cols.append(np.tile(ax.coords, nt))
    for nm in res.fields:
        for cname, arr in res.components(nm):
            names.append(cname)
            cols.append(np.asarray(arr, dtype=np.float64).reshape(-1))
    return names, cols


def write_profile_csv(path, res: CGResult) -> Path:
    """Write a 1D profile (or box averages) as CSV (dem.io series format: exact floats, atomic)."""
    from dem.io import write_series_csv
    names, cols = profile_columns(res)
    rows = [[float(c[k]) for c in cols] for k in range(len(cols[0]))]
    write_series_csv(path, names, rows)
    return Path(path)


def plot_profile(path, res: CGResult, title: Optional[str] = None) -> Path:
    """PNG of a 1D profile: one panel per field, its components as lines, against the coordinate
    (a time-smoothed result: its last output time)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from dem.io import atomic_write
    if len(res.grid.axes) != 1:
        raise ValueError(f"grid {res.grid}: a profile plot needs exactly one resolved axis")
    ax_name = res.grid.axes[0].name
    x = res.grid.axes[0].coords
    names = list(res.fields)
    ncol = min(3, len(names))
    nrow = int(math.ceil(len(names) / ncol))
    fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    for k, nm in enumerate(names):
        a = axs[k // ncol][k % ncol]
        for cname, arr in res.components(nm):
            arr = np.asarray(arr)
            y = arr[-1] if res.times is not None else arr
            a.plot(x, y, label=cname)
        a.set_xlabel(ax_name)
        a.set_title(f"{nm} [{FIELDS[nm][1]}]", fontsize=9)
        if len(res.components(nm)) > 1:
            a.legend(fontsize=6, ncol=2)
    for k in range(len(names), nrow * ncol):
        axs[k // ncol][k % ncol].axis("off")
    fig.suptitle(title or f"{res.kernel} w = {res.width:g}, {res.nframes} snapshot(s), "
                          f"stress {res.sign_convention}", fontsize=9)
    fig.tight_layout()
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def _atomic_h5(path: Path):
    folder = path.resolve().parent
    if not folder.is_dir():
        raise ValueError(f"cannot write {path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + path.name + ".", suffix=".tmp")
    os.close(fd)
    return tmp


def write_hdf5_xdmf(path, res: CGResult) -> tuple[Path, Path]:
    """Write a 2D/3D (or any) grid result as HDF5 plus an XDMF file for ParaView.

    HDF5 layout: ``/coordinates/<axis>`` (1D), ``/geometry`` (grid.shape + (3,)) the Cartesian
    position of every grid point (cylindrical: (r, 0, z)), and ``/fields/<name>`` of shape
    grid.shape (+ 3 for vectors, + 9 for tensors σ_ab row-major, + 6 for symmetric tensors
    xx xy xz yy yz zz: XDMF's Tensor6); with time smoothing a group ``/t<k>`` per output time.
    Attributes: kernel, width, cutoff, sign_convention, grid, nframes. The XDMF file (same name,
    .xdmf) describes a 3DSMesh so ParaView shows the fields on the grid points.
    """
    import h5py
    from dem.io import atomic_write_text
    path = Path(path)
    xdmf = path.with_suffix(".xdmf")
    shape = res.grid.shape
    if not shape:
        raise ValueError("a box average has no grid: write it with write_profile_csv")
    pts = res.grid.points()
    geo = np.zeros((pts.shape[0], 3))
    for k, nm in enumerate(res.grid.names):
        geo[:, {"x": 0, "y": 1, "z": 2, "r": 0}[nm]] = pts[:, k]
    dims3 = tuple(shape) + (1,) * (3 - len(shape))
    geo = geo.reshape(dims3 + (3,))
    nt = 1 if res.times is None else len(res.times)
    tmp = _atomic_h5(path)

    def flat(nm, arr):
        kind = FIELDS[nm][0]
        a = np.asarray(arr, dtype=np.float64).reshape(dims3 + np.shape(arr)[len(shape):])
        if kind == "tensor":
            return a.reshape(dims3 + (9,)), "Tensor", 9
        if kind == "sym":
            return np.stack([a[..., i, j] for i, j in _SYM], axis=-1), "Tensor6", 6
        if kind == "vector":
            return a, "Vector", 3
        return a, "Scalar", 1

    grids_xml = []
    try:
        with h5py.File(tmp, "w") as f:
            for k, v in dict(kernel=res.kernel, width=res.width, cutoff=res.cutoff, nframes=res.nframes,
                             sign_convention=res.sign_convention, grid=str(res.grid),
                             system=res.grid.system).items():
                f.attrs[k] = v
            cg_ = f.create_group("coordinates")
            for ax in res.grid.axes:
                cg_.create_dataset(ax.name, data=ax.coords)
            f.create_dataset("geometry", data=geo)
            dstr = " ".join(str(d) for d in dims3)
            for t in range(nt):
                grp = f.create_group("fields" if res.times is None else f"t{t:04d}")
                attrs_xml = []
                for nm, arr in res.fields.items():
                    a, xtype, ncomp = flat(nm, arr if res.times is None else arr[t])
                    grp.create_dataset(nm, data=a)
                    comp = "" if ncomp == 1 else f" {ncomp}"
                    attrs_xml.append(
                        f'      <Attribute Name="{nm}" AttributeType="{xtype}" Center="Node">\n'
                        f'        <DataItem Dimensions="{dstr}{comp}" NumberType="Float" Precision="8" '
                        f'Format="HDF">{path.name}:/{grp.name.strip("/")}/{nm}</DataItem>\n'
                        f'      </Attribute>\n')
                tline = "" if res.times is None else f'      <Time Value="{float(res.times[t])!r}"/>\n'
                grids_xml.append(
                    f'    <Grid Name="cg{"" if res.times is None else t}" GridType="Uniform">\n{tline}'
                    f'      <Topology TopologyType="3DSMesh" Dimensions="{dstr}"/>\n'
                    f'      <Geometry GeometryType="XYZ">\n'
                    f'        <DataItem Dimensions="{dstr} 3" NumberType="Float" Precision="8" '
                    f'Format="HDF">{path.name}:/geometry</DataItem>\n      </Geometry>\n'
                    + "".join(attrs_xml) + '    </Grid>\n')
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    if res.times is None:
        body = grids_xml[0]
    else:
        body = ('    <Grid Name="series" GridType="Collection" CollectionType="Temporal">\n'
                + "".join(grids_xml) + '    </Grid>\n')
    atomic_write_text(xdmf, '<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n  <Domain>\n'
                      + body + '  </Domain>\n</Xdmf>\n')
    return path, xdmf


def write_result(out, res: CGResult) -> list[Path]:
    """Write a result by its grid: 0 or 1 resolved axes → ``out`` as CSV (+ a PNG of the profile
    beside it, same name .png); 2 or 3 axes → ``out`` as HDF5 (+ .xdmf). The suffix of ``out``
    must fit (.csv; .h5/.hdf5), or be absent (then it is added). Returns the written paths."""
    out = Path(out)
    nax = len(res.grid.axes)
    if nax <= 1:
        if out.suffix == "":
            out = out.with_suffix(".csv")
        if out.suffix != ".csv":
            raise ValueError(f"--out {out}: a {'1D profile' if nax else 'box average'} is written as CSV; "
                             f"name it *.csv")
        paths = [write_profile_csv(out, res)]
        if nax == 1:
            paths.append(plot_profile(out.with_suffix(".png"), res))
        return paths
    if out.suffix == "":
        out = out.with_suffix(".h5")
    if out.suffix not in (".h5", ".hdf5"):
        raise ValueError(f"--out {out}: a {nax}D grid is written as HDF5 + XDMF; name it *.h5")
    return list(write_hdf5_xdmf(out, res))


# ================================================================================================
# command-line helpers (``grainbridge cg``)
# ================================================================================================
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
