"""formation: collision-free leader-follower formation control of unicycle robots.

Implements Virtual Robot tracking, l-l control and the reactive switching
schemes of "Controlling formations of multiple mobile robots with inter-robot
collision avoidance" (the paper), with the Jongusuk-Mita scheme as baseline.

Quick use::

    import formation as fm
    res = fm.simulate(fm.load_scenario("paper"))          # proposed supervisor
    res.summary["contact"], res.to_frame().head()
    fig, ax = res.plot()
"""

from formation.params import Gains, LLParams, RobotParams, SimParams, SwitchParams
from formation.plant import Plant
from formation.scenario import (
    FollowerSpec,
    ReferenceSpec,
    Scenario,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    parse_scenario,
)
from formation.sim import BatchResult, Result, SimulationError, simulate, simulate_batch
from formation.supervisor import get_supervisor, register, supervisor_names

__version__ = "0.1.0"

__all__ = [
    "BatchResult",
    "FollowerSpec",
    "Gains",
    "LLParams",
    "Plant",
    "ReferenceSpec",
    "Result",
    "RobotParams",
    "Scenario",
    "ScenarioError",
    "SimParams",
    "SimulationError",
    "SwitchParams",
    "builtin_scenarios",
    "get_supervisor",
    "load_scenario",
    "parse_scenario",
    "register",
    "simulate",
    "simulate_batch",
    "supervisor_names",
]
