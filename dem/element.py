"""DEM element tests in a periodic cell deformed homogeneously (issue #19; docs/element.md).

A fully periodic box of disks (2D) or spheres (3D), no walls, deformed by a diagonal velocity
gradient in the box's eigen-system: every ``chunk`` steps the edge lengths are scaled,

    L_a ← L_a exp(−Δe_a),     x_a ← lo_a + (x_a − lo_a) exp(−Δe_a)     (Simulation.deform_box)

with Δe_a the compression-positive (logarithmic) strain increment of axis a over the chunk, and
the run goes on for ``chunk`` steps (``Simulation.advance``). The particles' velocities are
peculiar velocities (relative to the affine field ε̇ x): nothing is remapped across the periodic
images, whose separations n·L(t) follow the box. Strains are logarithmic, e_a = −ln(L_a/L_a0)
(compression positive), so ε_v = Σ e_a = −ln(V/V0) exactly and a constant-volume path keeps it to
round-off.

Axis 1 of the eigen-system is the last axis (y in 2D, z in 3D); the lateral direction 2 is the
other axis (2D) or the mean of the other two (3D, which are driven alike). The curves' columns
``mode, step, eps_v, gamma, p, tau`` follow :mod:`continuum.constitutive.path`:
2D ε_v = e1 + e2, γ = e1 − e2, p = (σ1 + σ2)/2, τ = (σ1 − σ2)/2;
3D ε_v = e1 + 2 e2, γ = e1 − e2, p = (σ1 + 2 σ2)/3, τ = (σ1 − σ2)/2.

Modes (the lecture's, ``path.MODES``): the *driven* strain follows the path, the rest as follows

====  ==========================  =========  ==========================================
mode  what                        driven     the other directions
====  ==========================  =========  ==========================================
0     isotropic                   ε_v        Δe_a = Δε_v / D for every axis
1     uni-axial                   e1         lateral strain 0
2     deviatoric (ε_v = 0)        γ          Δe1 = (D−1)/D Δγ, Δe2 = −Δγ/D (ε_v = 0)
3     bi-axial, side stress p0    e1         each lateral axis servo: σ_aa = p0
4     isobaric (p = p0)           γ          ε_v servo: p = p0
5     simple shear                γ_s        F = I + Δγ_s e_x ⊗ e_1 (L_xy = γ̇ in 2D, L_xz
                                             in 3D); ``normal_servo``: σ_11 = p0, else
                                             constant volume
====  ==========================  =========  ==========================================

Mode 5 shears the box (a tilted, triclinic cell: ``Simulation.deform_box`` with a deformation
increment F); its rows give γ = γ_s = Σ Δγ_s, p = tr σ / D and τ = ``tau_principal`` (the shear's
eigen-system), the other columns as for the diagonal modes (box axes).

Servo (modes 3, 4 and the preparation): over a chunk of duration Δt,
Δe = Δt (σ_target − σ)/(k' τ_s), τ_s = ``relax`` · t_c, k' = k_n/d̄^(D−2) (the contact stiffness
as a modulus), clipped to ±``servo_cap`` · rate · Δt: a too-high stress expands the box. Path:
monotonic (``cycles`` = 0.5: 0 → a) or cyclic (n cycles of 0 → a → −a → 0, triangular, as
``path.mode_path``) at the constant rate ``rate``.

The stress is the contact virial plus the kinetic part over the current volume,
σ = (1/V) [Σ_c f_c ⊗ b_c + Σ_i m_i v_i ⊗ v_i] (f_c on i from j, b_c = x_i − x_j: compression
positive); the fabric F = (1/N) Σ_i Σ_{c∋i} n ⊗ n (trace: the coordination number Z = 2 M/N).
Reduced units: mean diameter 1, a particle of diameter 1 has mass 1 (ρ = 4/π in 2D, 6/π in 3D);
stresses per unit length in 2D.
"""
from __future__ import annotations

import csv
import logging
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from dem.io.atomic import atomic_write
from dem.laws.linear import DAMPING_STEP_LIMIT
from dem.scene import scene_from_dict
from dem.simulation import Simulation
from dem.species import time_step_limit_time

log = logging.getLogger(__name__)

__all__ = ["ElementTest", "prepare", "run", "load", "measure", "clone", "MODES", "QUASI_STATIC_I", "columns"]

