"""Scene files (TOML) → a validated, frozen :class:`Scene`.

The format is documented in ``docs/scenes.md`` (the contract is ``SCHEMA.md`` of the reference
scenes, copied in ``demos/scenes/``). Every check happens here, before any computation: an
unknown key, a wrong type or an out-of-range value raises :class:`SceneError` naming the key, the
value and the allowed range.

Public API
----------
``load_scene(path) -> Scene``                          read a TOML file (particle files relative to it)
``scene_from_dict(d, base_dir=".", source=None)``      the same from a dict built in code
``Scene.to_dict(particle_file=None) -> dict``          the resolved scene (every default filled in), TOML-ready
``Scene.with_steps(n) -> Scene``                       the same scene run for n steps
``Scene.particles``                                    a :class:`dem.state.ParticleState` (built and checked)

Order of the work in :func:`scene_from_dict`:

1. every table: unknown keys, types, ranges, choices, required keys, species names;
2. the particles: read the file (columns, numbers) or draw the generated sizes;
3. checks that need particle sizes and masses: periodic axes long enough for the neighbour search,
   an ``[[interactions]]`` entry for every species pair that can touch, dt ≤ t_c/10 per pair;
4. generated particles only: random placement and velocities (``dem.generate``);
5. checks that need positions: no wall overlap, inside the domain, no particle overlap
   (tolerance 1 % of the diameter; for the event engine none beyond round-off).

``scene.engine = "event"`` (event-driven hard spheres, :mod:`dem.event`) takes its own keys: the
run is ``run.duration`` (no time step, steps or skin) with the TC model's ``run.t_c``, the series
is given by ``output.series_interval``, and an interaction may carry an ``event`` table with the
collision rule's restitutions (docs/scenes.md, section "The event engine").
"""
from __future__ import annotations

import copy
import csv
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from dem import generate
from dem.errors import SceneError
from dem.validate import (array_of, as_table, as_tables, boolean, check_keys, choice, fmt, in_range, integer,
                          non_negative, positive, require, species_name, string, vector)
from dem.generate import PLACEMENTS, SIZE_DISTRIBUTIONS, VELOCITY_KINDS, PeriodicBox
from dem.species import reduced_mass, stiffness_damping_from, time_step_limit_time
from dem.state import ParticleState


@dataclass(frozen=True)
class Species:
    name: str
    density: float  # [mass / length^3] (3D) or [mass / length^2] (2D, unit thickness)


@dataclass(frozen=True)
class NormalLaw:
    """Normal contact law of one species pair (docs/contact-laws.md).

    ``law = "linear"``: f = k δ + γ δ̇. Given either as (stiffness k, damping γ) — constants for every
    particle pair of these species — or as (restitution r, contact_time t_c), in which case k and γ
    are resolved per particle pair from its own reduced mass: k = k_per_meff · m_eff,
    γ = gamma_per_meff · m_eff (``dem.species.stiffness_damping_from``).

    ``law = "hertz"``: f = K δ^{3/2} + D √(m_eff K √δ) δ̇ with a restitution independent of the
    impact speed; K = ``stiffness`` [force/length^{3/2}], or K = (4/3) E* √R* from
    ``youngs_modulus`` E and ``poisson_ratio`` ν (one material: E* = E/(2(1 − ν²))).

    ``law = "luding"``: the hysteretic elasto-plastic adhesive law with k1, k2_max, kc
    [force/length], phi_f [-] and damping γ [force/velocity].
    """
    law: str                      # "linear", "hertz" or "luding"
    stiffness: Optional[float]    # linear: k [force / length]; hertz: K [force / length^{3/2}]
    damping: Optional[float]      # linear, luding: γ [force / velocity]
    restitution: Optional[float]  # linear as (r, t_c); hertz
    contact_time: Optional[float]
    youngs_modulus: Optional[float] = None   # hertz [force / length²]
    poisson_ratio: Optional[float] = None    # hertz [-]
    k1: Optional[float] = None               # luding: loading stiffness
    k2_max: Optional[float] = None           # luding: un/reloading stiffness at δ_max ≥ δ*
    kc: Optional[float] = None               # luding: adhesion stiffness
    phi_f: Optional[float] = None            # luding: plasticity depth (fraction of a12)

    @property
    def effective_modulus(self) -> Optional[float]:
        """Hertz from (E, ν): E* = E/(2(1 − ν²)) for two bodies of this material (a wall too)."""
        if self.youngs_modulus is None:
            return None
        return self.youngs_modulus / (2.0 * (1.0 - self.poisson_ratio ** 2))

    def stiffness_damping(self, m_eff: float) -> tuple[float, float]:
        """(k, γ) for a contact of reduced mass m_eff (a wall contact: m_eff = particle mass);
        luding: (k2_max, γ), the stiffest branch."""
        if self.law == "luding":
            return self.k2_max, self.damping
        if self.stiffness is not None:
            return self.stiffness, self.damping
        return stiffness_damping_from(self.restitution, self.contact_time, m_eff)

    def contact_time_limit(self, m_eff: float) -> float:
        """The contact time the dt check uses for reduced mass m_eff [time].

        (k, γ) given: ``dem.species.time_step_limit_time`` (t_c = π/ω, or π/ω0 for an over-damped
        contact, which has no t_c); (r, t_c) given: t_c itself, the same for every m_eff.
        """
        if self.law == "luding":
            return time_step_limit_time(self.k2_max, self.damping, m_eff)
        if self.stiffness is not None:
            return time_step_limit_time(self.stiffness, self.damping, m_eff)
        return self.contact_time


@dataclass(frozen=True)
class TangentialLaw:
    """Linear sliding spring + dashpot with a Coulomb cap |f_t| ≤ μ |f_n| (LAMMPS gran/hooke/history).

    ``friction`` is the dynamic coefficient μ_d; ``static_friction`` μ_s ≥ μ_d (default μ_d) is
    the limit a sticking contact must exceed to start sliding. ``mindlin``: the Hertz–Mindlin
    spring k_t = 8 G* √(R* δ) with γ_t from the normal restitution (needs a hertz normal law given
    by youngs_modulus and poisson_ratio); stiffness and damping are then not given (None).
    The same table type serves rolling (k_r, γ_r, μ_r) and torsion (k_o, γ_o, μ_o).
    """
    stiffness: Optional[float]  # k_t [force / length]
    damping: Optional[float]    # γ_t [force / velocity]
    friction: float             # μ_d [-]
    static_friction: Optional[float] = None  # μ_s [-]; None: = friction
    mindlin: bool = False

    @property
    def mu_s(self) -> float:
        return self.friction if self.static_friction is None else self.static_friction


@dataclass(frozen=True)
class EventLaw:
    """Collision rule of one species pair in the event engine (validation case 15).

    ``restitution``: normal restitution r in (0, 1], or None to take it from the ``normal`` law
    (its restitution, or for (k, γ) the restitution r = exp(−η π/ω) of each colliding pair's
    reduced mass). ``tangential_restitution``: β in [−1, 1] (−1 smooth, +1 perfectly rough).
    """
    restitution: Optional[float]
    tangential_restitution: float


@dataclass(frozen=True)
class Interaction:
    species: tuple[str, str]
    normal: Optional[NormalLaw]           # None only in event scenes whose event table gives r
    tangential: Optional[TangentialLaw] = None
    event: Optional[EventLaw] = None      # event scenes only (always resolved there)
    rolling: Optional[TangentialLaw] = None   # rolling resistance (stiffness, damping, friction)
    torsion: Optional[TangentialLaw] = None   # torsion resistance


@dataclass(frozen=True)
class Wall:
    """Infinite plane; particles live on the side the unit normal points to."""
    kind: str                             # "plane"
    point: tuple[float, ...]              # a point of the plane at t = 0 (dimension entries)
    normal: tuple[float, ...]             # unit normal (normalised by the loader)
    species: str
    velocity: tuple[float, ...]           # prescribed velocity (zeros when absent)


@dataclass(frozen=True)
class RunSpec:
    dt: Optional[float]        # soft engine time step (None for the event engine)
    steps: Optional[int]       # number of steps (resolved from duration / dt when duration is given);
                               # event engine: an optional cap on the number of events (None)
    duration: Optional[float]  # as given (None when steps was given); required by the event engine
    skin: Optional[float]      # Verlet-list skin [length] (None for the event engine)
    t_c: float = 0.0           # event engine: TC-model time [time], 0 = off
    neighbor_method: str = "auto"  # soft engine: "auto", "cells", "hgrid" or "brute" (dem.neighbors)


@dataclass(frozen=True)
class OutputSpec:
    series_every: Optional[int]  # steps between series rows (resolved from series_interval if
                                 # given); None for the event engine (rows every series_interval)
    series_interval: Optional[float]
    snapshots_every: int       # 0 = none
    checkpoint_every: int      # 0 = only at the end


