"""The split-bottom ring shear cell in 3D DEM (docs/splitbottom.md; validation cases 26–28).

An annulus between an inner cylinder r = R_i at rest and an outer cylinder r = R_o turning about
z at Ω, filled with frictional polydisperse spheres (diameters uniform in [d(1 − w), d(1 + w)],
mean d) to a height H under gravity g along −z. The bottom is a rough layer of glued fixed spheres
(diameter d, centres at z = −d/2, so their tops make z = 0): at rest for r < R_s, turning rigidly
with the outer cylinder at Ω for r > R_s (MercuryDPM's ShearCell3D driver: cylinder walls, glued
bottom particles). Units: d = 1, g = 1, particle density ρ_p = 1 (so a mean sphere has mass
π(1 + w²)/6 and stresses are in ρ_p g d, as in docs/rheology.md); times in √(d/g).

Contacts: linear spring–dashpot (restitution r, contact time t_c), tangential spring k_t = 2/7 k_n
(k_n of two mean spheres) with Coulomb friction μ_p; the same law with the glued spheres and the two
cylinder walls (frictional walls: the inner one holds the grains, the outer one drags them).

The pipeline, as the 2D ring cell's (coupling/ringcell.py):

1. :func:`fill_particles` — free spheres on a loose lattice above the bottom (no overlap), their
   number from the target height: N = φ_fill π (R_o² − R_i²) H / ⟨v⟩, φ_fill = 0.59;
2. settling under gravity with the drive off until the kinetic energy per particle is below
   1e-5 m g d (at most ``SETTLE_MAX`` [√(d/g)]); the surface height measured (:func:`surface_height`);
3. the drive on (a second scene continuing the settled state): steady when the means of the drive
   torque M (on the outer cylinder and the turning bottom spheres) and of the kinetic energy E of
   the free spheres over the last two windows of ``window`` differ by less than ``tolerance``
   (relative, both; :func:`coupling.ringcell.steady_state`), at most ``t_max`` of driving;
4. ``t_sample`` of sampling every ``sample_interval``; time-averaged coarse-graining on a
   cylindrical (r, z) grid (:mod:`coupling.cg`, angle averaged; the contacts with the glued
   spheres and the cylinders as wall contacts, so the stress is whole down to the walls);
5. the fields, the erf fits of the surface layer and of depth layers, the files (``fields.csv``,
   ``cell.toml``, ``surface.csv``, ``fit.toml``, ``omega_field.png``, the run folder ``run/``).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from coupling.cg import coarse_grain, frame_from_arrays
from coupling.ringcell import fixed_contacts, major_angle, steady_state
from dem import Simulation, scene_from_dict
from dem.run import RunWriter
from dem.scene import WEDGE_DIVISORS, wedge_min_radius

#: species order of the scene
GRAIN, STATOR, ROTOR = 0, 1, 2
#: wall order of the scene
INNER_WALL, OUTER_WALL = 0, 1
#: the volume fraction assumed to size the fill (frictional spheres poured and settled)
PHI_FILL = 0.59
#: particle density [ρ_p]: d = g = ρ_p = 1
RHO_P = 1.0
#: at most this long settling [√(d/g)]; settled when E_kin per free sphere < SETTLE_E (m g d)
SETTLE_MAX = 60.0
SETTLE_E = 1e-5
#: the bottom rings keep this gap [d] to the cylinders (a glued sphere touching a wall would be a
#: contact of infinite mass in the diagnostics)
BOTTOM_GAP = 0.01
#: the neighbour-list skin [d] of the runs (it sets a wedge's r_min, dem.scene.wedge_min_radius)
SKIN = 0.2
#: the CG fields that are sums over particles per volume (the angle average divides them by 2πr):
#: on a wedge they are short by Φ/2π; the others (velocity, its gradient, the spin) are ratios of sums
EXTENSIVE_CG_FIELDS = ("volume_fraction", "density", "stress", "fabric")
#: the surface layer of surface.csv: the top SURFACE_DEPTH d under the measured surface
SURFACE_DEPTH = 2.0

#: the columns of fields.csv: the interface (r fastest), then extra columns
FIELD_COLUMNS = ("r", "z", "omega_over_Omega", "nu", "p", "tau", "mu", "shear_rate", "I")
EXTRA_COLUMNS = ("v_r", "v_phi", "v_z", "sigma_rphi", "sigma_zphi", "tau_phi", "shear_rate_r", "shear_rate_z",
                 "spin_z", "fabric_trace", "fabric_dev", "spin_r", "half_vorticity_r", "half_vorticity_z",
                 "eigen_rotation", "angle_stress", "angle_fabric", "angle_strain")


def stderr_progress(msg: str) -> None:
    """The default progress: one line on stderr."""
    print(msg, file=sys.stderr, flush=True)


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class SplitBottomSetup:
    """Geometry [d], drive, particles and contact law of a split-bottom ring cell: the full circle
    (``wedge = 360``) or an angular-periodic wedge 0 ≤ φ < Φ of it (``wedge`` = Φ in degrees, 360/k
    for an integer k = 3 … 360; e.g. 90, MercuryDPM's quarter cell)."""
    r_inner: float = 4.0            # R_i: inner cylinder (at rest) [d]
    r_split: float = 12.0           # R_s: the bottom turns for r > R_s [d]
    r_outer: float = 16.0           # R_o: outer cylinder (turning at Ω) [d]
    height: float = 4.8             # H: the filling height asked (target) [d]; the measured one is in cell.toml
    omega: float = 0.005            # Ω of the outer cylinder and the bottom r > R_s about +z [√(g/d)]
    polydispersity: float = 0.2     # w: diameters uniform in [d(1 − w), d(1 + w)]
    restitution: float = 0.7        # r of the linear normal law (two mean spheres)
    contact_time: float = 0.05      # t_c of two mean spheres [√(d/g)] (k_n, γ_n the same for every pair)
    friction: float = 0.5           # μ_p (sliding; grains, glued spheres and cylinders alike)
    dt_per_tc: int = 20             # dt = t_c / dt_per_tc
    gravity: float = 1.0            # g along −z [d/T²]
    seed: int = 1
    wedge: float = 360.0            # Φ [degrees]: 360 the full circle; else 360/k (k = 3 … 360), one thread only

    def __post_init__(self):
        checks = [("r_inner", self.r_inner, 1.0, 1e3), ("height", self.height, 1.0, 1e3),
                  ("omega", self.omega, -10.0, 10.0), ("polydispersity", self.polydispersity, 0.0, 0.5),
                  ("restitution", self.restitution, 0.05, 1.0), ("contact_time", self.contact_time, 1e-4, 0.5),
                  ("friction", self.friction, 0.0, 10.0), ("dt_per_tc", self.dt_per_tc, 10, 1000),
                  ("gravity", self.gravity, 1e-6, 100.0), ("seed", self.seed, 0, 2 ** 63 - 1)]
        for name, v, lo, hi in checks:
            if not (_num(v) and lo <= v <= hi):
                raise ValueError(f"SplitBottomSetup.{name} = {v!r}: allowed {lo:g} ≤ {name} ≤ {hi:g}")
        for name in ("dt_per_tc", "seed"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"SplitBottomSetup.{name} = {getattr(self, name)!r}: allowed an integer")
        lo = self.r_inner + 2.0
        if not (_num(self.r_split) and lo <= self.r_split <= 1e3 - 2.0):
            raise ValueError(f"SplitBottomSetup.r_split = {self.r_split!r}: allowed r_inner + 2 = {lo:g} ≤ r_split "
                             f"≤ 998 (mean diameters)")
        lo = self.r_split + 2.0
        if not (_num(self.r_outer) and lo <= self.r_outer <= 1e3):
            raise ValueError(f"SplitBottomSetup.r_outer = {self.r_outer!r}: allowed r_split + 2 = {lo:g} ≤ r_outer "
                             f"≤ 1000 (mean diameters)")
        if self.omega == 0:
            raise ValueError(f"SplitBottomSetup.omega = {self.omega!r}: allowed Ω ≠ 0 (−10 ≤ Ω ≤ 10) [√(g/d)]")
        # one (k, γ) for all pairs: the smallest pair (two spheres of d(1 − w)) is the most damped;
        # the engine allows η dt ≤ 0.05 (the restitution of damped contacts within 1 %)
        eta_max = -math.log(self.restitution) / self.contact_time / (1.0 - self.polydispersity) ** 3 \
            * (1.0 + self.polydispersity ** 2)
        if eta_max * self.dt > 0.05:
            raise ValueError(f"SplitBottomSetup.restitution = {self.restitution!r}, dt_per_tc = {self.dt_per_tc!r}: "
                             f"the smallest pair's damping η dt = {eta_max * self.dt:.3g}; allowed η dt ≤ 0.05 "
                             f"(a larger restitution or dt_per_tc)")
        k0, k1 = WEDGE_DIVISORS
        k = 360.0 / self.wedge if _num(self.wedge) and self.wedge > 0 else math.nan
        if not (self.wedge == 360.0 or (math.isfinite(k) and abs(k - round(k)) <= 1e-9 * k and k0 <= round(k) <= k1)):
            raise ValueError(f"SplitBottomSetup.wedge = {self.wedge!r}: allowed 360 (the full circle) or 360/k "
                             f"degrees for an integer k = {k0} … {k1} (120, 90, 72, 60, 45, … 1)")
        if not self.full_circle:
            rmin = wedge_min_radius(self.wedge, 1.0 + self.polydispersity, SKIN)
            if self.r_inner < rmin:
                raise ValueError(f"SplitBottomSetup.r_inner = {self.r_inner!r} with wedge = {self.wedge!r}: allowed "
                                 f"r_inner ≥ the wedge's r_min = 2 (d_max + skin)/sin(Φ/2) = {rmin:.4g} "
                                 f"(d_max = {1.0 + self.polydispersity:g}, skin = {SKIN:g}; a larger r_inner or wedge)")
        if self.height > 4.0 * self.r_outer:
            raise ValueError(f"SplitBottomSetup.height = {self.height!r}: allowed 1 ≤ height ≤ 4 r_outer = "
                             f"{4 * self.r_outer:g}")

    # ------------------------------------------------------------------ derived numbers
    @property
    def full_circle(self) -> bool:
        return self.wedge == 360.0

    @property
    def angle(self) -> float:
        """Φ [rad] (2π for the full circle)."""
        return 2 * math.pi if self.full_circle else math.radians(self.wedge)

    @property
    def full_cell_factor(self) -> float:
        """2π/Φ: the full cell's share of an extensive quantity (torque, CG densities) of the wedge."""
        return 1.0 if self.full_circle else 360.0 / self.wedge

    @property
    def dt(self) -> float:
        return self.contact_time / self.dt_per_tc

    @property
    def mass(self) -> float:
        """Mass of a sphere of the mean volume, ρ_p π ⟨d³⟩/6 with ⟨d³⟩ = 1 + w² [ρ_p d³]."""
        return RHO_P * math.pi * (1.0 + self.polydispersity ** 2) / 6.0

    def normal_stiffness(self) -> float:
        """k_n of two mean spheres (m_eff = m/2) for the (r, t_c) law."""
        eta = -math.log(self.restitution) / self.contact_time
        return 0.5 * self.mass * (math.pi ** 2 / self.contact_time ** 2 + eta ** 2)

    def fill_count(self) -> int:
        """The number of free spheres that fill the annulus to ``height`` at φ_fill = 0.59."""
        vol = PHI_FILL * math.pi * (self.r_outer ** 2 - self.r_inner ** 2) * self.height
        if not self.full_circle:
            vol /= self.full_cell_factor
        return max(1, int(round(vol / self.mass * RHO_P)))


# ------------------------------------------------------------------------------------------------
# particles
# ------------------------------------------------------------------------------------------------
def bottom_particles(s: SplitBottomSetup):
    """(x (M, 3), rotor (M,) bool) of the glued bottom: concentric rings of touching spheres of
    diameter d, K + 1 rings evenly spaced (Δ ≤ d) from r = R_i + 0.51 to R_o − 0.51 (clear of the
    cylinders by BOTTOM_GAP), n_k = ⌈2π r_k⌉ spheres each (spacing ≤ d), every ring at a random
    phase; centres at z = −1/2. The holes are at most those of a square lattice of touching
    spheres (a sphere of diameter 0.41 d fits): no grain falls through. ``rotor``: r_k > R_s (these
    turn at Ω)."""
    rng = np.random.default_rng(np.random.SeedSequence([s.seed, 1]))
    lo, hi = s.r_inner + 0.5 + BOTTOM_GAP, s.r_outer - 0.5 - BOTTOM_GAP
    K = int(math.ceil((hi - lo) - 1e-9))
    xs, rot = [], []
    for k in range(K + 1):
        rk = lo + (hi - lo) * k / K if K else lo
        n = int(math.ceil(s.angle * rk))             # the wedge: n_k spheres over Φ, periodic across the planes
        phi = s.angle * (np.arange(n) + rng.uniform()) / n
        xs.append(np.c_[rk * np.cos(phi), rk * np.sin(phi), np.full(n, -0.5)])
        rot.append(np.full(n, rk > s.r_split))
    return np.vstack(xs), np.concatenate(rot)


def fill_particles(s: SplitBottomSetup):
    """(x (N, 3), diameters (N,)) of the free spheres before settling: N = fill_count(), on a
    simple cubic lattice of spacing 1.05 d_max in R_i + a_max + 0.05 ≤ r ≤ R_o − a_max − 0.05 from
    z = a_max + 0.05 up (no overlap with each other, the bottom or the cylinders), the sites filled
    bottom layer first, in random order within a layer, each centre jittered by ≤ 0.02 d."""
    rng = np.random.default_rng(np.random.SeedSequence([s.seed, 2]))
    n = s.fill_count()
    w = s.polydispersity
    dia = 1.0 + w * rng.uniform(-1.0, 1.0, n)
    amax = 0.5 * (1.0 + w)
    h = 1.05 * 2 * amax
    lo, hi = s.r_inner + amax + 0.05, s.r_outer - amax - 0.05
    m = int(math.ceil(hi / h))
    g = np.arange(-m, m + 1) * h
    X, Y = np.meshgrid(g, g, indexing="ij")
    r = np.hypot(X, Y)
    ok = (r >= lo) & (r <= hi)
    if not s.full_circle:         # in 0 ≤ φ < Φ, h/2 from both planes: the images through them ≥ h apart
        phi = np.arctan2(Y, X)
        ok &= (phi >= 0.0) & (phi < s.angle) & (r * np.sin(phi) >= 0.5 * h) & (r * np.sin(s.angle - phi) >= 0.5 * h)
    layer = np.c_[X[ok], Y[ok]]
    per = len(layer)
    if per == 0:
        raise ValueError(f"SplitBottomSetup: the annulus r_inner = {s.r_inner:g} .. r_outer = {s.r_outer:g} holds "
                         f"no lattice site of spacing {h:.3g}")
    nl = int(math.ceil(n / per))
    pts = []
    for k in range(nl):
        z = amax + 0.05 + k * h
        sel = layer[rng.permutation(per)]
        pts.append(np.c_[sel, np.full(per, z)])
    x = np.vstack(pts)[:n] + rng.uniform(-0.02, 0.02, (n, 3))
    return x, dia


def _write_particles(path, x, dia, species, v=None, w=None) -> None:
    from dem.io import atomic_write_text
    names = ("grain", "stator", "rotor")
    cols = "id,x,y,z,diameter,species" + (",vx,vy,vz,wx,wy,wz" if v is not None else "")
    rows = [cols]
    for k in range(len(x)):
        row = f"{k + 1},{float(x[k, 0])!r},{float(x[k, 1])!r},{float(x[k, 2])!r},{float(dia[k])!r},{names[species[k]]}"
        if v is not None:
            row += "," + ",".join(repr(float(q)) for q in (*v[k], *w[k]))
        rows.append(row)
    atomic_write_text(Path(path), "\n".join(rows) + "\n")


def split_scene(s: SplitBottomSetup, particles_csv: str, duration: float, drive: bool, z_top: float,
                snapshots_every: int = 0, series_every: Optional[int] = None) -> dict:
    """The scene dict (docs/scenes.md keys only): species grain, stator (glued, at rest), rotor
    (glued, turning at Ω about z through the origin when ``drive``); walls: the inner cylinder
    (at rest, grains outside) and the outer one (grains inside, turning at Ω when ``drive``)."""
    kn = s.normal_stiffness()
    eta = -math.log(s.restitution) / s.contact_time
    gn = 2 * (0.5 * s.mass) * eta
    # one (k, γ) for every pair (MercuryDPM's setCollisionTimeAndRestitutionCoefficient with the mean
    # mass): (r, t_c) hold for two mean spheres; a small pair is not softer than a large one
    law = {"normal": {"law": "linear", "stiffness": kn, "damping": gn},
           "tangential": {"stiffness": 2.0 / 7.0 * kn, "damping": 2.0 / 7.0 * gn, "friction": s.friction}}
    W = s.omega if drive else 0.0
    L = s.r_outer + 2.0
    rotor = {"angular_velocity": [0.0, 0.0, W], "rotation_center": [0.0, 0.0, 0.0]} if drive else True
    outer = {"kind": "cylinder", "species": "wall", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
             "radius": float(s.r_outer), "side": "inside"}
    if drive:
        outer["angular_velocity"] = [0.0, 0.0, W]
    inter = [dict(species=["grain", b], **law) for b in ("grain", "stator", "rotor", "wall")]
    # the glued spheres may touch the cylinders (they are not moved by it); the pair must be declared
    inter += [dict(species=[b, "wall"], **law) for b in ("stator", "rotor")]
    domain = {"lower": [-L, -L, -1.5], "upper": [L, L, float(z_top)], "periodic": [False, False, False],
              "gravity": [0.0, 0.0, -s.gravity]}
    if not s.full_circle:
        domain["wedge"] = {"angle": float(s.wedge)}
    return {
        "scene": {"name": f"split-bottom-Ri{s.r_inner:g}-Rs{s.r_split:g}-Ro{s.r_outer:g}-H{s.height:g}",
                  "dimension": 3, "engine": "soft", "seed": s.seed},
        "domain": domain,
        "species": [{"name": "grain", "density": RHO_P}, {"name": "stator", "density": RHO_P, "fixed": True},
                    {"name": "rotor", "density": RHO_P, "fixed": rotor}, {"name": "wall", "density": RHO_P}],
        "particles": {"file": str(particles_csv)},
        "walls": [{"kind": "cylinder", "species": "wall", "point": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                   "radius": float(s.r_inner), "side": "outside"}, outer],
        "interactions": inter,
        "run": {"dt": s.dt, "steps": int(math.ceil(duration / s.dt)), "skin": SKIN},
        "output": {"series_every": int(series_every or max(1, int(round(1.0 / s.dt)))),
                   "snapshots_every": int(snapshots_every), "checkpoint_every": 0},
    }


# ------------------------------------------------------------------------------------------------
# measurements of one state
# ------------------------------------------------------------------------------------------------
def surface_height(z, radius, s: SplitBottomSetup, dz: float = 0.05):
    """(H, φ_bulk): the surface height of free spheres at heights ``z`` with radii ``radius``.

    The volume fraction ν(z) of the annulus in slices of ``dz`` (each sphere's exact volume in each
    slice); φ_bulk its mean over 1 ≤ z ≤ max(1.5, H₀ − 1.5) with H₀ = V_spheres/(0.6 A); H the top of
    the highest slice with ν ≥ φ_bulk/2 (the half-density surface)."""
    z, a = np.asarray(z, float), np.asarray(radius, float)
    area = math.pi * (s.r_outer ** 2 - s.r_inner ** 2)
    if not s.full_circle:
        area /= s.full_cell_factor                     # the wedge's share of the annulus
    top = float(np.max(z + a)) if len(z) else 0.0
    edges = np.arange(0.0, top + dz, dz)

    def cum(zz):                                       # sphere volume below height zz
        u = np.clip(zz[None, :] - (z - a)[:, None], 0.0, 2 * a[:, None])
        return math.pi * u ** 2 * (3 * a[:, None] - u) / 3.0

    C = np.zeros(len(edges))
    for k in range(0, len(z), 2000):                   # in blocks: (N, slices) arrays stay small
        sl = slice(k, k + 2000)
        zz, aa = z[sl], a[sl]
        u = np.clip(edges[None, :] - (zz - aa)[:, None], 0.0, 2 * aa[:, None])
        C += (math.pi * u ** 2 * (3 * aa[:, None] - u) / 3.0).sum(0)
    nu = np.diff(C) / (area * dz)
    vol = float(np.sum(4.0 / 3.0 * math.pi * a ** 3))
    H0 = vol / (0.6 * area)
    mid = 0.5 * (edges[1:] + edges[:-1])
    m = (mid >= 1.0) & (mid <= max(1.5, H0 - 1.5))
    phi = float(np.mean(nu[m])) if m.any() else float(np.max(nu, initial=0.0))
    above = np.flatnonzero(nu >= 0.5 * phi)
    H = float(edges[above[-1] + 1]) if len(above) else 0.0
    return H, phi


def _contacts(sim):
    """The contacts of the current state touching a free sphere, split: (free pairs (ij, force,
    branch); wall-like contacts (i free, force on i, contact point c, what: STATOR, ROTOR for a
    glued sphere, 10 + w for wall w))."""
    (ij, f, b, kind), free, (i_free, j_fix, fr, cp) = fixed_contacts(sim, 3, GRAIN)
    p = sim.state
    what = p.species[j_fix].astype(np.int64)
    wall = (kind > 0) & (p.species[ij[:, 0]] == GRAIN)
    iw = ij[wall, 0]
    cw = p.x[iw, :3] - b[wall]
    return free, (np.r_[i_free, iw], np.r_[fr, f[wall]], np.r_[cp, cw], np.r_[what, 10 + (kind[wall] - 1)])


def drive_torque(sim, parts: str = "driven") -> float:
    """M_z = Σ (c × f)_z over the contacts of free spheres with the driven parts (``parts =
    "driven"``: the outer cylinder and the turning bottom spheres), or with the parts at rest
    (``"rest"``: the inner cylinder and the resting bottom spheres), or with one of them
    (``"rotor"``, ``"outer"``, ``"stator"``, ``"inner"``): the torque about z those parts exert on
    the grains (f the force on the free sphere, c the contact point). The drive's is > 0 for Ω > 0
    in steady shear; in steady state the two balance, M_driven + M_rest = 0 on average (gravity
    has no torque about z)."""
    _, (i, f, c, what) = _contacts(sim)
    sel = {"driven": (ROTOR, 10 + OUTER_WALL), "rest": (STATOR, 10 + INNER_WALL), "rotor": (ROTOR,),
           "outer": (10 + OUTER_WALL,), "stator": (STATOR,), "inner": (10 + INNER_WALL,)}
    if parts not in sel:
        raise ValueError(f"drive_torque: parts = {parts!r}; allowed {', '.join(sel)}")
    m = np.isin(what, sel[parts])
    return float(np.sum(c[m, 0] * f[m, 1] - c[m, 1] * f[m, 0]))


def kinetic_energy(sim) -> float:
    """E_trans + E_rot of the free spheres [ρ_p d⁵/T²]."""
    p = sim.state
    g = p.species == GRAIN
    return float(0.5 * np.sum(p.mass[g] * (p.v[g] ** 2).sum(1))
                 + 0.2 * np.sum(p.mass[g] * p.radius[g] ** 2 * (p.omega[g] ** 2).sum(1)))


def split_frame(sim):
    """A CG frame of the free spheres: their pair contacts, and their contacts with the glued
    spheres and the cylinders as wall contacts (branch x_i − contact point), so that the stress
    holds down to the walls (Weinhart et al., Granular Matter 14 (2012) 289)."""
    p = sim.state
    g = np.flatnonzero(p.species == GRAIN)
    idx = -np.ones(p.x.shape[0], np.int64)
    idx[g] = np.arange(len(g))
    (ij, f, b), (i, fw, cw, what) = _contacts(sim)
    cont = dict(ij=np.r_[idx[ij].reshape(-1, 2), np.c_[idx[i], idx[i]]], force=np.r_[f, fw],
                branch=np.r_[b, p.x[i, :3] - cw], kind=np.r_[np.zeros(len(ij), np.int64), 1 + what])
    sc = sim.scene
    return frame_from_arrays(p.x[g], sc.lower, sc.upper, [False, False, False], radius=p.radius[g],
                             mass=p.mass[g], v=p.v[g], omega=p.omega[g], contacts=cont, dimension=3,
                             time=sim.time, has_walls=True)


def rigid_motion_error(sim, x0: np.ndarray, omega: float, t0: float = 0.0, wedge: float = 360.0) -> float:
    """max |x − x_rigid| [d] of the glued spheres: the stator at x0, the rotor at R(Ω (t − t0)) x0
    about z through the origin (``x0[id − 1]``: the position of particle ``id`` at time ``t0``; the
    engine's arrays are matched by id, so spatial sorts do not matter)."""
    p = sim.state
    sp = p.species
    th = omega * (sim.time - t0)
    c, s_ = math.cos(th), math.sin(th)
    x0 = np.asarray(x0, float)[np.asarray(p.ids) - 1]
    want = x0.copy()
    rot = sp == ROTOR
    want[rot, 0] = c * x0[rot, 0] - s_ * x0[rot, 1]
    want[rot, 1] = s_ * x0[rot, 0] + c * x0[rot, 1]
    if wedge != 360.0:            # a rotor sphere that turned through φ = Φ re-entered at φ = 0: R(−kΦ)
        ph = math.radians(wedge)
        d = np.arctan2(p.x[:, 1], p.x[:, 0]) - np.arctan2(want[:, 1], want[:, 0])
        k = np.round(d / ph)
        ck, sk = np.cos(k * ph), np.sin(k * ph)
        wx, wy = want[:, 0].copy(), want[:, 1].copy()
        want[:, 0], want[:, 1] = ck * wx - sk * wy, sk * wx + ck * wy
    fixed = sp != GRAIN
    return float(np.max(np.abs(p.x[fixed, :3] - want[fixed]))) if fixed.any() else 0.0


# ------------------------------------------------------------------------------------------------
# coarse-graining and fits
# ------------------------------------------------------------------------------------------------
@dataclass
class SplitFields:
    """The time-averaged CG fields on the (r, z) grid, flattened r fastest (FIELD_COLUMNS + extras)."""
    columns: dict
    nr: int
    nz: int
    width: float

    def grid(self, name: str) -> np.ndarray:
        """(nz, nr) array of a column."""
        return np.asarray(self.columns[name]).reshape(self.nz, self.nr)


def cg_fields(s: SplitBottomSetup, frames, width: float, H: float, wedge_correction: bool = True) -> SplitFields:
    """Gaussian CG of std ``width`` on the cylindrical grid r ∈ [R_i, R_o], z ∈ [0, H] (spacing
    ≤ width/2, ends included), time-averaged over ``frames``; the columns of fields.csv
    (docs/splitbottom.md: definitions). On a wedge the CG's angle average divides by 2πr, the
    particles fill Φ r: the EXTENSIVE_CG_FIELDS are multiplied by 2π/Φ (``wedge_correction =
    False``: not, the null of the slow test)."""
    nr = int(math.ceil((s.r_outer - s.r_inner) / (0.5 * width))) + 1
    nz = max(2, int(math.ceil(H / (0.5 * width))) + 1)
    res = coarse_grain(frames, ["volume_fraction", "density", "velocity", "stress", "velocity_gradient",
                                "eigen_rotation", "fabric"], kernel="gaussian", width=width,
                       grid=f"r={float(s.r_inner)!r}:{float(s.r_outer)!r}:{nr},z=0.0:{float(H)!r}:{nz}")
    if not s.full_circle and wedge_correction:
        for name in EXTENSIVE_CG_FIELDS:
            res.fields[name] = res.fields[name] * s.full_cell_factor
    return SplitFields(columns=fields_from_cg(s, res), nr=nr, nz=nz, width=width)


def fields_from_cg(s: SplitBottomSetup, res) -> dict:
    """The fields.csv columns from a cylindrical (r, z) CGResult, flattened r fastest."""
    r1, z1 = res.coords["r"], res.coords["z"]
    if tuple(res.grid.names) != ("r", "z"):
        raise ValueError(f"fields_from_cg: a cylindrical (r, z) grid needed, got axes {tuple(res.grid.names)}")
    F = res.fields
    nr, nz = len(r1), len(z1)

    def flat(a):                                      # (nr, nz, ...) -> (nz * nr, ...), r fastest
        a = np.asarray(a)
        return np.swapaxes(a, 0, 1).reshape(nr * nz, *a.shape[2:])
    R, Z = np.meshgrid(r1, z1)                        # (nz, nr): r fastest
    r, z = R.ravel(), Z.ravel()
    nu = flat(F["volume_fraction"])
    V = flat(F["velocity"])
    sig = flat(F["stress"])
    L = flat(F["velocity_gradient"])
    sym = 0.5 * (sig + np.swapaxes(sig, 1, 2))
    p = np.trace(sym, axis1=1, axis2=2) / 3.0
    dev = sym - p[:, None, None] * np.eye(3)[None]
    tau = np.sqrt(0.5 * np.einsum("kab,kab->k", dev, dev))
    fab = flat(F["fabric"])
    ftr = np.trace(fab, axis1=1, axis2=2)
    fdev = fab - (ftr / 3.0)[:, None, None] * np.eye(3)[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        sr = L[:, 1, 0] + L[:, 0, 1]                  # r ∂_r(v_φ/r) = ∂_r v_φ − v_φ/r
        sz = L[:, 1, 2]                               # ∂_z v_φ
        gd = np.sqrt(sr ** 2 + sz ** 2)
        cols = {"r": r, "z": z, "omega_over_Omega": V[:, 1] / r / s.omega, "nu": nu, "p": p, "tau": tau,
                "mu": tau / p, "shear_rate": gd, "I": gd * 1.0 / np.sqrt(p / RHO_P),
                "v_r": V[:, 0], "v_phi": V[:, 1], "v_z": V[:, 2],
                "sigma_rphi": 0.5 * (sig[:, 0, 1] + sig[:, 1, 0]), "sigma_zphi": 0.5 * (sig[:, 2, 1] + sig[:, 1, 2]),
                "shear_rate_r": sr, "shear_rate_z": sz, "spin_z": flat(F["eigen_rotation"])[:, 2],
                "fabric_trace": ftr, "fabric_dev": np.sqrt(0.5 * np.einsum("kab,kab->k", fdev, fdev))}
    cols["tau_phi"] = np.sqrt(cols["sigma_rphi"] ** 2 + cols["sigma_zphi"] ** 2)
    # the eigen-rotation: the grains' mean spin less half the vorticity, w = ½ curl v (L_ab = ∂_b v_a,
    # physical (r, φ, z) components), along w: ω* = (ω − w)·w/|w|
    spin = flat(F["eigen_rotation"])
    w = 0.5 * np.stack([L[:, 2, 1] - L[:, 1, 2], L[:, 0, 2] - L[:, 2, 0], L[:, 1, 0] - L[:, 0, 1]], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cols["eigen_rotation"] = np.einsum("ka,ka->k", spin - w, w) / np.linalg.norm(w, axis=1)
    cols.update(spin_r=spin[:, 0], half_vorticity_r=w[:, 0], half_vorticity_z=w[:, 2])
    # the alignment: major directions of σ, of the fabric and of −D (D = sym L) in the local shear
    # plane spanned by the gradient direction n = s/|s| (in r, z) and the flow direction e_φ,
    # measured from n towards e_φ: ½ atan2(2 T_nφ, T_nn − T_φφ) [degrees]
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.stack([sr / gd, np.zeros_like(gd), sz / gd], axis=1)
    D = 0.5 * (L + np.swapaxes(L, 1, 2))
    for name, T in (("angle_stress", sym), ("angle_fabric", 0.5 * (fab + np.swapaxes(fab, 1, 2))),
                    ("angle_strain", -D)):
        cols[name] = shear_plane_angle(T, n)
    return {k: cols[k] for k in FIELD_COLUMNS + EXTRA_COLUMNS}


def shear_plane_angle(T: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Direction of the larger eigenvalue of the symmetric tensors T (k, 3, 3) (physical (r, φ, z)
    components) restricted to the plane spanned by the unit vectors n (k, 3) (with n_φ = 0) and e_φ,
    measured from n towards e_φ in degrees, in (−90, 90] (coupling.ringcell.major_angle in that
    plane). NaN where n is."""
    ephi = np.array([0.0, 1.0, 0.0])
    T_nn = np.einsum("ka,kab,kb->k", n, T, n)
    T_np = np.einsum("ka,kab,b->k", n, T, ephi)
    return major_angle(T_nn, T[:, 1, 1], T_np)


def layer_profile(fields: SplitFields, z_lo: float, z_hi: float):
    """(r, ω/Ω) of the layer z_lo ≤ z ≤ z_hi: ⟨v_φ⟩/(r Ω) with ⟨v_φ⟩ the ν-weighted mean over the
    layer's grid rows (NaN rows skipped)."""
    z = fields.grid("z")[:, 0]
    rows = (z >= z_lo - 1e-9) & (z <= z_hi + 1e-9)
    if not rows.any():                                 # a layer thinner than the grid: the nearest row
        rows = np.zeros(len(z), bool)
        rows[int(np.argmin(np.abs(z - 0.5 * (z_lo + z_hi))))] = True
    nu = fields.grid("nu")[rows]
    w = fields.grid("omega_over_Omega")[rows]
    ok = np.isfinite(w) & np.isfinite(nu) & (nu > 0)
    num = np.where(ok, nu * w, 0.0).sum(0)
    den = np.where(ok, nu, 0.0).sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return fields.grid("r")[0], num / den


def erf_fit(r, w, margin: float = 0.0):
    """(R_c, W, rms) of continuum.rheology.laws.fit_erf on the finite samples with r in
    [r_min + margin, r_max − margin]."""
    from continuum.rheology.laws import fit_erf
    r, w = np.asarray(r, float), np.asarray(w, float)
    m = np.isfinite(w) & (r >= r.min() + margin) & (r <= r.max() - margin)
    if m.sum() < 4:
        return math.nan, math.nan, math.nan
    return fit_erf(r[m], w[m])


def band_fits(s: SplitBottomSetup, fields: SplitFields, H: float, margin: Optional[float] = None) -> dict:
    """The erf fits: ``surface`` (the layer H − SURFACE_DEPTH ≤ z ≤ H, :func:`layer_profile`) and
    ``layers`` (depth layers of 1 d from z = 0.5 d up to H − 0.5 d, each fitted on its own
    profile), the samples within ``margin`` (default: the CG width) of the cylinders left out (the
    kernel reaches past the walls there)."""
    margin = fields.width if margin is None else margin
    r, w = layer_profile(fields, H - SURFACE_DEPTH, H)
    Rc, W, rms = erf_fit(r, w, margin)
    out = {"surface": dict(z_from=H - SURFACE_DEPTH, z_to=H, R_c=Rc, W=W, fit_rms=rms, r=r, omega_over_Omega=w),
           "layers": []}
    z = 0.5
    while z + 1.0 <= H - 0.5 + 1e-9:
        rl, wl = layer_profile(fields, z, z + 1.0)
        Rc, W, rms = erf_fit(rl, wl, margin)
        out["layers"].append(dict(z=z + 0.5, R_c=Rc, W=W, fit_rms=rms))
        z += 1.0
    return out


def erf_check(s: SplitBottomSetup, r, w, rms_max: float = 0.06, margin: float = 1.0):
    """(ok, (R_c, W, rms)): whether ``w`` = ω/Ω(r) is a shear band of the split-bottom kind: its
    erf fit has R_i < R_c < R_s + 2 d (Fenistein et al.: the band moves inward from R_s as H grows),
    0.3 d < W < (R_o − R_i)/2 (a band, not a step and not a near-linear ramp) and rms ≤ ``rms_max``."""
    Rc, W, rms = erf_fit(r, w, margin)
    ok = (math.isfinite(Rc) and s.r_inner < Rc < s.r_split + 2.0 and 0.3 < W < 0.5 * (s.r_outer - s.r_inner)
          and rms <= rms_max)
    return bool(ok), (Rc, W, rms)


# ------------------------------------------------------------------------------------------------
# the run
# ------------------------------------------------------------------------------------------------
@dataclass
class SplitResult:
    """What :func:`run_split_bottom` measured (the files hold the same)."""
    setup: SplitBottomSetup
    fields: SplitFields
    fits: dict
    cell: dict                  # the keys of cell.toml
    series: dict                # t, torque, E over the drive (t = 0: the drive starts)
    steady: bool
    rigid_error: float          # max |x − x_rigid| of the glued spheres at the end [d]
    files: dict = field(default_factory=dict)
    frames: list = field(default_factory=list)   # the sampled CG frames (run_split_bottom(keep_frames=True))


def _check_run_args(t_max, window, tolerance, t_sample, sample_interval, width, threads):
    for name, v in (("t_max", t_max), ("window", window), ("tolerance", tolerance), ("t_sample", t_sample),
                    ("sample_interval", sample_interval), ("width", width)):
        if not (_num(v) and v > 0):
            raise ValueError(f"run_split_bottom: {name} = {v!r}: allowed {name} > 0 (a finite number)")
    if sample_interval > min(window, t_sample):
        raise ValueError(f"run_split_bottom: sample_interval = {sample_interval!r}: allowed ≤ window = {window!r} "
                         f"and ≤ t_sample = {t_sample!r}")
    if 2 * window > t_max:
        raise ValueError(f"run_split_bottom: window = {window!r}: allowed ≤ t_max/2 = {t_max / 2:g} (two windows "
                         f"must fit)")
    if not (0.25 <= width <= 4.0):
        raise ValueError(f"run_split_bottom: width = {width!r}: allowed 0.25 ≤ width ≤ 4 (mean diameters)")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"run_split_bottom: threads = {threads!r}: allowed an integer ≥ 1")


def run_split_bottom(setup: SplitBottomSetup, workdir, *, t_max: float = 600.0, window: float = 50.0,
                     tolerance: float = 0.05, t_sample: float = 100.0, sample_interval: float = 2.0,
                     width: float = 1.0, threads: int = 1,
                     progress: Optional[Callable[[str], None]] = stderr_progress,
                     snapshots: int = 10, keep_frames: bool = False) -> SplitResult:
    """Fill, settle, drive to steady state, sample and coarse-grain one split-bottom cell; write
    ``fields.csv``, ``cell.toml``, ``surface.csv``, ``fit.toml``, ``omega_field.png`` and the run
    folder ``run/`` (scene.toml, series.csv, VTU/PVD snapshots — ``snapshots`` of them over the
    drive and sampling — and checkpoint.h5) into ``workdir``. Times in √(d/g); t_max is the
    longest drive before sampling. ``progress(msg)``: a line per window (t, torque, E); None: quiet.
    The steps and the criterion: module docstring and docs/splitbottom.md. On a wedge
    (``setup.wedge`` < 360) the torques are the full cell's (× 2π/Φ), the counts the wedge's.
    ``keep_frames``: the sampled CG frames on ``SplitResult.frames``."""
    s = setup
    if not isinstance(s, SplitBottomSetup):
        raise ValueError(f"run_split_bottom: setup = {s!r}: allowed a SplitBottomSetup")
    _check_run_args(t_max, window, tolerance, t_sample, sample_interval, width, threads)
    if not s.full_circle and threads > 1:
        raise ValueError(f"run_split_bottom: threads = {threads!r} with SplitBottomSetup.wedge = {s.wedge!r}: "
                         f"allowed threads = 1 (the DEM's wedge runs on one thread only)")
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    say = progress if progress is not None else (lambda msg: None)
    t0 = time.perf_counter()

    # 1. the bottom and the fill -------------------------------------------------------------
    xb, rot = bottom_particles(s)
    xf, dia = fill_particles(s)
    nf, nb = len(xf), len(xb)
    x = np.vstack([xf, xb])
    dd = np.r_[dia, np.ones(nb)]
    spc = np.r_[np.full(nf, GRAIN), np.where(rot, ROTOR, STATOR)]
    z_top = float(xf[:, 2].max()) + 3.0
    _write_particles(work / "fill.csv", x, dd, spc)

    # 2. settling, the drive off ---------------------------------------------------------------
    sc = scene_from_dict(split_scene(s, "fill.csv", SETTLE_MAX, drive=False, z_top=z_top), base_dir=work)
    sim = Simulation(sc, threads=threads)
    free = sim.state.species == GRAIN
    e_stop = SETTLE_E * nf * s.mass * s.gravity
    t_fall = math.sqrt(2.0 * max(z_top, 1.0) / s.gravity)
    chunk = max(1, int(round(1.0 / s.dt)))
    steps_settle = 0
    while sim.time < SETTLE_MAX - 1e-9:
        sim.advance(chunk)
        steps_settle += chunk
        if sim.time > t_fall and kinetic_energy(sim) < e_stop:
            break
    settled = kinetic_energy(sim) < e_stop
    p = sim.state
    if np.any(p.x[free, 2] < -0.5):
        raise RuntimeError(f"split-bottom: {int(np.sum(p.x[free, 2] < -0.5))} spheres fell through the glued "
                           f"bottom while settling (a hole in the bottom: a bug)")
    H_settled, phi_settled = surface_height(p.x[free, 2], p.radius[free], s)
    say(f"split-bottom: {nf} free + {nb} glued spheres settled in t = {sim.time:.1f} ({'E_kin below' if settled else 'NOT below'} "
        f"{SETTLE_E:g} m g d per sphere): surface at H = {H_settled:.2f} d (asked {s.height:g}), "
        f"φ = {phi_settled:.3f} ({time.perf_counter() - t0:.0f} s)")
    order = np.argsort(np.asarray(sim.state.ids))          # the file's order (the engine sorts)
    xs, vs, ws = p.x[order].copy(), p.v[order].copy(), p.omega[order].copy()
    xs[nf:], vs[nf:], ws[nf:] = x[nf:], 0.0, 0.0              # the glued spheres exactly where they were
    z_top = max(z_top, float(xs[:nf, 2].max()) + 3.0)

    # 3. the drive ------------------------------------------------------------------------------
    every = max(1, int(round(sample_interval / s.dt)))
    total = t_max + t_sample
    snap = max(every, int(math.ceil(total / s.dt / max(1, snapshots) / every)) * every) if snapshots else 0
    # The drive scene starts from the fill (the scene loader accepts at most 1 % overlap at a
    # start; the settled soft spheres overlap by a few %), then takes the settled positions,
    # velocities and spins by id; the spatial sort rebuilds the neighbour list from them. The first
    # half-kick uses the fill's accelerations (gravity alone): a velocity error of at most
    # dt g/2 for one step. Contact springs restart from zero (as after any restart).
    sc = scene_from_dict(split_scene(s, "fill.csv", total, drive=True, z_top=z_top,
                                     snapshots_every=snap, series_every=every), base_dir=work)
    sim = Simulation(sc, threads=threads)
    q = sim.state
    k = np.asarray(q.ids) - 1
    q.x[:, :3], q.v[:, :3], q.omega[:, :3] = xs[k], vs[k], ws[k]
    sim.sort_spatially()
    x0 = xs                                                    # by id − 1: the drive's x(0)
    writer = RunWriter(work / "run", sim)
    writer.start()
    t_drive = time.perf_counter()                              # the step loop is compiled by now (settling)
    sim.record()
    if snap:
        writer.snapshot()
    last_flush = time.monotonic()

    def advance(n):
        nonlocal last_flush
        sim.advance(n)
        sim.record()
        if snap and sim.step_count % snap == 0:
            writer.snapshot()
        if time.monotonic() - last_flush > 5.0:
            writer.write_series()
            last_flush = time.monotonic()

    ts, Ms, Es = [], [], []
    ms = s.full_cell_factor                                   # the wedge's torques → the full cell's (2π/Φ)
    steady, t_steady = False, math.nan
    next_report = window
    nwin = max(1, int(round(window / sample_interval)))
    while sim.time < t_max - 1e-9:
        advance(every)
        ts.append(sim.time)
        Ms.append(ms * drive_torque(sim))
        Es.append(kinetic_energy(sim))
        if sim.time >= 2 * window - 1e-9 and steady_state(ts, Ms, window, tolerance) \
                and steady_state(ts, Es, window, tolerance):
            steady, t_steady = True, sim.time
            break
        if sim.time >= next_report - 1e-9:
            say(f"split-bottom: t = {sim.time:.0f} of at most {t_max:g}, torque {np.mean(Ms[-nwin:]):.4g}, "
                f"E {np.mean(Es[-nwin:]):.4g} ({time.perf_counter() - t0:.0f} s)")
            next_report += window
    say(f"split-bottom: {'steady' if steady else 'NOT steady (t_max reached)'} at t = {sim.time:.0f}; "
        f"sampling {t_sample:g} more")

    # 4. sampling and CG -------------------------------------------------------------------------
    frames, Hs, Mrest, Mrotor = [], [], [], []
    for _ in range(int(round(t_sample / sample_interval))):
        advance(every)
        ts.append(sim.time)
        Ms.append(ms * drive_torque(sim))
        Mrest.append(ms * drive_torque(sim, "rest"))
        Mrotor.append(ms * drive_torque(sim, "rotor"))
        Es.append(kinetic_energy(sim))
        frames.append(split_frame(sim))
        q = sim.state
        g = q.species == GRAIN
        Hs.append(surface_height(q.x[g, 2], q.radius[g], s))
    writer.write_series()
    writer.checkpoint()
    drive_wall = time.perf_counter() - t_drive
    rigid = rigid_motion_error(sim, x0, s.omega, wedge=s.wedge)
    wall_dem = time.perf_counter() - t0
    H = float(np.mean([h for h, _ in Hs]))
    phi = float(np.mean([f for _, f in Hs]))
    steps = steps_settle + sim.step_count
    say(f"split-bottom: {len(frames)} samples, sheared surface at H = {H:.2f} d; coarse-graining")
    flds = cg_fields(s, frames, width, H)
    fits = band_fits(s, flds, H)
    wall = time.perf_counter() - t0
    cell = dict(H=H, H_target=float(s.height), H_settled=H_settled, r_inner=float(s.r_inner),
                r_split=float(s.r_split), r_outer=float(s.r_outer), d=1.0, Omega=float(s.omega), rho_p=RHO_P,
                gravity=float(s.gravity), phi_bulk=phi, n_free=int(nf), n_fixed=int(nb), steps=int(steps),
                dt=float(s.dt), steady_time=float(t_steady), steady=bool(steady), t_sample=float(t_sample),
                samples=len(frames), cg_width=float(width), wall_seconds=float(wall),
                dem_seconds=float(wall_dem), particle_steps_per_second=float(nf * steps / wall_dem),
                drive_steps=int(sim.step_count), drive_seconds_per_step=float(drive_wall / max(1, sim.step_count)),
                torque=float(np.mean(Ms[-len(frames):])), torque_rest=float(np.mean(Mrest)),
                torque_rotor=float(np.mean(Mrotor)), rigid_error=float(rigid),
                wedge=float(s.wedge), torque_scale=float(ms),
                torque_note=("the full circle" if s.full_circle else
                             f"the wedge's torques x 2 pi/Phi = {ms:g}: the full cell's; n_free, n_fixed, steps "
                             f"and particle_steps_per_second are the simulated wedge's"),
                setup={k: v for k, v in asdict(s).items()})
    res = SplitResult(setup=s, fields=flds, fits=fits, cell=cell, steady=steady, rigid_error=rigid,
                      series={"t": np.array(ts), "torque": np.array(Ms), "E": np.array(Es)},
                      frames=frames if keep_frames else [])
    res.files = write_outputs(res, work)
    say(f"split-bottom: done in {wall:.0f} s: surface R_c = {fits['surface']['R_c']:.2f} d, "
        f"W = {fits['surface']['W']:.2f} d, rms {fits['surface']['fit_rms']:.3f}")
    return res


# ------------------------------------------------------------------------------------------------
# the files
# ------------------------------------------------------------------------------------------------
FIELDS_HEADER = (
    "# split-bottom ring cell (3D DEM), time-averaged Gaussian CG on a cylindrical (r, z) grid, angle averaged.\n"
    "# units: d = 1 (mean diameter), g = 1, rho_p = 1: lengths d, times sqrt(d/g), stresses rho_p g d.\n"
    "# omega_over_Omega = v_phi/(r Omega); nu volume fraction; p = tr(sigma)/3 (compression positive);\n"
    "# tau = sqrt(J2) = sqrt(sigma'_ij sigma'_ij / 2) of the deviatoric symmetric stress; mu = tau/p;\n"
    "# shear_rate = |s|, s = (r d_r(v_phi/r), d_z v_phi) from the CG velocity gradient; I = shear_rate d/sqrt(p/rho_p);\n"
    "# extras: v_r v_phi v_z; sigma_rphi sigma_zphi (symmetric parts); tau_phi = sqrt(sigma_rphi^2 + sigma_zphi^2);\n"
    "# shear_rate_r, shear_rate_z the two components of s; spin_z the particles' mean spin about z;\n"
    "# fabric_trace, fabric_dev = sqrt(J2) of the deviatoric fabric; spin_r the mean spin's r component;\n"
    "# half_vorticity_r, half_vorticity_z: w = curl(v)/2; eigen_rotation = (spin - w).w/|w|, the eigen-rotation along w;\n"
    "# angle_stress, angle_fabric, angle_strain: major directions of sigma, of the fabric and of -D (D = sym grad v)\n"
    "# in the shear plane (n = s/|s|, e_phi), from n towards e_phi [degrees]. One row per grid point, r fastest.\n")


def write_fields_csv(fields: SplitFields, path) -> Path:
    from dem.io import atomic_write_text
    names = FIELD_COLUMNS + EXTRA_COLUMNS
    cols = [np.asarray(fields.columns[c], float) for c in names]
    lines = [FIELDS_HEADER.rstrip("\n"), ",".join(names)]
    for k in range(len(cols[0])):
        lines.append(",".join(f"{float(c[k]):.8g}" for c in cols))
    atomic_write_text(Path(path), "\n".join(lines) + "\n")
    return Path(path)


def write_fields_xdmf(fields: SplitFields, path) -> tuple:
    """The fields.csv columns on the (r, z) grid as HDF5 + XDMF for ParaView (the (x, z) plane:
    a point at (r, 0, z)); the HDF5 attributes carry the units and the CG width."""
    from .cg import write_grid_xdmf
    R, Z = fields.grid("r"), fields.grid("z")
    geo = np.stack([R, np.zeros_like(R), Z], axis=-1)[:, :, None, :]          # (nz, nr, 1, 3)
    names = [c for c in FIELD_COLUMNS + EXTRA_COLUMNS if c not in ("r", "z")]
    return write_grid_xdmf(path, geo, {c: fields.grid(c)[:, :, None] for c in names},
                           attrs=dict(source="split-bottom ring cell (3D DEM), time-averaged Gaussian CG, angle averaged",
                                      units="d = 1, g = 1, rho_p = 1 (lengths d, times sqrt(d/g), stresses rho_p g d)",
                                      cg_width=float(fields.width), nr=int(fields.nr), nz=int(fields.nz)))


def read_fields_csv(path) -> dict:
    """The columns of a fields.csv (``#`` lines skipped) as arrays."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    names = lines[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]).reshape(-1, len(names))
    return {n: data[:, k] for k, n in enumerate(names)}


def _toml_clean(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _toml_clean(v)
        elif isinstance(v, (bool, int, str)):
            out[k] = v
        elif isinstance(v, list):
            out[k] = [_toml_clean(q) if isinstance(q, dict) else q for q in v]
        else:
            out[k] = float(v)                                  # TOML has nan and inf (steady_time = nan: never steady)
    return out


def write_outputs(res: SplitResult, work: Path) -> dict:
    """fields.csv (+ fields.h5 and fields.xdmf for ParaView), cell.toml, surface.csv, fit.toml,
    omega_field.png in ``work``."""
    import tomli_w
    from dem.io import atomic_write_text
    files = {"fields": write_fields_csv(res.fields, work / "fields.csv")}
    files["h5"], files["xdmf"] = write_fields_xdmf(res.fields, work / "fields.h5")
    atomic_write_text(work / "cell.toml", tomli_w.dumps(_toml_clean(res.cell)))
    files["cell"] = work / "cell.toml"
    sf = res.fits["surface"]
    lines = [f"# surface layer {sf['z_from']:.3f} <= z <= {sf['z_to']:.3f} d (the top {SURFACE_DEPTH:g} d under the "
             f"measured surface H): omega_over_Omega = <v_phi>_nu/(r Omega)", "r,omega_over_Omega"]
    lines += [f"{float(a):.8g},{float(b):.8g}" for a, b in zip(sf["r"], sf["omega_over_Omega"])]
    atomic_write_text(work / "surface.csv", "\n".join(lines) + "\n")
    files["surface"] = work / "surface.csv"
    fit = {"law": "omega/Omega = 1/2 + 1/2 erf((r - R_c)/W), continuum.rheology.laws.fit_erf",
           "surface": {k: sf[k] for k in ("z_from", "z_to", "R_c", "W", "fit_rms")},
           "layers": [dict(q) for q in res.fits["layers"]]}
    atomic_write_text(work / "fit.toml", tomli_w.dumps(_toml_clean(fit)))
    files["fit"] = work / "fit.toml"
    files["png"] = plot_omega(res, work / "omega_field.png")
    return files


def plot_omega(res: SplitResult, path) -> Path:
    """ω(r, z)/Ω with the surface band R_c ± W and the depth layers' R_c(z); the surface profile
    and its erf fit beside it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from continuum.rheology.laws import erf_profile
    s, F = res.setup, res.fields
    H = res.cell["H"]
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw=dict(width_ratios=[1.6, 1]))
    a = ax[0]
    pc = a.pcolormesh(F.grid("r"), F.grid("z"), F.grid("omega_over_Omega"), shading="auto", cmap="viridis",
                      vmin=0.0, vmax=1.0)
    fig.colorbar(pc, ax=a, label="ω/Ω")
    sf = res.fits["surface"]
    if math.isfinite(sf["R_c"]):
        a.axvline(sf["R_c"], color="w", ls="--", lw=1.2, label=f"surface R_c = {sf['R_c']:.2f} d")
        a.axvspan(sf["R_c"] - sf["W"], sf["R_c"] + sf["W"], ymin=0.0, ymax=1.0, color="w", alpha=0.15,
                  label=f"R_c ± W, W = {sf['W']:.2f} d")
    ly = [q for q in res.fits["layers"] if math.isfinite(q["R_c"])]
    if ly:
        a.plot([q["R_c"] for q in ly], [q["z"] for q in ly], "wo-", ms=4, label="R_c(z), depth layers")
    a.axvline(s.r_split, color="r", ls=":", label=f"R_s = {s.r_split:g} d")
    a.axhline(H, color="0.8", lw=0.8)
    a.set_xlim(s.r_inner, s.r_outer)
    a.set_xlabel("r [d]"), a.set_ylabel("z [d]"), a.legend(fontsize=7, loc="upper left")
    a.set_title(f"ω(r, z)/Ω, H = {H:.2f} d")
    a = ax[1]
    a.plot(sf["r"], sf["omega_over_Omega"], "k.", label="DEM surface layer")
    if math.isfinite(sf["R_c"]):
        rr = np.linspace(s.r_inner, s.r_outer, 200)
        a.plot(rr, erf_profile(rr, sf["R_c"], sf["W"]), "r-", label=f"erf fit, rms {sf['fit_rms']:.3f}")
    a.axvline(s.r_split, color="r", ls=":")
    a.set_xlabel("r [d]"), a.set_ylabel("ω/Ω"), a.legend(fontsize=8), a.set_title("surface profile")
    c = res.cell
    fig.suptitle(f"split-bottom cell R_i, R_s, R_o = {s.r_inner:g}, {s.r_split:g}, {s.r_outer:g} d, Ω = {s.omega:g} "
                 f"√(g/d), μ_p = {s.friction:g}; {c['n_free']} spheres, {c['samples']} samples", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ------------------------------------------------------------------------------------------------
# the sizes (docs/splitbottom.md: their measured costs)
# ------------------------------------------------------------------------------------------------
#: the quick cell: R_s = 12 d (the band resolved), three heights H/R_s = 0.2, 0.4, 0.6
#: Ω = 0.005 √(g/d): I ≈ 0.005–0.01 in the band at H = 4.8–7.2 d; the windows hold a rotor strain of
#: Ω R_s window / W ≈ 2 each
QUICK = dict(setup=dict(r_inner=4.0, r_split=12.0, r_outer=16.0, omega=0.005), heights=(2.4, 4.8, 7.2),
             run=dict(t_max=800.0, window=100.0, tolerance=0.05, t_sample=120.0, sample_interval=4.0, width=1.0))
#: the full size, the lecture's quarter cell: MercuryDPM's ShearCell3D geometry (R_i, R_s, R_o = 14.7,
#: 85, 110 mm with d ≈ 2.35 mm) in mean diameters, on a 90° wedge, filled to H = 18 d (H/R_s = 0.5):
#: about 33,000 free and 2,500 glued spheres; the quick cell's drive and sampling
FULL = dict(setup=dict(r_inner=6.0, r_split=36.0, r_outer=47.0, omega=0.005, wedge=90.0), heights=(18.0,),
            run=QUICK["run"])
#: the small cell of the cross-check (tests/test_shearcell.py): a 45° wedge (r_min = 7.32 d) with a gap
#: R_o − R_i = 18.5 d, several band widths, so that a straight line or a step cannot pass for a band;
#: H/R_s = 0.2 and 0.35: about 1,050 and 1,850 free and 260 glued spheres; the quick cell's drive
SMALL = dict(setup=dict(r_inner=7.5, r_split=20.0, r_outer=26.0, omega=0.005, wedge=45.0), heights=(4.0, 7.0),
             run=QUICK["run"])
#: the tiny cell of the slow test
TINY = dict(setup=dict(r_inner=3.0, r_split=8.0, r_outer=11.0, height=3.0, omega=0.02),
            run=dict(t_max=150.0, window=25.0, tolerance=0.05, t_sample=40.0, sample_interval=2.0, width=1.0))
#: the tiny cell with R_i = 4 d, for a 90° wedge (r_min = 3.96 d) and the full circle (the wedge slow test)
WEDGE_TINY = dict(setup=dict(r_inner=4.0, r_split=9.0, r_outer=12.0, height=3.0, omega=0.02), run=TINY["run"])


def full_setup(height: float = FULL["heights"][0], **changes) -> SplitBottomSetup:
    """The full-size quarter cell (FULL) filled to ``height`` [d]."""
    return SplitBottomSetup(**{**FULL["setup"], "height": float(height), **changes})


def quick_setup(height: float, **changes) -> SplitBottomSetup:
    """The quick cell filled to ``height`` [d] (``changes``: other SplitBottomSetup fields)."""
    return SplitBottomSetup(**{**QUICK["setup"], "height": float(height), **changes})
