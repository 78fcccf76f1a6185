"""Kinetic theory of granular gases: closures (pure functions of ν, T, r, d) and the balances.

- ``continuum.kinetic.closures``: pair correlation g0 (Carnahan–Starling, Henderson 2D, BMCSL
  polydisperse), Lun et al. (1984) and Garzó & Dufty (1999) pressure, viscosities, conductivity and
  dissipation rate — arithmetic only, so they take floats, NumPy arrays and UFL expressions
  (docs/continuum_closures.md) — and the closure sets ``Lun1984``, ``GarzoDufty1999`` by key
  (``CLOSURES``, ``closure_set``) that the solver selects;
- ``continuum.kinetic.haff``: the homogeneous reduction (Haff's law, its ODE, the Sonine
  correction) and the linear theory of the shear mode (validation cases 18–21);
- ``continuum.kinetic.balance`` / ``continuum.kinetic.problems``: the balances of mass,
  momentum and granular temperature as a physics on the solver layer (``KineticTheory``,
  ``KineticBalance``) and the problems built on them (docs/continuum.md). They need FEniCSx; this
  package's top level does not, so particle-only users need none.
"""
from .closures import (CLOSURES, GarzoDufty1999, Lun1984, bulk_viscosity_lun, closure_set,
                       conductivity_lun, dissipation_rate_lun, enskog_collision_frequency,
                       g0_carnahan_starling, g0_cs, g0_henderson_2d, g0_polydisperse,
                       haff_energy_ratio, haff_tau, pressure_lun, shear_viscosity_lun,
                       size_moment_ratios)

__all__ = ["CLOSURES", "GarzoDufty1999", "Lun1984", "closure_set", "bulk_viscosity_lun",
           "conductivity_lun", "dissipation_rate_lun", "enskog_collision_frequency",
           "g0_carnahan_starling", "g0_cs", "g0_henderson_2d", "g0_polydisperse",
           "haff_energy_ratio", "haff_tau", "pressure_lun", "shear_viscosity_lun",
           "size_moment_ratios"]
