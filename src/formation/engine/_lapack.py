"""The LAPACK ``dgesv`` that :func:`numpy.linalg.solve` calls, found without importing numba.

The cbf kernel (:mod:`formation.engine._cbf`) solves its linear systems with
this very function, so that they come out as numpy's to the last bit: another
LAPACK (scipy's, which numba's own ``np.linalg.solve`` calls) gives other
last bits from 7 x 7 systems up (OpenBLAS 0.3.30 against numpy's 0.3.31 on
the development machine). numpy's ``_umath_linalg`` extension imports it
from the LAPACK numpy was built with; looking the name up through the
extension's handle finds it in that library. Only the 64-bit-integer
(ILP64) interfaces are looked for, the ones numpy's wheels use; elsewhere
:func:`numpy_dgesv` gives ``None`` and the engine does not run cbf
(:func:`formation.engine.batch.unsupported`).
"""

from __future__ import annotations

import ctypes
import functools

__all__ = ["DGESV_NAMES", "numpy_dgesv"]

#: Names of the ILP64 ``dgesv`` tried in turn: scipy-openblas (numpy's wheels), then plain ILP64 builds.
DGESV_NAMES = ("scipy_dgesv_64_", "dgesv_64_", "dgesv64_")


@functools.cache
def numpy_dgesv() -> int | None:
    """Address of the ILP64 Fortran ``dgesv`` numpy's ``linalg.solve`` calls, or ``None`` if not found."""
    try:
        from numpy.linalg import _umath_linalg

        lib = ctypes.CDLL(_umath_linalg.__file__)
    except (ImportError, OSError, AttributeError, TypeError):
        return None
    for name in DGESV_NAMES:
        try:
            fn = getattr(lib, name)
        except AttributeError:
            continue
        addr = ctypes.cast(fn, ctypes.c_void_p).value
        if addr:
            return int(addr)
    return None
