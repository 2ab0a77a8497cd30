"""What the backup filter covers, and the one line a scenario it does not cover is refused with.

:func:`check_plant` raises for a robot model the backups are not built for and for a moving obstacle;
:func:`plant_problem` gives that, and plans longer than
:data:`~formation.safety.backup.MAX_PLAN_STEPS` steps, as ``(key, message)`` of a scenario file. A
turning reference or a schedule is covered, by the stop backups (:mod:`formation.safety.backup_reference`).
"""

from __future__ import annotations

import numpy as np

from formation.dynamics import Unicycle, UnicycleAccel
from formation.plant import Plant
from formation.safety.backup import DEFAULT_BACKUP, MAX_PLAN_STEPS, BackupParams, model_rates, too_long

__all__ = ["check_plant", "moving_obstacle", "plant_problem"]


def moving_obstacle(plant: Plant) -> int | None:
    """The declared index of the first obstacle of ``plant`` that moves (a circle with a velocity), or ``None``."""
    obs = plant.obstacles
    if obs is None or not len(obs.velocity):
        return None
    moving = np.flatnonzero((obs.velocity != 0.0).any(axis=1))
    return int(obs.circle_owner()[moving[0]]) if moving.size else None


def check_plant(plant: Plant) -> None:
    """Raise ``ValueError`` for what the backups do not cover: another robot model, a moving obstacle."""
    model_rates(plant.dynamics)
    if moving_obstacle(plant) is not None:
        raise ValueError("backup filter: every obstacle must stand still (a moving circle is not covered: its "
                         "plans would have to keep clear of it for ever)")


def plant_problem(plant: Plant, params: BackupParams = DEFAULT_BACKUP) -> tuple[str, str] | None:
    """Why the backup filter cannot run on ``plant``, as ``(key, message)`` of a scenario file; ``None`` if it can.

    What :func:`check_plant` refuses (key ``dynamics.model``, ``obstacle[K].velocity``), and plans longer
    than :data:`~formation.safety.backup.MAX_PLAN_STEPS` steps (key ``supervisor.backup.horizon``,
    explicit or the default).
    :meth:`formation.scenario.Scenario.validate` refuses such a scenario
    under a supervisor ``<name>+backup`` with this message.
    """
    dyn = plant.dynamics
    if not isinstance(dyn, Unicycle | UnicycleAccel):
        return "dynamics.model", (f"the backup filter does not cover robot model {dyn.name!r} (its backups are "
                                  "built for 'unicycle' and 'unicycle-accel'); use another model or supervisor")
    k = moving_obstacle(plant)
    if k is not None:
        assert plant.obstacles is not None
        return f"obstacle[{k}].velocity", (f"the backup filter keeps clear of static obstacles only, and "
                                           f"{plant.obstacles.names[k]!r} moves (its plans would have to keep "
                                           "clear of it for ever); use +filter, or a static circle")
    ratio = params.horizon_of(plant) / plant.dt
    if not ratio <= MAX_PLAN_STEPS + 1e-9:
        return "supervisor.backup.horizon", too_long(params, plant, ratio)
    return None
