"""Array views that numba does not reference-count, for the time loop.

numba counts references to every array it passes around: each binding of an
array to an (inlined) function's parameter and each view is an atomic
increment and decrement of the array's ``meminfo``, which took about 30% of
a ``proposed`` run's samples (docs/performance.md). :func:`unmanaged` gives
a view of the same memory with no ``meminfo``; numba's ``NRT_incref`` and
``NRT_decref`` skip those without an atomic operation.

The caller keeps the owning array alive while the view is used:
:func:`keep_alive` after the last use (an argument array is kept alive by
its caller).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


def _unmanaged(typingctx: Any, arr: Any) -> Any:
    """Typing and code of :func:`unmanaged`."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        view = cgutils.create_struct_proxy(arr)(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return arr(arr), codegen


#: ``unmanaged(arr)``: the array ``arr`` without its ``meminfo`` and ``parent``
#: (not reference-counted, not freed by numba); in compiled code only.
unmanaged = cast(Callable[[Any], Any], intrinsic(_unmanaged))


@njit(cache=True)
def keep_alive(*arrays: Any) -> None:
    """A use of ``arrays``: numba frees an array after its last use, so call this after the last use of its views."""
    return None
