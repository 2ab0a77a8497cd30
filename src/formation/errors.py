"""Errors shared by modules that must not import each other (the simulator and the output writer)."""

from __future__ import annotations

import importlib.util
import math
from typing import Any

from formation.schema.errors import kind

__all__ = ["DISTRIBUTION", "MissingPackageError", "SimulationError", "count_text", "expect", "expect_supervisor",
           "install_line", "installed", "require"]

#: The name of the package on the index (``pip install formation-control``; the import name is ``formation``).
DISTRIBUTION = "formation-control"


def install_line(extra: str) -> str:
    """The command that installs the optional packages of ``extra``: ``pip install 'formation-control[EXTRA]'``."""
    return f"pip install '{DISTRIBUTION}[{extra}]'"


class MissingPackageError(ImportError):
    """An optional package that a feature needs is not installed; ``str(err)`` is one line ending in its
    install command (:func:`install_line`). The command line exits with code 2."""


def installed(module: str) -> bool:
    """Whether ``module`` (a top-level name: ``pyarrow``) can be imported, without importing it."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken parent package, a module set to None in sys.modules
        return False


def require(module: str, extra: str, what: str) -> None:
    """Raise :class:`MissingPackageError` unless ``module`` is installed.

    Parameters
    ----------
    module : str
        The module to find (``pyarrow``, ``distributed``, ``imageio_ffmpeg``).
    extra : str
        The extra of ``formation-control`` that installs it.
    what : str
        What needs it, the start of the message (``a sweep's results (Parquet)``): "WHAT needs MODULE, which
        is not installed: pip install 'formation-control[EXTRA]'".
    """
    if not installed(module):
        raise MissingPackageError(f"{what} needs {module}, which is not installed: {install_line(extra)}",
                                  name=module)


def count_text(count: float) -> str:
    """A count for a message: the integer exactly, with thousands separators, below 1e18; ``about 1e+32``
    above it; ``more than 1e308`` when it is not finite (an overflowing ratio)."""
    if not math.isfinite(count):
        return "more than 1e308"
    return f"{round(count):,}" if count < 1e18 else f"about {count:.0e}"


def expect(value: Any, types: type | tuple[type, ...], where: str, what: str) -> None:
    """Raise ``TypeError("where: expected what, got KIND")`` unless ``value`` is one of ``types``.

    The public Python API checks its arguments with it at its edge, so a wrong
    type is one clear line naming the argument, not an error from deep inside.
    """
    if not isinstance(value, types):
        raise TypeError(f"{where}: expected {what}, got {kind(value)}")


def expect_supervisor(value: Any, where: str) -> None:
    """A supervisor: a registered name (str) or an object with ``modes``, ``init`` and ``step``."""
    if isinstance(value, str):
        return
    if not (hasattr(value, "modes") and callable(getattr(value, "init", None))
            and callable(getattr(value, "step", None))):
        raise TypeError(
            f"{where}: expected a supervisor name (str) or a supervisor (modes, init, step), got {kind(value)}"
        )


class SimulationError(RuntimeError):
    """The simulation produced a non-finite state or input (one line for the user).

    Raised by :func:`formation.simulate` and :func:`formation.sim.simulate_batch`
    (and by :func:`formation.io.write_run` for a summary value that overflowed).

    Attributes
    ----------
    robot : str or None
        The robot whose state or input went non-finite.
    t : float or None
        The simulated time [s].
    mode : str or None
        The mode (controller) in force for that robot (``VR``, ``LL-case3`` ...).
    batch : int or None
        The scenario of the batch.
    detail : str
        The message without the batch index (what it says of that scenario alone).
    """

    def __init__(
        self,
        message: str,
        *,
        robot: str | None = None,
        t: float | None = None,
        mode: str | None = None,
        batch: int | None = None,
        detail: str | None = None,
    ) -> None:
        super().__init__(message)
        self.robot, self.t, self.mode, self.batch = robot, t, mode, batch
        self.detail = message if detail is None else detail
