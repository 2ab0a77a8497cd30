"""Hybrid switching supervisors, one module each, registered by name.

``vr-only``: VR tracking only (the paper's starting problem);
``baseline``: Jongusuk and Mita 2001 (Sec. 2.4-2.5);
``proposed``: the paper's four-case scheme (Sec. 3).
Today's methods for comparison (``cbf``, ``orca``) are in
:mod:`formation.comparators`, registered the same way.
"""

from formation.supervisor import baseline, proposed, vr_only  # noqa: F401  (registration)
from formation.supervisor.base import (
    Mode,
    ModeState,
    Supervisor,
    decide_where_busy,
    get_supervisor,
    known_modes,
    register,
    supervisor_class,
    supervisor_names,
)
from formation.supervisor.geometry import Geometry

__all__ = [
    "Geometry",
    "Mode",
    "ModeState",
    "Supervisor",
    "decide_where_busy",
    "get_supervisor",
    "known_modes",
    "register",
    "supervisor_class",
    "supervisor_names",
]
