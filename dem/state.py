"""Particle state as a struct of arrays.

Positions are stored *unwrapped* (like LAMMPS coordinates with image flags): periodic images are
taken by minimum image when the neighbour list is built, so rebuilding the list at a different step
never changes a position bit — the key to restarts that are bit-identical to an uninterrupted run.
Use :func:`wrapped_positions` for output.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: moment of inertia factor q = I / (m a^2): solid sphere (3D), solid disk (2D)
INERTIA_FACTOR = {3: 2.0 / 5.0, 2: 1.0 / 2.0}


@dataclass
class ParticleState:
    """N particles. Vectors are (N, 3) in both dimensions; in 2D the z components stay zero and
    only omega[:, 2] is used.

    x [length], v [length/time], omega [1/time], radius [length], mass [mass],
    inertia [mass length^2], species (index into Scene.species), ids (from the file or 1..N).
    """
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    species: np.ndarray
    ids: np.ndarray
    dimension: int

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def copy(self) -> "ParticleState":
        return ParticleState(self.x.copy(), self.v.copy(), self.omega.copy(), self.radius.copy(),
                             self.mass.copy(), self.inertia.copy(), self.species.copy(),
                             self.ids.copy(), self.dimension)

    @staticmethod
    def from_arrays(x, radius, density_of_particle, species, ids=None, v=None, omega=None,
                    dimension=3) -> "ParticleState":
        """Build a state; mass = density · volume (sphere 4/3 π a^3; disk π a^2, unit thickness)."""
        x = np.asarray(x, dtype=np.float64)
        n = x.shape[0]
        x3 = np.zeros((n, 3))
        x3[:, : x.shape[1]] = x
        radius = np.ascontiguousarray(radius, dtype=np.float64)
        rho = np.asarray(density_of_particle, dtype=np.float64)
        if dimension == 3:
            mass = rho * (4.0 / 3.0) * np.pi * radius ** 3
        else:
            mass = rho * np.pi * radius ** 2
        inertia = INERTIA_FACTOR[dimension] * mass * radius ** 2

        def vec(a):
            out = np.zeros((n, 3))
            if a is not None:
                a = np.asarray(a, dtype=np.float64)
                out[:, : a.shape[1]] = a
            return out

        om = vec(omega)
        if dimension == 2:
            om[:, :2] = 0.0
        return ParticleState(x3, vec(v), om, radius, np.ascontiguousarray(mass), inertia,
                             np.ascontiguousarray(species, dtype=np.int32),
                             np.ascontiguousarray(np.arange(1, n + 1) if ids is None else ids, dtype=np.int64),
                             dimension)


def pad3(v, fill: float = 0.0) -> np.ndarray:
    """A vector of 2 or 3 entries as 3 (the state's vectors are (N, 3) in both dimensions)."""
    out = np.full(3, fill, dtype=np.float64)
    out[: len(v)] = v
    return out


def wrapped_positions(x, lower, upper, periodic):
    """Positions folded into the box along periodic axes (for output only)."""
    out = np.array(x, dtype=np.float64, copy=True)
    for a, per in enumerate(periodic):
        if per:
            L = upper[a] - lower[a]
            out[:, a] = lower[a] + np.mod(out[:, a] - lower[a], L)
    return out


def kinetic_energies(state: ParticleState, free=None) -> tuple[float, float]:
    """(E_trans, E_rot) = (½ Σ m v², ½ Σ I ω²), over the particles where ``free`` is True (default:
    all; a run with fixed particles sums its free ones only)."""
    if free is None:
        et = 0.5 * float(np.sum(state.mass * np.einsum("ij,ij->i", state.v, state.v)))
        er = 0.5 * float(np.sum(state.inertia * np.einsum("ij,ij->i", state.omega, state.omega)))
        return et, er
    v, om = state.v[free], state.omega[free]
    et = 0.5 * float(np.sum(state.mass[free] * np.einsum("ij,ij->i", v, v)))
    er = 0.5 * float(np.sum(state.inertia[free] * np.einsum("ij,ij->i", om, om)))
    return et, er