@dataclass(frozen=True)
class Scene:
    name: str
    dimension: int                      # 2 or 3
    engine: str                         # "soft" or "event"
    seed: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    periodic: tuple[bool, ...]
    gravity: tuple[float, ...]
    species: tuple[Species, ...]
    interactions: tuple[Interaction, ...]
    walls: tuple[Wall, ...]
    run: RunSpec
    output: OutputSpec
    particles: "object"                 # dem.state.ParticleState, positions always (N, 3)
    particles_spec: dict = field(default_factory=dict)  # the [particles] table as given (resolved)
    source: Optional[str] = None        # path of the scene file, if any

    def species_index(self, name: str) -> int:
        for k, s in enumerate(self.species):
            if s.name == name:
                return k
        raise SceneError(f"species '{name}' is not defined (defined: {[s.name for s in self.species]})")

    def interaction_for(self, a: str, b: str) -> Optional[Interaction]:
        """The [[interactions]] entry of the species pair (a, b) in either order, or None."""
        for inter in self.interactions:
            if {a, b} == set(inter.species):
                return inter
        return None

    def with_steps(self, n: int) -> "Scene":
        """The same scene run for ``n`` steps (run.duration becomes None; particles are copied).

        Event engine: ``n`` events at most, within run.duration (which is kept); the cap is not
        part of the scene file (``to_dict`` does not write it)."""
        n = integer(n, "run.steps", minimum=0)
        if self.engine == "event":
            return dataclasses.replace(self, run=dataclasses.replace(self.run, steps=n),
                                       particles=self.particles.copy())
        return dataclasses.replace(self, run=dataclasses.replace(self.run, steps=n, duration=None),
                                   particles=self.particles.copy())

    def to_dict(self, particle_file: Optional[str] = None) -> dict:
        """The resolved scene as plain Python values, ready for ``tomli_w.dumps``.

        Every default is filled in; ``scene_from_dict(scene.to_dict(), base_dir)`` gives the same
        scene with the same particles. A file-based ``[particles]`` table stores the file as an
        absolute path, or as ``particle_file`` when given (a path relative to the folder the dict
        will be loaded from, e.g. a copy of the file in a run's output folder). Generated particles
        keep their generation keys: the seed regenerates them bit for bit.
        """
        d: dict[str, Any] = {
            "scene": {"name": self.name, "dimension": self.dimension, "engine": self.engine,
                      "seed": self.seed},
            "domain": {"lower": list(self.lower), "upper": list(self.upper),
                       "periodic": list(self.periodic), "gravity": list(self.gravity)},
            "species": [{"name": s.name, "density": s.density} for s in self.species],
        }
        particles = copy.deepcopy(self.particles_spec)
        if particle_file is not None:
            if "file" not in particles:
                raise SceneError("Scene.to_dict(particle_file=...) needs a file-based [particles] "
                                 "table; this scene's particles are generated")
            particles["file"] = str(particle_file)
        d["particles"] = particles
        if self.walls:
            d["walls"] = [{"kind": w.kind, "point": list(w.point), "normal": list(w.normal),
                           "species": w.species, "velocity": list(w.velocity)} for w in self.walls]
        if self.interactions:
            d["interactions"] = [_interaction_to_dict(i) for i in self.interactions]
        if self.engine == "event":
            run: dict[str, Any] = {"duration": self.run.duration, "t_c": self.run.t_c}
        else:
            run = {"dt": self.run.dt}
            if self.run.duration is not None:
                run["duration"] = self.run.duration
            else:
                run["steps"] = self.run.steps
            run["skin"] = self.run.skin
            run["neighbor_method"] = self.run.neighbor_method
        d["run"] = run
        out: dict[str, Any] = {}
        if self.output.series_interval is not None:
            out["series_interval"] = self.output.series_interval
        else:
            out["series_every"] = self.output.series_every
        out["snapshots_every"] = self.output.snapshots_every
        out["checkpoint_every"] = self.output.checkpoint_every
        d["output"] = out
        return d


def _interaction_to_dict(inter: Interaction) -> dict:
    d: dict[str, Any] = {"species": list(inter.species)}
    n = inter.normal
    if n is not None:
        normal: dict[str, Any] = {"law": n.law}
        if n.law == "hertz":
            if n.stiffness is not None:
                normal.update(stiffness=n.stiffness)
            else:
                normal.update(youngs_modulus=n.youngs_modulus, poisson_ratio=n.poisson_ratio)
            normal.update(restitution=n.restitution)
        elif n.law == "luding":
            normal.update(k1=n.k1, k2_max=n.k2_max, kc=n.kc, phi_f=n.phi_f, damping=n.damping)
        elif n.stiffness is not None:
            normal.update(stiffness=n.stiffness, damping=n.damping)
        else:
            normal.update(restitution=n.restitution, contact_time=n.contact_time)
        d["normal"] = normal
    if inter.event is not None:
        ev: dict[str, Any] = {}
        if inter.event.restitution is not None:
            ev["restitution"] = inter.event.restitution
        ev["tangential_restitution"] = inter.event.tangential_restitution
        d["event"] = ev
    for name in ("tangential", "rolling", "torsion"):
        t = getattr(inter, name)
        if t is None:
            continue
        if t.mindlin:
            td: dict[str, Any] = {"mindlin": True, "friction": t.friction}
        else:
            td = {"stiffness": t.stiffness, "damping": t.damping, "friction": t.friction}
        if t.static_friction is not None:
            td["static_friction"] = t.static_friction
        d[name] = td
    return d


# ----------------------------------------------------------------------------------------------
# Vocabulary of the format
# ----------------------------------------------------------------------------------------------

TOP_KEYS = ("scene", "domain", "species", "particles", "walls", "interactions", "run", "output")
TOP_REQUIRED = ("scene", "domain", "species", "particles", "run")
SCENE_KEYS = ("name", "dimension", "engine", "seed")
DOMAIN_KEYS = ("lower", "upper", "periodic", "gravity")
SPECIES_KEYS = ("name", "density")
WALL_KEYS = ("kind", "point", "normal", "species", "velocity")
INTERACTION_KEYS = ("species", "normal", "tangential", "rolling", "torsion")
EVENT_INTERACTION_KEYS = ("species", "normal", "event")
EVENT_LAW_KEYS = ("restitution", "tangential_restitution")
NORMAL_LINEAR_KEYS = ("law", "stiffness", "damping", "restitution", "contact_time")
TANGENTIAL_KEYS = ("stiffness", "damping", "friction", "static_friction", "mindlin")
RESISTANCE_KEYS = ("stiffness", "damping", "friction", "static_friction")
NORMAL_HERTZ_KEYS = ("law", "stiffness", "youngs_modulus", "poisson_ratio", "restitution")
NORMAL_LUDING_KEYS = ("law", "k1", "k2_max", "kc", "phi_f", "damping")
RUN_KEYS = ("dt", "steps", "duration", "skin", "neighbor_method")
EVENT_RUN_KEYS = ("duration", "t_c")
OUTPUT_KEYS = ("series_every", "series_interval", "snapshots_every", "checkpoint_every")
PARTICLE_FILE_KEYS = ("file", "species", "diameter")
PARTICLE_GENERATED_KEYS = ("count", "size", "placement", "velocity", "species")

ENGINES = ("soft", "event")
#: in the schema, not available in this version
PLANNED_ENGINES = ()
NORMAL_LAWS = ("linear", "hertz", "luding")
PLANNED_NORMAL_LAWS = ()
PLANNED_INTERACTION_TABLES = ()
#: sliding, rolling and torsion springs: the run is refused when ω·dt > SPRING_STEP_LIMIT (ω the
#: spring's frequency on the lightest pair; velocity Verlet is unstable at ω·dt ≥ 2)
SPRING_STEP_LIMIT = 1.0
#: Hertz: the run is refused when dt > RAYLEIGH_FRACTION · t_R (Rayleigh time of the smallest
#: particle; validation case 35 quotes dt = 0.1–0.3 t_R as common practice, we refuse above 0.3)
RAYLEIGH_FRACTION = 0.3
#: Hertz given as a stiffness K (no E, ν, so no Rayleigh time): dt ≤ t_c/10 of the fastest collision
#: a run accepts, the one whose δ_max reaches HERTZ_OVERLAP_LIMIT of the radius (a run stops there)
HERTZ_OVERLAP_LIMIT = 0.5
WALL_KINDS = ("plane",)

