"""numba's cache of the kernels, checked when an entry is loaded: a damaged entry is discarded and compiled afresh.

numba loads a cached kernel without checking it: a damaged index file
(``.nbi``) raises from ``pickle``, and a data file (``.nbc``) that holds
another function (two files swapped, a copy gone wrong) is loaded as if it
were the kernel and fails when called. :func:`checked_loads` gives every
cached kernel a :class:`CheckedCache`: an entry that cannot be read, or that
is not the compiled function and signature asked for, is deleted (the
function's index and data files, which formation wrote: they are in its
source-keyed folder, :mod:`formation.engine.cache`) and numba compiles the
kernel afresh and saves it again; one warning names the folder. The first
kernel of a process that is not in the cache, and so is compiled, prints
:data:`COMPILING` on stderr, once (a first run compiles for about a minute,
later ones load in well under a second). Imported only by
:func:`formation.engine.kernels` (it imports numba).
"""

from __future__ import annotations

import contextlib
import glob
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from numba.core import sigutils
from numba.core.caching import FunctionCache
from numba.core.dispatcher import Dispatcher

__all__ = ["COMPILING", "CheckedCache", "checked_loads"]

#: The folders named in a warning already (one warning per folder and process).
_warned: set[Path] = set()

#: Said on stderr when the first kernel of a process has to be compiled (it is not in the cache).
COMPILING = "formation: compiling the engine (about a minute, once)..."

#: Whether :data:`COMPILING` was said in this process.
_said: list[bool] = []


def _say_compiling() -> None:
    """Print :data:`COMPILING` on stderr, the first time in this process (nothing if stderr cannot be written)."""
    if _said:
        return
    _said.append(True)
    with contextlib.suppress(OSError, ValueError, AttributeError):  # closed, full, or no stderr at all
        sys.stderr.write(COMPILING + "\n")
        sys.stderr.flush()


class CheckedCache(FunctionCache):
    """numba's cache of one function in ``folder``, whose damaged entries are discarded rather than loaded."""

    def __init__(self, py_func: Any, folder: Path) -> None:
        super().__init__(py_func)  # type: ignore[no-untyped-call]  # numba's own, untyped
        self._folder = folder

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        """The cached compiled function for ``sig``, or ``None`` (numba then compiles it) if absent or damaged.

        An absent entry says :data:`COMPILING` (once per process); a damaged one its warning.
        """
        try:
            cres = super().load_overload(sig, target_context)  # type: ignore[no-untyped-call]  # numba's own, untyped
        except Exception as err:  # whatever a damaged file raises (UnpicklingError, EOFError, ...)
            self._discard(f"{type(err).__name__}: {str(err).strip().splitlines()[0] if str(err).strip() else ''}")
            return None
        if cres is None:
            _say_compiling()
        elif not self._is_for(cres, sig):
            self._discard(f"it holds {getattr(getattr(cres, 'fndesc', None), 'qualname', 'another function')!s}")
            return None
        return cres

    def save_overload(self, sig: Any, data: Any) -> None:
        """numba's save; over a damaged index, once more after discarding it (else the kernel is just not saved)."""
        try:
            super().save_overload(sig, data)  # type: ignore[no-untyped-call]  # numba's own, untyped
        except Exception as err:
            self._discard(f"{type(err).__name__} while saving")
            with contextlib.suppress(Exception):
                super().save_overload(sig, data)  # type: ignore[no-untyped-call]  # numba's own, untyped

    def _is_for(self, cres: Any, sig: Any) -> bool:
        """Whether a loaded entry is this function's, compiled for ``sig``."""
        args, _ = sigutils.normalize_signature(sig)  # type: ignore[no-untyped-call]  # numba's own, untyped
        fndesc, py_func = getattr(cres, "fndesc", None), self._py_func
        return (
            getattr(fndesc, "qualname", None) == py_func.__qualname__
            and getattr(fndesc, "modname", None) == py_func.__module__
            and tuple(getattr(cres.signature, "args", ())) == tuple(args)
        )

    def _discard(self, why: str) -> None:
        """Delete this function's index and data files (only inside ``folder``), once warning which folder."""
        index = Path(self._cache_file._index_path)
        folder = self._folder.resolve()
        if folder not in index.resolve().parents:  # pragma: no cover - numba_cache_dir put it there
            return
        for path in [index, *index.parent.glob(glob.escape(index.stem) + ".*.nbc")]:
            with contextlib.suppress(OSError):
                path.unlink()
        if folder not in _warned:
            _warned.add(folder)
            warnings.warn(
                f"numba cache {self._folder}: discarded the damaged compiled kernel {self._py_func.__qualname__} "
                f"({why}); compiling afresh", RuntimeWarning, stacklevel=2,
            )


@contextlib.contextmanager
def checked_loads(folder: Path) -> Iterator[None]:
    """Every numba function made ``cache=True`` in the block gets a :class:`CheckedCache` in ``folder``.

    Use it inside :func:`formation.engine.cache.numba_cache_dir` around the
    import of the kernel modules: numba gives a function its cache when it
    is decorated (``Dispatcher.enable_caching``), and one with a signature
    is loaded (or compiled) there and then.
    """
    original = Dispatcher.enable_caching

    def enable_caching(self: Any) -> None:
        self._cache = CheckedCache(self.py_func, folder)

    setattr(Dispatcher, "enable_caching", enable_caching)  # noqa: B010 - numba's method, for this block only
    try:
        yield
    finally:
        setattr(Dispatcher, "enable_caching", original)  # noqa: B010
