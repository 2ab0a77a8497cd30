"""The stop flag of a kernel run: how the time loop learns that its caller was interrupted.

:func:`formation.engine.runtime.call` runs a kernel in a helper thread (the
kernels release the GIL) while the calling thread waits, so that SIGINT and
SIGTERM are acted on at once; on a signal it sets ``flag[0]`` and the time
loop (:func:`formation.engine._loop.run_scenario`) returns at its next step.
:func:`stopped` reads the flag with an atomic load, which the compiler may
neither hoist out of the loop nor merge across steps (a plain load of an
array the loop never writes could be read once). The flag is never set in a
run that finishes, so the results are those of the loop without it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

from numba import types
from numba.extending import intrinsic


def _stopped(typingctx: Any, flag: Any) -> Any:
    """Typing and code of :func:`stopped`: ``flag[0] != 0``, read atomically."""
    if not (isinstance(flag, types.Array) and flag.dtype == types.int64 and flag.ndim == 1):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ary = context.make_array(signature.args[0])(context, builder, value=args[0])
        value = builder.load_atomic(ary.data, "monotonic", 8)
        return builder.icmp_signed("!=", value, context.get_constant(types.int64, 0))

    return types.boolean(flag), codegen


#: ``stopped(flag)``: whether the caller set ``flag[0]`` (an int64 array of one or more); in compiled code only.
stopped = cast(Callable[[Any], bool], intrinsic(_stopped))
