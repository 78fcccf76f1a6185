"""The walled bi-axial box (2D): the element test of Luding's lecture, with plane walls.

Disks in a box of four smooth (frictionless) plane walls — with wall friction the walls would carry
part of the load in shear (Janssen's arching) and the walls' normal loads would not be the packing's
stress: left (x = 0) and bottom (z = 0) fixed; the side wall (right)
servo-controlled to a constant side stress σ_xx = p0 (its target load σ_xx times the current height,
``servo.span``); the top wall strain-controlled by the lecture's cosine,

    z(t) = z_f + (z_0 − z_f)(1 + cos ωt)/2,

compressing from z_0 to z_f = z_0 (1 − ε) at t = π/ω and back at 2π/ω (``cycles`` full periods, or
half of one for a monotonic test). Two phases, each a soft-sphere run of its own:

1. **preparation**: the disks, placed at random (volume fraction ``phi_start``), compressed
   isotropically by the top and side walls, both servo-controlled to p0, until the walls stand still
   (their speed below 1e-6 of the box size per unit time), the loads are within 1 % of their
   targets and the kinetic energy is below 1e-4 of the elastic energy;
2. **loading**: the same run goes on (contacts and their springs carry over), the top wall switched
   to its cosine from where it stands (``Simulation.set_wall_motion``), the side wall still at p0.

Output per row (every ``row_every`` steps): the stresses from the walls' loads, σ_zz = F_top/W and
σ_xx = F_side/H (compression positive), strains from the walls' displacements since the start of
loading, e_z = (H_0 − H)/H_0, e_x = (W_0 − W)/W_0; in the box's eigen-system (1 = z, 2 = x) the
curves' columns ``mode, step, eps_v, gamma, p, tau`` with ε_v = e_z + e_x, γ = e_z − e_x,
p = (σ_zz + σ_xx)/2, τ = (σ_zz − σ_xx)/2 (the conventions of :mod:`continuum.constitutive`, mode 3:
bi-axial with controlled side stress), then ``t`` (since the start of loading), ``sigma_zz, sigma_xx, H, W, phi, coordination,
E_kin, E_el, inertial``, the inertial number I = |γ̇| d/√(p/ρ) and E_kin/E_el the quasi-static check
(a warning above I = 1e-3). Units: the scene's (reduced here: d = 1 mean diameter, ρ = 4/π so a
disk of diameter 1 has mass 1; stresses per unit length in 2D).
"""
from __future__ import annotations

import csv
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem.element import free_spin, settled
from dem.io.atomic import atomic_write
from dem.scene import scene_from_dict
from dem.simulation import Simulation

log = logging.getLogger(__name__)

RHO_2D = 4.0 / math.pi           # a disk of diameter 1 has mass 1
COLUMNS = ["mode", "step", "eps_v", "gamma", "p", "tau", "t", "sigma_zz", "sigma_xx", "H", "W", "phi",
           "coordination", "E_kin", "E_el", "inertial"]
QUASI_STATIC_I = 1e-3


