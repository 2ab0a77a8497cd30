"""Named tuples in compiled code: one scenario's view of a pack, unmanaged views, copies.

The kernels take their arguments as named tuples (:mod:`formation.engine.layout`).
The implementations are compiled functions of their own, not inlined: numba
0.68's inliner mixed an inlined implementation made here up with other
inlined functions of the caller (a write through an inlined helper was lost).
These helpers work on any of them, field by field, so a field added to a
declaration needs no edit here (each is also a Python function doing the
same, for tests and a debugger; numba compiles its ``overload``):

* :func:`at`: scenario ``b``'s view of a pack: ``field[b]`` of every array
  field (a ``(B,)`` array gives a number, a ``(B, N, 2)`` one an ``(N, 2)``
  view), every other field as it is; typed as the pack's ``At`` class (same
  field names).
* :func:`unmanaged_all`: every array field without its ``meminfo``
  (:func:`formation.engine._memory.unmanaged`, for the time loop).
* :func:`fresh`: :func:`at` with every array field copied.
* :func:`copy_at`: ``dst.f[i] = src.f[i]`` for every field ``f``.
* :func:`nest`: the supervisor's pack from the flat parts the parallel loop takes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload

__all__ = ["at", "copy_at", "fresh", "nest", "unmanaged_all"]


def _compiled(name: str, body: str, env: dict[str, Any]) -> Callable[..., Any]:
    """A function from its source (the implementations below are written for the tuple's fields)."""
    scope = {"__name__": __name__, **env}
    exec(body, scope)
    return cast(Callable[..., Any], scope[name])


def at(pack, b):
    """Scenario ``b``'s view of ``pack`` (in Python as in compiled code)."""
    return type(pack).At(*(f[b] if isinstance(f, np.ndarray) else f for f in pack))


@overload(at)
def _at(pack, b):  # numba compares these names with the implementation's
    if not isinstance(pack, types.NamedTuple):
        return None
    items = ", ".join(f"pack[{k}][b]" if isinstance(t, types.Array) else f"pack[{k}]"
                      for k, t in enumerate(pack.types))
    return _compiled("impl", f"def impl(pack, b):\n    return view({items})\n", {"view": pack.instance_class.At})


def fresh(pack, b):
    """Scenario ``b``'s copy of ``pack``: :func:`at` with every array field copied."""
    return type(pack).At(*(f[b].copy() if isinstance(f, np.ndarray) else f for f in pack))


@overload(fresh)
def _fresh(pack, b):
    if not isinstance(pack, types.NamedTuple):
        return None
    items = ", ".join(f"pack[{k}][b].copy()" if isinstance(t, types.Array) else f"pack[{k}]"
                      for k, t in enumerate(pack.types))
    return _compiled("impl", f"def impl(pack, b):\n    return view({items})\n", {"view": pack.instance_class.At})


def copy_at(src, dst, i):
    """``dst.f[i] = src.f[i]`` for every field."""
    for a, c in zip(src, dst, strict=True):
        c[i] = a[i]


@overload(copy_at)
def _copy_at(src, dst, i):
    if not isinstance(src, types.BaseTuple):
        return None
    body = "".join(f"    dst[{k}][i] = src[{k}][i]\n" for k in range(len(cast(Any, src).types)))
    return _compiled("impl", "def impl(src, dst, i):\n" + (body or "    pass\n"), {})


def nest(head, params):
    """The supervisor's pack again from its flat parts (``layout.flat``)."""
    cls = type(params)
    return cls.Whole(*head, *(sub(*params[lo:hi]) for sub, lo, hi in cls.Groups))


@overload(nest)
def _nest(head, params):
    cls = getattr(params, "instance_class", None)
    if not isinstance(head, types.NamedTuple) or cls is None or not hasattr(cls, "Groups"):
        return None
    env: dict[str, Any] = {"whole": cls.Whole}
    parts = [f"head[{k}]" for k in range(len(head.types))]
    for g, (sub, lo, hi) in enumerate(cls.Groups):
        env[f"g{g}"] = sub
        parts.append(f"g{g}(" + ", ".join(f"params[{k}]" for k in range(lo, hi)) + ")")
    return _compiled("impl", f"def impl(head, params):\n    return whole({', '.join(parts)})\n", env)


def _unmanaged_all(typingctx: Any, tup: Any) -> Any:
    """Typing and code of :func:`unmanaged_all`."""
    if not isinstance(tup, types.BaseTuple):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        out = args[0]
        for k, ty in enumerate(cast(Any, tup).types):
            if isinstance(ty, types.Array):
                view = cgutils.create_struct_proxy(ty)(context, builder, value=builder.extract_value(out, k))
                view.meminfo = cgutils.get_null_value(view.meminfo.type)
                view.parent = cgutils.get_null_value(view.parent.type)
                out = builder.insert_value(out, view._getvalue(), k)
        return out

    return tup(tup), codegen


#: ``unmanaged_all(pack)``: ``pack`` with every array field unmanaged (its owner must outlive it).
unmanaged_all = cast(Callable[[Any], Any], intrinsic(_unmanaged_all))
