"""Hertz–Mindlin tangential stiffness (validation case 7): k_t = 8 G* √(R* δ) against the tangent
normal stiffness dF_n/dδ = 2 E* √(R* δ): ratio 2(1 − ν)/(2 − ν) for one material (0.823529 for
ν = 0.3, 0.870056 for ν = 0.23), to machine precision, read from the kernel's force.

Validation case 7 lists 0.867052 for ν = 0.23; its own formula gives 1.54/1.77 = 0.870056 there
(0.867052 is the value at ν = 0.2347): we assert the formula."""
import math

import numpy as np
import pytest

from dem import SceneError, scene_from_dict
from dem.laws import build_tables

from conftest import scene_dict


def mindlin_scene(nu, E=1e7):
    d = scene_dict(dt=1e-6, normal={"law": "hertz", "youngs_modulus": E, "poisson_ratio": nu,
                                    "restitution": 0.5},
                   tangential={"mindlin": True, "friction": 1e3})
    d["particles"] = {"count": 2, "size": {"distribution": "mono", "diameter": 1.0}, "placement": "random",
                      "velocity": {"kind": "rest"}}
    return scene_from_dict(d)


@pytest.mark.parametrize("nu, ratio", [(0.3, 0.823529), (0.23, 0.870056)])
def test_tangential_to_normal_stiffness_ratio(nu, ratio):
    from dem._kernels.forces import pair_force
    from dem._kernels.laws import OUTW
    sc = mindlin_scene(nu)
    t = build_tables(sc)
    assert t.mindlin and t.normal_law == "hertz" and t.history_width == 3
    delta, xi = 1e-3, 1e-5
    pk = np.zeros((2, 8))
    pk[0, 0], pk[1, 0] = 0.5 - delta / 2, -0.5 + delta / 2
    pk[:, 6] = 0.5
    pk[:, 7] = 1.0
    hist = np.array([[0.0, xi, 0.0]])
    out = np.zeros((1, OUTW))
    assert pair_force(t.laws, 0, 1, 0.0, 0.0, 0.0, pk, np.zeros((2, 3)), np.zeros(2, dtype=np.int32), t.pair,
                      hist, 0, 0.0, out, 0)
    kt = -out[0, 1] / xi                                  # v_t = 0, dt = 0: f_t = −k_t ξ
    K = t.pair[0, 0, 17]                                  # (4/3) E* (per √R*)
    dfn = 1.5 * K * math.sqrt(0.25) * math.sqrt(delta)    # dF_n/dδ = (3/2) K √(R*) √δ
    assert kt / dfn == pytest.approx(2 * (1 - nu) / (2 - nu), rel=1e-13)
    assert kt / dfn == pytest.approx(ratio, abs=1e-6)


def test_mindlin_needs_hertz_from_moduli():
    d = scene_dict(normal={"law": "hertz", "stiffness": 1e5, "restitution": 0.5},
                   tangential={"mindlin": True, "friction": 0.5})
    d["particles"] = {"count": 2, "size": {"distribution": "mono", "diameter": 1.0}, "placement": "random",
                      "velocity": {"kind": "rest"}}
    with pytest.raises(SceneError, match=r"mindlin = true needs a hertz normal law given by youngs_modulus"):
        scene_from_dict(d)
    d["interactions"][0]["tangential"] = {"mindlin": True, "friction": 0.5, "stiffness": 1.0}
    d["interactions"][0]["normal"] = {"law": "hertz", "youngs_modulus": 1e7, "poisson_ratio": 0.3,
                                      "restitution": 0.5}
    with pytest.raises(SceneError, match=r"tangential.stiffness = 1.0 is not taken with .*mindlin = true"):
        scene_from_dict(d)