@dataclass(frozen=True)
class BiaxialBox:
    """A walled bi-axial test (reduced units: mean diameter 1, disk mass 1 at diameter 1)."""
    count: int = 400                 # disks
    polydispersity: float = 0.2      # diameters uniform in [1 − w, 1 + w]
    phi_start: float = 0.4           # volume fraction of the random placement (2D random sequential addition jams near 0.547)
    pressure: float = 10.0           # p0 [force/length]: the preparation's and the side wall's stress (p0 d/k ≈ 0.5 % overlap)
    strain: float = 0.03             # ε: the top wall goes from z_0 to z_0 (1 − ε)
    period: float = 400.0            # 2π/ω [time]
    cycles: float = 0.5              # 0.5: monotonic compression; 1, 2, …: full cycles
    restitution: float = 0.5
    contact_time: float = 0.05       # t_c [time] of the disk pairs
    friction: float = 0.5            # μ (sliding; the tangential spring k_t = 2/7 k_n is not used: see below)
    tangential_stiffness: float = 0.0  # k_t [force/length]; 0: 2/7 of the pair's normal stiffness
    gain: float = 0.0                # servo gain [length/(time·force)]; 0: from the contact stiffness
    relax: float = 5.0               # with gain = 0: the side wall's servo closes a load error in relax t_c (2 blew up)
    dt_fraction: float = 50.0        # dt = t_c / dt_fraction
    row_every: int = 200             # steps between rows
    prep_max_time: float = 400.0     # the preparation gives up after this time
    seed: int = 1

    def __post_init__(self):
        checks = [("count", self.count, 16, 10 ** 6), ("polydispersity", self.polydispersity, 0.0, 0.5),
                  ("phi_start", self.phi_start, 0.05, 0.5), ("pressure", self.pressure, 1e-9, math.inf),
                  ("strain", self.strain, 1e-6, 0.3), ("period", self.period, 1e-9, math.inf),
                  ("cycles", self.cycles, 0.5, 100.0), ("restitution", self.restitution, 0.01, 1.0),
                  ("contact_time", self.contact_time, 1e-9, math.inf), ("friction", self.friction, 0.0, 10.0),
                  ("tangential_stiffness", self.tangential_stiffness, 0.0, math.inf),
                  ("gain", self.gain, 0.0, math.inf), ("relax", self.relax, 0.1, 1e6), ("dt_fraction", self.dt_fraction, 10.0, 10 ** 4),
                  ("row_every", self.row_every, 1, 10 ** 9), ("prep_max_time", self.prep_max_time, 1e-9, math.inf)]
        for key, v, lo, hi in checks:
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
                raise ValueError(f"BiaxialBox.{key} = {v!r}: allowed {lo} … {hi}")
        if abs(2 * self.cycles - round(2 * self.cycles)) > 1e-12:
            raise ValueError(f"BiaxialBox.cycles = {self.cycles!r}: allowed 0.5 (monotonic) or a whole number of "
                             f"cycles (1, 2, …)")

    # ------------------------------------------------------------------------------------ derived
    @property
    def dt(self) -> float:
        return self.contact_time / self.dt_fraction

    def stiffness(self) -> float:
        """k_n of two unit disks (m_eff = 1/2) for (r, t_c) (Luding's lecture: k = m_eff (π² + ln² r)/t_c²)."""
        return 0.5 * (math.pi ** 2 + math.log(self.restitution) ** 2) / self.contact_time ** 2

    def servo_gain(self, relax: float) -> float:
        """A servo gain: the given one, or G = 1/(relax k t_c) [length/(time·force)]. A wall pressing
        L/d columns of L/d disks in series has a stiffness of about one contact's k, so a load error
        closes in 1/(G k) = relax contact times; a wall following the packing at speed v lags its
        target by v/G (the side wall during loading: v/G/(p0 H) ≈ 0.5 % at the defaults)."""
        if self.gain > 0:
            return self.gain
        return 1.0 / (relax * self.stiffness() * self.contact_time)

    def max_wall_speed(self) -> float:
        """The preparation's wall speed limit: 1 % of a diameter per contact time."""
        return 0.01 / self.contact_time

    def _law(self) -> dict:
        kt = self.tangential_stiffness if self.tangential_stiffness > 0 else 2.0 / 7.0 * self.stiffness()
        return {"normal": {"law": "linear", "restitution": self.restitution, "contact_time": self.contact_time},
                "tangential": {"stiffness": kt, "damping": 0.0, "friction": self.friction}}

    def _scene(self, name, lower, upper, particles, walls, steps) -> dict:
        law = self._law()
        return {"scene": {"name": name, "dimension": 2, "engine": "soft", "seed": self.seed},
                "domain": {"lower": list(lower), "upper": list(upper), "periodic": [False, False],
                           "gravity": [0.0, 0.0]},
                "species": [{"name": "disk", "density": RHO_2D}, {"name": "wall", "density": RHO_2D}],
                "particles": particles, "walls": walls,
                "interactions": [dict(species=["disk", "disk"], **law),
                                 {"species": ["disk", "wall"], "normal": law["normal"]}],   # smooth walls
                "run": {"dt": self.dt, "steps": int(steps), "skin": 0.1},
                "output": {"series_every": self.row_every, "snapshots_every": 0, "checkpoint_every": 0}}