MODES = {0: "isotropic", 1: "uni-axial", 2: "deviatoric (constant volume)",
         3: "bi-axial (controlled side stress)", 4: "isobaric (p constant)", 5: "simple shear"}
#: the modes whose velocity gradient is diagonal in the box's axes (the law's paths, path.MODES)
DIAGONAL_MODES = (0, 1, 2, 3, 4)
QUASI_STATIC_I = 1e-3
RHO = {2: 4.0 / math.pi, 3: 6.0 / math.pi}       # a particle of diameter 1 has mass 1
#: the largest strain increment of one chunk (the affine step)
MAX_CHUNK_STRAIN = 1e-4
AXES = "xyz"
#: the normal laws an element test runs: the linear spring-dashpot, Luding's elasto-plastic adhesive law
LAWS = ("linear", "luding")


def columns(dim: int) -> list[str]:
    """The curves.csv columns in 2D or 3D."""
    ax = AXES[:dim]
    pairs = [(a, b) for i, a in enumerate(ax) for b in ax[i + 1:]]
    return (["mode", "step", "eps_v", "gamma", "p", "tau", "t", "e1", "e2", "sigma1", "sigma2"]
            + [f"sigma_{a}{a}" for a in ax] + [f"sigma_{a}{b}" for a, b in pairs]
            + [f"fabric_{a}{a}" for a in ax] + [f"fabric_{a}{b}" for a, b in pairs]
            + ["tau_principal", "coordination", "phi", "E_kin", "E_el", "E_ratio", "inertial", "affine_dashpot"]
            + [f"L_{a}" for a in ax])


