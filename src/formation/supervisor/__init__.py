"""Hybrid switching supervisors, one module each, registered by name.

``vr-only``: VR tracking only (the paper's starting problem);
``baseline``: Jongusuk and Mita 2001 (Sec. 2.4-2.5);
``proposed``: the paper's four-case scheme (Sec. 3);
``groups``: the platoon in the paper's three-robot groups, the scheme inside and between them (Sec. 6).
Today's methods for comparison (``cbf``, ``orca``) are in
:mod:`formation.comparators`, registered the same way.
"""

# Registration order is the one order every list of supervisors follows (supervisor_names()): the paper's.
# isort: off
from formation.supervisor import vr_only  # noqa: F401  (registration)
from formation.supervisor import baseline  # noqa: F401
from formation.supervisor import proposed  # noqa: F401
from formation.supervisor import groups  # noqa: F401
# isort: on
from collections.abc import Iterable

from formation.supervisor.base import (
    Mode,
    ModeState,
    Supervisor,
    decide_where_busy,
    get_supervisor,
    is_supervisor_name,
    known_modes,
    name_parts,
    register,
    supervisor_class,
    supervisor_names,
    wrapper_suffixes,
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
    "supervisor_order",
]


def supervisor_order(names: Iterable[str]) -> list[str]:
    """``names`` in the one order of every list of supervisors (help, sweep tables, reports), repeats dropped.

    The order of :func:`supervisor_names`; a wrapped name follows its
    supervisor (``proposed``, ``proposed+filter``); names that are not
    registered keep their order, at the end.
    """
    rank = {n: k for k, n in enumerate(supervisor_names())}
    wraps = {w: k for k, w in enumerate(wrapper_suffixes())}

    def key(name: str) -> tuple[int, tuple[int, ...]]:
        if not is_supervisor_name(name):
            return len(rank), ()
        first, *rest = name_parts(name)
        return rank[first], tuple(wraps[w] for w in rest)

    return sorted(dict.fromkeys(names), key=key)
