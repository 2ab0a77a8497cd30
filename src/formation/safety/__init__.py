"""Safety filters: supervisors around supervisors that keep robots apart (``docs/safety.md``).

:class:`SafetyFilter` wraps any supervisor and corrects its commands down the
priority chain so that every pair keeps ``s = 2D + margin`` at every step
(for the unicycle with unbounded inputs; see the docs for where that stops).
It is registered as the wrapper ``filter``: ``"<supervisor>+filter"``
(``proposed+filter``, ``vr-only+filter``, ...) is a supervisor name wherever
names are accepted (scenario files, ``--supervisor``, sweep specs,
:func:`formation.get_supervisor`), with :data:`DEFAULT_FILTER`; other
parameters through the constructor,
``SafetyFilter(get_supervisor("proposed"), FilterParams(margin=2.0))``.

:class:`BackupFilter` (wrapper ``backup``: ``"<supervisor>+backup"``) is the
filter certified under actuator and acceleration limits: committed backup
manoeuvres within the limits, mutual between all robots, and the certificate
at the start (:func:`certify_start`: ``infeasible`` starts detected and
counted apart).

:class:`RangeKeeper` (wrapper ``range``: ``"<supervisor>+range"``) keeps every follower within
``[robot] comm_range`` of the reference on purpose, by its speed (``proposed+range+filter``: the safety filter
outside it).
"""

from formation.safety.backup import DEFAULT_BACKUP, BackupParams
from formation.safety.backup_filter import BACKUP_STAGES, BackupFilter, BackupState, backup_inputs
from formation.safety.certificate import START_STATUSES, StartCertificate, certify_start, start_status
from formation.safety.discs import arc_to_point, circle_crossings, nearest_outside
from formation.safety.filter import FALLBACK, NOMINAL, SMOOTH, STAGES, FilterState, SafetyFilter, filter_inputs
from formation.safety.keep_range import RangeKeeper, RangeParams, RangeState
from formation.safety.params import DEFAULT_FILTER, PREDICTIONS, FilterParams
from formation.safety.qp import solve_qp2
from formation.supervisor.base import register_wrapper, wrapped_names

register_wrapper("filter", SafetyFilter)
register_wrapper("backup", BackupFilter)
register_wrapper("range", RangeKeeper)

__all__ = [
    "BACKUP_STAGES",
    "DEFAULT_BACKUP",
    "DEFAULT_FILTER",
    "FALLBACK",
    "NOMINAL",
    "PREDICTIONS",
    "SMOOTH",
    "STAGES",
    "START_STATUSES",
    "BackupFilter",
    "BackupParams",
    "BackupState",
    "FilterParams",
    "FilterState",
    "RangeKeeper",
    "RangeParams",
    "RangeState",
    "SafetyFilter",
    "StartCertificate",
    "arc_to_point",
    "backup_inputs",
    "certify_start",
    "circle_crossings",
    "filter_inputs",
    "nearest_outside",
    "solve_qp2",
    "start_status",
    "wrapped_names",
]