@dataclass(frozen=True)
class ElementTest:
    """One periodic-cell element test (reduced units: mean diameter 1, mass 1 at diameter 1)."""
    dim: int = 2
    count: int = 200                 # particles
    polydispersity: float = 0.2      # diameters uniform in [1 − w, 1 + w]
    friction: float = 0.5            # sliding μ (tangential spring 2/7 k_n)
    restitution: float = 0.5
    contact_time: float = 0.05       # t_c of two unit particles [time]
    mode: int = 2                    # 0 … 5 (module docstring)
    rate: float = 1e-3               # |rate| of the driven strain [1/time]
    strain: float = 0.02             # amplitude a of the driven strain (negative: unloading / extension first)
    cycles: float = 0.5              # 0.5: monotonic 0 → a; n: n cycles 0 → a → −a → 0
    hold: float = 0.0                # time the driven strain is then held (servos on) [time]
    pressure: float = 10.0           # p0: the servo's target (modes 3, 4) and, phi_target = 0, the preparation's
    phi_target: float = 0.0          # > 0: prepare to this volume fraction (strain-controlled) instead of p0
    phi_start: float = 0.3           # volume fraction of the random placement
    relax: float = 0.3               # the servo's time constant τ_s in contact times
    servo_cap: float = 10.0          # a servo's rate at most servo_cap · rate
    dt_fraction: float = 50.0        # dt = t_c / dt_fraction
    chunk: int = 10                  # steps between box deformations
    row_every: int = 200             # steps between rows (a multiple of chunk)
    prep_rate: float = 0.05          # the preparation's compression rate per axis [1/time]
    prep_max_time: float = 2000.0
    seed: int = 1
    law: str = "linear"              # normal law: "linear" (from restitution, contact_time) or "luding"
    k2_ratio: float = 5.0            # luding: k̂2/k1 (un/reloading over loading stiffness; 1: elastic)
    kc_ratio: float = 0.0            # luding: kc/k1 (adhesive stiffness; 0: no adhesion)
    plasticity_depth: float = 0.05   # luding: φ_f, the plastic overlap δ0 at the plastic limit over a12
    preconsolidation: float = 0.0    # > pressure: prepare to this pressure first, then unload to p0
    settle_ratio: float = 1e-4       # the preparation is done when E_kin < settle_ratio · E_el (or: settled())
    normal_servo: bool = False       # mode 5: servo σ_yy (3D σ_zz) to p0 (constant pressure); False: constant volume

    def __post_init__(self):
        ints = [("dim", self.dim, 2, 3), ("count", self.count, 16, 10 ** 6), ("mode", self.mode, 0, 5),
                ("chunk", self.chunk, 1, 1000), ("row_every", self.row_every, 1, 10 ** 9),
                ("seed", self.seed, 0, 2 ** 63 - 1)]
        for key, v, lo, hi in ints:
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and lo <= v <= hi):
                raise ValueError(f"ElementTest.{key} = {v!r}: allowed an integer {lo} … {hi}")
        floats = [("polydispersity", self.polydispersity, 0.0, 0.5), ("friction", self.friction, 0.0, 10.0),
                  ("restitution", self.restitution, 0.01, 1.0), ("contact_time", self.contact_time, 1e-9, 1e9),
                  ("rate", self.rate, 1e-12, 10.0), ("|strain|", abs(self.strain) if isinstance(self.strain, (int, float)) and not isinstance(self.strain, bool) else self.strain, 1e-7, 10.0 if self.mode == 5 else 0.5), ("hold", self.hold, 0.0, 1e12),
                  ("cycles", self.cycles, 0.5, 100.0), ("pressure", self.pressure, 1e-9, 1e12),
                  ("phi_target", self.phi_target, 0.0, 0.95), ("phi_start", self.phi_start, 0.05, 0.5),
                  ("relax", self.relax, 0.1, 1e6), ("servo_cap", self.servo_cap, 1.0, 1e6),
                  ("dt_fraction", self.dt_fraction, 10.0, 1e4), ("prep_rate", self.prep_rate, 1e-9, 10.0),
                  ("prep_max_time", self.prep_max_time, 1e-9, 1e12)]
        for key, v, lo, hi in floats:
            if not (isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
                    and lo <= v <= hi):
                what = f"{key} {lo:g} … {hi:g}" if key.startswith("|") else f"{lo:g} … {hi:g}"
                raise ValueError(f"ElementTest.{key.strip('|')} = {getattr(self, key.strip('|'))!r}: allowed {what}")
        if not isinstance(self.normal_servo, (bool, np.bool_)):
            raise ValueError(f"ElementTest.normal_servo = {self.normal_servo!r}: allowed True or False")
        if self.normal_servo and self.mode != 5:
            raise ValueError(f"ElementTest.normal_servo = True with mode = {self.mode}: allowed only with mode = 5 "
                             f"(simple shear at constant normal stress)")
        if not isinstance(self.law, str) or self.law not in LAWS:
            raise ValueError(f"ElementTest.law = {self.law!r}: allowed {', '.join(map(repr, LAWS))}")
        lud = [("k2_ratio", self.k2_ratio, 1.0, 100.0), ("kc_ratio", self.kc_ratio, 0.0, 100.0),
               ("plasticity_depth", self.plasticity_depth, 1e-9, 0.5), ("preconsolidation", self.preconsolidation,
                                                                         0.0, 1e12),
               ("settle_ratio", self.settle_ratio, 1e-12, 0.1)]
        for key, v, lo, hi in lud:
            if not (isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
                    and lo <= v <= hi):
                raise ValueError(f"ElementTest.{key} = {v!r}: allowed {lo:g} … {hi:g}")
        if self.preconsolidation and (self.preconsolidation < self.pressure or self.phi_target):
            raise ValueError(f"ElementTest.preconsolidation = {self.preconsolidation!r}: allowed 0 (prepare to "
                             f"the pressure) or ≥ pressure = {self.pressure}, with phi_target = 0 (the servo "
                             f"prepares to it, then unloads to the pressure)")
        if self.law == "luding":
            # the stiffest branch k̂2 at the smallest pair's reduced mass: dt ≤ t_c/10 and η·dt ≤ 0.05
            dmin = 1.0 - self.polydispersity
            meff = 0.5 * self.rho * (math.pi / 4.0 * dmin ** 2 if self.dim == 2 else math.pi / 6.0 * dmin ** 3)
            tc = time_step_limit_time(self.k2_ratio * self.stiffness(), self.damping(), meff)
            eta_dt = self.damping() / (2.0 * meff) * self.dt
            if self.dt > 0.1 * tc or eta_dt > DAMPING_STEP_LIMIT:
                raise ValueError(f"ElementTest.k2_ratio = {self.k2_ratio!r}: with law = 'luding' the stiffest "
                                 f"branch k̂2 = k2_ratio · k1 of the smallest pair (diameter {dmin:g}) has t_c = "
                                 f"{tc:.4g}, so dt = contact_time/dt_fraction = {self.dt:.4g} must stay ≤ t_c/10 "
                                 f"(and η·dt = {eta_dt:.3g} ≤ {DAMPING_STEP_LIMIT}); lower k2_ratio or raise "
                                 f"dt_fraction")
        elif (self.k2_ratio, self.kc_ratio, self.plasticity_depth) != (5.0, 0.0, 0.05):
            raise ValueError(f"ElementTest.law = 'linear' with k2_ratio = {self.k2_ratio!r}, kc_ratio = "
                             f"{self.kc_ratio!r}, plasticity_depth = {self.plasticity_depth!r}: these are the "
                             f"luding law's; allowed: law = 'luding', or leave them at their defaults")
        if abs(2 * self.cycles - round(2 * self.cycles)) > 1e-12 or (self.cycles > 0.5 and self.cycles % 1):
            raise ValueError(f"ElementTest.cycles = {self.cycles!r}: allowed 0.5 (monotonic) or a whole number "
                             f"of cycles (1, 2, …)")
        if self.phi_target and self.phi_target <= self.phi_start:
            raise ValueError(f"ElementTest.phi_target = {self.phi_target!r}: allowed 0 (prepare to the pressure) "
                             f"or above phi_start = {self.phi_start}")
        if self.row_every % self.chunk:
            raise ValueError(f"ElementTest.row_every = {self.row_every!r}: allowed a multiple of chunk = {self.chunk}")
        if self.chunk * self.dt > self.relax * self.contact_time:
            raise ValueError(f"ElementTest.chunk = {self.chunk!r}: the servo needs chunk · dt ≤ relax · t_c "
                             f"(allowed chunk ≤ {int(self.relax * self.dt_fraction)} at relax = {self.relax}, "
                             f"dt_fraction = {self.dt_fraction}); a longer chunk overshoots")
        for key, r in (("rate", self.rate * self.servo_cap), ("prep_rate", self.prep_rate)):
            de = r * self.chunk * self.dt
            if de > MAX_CHUNK_STRAIN * (10.0 if key == "prep_rate" else 1.0):
                raise ValueError(f"ElementTest.{key} = {getattr(self, key)!r}: the strain per chunk "
                                 f"({key}{' · servo_cap' if key == 'rate' else ''} · chunk · dt = {de:.3g}) "
                                 f"must stay ≤ {MAX_CHUNK_STRAIN * (10.0 if key == 'prep_rate' else 1.0):g}; "
                                 f"lower it or the chunk")

    # ------------------------------------------------------------------ derived
    @property
    def dt(self) -> float:
        return self.contact_time / self.dt_fraction

    @property
    def rho(self) -> float:
        return RHO[self.dim]

    def stiffness(self) -> float:
        """k_n of two unit particles (m_eff = 1/2): k = m_eff (π² + ln² r)/t_c²."""
        return 0.5 * (math.pi ** 2 + math.log(self.restitution) ** 2) / self.contact_time ** 2

    def damping(self) -> float:
        """The normal dashpot η of two unit particles: η = −2 m_eff ln r / t_c."""
        return -math.log(self.restitution) / self.contact_time

    def servo_modulus(self) -> float:
        """k' τ_s: a stress error Δσ moves the box at the strain rate Δσ/(k' τ_s). k' is the stiffest
        branch: k_n, or for the luding law k̂2 = k2_ratio · k1 (a pre-loaded packing un/reloads on the
        k2 lines; with k1 the loop gain would be k2_ratio times too high and the servo oscillates)."""
        k = self.stiffness() * (self.k2_ratio if self.law == "luding" else 1.0)
        return k * self.relax * self.contact_time

    def _scene(self, L: float, steps: int) -> dict:
        kt = 2.0 / 7.0 * self.stiffness()
        if self.law == "luding":
            k1 = self.stiffness()
            normal = {"law": "luding", "k1": k1, "k2_max": self.k2_ratio * k1, "kc": self.kc_ratio * k1,
                      "phi_f": self.plasticity_depth, "damping": self.damping()}
        else:
            normal = {"law": "linear", "restitution": self.restitution, "contact_time": self.contact_time}
        law = {"normal": normal,
               "tangential": {"stiffness": kt, "damping": 0.0, "friction": self.friction}}
        d = self.dim
        return {"scene": {"name": f"element-{d}d", "dimension": d, "engine": "soft", "seed": int(self.seed)},
                "domain": {"lower": [0.0] * d, "upper": [float(L)] * d, "periodic": [True] * d,
                           "gravity": [0.0] * d},
                "species": [{"name": "grain", "density": self.rho}],
                "particles": {"file": "prep_particles.csv", "species": "grain"},
                "interactions": [dict(species=["grain", "grain"], **law)],
                "run": {"dt": self.dt, "steps": int(steps), "skin": 0.1},
                "output": {"series_every": self.row_every, "snapshots_every": 0, "checkpoint_every": 0}}


