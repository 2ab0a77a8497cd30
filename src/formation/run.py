"""One simulated scenario: :class:`Run`, the shape every consumer reads.

:func:`formation.simulate` returns a Run, :func:`formation.io.read_run` reads
one back from a run folder, and figures and animations draw one. This module
imports neither :mod:`formation.io` nor the plotting modules: :meth:`Run.plot`
loads :mod:`formation.plot` only when called.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.dynamics import POSE_STATES, UNICYCLE_INPUTS
from formation.events import EVENT_COLUMNS
from formation.kinematics import Array, IntArray, vrr_point
from formation.metrics import formation_error
from formation.supervisor.base import MODE_REF, MODE_VR, Mode

if TYPE_CHECKING:
    import pandas as pd

    from formation.scenario import Scenario

__all__ = ["Run", "column_names", "modes_from_names"]


def column_names(states: tuple[str, ...], inputs: tuple[str, ...]) -> tuple[str, ...]:
    """State and input columns of ``trajectory.csv``: ``x, y, theta, v, omega`` for the unicycle.

    An input that shares a state's name (a model with velocity states) is
    written as ``<name>_cmd``.
    """
    return (*states, *(f"{u}_cmd" if u in states else u for u in inputs))


def modes_from_names(names: Any) -> tuple[Mode, ...]:
    """A mode table for mode names of unknown origin (saved runs of an unregistered supervisor).

    Starts with ``REF`` and ``VR``; other names get a neutral colour and their name as label.
    """
    out = [MODE_REF, MODE_VR]
    for n in dict.fromkeys(str(x) for x in np.asarray(names, dtype=object).ravel()):
        if n not in (m.name for m in out):
            out.append(Mode(n, n, "#dddddd", n, ll=n.startswith("LL")))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Run:
    """One simulated scenario: arrays, its event log and its summary.

    Attributes
    ----------
    names : tuple of str
        Robot names, reference first.
    t : (S,) saved times [s]
    q : (S, N, X) states at each saved time; ``q[..., :3]`` is the pose
        ``(x, y, theta)`` (names in ``states``)
    u : (S, N, U) commands applied from each saved time (names in ``inputs``)
    mode : (S, N) int mode codes into ``modes``
    modes : tuple of Mode
        The supervisor's modes.
    events : list of dict
        The event log with the columns of ``events.csv`` and ``mode`` (the
        mode name after the event; not in a run read back from its folder).
    summary : dict
        What ``summary.json`` holds.
    supervisor : str
    scenario : Scenario or None
        The scenario simulated (None for a saved run whose scenario could not be read).
    D, d : float or None
        Body radius and clearance (from the scenario, or as saved).
    offset : (N, 2) or (S, N, 2) array, or None
        ``(r, l)`` of each robot (zeros for the reference), at each saved time when the formation changes
        (:mod:`formation.formation_change`); None if unknown.
    states, inputs : tuple of str
        State and input names of the robot model.
    """

    names: tuple[str, ...]
    t: Array
    q: Array
    u: Array
    mode: IntArray
    modes: tuple[Mode, ...]
    events: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    supervisor: str = ""
    scenario: Scenario | None = None
    D: float | None = None
    d: float | None = None
    offset: Array | None = None
    states: tuple[str, ...] = POSE_STATES
    inputs: tuple[str, ...] = UNICYCLE_INPUTS

    @property
    def scenario_name(self) -> str:
        """The scenario's name (from the scenario, else the summary)."""
        if self.scenario is not None:
            return self.scenario.name
        return str(self.summary.get("scenario", ""))

    @property
    def pose(self) -> Array:
        """Poses ``(x, y, theta)``, shape (S, N, 3)."""
        return self.q[..., :3]

    @property
    def safety(self) -> float | None:
        """Collision threshold ``2(D + d)`` [m], or None if unknown."""
        if self.D is None or self.d is None:
            return None
        return 2.0 * (self.D + self.d)

    @property
    def columns(self) -> tuple[str, ...]:
        """State and input columns of ``trajectory.csv`` (:func:`column_names`)."""
        return column_names(self.states, self.inputs)

    def mode_names(self) -> np.ndarray:
        """Mode names, shape (S, N)."""
        return np.asarray([m.name for m in self.modes], dtype=object)[self.mode]

    def desired_places(self) -> Array | None:
        """Each robot's desired place (its VRR) at each saved time, (S, N, 2), or None."""
        if self.offset is None:
            return None
        return vrr_point(self.q[:, 0:1, :3], self.offset)

    def formation_error(self) -> Array:
        """Distance of each robot to its desired place at each saved time, (S, N) (0 for the reference).

        Raises
        ------
        ValueError
            If the offsets are unknown.
        """
        if self.offset is None:
            raise ValueError("the offsets of the followers are unknown for this run")
        return formation_error(self.pose, self.offset)

    def to_frame(self) -> pd.DataFrame:
        """Long-format :class:`pandas.DataFrame`: one row per robot per saved sample.

        Columns ``t, robot``, the states, the inputs, ``mode`` (``trajectory.csv``).
        """
        import pandas as pd

        S, N = self.mode.shape
        cols: dict[str, Any] = {"t": np.repeat(self.t, N), "robot": np.tile(np.asarray(self.names, dtype=object), S)}
        values = np.concatenate([self.q, self.u], axis=-1)
        for k, name in enumerate(self.columns):
            cols[name] = values[..., k].ravel()
        cols["mode"] = self.mode_names().ravel()
        return pd.DataFrame(cols)

    def events_frame(self) -> pd.DataFrame:
        """The event log as a :class:`pandas.DataFrame` (``events.csv`` columns and ``mode``)."""
        import pandas as pd

        return pd.DataFrame(self.events, columns=[*EVENT_COLUMNS, "mode"])

    def plot(self, kind: str = "trajectories", ax: Any = None) -> tuple[Any, Any]:
        """Draw ``"trajectories"`` (Figure 10) or ``"distances"`` (Figure 11).

        Returns the matplotlib ``(figure, axes)``; never calls ``plt.show()``.
        """
        from formation import plot

        if kind == "trajectories":
            return plot.trajectories(self, ax=ax)
        if kind == "distances":
            return plot.distances(self, ax=ax)
        raise ValueError(f"unknown plot kind {kind!r}; expected 'trajectories' or 'distances'")


