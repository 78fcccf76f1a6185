"""Dense-flow rheology in FEniCSx (continuum.rheology): local μ(I) (Jop, Forterre & Pouliquen,
Nature 441 (2006) 727; GDR MiDi, EPJE 14 (2004) 341) with the λ regularisation of Chauchat &
Médale (2014), the non-local granular fluidity (Kamrin & Koval, PRL 108 (2012) 178301; Henann &
Kamrin, PNAS 110 (2013) 6730), and the split-bottom ring cell (Fenistein & van Hecke, Nature 425
(2003) 256; Fenistein, van de Meent & van Hecke, PRL 92 (2004) 094301)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import dolfinx  # noqa: F401  (FEniCSx is part of the stack: without it these tests fail, not skip)

from continuum.rheology import laws
from continuum.rheology.flow import MuI, NonlocalFluidity
from continuum.rheology import problems

pytestmark = pytest.mark.fem

MU_S, MU_2, I_0 = 0.38, 0.64, 0.28        # glass beads, Jop et al. 2006 (tan 21°, tan 33°, 0.28 there)


# --- μ(I) ---------------------------------------------------------------------------------------------
def test_mu_of_I_values():
    """μ(0) = μ_s, μ(I_0) = (μ_s + μ_2)/2, μ(∞) → μ_2, and I_of_mu inverts it (the formula of
    Jop et al. 2006); a typo in any coefficient moves one of these by far more than 1e-12."""
    assert laws.mu_of_I(0.0, MU_S, MU_2, I_0) == MU_S
    assert abs(laws.mu_of_I(I_0, MU_S, MU_2, I_0) - 0.5 * (MU_S + MU_2)) < 1e-15
    assert abs(laws.mu_of_I(1e12, MU_S, MU_2, I_0) - MU_2) < 1e-12
    I = np.array([1e-3, 0.1, 0.5, 2.0])
    expected = MU_S + (MU_2 - MU_S) / (I_0 / I + 1.0)
    assert np.allclose(laws.mu_of_I(I, MU_S, MU_2, I_0), expected, rtol=1e-14, atol=0)
    assert np.allclose(laws.I_of_mu(expected, MU_S, MU_2, I_0), I, rtol=1e-12)
    assert laws.inertial_number(2.0, 0.5, 4.0, 1.0) == 0.5


def test_bad_parameters_are_refused():
    """One-line errors naming the key, the value and the allowed range, before any compute."""
    with pytest.raises(ValueError, match=r"mu_2 = 0\.3 outside the allowed range \(0\.38"):
        MuI(0.38, 0.3, 0.28)
    with pytest.raises(ValueError, match=r"lam = -1\.0 outside the allowed range \[0"):
        MuI(0.38, 0.64, 0.28, lam=-1.0)
    with pytest.raises(ValueError, match=r"tan\(theta\) = .* outside the allowed range \(mu_s, mu_2\)"):
        laws.bagnold_profile([0.0], 1.0, math.atan(0.7), 1.0, 0.6, 1.0, MU_S, MU_2, I_0)
    with pytest.raises(ValueError, match=r"A = 0\.0 outside the allowed range \(0, inf\)"):
        NonlocalFluidity(0.38, 0.9, 0.0)
    with pytest.raises(ValueError, match=r"R_s = 5\.0 outside the allowed range \(R_i, R_o\)"):
        problems.split_bottom(4.0, 5.0, 6.0, 20.0)


def test_plane_shear_reproduces_mu_of_I():
    """Plane shear at constant P, λ = 0: the wall traction over P equals μ(I) at the imposed
    I = γ̇ d/√(P/ρ_s) to round-off, and the profile is linear (uniform rate) — case of GDR MiDi
    2004's simple shear."""
    rh = MuI(MU_S, MU_2, I_0, d=0.5, rho_s=2.0, lam=0.0)
    res = problems.plane_shear(0.7, 3.0, rh, n=6, L=2.0)
    assert abs(res["I"] - 0.7 * 0.5 / math.sqrt(1.5)) < 1e-15
    assert abs(res["mu_measured"] - res["mu_expected"]) < 1e-12
    assert np.allclose(res["u"], 0.7 * res["z"], atol=1e-12)


H_INCL = 10.0
THETA = math.atan(0.5)            # μ_s < tan θ < μ_2: I = 0.28·0.12/0.14 = 0.24


def _incline(n, lambdas):
    return problems.inclined_plane(THETA, H_INCL, MuI(MU_S, MU_2, I_0, lam=lambdas[-1]), n=n, lambdas=lambdas)


def test_inclined_plane_bagnold_profile_and_lambda_convergence():
    """Inclined plane (Jop et al. 2006; GDR MiDi 2004): u(z) = (2/3)(I/d)√(φ g cos θ)(h^{3/2} −
    (h − z)^{3/2}) with I = I_0 (tan θ − μ_s)/(μ_2 − tan θ).

    Tolerance: at λ = 1e-3 γ̇_max (γ̇_max the rate at the base) the max error over u_max is
    3.7e-3, 1.3e-3, 4.9e-4, 1.8e-4, 7.1e-5 on 16 … 256 P1 cells (order ≈ 1.45, limited by the
    √(h − z) rate at the free surface), so on 64 cells the discretisation error is ≈ 5e-4: the
    check is 1.5e-3. The errors at λ/γ̇_max = 0.1, 0.01, 0.001 (measured 0.075, 1.4e-3, 4.9e-4)
    must decrease. The null model — a Newtonian profile with the viscosity fitted to the same
    mean velocity — misses by 10 % (check: > 5 %), so the check can fail."""
    gmax = (0.24 / 1.0) * math.sqrt(0.6 * math.cos(THETA) * H_INCL)        # rate at the base
    lams = [1e-1 * gmax, 1e-2 * gmax, 1e-3 * gmax]
    res = _incline(64, lams)
    ex = res["exact"]
    errs = [float(np.max(np.abs(u - ex)) / ex.max()) for u in res["u"]]
    assert errs[0] > errs[1] > errs[2], errs
    assert errs[2] < 1.5e-3, errs
    null = problems.newtonian_fit(res["z"], ex, H_INCL, 0.6 * math.sin(THETA))
    err_null = float(np.max(np.abs(null - ex)) / ex.max())
    assert err_null > 0.05, err_null
