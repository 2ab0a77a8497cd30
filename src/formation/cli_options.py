"""The options several commands share: ``--supervisor`` (``--supervisors``), ``--backend``, positive numbers.

Each check turns a bad value into a :class:`~formation.cli_process.BadInputError`
naming the option (exit 2, one line).
"""

from __future__ import annotations

from formation import cli_help
from formation.cli_process import BadInputError
from formation.engine import BACKENDS
from formation.engine.registry import MODELS, SUPPORTED_SUPERVISORS, WRAPPERS
from formation.supervisor import supervisor_class
from formation.supervisor.base import UnknownSupervisorError

__all__ = ["BACKENDS_METAVAR", "BACKEND_HELP", "backend", "positive", "supervisor", "supervisor_option"]


def supervisor_option(opt: str, name: str | None) -> str | None:
    """``name`` if it is a supervisor's (or ``None``); else the error names ``opt``."""
    if name is not None:
        try:
            supervisor_class(name)
        except UnknownSupervisorError as err:
            raise BadInputError(f"{opt}: {err}") from None
    return name


def supervisor(name: str | None) -> str | None:
    """The value of ``--supervisor``, checked."""
    return supervisor_option("--supervisor", name)


#: Help of ``--backend`` (``run``; ``sweep`` says "scenarios'").
BACKEND_HELP = (f"Engine: numpy, numba (compiled, the same results; the models {', '.join(MODELS)} under "
                f"{', '.join(SUPPORTED_SUPERVISORS)}, each also "
                f"{'; '.join(f'+{w.suffix} on ' + ' and '.join(w.models) for w in WRAPPERS.values())}) "
                "or auto (default: the scenario's [sim] backend).")
#: Metavar of ``--backend``: its choices.
BACKENDS_METAVAR = cli_help.choices(BACKENDS)


def backend(name: str | None) -> str | None:
    """The value of ``--backend``, checked against :data:`formation.engine.BACKENDS`."""
    if name is not None and name not in BACKENDS:
        raise BadInputError(f"--backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
    return name


def positive(opt: str, x: float | None) -> float | None:
    """``x`` if ``None`` or a finite number > 0; else the error names ``opt``."""
    if x is not None and not (x > 0 and x < float("inf")):
        raise BadInputError(f"{opt}: expected a finite number > 0, got {x}")
    return x