#: allowed overlap (particle–particle, particle–wall, particle–domain face) as a fraction of the
#: (smaller) diameter
OVERLAP_TOLERANCE = 0.01
#: the event engine's hard spheres must not overlap: only round-off (e.g. of positions printed with
#: 12 digits) is accepted, as a fraction of the (smaller) diameter
EVENT_OVERLAP_TOLERANCE = 1.0e-9
#: the run is refused when dt > t_c · DT_FRACTION for a pair that can touch
DT_FRACTION = 0.1
#: largest η·dt (η = γ/(2 m_eff)) accepted: beyond it the restitution of a strongly damped contact
#: is off by more than 1 % even at a favourable contact phase (r = 0.01 needs dt ≤ t_c/92). The
#: error also depends on where in a step the contact starts and ends: averaged over phases it is
#: -1 % for r = 0.1 at t_c/50 (η·dt = 0.046), up to 9 % at the worst phase (docs/performance.md)
DAMPING_STEP_LIMIT = 0.05
#: default skin as a fraction of the largest diameter
DEFAULT_SKIN_FRACTION = 0.1
#: default output.series_every = max(1, steps // DEFAULT_SERIES_ROWS)
DEFAULT_SERIES_ROWS = 100

_AXES = "xyz"

# ----------------------------------------------------------------------------------------------
# Tables
# ----------------------------------------------------------------------------------------------

def _parse_scene(t: Any, source: Optional[str]) -> tuple[str, int, str, int]:
    t = as_table(t, "scene")
    check_keys(t, "scene", SCENE_KEYS)
    dim = integer(require(t, "scene", "dimension", "2 for disks or 3 for spheres"), "scene.dimension")
    if dim not in (2, 3):
        raise SceneError(f"scene.dimension = {dim} is not allowed; allowed: 2 (disks in the x-y "
                         f"plane), 3 (spheres)")
    engine = choice(t.get("engine", "soft"), "scene.engine", ENGINES, PLANNED_ENGINES)
    seed = integer(t.get("seed", 0), "scene.seed", minimum=0)
    default_name = Path(source).stem if source else "scene"
    name = string(t.get("name", default_name), "scene.name")
    return name, dim, engine, seed


def _parse_domain(t: Any, dim: int):
    t = as_table(t, "domain")
    check_keys(t, "domain", DOMAIN_KEYS)
    what = f"an array of {dim} numbers"
    lower = vector(require(t, "domain", "lower", what), "domain.lower", dim)
    upper = vector(require(t, "domain", "upper", what), "domain.upper", dim)
    for a in range(dim):
        if not upper[a] > lower[a]:
            raise SceneError(f"domain.upper[{a}] = {fmt(upper[a])} is not greater than "
                             f"domain.lower[{a}] = {fmt(lower[a])}; each axis needs lower < upper")
    periodic = tuple(boolean(x, f"domain.periodic[{i}]") for i, x in enumerate(
        array_of(t.get("periodic", [False] * dim), "domain.periodic", dim,
               f"booleans (one per axis, dimension = {dim})")))
    gravity = vector(t.get("gravity", [0.0] * dim), "domain.gravity", dim)
    return lower, upper, periodic, gravity


def _parse_species(v: Any) -> tuple[Species, ...]:
    tables = as_tables(v, "species")
    if not tables:
        raise SceneError("species = [] defines no species; at least one [[species]] table is needed")
    out: list[Species] = []
    for i, t in enumerate(tables):
        key = f"species[{i}]"
        check_keys(t, key, SPECIES_KEYS)
        name = string(require(t, key, "name", "a string"), f"{key}.name")
        if not name:
            raise SceneError(f'{key}.name = "" is empty; a species needs a name')
        for j, s in enumerate(out):
            if s.name == name:
                raise SceneError(f"{key}.name = {fmt(name)} is a duplicate of species[{j}].name; "
                                 f"species names must be unique")
        density = positive(require(t, key, "density", "a number > 0"), f"{key}.density")
        out.append(Species(name, density))
    return tuple(out)


def _parse_walls(v: Any, dim: int, periodic: tuple, names: list[str]) -> tuple[Wall, ...]:
    out = []
    for i, t in enumerate(as_tables(v, "walls")):
        key = f"walls[{i}]"
        check_keys(t, key, WALL_KEYS)
        kind = choice(t.get("kind", "plane"), f"{key}.kind", WALL_KINDS)
        vec = f"an array of {dim} numbers"
        point = vector(require(t, key, "point", vec), f"{key}.point", dim)
        normal = vector(require(t, key, "normal", vec), f"{key}.normal", dim)
        norm = math.sqrt(sum(c * c for c in normal))
        if norm == 0.0:
            raise SceneError(f"{key}.normal = {fmt(normal)} is the zero vector; a wall normal must "
                             f"be non-zero (it points to the side where the particles are)")
        for a in range(dim):
            if periodic[a] and normal[a] != 0.0:
                raise SceneError(f"{key}.normal = {fmt(normal)} has a non-zero component along the "
                                 f"periodic axis {_AXES[a]} (domain.periodic[{a}] = true): a wall across "
                                 f"a periodic axis is not allowed; make the axis non-periodic or the "
                                 f"normal perpendicular to it")
        if abs(norm - 1.0) > 4.0 * np.finfo(float).eps:
            normal = tuple(c / norm for c in normal)
        species = species_name(require(t, key, "species", "a species name"), f"{key}.species", names)
        velocity = vector(t.get("velocity", [0.0] * dim), f"{key}.velocity", dim)
        out.append(Wall(kind, point, normal, species, velocity))
    return tuple(out)


def _parse_hertz(t: dict, key: str) -> NormalLaw:
    check_keys(t, key, NORMAL_HERTZ_KEYS, context=' with law = "hertz"')
    r = in_range(require(t, key, "restitution", "a number in (0, 1]"), f"{key}.restitution",
                  lo=0.0, hi=1.0, lo_closed=False)
    given = tuple(k for k in ("stiffness", "youngs_modulus", "poisson_ratio") if k in t)
    if given == ("stiffness",):
        return NormalLaw("hertz", positive(t["stiffness"], f"{key}.stiffness"), None, r, None)
    if given == ("youngs_modulus", "poisson_ratio"):
        e = positive(t["youngs_modulus"], f"{key}.youngs_modulus")
        nu = in_range(t["poisson_ratio"], f"{key}.poisson_ratio", lo=-1.0, hi=0.5, lo_closed=False,
                       hi_closed=False)
        return NormalLaw("hertz", None, None, r, None, youngs_modulus=e, poisson_ratio=nu)
    raise SceneError(f"{key} = {fmt(t)}: a hertz normal law must be given as exactly one of "
                     f"stiffness (f = K δ^(3/2)) or (youngs_modulus, poisson_ratio); given: "
                     f"({', '.join(given) if given else 'none of them'})")


def _parse_luding(t: dict, key: str) -> NormalLaw:
    check_keys(t, key, NORMAL_LUDING_KEYS, context=' with law = "luding"')
    k1 = positive(require(t, key, "k1", "a number > 0"), f"{key}.k1")
    k2 = positive(require(t, key, "k2_max", "a number ≥ k1"), f"{key}.k2_max")
    if k2 < k1:
        raise SceneError(f"{key}.k2_max = {fmt(t['k2_max'])} is smaller than {key}.k1 = {fmt(t['k1'])}; "
                         f"allowed: k2_max ≥ k1 (k1/k2_max in (0, 1]; k2_max = k1 is elastic)")
    kc = non_negative(require(t, key, "kc", "a number ≥ 0"), f"{key}.kc")
    phi = in_range(require(t, key, "phi_f", "a number in (0, 1)"), f"{key}.phi_f", lo=0.0, hi=1.0,
                    lo_closed=False, hi_closed=False)
    g = non_negative(t.get("damping", 0.0), f"{key}.damping")
    return NormalLaw("luding", None, g, None, None, k1=k1, k2_max=k2, kc=kc, phi_f=phi)


def _parse_normal(v: Any, key: str) -> NormalLaw:
    t = as_table(v, key)
    law = choice(t.get("law", "linear"), f"{key}.law", NORMAL_LAWS, PLANNED_NORMAL_LAWS,
                  " (the law is in the scene schema, its contact force is not in this version)")
    if law == "hertz":
        return _parse_hertz(t, key)
    if law == "luding":
        return _parse_luding(t, key)
    check_keys(t, key, NORMAL_LINEAR_KEYS, context=' with law = "linear"')
    given = tuple(k for k in NORMAL_LINEAR_KEYS[1:] if k in t)
    if given == ("stiffness", "damping"):
        k = positive(t["stiffness"], f"{key}.stiffness")
        g = non_negative(t["damping"], f"{key}.damping")
        return NormalLaw(law, k, g, None, None)
    if given == ("restitution", "contact_time"):
        r = in_range(t["restitution"], f"{key}.restitution", lo=0.0, hi=1.0, lo_closed=False)
        tc = positive(t["contact_time"], f"{key}.contact_time")
        return NormalLaw(law, None, None, r, tc)
    raise SceneError(f"{key} = {fmt(t)}: a linear normal law must be given as exactly one of "
                     f"(stiffness, damping) or (restitution, contact_time); given: "
                     f"({', '.join(given) if given else 'none of them'})")