# ---------------------------------------------------------------------- measurement
def measure(sim: Simulation, dim: int) -> dict:
    """The cell's state now: ``sigma`` (D, D; compression positive, contact virial + kinetic part
    over the current volume), ``fabric`` (D, D), ``coordination``, ``phi``, ``E_kin``, ``E_el``,
    ``overlap`` (mean overlap of the touching pairs), ``V``, ``L``, and ``E_spin_free``: the
    rotational energy of the particles with no contact (rattlers)."""
    p = sim.state
    lo, L = sim.box
    V = float(np.prod(L[:dim]))
    c = sim.contacts()
    pair = c["kind"] == 0
    f, b = c["force"][pair, :dim], c["branch"][pair, :dim]
    sig = (np.einsum("ci,cj->ij", f, b) + np.einsum("i,ij,ik->jk", p.mass, p.v[:, :dim], p.v[:, :dim])) / V
    r = np.linalg.norm(b, axis=1)
    m = int(r.size)
    if m:
        n = b / r[:, None]
        fab = 2.0 * np.einsum("ci,cj->ij", n, n) / p.n
        ij = c["ij"][pair]
        ov = float(np.mean(p.radius[ij[:, 0]] + p.radius[ij[:, 1]] - r))
    else:
        fab, ov = np.zeros((dim, dim)), 0.0
    vol = (math.pi * p.radius ** 2) if dim == 2 else (4.0 / 3.0 * math.pi * p.radius ** 3)
    dg = sim.diagnostics()
    return dict(sigma=sig, fabric=fab, coordination=2.0 * m / p.n, phi=float(np.sum(vol)) / V,
                E_kin=dg["E_trans"] + dg["E_rot"], E_el=dg["E_el"], overlap=ov, V=V, L=L[:dim].copy(),
                E_spin_free=free_spin(sim, c))


