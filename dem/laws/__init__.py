"""Contact laws: one module per law, holding everything about it, and the registry that lists them.

Normal laws (one per scene, the same for every species pair):

==========  ===========================================================================
``linear``  :mod:`dem.laws.linear` — spring–dashpot f = k δ + γ δ̇, from (k, γ) or (r, t_c)
``hertz``   :mod:`dem.laws.hertz` — f = K δ^{3/2} + D √(m_eff K √δ) δ̇, restitution independent of speed
``luding``  :mod:`dem.laws.luding` — hysteretic elasto-plastic adhesive
==========  ===========================================================================

Tangential parts, each optional per interaction: ``tangential`` (sliding: :mod:`dem.laws.sliding`,
or with ``mindlin = true`` :mod:`dem.laws.mindlin`), ``rolling`` (:mod:`dem.laws.rolling`) and
``torsion`` (:mod:`dem.laws.torsion`). A table that is absent is a force that is not computed.

Each law module holds: its scene keys and their validation (``parse``/``parse_rest``,
``to_dict``), its time-step limit (``check_dt``, before anything runs), its columns of the
per-pair parameter table (``COLUMNS``, ``fill_row``), its kernel force and elastic energy (njit
functions, dispatched by :mod:`dem._kernels.laws`), its event-driven rule where one exists
(``event_rule``) and its LAMMPS export mapping (``lammps``, or a ValueError saying why not).

:func:`build_tables` turns a scene's ``[[interactions]]`` into the kernels' per-pair and per-wall
parameter rows and its :class:`~dem.laws.lawset.LawSet`, the one compile-time value that selects
the laws in the kernels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dem.errors import SceneError
from dem.validate import as_table, boolean, check_keys, choice, fmt

from . import hertz, linear, luding, mindlin, rolling, sliding, torsion
from .base import PairContext
from .lawset import LawSet

#: normal law name -> its class (the module's law)
NORMAL_LAWS = {"linear": linear.Linear, "hertz": hertz.Hertz, "luding": luding.Luding}
#: the optional parts of an interaction -> (the modules that read the table, its keys)
PART_KEYS = {"tangential": sliding.KEYS, "rolling": rolling.KEYS, "torsion": torsion.KEYS}
_MODULES = (linear, hertz, luding, sliding, mindlin, rolling, torsion)


def _columns() -> int:
    used: dict[int, str] = {}
    for m in _MODULES:
        for c in m.COLUMNS:
            if c in used:
                raise RuntimeError(f"parameter-table column {c} of {m.__name__} is also {used[c]}'s")
            used[c] = m.__name__
    return max(used) + 1


#: width of a parameter-table row (every law's columns, disjoint)
NPARAM = _columns()


def parse_normal(v, key: str):
    """An ``interactions[].normal`` table: the law object of the module its ``law`` names."""
    t = as_table(v, key)
    name = choice(t.get("law", "linear"), f"{key}.law", tuple(NORMAL_LAWS))
    return NORMAL_LAWS[name].parse(t, key)


def parse_part(part: str, v, key: str, normal=None):
    """An ``interactions[].tangential``, ``.rolling`` or ``.torsion`` table."""
    t = as_table(v, key)
    check_keys(t, key, PART_KEYS[part])
    mu, mus = sliding.parse_friction(t, key)
    if part == "tangential":
        if "mindlin" in t and boolean(t["mindlin"], f"{key}.mindlin"):
            return mindlin.Mindlin.parse_rest(t, key, normal, mu, mus)
        return sliding.Sliding.parse_rest(t, key, normal, mu, mus)
    cls = rolling.Rolling if part == "rolling" else torsion.Torsion
    return cls.parse_rest(t, key, normal, mu, mus)


def check_one_normal_law(interactions) -> None:
    """The kernels compile one normal law and one sliding spring per scene (a scene pays only for
    the laws it uses)."""
    laws: dict = {}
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


def check_dt(interaction, ctx: PairContext, dt: float) -> None:
    """Every law of one interaction checks the time step for one species pair that can touch."""
    for part in ("tangential", "rolling", "torsion"):
        law = getattr(interaction, part)
        if law is not None:
            law.check_dt(ctx, dt)
    interaction.normal.check_dt(ctx, dt)


def interaction_row(interaction) -> np.ndarray:
    """The kernels' parameter row of one interaction: each of its laws fills its columns."""
    row = np.zeros(NPARAM)
    interaction.normal.fill_row(row)
    for part in ("tangential", "rolling", "torsion"):
        law = getattr(interaction, part)
        if law is not None:
            law.fill_row(row, interaction.normal)
    return row


