"""Writing a run's output folder (the contract's files), atomically.

``write_run(result, out)`` writes ``trajectory.csv``, ``events.csv``,
``summary.json``, ``scenario.toml`` (the resolved scenario, so the run can be
re-drawn and re-run) and the two figures into a temporary folder beside
``out`` and renames it into place only when everything is written. An
interrupted run never leaves a half-written or mixed folder, and an existing
``out`` is replaced only by a complete new one.

The files hold no timestamps or absolute paths: the same scenario and options
give byte-identical files. Such metadata goes to ``run.json``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from formation.scenario import Scenario

__all__ = [
    "EVENT_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "OutputError",
    "atomic_folder",
    "scenario_to_toml",
    "write_run",
]

TRAJECTORY_COLUMNS = ("t", "robot", "x", "y", "theta", "v", "omega", "mode")
EVENT_COLUMNS = ("t", "robot", "event", "case", "leader1", "leader2", "l13d", "l23d", "x", "y", "other")


class OutputError(OSError):
    """The output folder cannot be written (one line for the user)."""


def _fmt(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        if math.isnan(x):
            return ""
        return repr(round(x, 10))
    return str(x)


def _write_trajectory(result: Any, path: Path) -> None:
    S, N = result.mode.shape
    names = result.names
    modes = result.mode_names()
    t_s = np.char.mod("%.10g", np.round(result.t, 10))
    x = np.char.mod("%.10g", result.q[..., 0])
    y = np.char.mod("%.10g", result.q[..., 1])
    th = np.char.mod("%.10g", result.q[..., 2])
    v = np.char.mod("%.10g", result.u[..., 0])
    w = np.char.mod("%.10g", result.u[..., 1])
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for s in range(S):
            for i in range(N):
                f.write(
                    f"{t_s[s]},{names[i]},{x[s, i]},{y[s, i]},{th[s, i]},{v[s, i]},{w[s, i]},{modes[s, i]}\n"
                )


def _write_events(events: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(EVENT_COLUMNS) + "\n")
        for e in events:
            f.write(",".join(_fmt(e[c]) for c in EVENT_COLUMNS) + "\n")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def scenario_to_toml(sc: Scenario) -> str:
    """The scenario as a TOML document that :func:`formation.load_scenario` reads back."""
    from dataclasses import asdict

    lines = [f"name = {_toml_value(sc.name)}", f"supervisor = {_toml_value(sc.supervisor)}"]
    for table in ("robot", "sim", "gains", "ll", "switching"):
        lines += ["", f"[{table}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(getattr(sc, table)).items()]
    lines += ["", "[reference]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(sc.reference).items()]
    for f in sc.followers:
        lines += ["", "[[follower]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(f).items()]
    return "\n".join(lines) + "\n"


def atomic_folder(out: str | Path, fill: Callable[[Path], None]) -> Path:
    """Create folder ``out`` by calling ``fill(tmp)`` on a fresh folder, then renaming it.

    The temporary folder lives beside ``out`` (same file system, so the rename
    is atomic). If ``fill`` raises, or the process is interrupted, ``out`` is
    untouched and the temporary folder is removed (or, after SIGKILL, left as
    a hidden ``.NAME.tmp-*`` folder that the next run ignores).

    Raises
    ------
    OutputError
        When ``out`` or its parent cannot be created or written.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    except OSError as err:
        raise OutputError(f"{out}: cannot create output folder ({err.strerror or err})") from None
    try:
        fill(tmp)
        os.chmod(tmp, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.rename(out, old / "x")
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def write_run(result: Any, out: str | Path, *, figures: bool = True, extra: dict | None = None) -> Path:
    """Write the contract's output folder for ``result`` to ``out`` (atomically).

    Parameters
    ----------
    result : formation.sim.Result
    out : path
    figures : bool
        Also draw ``trajectories.png`` and ``distances.png``.
    extra : dict, optional
        Additional keys for ``summary.json`` (e.g. the seed).
    """

    def fill(tmp: Path) -> None:
        _write_trajectory(result, tmp / "trajectory.csv")
        _write_events(result.events, tmp / "events.csv")
        summary = dict(result.summary)
        sc = result.scenario
        summary["offsets"] = {f.name: list(f.offset) for f in sc.followers}
        summary["robot"] = {"D": sc.robot.D, "d": sc.robot.d, "delta": sc.robot.delta}
        if extra:
            summary.update(extra)
        (tmp / "summary.json").write_text(
            json.dumps(summary, indent=2, sort_keys=False, allow_nan=False) + "\n", encoding="utf-8"
        )
        (tmp / "scenario.toml").write_text(scenario_to_toml(sc), encoding="utf-8")
        (tmp / "run.json").write_text(
            json.dumps(
                {
                    "formation_version": _version(),
                    "python": platform.python_version(),
                    "numpy": np.__version__,
                    "created_unix": round(time.time(), 3),
                    "source": sc.source,
                },
                indent=2,
            )
            + "\n",
            encoding="utf-8",
        )
        if figures:
            from formation.plot import save_figures

            save_figures(result, tmp)

    return atomic_folder(out, fill)


def _version() -> str:
    from formation import __version__

    return __version__
