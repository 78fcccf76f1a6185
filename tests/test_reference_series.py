"""The four reference scenes and the settled pile give, bit for bit, the series of the commit
before the redesign of the code's homes (walls, contact laws, run loop): every column of every row,
and the final state (x, v, ω in id order).

The fixtures in tests/fixtures/reference_series/ were written at commit 9b88ee5, with 'arcp'
taken out of its JIT flags as dem/jit.py now has it, by ``tests/fixtures/make_reference_series.py``
(one thread, the whole run of each scene; the settled pile is the settle scene run 10⁴ steps past
its 75000). Here the long runs take two
threads: a threaded run gives the serial bits (tests/test_run.py), so this also checks that.
"""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from dem import Simulation, load_scene, reference_scene
from dem.io import read_series_csv

FIXTURES = Path(__file__).parent / "fixtures" / "reference_series"


def _fixture_script():
    spec = importlib.util.spec_from_file_location("make_reference_series",
                                                  Path(__file__).parent / "fixtures" / "make_reference_series.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


#: the digest the fixtures were written with (tests/fixtures/make_reference_series.py)
state_digest = _fixture_script().state_digest


def assert_same_series(series: dict, case: str, upto_step=None):
    ref = read_series_csv(FIXTURES / f"{case}.csv")
    rows = len(ref["step"])
    assert list(series) == list(ref), (list(series), list(ref))
    for col, want in ref.items():
        got = np.asarray(series[col])
        if upto_step is not None:
            got = got[np.asarray(series["step"]) <= upto_step]
        assert got.shape == (rows,), (case, col, got.shape, rows)
        bad = np.flatnonzero(got != want)
        assert bad.size == 0, (f"{case}: column {col} differs first at row {bad[0] if bad.size else -1} "
                               f"(step {ref['step'][bad[0]] if bad.size else -1}): {got[bad[:1]]} vs "
                               f"{want[bad[:1]]}; {bad.size} rows differ")


def assert_same_state(sim, case: str):
    meta = json.loads((FIXTURES / f"{case}.json").read_text())
    assert sim.step_count == meta["steps"]
    assert state_digest(sim.state) == meta["final_state_sha256"], case


@pytest.mark.parametrize("case, threads", [("collision_r09", 1), ("cooling_n2000", 1),
                                           ("cooling_n20000", 2)])
def test_reference_scene_series_unchanged(case, threads):
    sim = Simulation(load_scene(reference_scene(case)), threads=threads).run()
    assert_same_series(sim.series, case)
    assert_same_state(sim, case)


def test_settle_and_settled_pile_unchanged():
    """The settle scene's whole run (75000 steps, mostly the dilute fall) and then 10⁴ steps of
    the settled pile (dense, frictional, few list rebuilds), in one run on two threads."""
    sc = load_scene(reference_scene("settle_n10000"))
    sim = Simulation(sc, threads=2).run()
    assert_same_series(sim.series, "settle_n10000")
    assert_same_state(sim, "settle_n10000")
    sim.run(steps=85000)
    assert_same_series(sim.series, "settled_pile")
    assert_same_state(sim, "settled_pile")
