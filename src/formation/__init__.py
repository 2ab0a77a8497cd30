"""formation: leader-follower formation control of unicycle robots with collision avoidance.

Implements Virtual Robot tracking, l-l control and the reactive switching
schemes of "Controlling formations of multiple mobile robots with inter-robot
collision avoidance" (the paper), with the Jongusuk-Mita scheme as baseline.

Quick use::

    import formation as fm
    res = fm.simulate(fm.load_scenario("paper"))          # proposed supervisor
    res.summary["contact"], res.to_frame().head()
    fig, ax = res.plot()
"""

from formation import registry  # noqa: F401  (registers the built-in models, supervisors and wrappers)
from formation._version import __version__ as __version__
from formation.dynamics import Dynamics, dynamics_names, get_dynamics, register_dynamics
from formation.io.mcap_export import export_mcap
from formation.live import run_live
from formation.obstacles import Obstacles
from formation.params import Gains, LLParams, RobotParams, SimParams, SwitchParams
from formation.plant import Plant
from formation.report import write_report
from formation.run import Run
from formation.scenario import (
    FollowerSpec,
    ObstacleSpec,
    ReferenceSpec,
    Scenario,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    parse_scenario,
)
from formation.sim import BatchResult, SimulationError, simulate, simulate_batch
from formation.supervisor import Mode, Supervisor, get_supervisor, register, supervisor_names
from formation.sweep import (
    Draw,
    SweepSpec,
    builtin_sweeps,
    load_sweep_spec,
    replay_trial,
    run_scenarios,
    run_sweep,
)
from formation.view import write_view

#: The former name of :class:`Run` (what :func:`simulate` returns).
Result = Run

__all__ = [
    "BatchResult",
    "Draw",
    "Dynamics",
    "FollowerSpec",
    "Gains",
    "LLParams",
    "Mode",
    "ObstacleSpec",
    "Obstacles",
    "Plant",
    "ReferenceSpec",
    "Result",
    "RobotParams",
    "Run",
    "Scenario",
    "ScenarioError",
    "SimParams",
    "SimulationError",
    "Supervisor",
    "SweepSpec",
    "SwitchParams",
    "builtin_scenarios",
    "builtin_sweeps",
    "dynamics_names",
    "export_mcap",
    "get_dynamics",
    "get_supervisor",
    "load_scenario",
    "load_sweep_spec",
    "parse_scenario",
    "register",
    "register_dynamics",
    "replay_trial",
    "run_live",
    "run_scenarios",
    "run_sweep",
    "simulate",
    "simulate_batch",
    "supervisor_names",
    "write_report",
    "write_view",
]
