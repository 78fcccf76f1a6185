"""The FEniCSx kinetic-theory balance (continuum.kinetic.balance / problems) against analytic
results: Haff's law (validation case 18), manufactured solutions (convergence orders of P1, BE,
BDF2), uniform shear (case 24: τ_xy γ̇ = Γ), the shear-mode linear theory (case 21) in mirror and
truly periodic boxes, Couette periodic along the flow, extremes of e, ν and T, and serial = MPI."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# FEniCSx is part of the stack (make test installs it): without it these tests fail, not skip
import dolfinx  # noqa: E402,F401

from conftest import serial_and_two_ranks  # noqa: E402
from continuum.kinetic import haff  # noqa: E402
from continuum.kinetic.balance import Gas, KineticBalance, Wall  # noqa: E402
from continuum.kinetic.problems import (couette_steady, homogeneous_cooling, mms_errors,  # noqa: E402
                                        perturbed_cooling_shear, shear_temperature_guess,
                                        write_couette_outputs)

pytestmark = pytest.mark.fem
ROOT = Path(__file__).resolve().parents[1]


def _orders(errs):
    e = np.asarray(errs)
    return np.log2(e[:-1] / e[1:])


# --- homogeneous cooling: the PDE reduces to Haff's law ------------------------------------------
@pytest.mark.parametrize("dim,n,boundary", [(1, 4, "periodic"), (2, 3, "periodic"), (3, 2, "periodic"),
                                            (2, 3, "mirror")])
def test_homogeneous_cooling_pde_follows_haff(dim, n, boundary):
    """Periodic box (every axis) and mirror box: uniform stays uniform, Haff's law with case 18's τ."""
    nu, e, T0 = 0.25, 0.9, 1.0
    r = homogeneous_cooling(nu, e, T0, t_end=10 * haff.haff_time(nu, e, 1.0, T0), dim=dim, n=n,
                            boundary=boundary)
    if boundary == "periodic":
        R = r.balance.restriction
        assert R is not None and R.n_slaves > 0
    assert r.t[-1] == pytest.approx(10 * r.tau)
    assert r.nu_spread.max() < 1e-12          # stays uniform
    assert r.u_max.max() < 1e-12
    assert np.all(r.T_max - r.T_min <= 1e-12 * r.T0)
    # τ of kinetic theory (case 18): √π d / (4 (1 − e²) ν g0 √T0)
    g0 = (1 - nu / 2) / (1 - nu) ** 3
    assert r.tau == pytest.approx(math.sqrt(math.pi) / (4 * (1 - e * e) * nu * g0), rel=1e-12)
    assert np.max(np.abs(r.T_mean / r.T_haff - 1)) < 5e-3


def test_homogeneous_reduction_ode_matches_pde():
    nu, e = 0.1, 0.8
    t_end = 5 * haff.haff_time(nu, e, 1.0, 1.0)
    ode = homogeneous_cooling(nu, e, 1.0, t_end, method="ode")
    pde = homogeneous_cooling(nu, e, 1.0, t_end, method="pde", rtol=1e-6)
    assert np.max(np.abs(ode.T_mean / ode.T_haff - 1)) < 1e-8
    assert pde.T_mean[-1] == pytest.approx(ode.T_mean[-1], rel=5e-3)


def test_polydisperse_g0_with_monodisperse_moments_is_carnahan_starling():
    a = homogeneous_cooling(0.3, 0.8, 1.0, 5.0, dim=1, n=2, g0="polydisperse", adaptive=False, dt=0.5)
    b = homogeneous_cooling(0.3, 0.8, 1.0, 5.0, dim=1, n=2, g0="cs", adaptive=False, dt=0.5)
    assert np.max(np.abs(a.T_mean / b.T_mean - 1)) < 1e-12 and a.tau == pytest.approx(b.tau, rel=1e-14)


def test_restitution_one_keeps_T_constant():
    r = homogeneous_cooling(0.3, 1.0, 2.0, t_end=50.0, dim=1, n=4, dt=1.0, adaptive=False)
    assert math.isinf(r.tau)
    assert np.max(np.abs(r.T_mean / 2.0 - 1)) < 1e-12


@pytest.mark.parametrize("nu,e", [(0.25, 0.5), (0.001, 0.9), (0.6, 0.9)])
def test_extremes_of_e_and_nu_follow_haff(nu, e):
    tau = haff.haff_time(nu, e, 1.0, 1.0)
    r = homogeneous_cooling(nu, e, 1.0, t_end=10 * tau, dim=1, n=4)
    assert np.max(np.abs(r.T_mean / r.T_haff - 1)) < 5e-3


def test_random_close_packing_is_a_clear_error():
    with pytest.raises(ValueError, match="random close packing"):
        homogeneous_cooling(0.65, 0.9, 1.0, t_end=1.0)
    with pytest.raises(ValueError, match="random close packing"):
        couette_steady(10.0, 0.64, 0.9)


def test_T_to_zero():
    """T0 = 1e-10 and a run to T/T0 ~ 1e-6: still positive, still Haff within 0.5 %."""
    T0 = 1e-10
    tau = haff.haff_time(0.25, 0.9, 1.0, T0)
    r = homogeneous_cooling(0.25, 0.9, T0, t_end=1000 * tau, dim=1, n=4)
    assert r.T_mean[-1] / T0 < 1.1e-6
    assert np.all(r.T_min > 0)
    assert np.max(np.abs(r.T_mean / r.T_haff - 1)) < 5e-3


def test_bad_input_names_key_and_range():
    with pytest.raises(ValueError, match=r"restitution \(e\) = 1.5 .*\(0, 1\]"):
        Gas(restitution=1.5)
    with pytest.raises(ValueError, match="wall specularity"):
        Wall("x-", specularity=2.0)
    with pytest.raises(ValueError, match="wall face"):
        Wall("w-")
    with pytest.raises(ValueError, match="gap"):
        couette_steady(-1.0, 0.2, 0.9)
    with pytest.raises(ValueError, match=r"wall_speed = 0.0 outside the allowed range \(0, inf\)"):
        couette_steady(10.0, 0.2, 0.9, wall_speed=0.0)
    with pytest.raises(ValueError, match="dirichlet keys"):
        couette_steady(10.0, 0.2, 0.9, dirichlet=dict(nu=(0.1, 0.2)))
    from mpi4py import MPI
    from continuum import fields
    msh = fields.create_mesh([0.0, 0.0], [1.0, 1.0], [2, 2], comm=MPI.COMM_WORLD)
    with pytest.raises(ValueError, match="face 'x-' carries a wall .* axis is periodic"):
        KineticBalance(msh, Gas(restitution=0.9), walls=[Wall("x-")], periodic=("x",))
    with pytest.raises(ValueError, match=r"periodic axis = 'z': allowed \['x', 'y'\]"):
        KineticBalance(msh, Gas(restitution=0.9), periodic=("z",))
    with pytest.raises(ValueError, match="mirror box holds only the cos mode"):
        perturbed_cooling_shear(0.25, 0.9, 1.0, 0.5, 1.0, mode="sin", boundary="mirror")


# --- manufactured solutions ------------------------------------------------------------------------
@pytest.mark.parametrize("dim,ns", [(1, (8, 16, 32)), (2, (4, 8, 16))])
def test_mms_space_order_P1(dim, ns):
    """Exact solution linear in t (BE/BDF2 exact in time): P1 L2 errors fall as h²."""
    errs = [[mms_errors(n, dim, "space", "bdf2", dt=0.05, t_end=0.2).errors[k] for k in ("nu", "u", "T")]
            for n in ns]
    orders = _orders(errs)
    assert np.all(orders[-1] > 1.9) and np.all(orders[-1] < 2.15), orders


@pytest.mark.parametrize("scheme,order", [("be", 1), ("bdf2", 2)])
def test_mms_time_order(scheme, order):
    """Exact solution linear in x (in the P1 space): errors fall as dt^p."""
    errs = [[mms_errors(4, 1, "time", scheme, dt=dt, t_end=0.8, quadrature_degree=6).errors[k]
             for k in ("nu", "u", "T")] for dt in (0.2, 0.1, 0.05)]
    orders = _orders(errs)
    assert np.all(np.abs(orders[-1] - order) < 0.15), orders


# --- plane Couette -----------------------------------------------------------------------------------
def test_uniform_shear_is_exact_steady_solution():
    """u linear, ν uniform, T with μγ̇² = Γ (case 24) solve the balance: imposing u and T of that
    state at the ends returns it."""
    gap, nu, e, U = 10.0, 0.2, 0.8, 0.5
    Ts = shear_temperature_guess(nu, e, 1.0, 2 * U / gap)
    r = couette_steady(gap, nu, e, n_cells=16, dirichlet=dict(u=(-U, U), T=(Ts, Ts)))
    assert np.ptp(r.nu) < 1e-8
    assert np.max(np.abs(r.T / Ts - 1)) < 1e-8
    assert np.max(np.abs(r.u - (-U + 2 * U * r.z / gap))) < 1e-8 * U
    assert r.mean_nu_achieved == pytest.approx(nu, rel=1e-12)


def test_couette_johnson_jackson_walls(tmp_path):
    gap, nu, e = 20.0, 0.2, 0.9
    r = couette_steady(gap, nu, e, n_cells=64)
    assert r.mean_nu_achieved == pytest.approx(nu, rel=1e-10)       # mass constraint
    assert np.all(np.diff(r.z) > 0) and r.z[0] == 0.0 and r.z[-1] == pytest.approx(gap)
    # symmetry of the set-up: u odd, ν and T even about the midplane
    assert np.max(np.abs(r.u + r.u[::-1])) < 1e-8
    assert np.max(np.abs(r.T - r.T[::-1])) < 1e-8 * r.T.max()
    # normal momentum: p(ν, T) uniform across the gap (u_z = 0)
    p = r.nu * r.T * (1 + 2 * (1 + e) * r.nu * (1 - r.nu / 2) / (1 - r.nu) ** 3)
    assert np.ptp(p) / p.mean() < 2e-3
    # partial slip at the walls: |u_wall gas| < wall speed, dissipative wall → T lowest there
    assert 0 < -r.u[0] < 1.0
    assert r.T[0] < r.T[len(r.T) // 2]
    # global energy: work of the walls 2Uτ = bulk dissipation ∫Γ dz + wall dissipation (J&J 1987)
    from continuum.kinetic import closures as cl
    g0 = cl.g0_cs(r.nu)
    c = math.pi * math.sqrt(3) / 6 * 0.5 * (r.nu / 0.64) * g0 * np.sqrt(r.T)      # φ = 0.5, ρ_p = 1
    tau_w = c[-1] * (1.0 - r.u[-1])                                                 # U = 1
    D_w = math.sqrt(3) * math.pi / 4 * (r.nu / 0.64) * g0 * (1 - e * e) * r.T ** 1.5
    Gam = cl.dissipation_rate_lun(r.nu, r.T, e, 1.0, 1.0, g0)
    bulk = np.sum(0.5 * (Gam[1:] + Gam[:-1]) * np.diff(r.z))
    assert 2 * tau_w == pytest.approx(bulk + D_w[0] + D_w[-1], rel=1e-3)
    assert c[0] * (r.u[0] + 1.0) == pytest.approx(tau_w, rel=1e-6)                 # same τ both walls
    out = write_couette_outputs(r, tmp_path)
    assert (out / "couette.png").stat().st_size > 0 and (out / "couette.xdmf").exists()
    data = np.genfromtxt(out / "couette.csv", delimiter=",", names=True)
    assert np.allclose(data["T"], r.T)


# --- perturbed cooling: transverse shear mode (case 21) ------------------------------------------
@pytest.mark.parametrize("k_ratio", [0.5, 2.0])
def test_shear_mode_growth_matches_linear_theory(k_ratio):
    s = perturbed_cooling_shear(0.25, 0.9, 1.0, k_ratio, 5.0)
    assert s.k_perp == pytest.approx(0.47689, abs=1e-5)            # case 21 table
    assert s.exponent_measured == pytest.approx(s.exponent_theory, abs=0.02 * max(1, abs(s.exponent_theory)))


@pytest.mark.parametrize("box,e,efold", [(59.39, 0.9, 33.2), (59.39, 0.8, 17.1), (59.39, 0.95, 68.4)])
def test_shear_mode_efold_per_collision_case21_table(box, e, efold):
    """The most unstable mode of the periodic box L (k = 2π/L): collisions per e-fold of the PDE
    against the case-21 table (ν = 0.25, N = 1e5)."""
    kp = haff.shear_mode_cutoff(0.25, e, 1.0)
    s = perturbed_cooling_shear(0.25, e, 1.0, (2 * math.pi / box) / kp, 5.0, cells_per_wavelength=32)
    assert s.collisions_per_efold == pytest.approx(efold, rel=0.02)


@pytest.mark.parametrize("mode,k_ratio", [("sin", 0.5), ("cos", 0.5), ("sin", 2.0)])
def test_periodic_shear_mode_sine_and_cosine(mode, k_ratio):
    """A truly periodic box of length 2π/k (no mirror planes): the sine mode — odd about the box
    faces, impossible in a mirror box — grows (k < k_⊥) or decays (k > k_⊥) as linear theory says,
    like the cosine, and never turns into the other parity."""
    s = perturbed_cooling_shear(0.25, 0.9, 1.0, k_ratio, 5.0, mode=mode, boundary="periodic")
    assert s.exponent_measured == pytest.approx(s.exponent_theory, abs=0.005 * max(1, abs(s.exponent_theory)))
    assert s.leak < 1e-10


def test_periodic_shear_mode_on_a_periodic_square():
    """u_x = A sin(k y) on the square of side 2π/k, periodic along x and y (corner dofs included),
    12 cells per wavelength: exponent 1 − (k/k_⊥)² = 0.75 within 2 %."""
    s = perturbed_cooling_shear(0.25, 0.9, 1.0, 0.5, 5.0, mode="sin", boundary="periodic", dim=2,
                                cells_per_wavelength=12, rtol=1e-5)
    assert s.exponent_measured == pytest.approx(0.75, rel=0.02)
    assert s.leak < 1e-10


def test_couette_periodic_along_the_flow_matches_1d():
    """Plane Couette with the flow crossing periodic faces: 2D (x periodic, walls y±) and 3D
    (x, y periodic, walls z±), wall motion along x: the steady state equals the 1D solution."""
    from mpi4py import MPI
    from continuum import fields
    gap, nu, e, U = 20.0, 0.2, 0.9, 1.0
    r1 = couette_steady(gap, nu, e, n_cells=32)
    T0 = shear_temperature_guess(nu, e, 1.0, 2 * U / gap)
    for dim in (2, 3):
        ax = dim - 1
        msh = fields.create_mesh([0.0] * dim, [4.0] * (dim - 1) + [gap], [2] * (dim - 1) + [32],
                                 comm=MPI.COMM_WORLD)
        lo, hi = ("y-", "y+") if dim == 2 else ("z-", "z+")
        b = KineticBalance(msh, Gas(restitution=e), velocity_dim=3, periodic=("x", "y")[: dim - 1],
                           walls=[Wall(lo, (-U, 0, 0)), Wall(hi, (U, 0, 0))])
        b.set_state(nu, lambda x: np.vstack([-U + 2 * U * x[ax] / gap, 0 * x[0], 0 * x[0]]), T0)
        b.steady(0.5 / math.sqrt(T0))
        assert b.mass() / (4.0 ** (dim - 1) * gap) == pytest.approx(nu, rel=1e-12)
        nu_f, u_f, T_f = b.fields()
        for f, comp, ref in ((nu_f, None, r1.nu), (T_f, None, r1.T), (u_f, 0, r1.u), (u_f, 1, 0 * r1.u)):
            X, v = fields.gather(f, component=comp)
            i = np.abs(X[:, ax][:, None] - r1.z[None, :]).argmin(axis=1)
            assert np.max(np.abs(v - ref[i])) < 1e-6 * max(np.abs(ref).max(), 1.0)


# --- output -------------------------------------------------------------------------------------------
def test_cooling_outputs(tmp_path):
    r = homogeneous_cooling(0.2, 0.9, 1.0, t_end=2.0, dim=2, n=2, output_dir=tmp_path)
    for f in ("cooling.csv", "cooling.xdmf", "cooling.h5", "cooling.png"):
        assert (tmp_path / f).stat().st_size > 0
    data = np.genfromtxt(tmp_path / "cooling.csv", delimiter=",", names=True)
    assert np.allclose(data["T_mean"], r.T_mean) and np.allclose(data["T_haff"], r.T_haff)


# --- MPI: same answer as serial -----------------------------------------------------------------------
_MPI_SCRIPT = """
import numpy as np
from mpi4py import MPI
from continuum.kinetic.problems import couette_steady, homogeneous_cooling
from continuum.kinetic.problems import perturbed_cooling_shear
r = couette_steady(20.0, 0.2, 0.9, n_cells=32)
c = homogeneous_cooling(0.25, 0.9, 1.0, t_end=5.0, dim=2, n=4, adaptive=False, dt=0.25)
c3 = homogeneous_cooling(0.25, 0.9, 1.0, t_end=5.0, dim=3, n=3, adaptive=False, dt=0.25)
s = perturbed_cooling_shear(0.25, 0.9, 1.0, 0.5, 3.0, mode="sin", boundary="periodic", dim=2,
                            cells_per_wavelength=8, rtol=1e-5)
