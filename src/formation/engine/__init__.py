"""A compiled (numba) engine, bit-identical to the numpy one.

``simulate_batch(plant, supervisor, backend="numba")`` runs the batch with
the kernels of this package instead of the numpy loop of
:mod:`formation.sim`: one compiled loop per scenario, ``numba.prange`` over
the scenarios, the time loop inside. Every result (tally, event log, saved
samples, errors) is the numpy engine's to the last bit; ``tests/test_engine.py``
checks that. The numpy engine stays the reference.

Modules: :mod:`~formation.engine.cache` (the hash-named numba cache),
:mod:`~formation.engine.batch` (plant in, results out), and the kernels
``_scalar`` (one robot), ``_pairs`` (the pairs' pass), ``_supervisors``
and a module per supervisor (one scenario's decision), ``_orca`` (the orca
comparator), ``_cbf`` (the cbf supervisor and its QPs; ``_lapack`` finds
numpy's LAPACK for it), ``_filter`` (the one-step safety filter around any
of them, with ``_qp`` and ``_discs``), ``_backup`` (the backup filter),
``_stop`` (the stop flag) and ``_loop`` (the batch), imported
only through :func:`kernels`; ``_arcs`` (the closest distance along a step,
:mod:`formation.arcs`), through :func:`arc_kernels`;
:mod:`~formation.engine.runtime` (whether numba can start here, and a kernel
call that a signal interrupts).

numba is optional (``pip install 'formation-control[fast]'``): :func:`available`
says whether it is installed; nothing here imports it until a kernel runs.
"""

from __future__ import annotations

import functools
from types import ModuleType

from formation.engine.cache import available, cache_dir, source_key

__all__ = ["BACKENDS", "arc_kernels", "available", "cache_dir", "kernels", "source_key"]

#: Values of ``simulate_batch(..., backend=)`` and ``[sim] backend``.
BACKENDS = ("numpy", "numba", "auto")


@functools.cache
def kernels() -> ModuleType:
    """The kernel module :mod:`formation.engine._loop`, imported once with numba's cache in :func:`cache_dir`.

    The first call in a process loads the compiled kernels from that folder
    (well under a second) or, the first time for these sources, compiles them
    (tens of seconds); a damaged entry of that cache is discarded and compiled
    afresh (:mod:`formation.engine._loads`).
    """
    from formation.engine.cache import numba_cache_dir

    with numba_cache_dir() as folder:
        from formation.engine._loads import checked_loads

        with checked_loads(folder):
            from formation.engine import _loop

    return _loop


@functools.cache
def arc_kernels() -> ModuleType:
    """The kernel module :mod:`formation.engine._arcs`, imported once with numba's cache in :func:`cache_dir`.

    Its ``arc_min_batch(qi, ui, qj, uj, dt, tol)`` is :func:`formation.arcs.arc_min_bounds`
    compiled (flat arrays; also the number of intervals evaluated); ``arc_min`` is one pair.
    """
    from formation.engine.cache import numba_cache_dir

    with numba_cache_dir() as folder:
        from formation.engine._loads import checked_loads

        with checked_loads(folder):
            from formation.engine import _arcs

    return _arcs
