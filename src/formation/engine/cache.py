"""Where numba keeps the compiled kernels: a folder named by a hash of their sources.

numba's own cache (``cache=True``) checks only the source file that defines a
jitted function, not the helpers it inlines from other files nor the module
constants it freezes in. So the engine gives numba a cache folder named by
one hash of *every* file the kernels read (:data:`KERNEL_SOURCES`), of the
numba and Python versions: editing any of them changes the folder, and a
stale kernel is never loaded. The folder is

* ``$NUMBA_CACHE_DIR/formation/<key>`` when ``NUMBA_CACHE_DIR`` is set,
* else ``$FORMATION_CACHE_DIR/numba/<key>`` when that is set,
* else ``$XDG_CACHE_HOME/formation/numba/<key>`` (``~/.cache/...``);
* and where that folder cannot be written, ``<tmp>/formation-numba-<uid>/<key>``
  (never numba's own ``__pycache__`` folders, which would miss edits).

numba reads its cache folder when a function is decorated, so the kernel
modules are imported inside :func:`numba_cache_dir`, which sets
``numba.config.CACHE_DIR`` for that import only.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import platform
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["KERNEL_SOURCES", "available", "cache_dir", "numba_cache_dir", "source_key", "writable"]

_PACKAGE = Path(__file__).resolve().parents[1]
#: The engine's private modules that are not kernels: the loader of numba's cache entries (typed Python).
NOT_KERNELS = ("_loads.py",)
#: Files the kernels are compiled from, relative to the ``formation`` package:
#: every private module of the engine (``engine/_*.py``) but :data:`NOT_KERNELS`, so a
#: new kernel module is in the key without a list to edit, and :mod:`formation.contract`,
#: the only module of the package they import (its codes and constants are frozen into
#: them); the layouts they read arrive as argument types (:mod:`formation.engine.layout`),
#: which numba's cache keys on.
KERNEL_SOURCES = (
    *sorted(f"engine/{p.name}" for p in (_PACKAGE / "engine").glob("_[!_]*.py") if p.name not in NOT_KERNELS),
    "contract.py",
)


def available() -> bool:
    """Whether numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


def source_key(root: str | os.PathLike[str] | None = None, numba_version: str | None = None) -> str:
    """Hash of the kernels' sources under ``root`` (default: this package), numba's and Python's versions.

    Parameters
    ----------
    root : path, optional
        A folder laid out like the ``formation`` package (tests hash an edited copy).
    numba_version : str, optional
        Defaults to the installed numba's.

    Returns
    -------
    str
        16 hex digits.
    """
    base = Path(root) if root is not None else _PACKAGE
    if numba_version is None:
        import numba

        numba_version = str(numba.__version__)
    h = hashlib.sha256()
    h.update(f"numba {numba_version}; python {platform.python_version()}\n".encode())
    for rel in KERNEL_SOURCES:
        h.update(rel.encode() + b"\0")
        h.update((base / rel).read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def cache_dir(key: str | None = None) -> Path:
    """The cache folder of the kernels with source key ``key`` (default: :func:`source_key`)."""
    key = key or source_key()
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / "formation" / key
    if os.environ.get("FORMATION_CACHE_DIR"):
        return Path(os.environ["FORMATION_CACHE_DIR"]) / "numba" / key
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "formation" / "numba" / key


def writable(path: Path) -> Path:
    """``path``, created, or the same key under the temporary folder when ``path`` cannot be written."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    user = os.getuid() if hasattr(os, "getuid") else "user"
    alt = Path(tempfile.gettempdir()) / f"formation-numba-{user}" / path.name
    alt.mkdir(parents=True, exist_ok=True)
    return alt


@contextlib.contextmanager
def numba_cache_dir() -> Iterator[Path]:
    """Set ``numba.config.CACHE_DIR`` to :func:`cache_dir` for the block (import the kernel modules in it)."""
    from numba.core import config as numba_config

    config: Any = numba_config  # its settings are set at run time, not declared
    path = writable(cache_dir())
    old = config.CACHE_DIR
    config.CACHE_DIR = str(path)
    try:
        yield path
    finally:
        config.CACHE_DIR = old