def free_spin(sim: Simulation, contacts: Optional[dict] = None) -> float:
    """½ Σ I ω² of the particles that touch nothing, neither a particle nor a wall (rattlers);
    ``contacts``: ``sim.contacts()`` if already at hand."""
    p = sim.state
    ij = (sim.contacts() if contacts is None else contacts)["ij"]
    touching = np.bincount(ij.ravel(), minlength=p.n)[:p.n] > 0 if ij.size else np.zeros(p.n, bool)
    om = p.omega[~touching]
    return 0.5 * float(np.sum(p.inertia[~touching] * np.einsum("ij,ij->i", om, om)))


#: the settle test's second branch: the energy without the rattlers' spin below this fraction of
#: settle_ratio · E_el (:func:`settled`)
SPIN_BRANCH = 0.1


def settled_energy(m: dict) -> float:
    """E_kin less the spin of the particles that touch nothing (``E_spin_free``)."""
    return max(m["E_kin"] - m.get("E_spin_free", 0.0), 0.0)


def settled(m: dict, ratio: float) -> bool:
    """The preparation's kinetic test: E_kin < ratio · E_el, or, when the spin of particles that
    touch nothing holds E_kin above that, the energy without that spin below SPIN_BRANCH · ratio ·
    E_el. A rattler spinning in its cage keeps its spin for ever (nothing acts on it) and carries no
    stress: in a cell of 1000 disks one held E_kin/E_el at 1.8e-4 for good while E_trans/E_el fell
    below 1e-7, and the preparation ran to prep_max_time and failed (docs/element.md). The first
    branch alone is the test as it was, so a preparation that settled before stops where it did;
    the second fires only where the rattlers' spin is most of what is left."""
    limit = ratio * max(m["E_el"], 1e-300)
    return m["E_kin"] < limit or settled_energy(m) < SPIN_BRANCH * limit


def _principal(sig: np.ndarray, dim: int) -> tuple[float, float]:
    """σ1 (the last axis) and σ2 (the lateral mean) of the box's eigen-system."""
    return float(sig[dim - 1, dim - 1]), float(np.mean(np.diag(sig)[:dim - 1]))


