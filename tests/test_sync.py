"""The spin barrier of the threaded step (dem/_kernels/sync.py): every thread sees every write made
before a barrier, and a team whose threads cannot run at the same time is refused, not deadlocked;
the clock and the rebalancing of the threads' work shares (soft._rebalance)."""
import time

import numba
import numpy as np
import pytest

from dem._kernels.soft import SHARE_SPREAD, _rebalance
from dem._kernels.sync import BAR_SIZE, barrier, join, monotonic


@numba.njit(parallel=True, cache=False)
def _rounds(bar, nt, rounds, data, seen):
    for t in numba.prange(nt):
        if not join(bar, nt):
            seen[t] = -1
            continue
        bad = 0
        for r in range(rounds):
            data[t] = r
            barrier(bar, nt)
            for u in range(nt):
                if data[u] != r:
                    bad += 1
            barrier(bar, nt)
        seen[t] = bad


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads")
def test_barrier_orders_every_round_and_join_refuses_a_serialised_team():
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(2)
        bar = np.zeros(BAR_SIZE, dtype=np.int64)
        data = np.zeros(2, dtype=np.int64)
        seen = np.full(2, 99, dtype=np.int64)
        _rounds(bar, 2, 20000, data, seen)
        assert seen.tolist() == [0, 0]          # no thread ever read the other's old round
        # one thread for a team of two: the first iteration would wait forever at the first barrier
        numba.set_num_threads(1)
        bar[:] = 0
        _rounds(bar, 2, 10, data, seen)
        assert seen.tolist() == [-1, -1]
    finally:
        numba.set_num_threads(before)


@numba.njit(cache=False)
def _clock_pair():
    return monotonic(), monotonic()


def test_monotonic_is_the_monotonic_clock():
    before = time.monotonic()
    a, b = _clock_pair()
    after = time.monotonic()
    assert before - 1e-3 <= a <= b <= after + 1e-3


def test_rebalance_moves_the_shares_halfway_and_within_bounds():
    """Thread 1 took twice as long for its half: the equalising shares are (2/3, 1/3), and the
    new ones lie halfway; a far slower thread is held at (1 - SHARE_SPREAD)/nt; a thread that
    measured nothing (no clock) leaves the shares alone."""
    share = np.array([0.5, 0.5])
    _rebalance(share, np.array([1.0, 2.0]))
    assert np.allclose(share, [0.5 * 0.5 + 0.5 * 2 / 3, 0.5 * 0.5 + 0.5 / 3], rtol=0, atol=1e-15)
    share = np.array([0.5, 0.5])
    for _ in range(20):
        _rebalance(share, np.array([1.0, 100.0]))
    lo = (1 - SHARE_SPREAD) / 2
    assert abs(share.sum() - 1) < 1e-15 and share[1] >= lo - 1e-15 and share[1] < lo + 0.05
    share = np.array([0.6, 0.4])
    _rebalance(share, np.array([0.0, 1.0]))
    assert np.array_equal(share, [0.6, 0.4])
