"""Hybrid switching supervisors, one module each, registered by name.

``vr-only``: VR tracking only (the paper's starting problem);
``baseline``: Jongusuk and Mita 2001 (Sec. 2.4-2.5);
``proposed``: the paper's four-case scheme (Sec. 3).
"""

from formation.supervisor import baseline, proposed, vr_only  # noqa: F401  (registration)
from formation.supervisor.base import (
    MODE_NAMES,
    Supervisor,
    SupervisorState,
    get_supervisor,
    register,
    supervisor_names,
)

__all__ = [
    "MODE_NAMES",
    "Supervisor",
    "SupervisorState",
    "get_supervisor",
    "register",
    "supervisor_names",
]

import formation.baselines  # noqa: F401  (registers today's methods: cbf, orca)