def _p_tau(s1: float, s2: float, dim: int) -> tuple[float, float]:
    return ((s1 + s2) / 2.0 if dim == 2 else (s1 + 2.0 * s2) / 3.0), (s1 - s2) / 2.0


def tau_principal(sig: np.ndarray) -> float:
    """Half the spread of the principal stresses, (λ_max − λ_min)/2 of the symmetric σ: τ in the
    stress's own eigen-system (equals τ when σ is diagonal in the box's axes)."""
    lam = np.linalg.eigvalsh(0.5 * (sig + sig.T))
    return float(0.5 * (lam[-1] - lam[0]))


def _terminal_progress(what: str, done: float, total: float) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(f"\r{what}: {100.0 * min(done / total, 1.0):5.1f} %")
        sys.stderr.flush()


# ---------------------------------------------------------------------- preparation
def _place(test: ElementTest, L: float, d: np.ndarray, rng) -> np.ndarray:
    """Random sequential placement in the periodic box [0, L)^D (minimum image)."""
    n, D = d.size, test.dim
    x = np.empty((n, D))
    tries = 0
    for k in range(n):
        while True:
            tries += 1
            if tries > 500 * n:
                raise ValueError(f"ElementTest.phi_start = {test.phi_start}: random placement of {n} particles "
                                 f"failed; lower phi_start")
            c = rng.uniform(0.0, L, D)
            dx = x[:k] - c
            dx -= L * np.round(dx / L)
            if k == 0 or np.all(np.einsum("ij,ij->i", dx, dx) >= (0.5 * (d[:k] + d[k])) ** 2):
                x[k] = c
                break
    return x


def prepare(test: ElementTest, out, progress: Optional[Callable] = _terminal_progress) -> Simulation:
    """Random particles (volume fraction ``phi_start``) in a periodic box, compressed isotropically:
    to ``phi_target`` (strain-controlled at ``prep_rate`` per axis, then held), or — ``phi_target`` =
    0 — by the servo on every axis to σ_aa = p0 (rate capped at ``prep_rate``); then relaxed until
    E_kin < ``settle_ratio`` · E_el (1e-4; or the energy without the spin of particles that touch
    nothing a tenth of that, :func:`settled`; and, servo, every σ_aa within 1 % of p0). With ``preconsolidation`` = p_c > 0
    the servo first settles the cell at σ_aa = p_c (the same criteria), then unloads it to p0 (Luding's
    contacts keep the largest overlap δ_max of p_c). Returns the settled run."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    D, n = test.dim, test.count
    rng = np.random.default_rng(test.seed)
    d = rng.uniform(1.0 - test.polydispersity, 1.0 + test.polydispersity, n)
    vol = float(np.sum(math.pi / 4.0 * d ** 2 if D == 2 else math.pi / 6.0 * d ** 3))
    L = (vol / test.phi_start) ** (1.0 / D)
    x = _place(test, L, d, rng)
    with atomic_write(out / "prep_particles.csv") as f:
        w = csv.writer(f)
        w.writerow(["id"] + list(AXES[:D]) + ["diameter"])
        for i in range(n):
            w.writerow([i + 1] + [repr(float(v)) for v in x[i]] + [repr(float(d[i]))])
    steps = int(round(test.prep_max_time / test.dt))
    sim = Simulation(scene_from_dict(test._scene(L, steps), base_dir=out))
    # the preparation's chunk: at most 1e-3 strain per chunk
    k = max(1, min(test.chunk, int(1e-3 / (test.prep_rate * test.dt))))
    dtc = k * test.dt
    cap = test.prep_rate * dtc
    G = test.servo_modulus()
    held = False
    while sim.step_count < steps:
        m = measure(sim, D)
        diag = np.diag(m["sigma"])
        if test.phi_target:
            if not held:
                # the strain per axis still to go (the last chunk lands on phi_target)
                de = np.full(D, min(cap, max(0.0, math.log(test.phi_target / m["phi"]) / D)))
                if de[0] < cap:
                    held = True
            else:
                de = np.zeros(D)
            done = held and settled(m, test.settle_ratio)
            if held and m["E_el"] == 0.0 and settled_energy(m) < 1e-12:
                done = True                                          # below jamming: at rest, no contacts
        else:
            # pre-consolidation: first to p_c (settled), then unloaded to p0 by the same servo
            target = test.preconsolidation if (test.preconsolidation and not held) else test.pressure
            de = np.clip(dtc * (target - diag) / G, -cap, cap)
            done = (np.all(np.abs(diag / target - 1.0) < 0.01)
                    and settled(m, test.settle_ratio))
            if done and target != test.pressure:
                held, done = True, False
                de = np.clip(dtc * (test.pressure - diag) / G, -cap, cap)
        if progress:
            progress("prepare", sim.time, test.prep_max_time)
        if done:
            if progress and sys.stderr.isatty():
                sys.stderr.write("\n")
            return sim
        if np.any(de != 0.0):
            sim.deform_box(np.exp(-de))
        sim.advance(k)
    raise RuntimeError(f"the preparation did not settle within prep_max_time = {test.prep_max_time} "
                       f"(phi = {m['phi']:.4g}, sigma_aa = {[float(v) for v in diag]}, "
                       f"E_kin/E_el = {m['E_kin'] / max(m['E_el'], 1e-300):.3g}, without the rattlers' spin "
                       f"{settled_energy(m) / max(m['E_el'], 1e-300):.3g}); raise ElementTest.prep_max_time")


def clone(sim: Simulation) -> Simulation:
    """An independent copy of a run (through its checkpoint arrays: it continues bit for bit as the
    original would), so that several tests start from one prepared packing."""
    arrays, attrs = sim.checkpoint_arrays()
    arrays = {k: np.array(v, copy=True) for k, v in arrays.items()}
    return Simulation(sim.scene, threads=sim.threads, sort_every=sim.sort_every,
                      _state=dict(arrays=arrays, attrs=dict(attrs)))


# ---------------------------------------------------------------------- loading
def driven_strain(test: ElementTest, t: float) -> float:
    """The driven strain at time t since the start of loading: triangular, rate ``rate``,
    amplitude a: monotonic 0 → a (then held), or cycles of 0 → a → −a → 0."""
    a, r, sign = abs(test.strain), test.rate, math.copysign(1.0, test.strain)
    s = r * t
    if test.cycles == 0.5:
        return sign * min(s, a)
    s = min(s, 4.0 * a * test.cycles)
    u = s % (4.0 * a) if s < 4.0 * a * test.cycles else 0.0
    return sign * (u if u <= a else (2.0 * a - u if u <= 3.0 * a else u - 4.0 * a))


def loading_time(test: ElementTest) -> float:
    """The path's duration plus the hold."""
    a = abs(test.strain)
    return (a if test.cycles == 0.5 else 4.0 * a * test.cycles) / test.rate + test.hold


