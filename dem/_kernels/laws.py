"""The contact laws inside the kernels: dispatch on the one compile-time value, the scene's
:class:`~dem.laws.lawset.LawSet`.

Every function here takes ``law`` (a LawSet, whose Numba type carries the laws) as its first
argument and is resolved while the calling kernel is compiled (``numba.extending.overload``):
only the law a scene uses is typed and compiled, the calls go straight to the law modules' own
njit functions (:mod:`dem.laws.linear`, ``hertz``, ``luding``, ``sliding``, ``mindlin``,
``rolling``, ``torsion``), and the constants (history columns, which parts exist) are closure
constants that Numba prunes branches on. What a kernel may ask:

=================================  ===========================================================
``rotation(law)``                  rotation is integrated, tangential history kept (bool)
``linear_family(law)``             the staged SIMD pair loop applies (linear normal law, at
                                   most the linear sliding spring)
``history_width(law)``             columns of a contact's history row (int)
``normal_force(law, prm, h, ...)`` (f_n, f_y): the normal force and the force the Coulomb
                                   limits use; updates the law's history (δ_max)
``friction(law, prm, h, ...)``     the sliding force and the rolling + torsion torque on i;
                                   updates the springs and sliding flags in h
``normal_energy`` / ``spring_energy``  elastic energies of one contact
=================================  ===========================================================
"""
from numba.extending import overload

from dem.jit import INLINE, njit
from dem.laws import hertz, linear, luding, mindlin, rolling, sliding, torsion
from dem.laws.sliding import MU, MU_S

#: width of a force buffer row: force (3), torque factor (3), δ/2, rolling + torsion torque on i (3)
OUTW = 10
#: the JIT options of the dispatch implementations (those of the kernels' inlined helpers)
_OPTS = INLINE
_NORMAL = {"linear": linear, "hertz": hertz, "luding": luding}


def _laws(law):
    return law.laws


def _column(laws, name, default=-1):
    c = laws.layout.get(name)
    return default if c is None else c[0]


def rotation(law):
    """Whether rotation is integrated (some sliding, rolling or torsion part)."""


def linear_family(law):
    """Whether the scene runs the staged SIMD pair loop (linear, at most linear sliding)."""


def history_width(law):
    """Columns of a contact's history row."""


def normal_force(law, prm, h, delta, vn, meff, rs, a12):
    """(f_n, f_y) of one touching contact (prm its parameter row, h its history row)."""


def friction(law, prm, h, n0, n1, n2, vr0, vr1, vr2, vn, wi0, wi1, wi2, wj0, wj1, wj2, li, lj, ap, rs, meff,
             delta, fy, dt):
    """(f_t, M) of one touching contact: the sliding force on i and the rolling + torsion torque
    on i (on j: −M). Relative velocity vr = v_i − v_j (at the contact: a wall's surface velocity),
    normal velocity vn = vr·n, spins ω_i, ω_j (a wall's angular velocity), lever arms li, lj
    (a − δ/2; 0 for a wall), a' = ap, R* = rs, f_y the force of the Coulomb limits."""


def normal_energy(law, prm, h, delta, meff, rs, a12):
    """Elastic energy of the normal spring of one contact."""


def spring_energy(law, prm, h, delta, meff, rs):
    """½ k_t |ξ_t|² + ½ k_r |ξ_r|² + ½ k_o ξ_o² of one contact's history row h."""


def _constant(fn):
    def decorate(pick):
        @overload(fn, jit_options=_OPTS, inline="always")
        def _ov(law):
            v = pick(_laws(law))
            return lambda law: v
        return pick
    return decorate


@_constant(rotation)
def _rotation(laws):
    return laws.rotation


@_constant(linear_family)
def _linear_family(laws):
    return laws.linear_family


@_constant(history_width)
def _history_width(laws):
    return laws.history_width


@overload(normal_force, jit_options=_OPTS)
def _normal_force(law, prm, h, delta, vn, meff, rs, a12):
    laws = _laws(law)
    f = _NORMAL[laws.normal].force
    o = _column(laws, "delta_max", 0)

    def impl(law, prm, h, delta, vn, meff, rs, a12):
        return f(prm, h, o, delta, vn, meff, rs, a12)
    return impl