if MPI.COMM_WORLD.rank == 0:
    np.savez(OUT, z=r.z, nu=r.nu, u=r.u, T=r.T, Tc=c.T_mean, Tc3=c3.T_mean, spread3=c3.nu_spread,
             At=s.t, A=s.amplitude, leak=s.leak, size=MPI.COMM_WORLD.size)
"""


@pytest.mark.mpi
def test_mpi_two_ranks_same_as_serial(tmp_path):
    res = serial_and_two_ranks(tmp_path, _MPI_SCRIPT)
    assert int(res[2]["size"]) == 2
    for k in ("z", "nu", "u", "T"):
        scale = np.abs(res[1][k]).max()
        assert np.max(np.abs(res[1][k] - res[2][k])) < 1e-7 * scale, k
    assert np.max(np.abs(res[1]["Tc"] / res[2]["Tc"] - 1)) < 1e-9
    # periodic boxes split over two ranks (slaves with masters on the other rank)
    assert np.max(np.abs(res[1]["Tc3"] / res[2]["Tc3"] - 1)) < 1e-9 and res[2]["spread3"].max() < 1e-12
    assert len(res[1]["At"]) == len(res[2]["At"])
    assert np.max(np.abs(res[1]["A"] / res[2]["A"] - 1)) < 1e-8 and res[2]["leak"] < 1e-10


# --- gravity: isothermal atmosphere of an elastic gas ---------------------------------------------
def test_gravity_barometric_profile_with_carnahan_starling_pressure():
    """e = 1, specular floor and lid, g along z: the steady state has uniform T, u = 0 and
    d/dz[ρ_p ν T (1 + 4ν g0)] = −ρ_p ν g (case 22 EoS) — compared with a scipy integration."""
    from mpi4py import MPI
    from scipy.integrate import solve_ivp
    from continuum import fields
    H, g = 10.0, 0.1
    msh = fields.create_mesh([0.0], [H], [64], comm=MPI.COMM_WORLD)
    walls = [Wall("x-", (0.0,), kind="specular"), Wall("x+", (0.0,), kind="specular")]
    b = KineticBalance(msh, Gas(restitution=1.0), velocity_dim=1, walls=walls, gravity=(-g,))
    b.set_state(0.1, (0.0,), 1.0)
    b.steady(1.0, tol=1e-10)
    assert b.mass() / H == pytest.approx(0.1, rel=1e-12)
    nu, u, T = b.fields()
    X, vn = fields.gather(nu)
    _, vT = fields.gather(T)
    _, vu = fields.gather(u)
    o = np.argsort(X[:, 0])
    z, vn, vT = X[o, 0], vn[o], vT[o]
    assert np.ptp(vT) / vT.mean() < 1e-10 and np.abs(vu).max() < 1e-9
    Tm = vT.mean()

    def pz(n):   # d(ν Z(ν))/dν, Z = 1 + 4 ν g0_CS
        return (1 + 4 * n + 4 * n * n - 4 * n ** 3 + n ** 4) / (1 - n) ** 4

    sol = solve_ivp(lambda _, y: [-y[0] * g / (Tm * pz(y[0]))], (0, H), [vn[0]], t_eval=z,
                    rtol=1e-11, atol=1e-13)
    assert vn[0] / vn[-1] > 1.5                      # a real density gradient
    assert np.max(np.abs(sol.y[0] / vn - 1)) < 1e-4


# --- adaptive BDF2 ---------------------------------------------------------------------------------
def test_adaptive_bdf2_error_follows_tolerance():
    """Haff cooling to 20 τ: the error falls with rtol and the step count grows ~ rtol^(−1/3)."""
    res = {}
    for rtol in (1e-4, 1e-6):
        r = homogeneous_cooling(0.25, 0.7, 1.0, t_end=20 * haff.haff_time(0.25, 0.7, 1.0, 1.0),
                                dim=1, n=2, rtol=rtol)
        res[rtol] = (np.max(np.abs(r.T_mean / r.T_haff - 1)), len(r.t) - 1)
    (e4, n4), (e6, n6) = res[1e-4], res[1e-6]
    assert e6 < e4 / 10 and e6 < 1e-3
    assert 2.5 < n6 / n4 < 8.0          # 100^(1/3) = 4.6


def test_continuation_in_restitution_reaches_the_same_steady_state():
    """Steady Couette at e = 0.7 directly and through e = 0.95 → 0.85 → 0.7 (pseudo-transient at
    each): same mass, same profiles within 1e-3 (the two paths leave different amplitudes of the
    P1 odd–even ν mode, ~1e-5, see docs/continuum.md; the 64- vs 256-cell difference is ~1e-3)."""
    a = couette_steady(20.0, 0.2, 0.7, n_cells=64)
    b = couette_steady(20.0, 0.2, 0.7, n_cells=64, continuation=(0.95, 0.85))
    assert b.balance.gas.restitution == 0.7
    assert b.mean_nu_achieved == pytest.approx(0.2, rel=1e-10)
    assert np.max(np.abs(a.nu - b.nu)) < 1e-3 * 0.2
    assert np.max(np.abs(a.T / b.T - 1)) < 1e-3
    assert np.max(np.abs(a.u - b.u)) < 1e-4


def test_couette_on_a_2d_mesh_matches_1d():
    """The same Couette flow on a 2D mesh (walls y±, moving along the out-of-plane axis; mirror
    planes x±): x-independent and equal to the 1D solution (Johnson–Jackson walls with the
    padded normal in 2D; per-field dof coordinates)."""
    from mpi4py import MPI
    from continuum import fields
    gap, nu, e, U = 20.0, 0.2, 0.9, 1.0
    r1 = couette_steady(gap, nu, e, n_cells=32)
    msh = fields.create_mesh([0.0, 0.0], [2.0, gap], [2, 32], comm=MPI.COMM_WORLD)
    walls = [Wall("y-", (0, 0, -U)), Wall("y+", (0, 0, U)),
             Wall("x-", (0, 0, 0), kind="specular"), Wall("x+", (0, 0, 0), kind="specular")]
    b = KineticBalance(msh, Gas(restitution=e), velocity_dim=3, walls=walls)
    T0 = shear_temperature_guess(nu, e, 1.0, 2 * U / gap)
    b.set_state(nu, lambda x: np.vstack([0 * x[0], 0 * x[0], -U + 2 * U * x[1] / gap]), T0)
    b.steady(0.5 / math.sqrt(T0))
    assert b.mass() / (2 * gap) == pytest.approx(nu, rel=1e-12)
    nu_f, u_f, T_f = b.fields()
    data = {"nu": fields.gather(nu_f), "u": fields.gather(u_f, component=2), "T": fields.gather(T_f)}

    def column(key, xv):
        X, v = data[key]
        s = np.isclose(X[:, 0], xv)
        return v[s][np.argsort(X[s, 1])]

    for xv in (0.0, 1.0, 2.0):
        assert np.max(np.abs(column("nu", xv) - r1.nu)) < 5e-4
        assert np.max(np.abs(column("T", xv) / r1.T - 1)) < 3e-3
        assert np.max(np.abs(column("u", xv) - r1.u)) < 3e-4


def test_demo_kinetic_continuum_quick(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, str(ROOT / "demos" / "kinetic_continuum.py"), "--quick",
                        "--out", str(tmp_path)], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    for name in ("cooling.png", "couette.png", "onset.png"):
        assert f"picture: {tmp_path / name}" in p.stdout
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = np.genfromtxt(tmp_path / "cooling.csv", delimiter=",", names=True)
    assert np.max(np.abs(data["T_mean"] / data["T_haff"] - 1)) < 5e-3
    on = np.genfromtxt(tmp_path / "onset.csv", delimiter=",", names=True)
    assert on["E"][-1] / on["E_haff"][-1] > 1.1 and np.all(np.diff(on["C"]) > 0)


def test_taylor_hood_like_pair_removes_the_path_dependence(tmp_path):
    """degree=(1, 2, 2) (P1 ν, P2 u and T): the steady equations see the odd–even ν mode, so the
    direct and the continuation solve agree to solver tolerance; MMS order 2 for every field
    (ν's P1 limits u and T); P2 fields are written to XDMF through P1."""
    a = couette_steady(20.0, 0.2, 0.7, n_cells=32, degree=(1, 2, 2))
    b = couette_steady(20.0, 0.2, 0.7, n_cells=32, degree=(1, 2, 2), continuation=(0.95, 0.85))
    assert len(a.z) == 65 and np.all(np.diff(a.z) > 0)
    assert np.max(np.abs(a.nu - b.nu)) < 1e-7 and np.max(np.abs(a.T / b.T - 1)) < 1e-7
    assert a.mean_nu_achieved == pytest.approx(0.2, rel=1e-10)
    write_couette_outputs(a, tmp_path)
    assert (tmp_path / "couette.h5").stat().st_size > 0
    errs = [[mms_errors(n, 1, "space", "bdf2", dt=0.05, t_end=0.2, degree=(1, 2, 2)).errors[k]
             for k in ("nu", "u", "T")] for n in (8, 16, 32)]
    assert np.all(_orders(errs)[-1] > 1.9), _orders(errs)