def _increments(test: ElementTest, ds: float, sig: np.ndarray, dtc: float) -> np.ndarray:
    """Compression-positive strain increments per axis (last axis = 1) over a chunk."""
    D, mode = test.dim, test.mode
    G = test.servo_modulus()
    cap = test.servo_cap * test.rate * dtc
    de = np.zeros(D)
    if mode == 0:
        de[:] = ds / D
    elif mode == 1:
        de[-1] = ds
    elif mode == 2:
        de[-1] = (D - 1.0) / D * ds
        de[:-1] = -ds / D
    elif mode == 3:
        de[-1] = ds
        de[:-1] = np.clip(dtc * (test.pressure - np.diag(sig)[:-1]) / G, -cap, cap)
    else:
        s1, s2 = _principal(sig, D)
        p, _ = _p_tau(s1, s2, D)
        dev = float(np.clip(dtc * (test.pressure - p) / G, -cap, cap))
        de[-1] = dev / D + (D - 1.0) / D * ds
        de[:-1] = dev / D - ds / D
    return de


def _shear_increment(test: ElementTest, ds: float, sig: Optional[np.ndarray], dtc: float) -> np.ndarray:
    """Mode 5's deformation increment over a chunk: F = I + Δγ e_x ⊗ e_1 (u_x = γ̇ x_1, the last axis
    the gradient direction: L_xy = γ̇ in 2D, L_xz in 3D), and with ``normal_servo`` the last axis'
    normal stress servo-controlled to p0: F_11 = exp(−Δe_1), Δe_1 as the other servos."""
    D = test.dim
    F = np.eye(D)
    F[0, D - 1] = ds
    if test.normal_servo:
        cap = test.servo_cap * test.rate * dtc
        de = float(np.clip(dtc * (test.pressure - sig[D - 1, D - 1]) / test.servo_modulus(), -cap, cap))
        F[D - 1, D - 1] = math.exp(-de)
    return F


