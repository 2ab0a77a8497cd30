"""The sliding-mode VR law: under a bounded disturbance its tracking error converges into its boundary layer,
within the bound of docs/control.md, where the linearising law's settles at d / K."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formation as fm
from formation.control import vr_sliding, vr_tracking
from formation.params import ControlParams
from formation.scenario import parse_scenario
from formation.sim import simulate_batch
from formation.uncertainty import DisturbanceParams

K, ETA, LAYER, V = 0.2, 1.0, 0.2, 2.5


def lane(law: str) -> fm.Scenario:
    """One follower 10 m behind-right of a reference at 2.5 m/s, its speed 20 % short of its command (a bounded
    disturbance of its VR point's velocity)."""
    doc = {"name": "lane", "sim": {"duration": 80.0, "dt": 0.01}, "gains": {"vr": K},
           "control": {"vr": law, "eta": ETA, "layer": LAYER},
           "disturbance": {"gain": [0.8, 1.0]},
           "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [V, 0.0]},
           "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [10.0, 10.0]}]}
    return parse_scenario(doc, "lane.toml")


def test_the_sliding_law_is_the_linear_one_plus_the_saturated_term() -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(-5, 5, (50, 3))
    off = np.column_stack([rng.uniform(-5, 5, 50), rng.uniform(1, 5, 50)])
    p, pdot, k = rng.uniform(-5, 5, (50, 2)), rng.uniform(-2, 2, (50, 2)), np.array([0.3, 0.5])
    from formation.kinematics import vr_point

    err = p - vr_point(q, off)
    want = vr_tracking(q, off, p, pdot + ETA * np.clip(err / LAYER, -1, 1), k)
    np.testing.assert_allclose(vr_sliding(q, off, p, pdot, k, ETA, LAYER), want, rtol=1e-12, atol=1e-12)


def test_under_a_bounded_disturbance_the_error_ends_in_the_layer() -> None:
    """Steady state, the VR point lags by d / (K + eta / layer) under sliding (inside the layer: 0.12 m) and by
    d / K under the linearising law (3.1 m), d = V (1 / 0.8 - 1) = 0.625 m/s the speed the follower loses (it
    commands V / 0.8 to make V)."""
    d = V * (1 / 0.8 - 1)
    for law, want in (("sliding", d / (K + ETA / LAYER)), ("linear", d / K)):
        s = fm.simulate(lane(law)).summary
        err = s["formation_error_final"]["F1"]
        assert err == pytest.approx(want, rel=0.1), (law, err, want)
    assert fm.simulate(lane("sliding")).summary["formation_error_final"]["F1"] < LAYER


def test_off_by_default_and_refused_by_numba() -> None:
    sc = lane("linear")
    assert sc.to_plant().control is None
    sliding = lane("sliding")
    assert sliding.to_plant().control == ControlParams(vr="sliding", eta=ETA, layer=LAYER)
    pytest.importorskip("numba")
    plain = dataclasses.replace(sliding, disturbance=DisturbanceParams())
    with pytest.raises(ValueError, match=r"the sliding-mode VR law \(the numpy engine runs it\)"):
        simulate_batch(plain.to_plant(), "vr-only", backend="numba")