@overload(normal_energy, jit_options=_OPTS)
def _normal_energy(law, prm, h, delta, meff, rs, a12):
    laws = _laws(law)
    f = _NORMAL[laws.normal].energy
    o = _column(laws, "delta_max", 0)

    def impl(law, prm, h, delta, meff, rs, a12):
        return f(prm, h, o, delta, meff, rs, a12)
    return impl


@overload(friction, jit_options=_OPTS)
def _friction(law, prm, h, n0, n1, n2, vr0, vr1, vr2, vn, wi0, wi1, wi2, wj0, wj1, wj2, li, lj, ap, rs, meff,
              delta, fy, dt):
    laws = _laws(law)
    stiff = mindlin.stiffness if laws.sliding == "mindlin" else sliding.stiffness
    STATIC = laws.static
    ROLL = laws.rolling
    TORS = laws.torsion
    fl = _column(laws, "flags")
    f_t = fl
    f_r = fl + 1 if (STATIC and ROLL) else -1
    f_o = fl + 1 + int(ROLL) if (STATIC and TORS) else -1
    o_r = _column(laws, "rolling")
    o_o = _column(laws, "torsion")

    def impl(law, prm, h, n0, n1, n2, vr0, vr1, vr2, vn, wi0, wi1, wi2, wj0, wj1, wj2, li, lj, ap, rs, meff,
             delta, fy, dt):
        w0 = li * wi0 + lj * wj0
        w1 = li * wi1 + lj * wj1
        w2 = li * wi2 + lj * wj2
        vt0 = vr0 - vn * n0 - (w1 * n2 - w2 * n1)
        vt1 = vr1 - vn * n1 - (w2 * n0 - w0 * n2)
        vt2 = vr2 - vn * n2 - (w0 * n1 - w1 * n0)
        spin = 0.5 * dt * ((wi0 + wj0) * n0 + (wi1 + wj1) * n1 + (wi2 + wj2) * n2)
        kt, gt = stiff(prm, delta, rs, meff)
        mlim = prm[MU]
        if STATIC:
            if h[f_t] < 0.5:
                mlim = prm[MU_S]
        x0, x1, x2, ft0, ft1, ft2, sl = sliding.spring(h[0], h[1], h[2], n0, n1, n2, vt0, vt1, vt2, spin, kt, gt,
                                                       mlim, prm[MU], fy, dt, None)
        h[0] = x0
        h[1] = x1
        h[2] = x2
        if STATIC:
            h[f_t] = 1.0 if sl else 0.0
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        if ROLL:
            r0, r1, r2 = rolling.torque(prm, h, o_r, f_r, n0, n1, n2, wi0 - wj0, wi1 - wj1, wi2 - wj2, ap, spin,
                                        fy, dt)
            m0 += r0
            m1 += r1
            m2 += r2
        if TORS:
            t0, t1, t2 = torsion.torque(prm, h, o_o, f_o, n0, n1, n2, wi0 - wj0, wi1 - wj1, wi2 - wj2, ap, spin,
                                        fy, dt)
            m0 += t0
            m1 += t1
            m2 += t2
        return ft0, ft1, ft2, m0, m1, m2
    return impl


@overload(spring_energy, jit_options=_OPTS)
def _spring_energy(law, prm, h, delta, meff, rs):
    laws = _laws(law)
    stiff = mindlin.stiffness if laws.sliding == "mindlin" else sliding.stiffness
    ROLL = laws.rolling
    TORS = laws.torsion
    o_r = _column(laws, "rolling")
    o_o = _column(laws, "torsion")

    def impl(law, prm, h, delta, meff, rs):
        kt = stiff(prm, delta, rs, meff)[0]
        e = 0.5 * kt * (h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
        if ROLL:
            e += rolling.energy(prm, h, o_r)
        if TORS:
            e += torsion.energy(prm, h, o_o)
        return e
    return impl


@njit(**INLINE)
def clear_row(hist, p, width):
    """hist[p, :width] = 0 (width a compile-time constant: unrolled)."""
    for c in range(width):
        hist[p, c] = 0.0
