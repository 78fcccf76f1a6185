"""The spin barrier of the threaded step (dem/_kernels/sync.py): every thread sees every write made
before a barrier, and a team whose threads cannot run at the same time is refused, not deadlocked."""
import numba
import numpy as np
import pytest

from dem._kernels.sync import BAR_SIZE, barrier, join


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