def _walls(left, bottom, right, top, side_servo, top_motion) -> list:
    """Left (0), bottom (1), right (2), top (3) plane walls; the right wall's servo spans bottom–top."""
    return [{"kind": "plane", "point": [left, 0.0], "normal": [1.0, 0.0], "species": "wall"},
            {"kind": "plane", "point": [0.0, bottom], "normal": [0.0, 1.0], "species": "wall"},
            dict({"kind": "plane", "point": [right, 0.0], "normal": [-1.0, 0.0], "species": "wall"}, **side_servo),
            dict({"kind": "plane", "point": [0.0, top], "normal": [0.0, -1.0], "species": "wall"}, **top_motion)]


def _box(sim) -> tuple:
    g = sim.wall_points()
    return g[0, 0], g[1, 1], g[2, 0], g[3, 1]          # left, bottom, right, top


def _loads(sim) -> tuple:
    f = sim.wall_loads()["force"]
    return f[2, 0], f[3, 1]                              # the side wall's along +x, the top's along +z


def prepare(box: BiaxialBox, out: Path, progress=None) -> Simulation:
    """Phase 1: random disks compressed isotropically by servo walls to p0; returns the settled run."""
    n = box.count
    area = n * math.pi / 4.0 * (1.0 + box.polydispersity ** 2 / 3.0) / box.phi_start   # ⟨d²⟩ = 1 + w²/3
    L = math.sqrt(area)
    rng = np.random.default_rng(box.seed)
    d = rng.uniform(1.0 - box.polydispersity, 1.0 + box.polydispersity, n)
    # random sequential placement with a margin of one radius from the walls
    x = np.empty((n, 2))
    placed = 0
    tries = 0
    while placed < n:
        tries += 1
        if tries > 200 * n:
            raise ValueError(f"BiaxialBox.phi_start = {box.phi_start}: random placement of {n} disks failed; "
                             f"lower phi_start")
        c = rng.uniform(0.5 * d[placed], L - 0.5 * d[placed], 2)
        if placed:
            dist = np.hypot(*(x[:placed] - c).T)
            if np.any(dist < 0.5 * (d[:placed] + d[placed])):
                continue
        x[placed] = c
        placed += 1
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "prep_particles.csv") as f:
        w = csv.writer(f)
        w.writerow(["id", "x", "y", "diameter"])
        for i in range(n):
            w.writerow([i + 1, repr(float(x[i, 0])), repr(float(x[i, 1])), repr(float(d[i]))])
    G, vmax = box.servo_gain(20.0), box.max_wall_speed()
    side = {"servo": {"stress": box.pressure, "span": [1, 3], "gain": G, "max_speed": vmax}}
    top = {"servo": {"stress": box.pressure, "span": [0, 2], "gain": G, "max_speed": vmax}}
    steps = int(round(box.prep_max_time / box.dt))
    sc = scene_from_dict(box._scene("biaxial-prep", [-1.0, -1.0], [L + 1.0, L + 1.0],
                                    {"file": "prep_particles.csv", "species": "disk"},
                                    _walls(0.0, 0.0, L, L, side, top), steps), base_dir=out)
    sim = Simulation(sc)
    chunk = max(1, int(round(2.0 * box.contact_time * 20 / box.dt)))
    while sim.step_count < steps:
        sim.advance(chunk)
        l, b, r, t = _box(sim)
        fs, ft = _loads(sim)
        row = sim.diagnostics()
        vs = sim.wall_loads()["servo"][:, 1]
        ok = (abs(fs - box.pressure * (t - b)) < 0.01 * box.pressure * (t - b)
              and abs(ft - box.pressure * (r - l)) < 0.01 * box.pressure * (r - l)
              and np.all(np.abs(vs[2:]) < 1e-6 * L)
              and settled(dict(E_kin=row["E_trans"] + row["E_rot"], E_el=row["E_el"],
                               E_spin_free=free_spin(sim)), 1e-4))
        if progress:
            progress("prep", sim.time, box.prep_max_time)
        if ok:
            return sim
    raise RuntimeError(f"the preparation did not settle at p0 = {box.pressure} within prep_max_time = "
                       f"{box.prep_max_time} (loads {fs:.4g}, {ft:.4g}); raise BiaxialBox.prep_max_time or the "
                       f"servo gain")


