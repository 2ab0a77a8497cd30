"""Scenarios shared by the tests of today's methods (test_cbf.py, test_orca.py)."""

from __future__ import annotations

import math

import formation as fm

F, R = fm.FollowerSpec, fm.ReferenceSpec


def scenario(followers, gains=(0.5, 0.5), duration=20.0) -> fm.Scenario:
    return fm.Scenario(
        reference=R(pose=(0.0, 0.0, 0.0), velocity=(2.5, 0.0)), followers=tuple(followers),
        sim=fm.SimParams(duration=duration, dt=0.01), gains=fm.Gains(vr=gains),
    )


#: Crafted head-on encounters: under VR tracking alone every one ends in contact.
HEAD_ON = {
    "followers-swap": [F("F1", (-10.0, 25.0, -math.pi / 2), (10.0, 10.0)),
                       F("F2", (-10.0, -25.0, math.pi / 2), (-10.0, 10.0))],
    "followers-swap-abreast": [F("F1", (-10.0, 25.0, 0.0), (10.0, 10.0)),
                               F("F2", (-10.0, -25.0, 0.0), (-10.0, 10.0))],
    "through-the-reference": [F("F1", (30.0, 0.5, 0.0), (0.0, 10.0))],
    "three-followers": [F("F1", (-10.0, 25.0, 0.0), (10.0, 10.0)), F("F2", (-10.0, -25.0, 0.0), (-10.0, 10.0)),
                        F("F3", (30.0, 0.0, 0.0), (0.0, 15.0))],
}
