"""Dense granular flow: local μ(I) rheology and non-local granular fluidity (docs/rheology.md).

- ``continuum.rheology.laws``: μ(I), I, the Bagnold profile, g_loc and ξ of the fluidity model,
  the two-layer closed form, the erf fit of a shear band and the R_c(H) law — arithmetic only
  (floats, NumPy arrays); no FEniCSx needed, so this package's top level imports only it;
- ``continuum.rheology.flow``: the physics on the solver layer (``LocalShear``,
  ``FluidityEquation``, ``NonlocalShear``) with their parameters ``MuI``, ``NonlocalFluidity``;
- ``continuum.rheology.problems``: plane shear, inclined plane, 1D fluidity, the split-bottom
  ring cell (``split_bottom``).
"""
from .laws import (I_of_mu, bagnold_profile, cooperativity_length, erf_profile, fenistein_centre, fit_erf,
                   g_local, inertial_number, mu_of_I, two_layer_fluidity)

__all__ = ["I_of_mu", "bagnold_profile", "cooperativity_length", "erf_profile", "fenistein_centre", "fit_erf",
           "g_local", "inertial_number", "mu_of_I", "two_layer_fluidity"]