def load(box: BiaxialBox, sim: Simulation, out: Path, progress=None) -> dict:
    """Phase 2: from the prepared packing (the same run: contacts and their springs carry on), the top
    wall on its cosine from where it stands, the side wall on at p0. Returns the curves as arrays
    (COLUMNS) and writes ``out/curves.csv``."""
    l, b, r, t = _box(sim)
    H0, W0 = t - b, r - l
    om = 2.0 * math.pi / box.period
    start = sim.step_count
    t_start = sim.time
    steps = start + int(round(box.cycles * box.period / box.dt))
    sim.set_wall_motion(3, {"cosine": {"displacement": [0.0, -box.strain * H0], "angular_frequency": om}})
    sim.set_wall_motion(2, {"servo": {"stress": box.pressure, "span": [1, 3], "gain": box.servo_gain(box.relax)}})
    rows = []
    area_disks = float(np.sum(math.pi * sim.state.radius ** 2))
    prev = None
    while True:
        L_, B_, R_, T_ = _box(sim)
        fs, ft = _loads(sim)
        H, W = T_ - B_, R_ - L_
        szz, sxx = ft / W, fs / H
        ez, ex = (H0 - H) / H0, (W0 - W) / W0
        diag = sim.diagnostics()
        c = sim.contacts()
        npair = int(np.sum(c["kind"] == 0))
        row = [3, sim.step_count - start, ez + ex, ez - ex, 0.5 * (szz + sxx), 0.5 * (szz - sxx), sim.time - t_start,
               szz, sxx, H, W,
               area_disks / (H * W), 2.0 * npair / sim.state.n, diag["E_trans"] + diag["E_rot"], diag["E_el"], 0.0]
        if prev is not None and row[6] > prev[6]:
            rate = abs(row[3] - prev[3]) / (row[6] - prev[6])
            row[-1] = rate * 1.0 / math.sqrt(max(row[4], 1e-300) / RHO_2D)
        rows.append(row)
        prev = row
        if progress:
            progress("load", sim.time - t_start, box.cycles * box.period)
        if sim.step_count >= steps:
            break
        sim.advance(min(box.row_every, steps - sim.step_count))
    a = np.array(rows, dtype=float)
    with atomic_write(out / "curves.csv") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for rw in rows:
            w.writerow([int(rw[0]), int(rw[1])] + [repr(float(v)) for v in rw[2:]])
    imax = float(np.max(a[:, -1]))
    if imax > QUASI_STATIC_I:
        log.warning("the bi-axial loading reached I = %.3g > %g: not quasi-static; lengthen BiaxialBox.period",
                    imax, QUASI_STATIC_I)
    return {name: a[:, k] for k, name in enumerate(COLUMNS)}


def run(box: BiaxialBox, out, progress=None) -> dict:
    """Both phases into the folder ``out``: prep_particles.csv (the random start), curves.csv; returns
    the curves."""
    out = Path(out)
    prep = prepare(box, out, progress)
    return load(box, prep, out, progress)