def load(test: ElementTest, sim: Simulation, out, progress: Optional[Callable] = _terminal_progress) -> dict:
    """The loading of ``test.mode`` from the prepared ``sim`` (the same run goes on); writes
    ``out/curves.csv`` and returns the curves as arrays (:func:`columns`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    D = test.dim
    L0 = sim.box[1][:D].copy()
    start, t0 = sim.step_count, sim.time
    k = test.chunk
    dtc = k * test.dt
    total = start + int(round(loading_time(test) / test.dt / k)) * k
    eta_k = test.damping() / test.stiffness()
    cols = columns(D)
    rows = []
    prev_e = np.zeros(D)
    prev_t = 0.0
    rate_now = 0.0
    gamma_s = 0.0           # mode 5: the shear strain applied, Σ Δγ = ∫ L_x1 dt
    m = measure(sim, D)
    while True:
        step = sim.step_count - start
        if step % test.row_every == 0 or sim.step_count >= total:
            if m is None:
                m = measure(sim, D)
            lo, L = sim.box
            e = -np.log(L[:D] / L0)
            t = sim.time - t0
            e1, e2 = float(e[-1]), float(np.mean(e[:-1]))
            s1, s2 = _principal(m["sigma"], D)
            p, tau = _p_tau(s1, s2, D)
            iu = np.triu_indices(D, 1)
            sym = 0.5 * (m["sigma"] + m["sigma"].T)
            g = e1 - e2
            if test.mode == 5:      # the shear's eigen-system: p = tr σ / D, τ the principal one
                p, tau, g = float(np.trace(sym)) / D, tau_principal(sym), gamma_s
            inertial = rate_now / math.sqrt(max(p, 1e-300) / test.rho)
            aff = eta_k * rate_now / m["overlap"] if m["overlap"] > 0 else 0.0
            rows.append([test.mode, step, float(np.sum(e)), g, p, tau, t, e1, e2, s1, s2]
                        + [float(v) for v in np.diag(m["sigma"])] + [float(v) for v in sym[iu]]
                        + [float(v) for v in np.diag(m["fabric"])] + [float(v) for v in m["fabric"][iu]]
                        + [tau_principal(sym), m["coordination"], m["phi"], m["E_kin"], m["E_el"],
                           m["E_kin"] / m["E_el"] if m["E_el"] > 0 else math.inf, inertial, aff]
                        + [float(v) for v in L[:D]])
            if progress:
                progress(f"mode {test.mode}", t, loading_time(test))
        if sim.step_count >= total:
            break
        t = sim.time - t0
        ds = driven_strain(test, t + dtc) - driven_strain(test, t)
        if m is None and (test.mode in (3, 4) or test.normal_servo):
            m = measure(sim, D)
        if test.mode == 5:
            F = _shear_increment(test, ds, None if m is None else m["sigma"], dtc)
            rate_now = max(abs(ds), abs(math.log(F[D - 1, D - 1]))) / dtc
            sim.deform_box(F)
            gamma_s += ds
        else:
            de = _increments(test, ds, None if m is None else m["sigma"], dtc)
            rate_now = float(np.max(np.abs(de))) / dtc
            sim.deform_box(np.exp(-de))
        sim.advance(k)
        m = None                # measured when a row or a servo needs it (modes 0-2: at the rows only)
    if progress and sys.stderr.isatty():
        sys.stderr.write("\n")
    with atomic_write(out / "curves.csv") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([int(r[0]), int(r[1])] + [repr(float(v) + 0.0) for v in r[2:]])      # + 0.0: no "-0.0"
    a = np.array(rows, dtype=float)
    imax = float(np.max(a[:, cols.index("inertial")]))
    if imax > QUASI_STATIC_I:
        log.warning("the element test reached I = %.3g > %g (E_kin/E_el up to %.3g): not quasi-static; lower "
                    "ElementTest.rate", imax, QUASI_STATIC_I, float(np.max(a[:, cols.index("E_ratio")])))
    return {c: a[:, i] for i, c in enumerate(cols)}


def run(test: ElementTest, out, progress: Optional[Callable] = _terminal_progress) -> dict:
    """Preparation and loading into the folder ``out`` (prep_particles.csv, curves.csv)."""
    sim = prepare(test, out, progress)
    return load(test, sim, out, progress)
