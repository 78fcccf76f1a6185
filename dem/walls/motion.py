"""How a wall moves: fixed, translating, rotating about an axis, or servo-controlled to a force or
stress target. Every wall kind takes the same motion keys; the kernels move the geometry rows of
:mod:`dem.walls.geometry` (a point and a direction) with :func:`move`.

Keys of a ``[[walls]]`` table:

``velocity``          translation velocity u [length/time] (dimension entries; default zeros)
``angular_velocity``  Ω [1/time] (3D: 3 entries; 2D: one number, about z; default 0): the wall
                      turns rigidly about the axis through ``rotation_center`` along Ω
``rotation_center``   c0 [length] (default: the wall's ``point``); it moves with u
``cosine``            ``{ displacement = D, angular_frequency = ω }`` [length, 1/time]: an
                      added displacement D (1 − cos ωt)/2 (dimension entries), from 0 at t = 0 to D
                      at t = π/ω and back at 2π/ω — the lecture's bi-axial box top wall
                      z(t) = z_f + (z_0 − z_f)(1 + cos ωt)/2 is D = z_f − z_0
``servo``             ``{ force = F }`` or ``{ stress = σ, area = A }`` [force, force/area], with
                      ``gain`` G [length/(time·force)] and optionally ``max_speed`` v_max: the
                      wall moves along its normal n0 so that the load it carries reaches F = σ A;
                      or ``{ stress = σ, span = [i, j] }`` (3D: ``span = [[i, j], [k, l]]``): A is
                      the current distance between plane walls i and j (times that between k and l),
                      so the wall keeps its stress while the walls that bound it move (a bi-axial
                      box's side wall at constant stress)

Rigid motion (exact in t, never accumulated): with R(t) the rotation by |Ω| t about Ω/|Ω| and
b(t) = D (1 − cos ωt)/2 the cosine displacement (0 without ``cosine``),

    c(t) = c0 + u t + b(t),   p(t) = c(t) + R(t) (p0 − c0),   d(t) = R(t) d0        (point, direction)

and the wall's velocity at a point x of its surface is u + ḃ(t) + Ω × (x − c(t)),
ḃ = D ω sin(ωt)/2. A wall that does not
rotate keeps p(t) = p0 + u t + b(t). Servo (plane walls only; u ⟂ n0, no rotation, no cosine):
after every step the load P = Σ_i f_i·n0 the particles carry from the wall (their contact forces
along the normal, ≥ 0 when pressed) sets the wall's normal speed for the next step,

    v_n = clip(G (F − P), −v_max, v_max),   s ← s + v_n dt,   p(t) = p0 + u t + s n0

(with ``span``, F = σ A(t), A from the walls' positions at the start of the step)

(MercuryDPM's and YADE's stress-controlled walls are of this kind: the wall advances while the
packing carries less than the target and retreats while it carries more). s, v_n and P are the
wall's state, kept in checkpoints; P is summed over the particles in index order, so the wall
moves the same on any number of threads.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from dem.errors import SceneError
from dem.jit import INLINE, njit
from dem.validate import as_table, check_keys, fmt, positive, real, vector

from .geometry import G_D, G_P, NG

#: motion row of the kernels: u (3), Ω (3), c0 (3), rotating flag, servo flag, F, G, v_max, cosine
#: displacement D (3) and ω, the servo's stress σ and span walls i, j, k, l (−1: none), the time origin
#: t0 of the motion (0 for a scene's walls; the time of a change of motion, Simulation.set_wall_motion)
M_U, M_OMEGA, M_CENTER, M_ROT, M_SERVO, M_TARGET, M_GAIN, M_VMAX = 0, 3, 6, 9, 10, 11, 12, 13
M_COS, M_COSW, M_STRESS, M_SPAN, M_T0 = 14, 17, 18, 19, 23
NM = 24
#: servo state row: offset s along n0, normal speed v_n, last load P
S_OFF, S_VN, S_LOAD = 0, 1, 2
NS = 3
#: "no limit" for v_max (finite: the kernels assume no infinities)
NO_LIMIT = 1.0e300
KEYS = ("velocity", "angular_velocity", "rotation_center", "cosine", "servo")
SERVO_KEYS = ("force", "stress", "area", "span", "gain", "max_speed")
COSINE_KEYS = ("displacement", "angular_frequency")
_AXES = "xyz"


@dataclass(frozen=True)
class Servo:
    """Servo control of a plane wall to the load F = ``force`` (or ``stress`` × ``area``)."""
    force: Optional[float]       # F [force], or None when given as a stress
    stress: Optional[float]      # σ [force/area] (2D: force/length)
    area: Optional[float]        # A [area] (2D: length); None: the domain's cross-section
    gain: float                  # G [length/(time·force)]
    max_speed: Optional[float]   # v_max [length/time]; None: no limit
    load: Optional[float] = None  # the target F [force], resolved by the loader (force or σ A)
    span: Optional[tuple] = None  # ((i, j),) or ((i, j), (k, l)): A(t) from these walls' distances

    def resolved(self, default_area: Optional[float], key: str) -> "Servo":
        """This servo with its target load F (``stress`` × ``area``, or the domain's cross-section
        perpendicular to the wall's axis-aligned normal when no area is given)."""
        if self.force is not None:
            return replace(self, load=self.force)
        if self.span is not None:
            return replace(self, load=0.0)
        area = self.area if self.area is not None else default_area
        if area is None:
            raise SceneError(f"{key}.servo = {{stress = {self.stress!r}}} needs {key}.servo.area: the wall's "
                             f"normal is not along an axis, so the domain gives no cross-section")
        return replace(self, load=self.stress * area)

    def to_dict(self) -> dict:
        d = {"force": self.force} if self.force is not None else {"stress": self.stress}
        if self.area is not None:
            d["area"] = self.area
        if self.span is not None:
            d["span"] = list(self.span[0]) if len(self.span) == 1 else [list(p) for p in self.span]
        d["gain"] = self.gain
        if self.max_speed is not None:
            d["max_speed"] = self.max_speed
        return d


@dataclass(frozen=True)
class Motion:
    velocity: tuple = (0.0, 0.0, 0.0)            # u (dimension entries)
    angular_velocity: tuple = (0.0, 0.0, 0.0)    # Ω (3 entries; 2D: (0, 0, ω))
    rotation_center: Optional[tuple] = None      # c0 (dimension entries); None: the wall's point
    servo: Optional[Servo] = None
    dimension: int = field(default=3, compare=False)
    cosine: Optional[tuple] = None               # (D (dimension entries), ω) or None

    @property
    def rotating(self) -> bool:
        return any(c != 0.0 for c in self.angular_velocity)

    @property
    def kind(self) -> str:
        """fixed, translating, rotating or servo."""
        if self.servo is not None:
            return "servo"
        if self.rotating:
            return "rotating"
        if self.cosine is not None:
            return "cosine"
        return "translating" if any(c != 0.0 for c in self.velocity) else "fixed"

    @classmethod
    def parse(cls, t: dict, key: str, dim: int) -> "Motion":
        u = vector(t.get("velocity", [0.0] * dim), f"{key}.velocity", dim)
        if "angular_velocity" in t:
            if dim == 3:
                om = vector(t["angular_velocity"], f"{key}.angular_velocity", 3)
            else:
                om = (0.0, 0.0, real(t["angular_velocity"], f"{key}.angular_velocity"))
        else:
            om = (0.0, 0.0, 0.0)
        center = None
        if "rotation_center" in t:
            center = vector(t["rotation_center"], f"{key}.rotation_center", dim)
        servo = None
        if "servo" in t:
            servo = _parse_servo(t["servo"], f"{key}.servo", dim)
        cos = None
        if "cosine" in t:
            ct = as_table(t["cosine"], f"{key}.cosine")
            check_keys(ct, f"{key}.cosine", COSINE_KEYS)
            for k in COSINE_KEYS:
                if k not in ct:
                    raise SceneError(f"missing required key {key}.cosine.{k} (the cosine motion "
                                     f"D (1 − cos ωt)/2 needs displacement D [length, {dim} numbers] and "
                                     f"angular_frequency ω [1/time, > 0])")
            cos = (vector(ct["displacement"], f"{key}.cosine.displacement", dim),
                   positive(ct["angular_frequency"], f"{key}.cosine.angular_frequency"))
            if servo is not None:
                raise SceneError(f"{key}.cosine and {key}.servo are both given: a servo-controlled wall "
                                 f"moves by its load only")
        return cls(u, om, center, servo, dim, cos)

    def check_for(self, key: str, kind: str, direction: tuple, periodic: tuple, dim: int) -> None:
        """(direction: the wall's normal or axis, as many entries as it has.) What a wall of this kind may do: servo only for planes (along the normal, no rotation,
        no velocity along the normal); with periodic axes, rotation only about the wall's own
        direction (a plate spinning about its normal, a cylinder about its axis), which keeps the
        wall out of the periodic directions."""
        d = np.zeros(3)
        d[:len(direction)] = direction
        om = np.asarray(self.angular_velocity, dtype=float)
        if self.servo is not None:
            if kind != "plane":
                raise SceneError(f"{key}.servo = {fmt(self.servo.to_dict())}: only plane walls can be "
                                 f"servo-controlled (a plane moves along its normal); this wall's kind is "
                                 f"{fmt(kind)}")
            if self.rotating:
                raise SceneError(f"{key}.angular_velocity = {fmt(list(self.angular_velocity))} and {key}.servo "
                                 f"are both given: a servo-controlled wall moves along its normal only")
            u3 = np.zeros(3)
            u3[:dim] = self.velocity
            un = float(u3 @ d)
            if abs(un) > 1e-12 * max(1.0, float(np.linalg.norm(self.velocity))):
                raise SceneError(f"{key}.velocity = {fmt(list(self.velocity))} has a component {fmt(un)} along the "
                                 f"wall's normal, which the servo sets ({key}.servo); allowed: a velocity "
                                 f"perpendicular to the normal (a shear)")
        if self.rotating and any(periodic):
            cross = np.cross(om, d)
            if np.linalg.norm(cross) > 1e-12 * np.linalg.norm(om):
                axes = ", ".join(_AXES[a] for a in range(dim) if periodic[a])
                raise SceneError(f"{key}.angular_velocity = {fmt(self.angular_velocity[:3] if dim == 3 else self.angular_velocity[2])} "
                                 f"turns the wall out of its plane while the domain is periodic along {axes}: "
                                 f"with periodic axes a wall may only spin about its own "
                                 f"{'normal' if kind == 'plane' else 'axis'} ({fmt(list(direction))})")

    def check_event(self, key: str, kind: str, direction: tuple, dim: int) -> None:
        """The event engine predicts collisions in closed form: no servo, and rotation only about
        the wall's own direction (the surface moves, the wall stays in place)."""
        if self.cosine is not None:
            raise SceneError(f"{key}.cosine: the event engine (scene.engine = \"event\") moves walls at constant "
                             f"velocity only; use the soft engine for a cosine motion")
        if self.servo is not None:
            raise SceneError(f"{key}.servo: the event engine (scene.engine = \"event\") has no servo-controlled "
                             f"walls (the wall's motion depends on the forces, which hard spheres do not have)")
        if self.rotating:
            d = np.zeros(3)
            d[:len(direction)] = direction
            if np.linalg.norm(np.cross(np.asarray(self.angular_velocity, float), d)) > \
                    1e-12 * np.linalg.norm(self.angular_velocity):
                raise SceneError(f"{key}.angular_velocity = {fmt(list(self.angular_velocity))}: the event "
                                 f"engine takes walls that spin about their own {'normal' if kind == 'plane' else 'axis'} "
                                 f"only (the collision time with a turning wall has no closed form)")

    def to_dict(self) -> dict:
        dim = self.dimension
        d: dict = {"velocity": list(self.velocity)}
        if self.cosine is not None:
            d["cosine"] = {"displacement": list(self.cosine[0]), "angular_frequency": self.cosine[1]}
        if self.rotating:
            d["angular_velocity"] = list(self.angular_velocity) if dim == 3 else self.angular_velocity[2]
            if self.rotation_center is not None:
                d["rotation_center"] = list(self.rotation_center)
        if self.servo is not None:
            d["servo"] = self.servo.to_dict()
        return d

    def resolved(self, default_area: Optional[float], key: str) -> "Motion":
        if self.servo is None:
            return self
        return replace(self, servo=self.servo.resolved(default_area, key))

    def kernel_row(self, point, pad3) -> np.ndarray:
        m = np.zeros(NM)
        m[M_U:M_U + 3] = pad3(self.velocity)
        m[M_OMEGA:M_OMEGA + 3] = self.angular_velocity
        m[M_CENTER:M_CENTER + 3] = pad3(self.rotation_center if self.rotation_center is not None else point)
        m[M_ROT] = 1.0 if self.rotating else 0.0
        m[M_SPAN:M_SPAN + 4] = -1.0
        if self.cosine is not None:
            m[M_COS:M_COS + 3] = pad3(self.cosine[0])
            m[M_COSW] = self.cosine[1]
        if self.servo is not None:
            m[M_SERVO] = 1.0
            m[M_TARGET] = self.servo.load
            m[M_GAIN] = self.servo.gain
            m[M_VMAX] = self.servo.max_speed if self.servo.max_speed is not None else NO_LIMIT
            if self.servo.span is not None:
                m[M_STRESS] = self.servo.stress
                for k, (a, b) in enumerate(self.servo.span):
                    m[M_SPAN + 2 * k] = a
                    m[M_SPAN + 2 * k + 1] = b
        return m


class Moving:
    """What every wall kind's class takes from its ``motion``."""

    def lammps_motion(self, label: str, rid: str, point, num) -> tuple:
        """(variable lines, region keywords) that move a LAMMPS region as this wall moves: ``move``
        by the displacement u t, ``rotate`` by |Ω| t about the axis Ω through c0 (LAMMPS rotates about
        its point, then translates: c0 + R(t)(x − c0) + u t, as :func:`move`). A servo has none."""
        m = self.motion
        if m.servo is not None:
            raise ValueError(f"{label}: a servo-controlled wall cannot be exported; LAMMPS has no wall that "
                             f"moves to hold a load (fix wall/gran and wall/gran/region move by prescribed "
                             f"motion only)")
        lines, words = [], []
        u = [0.0, 0.0, 0.0]
        u[:len(m.velocity)] = m.velocity
        D = [0.0, 0.0, 0.0]
        if m.cosine is not None:
            D[:len(m.cosine[0])] = m.cosine[0]
        if any(c != 0.0 for c in u) or any(c != 0.0 for c in D):
            names = []
            for a in range(3):
                if u[a] == 0.0 and D[a] == 0.0:
                    names.append("NULL")
                    continue
                terms = []
                if u[a] != 0.0:
                    terms.append(f"{num(u[a])}*step*dt")
                if D[a] != 0.0:           # the cosine displacement D (1 − cos ωt)/2
                    terms.append(f"{num(D[a])}*0.5*(1.0-cos({num(m.cosine[1])}*step*dt))")
                lines.append(f"variable        {rid}_d{_AXES[a]} equal {'+'.join(terms)}")
                names.append(f"v_{rid}_d{_AXES[a]}")
            words.append("move " + " ".join(names))
        if m.rotating:
            om = np.asarray(m.angular_velocity, dtype=float)
            w = float(np.linalg.norm(om))
            c = [0.0, 0.0, 0.0]
            c0 = m.rotation_center if m.rotation_center is not None else point
            c[:len(c0)] = c0
            lines.append(f"variable        {rid}_th equal {num(w)}*step*dt")
            words.append(f"rotate v_{rid}_th {num(c[0])} {num(c[1])} {num(c[2])} "
                         + " ".join(num(x / w) for x in om))
        return lines, " ".join(words)

    @property
    def velocity(self) -> tuple:
        """The translation velocity."""
        return self.motion.velocity


def _parse_servo(v, key: str, dim: int) -> Servo:
    t = as_table(v, key)
    check_keys(t, key, SERVO_KEYS)
    given = [k for k in ("force", "stress") if k in t]
    if len(given) != 1:
        raise SceneError(f"{key} = {fmt(t)}: give exactly one of force (the load the wall carries) or "
                         f"stress (load per area); given: ({', '.join(given) if given else 'none of them'})")
    force = positive(t["force"], f"{key}.force") if "force" in t else None
    stress = positive(t["stress"], f"{key}.stress") if "stress" in t else None
    area = None
    if "area" in t:
        if force is not None:
            raise SceneError(f"{key}.area = {fmt(t['area'])} is read with {key}.stress only; with "
                             f"{key}.force remove it")
        area = positive(t["area"], f"{key}.area")
    span = None
    if "span" in t:
        if stress is None or area is not None:
            raise SceneError(f"{key}.span = {fmt(t['span'])} gives the area of {key}.stress; give it with "
                             f"stress and without area")
        span = _parse_span(t["span"], f"{key}.span", dim)
    if "gain" not in t:
        raise SceneError(f"missing required key {key}.gain (the wall's speed per unit load error, "
                         f"[length/(time·force)], a number > 0)")
    gain = positive(t["gain"], f"{key}.gain")
    vmax = positive(t["max_speed"], f"{key}.max_speed") if "max_speed" in t else None
    return Servo(force, stress, area, gain, vmax, span=span)


def _parse_span(v, key: str, dim: int) -> tuple:
    """``[i, j]`` (2D) or ``[[i, j], [k, l]]`` (3D): pairs of wall indices (checked against the walls
    by :func:`check_spans`)."""
    need = "[i, j] (two wall indices)" if dim == 2 else "[[i, j], [k, l]] (two pairs of wall indices)"
    pairs = [v] if dim == 2 else v
    if not (isinstance(pairs, list) and len(pairs) == dim - 1
            and all(isinstance(p, list) and len(p) == 2 and all(isinstance(k, int) and not isinstance(k, bool)
                                                                 and k >= 0 for k in p) for p in pairs)):
        raise SceneError(f"{key} = {fmt(v)} must be {need} in {dim}D")
    return tuple(tuple(p) for p in pairs)


def check_spans(walls) -> None:
    """Every servo span names two other plane walls with parallel normals (the distance between
    them is the side of the area)."""
    for w, wall in enumerate(walls):
        sv = wall.motion.servo
        if sv is None or sv.span is None:
            continue
        key = f"walls[{w}].servo.span"
        for a, b in sv.span:
            for k in (a, b):
                if k >= len(walls) or k == w:
                    raise SceneError(f"{key} names wall {k}: allowed: the index of another wall, 0 … "
                                     f"{len(walls) - 1} except {w}")
                if walls[k].kind != "plane":
                    raise SceneError(f"{key} names wall {k} of kind {fmt(walls[k].kind)}: allowed: plane walls")
            na, nb = np.asarray(walls[a].normal, float), np.asarray(walls[b].normal, float)
            if abs(abs(float(na @ nb)) - 1.0) > 1e-9:
                raise SceneError(f"{key} = [{a}, {b}]: the two walls' normals {fmt(list(walls[a].normal))} and "
                                 f"{fmt(list(walls[b].normal))} are not parallel, so they have no distance")


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def turn(k0, k1, k2, c, s, u0, u1, u2):
    """Rodrigues: u turned by the angle with cosine c and sine s about the unit axis k."""
    kd = k0 * u0 + k1 * u1 + k2 * u2
    return (u0 * c + (k1 * u2 - k2 * u1) * s + k0 * kd * (1.0 - c),
            u1 * c + (k2 * u0 - k0 * u2) * s + k1 * kd * (1.0 - c),
            u2 * c + (k0 * u1 - k1 * u0) * s + k2 * kd * (1.0 - c))


@njit(**INLINE)
def move(g0, mot, sv, t, g, wv):
    """The walls' geometry rows g (from their rows g0 at t = 0) and translation velocities wv at
    time t, each by its motion (the module docstring): fixed and translating walls p0 + u t (the
    direction kept), rotating walls the rigid motion about c(t), servo walls p0 + u t + s n0
    with velocity u + v_n n0."""
    tg = t
    for w in range(g0.shape[0]):
        t = tg - mot[w, M_T0]
        for c in range(NG):
            g[w, c] = g0[w, c]
        for c in range(3):
            wv[w, c] = mot[w, M_U + c]
        b0 = b1 = b2 = 0.0
        om_c = mot[w, M_COSW]
        if om_c != 0.0:
            h = 0.5 * (1.0 - np.cos(om_c * t))
            hd = 0.5 * om_c * np.sin(om_c * t)
            b0 = mot[w, M_COS] * h
            b1 = mot[w, M_COS + 1] * h
            b2 = mot[w, M_COS + 2] * h
            wv[w, 0] += mot[w, M_COS] * hd
            wv[w, 1] += mot[w, M_COS + 1] * hd
            wv[w, 2] += mot[w, M_COS + 2] * hd
        if mot[w, M_ROT] != 0.0:
            o0 = mot[w, M_OMEGA]
            o1 = mot[w, M_OMEGA + 1]
            o2 = mot[w, M_OMEGA + 2]
            om = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
            k0 = o0 / om
            k1 = o1 / om
            k2 = o2 / om
            cs = np.cos(om * t)
            sn = np.sin(om * t)
            q0 = g0[w, G_P] - mot[w, M_CENTER]
            q1 = g0[w, G_P + 1] - mot[w, M_CENTER + 1]
            q2 = g0[w, G_P + 2] - mot[w, M_CENTER + 2]
            r0, r1, r2 = turn(k0, k1, k2, cs, sn, q0, q1, q2)
            g[w, G_P] = mot[w, M_CENTER] + mot[w, M_U] * t + b0 + r0
            g[w, G_P + 1] = mot[w, M_CENTER + 1] + mot[w, M_U + 1] * t + b1 + r1
            g[w, G_P + 2] = mot[w, M_CENTER + 2] + mot[w, M_U + 2] * t + b2 + r2
            d0, d1, d2 = turn(k0, k1, k2, cs, sn, g0[w, G_D], g0[w, G_D + 1], g0[w, G_D + 2])
            g[w, G_D] = d0
            g[w, G_D + 1] = d1
            g[w, G_D + 2] = d2
        else:
            g[w, G_P] = g0[w, G_P] + mot[w, M_U] * t + b0
            g[w, G_P + 1] = g0[w, G_P + 1] + mot[w, M_U + 1] * t + b1
            g[w, G_P + 2] = g0[w, G_P + 2] + mot[w, M_U + 2] * t + b2
            if mot[w, M_SERVO] != 0.0:
                for c in range(3):
                    g[w, G_P + c] += sv[w, S_OFF] * g0[w, G_D + c]
                    wv[w, c] += sv[w, S_VN] * g0[w, G_D + c]


@njit(**INLINE)
def surface_velocity(mot, wv, w, t, c0, c1, c2):
    """The velocity of wall w at the point c of its surface at time t: u (+ v_n n0 for a servo
    wall), plus Ω × (c − c(t)) for a rotating wall."""
    u0 = wv[w, 0]
    u1 = wv[w, 1]
    u2 = wv[w, 2]
    if mot[w, M_ROT] != 0.0:
        t = t - mot[w, M_T0]
        h = 0.5 * (1.0 - np.cos(mot[w, M_COSW] * t))
        r0 = c0 - (mot[w, M_CENTER] + mot[w, M_U] * t + mot[w, M_COS] * h)
        r1 = c1 - (mot[w, M_CENTER + 1] + mot[w, M_U + 1] * t + mot[w, M_COS + 1] * h)
        r2 = c2 - (mot[w, M_CENTER + 2] + mot[w, M_U + 2] * t + mot[w, M_COS + 2] * h)
        o0 = mot[w, M_OMEGA]
        o1 = mot[w, M_OMEGA + 1]
        o2 = mot[w, M_OMEGA + 2]
        u0 += o1 * r2 - o2 * r1
        u1 += o2 * r0 - o0 * r2
        u2 += o0 * r1 - o1 * r0
    return u0, u1, u2


@njit(**INLINE)
def _distance(g, a, b):
    """|(p_a − p_b)·n_a| of plane walls a and b (geometry rows g)."""
    d = 0.0
    for c in range(3):
        d += (g[a, G_P + c] - g[b, G_P + c]) * g[a, G_D + c]
    return abs(d)


@njit(**INLINE)
def servo_target(mot, g, w):
    """Servo wall w's target load: F, or σ A(t) with A the distance of its span walls (times the
    second pair's) in the geometry rows g."""
    if mot[w, M_SPAN] < 0.0:
        return mot[w, M_TARGET]
    area = _distance(g, int(mot[w, M_SPAN]), int(mot[w, M_SPAN + 1]))
    if mot[w, M_SPAN + 2] >= 0.0:
        area *= _distance(g, int(mot[w, M_SPAN + 2]), int(mot[w, M_SPAN + 3]))
    return mot[w, M_STRESS] * area


@njit(**INLINE)
def servo_step(mot, sv, wload, dt, g):
    """After a step: each servo wall's load P = Σ_i wload[w, i] (index order), its normal speed
    v_n = clip(G (F − P), ±v_max) and its offset s += v_n dt; F from :func:`servo_target` with the
    walls' geometry rows g of the step just done."""
    for w in range(mot.shape[0]):
        if mot[w, M_SERVO] != 0.0:
            p = 0.0
            for i in range(wload.shape[1]):
                p += wload[w, i]
            vn = mot[w, M_GAIN] * (servo_target(mot, g, w) - p)
            vmax = mot[w, M_VMAX]
            if vn > vmax:
                vn = vmax
            elif vn < -vmax:
                vn = -vmax
            sv[w, S_LOAD] = p
            sv[w, S_VN] = vn
            sv[w, S_OFF] += vn * dt


def has_servo(walls) -> bool:
    return any(w.motion.servo is not None for w in walls)
