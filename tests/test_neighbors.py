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


def _grid_keys(x, lo, L, periodic, cutoff, dim, slow):
    """Cell coordinates of each particle, as a key tuple with axis slow first, then the others."""
    nc, cs = kc.grid_shape(L, periodic, cutoff, dim)
    c = np.floor((x - lo) / cs).astype(np.int64)
    c = np.where(np.asarray(periodic)[None, :], c % nc, np.clip(c, 0, nc - 1))
    rest = [a for a in range(3) if a != slow]
    return c[:, slow], c[:, rest[0]], c[:, rest[1]]


@pytest.mark.parametrize("slow", [0, 1, 2])
def test_cell_order_sorts_along_the_slab_axis(slow):
    """cell_order(.., slow): a stable permutation whose cells run with axis slow slowest, the other
    two in increasing order (np.lexsort of the cell coordinates, particle index last); slow = 0 is
    the order bin_particles fills its cells in."""
    rng = np.random.default_rng(5)
    lo = np.array([-1.0, 0.0, 2.0])
    L = np.array([6.0, 9.0, 5.0])
    periodic = np.array([True, False, True])
    x = lo + rng.random((700, 3)) * L
    order = kc.cell_order(x, lo, L, periodic, 1.1, 3, slow)
    k0, k1, k2 = _grid_keys(x, lo, L, periodic, 1.1, 3, slow)
    ref = np.lexsort((np.arange(x.shape[0]), k2, k1, k0))
    assert np.array_equal(order, ref)
    if slow == 0:
        nc, cs = kc.grid_shape(L, periodic, 1.1, 3)
        assert np.array_equal(order, kc.bin_particles(x, lo, cs, nc, periodic)[1])


def test_slab_axis_picks_the_smallest_faces():
    """A pile on a floor in an x-y periodic box is cut across z (one face of 20 x 20 against two of
    20 x 22 across x); a cube filled alike is cut across x whatever the last digits of its extents;
    a tall 2D channel periodic in x with walls in y is cut across y; an axis needs at most 3/4 of
    the faces of x to be chosen."""
    rng = np.random.default_rng(2)
    L = np.array([20.0, 20.0, 50.0])
    pile = rng.random((2000, 3)) * [20.0, 20.0, 22.0]
    assert kc.slab_axis(pile, L, np.array([True, True, False]), 3) == 2
    gas = rng.random((2000, 3)) * 20.0
    gas[0, 1] = 0.0
    gas[1, 1] = 20.0  # y spans a little more than x and z: still x
    assert kc.slab_axis(gas, np.full(3, 20.0), np.array([True, True, True]), 3) == 0
    tall = np.column_stack([rng.random(500) * 10.0, rng.random(500) * 100.0, np.zeros(500)])
    assert kc.slab_axis(tall, np.array([10.0, 100.0, 1.0]), np.array([True, False, False]), 2) == 1
    # x periodic (2 faces of 10) against y walls (1 face of 16): 20 vs 16 > 3/4 * 20, so x
    flat = np.column_stack([rng.random(500) * 16.0, rng.random(500) * 10.0, np.zeros(500)])
    flat[0, 0], flat[1, 0], flat[0, 1], flat[1, 1] = 0.0, 16.0, 0.0, 10.0
    assert kc.slab_axis(flat, np.array([16.0, 10.0, 1.0]), np.array([True, False, False]), 2) == 0
    assert kc.slab_axis(np.empty((0, 3)), L, np.array([True, True, False]), 3) == 0
