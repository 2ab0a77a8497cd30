"""The kernels' arguments, generated from the numpy declarations (MuJoCo MJX's ``put_model`` / ``put_data``).

The compiled engine reads named tuples, never packed arrays with hand-kept
indices: each type below is made from a numpy declaration, field by field,
so a kernel reads ``switch.min_dwell`` and ``state.mode[i]`` under the names
the numpy side declares.

* :data:`PlantPack`: the :class:`~formation.plant.Plant`'s arrays (every
  array field, contiguous ``float64``), its derived ``safety`` and
  ``ll_clearance``, its scalars ``dt``, ``steps``, ``save_every``, and its
  robot model: ``model`` (its code, :mod:`formation.engine.registry`) and the
  values of :data:`formation.engine.registry.MODEL_VALUES` (``accel``,
  ``alpha``, ``curvature``; ``inf`` for a model without them).
* Parameter packs, one per declaration (a :class:`formation.schema.Params`
  subclass): its number fields as ``float`` (an integer must be exact in a
  ``float64``), and the derived values the kernels need in place of a choice
  (``cubic`` for ``class_k = "cubic"``, ``damping2`` for ``damping**2``):
  :data:`LLPack`, :data:`SwitchPack`, :data:`FilterPack`, :data:`CBFPack`;
  :data:`ORCAPack` has one value per scenario (``(B,)`` arrays: its
  ``radius`` depends on the scenario's ``D`` and ``d``).
* :data:`LLStatePack`: :class:`~formation.supervisor.switching.LLState`'s
  fields, each ``(B, N)`` (the initial state is ``LLState.initial`` itself).
* :data:`TallyPack`: :class:`~formation.metrics.Tally`'s arrays, in place.

numba types a named tuple by its class and its fields' types, and its cache
keys on that type: a field added to a declaration gives a new type, so the
kernels are compiled afresh rather than loaded stale, and a field a kernel
reads that is gone fails to compile. The classes are module attributes here
(numba's cache finds them by name).
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from formation.comparators.cbf import CBFParams
from formation.comparators.orca import ORCAParams
from formation.engine._frames import SupervisorPack
from formation.engine.registry import MODEL_VALUES, model_values
from formation.metrics import Tally
from formation.params import LLParams, SwitchParams
from formation.plant import Plant
from formation.safety.backup import BackupParams
from formation.safety.certificate import StartCertificate
from formation.safety.params import FilterParams
from formation.safety.robust import resolve_region
from formation.schema import Params
from formation.supervisor.switching import LLState

__all__ = [
    "FLOAT_INT_MAX",
    "INT64_MAX",
    "BackupPack",
    "CBFPack",
    "FilterPack",
    "LLPack",
    "LLStatePack",
    "ORCAPack",
    "OutputPack",
    "PlansPack",
    "PlantPack",
    "SupervisorPack",
    "SwitchPack",
    "TallyPack",
    "UnfitError",
    "integer",
    "pack_plans",
    "pack_plant",
    "pack_state",
    "pack_supervisor",
    "pack_tally",
]

#: The largest integer a parameter pack holds exactly (a ``float64``).
FLOAT_INT_MAX = 2**53
#: The largest integer of an ``int64`` scalar of the kernels (``steps``, ``save_every``).
INT64_MAX = 2**63 - 1

#: Values a pack adds to its declaration's fields: name -> ``f(params, plant)``.
Derived = Mapping[str, Callable[[Any, Plant], Any]]


class UnfitError(ValueError):
    """A value the kernels cannot hold exactly; ``str(err)`` names it and the bound."""


def _named(name: str, fields: tuple[str, ...]) -> Any:
    """A named tuple class of this module and its scenario view ``cls.At`` (numba's cache finds both by name)."""
    classes = []
    for n in (name, f"{name}At"):
        cls = collections.namedtuple(n, fields)  # type: ignore[misc]
        cls.__module__ = __name__
        globals()[n] = cls
        classes.append(cls)
    setattr(classes[0], "At", classes[1])  # noqa: B010 - a generated class gets its view class
    return classes[0]


def _numbers(decl: type[Params]) -> tuple[str, ...]:
    """The fields of ``decl`` that are numbers (``float`` or ``int``, possibly ``None``-able: then derived)."""
    out = []
    for name, info in decl.model_fields.items():
        ann = info.annotation
        if ann in (float, int) or (ann is bool):
            out.append(name)
    return tuple(out)


class _Spec:
    """One parameter pack: the declaration's number fields, then the derived values, in that order."""

    def __init__(self, name: str, decl: type[Params], derived: Derived | None = None) -> None:
        self.decl = decl
        self.numbers = _numbers(decl)
        self.derived = dict(derived or {})
        self.type = _named(name, (*self.numbers, *self.derived))

    def pack(self, p: Params, plant: Plant, label: str) -> Any:
        """The pack of ``p`` (a ``decl``) for ``plant``; ``label`` names it in an :class:`UnfitError`."""
        values = [_real(getattr(p, f), f"{label} with {f}") for f in self.numbers]
        try:
            values += [fn(p, plant) for fn in self.derived.values()]
        except UnfitError as err:
            raise UnfitError(f"{label} with {err}") from None
        return self.type(*values)


def _shown(value: int) -> str:
    text = str(value)
    return text if len(text) <= 24 else f"{text[:8]}... ({len(text.lstrip('-'))} digits)"


def _real(value: Any, name: str) -> Any:
    """A number as a pack holds it: ``bool`` kept, ``int`` exact within :data:`FLOAT_INT_MAX`, as ``float``."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and abs(value) > FLOAT_INT_MAX:
        raise UnfitError(f"{name} = {_shown(value)} (it runs integer parameters up to 2**53)")
    return float(value)


def integer(value: int, name: str) -> int:
    """An ``int64`` scalar of the kernels."""
    if not -INT64_MAX - 1 <= value <= INT64_MAX:
        raise UnfitError(f"{name} = {_shown(value)} (it runs integers up to 2**63 - 1)")
    return int(value)


def _flag(field: str, choice: str) -> Callable[[Any, Plant], bool]:
    return lambda p, plant: getattr(p, field) == choice


_LL = _Spec("LLPack", LLParams, {"damping2": lambda p, plant: _real(p.damping**2, "ll.damping squared")})
_SWITCH = _Spec("SwitchPack", SwitchParams, {"px_zero": _flag("px_velocity", "zero")})
_FILTER = _Spec("FilterPack", FilterParams, {
    "barrier": lambda p, plant: _f64(resolve_region(p, plant).barrier(plant.D)),
    "below_cornered": _flag("clear_below", "cornered"), "below_always": _flag("clear_below", "always"),
})
_CBF = _Spec("CBFPack", CBFParams, {
    "cubic": _flag("class_k", "cubic"), "ordered": _flag("priority", "ordered"),
    "right_hand": _flag("deadlock", "right-hand"),
    "safety_distance": lambda p, plant: _f64(p.safety_distance(plant.D, plant.d)),
})
_ORCA = _Spec("ORCAPack", ORCAParams, {
    "radius": lambda p, plant: _f64(p.agent_radius(plant.D, plant.d)),  # D + d + L, as ORCA.velocities has it
    "max_neighbors": lambda p, plant: -1.0 if p.max_neighbors is None else _real(p.max_neighbors, "max_neighbors"),
    "ordered": _flag("priority", "ordered"), "right_hand": _flag("deadlock", "right-hand"),
})
_BACKUP = _Spec("BackupPack", BackupParams, {
    "barrier": lambda p, plant: _f64(p.barrier(plant.D)),
    "offsets": lambda p, plant: _f64(np.broadcast_to(np.asarray(p.offsets, dtype=float), (plant.B, len(p.offsets)))),
})
LLPack, SwitchPack, FilterPack, CBFPack, ORCAPack, BackupPack = (
    s.type for s in (_LL, _SWITCH, _FILTER, _CBF, _ORCA, _BACKUP)
)


def _f64(x: Any) -> Any:
    return np.ascontiguousarray(x, dtype=np.float64)


def _plant_arrays() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(Plant) if f.type == "Array")


#: Plant properties the kernels read as arrays (computed once here).
PLANT_DERIVED = ("safety", "ll_clearance")
PlantPack = _named("PlantPack", (*_plant_arrays(), *PLANT_DERIVED, "dt", "steps", "save_every", "model",
                                 *MODEL_VALUES))


def pack_plant(plant: Plant) -> Any:
    """The plant's arrays (contiguous ``float64``), derived arrays and scalars, its robot model's code and values."""
    arrays = [_f64(getattr(plant, f)) for f in (*_plant_arrays(), *PLANT_DERIVED)]
    return PlantPack(*arrays, float(plant.dt), integer(plant.steps, "steps (sim.duration / sim.dt)"),
                     integer(plant.save_every, "save_every"), *model_values(plant))


LLStatePack = _named("LLStatePack", tuple(f.name for f in dataclasses.fields(LLState)))


def pack_state(state: LLState) -> Any:
    """A supervisor state of the l-l family, its fields as they are ((B, N) each)."""
    return LLStatePack(*(np.ascontiguousarray(getattr(state, f)) for f in LLStatePack._fields))


TallyPack = _named("TallyPack", tuple(f.name for f in dataclasses.fields(Tally)))


def pack_tally(tally: Tally) -> Any:
    """The tally's arrays, written in place by the kernels."""
    return TallyPack(*(getattr(tally, f) for f in TallyPack._fields))


def pack_supervisor(plant: Plant, code: int, wrappers: Mapping[str, int], modes: Any,
                    params: Mapping[str, tuple[Any, str]]) -> Any:
    """The :data:`SupervisorPack` of a run.

    ``wrappers`` maps a head field of the pack (``"prediction"``, ``"backed"``) to the wrapper's code (0 for the
    others); ``params`` maps a pack (``"filter"``, ``"cbf"``, ``"orca"``, ``"backup"``) to the supervisor's
    parameters for it and the name an :class:`UnfitError` gives them; the others get their declaration's
    defaults. Raises :class:`UnfitError` for a value the pack cannot hold exactly.
    """
    def one(spec: _Spec, key: str) -> Any:
        p, label = params.get(key, (spec.decl(), key))
        return spec.pack(p, plant, label)

    return SupervisorPack(
        int(code), int(wrappers.get("prediction", 0)), int(wrappers.get("backed", 0)),
        np.array([m.ll for m in modes], dtype=np.int64), np.array([m.case for m in modes], dtype=np.int64),
        _LL.pack(plant.ll, plant, "ll"), _SWITCH.pack(plant.switch, plant, "switching"), one(_FILTER, "filter"),
        one(_CBF, "cbf"), one(_ORCA, "orca"), one(_BACKUP, "backup"),
    )


#: The parameter packs of a :data:`SupervisorPack`, in its order: its field, the pack's spec.
_GROUPS = (("ll", _LL), ("switch", _SWITCH), ("filter", _FILTER), ("cbf", _CBF), ("orca", _ORCA),
           ("backup", _BACKUP))
#: The head of a :data:`SupervisorPack` (its fields before the packs) and its packs' fields in one flat tuple
#: (``group__field``): what the kernels' parallel loop takes (numba's ``prange`` takes flat tuples only);
#: :func:`formation.engine._tuples.nest` builds the :data:`SupervisorPack` again in each scenario.
SupervisorHead = _named("SupervisorHead", SupervisorPack._fields[: -len(_GROUPS)])
ParamsPack = _named("ParamsPack", tuple(f"{g}__{f}" for g, spec in _GROUPS for f in spec.type._fields))
_bounds, _start = [], 0
for _g, _spec in _GROUPS:
    _bounds.append((_spec.type, _start, _start + len(_spec.type._fields)))
    _start += len(_spec.type._fields)
setattr(ParamsPack, "Groups", tuple(_bounds))  # noqa: B010 - read by _tuples.nest
setattr(ParamsPack, "Whole", SupervisorPack)  # noqa: B010


def flat(sup: Any) -> tuple[Any, Any]:
    """A :data:`SupervisorPack` as the kernels' parallel loop takes it: its head and its packs' values, flat."""
    head = SupervisorHead(*sup[: len(SupervisorHead._fields)])
    return head, ParamsPack(*(v for g, _ in _GROUPS for v in getattr(sup, g)))


#: The backup filter's committed plans at the start (:class:`~formation.safety.certificate.StartCertificate`'s
#: arrays the kernels read: ``barrier`` (B, N, N), ``plan_p`` (B, N, K + 1, 2), ``plan_u`` (B, N, K, 2),
#: ``plan_vb``, ``plan_b`` (int64), ``plan_vm`` (B, N)); one-step plans of zeros for a run without the filter.
PlansPack = _named("PlansPack", tuple(f.name for f in dataclasses.fields(StartCertificate)
                                      if f.name not in ("infeasible", "lowered", "obstacle_barrier")))


def pack_plans(plant: Plant, state: Any = None) -> Any:
    """The :data:`PlansPack` of a backup filter's initial ``state`` (its ``barrier`` and ``plan_*``), or of none."""
    if state is None:
        B, N = plant.B, plant.N
        return PlansPack(np.full((B, N, N), np.inf), np.zeros((B, N, 2, 2)), np.zeros((B, N, 1, 2)),
                         np.zeros((B, N)), np.zeros((B, N), dtype=np.int64), np.zeros((B, N)))
    return PlansPack(*(np.ascontiguousarray(getattr(state, f), dtype=np.int64 if f == "plan_b" else np.float64)
                       for f in PlansPack._fields))


#: The kernels' outputs besides the tally: saved samples, event rows and their counts, the first non-finite
#: value of each scenario (:mod:`formation.engine._loop` names their columns).
OutputPack = _named("OutputPack", ("saved_q", "saved_u", "saved_m", "ev_i", "ev_f", "ev_n", "bad", "bad_vals"))
