"""A run as a ROS 2 bag: one MCAP file (profile ``ros2``, CDR messages) that ``ros2 bag play`` and Foxglove read.

:func:`export_mcap` writes, at every saved sample of the run (``docs/ros2.md``
has the table):

* ``/<robot>/odom`` (``nav_msgs/msg/Odometry``): the pose in the world frame
  (``map``), the yaw as a quaternion about ``z``, the twist ``(v, omega)`` in
  ``<robot>/base_link``;
* ``/<robot>/cmd_vel`` (``geometry_msgs/msg/Twist``): the commands applied
  from that sample on;
* ``/tf`` (``tf2_msgs/msg/TFMessage``): ``map -> <robot>/base_link`` of every robot;
* ``/markers`` (``visualization_msgs/msg/MarkerArray``): each robot's body,
  heading, safety circle and name, and the obstacles in the world frame
  (namespace ``obstacles``: a circle a cylinder where it is at that sample,
  a wall and each polygon edge a thin box);
* ``/<robot>/mode`` (``std_msgs/msg/String``): the mode's name, at the start
  and at each change; ``/events`` (``std_msgs/msg/String``): each row of
  ``events.csv`` as a JSON object, at its own time;
* ``/clock`` (``rosgraph_msgs/msg/Clock``): the simulated time.

Stamps are the simulated time ``t`` (from 0): ``builtin_interfaces/Time``
``(sec, nanosec)`` and the MCAP log time, ``round(t * 1e9)`` nanoseconds.
The message definitions are those of ROS 2 (:mod:`formation.io.ros2_msgs`),
the messages are encoded by :mod:`formation.io.cdr`. Needs the ``mcap``
package (``pip install 'formation-control[ros]'``, which also brings
``mcap-ros2-support`` to read the file back in Python), imported only when called.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from formation._version import __version__
from formation.errors import expect
from formation.events import EVENT_COLUMNS
from formation.io import cdr
from formation.io.markers import check_replaceable, write_owned_files
from formation.io.ros2_msgs import definition
from formation.io.run import as_run
from formation.run import Run

__all__ = ["INSTALL", "TOPICS", "check_frame", "check_topics", "export_mcap", "require_mcap", "ros_names", "stamps_ns"]

#: What :func:`export_mcap` can write (its ``topics``), all by default.
TOPICS = ("odom", "cmd_vel", "tf", "markers", "mode", "events", "clock")
#: The install line of the packages it needs.
INSTALL = "pip install 'formation-control[ros]'"

_TYPES = {
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "tf": "tf2_msgs/msg/TFMessage",
    "markers": "visualization_msgs/msg/MarkerArray",
    "mode": "std_msgs/msg/String",
    "events": "std_msgs/msg/String",
    "clock": "rosgraph_msgs/msg/Clock",
}
_NS = 1_000_000_000
#: Largest time of a stamp: ``builtin_interfaces/Time.sec`` is an int32.
_MAX_SECONDS = 2**31 - 1
_PER_ROBOT = ("odom", "cmd_vel", "mode")
_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
#: Marker types and actions of ``visualization_msgs/msg/Marker``.
_ARROW, _CUBE, _CYLINDER, _TEXT = 0, 1, 3, 9
#: Height of the obstacles' markers and thickness of a wall's or an edge's box [m].
_OBSTACLE_HEIGHT, _WALL_THICKNESS = 1.0, 0.2


def require_mcap() -> None:
    """Raise ImportError (with the install line) unless the ``mcap`` package can be imported."""
    try:
        import mcap.writer  # noqa: F401
    except ImportError:
        raise ImportError(f"writing MCAP needs the mcap package: {INSTALL}") from None


def ros_names(names: Iterable[str]) -> tuple[str, ...]:
    """Robot names as ROS 2 name tokens (topic and frame names), distinct and in order.

    A character other than a letter, a digit or ``_`` becomes ``_``, runs of
    ``_`` become one, a leading digit (or nothing) gets an ``r`` in front; a
    name taken already gets ``_2``, ``_3`` ...
    """
    out: list[str] = []
    for name in names:
        token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", name))
        if not token or token[0].isdigit():
            token = "r" + token
        base, k = token, 2
        while token in out:
            token, k = f"{base}_{k}", k + 1
        out.append(token)
    return tuple(out)


def stamps_ns(t: Any, what: str = "times") -> np.ndarray:
    """Times [s] as whole nanoseconds (``round(t * 1e9)``, int64).

    Raises
    ------
    ValueError
        For a time that is not finite, negative, beyond ``2**31 - 1`` s (a
        ROS stamp's seconds are an int32) or earlier than the one before.
    """
    t = np.asarray(t, dtype=float)
    if not (np.isfinite(t).all() and (t >= 0).all() and (t <= _MAX_SECONDS).all()):
        raise ValueError(f"{what}: expected finite times in [0, {_MAX_SECONDS}] s (a ROS stamp)")
    ns = np.rint(t * _NS).astype(np.int64)
    if (np.diff(ns) < 0).any():
        raise ValueError(f"{what}: expected times in increasing order")
    return ns


def _rgba(color: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """``#rrggbb`` as ``(r, g, b, a)`` in ``[0, 1]`` (grey for anything else)."""
    if re.fullmatch(r"#[0-9a-fA-F]{6}", color):
        r, g, b = (int(color[k : k + 2], 16) / 255 for k in (1, 3, 5))
        return (r, g, b, alpha)
    return (0.6, 0.6, 0.6, alpha)


def _velocities(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """``(applied, moving)``: the commands ``(v, omega)`` (S, N, 2) and the velocity of the odometry.

    The velocity is the model's velocity states when it has them, else the commands.
    """
    missing = [c for c in ("v", "omega") if c not in run.inputs]
    if missing:
        raise ValueError(f"the run has no input {', '.join(missing)}: expected a robot model commanded by (v, omega)")
    applied = run.u[..., [run.inputs.index("v"), run.inputs.index("omega")]]
    if "v" in run.states and "omega" in run.states:
        return applied, run.q[..., [run.states.index("v"), run.states.index("omega")]]
    return applied, applied


class _Samples:
    """What the messages of one run are made of, sample by sample."""

    def __init__(self, run: Run) -> None:
        if len(run.t) == 0:
            raise ValueError("the run has no samples")
        self.run = run
        self.names = ros_names(run.names)
        self.child = tuple(f"{n}/base_link" for n in self.names)
        self.ns = stamps_ns(run.t, "t")
        self.applied, self.moving = _velocities(run)
        self.mode_names = run.mode_names()
        self.colors = [m.color for m in run.modes]
        self.marker_due = self._marker_times()
        sc = getattr(run, "scenario", None)  # the obstacles of its scenario, if it has any
        self.obstacles = None if sc is None else sc.obstacle_set()

    def obstacle_markers(self, s: int, frame: str) -> list[cdr.Marker]:
        """The obstacles at sample ``s`` in ``frame``: circles (moving ones where they are), walls and polygon edges.

        Namespace ``obstacles``; a circle's id is its place in the file times 1,000, a wall's the same, a
        polygon edge's that plus its index.
        """
        obs = self.obstacles
        if obs is None:
            return []
        grey, out = _rgba("#8c8c8c", 0.9), []
        centres = obs.centres(float(self.run.t[s]))
        for c, k in enumerate(obs.circle_owner().tolist()):
            x, y = centres[c].tolist()
            r = float(obs.circles[c, 2])
            out.append(cdr.Marker(frame, "obstacles", 1000 * k, _CYLINDER, (x, y, _OBSTACLE_HEIGHT / 2, 0.0),
                                  (2 * r, 2 * r, _OBSTACLE_HEIGHT), grey))
        seg, owner = obs.segments()
        first = {k: j for j, k in reversed(list(enumerate(owner.tolist())))}
        for j, ((x0, y0, x1, y1), k) in enumerate(zip(seg.tolist(), owner.tolist(), strict=True)):
            length = math.hypot(x1 - x0, y1 - y0)
            out.append(cdr.Marker(frame, "obstacles", 1000 * k + j - first[k], _CUBE,
                                  ((x0 + x1) / 2, (y0 + y1) / 2, _OBSTACLE_HEIGHT / 2, math.atan2(y1 - y0, x1 - x0)),
                                  (length, _WALL_THICKNESS, _OBSTACLE_HEIGHT), grey))
        return out

    def markers(self, s: int) -> list[cdr.Marker]:
        """Per robot, locked to its ``base_link``: body (radius D, the mode's colour), heading, safety circle, name.

        The safety circle has radius ``D + d`` (none when ``d`` is unknown); ``D``
        is taken as 0.5 m when unknown.
        """
        D = self.run.D if self.run.D is not None else 0.5
        d = self.run.d
        out = []
        for i, (frame, ns) in enumerate(zip(self.child, self.names, strict=True)):
            body = _rgba(self.colors[int(self.run.mode[s, i])])
            out.append(cdr.Marker(frame, ns, 0, _CYLINDER, (0, 0, 0, 0), (2 * D, 2 * D, 0.2 * D), body, True))
            out.append(cdr.Marker(frame, ns, 1, _ARROW, (0, 0, 0.15 * D, 0), (1.5 * D, 0.2 * D, 0.4 * D),
                                  _rgba("#333333"), True))
            if d is not None:
                R = D + d
                out.append(cdr.Marker(frame, ns, 2, _CYLINDER, (0, 0, 0, 0), (2 * R, 2 * R, 0.02 * D),
                                      _rgba("#d62728", 0.2), True))
            out.append(cdr.Marker(frame, ns, 3, _TEXT, (0, 0, 0.6 * D, 0), (0, 0, 0.6 * D), _rgba("#000000"), True,
                                  self.run.names[i]))
        return out

    def _marker_times(self) -> np.ndarray:
        """Whether each sample publishes ``/markers``: the first, each change of a mode, else at least every second."""
        S = len(self.ns)
        due = np.zeros(S, dtype=bool)
        due[0] = True
        due[1:] = (self.run.mode[1:] != self.run.mode[:-1]).any(axis=1)
        last = int(self.ns[0])
        for s in range(1, S):
            if due[s] or self.ns[s] - last >= _NS:
                due[s], last = True, int(self.ns[s])
        return due

    def mode_changes(self, s: int) -> Iterator[tuple[int, str]]:
        """``(robot index, mode name)`` of the robots whose mode at sample ``s`` differs from the sample before."""
        for i in range(len(self.names)):
            if s == 0 or self.run.mode[s, i] != self.run.mode[s - 1, i]:
                yield i, str(self.mode_names[s, i])


def _event_json(event: dict[str, Any]) -> str:
    """An event row as a JSON object of the ``events.csv`` columns (empty cells and NaN as null)."""
    def clean(value: Any) -> Any:
        if isinstance(value, np.generic):
            value = value.item()
        if value is None or value == "" or (isinstance(value, float) and not math.isfinite(value)):
            return None
        return value

    return json.dumps({c: clean(event.get(c)) for c in EVENT_COLUMNS}, allow_nan=False)


def _events(run: Run) -> list[tuple[int, str]]:
    """``(stamp in ns, JSON)`` of each event, in time order."""
    ordered = sorted(run.events, key=lambda e: float(e["t"]))
    ns = stamps_ns([float(e["t"]) for e in ordered], "events.t").tolist()
    return [(n, _event_json(e)) for n, e in zip(ns, ordered, strict=True)]


def check_topics(topics: Iterable[str]) -> tuple[str, ...]:
    """The kinds of topic of ``topics`` (a name, or names) in the order of :data:`TOPICS`; ValueError for others."""
    chosen = (topics,) if isinstance(topics, str) else tuple(topics)
    bad = [t for t in chosen if t not in TOPICS]
    if bad or not chosen:
        raise ValueError(f"topics: expected some of {', '.join(TOPICS)}, got {', '.join(map(repr, bad)) or 'none'}")
    return tuple(t for t in TOPICS if t in chosen)


def check_frame(frame: str) -> str:
    """``frame`` if it is a ROS frame name (tokens of letters, digits and ``_``, joined by ``/``); else ValueError."""
    if not _FRAME.fullmatch(frame):
        raise ValueError(f"frame: expected a ROS frame name (letters, digits and _, inner /), got {frame!r}")
    return frame


class _Bag:
    """An MCAP writer with one channel per topic (registered up front, in a fixed order)."""

    def __init__(self, writer: Any, topics: tuple[str, ...], robots: tuple[str, ...]) -> None:
        self.writer = writer
        self.channels: dict[str, int] = {}
        self.sequence: dict[str, int] = {}
        schemas = {k: writer.register_schema(_TYPES[k], "ros2msg", definition(_TYPES[k]).encode()) for k in topics}
        for kind in topics:
            for topic in [f"/{r}/{kind}" for r in robots] if kind in _PER_ROBOT else [f"/{kind}"]:
                self.channels[topic] = writer.register_channel(topic, "cdr", schemas[kind])
                self.sequence[topic] = 0

    def put(self, topic: str, data: bytes, ns: int) -> None:
        self.writer.add_message(self.channels[topic], log_time=ns, data=data, publish_time=ns,
                                sequence=self.sequence[topic])
        self.sequence[topic] += 1


def _sample(bag: _Bag, samples: _Samples, s: int, ns: int, topics: tuple[str, ...], frame: str) -> None:
    """The messages of sample ``s``, stamped ``ns``."""
    poses = samples.run.q[s, :, :3].tolist()
    if "clock" in topics:
        bag.put("/clock", cdr.clock(ns), ns)
    if "tf" in topics:
        bag.put("/tf", cdr.tf_message(ns, frame, samples.child, poses), ns)
    if "odom" in topics:
        moving = samples.moving[s].tolist()
        for name, child, (x, y, theta), (v, omega) in zip(samples.names, samples.child, poses, moving, strict=True):
            bag.put(f"/{name}/odom", cdr.odometry(ns, frame, child, x, y, theta, v, omega), ns)
    if "cmd_vel" in topics:
        for name, (v, omega) in zip(samples.names, samples.applied[s].tolist(), strict=True):
            bag.put(f"/{name}/cmd_vel", cdr.twist(v, omega), ns)
    if "mode" in topics:
        for i, mode in samples.mode_changes(s):
            bag.put(f"/{samples.names[i]}/mode", cdr.string(mode), ns)
    if "markers" in topics and samples.marker_due[s]:
        bag.put("/markers", cdr.marker_array(ns, samples.markers(s) + samples.obstacle_markers(s, frame)), ns)


def _write(samples: _Samples, events: list[tuple[int, str]], topics: tuple[str, ...], frame: str,
           meta: dict[str, str]) -> Callable[[str], None]:
    """A writer of the MCAP file into a path (for :func:`formation.io.write_owned_files`)."""
    from mcap.writer import CompressionType, Writer

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            writer = Writer(f, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library=f"formation {__version__}")
            bag = _Bag(writer, topics, samples.names)
            writer.add_metadata("formation", meta)
            pending = events if "events" in topics else []
            k = 0
            for s, ns in enumerate(samples.ns.tolist()):
                while k < len(pending) and pending[k][0] <= ns:
                    bag.put("/events", cdr.string(pending[k][1]), pending[k][0])
                    k += 1
                _sample(bag, samples, s, ns, topics, frame)
            for ns, text in pending[k:]:
                bag.put("/events", cdr.string(text), ns)
            writer.finish()

    return write


def export_mcap(
    run: Run | str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    topics: Iterable[str] = TOPICS,
    frame: str = "map",
) -> Path:
    """Write ``run`` as a ROS 2 bag: one MCAP file (profile ``ros2``, CDR messages).

    Parameters
    ----------
    run : formation.run.Run, or the path of a saved run folder (read with :func:`formation.io.read_run`)
    path : str or path
        The ``.mcap`` file. A new file is created (its folder too); an
        existing one is replaced only if the ``.formation.json`` marker of
        its folder lists it (a file the tool wrote), else nothing is written.
        Written atomically, and recorded in that marker.
    topics : iterable of str
        Which of :data:`TOPICS` to write (default all): ``odom``
        (``/<robot>/odom``), ``cmd_vel`` (``/<robot>/cmd_vel``), ``tf``
        (``/tf``), ``markers`` (``/markers``), ``mode`` (``/<robot>/mode``),
        ``events`` (``/events``), ``clock`` (``/clock``).
    frame : str
        The world frame: ``header.frame_id`` of the odometry, the transforms
        and the markers.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ImportError
        Without the ``mcap`` package (the message says what to install).
    ValueError
        For unknown ``topics``, a ``frame`` that is not a ROS frame name, a
        run whose times are not increasing times in ``[0, 2**31 - 1]`` s or
        whose robot model is not commanded by ``(v, omega)``.
    formation.io.OutputError
        When ``path`` exists and is not a file the tool wrote.
    OSError
        When the file cannot be written (the previous one, if any, is kept).

    Examples
    --------
    >>> import formation as fm                                          # doctest: +SKIP
    >>> fm.export_mcap("out/paper", "paper.mcap")                       # doctest: +SKIP
    """
    expect(run, (Run, str, os.PathLike), "export_mcap: run", "a formation.Run or the path of a run folder")
    expect(path, (str, os.PathLike), "export_mcap: path", "a file path (str or os.PathLike)")
    expect(topics, Iterable, "export_mcap: topics", "names of topics (a list of str)")
    expect(frame, str, "export_mcap: frame", "a frame name (str)")
    chosen = check_topics(topics)
    check_frame(frame)
    require_mcap()
    r = as_run(run)
    samples = _Samples(r)
    events = _events(r)
    out = Path(path)
    check_replaceable(out.parent, [out.name])  # before the work: a file the tool did not write stays
    meta = {
        "formation_version": __version__,
        "scenario": r.scenario_name,
        "supervisor": r.supervisor,
        "frame": frame,
        "robots": json.dumps(dict(zip(r.names, samples.names, strict=True))),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    write_owned_files(out.parent, {out.name: _write(samples, events, chosen, frame, meta)}, suffix=".mcap")
    return out
