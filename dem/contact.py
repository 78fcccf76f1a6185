"""Contact-law tables for the kernels, composed from what a scene declares.

Each species pair (and each wall × species) gets one row of ``dem._kernels.soft`` parameters:
normal k = k_abs + k_per·m_eff, γ = γ_abs + γ_per·m_eff, and tangential (k_t, γ_t, μ). A law given
as (stiffness, damping) fills the *_abs entries; one given as (restitution, contact_time) fills the
*_per entries with ``species.stiffness_damping_per_meff`` so that r and t_c hold for every pair of
sizes (validation cases 1–3). ``has_tangential`` is False when no interaction declares a
tangential table: the kernels are then compiled without any tangential or rotational code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import species as sp
from ._kernels.soft import G_ABS, G_PER, GT, K_ABS, K_PER, KT, MU, NPARAM


@dataclass(frozen=True)
class ContactTables:
    pair: np.ndarray        # (n_species, n_species, NPARAM)
    wall: np.ndarray        # (n_walls, n_species, NPARAM)
    has_tangential: bool


def _row(interaction) -> np.ndarray:
    row = np.zeros(NPARAM)
    nl = interaction.normal
    if nl.stiffness is not None:
        row[K_ABS] = nl.stiffness
        row[G_ABS] = nl.damping
    else:
        row[K_PER], row[G_PER] = sp.stiffness_damping_per_meff(nl.restitution, nl.contact_time)
    if interaction.tangential is not None:
        row[KT] = interaction.tangential.stiffness
        row[GT] = interaction.tangential.damping
        row[MU] = interaction.tangential.friction
    return row


def build_tables(scene) -> ContactTables:
    names = [s.name for s in scene.species]
    ns = len(names)
    pair = np.zeros((ns, ns, NPARAM))
    has_t = False
    rows = {}
    for it in scene.interactions:
        a, b = (names.index(it.species[0]), names.index(it.species[1]))
        r = _row(it)
        rows[(a, b)] = rows[(b, a)] = r
        pair[a, b] = pair[b, a] = r
        has_t = has_t or it.tangential is not None
    wall = np.zeros((len(scene.walls), ns, NPARAM))
    for w, wl in enumerate(scene.walls):
        ws = names.index(wl.species)
        for s in range(ns):
            if (ws, s) in rows:
                wall[w, s] = rows[(ws, s)]
    return ContactTables(pair, wall, has_t)
