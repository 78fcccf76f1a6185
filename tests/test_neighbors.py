"""Neighbour search against scipy's cKDTree and brute force (method cross-check)."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from dem._kernels import cells as kc


def reference_pairs(x, radius, skin, L, periodic):
    """All pairs with |x_i − x_j| < a_i + a_j + skin (minimum image on periodic axes)."""
    rmax = 2 * radius.max() + skin
    if all(periodic):
        tree = cKDTree(np.mod(x, L), boxsize=L)
        cand = tree.query_pairs(rmax, output_type="ndarray")
    else:
        # shift periodic axes into the box and use a large box on the others
        cand = np.array([(i, j) for i in range(len(x)) for j in range(i + 1, len(x))])
    out = set()
    for i, j in cand:
        d = x[i] - x[j]
        for a in range(3):
            if periodic[a]:
                d[a] -= L[a] * np.round(d[a] / L[a])
        if d @ d < (radius[i] + radius[j] + skin) ** 2:
            out.add((min(i, j), max(i, j)))
    return out


def listed_pairs(ptr, nbr):
    return {(i, int(nbr[p])) for i in range(len(ptr) - 1) for p in range(ptr[i], ptr[i + 1])}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("periodic", [(True, True, True), (False, False, False), (True, False, True)])
@pytest.mark.parametrize("poly", [False, True])
def test_cells_equal_reference(dim, periodic, poly):
    rng = np.random.default_rng(7 + dim + 2 * sum(periodic) + poly)
    n = 600 if dim == 3 else 300
    L = np.array([9.0, 8.0, 7.0 if dim == 3 else 1.0])
    x = rng.random((n, 3)) * L
    if dim == 2:
        x[:, 2] = 0.0
    per = np.array([periodic[0], periodic[1], periodic[2] and dim == 3])
    # unwrapped positions: some particles several box lengths away along periodic axes
    x[: n // 5] += np.where(per, L, 0.0) * rng.integers(-3, 4, (n // 5, 3))
    radius = rng.uniform(0.2, 0.6, n) if poly else np.full(n, 0.5)
    skin = 0.15
    cutoff = 2 * radius.max() + skin
    ptr, nbr, shift = kc.build_list(x, radius, skin, np.zeros(3), L, per, cutoff, dim)
    ref = reference_pairs(x, radius, skin, L, per)
    got = listed_pairs(ptr, nbr)
    assert got == ref
    # rows sorted and the shift gives the minimum image
    for i in range(n):
        row = nbr[ptr[i]:ptr[i + 1]]
        assert np.all(np.diff(row) > 0) and np.all(row > i)
    rows = np.repeat(np.arange(n), np.diff(ptr))
    d = x[rows] - x[nbr] + shift
    assert np.all(np.abs(d) <= L / 2 + 1e-12)
    bp, bn = kc.brute_force_pairs(x, radius, skin, L, per)
    assert listed_pairs(bp, bn) == ref


def test_parallel_build_equals_serial():
    rng = np.random.default_rng(3)
    n = 2000
    L = np.full(3, 14.0)
    x = rng.random((n, 3)) * L
    radius = np.full(n, 0.5)
    per = np.array([True, True, True])
    a = kc.build_list(x, radius, 0.1, np.zeros(3), L, per, 1.1, 3)
    b = kc.build_list_parallel(x, radius, 0.1, np.zeros(3), L, per, 1.1, 3)
    for u, v in zip(a, b):
        assert np.array_equal(u, v)


def test_small_grids_equal_brute_force():
    """Grids of 1, 2 and 3 cells along an axis, periodic or open (where the scan's neighbour
    ranges along z wrap, cover the whole column or are cut): both builders list exactly the
    brute-force pairs, with the minimum-image shift, unwrapped images included."""
    rng = np.random.default_rng(11)
    skin = 0.1
    cutoff = 1.0 + skin
    for dim in (2, 3):
        for ncell in (1, 2, 3):
            for per in ((True, True, True), (False, False, False), (True, False, True), (False, True, False)):
                periodic = np.array([per[0], per[1], per[2] and dim == 3])
                L = np.ones(3)
                L[:dim] = cutoff * ncell * (1.0 + 0.3 * rng.random(dim))
                n = 40
                x = np.zeros((n, 3))
                x[:, :dim] = rng.random((n, dim)) * L[:dim]
                x[:, :dim] += rng.integers(-2, 3, (n, dim)) * np.where(periodic, L, 0.0)[:dim]
                radius = rng.uniform(0.2, 0.5, n)
                bp, bn = kc.brute_force_pairs(x, radius, skin, L, periodic)
                for build in (kc.build_list, kc.build_list_parallel):
                    ptr, nbr, shift = build(x, radius, skin, np.zeros(3), L, periodic, cutoff, dim)
                    assert np.array_equal(ptr, bp) and np.array_equal(nbr, bn), (dim, ncell, per, build)
                    rows = np.repeat(np.arange(n), np.diff(ptr))
                    d = x[rows] - x[nbr] + shift
                    assert np.all(np.einsum("ij,ij->i", d, d) < (radius[rows] + radius[nbr] + skin) ** 2)


def test_history_transfer_keeps_common_pairs():
    old_ptr = np.array([0, 2, 3, 3])
    old_nbr = np.array([1, 2, 2])
    old_h = np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    new_ptr = np.array([0, 1, 2, 2])
    new_nbr = np.array([2, 2])
    h = kc.transfer_history(old_ptr, old_nbr, old_h, new_ptr, new_nbr, 3)
    assert h[:, 0].tolist() == [2.0, 3.0]