def _parse_tangential(v: Any, key: str, keys: tuple = TANGENTIAL_KEYS,
                      normal: Optional[NormalLaw] = None) -> TangentialLaw:
    t = as_table(v, key)
    check_keys(t, key, keys)
    mu = non_negative(require(t, key, "friction", "a number ≥ 0"), f"{key}.friction")
    mus = None
    if "static_friction" in t:
        mus = non_negative(t["static_friction"], f"{key}.static_friction")
        if mus < mu:
            raise SceneError(f"{key}.static_friction = {fmt(t['static_friction'])} is smaller than "
                             f"{key}.friction = {fmt(t['friction'])} (the dynamic coefficient); "
                             f"allowed: static_friction ≥ friction")
    if "mindlin" in t and boolean(t["mindlin"], f"{key}.mindlin"):
        for k in ("stiffness", "damping"):
            if k in t:
                raise SceneError(f"{key}.{k} = {fmt(t[k])} is not taken with {key}.mindlin = true (the "
                                 f"Hertz–Mindlin spring k_t = 8 G* √(R* δ) and its damping follow from "
                                 f"the normal law's youngs_modulus, poisson_ratio and restitution); "
                                 f"remove {key}.{k}")
        if normal is None or normal.law != "hertz" or normal.youngs_modulus is None:
            raise SceneError(f"{key}.mindlin = true needs a hertz normal law given by youngs_modulus "
                             f"and poisson_ratio (G* comes from them); the normal law here is "
                             f"{fmt(normal.law if normal else None)}"
                             + ("" if normal is None or normal.law != "hertz" else " given by stiffness"))
        return TangentialLaw(None, None, mu, mus, True)
    k = positive(require(t, key, "stiffness", "a number > 0"), f"{key}.stiffness")
    g = non_negative(t.get("damping", 0.0), f"{key}.damping")
    return TangentialLaw(k, g, mu, mus)


def _parse_event_law(v: Any, key: str) -> EventLaw:
    t = as_table(v, key)
    check_keys(t, key, EVENT_LAW_KEYS)
    r = None
    if "restitution" in t:
        r = in_range(t["restitution"], f"{key}.restitution", lo=0.0, hi=1.0, lo_closed=False)
    beta = in_range(t.get("tangential_restitution", -1.0), f"{key}.tangential_restitution",
                     lo=-1.0, hi=1.0)
    return EventLaw(r, beta)


def _parse_interactions(v: Any, names: list[str], engine: str = "soft") -> tuple[Interaction, ...]:
    out: list[Interaction] = []
    seen: dict[frozenset, int] = {}
    for i, t in enumerate(as_tables(v, "interactions")):
        key = f"interactions[{i}]"
        if engine == "event":
            for table in ("rolling", "torsion"):
                if table in t:
                    raise SceneError(f"{key}.{table} = {fmt(t[table])}: the event engine's collisions "
                                     f"are instantaneous and have no {table} resistance "
                                     f"(scene.engine = \"event\"); remove {key}.{table}")
        for planned in PLANNED_INTERACTION_TABLES:
            if planned in t:
                raise SceneError(f"{key}.{planned} = {fmt(t[planned])} is not available yet in this "
                                 f"version ({planned} resistance is in the scene schema, its torque is "
                                 f"not in this version); allowed tables: normal, tangential")
        if engine == "event":
            if "tangential" in t:
                raise SceneError(
                    f"{key}.tangential = {fmt(t['tangential'])}: the event engine's collisions are "
                    f"instantaneous, a sliding spring has no meaning there (scene.engine = \"event\"); "
                    f"give the tangential restitution β in [-1, 1] as {key}.event = "
                    f"{{ tangential_restitution = ... }} and remove {key}.tangential")
            check_keys(t, key, EVENT_INTERACTION_KEYS, context=' with scene.engine = "event"')
        else:
            if "event" in t:
                raise SceneError(
                    f"{key}.event = {fmt(t['event'])} is read by the event engine only "
                    f"(scene.engine = \"event\"); the soft engine's collisions follow {key}.normal "
                    f"(and {key}.tangential)")
            check_keys(t, key, INTERACTION_KEYS)
        pair = array_of(require(t, key, "species", "an array of 2 species names"), f"{key}.species",
                      2, "species names")
        pair = tuple(species_name(s, f"{key}.species[{j}]", names) for j, s in enumerate(pair))
        fs = frozenset(pair)
        if fs in seen:
            raise SceneError(f"{key}.species = {fmt(pair)} duplicates interactions[{seen[fs]}] (the "
                             f"order of the pair does not matter); give each species pair once")
        seen[fs] = i
        if engine == "event":
            event = _parse_event_law(t.get("event", {}), f"{key}.event")
            if event.restitution is None and "normal" not in t:
                raise SceneError(f"missing required key {key}.normal or {key}.event.restitution (the "
                                 f"event engine takes the normal restitution r from the event table, "
                                 f"or from the normal law)")
            normal = _parse_normal(t["normal"], f"{key}.normal") if "normal" in t else None
            if normal is not None and normal.law != "linear":
                raise SceneError(f"{key}.normal.law = {fmt(normal.law)}: the event engine takes the "
                                 f"restitution of a linear law, or {key}.event.restitution; allowed "
                                 f"here: law = \"linear\" (or give event.restitution and drop normal)")
            out.append(Interaction(pair, normal, None, event))
            continue
        normal = _parse_normal(require(t, key, "normal", "an inline table, e.g. { law = \"linear\", "
                                                          "stiffness = ..., damping = ... }"),
                               f"{key}.normal")
        tangential = (_parse_tangential(t["tangential"], f"{key}.tangential", normal=normal)
                      if "tangential" in t else None)
        rolling = (_parse_tangential(t["rolling"], f"{key}.rolling", RESISTANCE_KEYS)
                   if "rolling" in t else None)
        torsion = (_parse_tangential(t["torsion"], f"{key}.torsion", RESISTANCE_KEYS)
                   if "torsion" in t else None)
        out.append(Interaction(pair, normal, tangential, rolling=rolling, torsion=torsion))
    return tuple(out)


def _check_one_normal_law(interactions) -> None:
    """The kernels compile one normal law per scene (a scene pays only for the law it uses)."""
    laws = {}
    for i, inter in enumerate(interactions):
        if inter.normal is not None:
            laws.setdefault(inter.normal.law, i)
    mind = [i for i, it in enumerate(interactions) if it.tangential is not None and it.tangential.mindlin]
    lin = [i for i, it in enumerate(interactions) if it.tangential is not None and not it.tangential.mindlin]
    if mind and lin:
        raise SceneError(f"interactions[{mind[0]}].tangential.mindlin = true but interactions[{lin[0]}]"
                         f".tangential is a linear spring: one scene takes one sliding spring law "
                         f"(allowed: mindlin = true in every tangential table, or in none)")
    if len(laws) > 1:
        a, b = sorted(laws.items(), key=lambda kv: kv[1])[:2]
        raise SceneError(f"interactions[{b[1]}].normal.law = {fmt(b[0])} differs from "
                         f"interactions[{a[1]}].normal.law = {fmt(a[0])}: one scene takes one normal "
                         f"law for all its species pairs (allowed: the same law in every interaction)")


#: run.neighbor_method: neighbour-search methods (docs/neighbors.md); the same as dem.neighbors.METHODS
NEIGHBOR_METHODS = ("auto", "cells", "hgrid", "brute")


def _parse_run(v: Any, engine: str) -> tuple[float, int, Optional[float], Optional[float], str]:
    t = as_table(v, "run")
    check_keys(t, "run", RUN_KEYS)
    dt = positive(require(t, "run", "dt", f"the {engine} engine's time step, a number > 0"), "run.dt")
    if "steps" in t and "duration" in t:
        raise SceneError(f"run.steps = {fmt(t['steps'])} and run.duration = {fmt(t['duration'])} "
                         f"are both given; give exactly one of them")
    if "steps" in t:
        steps, duration = integer(t["steps"], "run.steps", minimum=0), None
    elif "duration" in t:
        duration = positive(t["duration"], "run.duration")
        steps = int(round(duration / dt))
    else:
        raise SceneError("missing required key run.steps or run.duration (give exactly one: steps an "
                         "integer ≥ 0, or duration a number > 0, with steps = round(duration / dt))")
    skin = positive(t["skin"], "run.skin") if "skin" in t else None
    method = choice(t.get("neighbor_method", "auto"), "run.neighbor_method", NEIGHBOR_METHODS)
    return dt, steps, duration, skin, method


