"""What the compiled engine runs: supervisors, wrappers and robot models, each registered once.

One lookup (:func:`resolve`) tells whether the kernels run a supervisor
instance on a plant, and how: its code in the loop's dispatch
(:mod:`formation.engine._loop`), the parameter packs it fills
(:mod:`formation.engine.layout`) and, for a wrapper, the code the loop takes
from its parameters. A class runs compiled only if it *is* the class
registered under its name (a subclass may change anything: it runs on
numpy), with no parameter its entry refuses. The supported list in the
CLI's help, the scenario schema's ``[sim] backend`` and the docs are made
from :data:`SUPERVISORS` (``tests/test_docs_tables.py`` checks them).

A supervisor on the compiled engine is its kernel (a module ``engine/_<name>.py``
with a ``<name>_step``, dispatched by its code in ``_loop._decide``) and its
line here.

This module does not import numba.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from formation.dynamics import get_dynamics_class
from formation.plant import Plant
from formation.supervisor.base import supervisor_class

__all__ = [
    "CBF_MAX_ROBOTS", "MODELS", "MODEL_VALUES", "SUPERVISORS", "SUPPORTED_SUPERVISORS", "WRAPPERS", "Compiled",
    "CompiledModel", "CompiledWrapper", "Resolved", "compiled_model", "model_of", "model_problem", "model_values",
    "resolve",
]

#: What an entry refuses of a supervisor's parameters on a plant: ``(plant, supervisor, its name)`` ->
#: the words of the refusal (after "supervisor NAME "), or ``None``.
Refusal = Callable[[Plant, Any, str], "str | None"]


@dataclass(frozen=True)
class Compiled:
    """A supervisor the kernels implement.

    Attributes
    ----------
    name : str
        Its registered name (``formation.supervisor.register``).
    code : int
        Its code in :func:`formation.engine._loop._decide`.
    pack : str
        The :data:`~formation.engine.layout.SupervisorPack` field its parameters fill (``""``: none).
    refuses : callable or None
        Its parameters the kernels do not run (:data:`Refusal`).
    """

    name: str
    code: int
    pack: str = ""
    refuses: Refusal | None = None


@dataclass(frozen=True)
class CompiledWrapper:
    """A wrapper the kernels implement around any compiled supervisor.

    ``code(wrapper)`` is its code in the loop, in the ``SupervisorPack`` field
    ``head`` (``prediction`` for the safety filter, ``backed`` for the backup
    filter), ``None`` for parameters it does not run, which ``refuses`` then
    words; ``pack`` is the field its parameters fill; ``models`` the robot
    models it runs on.
    """

    suffix: str
    pack: str
    code: Callable[[Any], int | None]
    refuses: Callable[[Any], str]
    head: str
    models: tuple[str, ...] = ("unicycle",)


@dataclass(frozen=True)
class CompiledModel:
    """A robot model the kernels step (``_loop._clip`` and ``_loop._advance``): its code and its pack values."""

    name: str
    code: int
    values: Callable[[Any], dict[str, float]]


#: The compiled supervisors by name, in the order the docs list them.
SUPERVISORS: dict[str, Compiled] = {}
#: The compiled wrappers by suffix.
WRAPPERS: dict[str, CompiledWrapper] = {}
#: The robot models the kernels step, by name.
MODELS: dict[str, CompiledModel] = {}
#: The values of a model in the plant pack, and what they are for a model without them (no bound).
MODEL_VALUES = {"accel": math.inf, "alpha": math.inf, "curvature": math.inf}
#: The most robots of a cbf run (priority "none"): larger box QPs (over 99 rows) reach OpenBLAS's threaded solver.
CBF_MAX_ROBOTS = 11


def compiled_model(name: str, code: int, values: Callable[[Any], dict[str, float]] | None = None) -> None:
    """Register the kernel step of the robot model ``name``: its code in the loop, its :data:`MODEL_VALUES`."""
    if name in MODELS or any(m.code == code for m in MODELS.values()):
        raise ValueError(f"compiled robot model {name!r} or code {code} registered twice")
    MODELS[name] = CompiledModel(name, code, values or (lambda dyn: {}))


def compiled(name: str, code: int, *, pack: str = "", refuses: Refusal | None = None) -> Compiled:
    """Register the kernel of the supervisor ``name`` (its code in the loop's dispatch)."""
    if name in SUPERVISORS or any(c.code == code for c in SUPERVISORS.values()):
        raise ValueError(f"compiled supervisor {name!r} or code {code} registered twice")
    entry = SUPERVISORS[name] = Compiled(name, code, pack, refuses)
    return entry


def _orca_refuses(plant: Plant, sup: Any, name: str) -> str | None:
    if sup.params.solver != "numpy":
        return f"with solver {sup.params.solver!r} (it runs the numpy solver)"
    return None


def _cbf_refuses(plant: Plant, sup: Any, name: str) -> str | None:
    from formation.engine._lapack import numpy_dgesv

    p = sup.params
    if p.solver != "batched":
        return f"with solver {p.solver!r} (it runs solver 'batched')"
    if p.priority == "none" and plant.N > CBF_MAX_ROBOTS:
        return f"with {plant.N} robots (it runs up to {CBF_MAX_ROBOTS}: larger QPs reach OpenBLAS's threaded solver)"
    if numpy_dgesv() is None:
        return "here (numpy's LAPACK dgesv, 64-bit integers, was not found)"
    return None


compiled_model("unicycle", 0)
compiled_model("unicycle-accel", 1, lambda dyn: {"accel": dyn.accel, "alpha": dyn.alpha})
compiled_model("bicycle", 2, lambda dyn: {"curvature": dyn.curvature_max})

compiled("vr-only", 0)
compiled("baseline", 2)
compiled("proposed", 1)
compiled("cbf", 3, pack="cbf", refuses=_cbf_refuses)
compiled("orca", 4, pack="orca", refuses=_orca_refuses)

#: Codes of ``FilterParams.prediction`` in :mod:`formation.engine._far` (0: no filter).
PREDICTIONS = {"filtered": 1, "previous": 2}
WRAPPERS["filter"] = CompiledWrapper(
    "filter", "filter", lambda w: PREDICTIONS.get(w.params.prediction),
    lambda w: f"with prediction {w.params.prediction!r} (it runs {', '.join(PREDICTIONS)})", "prediction",
)
WRAPPERS["backup"] = CompiledWrapper("backup", "backup", lambda w: 1, lambda w: "", "backed",
                                     ("unicycle", "unicycle-accel"))
#: The compiled supervisors' names (each also inside every compiled wrapper).
SUPPORTED_SUPERVISORS = tuple(SUPERVISORS)


@dataclass(frozen=True)
class Resolved:
    """How the kernels run a supervisor: its entry, the inner instance, the wrapper's entry and code (or none)."""

    entry: Compiled
    inner: Any
    wrapper: CompiledWrapper | None = None
    wrapper_code: int = 0


def _entry_of(sup: object) -> Compiled | None:
    for entry in SUPERVISORS.values():
        if type(sup) is supervisor_class(entry.name):
            return entry
    return None


def _wrapper_of(sup: object) -> CompiledWrapper | None:
    for w in WRAPPERS.values():
        if type(sup) is supervisor_class(f"vr-only+{w.suffix}"):
            return w
    return None


def resolve(plant: Plant, sup: object) -> Resolved | str:
    """How the kernels run ``sup`` on ``plant``, or what of it they do not run (one phrase)."""
    name = getattr(sup, "name", type(sup).__name__)
    wrapper, code, inner = _wrapper_of(sup), 0, sup
    if wrapper is not None:
        code_ = wrapper.code(sup)
        if code_ is None:
            return f"supervisor {name!r} {wrapper.refuses(sup)}"
        model = model_of(plant)
        if model is not None and model.name not in wrapper.models:
            on = ", ".join(repr(m) for m in wrapper.models)
            return f"supervisor {name!r} with robot model {model.name!r} (it runs +{wrapper.suffix} on {on})"
        code, inner = code_, sup.inner  # type: ignore[attr-defined]
    entry = _entry_of(inner)
    if entry is None:
        runs = ", ".join(SUPPORTED_SUPERVISORS)
        also = ", ".join(f"+{s}" for s in WRAPPERS)
        return f"supervisor {name!r} (it runs {runs}, each also {also})"
    why = entry.refuses(plant, inner, name) if entry.refuses else None
    if why is not None:
        return f"supervisor {name!r} {why}"
    return Resolved(entry, inner, wrapper, code)


def model_of(plant: Plant) -> CompiledModel | None:
    """The entry of the plant's robot model (``None``: the kernels do not step it)."""
    dyn = plant.dynamics
    model = MODELS.get(getattr(dyn, "name", type(dyn).__name__))
    return model if model is not None and type(dyn) is get_dynamics_class(model.name) else None


def model_values(plant: Plant) -> tuple[int | float, ...]:
    """The plant pack's model fields: its code, then :data:`MODEL_VALUES` of its model."""
    model = model_of(plant)
    assert model is not None, "the kernels do not step this model (model_problem)"
    given = model.values(plant.dynamics)
    return (model.code, *(float(given.get(k, v)) for k, v in MODEL_VALUES.items()))


def model_problem(plant: Plant) -> str | None:
    """What of the plant's robot model the kernels do not step (``None``: they step it)."""
    if model_of(plant) is not None:
        return None
    dyn = plant.dynamics
    return f"robot model {getattr(dyn, 'name', type(dyn).__name__)!r} (it runs {', '.join(MODELS)})"
