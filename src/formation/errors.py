"""Errors shared by modules that must not import each other (the simulator and the output writer)."""

from __future__ import annotations

__all__ = ["SimulationError"]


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