def _parse_run_event(v: Any) -> tuple[float, float]:
    """[run] of the event engine: (duration, t_c)."""
    t = as_table(v, "run")
    soft_only = {"dt": "the soft engine's time step", "steps": "a number of time steps",
                 "skin": "the soft engine's neighbour-list skin",
                 "neighbor_method": "the soft engine's neighbour-list method"}
    for k, what in soft_only.items():
        if k in t:
            raise SceneError(f"run.{k} = {fmt(t[k])} is {what}; the event engine (scene.engine = "
                             f"\"event\") has none: its run is given by run.duration (and run.t_c "
                             f"for the TC model)")
    check_keys(t, "run", EVENT_RUN_KEYS, context=' with scene.engine = "event"')
    duration = positive(require(t, "run", "duration", "the simulated time of the event engine, a "
                                                        "number > 0"), "run.duration")
    t_c = non_negative(t.get("t_c", 0.0), "run.t_c")
    return duration, t_c


def _parse_output_event(v: Any, duration: float) -> OutputSpec:
    """[output] of the event engine: rows every series_interval (time); snapshots and checkpoints
    every so many events."""
    t = as_table(v, "output")
    if "series_every" in t:
        raise SceneError(f"output.series_every = {fmt(t['series_every'])} counts time steps, which the "
                         f"event engine (scene.engine = \"event\") has none of; give "
                         f"output.series_interval (time between rows)")
    check_keys(t, "output", ("series_interval", "snapshots_every", "checkpoint_every"),
                context=' with scene.engine = "event"')
    if "series_interval" in t:
        interval = positive(t["series_interval"], "output.series_interval")
    else:
        interval = duration / DEFAULT_SERIES_ROWS
    snapshots = integer(t.get("snapshots_every", 0), "output.snapshots_every", minimum=0)
    checkpoints = integer(t.get("checkpoint_every", 0), "output.checkpoint_every", minimum=0)
    return OutputSpec(None, interval, snapshots, checkpoints)


