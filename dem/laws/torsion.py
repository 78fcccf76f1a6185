"""Torsion resistance: a scalar spring–dashpot on the relative spin about the normal, with a
Coulomb limit (Luding, EJECE 12 (2008) 785; validation case 10).

    v_o = a' n·(ω_i − ω_j),   ξ_o += v_o dt,   f_o = −k_o ξ_o − γ_o v_o,   |f_o| ≤ μ_o |f_n|

(objective by construction: a scalar along n); while sliding |f_o| = μ_o |f_n| and
ξ_o = −(f_o + γ_o v_o)/k_o. Torque on i a' f_o n (on j the opposite). Keys as for rolling
(k_o, γ_o, μ_o, μ_o,s). History ξ_o (1 column). Elastic energy ½ k_o ξ_o². Time step as for
rolling. LAMMPS: not by gran/hooke; ``pair_style granular`` ``twisting sds k_o a'² γ_o a'² μ_o a'``
(one a' per type pair).
"""
from __future__ import annotations

from typing import ClassVar

from dem.jit import INLINE, njit

from .rolling import Resistance

NAME = "torsion"
KEYS = ("stiffness", "damping", "friction", "static_friction")
#: parameter-table columns: k_o, γ_o, μ_o, μ_o,s
KO, GO, MUO, MUO_S = 12, 13, 14, 15
COLUMNS = (KO, GO, MUO, MUO_S)
#: history columns of this part: ξ_o
HISTORY = 1


class Torsion(Resistance):
    part: ClassVar[str] = NAME
    columns: ClassVar[tuple] = COLUMNS


# ------------------------------------------------------------------------------------ kernel part
@njit(**INLINE)
def spring(xo, vo, ko, go, mu_lim, mu, fy, dt):
    """ξ_o += v_o dt, f_o = −k_o ξ_o − γ_o v_o capped at μ|f_y| (ξ_o reset when sliding).
    Returns (ξ_o', f_o, sliding)."""
    xo += vo * dt
    fo = -ko * xo - go * vo
    if abs(fo) > mu_lim * abs(fy):
        fo = mu * abs(fy) if fo > 0.0 else -mu * abs(fy)
        if ko > 0.0:
            xo = -(fo + go * vo) / ko
        return xo, fo, True
    return xo, fo, False


@njit(**INLINE)
def torque(prm, h, o, of, n0, n1, n2, dw0, dw1, dw2, ap, spin, fy, dt):
    """The torsion spring of one contact (ξ_o in h[o]; flag in h[of] when of ≥ 0); returns the
    torque a' f_o n on i (dw = ω_i − ω_j)."""
    mlim = prm[MUO]
    if of >= 0:
        if h[of] < 0.5:
            mlim = prm[MUO_S]
    xo, fo, sl = spring(h[o], ap * (dw0 * n0 + dw1 * n1 + dw2 * n2), prm[KO], prm[GO], mlim, prm[MUO], fy, dt)
    h[o] = xo
    if of >= 0:
        h[of] = 1.0 if sl else 0.0
    return ap * fo * n0, ap * fo * n1, ap * fo * n2


@njit(**INLINE)
def energy(prm, h, o):
    return 0.5 * prm[KO] * h[o] ** 2
