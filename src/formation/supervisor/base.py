"""The supervisor interface: explicit state in, commands and new state out.

A supervisor decides, for every follower of every scenario in a batch, which
control law runs and computes its commands. It keeps nothing between steps
itself: what it remembers is its own state type (a frozen dataclass of
``(B, N)`` arrays with at least ``mode``), which goes in and comes out of
:meth:`Supervisor.step`. The simulator builds the step's
:class:`~formation.supervisor.geometry.Geometry` once and passes it::

    state = sup.init(plant)
    for k in range(plant.steps):
        g = Geometry.of(pose_k, velocity_{k-1}, plant)
        u, state = sup.step(k * plant.dt, g, state, plant)

Each supervisor lists its modes (:class:`Mode`: name, legend label, colour,
what the error messages call its controller); ``state.mode`` holds indices
into that tuple, and figures, animations, event logs and messages read it.

Supervisors are registered by name (:func:`register`) and looked up with
:func:`get_supervisor`; scenario files and the CLI use only the names.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np

from formation.contract import NO_LEADER, OBSTACLE_LEADER, PX_LEADER, REF, VR, VRR_LEADER
from formation.dynamics import UNICYCLE_INPUTS
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.supervisor.geometry import Geometry

__all__ = [
    "MAX_WRAPPERS",
    "MODE_REF",
    "MODE_VR",
    "NO_LEADER",
    "OBSTACLE_LEADER",
    "PX_LEADER",
    "REF",
    "VR",
    "VRR_LEADER",
    "Mode",
    "ModeState",
    "Supervisor",
    "UnknownSupervisorError",
    "build_supervisor",
    "decide_where_busy",
    "get_supervisor",
    "is_supervisor_name",
    "known_modes",
    "leader_label",
    "merge_state",
    "name_parts",
    "params_types",
    "register",
    "register_wrapper",
    "start_certificate",
    "supervisor_class",
    "supervisor_names",
    "supervisor_problem",
    "take_state",
    "unknown_supervisor",
    "wrapped_names",
    "wrapper_suffixes",
]


@dataclass(frozen=True)
class Mode:
    """One mode of a supervisor.

    Attributes
    ----------
    name : str
        What ``trajectory.csv`` shows (``VR``, ``LL-case3``).
    label : str
        Legend text of figures and animations.
    color : str
        Colour of robots in this mode (animations, l-l shading).
    controller : str
        What runs in this mode, for messages ("l-l control, case 3").
    case : int
        The paper's case number (1-4) of an l-l mode, 0 otherwise.
    ll : bool
        An l-l mode: entering it is a ``switch-to-ll`` event, leaving it for
        a non-l-l mode a ``switch-to-vr`` event.
    short : str
        Figures' mark of an l-l mode without a case number (``ob``: the
        obstacle case); ``""``: ``ll``.
    """

    name: str
    label: str
    color: str
    controller: str
    case: int = 0
    ll: bool = False
    short: str = ""


#: The first two modes of every supervisor: codes 0 and 1.
MODE_REF = Mode("REF", "reference", "#c7c7c7", "the reference's given input")
MODE_VR = Mode("VR", "VR tracking", "#9ecae1", "VR tracking")
# Their codes REF, VR = 0, 1; leader codes of an l-l law: a robot index (>= 0) or one of NO_LEADER,
# VRR_LEADER (the follower's own VRR, its desired place), PX_LEADER (the virtual point P_x of case 3 and of
# proposed's obstacle case), OBSTACLE_LEADER (the closest point of the follower's nearest obstacle):
# formation.contract.


def leader_label(code: int, robot: str, names: tuple[str, ...]) -> str:
    """Human-readable name of a leader code for follower ``robot``."""
    if code >= 0:
        return names[code]
    if code == VRR_LEADER:
        return f"VRR-{robot}"
    if code == PX_LEADER:
        return f"Px-{robot}"
    if code == OBSTACLE_LEADER:
        return f"Obstacle-{robot}"
    return ""


@dataclass(frozen=True, eq=False)
class ModeState:
    """The state of a supervisor that only has modes: ``mode`` (B, N), codes into its ``modes``.

    Subclasses add their own fields (all arrays with the batch axis first: per robot ``(B, N, ...)``, per
    scenario ``(B,)``, or a state of their own, as a filter's ``inner``) and override :meth:`details` when their
    switches have leaders.
    """

    mode: IntArray

    @classmethod
    def initial_modes(cls, plant: Plant) -> IntArray:
        """Mode codes at the start: ``VR`` for the followers, ``REF`` for the reference."""
        mode = np.full((plant.B, plant.N), VR, dtype=np.int64)
        mode[:, 0] = REF
        return mode

    @classmethod
    def initial(cls, plant: Plant) -> ModeState:
        """Every follower in mode ``VR``."""
        return cls(mode=cls.initial_modes(plant))

    def details(self, b: IntArray, i: IntArray) -> tuple[IntArray, IntArray, Array, Array, IntArray]:
        """``(leader1, leader2, l1d, l2d, other)`` of robots ``(b, i)`` for the event log.

        Leaders are codes (:func:`leader_label`), ``l1d``/``l2d`` target lengths,
        ``other`` the robot a mode is about (``-1``: none).
        """
        n = len(b)
        none = np.full(n, NO_LEADER, dtype=np.int64)
        return none, none, np.full(n, np.nan), np.full(n, np.nan), none

    def intervened(self) -> BoolArray | None:
        """Robots (B, N) whose command of this step a safety filter changed; ``None``: this supervisor never does.

        The simulator logs an ``intervention`` event when a robot's flag
        rises and counts the flagged steps (``summary.json``, sweep rows).
        """
        return None


St = TypeVar("St", bound=ModeState)


def take_state(state: St, index: IntArray) -> St:
    """The state of the scenarios ``index`` (an integer array over the batch axis).

    A field that is itself a state (a filter's ``inner``) is taken the same way.
    """
    out: dict[str, Any] = {}
    for f in fields(state):
        x = getattr(state, f.name)
        out[f.name] = take_state(x, index) if isinstance(x, ModeState) else x[index]
    return type(state)(**out)


def merge_state(state: St, index: IntArray, sub: St) -> St:
    """A copy of ``state`` with the scenarios ``index`` replaced by ``sub`` (as from :func:`take_state`).

    A field that is itself a state (a filter's ``inner``) is merged the same way.
    """
    out: dict[str, Any] = {}
    for f in fields(state):
        x = getattr(state, f.name)
        if isinstance(x, ModeState):
            out[f.name] = merge_state(x, index, getattr(sub, f.name))
            continue
        x = x.copy()
        x[index] = getattr(sub, f.name)
        out[f.name] = x
    return type(state)(**out)


class Supervisor(Protocol):
    """What the simulator needs of a supervisor.

    Attributes
    ----------
    name : str
        The registered name.
    modes : tuple of Mode
        ``state.mode`` indexes this; ``modes[0]`` is ``REF``, ``modes[1]`` ``VR``.
    inputs : tuple of str
        The commands it produces; the plant's robot model must take them
        (:attr:`formation.dynamics.Dynamics.inputs`).

    Optional: ``start_certificate(plant, state)`` (:func:`start_certificate`).
    """

    name: ClassVar[str]
    modes: ClassVar[tuple[Mode, ...]]
    inputs: ClassVar[tuple[str, ...]]

    def init(self, plant: Plant) -> Any:
        """Initial state for a batch (a :class:`ModeState` or a subclass)."""
        ...

    def step(self, t: float, g: Geometry, state: Any, plant: Plant) -> tuple[Array, Any]:
        """Commands ``u`` (B, N, 2) at time ``t`` for the step's geometry ``g`` and the new state.

        The simulator applies the robot model's actuator limits to ``u``.
        """
        ...


def start_certificate(supervisor: Supervisor, plant: Plant, state: Any = None) -> np.ndarray | None:
    """The supervisor's own words (B,) for the certificate at ``t = 0``; ``None``: it has none (the default's apply).

    The protocol's optional hook ``start_certificate(plant, state)`` (``state``:
    the initial one, or ``None``): the backup filter's words, with its
    parameters; a wrapper without a certificate forwards to its inner supervisor.
    """
    hook = getattr(supervisor, "start_certificate", None)
    return None if hook is None else hook(plant, state)


def decide_where_busy(
    busy: BoolArray,
    decide: Callable[..., tuple[Array, St]],
    t: float,
    g: Geometry,
    state: St,
    plant: Plant,
    *extra: Array | BoolArray | IntArray,
) -> tuple[Array, St]:
    """Run ``decide(t, g, state, plant, *extra)`` only for the scenarios where ``busy`` (B,).

    The other scenarios keep their state and VR-track (``g.u_vr``): the same
    numbers as deciding for them, without the work, for a supervisor whose
    decision cannot change anything in a scenario with no follower in
    conflict or in a special mode. ``extra`` arrays are indexed like ``g``.
    """
    if not busy.any():
        return g.u_vr.copy(), state
    if busy.all():
        return decide(t, g, state, plant, *extra)
    idx = np.flatnonzero(busy)
    u_busy, busy_state = decide(
        t, g.take(idx), take_state(state, idx), plant.take(idx), *(x[idx] for x in extra)
    )
    u = g.u_vr.copy()
    u[idx] = u_busy
    return u, merge_state(state, idx, busy_state)


class UnknownSupervisorError(KeyError, ValueError):
    """A supervisor name that is not registered (or wraps more than :data:`MAX_WRAPPERS`); ``str(err)`` is one line.

    A ``KeyError`` (a name not in the registry) and a ``ValueError`` (a bad value of a name).
    """

    def __str__(self) -> str:
        return str(self.args[0])


_REGISTRY: dict[str, type] = {}
S = TypeVar("S")


def register(name: str) -> Callable[[type[S]], type[S]]:
    """Class decorator: make a supervisor available under ``name``.

    The class gets ``name``; ``inputs`` defaults to ``(v, omega)``.

    Raises
    ------
    TypeError
        For a ``name`` that is not a ``str``.
    ValueError
        For an empty ``name`` or one with ``+`` (which joins wrappers to a
        name: ``proposed+filter``), checked at once.
    """
    if not isinstance(name, str):
        raise TypeError(f"register: name must be a str, got {type(name).__name__}")
    if not name or "+" in name:
        raise ValueError(f"register: supervisor name {name!r}: expected a non-empty name without '+'")

    def deco(cls: type[S]) -> type[S]:
        if name in _REGISTRY:
            raise ValueError(f"supervisor {name!r} is already registered")
        cls.name = name  # type: ignore[attr-defined]
        if not hasattr(cls, "inputs"):
            cls.inputs = UNICYCLE_INPUTS  # type: ignore[attr-defined]
        modes = getattr(cls, "modes", None)
        if not modes or modes[REF] != MODE_REF or modes[VR] != MODE_VR:
            raise ValueError(f"supervisor {name!r}: modes must start with MODE_REF, MODE_VR")
        _REGISTRY[name] = cls
        return cls

    return deco


def supervisor_names() -> tuple[str, ...]:
    """Names of all registered supervisors, without wrapped ones (:func:`wrapped_names`, :func:`is_supervisor_name`)."""
    return tuple(_REGISTRY)


def known_modes() -> dict[str, Mode]:
    """Every mode of every registered supervisor, by name: ``REF``, ``VR``, the paper's cases, then the rest.

    The rest are in registration order.
    """
    out: dict[str, Mode] = {}
    for cls in _REGISTRY.values():
        for m in cls.modes:  # type: ignore[attr-defined]
            out.setdefault(m.name, m)
    order = sorted(out.values(), key=lambda m: (m.name != "REF", m.name != "VR", m.case == 0, m.case))
    return {m.name: m for m in order}


def unknown_supervisor(name: object) -> UnknownSupervisorError:
    """The one error for a supervisor name that is not registered (or wraps more than :data:`MAX_WRAPPERS`)."""
    shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:60] + f"... ({len(repr(name)):,} characters)"
    parts = _parts(name, limit=False)
    if parts is not None:
        return UnknownSupervisorError(
            f"supervisor {shown}: {len(parts) - 1:,} wrappers around {parts[0]!r}; expected at most "
            f"{MAX_WRAPPERS} (formation.supervisor.base.MAX_WRAPPERS)"
        )
    wrapped = "".join(f" (or <name>+{w})" for w in _WRAPPERS)
    return UnknownSupervisorError(
        f"unknown supervisor {shown}; expected one of {', '.join(supervisor_names())}{wrapped}"
    )


def supervisor_class(name: str) -> type:
    """The class registered as ``name`` (:class:`UnknownSupervisorError` if none).

    For a wrapped name (``proposed+filter``) it is the wrapper's class.
    """
    parts = name_parts(name)
    return _WRAPPERS[parts[-1]] if len(parts) > 1 else _REGISTRY[parts[0]]


def get_supervisor(name: str, params: Any = None) -> Supervisor:
    """A new instance of the supervisor registered as ``name``, with ``params`` if given.

    A wrapped name ``<inner>+<suffix>`` gives ``wrapper(get_supervisor(inner))``
    (``wrapper(inner, params)`` with ``params``: they are the wrapper's, the
    inner supervisor keeps its defaults).

    Raises
    ------
    UnknownSupervisorError
        For a name that is not registered, or with more than
        :data:`MAX_WRAPPERS` wrappers (a ``KeyError`` and a ``ValueError``).
    TypeError
        For ``params`` that are not the class's ``params_type`` (or given to
        a class without parameters).
    """
    *inside, last = name_parts(name)
    if not inside:
        return _build(last, _REGISTRY[last], params)
    return _build(last, _WRAPPERS[last], params, build_supervisor("+".join(inside), {}))


def name_parts(name: str) -> tuple[str, ...]:
    """The registered supervisor and wrapper suffixes a name is made of: ``proposed+filter`` -> (proposed, filter).

    Raises :class:`UnknownSupervisorError` for a name that is not one (:func:`is_supervisor_name`).
    """
    parts = _parts(name)
    if parts is None:
        raise unknown_supervisor(name)
    return parts


def params_types() -> dict[str, type]:
    """The parameter class of every registered supervisor and wrapper that has one, by table name.

    The table name is the supervisor's name (``cbf``) or the wrapper's
    suffix (``filter``): a scenario file sets them in ``[supervisor.cbf]``,
    ``[supervisor.filter]``. A class declares its parameters as the class
    attribute ``params_type`` and is built as ``cls(params)``.
    """
    out: dict[str, type] = {}
    for key, cls in (*_REGISTRY.items(), *_WRAPPERS.items()):
        pt = getattr(cls, "params_type", None)
        if pt is not None:
            out[key] = pt
    return out


def build_supervisor(name: str, params: Mapping[str, Any]) -> Supervisor:
    """The supervisor ``name`` with the parameter objects of ``params`` (keyed by table name, :func:`params_types`).

    Parts of the name without an entry keep their defaults:
    ``build_supervisor("cbf+filter", {"cbf": CBFParams(gamma=2.0)})``.
    The wrappers are built from the inside out (no recursion).

    Raises
    ------
    UnknownSupervisorError, TypeError
        As :func:`get_supervisor`.
    """
    first, *suffixes = name_parts(name)
    sup: Supervisor = _build(first, _REGISTRY[first], params.get(first))
    for suffix in suffixes:
        sup = _build(suffix, _WRAPPERS[suffix], params.get(suffix), sup)
    return sup


def _build(key: str, cls: type, params: Any, *inner: Supervisor) -> Supervisor:
    """``cls(*inner)`` or ``cls(*inner, params)``, ``params`` checked against ``cls.params_type`` (TypeError)."""
    if params is None:
        return cls(*inner)
    pt = getattr(cls, "params_type", None)
    if pt is None:
        raise TypeError(f"supervisor {key!r} takes no parameters (its class declares no params_type), "
                        f"got params of type {type(params).__name__}")
    if not isinstance(params, pt):
        raise TypeError(f"params of supervisor {key!r} must be {pt.__name__}, got {type(params).__name__}")
    return cls(*inner, params)


def supervisor_problem(name: str, params: Mapping[str, Any], plant: Plant) -> tuple[str, str] | None:
    """The first ``(key, message)`` with which a part of the supervisor ``name`` refuses ``plant``; else ``None``.

    A supervisor or wrapper class may declare a static method
    ``refuses(plant, params)`` (``params``: its entry of ``params``, keyed as
    in :func:`build_supervisor`, or ``None`` for its defaults) that returns
    the key of the scenario file to blame and a one-line message, for what
    it cannot run at all (the backup filter: a robot model it does not cover,
    plans too long). :meth:`formation.scenario.Scenario.validate` refuses the
    scenario with it, before any work.
    """
    first, *suffixes = name_parts(name)
    for key, cls in ((first, _REGISTRY[first]), *((k, _WRAPPERS[k]) for k in suffixes)):
        refuses = getattr(cls, "refuses", None)
        problem = None if refuses is None else refuses(plant, params.get(key))
        if problem is not None:
            return problem
    return None


# -- Wrappers: supervisors around supervisors, named "<inner>+<suffix>" ---------------
#
# A wrapper (e.g. the safety filter, ``formation.safety``) is a class built as
# ``cls(inner)`` or ``cls(inner, params)`` around another supervisor instance.
# Registering it under a suffix makes "<any name>+<suffix>" a supervisor name
# everywhere names are accepted; supervisor_names() stays the plain list.

_WRAPPERS: dict[str, type] = {}

#: Most wrappers around one supervisor (``proposed+filter+filter`` has 2). Each wrapper's step calls the
#: one inside it, so the chain is bounded well below Python's recursion limit; more than a few is never
#: useful. Names with more are refused (:class:`UnknownSupervisorError`), and so is a wrapper built
#: around such a chain of instances.
MAX_WRAPPERS = 10


def register_wrapper(suffix: str, cls: type[S]) -> type[S]:
    """Make ``"<name>+<suffix>"`` mean ``cls(get_supervisor(name))`` for every supervisor name.

    Parameters
    ----------
    suffix : str
        Non-empty, without ``+``.
    cls : type
        Called as ``cls(inner)`` or ``cls(inner, params)``; its instances are
        supervisors (``name``, ``modes``, ``inputs``, ``init``, ``step``).
    """
    if not suffix or "+" in suffix:
        raise ValueError(f"wrapper suffix {suffix!r}: expected a non-empty name without '+'")
    if suffix in _WRAPPERS:
        raise ValueError(f"supervisor wrapper {suffix!r} is already registered")
    _WRAPPERS[suffix] = cls
    return cls


def wrapper_suffixes() -> tuple[str, ...]:
    """Suffixes of the registered wrappers (``filter``)."""
    return tuple(_WRAPPERS)


def wrapped_names() -> tuple[str, ...]:
    """``"<name>+<suffix>"`` for every registered supervisor and wrapper (for help texts and docs)."""
    return tuple(f"{n}+{w}" for w in _WRAPPERS for n in _REGISTRY)


def is_supervisor_name(name: object) -> bool:
    """A registered name or a wrapped one (``proposed+filter``, ``proposed+filter+filter``).

    With at most :data:`MAX_WRAPPERS` wrappers.
    """
    return _parts(name) is not None


def _parts(name: object, limit: bool = True) -> tuple[str, ...] | None:
    """``(supervisor, suffix, ...)`` of a valid name (at most :data:`MAX_WRAPPERS` suffixes if ``limit``), else None.

    Registered names and suffixes hold no ``+``, so the name splits at every ``+``.
    """
    if not isinstance(name, str):
        return None
    parts = tuple(name.split("+"))
    if parts[0] not in _REGISTRY or not all(p in _WRAPPERS for p in parts[1:]):
        return None
    if limit and len(parts) - 1 > MAX_WRAPPERS:
        return None
    return parts