def _parse_output(v: Any, dt: float, steps: int) -> OutputSpec:
    t = as_table(v, "output")
    check_keys(t, "output", OUTPUT_KEYS)
    if "series_every" in t and "series_interval" in t:
        raise SceneError(f"output.series_every = {fmt(t['series_every'])} and output.series_interval = "
                         f"{fmt(t['series_interval'])} are both given; give at most one of them")
    interval = None
    if "series_every" in t:
        every = integer(t["series_every"], "output.series_every", minimum=1)
    elif "series_interval" in t:
        interval = positive(t["series_interval"], "output.series_interval")
        every = max(1, int(round(interval / dt)))
    else:
        every = max(1, steps // DEFAULT_SERIES_ROWS)
    snapshots = integer(t.get("snapshots_every", 0), "output.snapshots_every", minimum=0)
    checkpoints = integer(t.get("checkpoint_every", 0), "output.checkpoint_every", minimum=0)
    return OutputSpec(every, interval, snapshots, checkpoints)


def _default_species(t: dict, names: list[str], needed: bool) -> Optional[str]:
    """particles.species, resolved: given, or the only species; required when ``needed`` and
    more than one species is defined."""
    if "species" in t:
        return species_name(t["species"], "particles.species", names)
    if len(names) == 1:
        return names[0]
    if needed:
        raise SceneError(f"missing required key particles.species (the species of the particles; "
                         f"required because {len(names)} species are defined: "
                         f"{', '.join(fmt(n) for n in names)})")
    return None


def _parse_size(v: Any) -> dict:
    key = "particles.size"
    t = as_table(v, key)
    dist = choice(require(t, key, "distribution", f"one of {', '.join(SIZE_DISTRIBUTIONS)}"),
                   f"{key}.distribution", tuple(SIZE_DISTRIBUTIONS))
    allowed = ("distribution",) + SIZE_DISTRIBUTIONS[dist]
    check_keys(t, key, allowed, context=f' with distribution = "{dist}"')
    for k in SIZE_DISTRIBUTIONS[dist]:
        require(t, key, k, f'needed by distribution = "{dist}"')
    out: dict[str, Any] = {"distribution": dist}
    if dist == "mono":
        out["diameter"] = positive(t["diameter"], f"{key}.diameter")
    elif dist == "bidisperse":
        dd = array_of(t["diameters"], f"{key}.diameters", 2, "diameters")
        out["diameters"] = [positive(x, f"{key}.diameters[{i}]") for i, x in enumerate(dd)]
        ff = array_of(t["number_fractions"], f"{key}.number_fractions", 2, "number fractions")
        fr = [in_range(x, f"{key}.number_fractions[{i}]", lo=0.0, hi=1.0) for i, x in enumerate(ff)]
        if abs(fr[0] + fr[1] - 1.0) > 1e-9:
            raise SceneError(f"{key}.number_fractions = {fmt(fr)} must sum to 1 (sum = {fr[0] + fr[1]!r})")
        out["number_fractions"] = fr
    elif dist in ("uniform-size", "uniform-volume"):
        lo = positive(t["min"], f"{key}.min")
        hi = positive(t["max"], f"{key}.max")
        if not hi > lo:
            raise SceneError(f"{key}.max = {fmt(hi)} must be greater than {key}.min = {fmt(lo)}")
        out.update(min=lo, max=hi)
    else:  # lognormal
        out["median"] = positive(t["median"], f"{key}.median")
        out["sigma"] = positive(t["sigma"], f"{key}.sigma")
    return out


def _parse_velocity(v: Any, count: int) -> dict:
    key = "particles.velocity"
    t = as_table(v, key)
    kind = choice(require(t, key, "kind", "\"maxwell\" or \"rest\""), f"{key}.kind", tuple(VELOCITY_KINDS))
    check_keys(t, key, ("kind",) + VELOCITY_KINDS[kind], context=f' with kind = "{kind}"')
    if kind == "rest":
        return {"kind": "rest"}
    rms = positive(require(t, key, "rms", "a number > 0"), f"{key}.rms")
    if count < 2:
        raise SceneError(f"{key} = {fmt(t)} needs particles.count ≥ 2 (given {count}): one particle "
                         f"with zero total momentum is at rest")
    return {"kind": "maxwell", "rms": rms}


def _parse_particles(v: Any, names: list[str], base_dir: Path) -> dict:
    """The resolved [particles] table (file path absolute, defaults filled in)."""
    t = as_table(v, "particles")
    if "file" in t and "count" in t:
        raise SceneError(f"particles.file = {fmt(t['file'])} and particles.count = {fmt(t['count'])} "
                         f"are both given: particles are either read from a file or generated")
    if "file" in t:
        check_keys(t, "particles", PARTICLE_FILE_KEYS, context=" with particles.file")
        given = string(t["file"], "particles.file")
        path = Path(given).expanduser()
        if not path.is_absolute():
            path = Path(base_dir) / path
        path = path.resolve()
        if not path.is_file():
            raise SceneError(f"particles.file = {fmt(given)} does not exist (looked for {path}; a "
                             f"relative path is relative to the scene file)")
        spec: dict[str, Any] = {"file": str(path)}
        sp = _default_species(t, names, needed=False)
        if sp is not None:
            spec["species"] = sp
        if "diameter" in t:
            spec["diameter"] = positive(t["diameter"], "particles.diameter")
        return spec
    if "count" in t:
        check_keys(t, "particles", PARTICLE_GENERATED_KEYS, context=" with particles.count")
        count = integer(t["count"], "particles.count", minimum=1)
        size = _parse_size(require(t, "particles", "size",
                                    'an inline table, e.g. { distribution = "mono", diameter = 1.0 }'))
        placement = choice(t.get("placement", "random"), "particles.placement", PLACEMENTS)
        velocity = _parse_velocity(t.get("velocity", {"kind": "rest"}), count)
        species = _default_species(t, names, needed=True)
        return {"count": count, "size": size, "placement": placement, "velocity": velocity,
                "species": species}
    raise SceneError("missing required key particles.file or particles.count (the particles are "
                     "read from a CSV file, or generated from count, size, placement, velocity)")


# ----------------------------------------------------------------------------------------------
# Particle files
# ----------------------------------------------------------------------------------------------

def particle_file_columns(dimension: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) column names of a particle file in ``dimension``."""
    if dimension == 3:
        return ("x", "y", "z"), ("id", "vx", "vy", "vz", "wx", "wy", "wz", "diameter", "species")
    return ("x", "y"), ("id", "vx", "vy", "wz", "diameter", "species")


@dataclass
class _Rows:
    ids: Optional[np.ndarray]
    x: np.ndarray
    v: Optional[np.ndarray]
    omega: Optional[np.ndarray]
    diameter: np.ndarray
    species: np.ndarray
    lines: np.ndarray


def _read_particle_file(path: str, dim: int, names: list[str], default_species: Optional[str],
                        default_diameter: Optional[float]) -> _Rows:
    """Read and check a particle CSV: '#' comment lines, a header row, one row per particle.

    An empty ``diameter`` or ``species`` cell takes ``particles.diameter`` / ``particles.species``.
    """
    where = f"particles.file = {fmt(path)}"
    try:
        with open(path, newline="", encoding="utf-8") as f:
            text = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"{where} cannot be read as a UTF-8 text file: {e}") from e
    body = [(no, line) for no, line in enumerate(text, 1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not body:
        raise SceneError(f"{where} is empty: no header row and no particles (lines starting with "
                         f"'#' are comments)")
    records = list(csv.reader([line for _, line in body]))
    header = [h.strip() for h in records[0]]
    header_line = body[0][0]
    required, optional = particle_file_columns(dim)
    for col in header:
        if col not in required + optional:
            raise SceneError(f"{where}, line {header_line}: unknown column {fmt(col)}; allowed "
                             f"columns in {dim}D: {', '.join(required + optional)}")
        if header.count(col) > 1:
            raise SceneError(f"{where}, line {header_line}: column {fmt(col)} appears twice")
    for col in required:
        if col not in header:
            raise SceneError(f"{where}, line {header_line}: missing required column {fmt(col)} "
                             f"(required in {dim}D: {', '.join(required)})")
    rows = records[1:]
    if not rows:
        raise SceneError(f"{where} has a header row but no particle rows")
    lines = np.array([no for no, _ in body[1:]], dtype=np.int64)
    for r, line in zip(rows, lines):
        if len(r) != len(header):
            raise SceneError(f"{where}, line {line}: {len(r)} fields; the header has {len(header)} "
                             f"({', '.join(header)})")
    cells = {col: [r[c].strip() for r in rows] for c, col in enumerate(header)}

    def bad_cell(col: str, i: int, value: str, expected: str) -> SceneError:
        return SceneError(f"{where}, line {lines[i]}, column {col}: value {fmt(value)} is not "
                          f"{expected}")

    def numbers_of(col: str) -> np.ndarray:
        try:
            a = np.array(cells[col], dtype=np.float64)
        except ValueError:
            a = None
        if a is None or not np.all(np.isfinite(a)):
            for i, s in enumerate(cells[col]):
                try:
                    ok = math.isfinite(float(s))
                except ValueError:
                    ok = False
                if not ok:
                    raise bad_cell(col, i, s, "a finite number")
            a = np.array([float(s) for s in cells[col]], dtype=np.float64)
        return a

    def with_default(col: str, default, key: str) -> list:
        out = cells[col]
        if default is not None:
            out = [s if s else default for s in out]
        for i, s in enumerate(out):
            if s == "":
                raise SceneError(f"{where}, line {lines[i]}, column {col}: the cell is empty and "
                                 f"{key} is not given")
        return out

    n = len(rows)
    x = np.column_stack([numbers_of(c) for c in required])
    ids = None
    if "id" in cells:
        ids = np.empty(n, dtype=np.int64)
        for i, s in enumerate(cells["id"]):
            try:
                ids[i] = int(s)
            except ValueError:
                raise bad_cell("id", i, s, "an integer") from None
        uniq, first, counts = np.unique(ids, return_index=True, return_counts=True)
        if np.any(counts > 1):
            dup = uniq[counts > 1][0]
            at = lines[np.flatnonzero(ids == dup)[:2]]
            raise SceneError(f"{where}, column id: id {dup} appears more than once (lines {at[0]} "
                             f"and {at[1]}); particle ids must be unique")
    vel_cols = ("vx", "vy", "vz")[:dim]
    v = None
    if any(c in cells for c in vel_cols):
        v = np.column_stack([numbers_of(c) if c in cells else np.zeros(n) for c in vel_cols])
    omega = None
    spin_cols = ("wx", "wy", "wz") if dim == 3 else ("wz",)
    if any(c in cells for c in spin_cols):
        omega = np.zeros((n, 3))
        for c in spin_cols:
            if c in cells:
                omega[:, "xyz".index(c[1])] = numbers_of(c)
    if "diameter" in cells:
        cells["diameter"] = with_default("diameter", None if default_diameter is None
                                         else repr(default_diameter), "particles.diameter")
        diameter = numbers_of("diameter")
        bad = np.flatnonzero(diameter <= 0.0)
        if bad.size:
            raise bad_cell("diameter", bad[0], cells["diameter"][bad[0]], "a diameter > 0")
    elif default_diameter is not None:
        diameter = np.full(n, default_diameter)
    else:
        raise SceneError(f"missing required key particles.diameter (the file {path} has no diameter "
                         f"column)")
    index = {name: k for k, name in enumerate(names)}
    if "species" in cells:
        sp_names = with_default("species", default_species, "particles.species")
        species = np.empty(n, dtype=np.int32)
        for i, s in enumerate(sp_names):
            if s not in index:
                raise SceneError(f"{where}, line {lines[i]}, column species: {fmt(s)} is not a "
                                 f"defined species; defined: {', '.join(fmt(m) for m in names)}")
            species[i] = index[s]
    elif default_species is not None:
        species = np.full(n, index[default_species], dtype=np.int32)
    else:
        raise SceneError(f"missing required key particles.species (the file {path} has no species "
                         f"column and {len(names)} species are defined)")
    return _Rows(ids, x, v, omega, diameter, species, lines)


# ----------------------------------------------------------------------------------------------
# Checks that need particles
# ----------------------------------------------------------------------------------------------

def _check_periodic_lengths(lower, upper, periodic, dmax: float, skin: float, skin_given: bool) -> None:
    need = 2.0 * (dmax + skin)
    for a, per in enumerate(periodic):
        length = upper[a] - lower[a]
        if per and length < need:
            skin_text = "run.skin" if skin_given else "the default skin 0.1 · largest diameter"
            raise SceneError(
                f"domain.upper[{a}] - domain.lower[{a}] = {fmt(length)}: the periodic axis {_AXES[a]} "
                f"is shorter than 2 · (largest diameter + skin) = 2 · ({dmax!r} + {skin!r}) = "
                f"{need!r} ({skin_text}); the neighbour search needs it. Enlarge the domain along "
                f"{_AXES[a]} or make the axis non-periodic")


def _contact_pairs(state: ParticleState, names: list[str], walls: tuple[Wall, ...]):
    """Species pairs that can touch, with the smallest reduced mass of each and why they can.

    Yields (name_a, name_b, m_eff_min, reason). Particle pairs: every two species present, and a
    species with itself when it has at least two particles; m_eff from the lightest particles.
    Wall pairs: every wall species with every particle species; m_eff = lightest particle mass.
    """
    present = [int(s) for s in np.unique(state.species)]
    light: dict[int, np.ndarray] = {}
    for s in present:
        m = state.mass[state.species == s]
        light[s] = np.sort(np.partition(m, 1)[:2]) if m.size > 2 else np.sort(m)
    for i, s in enumerate(present):
        if light[s].size >= 2:
            yield (names[s], names[s], reduced_mass(float(light[s][0]), float(light[s][1])),
                   f"two particles of species {fmt(names[s])}")
        for s2 in present[i + 1:]:
            yield (names[s], names[s2], reduced_mass(float(light[s][0]), float(light[s2][0])),
                   f"particles of species {fmt(names[s])} and {fmt(names[s2])}")
    for w, wall in enumerate(walls):
        for s in present:
            yield (wall.species, names[s], float(light[s][0]),
                   f"walls[{w}] and particles of species {fmt(names[s])}")


def _check_interaction_entries(pairs, interactions) -> dict:
    """Every species pair that can touch has an [[interactions]] entry; returns pair → index."""
    index = {frozenset(inter.species): i for i, inter in enumerate(interactions)}
    for a, b, _, why in pairs:
        if frozenset((a, b)) not in index:
            raise SceneError(f"interactions: no entry for the species pair [{fmt(a)}, {fmt(b)}], "
                             f"which can touch ({why}); add an [[interactions]] table with species = "
                             f"[{fmt(a)}, {fmt(b)}]")
    return index


def _check_event_interactions(state, names, walls, interactions) -> None:
    """Event engine: an entry for every pair that can touch, and a rebound for each: a (k, γ)
    normal law that is over-damped at the smallest reduced mass of the pair has r = 0."""
    from dem.species import restitution_contact_time
    pairs = list(_contact_pairs(state, names, walls))
    index = _check_interaction_entries(pairs, interactions)
    for a, b, m_eff, why in pairs:
        i = index[frozenset((a, b))]
        inter = interactions[i]
        if inter.event.restitution is not None or inter.normal.stiffness is None:
            continue
        r, _ = restitution_contact_time(inter.normal.stiffness, inter.normal.damping, m_eff)
        if not r > 0.0:
            raise SceneError(
                f"interactions[{i}].normal = {{stiffness = {inter.normal.stiffness!r}, damping = "
                f"{inter.normal.damping!r}}} is over-damped for the pair [{fmt(a)}, {fmt(b)}] ({why}) at "
                f"m_eff = {m_eff!r}: restitution 0, no rebound, which the event engine cannot "
                f"run (inelastic collapse); give interactions[{i}].event.restitution in (0, 1]")


def _check_periodic_lengths_event(lower, upper, periodic, dmax: float) -> None:
    need = 2.0 * dmax
    for a, per in enumerate(periodic):
        length = upper[a] - lower[a]
        if per and length < need:
            raise SceneError(
                f"domain.upper[{a}] - domain.lower[{a}] = {fmt(length)}: the periodic axis {_AXES[a]} "
                f"is shorter than 2 · largest diameter = 2 · {dmax!r} = {need!r}, which the event "
                f"engine needs (a particle must not touch two images of another). Enlarge the domain "
                f"along {_AXES[a]} or make the axis non-periodic")


def rayleigh_time(radius: float, density: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """t_R = π a √(ρ/G)/(0.1631 ν + 0.8766), G = E/(2(1 + ν)) [time] (validation case 35)."""
    g = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius * math.sqrt(density / g) / (0.1631 * poisson_ratio + 0.8766)


#: ∫_0^1 dx/√(1 − x^{5/2}) · 2: t_c = HERTZ_TC_FACTOR δ_max/v (validation case 5)
HERTZ_TC_FACTOR = 2.94327


def _check_hertz_dt(state, names, pair, law: NormalLaw, i: int, m_eff: float, why: str, dt: float,
                    density: dict) -> None:
    present = [names.index(n) for n in pair if n in names and np.any(state.species == names.index(n))]
    if law.youngs_modulus is not None:
        t_r = min(rayleigh_time(float(state.radius[state.species == s].min()), density[names[s]],
                                law.youngs_modulus, law.poisson_ratio) for s in present)
        if dt > RAYLEIGH_FRACTION * t_r:
            raise SceneError(
                f"run.dt = {fmt(dt)} is larger than {RAYLEIGH_FRACTION} t_R = {RAYLEIGH_FRACTION * t_r!r} "
                f"for the pair [{fmt(pair[0])}, {fmt(pair[1])}] of interactions[{i}] ({why}): the "
                f"Rayleigh time of its smallest particle is t_R = π a √(ρ/G)/(0.1631 ν + 0.8766) = "
                f"{t_r!r}; allowed: run.dt ≤ {RAYLEIGH_FRACTION} t_R")
        return
    amax = max(float(state.radius[state.species == s].max()) for s in present)
    dlim = HERTZ_OVERLAP_LIMIT * amax
    tc = HERTZ_TC_FACTOR * math.sqrt(5.0 * m_eff / (4.0 * law.stiffness)) * dlim ** -0.25
    if dt > DT_FRACTION * tc:
        raise SceneError(
            f"run.dt = {fmt(dt)} is larger than t_c/10 = {DT_FRACTION * tc!r} for the hertz pair "
            f"[{fmt(pair[0])}, {fmt(pair[1])}] of interactions[{i}] ({why}): t_c = {tc!r} is the "
            f"duration of the fastest collision a run accepts (δ_max = {HERTZ_OVERLAP_LIMIT} a, where "
            f"a run stops) at m_eff = {m_eff!r}; allowed: run.dt ≤ t_c/10 (or give youngs_modulus "
            f"and poisson_ratio for the Rayleigh-time check)")


def _check_spring_dt(inter, i: int, pair, m_eff: float, why: str, dt: float, dimension: int) -> None:
    """Sliding, rolling and torsion springs: ω·dt ≤ SPRING_STEP_LIMIT with ω the spring's frequency
    on the lightest pair (velocity Verlet is unstable at ω·dt ≥ 2). Sliding: ω² = k_t (1 + q)/(q m_eff) (contact-point mass q/(1 + q) m_eff, validation
    case 8); rolling and torsion: ω² = (a'/a)² k/(q m_eff) (relative rotation of inertia q m_eff a²,
    lever a' = a for equal spheres, 2a at a wall); q = I/(m a²)."""
    from dem.state import INERTIA_FACTOR
    q = INERTIA_FACTOR[dimension]
    lever = 2.0 if why.startswith("walls[") else 1.0
    for name, law, w2 in (("tangential", inter.tangential, lambda k: k * (1 + q) / (q * m_eff)),
                          ("rolling", inter.rolling, lambda k: lever ** 2 * k / (q * m_eff)),
                          ("torsion", inter.torsion, lambda k: lever ** 2 * k / (q * m_eff))):
        if law is None or law.mindlin:
            continue
        w = math.sqrt(w2(law.stiffness))
        if w * dt > SPRING_STEP_LIMIT:
            raise SceneError(
                f"run.dt = {fmt(dt)} is too large for the {name} spring of the pair [{fmt(pair[0])}, "
                f"{fmt(pair[1])}] of interactions[{i}] ({why}; interactions[{i}].{name}.stiffness = "
                f"{law.stiffness!r}, m_eff = {m_eff!r}): ω·dt = {w * dt:.3g} with its frequency ω = {w!r}; "
                f"allowed: ω·dt ≤ {SPRING_STEP_LIMIT}, i.e. run.dt ≤ {SPRING_STEP_LIMIT / w!r} (or a softer "
                f"{name} spring; the integration is unstable at ω·dt ≥ 2)")


def _check_interactions_and_dt(state, names, walls, interactions, dt: float, species=()) -> None:
    pairs = list(_contact_pairs(state, names, walls))
    index = _check_interaction_entries(pairs, interactions)
    density = {s.name: s.density for s in species}
    for a, b, m_eff, why in pairs:
        i = index[frozenset((a, b))]
        law = interactions[i].normal
        _check_spring_dt(interactions[i], i, (a, b), m_eff, why, dt, state.dimension)
        if law.law == "hertz":
            _check_hertz_dt(state, names, (a, b), law, i, m_eff, why, dt, density)
            continue
        tc = law.contact_time_limit(m_eff)
        if dt > DT_FRACTION * tc:
            raise SceneError(
                f"run.dt = {fmt(dt)} is larger than t_c/10 = {DT_FRACTION * tc!r} for the pair "
                f"[{fmt(a)}, {fmt(b)}] of interactions[{i}] ({why}): t_c = {tc!r} at the smallest "
                f"reduced mass of the scene m_eff = {m_eff!r}; allowed: run.dt ≤ t_c/10")
        k, gamma = interactions[i].normal.stiffness_damping(m_eff)
        eta = gamma / (2.0 * m_eff)
        if eta * dt > DAMPING_STEP_LIMIT:
            raise SceneError(
                f"run.dt = {fmt(dt)} is too large for the damping of the pair [{fmt(a)}, {fmt(b)}] "
                f"of interactions[{i}] ({why}): η·dt = {eta * dt:.3g} with η = γ/(2 m_eff) = {eta!r}; "
                f"allowed: η·dt ≤ {DAMPING_STEP_LIMIT}, i.e. run.dt ≤ {DAMPING_STEP_LIMIT / eta!r} "
                f"(beyond it the restitution of strongly damped contacts is off by more than 1 %; "
                f"see docs/performance.md for the error against dt)")


def _check_inside_domain(state: ParticleState, lower, upper, periodic) -> None:
    dim = state.dimension
    r = state.radius
    tol = OVERLAP_TOLERANCE * 2.0 * r
    for a in range(dim):
        xa = state.x[:, a]
        if periodic[a]:
            bad = np.flatnonzero((xa < lower[a]) | (xa > upper[a]))
            rule = (f"the axis is periodic: allowed domain.lower[{a}] ≤ {_AXES[a]} ≤ domain.upper[{a}], "
                    f"[{lower[a]!r}, {upper[a]!r}]")
        else:
            bad = np.flatnonzero((xa - r < lower[a] - tol) | (xa + r > upper[a] + tol))
            rule = (f"the axis is not periodic: the whole particle must lie within "
                    f"[{lower[a]!r}, {upper[a]!r}] (to 1 % of its diameter)")
        if bad.size:
            i = bad[0]
            raise SceneError(f"particles: particle id {state.ids[i]} (diameter {2 * r[i]!r}) at "
                             f"{_AXES[a]} = {xa[i]!r} is outside the domain; {rule}; {bad.size} "
                             f"particle(s) outside along {_AXES[a]}")


def _check_wall_overlaps(state: ParticleState, walls: tuple[Wall, ...],
                         tolerance: float = OVERLAP_TOLERANCE, rule: str = "at most 1 % of its diameter") -> None:
    dim = state.dimension
    for w, wall in enumerate(walls):
        n = np.asarray(wall.normal)
        dist = (state.x[:, :dim] - np.asarray(wall.point)) @ n
        overlap = state.radius - dist
        bad = np.flatnonzero(overlap > tolerance * 2.0 * state.radius)
        if bad.size:
            i = bad[np.argmax(overlap[bad])]
            raise SceneError(f"particles: particle id {state.ids[i]} overlaps walls[{w}] by "
                             f"{overlap[i]:.6g} (distance of its centre from the plane {dist[i]:.6g}, "
                             f"radius {state.radius[i]!r}); allowed: {rule}, "
                             f"{tolerance * 2.0 * state.radius[i]:.6g}; {bad.size} particle(s) "
                             f"overlap this wall")


def _check_particle_overlaps(state: ParticleState, lower, upper, periodic,
                             tolerance: float = OVERLAP_TOLERANCE,
                             rule: str = "at most 1 % of the smaller diameter") -> None:
    """Pairs overlapping by more than 1 % of the smaller diameter, found with cKDTree.

    Runs after :func:`_check_inside_domain`: ``dem.generate.PeriodicBox`` needs the centres inside
    the domain along non-periodic axes, and handles mixed periodic / non-periodic axes. The
    particles are split into size classes (radius ratio 2) and each pair of classes is searched
    with the reach of its own two largest radii, so a wide size distribution (1:100) does not make
    every small particle a candidate partner of every small particle within 2 a_max.
    """
    if state.n < 2:
        return
    x = state.x[:, : state.dimension]
    r = state.radius
    box = PeriodicBox(lower, upper, periodic, 2.0 * float(r.max()))
    cls = np.floor(np.log2(r / r.min())).astype(np.int64)
    groups = [np.flatnonzero(cls == c) for c in np.unique(cls)]
    trees = [box.tree(x[g]) for g in groups]
    ii, jj = [], []
    for a, ga in enumerate(groups):
        for b in range(a, len(groups)):
            gb = groups[b]
            reach = float(r[ga].max() + r[gb].max())
            if a == b:
                pr = trees[a].query_pairs(reach, output_type="ndarray")
                ii.append(ga[pr[:, 0]])
                jj.append(ga[pr[:, 1]])
            else:
                m = trees[a].sparse_distance_matrix(trees[b], reach, output_type="ndarray")
                ii.append(ga[m["i"]])
                jj.append(gb[m["j"]])
    i = np.concatenate(ii)
    j = np.concatenate(jj)
    i, j = np.minimum(i, j), np.maximum(i, j)
    if len(i) == 0:
        return
    overlap = r[i] + r[j] - box.separation(x[i], x[j])
    allowed = tolerance * 2.0 * np.minimum(r[i], r[j])
    bad = np.flatnonzero(overlap > allowed)
    if bad.size:
        k = bad[np.argmax(overlap[bad])]
        a, b = i[k], j[k]
        raise SceneError(f"particles: particles id {state.ids[a]} and id {state.ids[b]} overlap by "
                         f"{overlap[k]:.6g} (diameters {2 * r[a]!r} and {2 * r[b]!r}); allowed: {rule}, "
                         f"{allowed[k]:.6g}; {bad.size} pair(s) overlap")


# ----------------------------------------------------------------------------------------------
# Entry points
# ----------------------------------------------------------------------------------------------

def scene_from_dict(d: dict, base_dir=".", source: Optional[str] = None) -> Scene:
    """Validate a scene given as a dict (the parsed TOML) and build its particles.

    ``base_dir``: the folder a relative ``particles.file`` is relative to. ``source``: the scene
    file's path (recorded in :attr:`Scene.source`; its stem is the default ``scene.name``).
    The dict is not modified. Raises :class:`SceneError` on the first problem found.
    """
    top = as_table(d, "the scene")
    check_keys(top, "", TOP_KEYS)
    for k in TOP_REQUIRED:
        require(top, "", k, f"the [{k}] table")
    name, dim, engine, seed = _parse_scene(top["scene"], source)
    lower, upper, periodic, gravity = _parse_domain(top["domain"], dim)
    species = _parse_species(top["species"])
    names = [s.name for s in species]
    walls = _parse_walls(top.get("walls", []), dim, periodic, names)
    interactions = _parse_interactions(top.get("interactions", []), names, engine)
    _check_one_normal_law(interactions)
    t_c = 0.0
    if engine == "event":
        dt, steps, skin = None, None, None
        neighbor_method = "auto"
        duration, t_c = _parse_run_event(top["run"])
        output = _parse_output_event(top.get("output", {}), duration)
    else:
        if isinstance(top["run"], dict) and "t_c" in top["run"]:
            raise SceneError(f"run.t_c = {fmt(top['run']['t_c'])} is the event engine's TC-model time "
                             f"(scene.engine = \"event\"); the soft engine's contact time comes from "
                             f"the normal law of each interaction")
        dt, steps, duration, skin, neighbor_method = _parse_run(top["run"], engine)
        output = _parse_output(top.get("output", {}), dt, steps)
    spec = _parse_particles(top["particles"], names, Path(base_dir))
    density = np.array([s.density for s in species])

    if "file" in spec:
        rows = _read_particle_file(spec["file"], dim, names, spec.get("species"), spec.get("diameter"))
        state = ParticleState.from_arrays(rows.x, 0.5 * rows.diameter, density[rows.species],
                                          rows.species, ids=rows.ids, v=rows.v, omega=rows.omega,
                                          dimension=dim)
    else:
        rng_size, rng_place, rng_velocity = generate.rng_streams(seed)
        diameter = generate.draw_diameters(spec["size"], spec["count"], dim, rng_size)
        sp = np.full(spec["count"], names.index(spec["species"]), dtype=np.int32)
        state = ParticleState.from_arrays(np.zeros((spec["count"], dim)), 0.5 * diameter,
                                          density[sp], sp, dimension=dim)

    dmax = 2.0 * float(state.radius.max())
    if engine == "event":
        _check_periodic_lengths_event(lower, upper, periodic, dmax)
        _check_event_interactions(state, names, walls, interactions)
    else:
        skin_given = skin is not None
        if skin is None:
            skin = DEFAULT_SKIN_FRACTION * dmax
        _check_periodic_lengths(lower, upper, periodic, dmax, skin, skin_given)
        _check_interactions_and_dt(state, names, walls, interactions, dt, species)

    if "count" in spec:
        state.x[:, :dim] = generate.place_random(2.0 * state.radius, dim, lower, upper, periodic,
                                                 [(w.point, w.normal) for w in walls], rng_place)
        state.v[:, :dim] = generate.draw_velocities(spec["velocity"], state.mass, dim, rng_velocity)

    if engine == "event":
        hard = (f"none: hard spheres (scene.engine = \"event\") must not overlap, only round-off up "
                f"to {EVENT_OVERLAP_TOLERANCE:g} of the diameter is accepted")
        _check_wall_overlaps(state, walls, EVENT_OVERLAP_TOLERANCE, hard)
        _check_inside_domain(state, lower, upper, periodic)
        _check_particle_overlaps(state, lower, upper, periodic, EVENT_OVERLAP_TOLERANCE,
                                 hard.replace("the diameter", "the smaller diameter"))
    else:
        _check_wall_overlaps(state, walls)
        _check_inside_domain(state, lower, upper, periodic)
        _check_particle_overlaps(state, lower, upper, periodic)

    return Scene(name=name, dimension=dim, engine=engine, seed=seed, lower=lower, upper=upper,
                 periodic=periodic, gravity=gravity, species=species, interactions=interactions,
                 walls=walls, run=RunSpec(dt, steps, duration, skin, t_c, neighbor_method), output=output,
                 particles=state, particles_spec=spec, source=source)


def load_scene(path) -> Scene:
    """Read a scene TOML file; a relative ``particles.file`` is relative to the scene file."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            d = tomllib.load(f)
    except FileNotFoundError:
        raise SceneError(f"scene file {str(p)!r} does not exist") from None
    except OSError as e:
        raise SceneError(f"scene file {str(p)!r} cannot be read: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene file {str(p)!r} is not valid TOML: {e}") from e
    return scene_from_dict(d, base_dir=p.resolve().parent, source=str(p.resolve()))