def lawset_of(interactions) -> LawSet:
    """The :class:`LawSet` of a scene's interactions (soft engine)."""
    normal = "linear"
    rot = roll = tors = mind = static = False
    for it in interactions:
        normal = it.normal.law
        roll = roll or it.rolling is not None
        tors = tors or it.torsion is not None
        rot = rot or it.tangential is not None or roll or tors
        mind = mind or (it.tangential is not None and it.tangential.mindlin)
        static = static or any(x is not None and x.mu_s != x.friction
                               for x in (it.tangential, it.rolling, it.torsion))
    return LawSet(normal, ("mindlin" if mind else "linear") if rot else None, roll, tors, static)


def history_layout(laws: LawSet) -> dict:
    """Columns of a contact's history row (:func:`dem.laws.lawset.history_columns`), plus 'flip':
    the sign each column takes when the pair is stored the other way round (ξ_t: ξ_ji = −ξ_ij;
    ξ_r, ξ_o, the flags and δ_max keep theirs)."""
    cols = dict(laws.layout)
    flip = np.ones(cols["width"])
    if laws.rotation:
        flip[0:3] = -1.0
    cols["flip"] = flip
    return cols


@dataclass(frozen=True)
class ContactTables:
    """The parameter rows of a scene: ``pair[s_i, s_j]`` and ``wall[w, s_i]`` (NPARAM columns, zero
    for pairs without an interaction), and the :class:`LawSet` the kernels compile."""
    pair: np.ndarray        # (n_species, n_species, NPARAM)
    wall: np.ndarray        # (n_walls, n_species, NPARAM)
    laws: LawSet

    @property
    def layout(self) -> dict:
        return history_layout(self.laws)

    @property
    def history_width(self) -> int:
        return self.laws.history_width

    @property
    def has_history(self) -> bool:
        return self.history_width > 0

    @property
    def has_tangential(self) -> bool:
        """Some sliding, rolling or torsion: rotation is integrated."""
        return self.laws.rotation

    @property
    def normal_law(self) -> str:
        return self.laws.normal

    @property
    def mindlin(self) -> bool:
        return self.laws.sliding == "mindlin"

    @property
    def rolling(self) -> bool:
        return self.laws.rolling

    @property
    def torsion(self) -> bool:
        return self.laws.torsion

    @property
    def static(self) -> bool:
        return self.laws.static


def build_tables(scene) -> ContactTables:
    """The parameter rows and the LawSet of a soft-engine scene."""
    names = [s.name for s in scene.species]
    ns = len(names)
    pair = np.zeros((ns, ns, NPARAM))
    rows = {}
    for it in scene.interactions:
        a, b = names.index(it.species[0]), names.index(it.species[1])
        r = interaction_row(it)
        rows[(a, b)] = rows[(b, a)] = r
        pair[a, b] = pair[b, a] = r
    wall = np.zeros((len(scene.walls), ns, NPARAM))
    for w, wl in enumerate(scene.walls):
        ws = names.index(wl.species)
        for s in range(ns):
            if (ws, s) in rows:
                wall[w, s] = rows[(ws, s)]
    return ContactTables(pair, wall, lawset_of(scene.interactions))


__all__ = ["NORMAL_LAWS", "NPARAM", "ContactTables", "LawSet", "PairContext", "build_tables", "check_dt",
           "check_one_normal_law", "history_layout", "interaction_row", "lawset_of", "parse_normal",
           "parse_part"]
