"""The contact laws of a scene as the kernels see them: one compile-time value.

A :class:`LawSet` names the normal law and which tangential parts a scene declares. Passed to a
kernel, its Numba type (:class:`LawSetType`) carries the same fields, so the law-dependent code
is chosen while the kernel is compiled (``dem._kernels.laws`` dispatches on it): a scene compiles
only the laws it uses, and each combination is a separate entry of the on-disk cache.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from numba import types
from numba.extending import NativeValue, models, register_model, typeof_impl, unbox

NORMAL = ("linear", "hertz", "luding")
SLIDING = (None, "linear", "mindlin")


def history_columns(normal: str, sliding: Optional[str], rolling: bool, torsion: bool, static: bool) -> dict:
    """Columns of a contact's history row: 'tangential' ξ_t (3, whenever rotation is integrated),
    'rolling' ξ_r (3), 'torsion' ξ_o (1), the sliding flags 'flags' (one per spring, with static
    friction: sliding, rolling, torsion in that order), 'delta_max' (luding); each a (start, stop)
    pair; 'width' the row's width."""
    cols: dict = {}
    o = 0
    rotation = sliding is not None
    if rotation:
        cols["tangential"] = (o, o + 3)
        o += 3
    if rolling:
        cols["rolling"] = (o, o + 3)
        o += 3
    if torsion:
        cols["torsion"] = (o, o + 1)
        o += 1
    if static:
        nf = int(rotation) + int(rolling) + int(torsion)
        cols["flags"] = (o, o + nf)
        o += nf
    if normal == "luding":
        cols["delta_max"] = (o, o + 1)
        o += 1
    cols["width"] = o
    return cols


@dataclass(frozen=True)
class LawSet:
    """The laws a scene declares.

    ``normal``: "linear", "hertz" or "luding" (one per scene). ``sliding``: None (no tangential
    part anywhere: no rotation is integrated and no history is kept), "linear" or "mindlin" (the
    sliding spring; also "linear" when a scene declares only rolling or torsion, whose pairs then
    carry zero sliding coefficients). ``rolling``, ``torsion``: those resistances somewhere.
    ``static``: some static coefficient differs from its dynamic one (sliding flags are kept)."""
    normal: str = "linear"
    sliding: Optional[str] = None
    rolling: bool = False
    torsion: bool = False
    static: bool = False

    def __post_init__(self):
        if self.normal not in NORMAL or self.sliding not in SLIDING:
            raise ValueError(f"LawSet(normal={self.normal!r}, sliding={self.sliding!r}): allowed normal "
                             f"{NORMAL}, sliding {SLIDING}")
        if (self.rolling or self.torsion) and self.sliding is None:
            raise ValueError("LawSet: rolling or torsion needs sliding = 'linear' or 'mindlin' (rotation)")

    @property
    def rotation(self) -> bool:
        """Rotation is integrated and tangential history kept (some sliding, rolling or torsion)."""
        return self.sliding is not None

    @property
    def linear_family(self) -> bool:
        """The linear normal law with at most the linear sliding spring: the staged SIMD pair loop."""
        return (self.normal == "linear" and self.sliding in (None, "linear") and not self.rolling
                and not self.torsion and not self.static)

    @property
    def layout(self) -> dict:
        return history_columns(self.normal, self.sliding, self.rolling, self.torsion, self.static)

    @property
    def history_width(self) -> int:
        return self.layout["width"]


class LawSetType(types.Type):
    """The Numba type of a :class:`LawSet`: the same fields, fixed at compile time."""

    def __init__(self, laws: LawSet):
        self.laws = laws
        parts = [laws.normal] + ([f"sliding={laws.sliding}"] if laws.sliding else []) \
            + (["rolling"] if laws.rolling else []) + (["torsion"] if laws.torsion else []) \
            + (["static"] if laws.static else [])
        super().__init__(name=f"LawSet({', '.join(parts)})")


@typeof_impl.register(LawSet)
def _typeof_lawset(val, c):
    return LawSetType(val)


register_model(LawSetType)(models.OpaqueModel)


@unbox(LawSetType)
def _unbox_lawset(typ, obj, c):
    return NativeValue(c.context.get_dummy_value())
