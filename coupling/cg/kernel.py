"""The smoothing kernel φ — MercuryCG's second choice: its cutoff, its normalisation, its values.

Kernels (width w; cutoff c), each normalised in the D_k resolved dimensions (∫ φ d^{D_k}r = 1):

    gaussian   f = exp(−s²/(2w²)), cut at c = 3w and renormalised (MercuryDPM's ``Gauss``)
    lucy       f = (1 + 3x)(1 − x)³, x = s/c, c = w                (MercuryDPM's ``Lucy``)
    heaviside  f = 1, c = w                                         (binning)

A polynomial kernel's width is its cutoff (MercuryDPM's convention). The loops that sum the kernel
over particles and contacts are Numba functions in :mod:`coupling.cg._kernels`; this module is
what the Python layer and the users call. Equations and measured constants: docs/cg.md, *Kernels*.
"""
from __future__ import annotations

import math

import numpy as np

from . import _kernels as K

__all__ = ["KERNELS", "GAUSSIAN_CUTOFF", "kernel_cutoff", "kernel_norm", "kernel_value"]

#: kernel name -> id of the Numba kernels
KERNELS = {"gaussian": K.GAUSSIAN, "lucy": K.LUCY, "heaviside": K.HEAVISIDE}
#: Gaussian cutoff in units of its width (MercuryDPM: 3w)
GAUSSIAN_CUTOFF = 3.0


def kernel_cutoff(kernel: str, width: float) -> float:
    """Cutoff radius c [length] of a kernel of width w: Gaussian 3w, Lucy and Heaviside w."""
    _kernel_id(kernel)
    return GAUSSIAN_CUTOFF * width if kernel == "gaussian" else float(width)


def kernel_norm(kernel: str, dim: int, width: float) -> float:
    """Prefactor A with ∫ A f(|r|) d^D r = 1 over R^D for D = ``dim`` ∈ {0, 1, 2, 3} [1/L^D].

    Gaussian cut at c = 3w (MercuryDPM; validation case 31):
        1/A = √(2π) w erf(3/√2)                        (D = 1; mass inside 3w: 0.997300)
        1/A = 2π w² (1 − e^{−9/2})                      (D = 2)
        1/A = (2π w²)^{3/2} [erf(3/√2) − 3√(2/π) e^{−9/2}]   (D = 3; 0.970709)
    Lucy (1 + 3x)(1 − x)³, x = |r|/c:  A = 5/(4c), 5/(π c²), 105/(16π c³).
    Heaviside: A = 1/(2c), 1/(π c²), 3/(4π c³).  D = 0 (every axis averaged): A = 1.
    """
    kid = _kernel_id(kernel)
    if dim not in (0, 1, 2, 3):
        raise ValueError(f"kernel dimension = {dim!r}: allowed 0, 1, 2, 3")
    if dim == 0:
        return 1.0
    c = kernel_cutoff(kernel, width)
    if kid == K.GAUSSIAN:
        k = GAUSSIAN_CUTOFF
        w = float(width)
        if dim == 1:
            z = math.sqrt(2.0 * math.pi) * w * math.erf(k / math.sqrt(2.0))
        elif dim == 2:
            z = 2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * k * k))
        else:
            z = (2.0 * math.pi * w * w) ** 1.5 * (math.erf(k / math.sqrt(2.0))
                                                  - math.sqrt(2.0 / math.pi) * k * math.exp(-0.5 * k * k))
        return 1.0 / z
    if kid == K.LUCY:
        return {1: 5.0 / (4.0 * c), 2: 5.0 / (math.pi * c * c), 3: 105.0 / (16.0 * math.pi * c ** 3)}[dim]
    return {1: 1.0 / (2.0 * c), 2: 1.0 / (math.pi * c * c), 3: 3.0 / (4.0 * math.pi * c ** 3)}[dim]


def kernel_value(kernel: str, dim: int, width: float, distance) -> np.ndarray:
    """Normalised kernel φ(|r|) in ``dim`` dimensions at the given distances [1/L^D]."""
    d = np.asarray(distance, dtype=np.float64)
    c = kernel_cutoff(kernel, width)
    return kernel_norm(kernel, dim, width) * K.profile_numpy(_kernel_id(kernel), d * d, float(width), c)


def _kernel_id(kernel) -> int:
    if kernel not in KERNELS:
        raise ValueError(f"kernel = {kernel!r} unknown; allowed: {', '.join(KERNELS)}")
    return KERNELS[kernel]
