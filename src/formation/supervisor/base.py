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

from formation.dynamics import UNICYCLE_INPUTS
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.supervisor.geometry import Geometry

__all__ = [
    "MODE_REF",
    "MODE_VR",
    "NO_LEADER",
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
    "supervisor_class",
    "supervisor_names",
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
    """

    name: str
    label: str
    color: str
    controller: str
    case: int = 0
    ll: bool = False


#: The first two modes of every supervisor: codes 0 and 1.
MODE_REF = Mode("REF", "reference", "#c7c7c7", "the reference's given input")
MODE_VR = Mode("VR", "VR tracking", "#9ecae1", "VR tracking")
REF, VR = 0, 1

# Leader codes of an l-l law: a robot index (>= 0) or one of these virtual leaders.
NO_LEADER = -1
VRR_LEADER = -2  # the follower's own VRR (its desired place)
PX_LEADER = -3  # the virtual point P_x of case 3


def leader_label(code: int, robot: str, names: tuple[str, ...]) -> str:
    """Human-readable name of a leader code for follower ``robot``."""
    if code >= 0:
        return names[code]
    if code == VRR_LEADER:
        return f"VRR-{robot}"
    if code == PX_LEADER:
        return f"Px-{robot}"
    return ""


@dataclass(frozen=True, eq=False)
class ModeState:
    """The state of a supervisor that only has modes: ``mode`` (B, N), codes into its ``modes``.

    Subclasses add their own fields (all arrays with the batch axis first)
    and override :meth:`details` when their switches have leaders.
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
    """The state of the scenarios ``index`` (an integer array over the batch axis)."""
    return type(state)(**{f.name: getattr(state, f.name)[index] for f in fields(state)})


def merge_state(state: St, index: IntArray, sub: St) -> St:
    """A copy of ``state`` with the scenarios ``index`` replaced by ``sub`` (as from :func:`take_state`)."""
    out: dict[str, Any] = {}
    for f in fields(state):
        x = getattr(state, f.name).copy()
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


class UnknownSupervisorError(KeyError):
    """A supervisor name that is not registered; ``str(err)`` is one line."""

    def __str__(self) -> str:
        return str(self.args[0])


_REGISTRY: dict[str, type] = {}
S = TypeVar("S")


def register(name: str) -> Callable[[type[S]], type[S]]:
    """Class decorator: make a supervisor available under ``name``.

    The class gets ``name``; ``inputs`` defaults to ``(v, omega)``.
    """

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
    """The one error for a supervisor name that is not registered."""
    wrapped = "".join(f" (or <name>+{w})" for w in _WRAPPERS)
    return UnknownSupervisorError(
        f"unknown supervisor {name!r}; expected one of {', '.join(supervisor_names())}{wrapped}"
    )


def supervisor_class(name: str) -> type:
    """The class registered as ``name`` (:class:`UnknownSupervisorError` if none).

    For a wrapped name (``proposed+filter``) it is the wrapper's class.
    """
    split = _split_wrapped(name)
    if split is not None:
        return _WRAPPERS[split[1]]
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise unknown_supervisor(name) from None


def get_supervisor(name: str, params: Any = None) -> Supervisor:
    """A new instance of the supervisor registered as ``name``, with ``params`` if given.

    A wrapped name ``<inner>+<suffix>`` gives ``wrapper(get_supervisor(inner))``
    (``wrapper(inner, params)`` with ``params``: they are the wrapper's, the
    inner supervisor keeps its defaults).
    """
    split = _split_wrapped(name)
    if split is not None:
        inner, suffix = split
        wrapper = _WRAPPERS[suffix]
        inner_sup = get_supervisor(inner)
        wrapped: Supervisor = wrapper(inner_sup) if params is None else wrapper(inner_sup, params)
        return wrapped
    cls = supervisor_class(name)
    sup: Supervisor = cls() if params is None else cls(params)
    return sup


def name_parts(name: str) -> tuple[str, ...]:
    """The registered supervisor and wrapper suffixes a name is made of: ``proposed+filter`` -> (proposed, filter)."""
    split = _split_wrapped(name)
    if split is None:
        supervisor_class(name)  # unknown names raise
        return (name,)
    return (*name_parts(split[0]), split[1])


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
    """
    split = _split_wrapped(name)
    if split is not None:
        inner, suffix = split
        wrapper = _WRAPPERS[suffix]
        p = params.get(suffix)
        inner_sup = build_supervisor(inner, params)
        wrapped: Supervisor = wrapper(inner_sup) if p is None else wrapper(inner_sup, p)
        return wrapped
    cls = supervisor_class(name)
    p = params.get(name)
    sup: Supervisor = cls() if p is None else cls(p)
    return sup


# -- Wrappers: supervisors around supervisors, named "<inner>+<suffix>" ---------------
#
# A wrapper (e.g. the safety filter, ``formation.safety``) is a class built as
# ``cls(inner)`` or ``cls(inner, params)`` around another supervisor instance.
# Registering it under a suffix makes "<any name>+<suffix>" a supervisor name
# everywhere names are accepted; supervisor_names() stays the plain list.

_WRAPPERS: dict[str, type] = {}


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
    """A registered name or a wrapped one (``proposed+filter``, ``proposed+filter+filter``)."""
    return isinstance(name, str) and (name in _REGISTRY or _split_wrapped(name) is not None)


def _split_wrapped(name: object) -> tuple[str, str] | None:
    """``(inner, suffix)`` of a valid wrapped name, else ``None``."""
    if not isinstance(name, str) or "+" not in name:
        return None
    inner, _, suffix = name.rpartition("+")
    if suffix in _WRAPPERS and is_supervisor_name(inner):
        return inner, suffix
    return None
