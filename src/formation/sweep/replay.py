"""One trial of a finished sweep, simulated again as a single run: :func:`replay_trial`.

A sweep folder's ``sweep.json`` records what determines its rows: the
resolved base scenario (``base_scenario_toml``; each scenario's for a sweep
of scenario files, ``scenarios_toml``), the draw, the trials, the seed and
the chunk, and their fingerprint. A trial is rebuilt as its chunk built it:
the trial's generator ``default_rng(trial_seeds(seed, [trial])[0])`` draws
its starts, offsets and gains (:func:`formation.sweep.draws.draw_trial`),
which are put into the base scenario. The rebuilt spec must give the
recorded fingerprint, and the drawn starts the row's ``x1, y1, theta1, ...``
when ``results.parquet`` holds the row: a folder edited by hand is refused,
never replayed as something else.
"""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from formation.engine import BACKENDS
from formation.errors import expect
from formation.run import Run
from formation.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from formation.sim import simulate
from formation.sweep.draws import TrialDraw, draw_trials
from formation.sweep.field import FieldDraw
from formation.sweep.levels import level_from_record
from formation.sweep.manifest import scenarios_record
from formation.sweep.spec import Draw, SweepSpec, trial_seeds
from formation.uncertainty import Uncertainty

__all__ = ["default_replay_out", "replay_scenario", "replay_trial", "trial_scenario"]

_MANIFEST = "sweep.json"
_MAX_MANIFEST_BYTES = 64 << 20


def default_replay_out(sweep: str | os.PathLike[str], supervisor: str, trial: int) -> Path:
    """Where ``formation replay SWEEP --trial N --supervisor S`` writes by default: ``SWEEP-S-trialN`` beside it.

    Absolute (the sweep's view shows it as a command to paste anywhere).
    """
    return Path(f"{os.path.abspath(sweep)}-{supervisor}-trial{int(trial)}")


def trial_scenario(base: Scenario, draw: TrialDraw, supervisor: str | None = None) -> Scenario:
    """``base`` with one trial's draw put in: follower starts and offsets, the gains, its field's obstacles and
    its level's tables; under ``supervisor`` (default: the base's), whose rules the draw must pass.

    What :func:`formation.sweep.draws.apply_draws` does to a batch, for one scenario.
    """
    followers = tuple(
        replace(f, pose=(float(pose[0]), float(pose[1]), float(pose[2])), offset=(float(off[0]), float(off[1])))
        for f, pose, off in zip(base.followers, draw.starts, draw.offsets, strict=True)
    )
    gains = base.gains.replace(vr=tuple(float(v) for v in draw.k_vr), ll=tuple(float(v) for v in draw.k_ll))
    sc = replace(base, followers=followers, gains=gains, supervisor=supervisor or base.supervisor,
                 obstacles=base.obstacles + draw.obstacles)
    return sc if draw.setting is None else draw.setting.apply(sc)


def _read_record(folder: Path) -> dict[str, Any]:
    path = folder / _MANIFEST
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder (expected the output folder of 'formation sweep')")
    try:
        if path.stat().st_size > _MAX_MANIFEST_BYTES:
            raise ValueError(f"{path}: larger than {_MAX_MANIFEST_BYTES >> 20} MB; not a sweep manifest")
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: not found (expected the output folder of 'formation sweep')") from None
    except (UnicodeDecodeError, RecursionError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(record, dict) or record.get("kind") not in ("random", "scenarios"):
        raise ValueError(f"{path}: expected the record of a sweep (kind random or scenarios)")
    if not isinstance(record.get("fingerprint"), str):
        raise ValueError(f"{path}: expected the record of a sweep (with a fingerprint)")
    sups = record.get("supervisors")
    if not (isinstance(sups, list) and sups and all(isinstance(s, str) for s in sups)):
        raise ValueError(f"{path}: supervisors: expected a list of supervisor names")
    return record


def _supervisor(record: dict[str, Any], supervisor: str | None, path: Path) -> str:
    sups = record["supervisors"]
    choices = ", ".join(sups)
    if supervisor is None:
        if len(sups) == 1:
            return str(sups[0])
        raise ValueError(f"supervisor: the sweep {path.parent} ran several supervisors; expected one of {choices}")
    if supervisor not in sups:
        raise ValueError(f"supervisor: the sweep {path.parent} did not run {supervisor!r}; expected one of {choices}")
    return supervisor


def _parse(text: Any, where: str) -> Scenario:
    if not isinstance(text, str):
        raise ValueError(f"{where}: expected the text of a scenario file")
    try:
        return parse_scenario(tomllib.loads(text), where)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{where}: not a valid scenario file ({err})") from None
    except ScenarioError as err:
        raise ValueError(f"{where}: not a valid scenario ({err.message})") from None


def _engines(sc: Scenario) -> list[Scenario]:
    """``sc`` under each engine: ``scenario.toml`` does not say which ran, and the fingerprint holds it."""
    return [sc, *(sc.with_options(backend=b) for b in BACKENDS if b != sc.sim.backend)]


def _spec(record: dict[str, Any], path: Path) -> SweepSpec:
    """The sweep's spec, rebuilt from ``record``; it must give the recorded fingerprint."""
    text = record.get("base_scenario_toml")
    where = f"{path}: base_scenario_toml"
    if text is not None:
        bases = _engines(_parse(text, where))
    else:  # a sweep written before the base scenario was recorded: a built-in of that name, if it matches
        try:
            base = load_scenario(str(record.get("scenario")))
            base = base.with_options(duration=record.get("duration"), dt=record.get("dt"))
        except (ScenarioError, TypeError, ValueError):
            raise ValueError(f"{path}: records no base scenario; replay the trial from its spec with "
                             "formation.simulate") from None
        bases = _engines(base)
    try:
        d = record["draw"]
        draw = Draw(radius=d["radius"], heading=d["heading"], offsets=d["offsets"], vr=d["vr"], ll=d["ll"],
                    levels=tuple(level_from_record(x) for x in d.get("levels", [])),
                    obstacles=FieldDraw(**d["obstacles"]) if d.get("obstacles") is not None else None,
                    around=d.get("around", "reference"))
        specs = [SweepSpec(b, trials=record["trials"], seed=record["seed"], supervisors=tuple(record["supervisors"]),
                           draw=draw, chunk=record["chunk"]) for b in bases]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: cannot rebuild the sweep's spec ({type(err).__name__}: {err})") from None
    for spec in specs:
        if spec.fingerprint() == record["fingerprint"]:
            return spec
    raise ValueError(f"{path}: the recorded base scenario and draw do not give the sweep's fingerprint "
                     "(edited by hand?); nothing is replayed")


def _scenarios(record: dict[str, Any], path: Path) -> list[Scenario]:
    """The scenarios of a sweep of scenario files, rebuilt from ``record``; they must give its fingerprint."""
    texts = record.get("scenarios_toml")
    if isinstance(texts, list):
        scenarios = [_parse(t, f"{path}: scenarios_toml[{k}]") for k, t in enumerate(texts)]
    else:  # written before the scenarios were recorded: the files, if they are unchanged
        sources = record.get("sources")
        if not isinstance(sources, list):
            raise ValueError(f"{path}: records no scenarios")
        try:
            scenarios = [load_scenario(str(s)) for s in sources]
        except ScenarioError as err:
            raise ValueError(f"{path}: records no scenarios, and a scenario file cannot be read ({err})") from None
    sups = tuple(record["supervisors"])
    for candidate in (scenarios, *([sc.with_options(backend=b) for sc in scenarios] for b in BACKENDS)):
        if scenarios_record(candidate, sups)["fingerprint"] == record["fingerprint"]:
            return candidate
    raise ValueError(f"{path}: the recorded scenarios do not give the sweep's fingerprint "
                     "(edited by hand, or the scenario files changed); nothing is replayed")


def _check_row(folder: Path, supervisor: str, trial: int, sc: Scenario) -> None:
    """When ``results.parquet`` holds the row, its start poses must be the rebuilt trial's."""
    path = folder / "results.parquet"
    if not path.is_file():
        return
    import pandas as pd

    try:
        df = pd.read_parquet(path, filters=[("supervisor", "==", supervisor), ("trial", "==", trial)])
    except ImportError:
        raise ValueError(f"{path}: reading it needs pyarrow: pip install 'formation-control[sweep]'") from None
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise ValueError(f"{path}: cannot read Parquet ({type(err).__name__}: {err})") from None
    if df.empty:
        return
    row = df.iloc[0]
    for k, f in enumerate(sc.followers, start=1):
        cols = (f"x{k}", f"y{k}", f"theta{k}")
        if all(c in row for c in cols) and tuple(float(row[c]) for c in cols) != tuple(f.pose):
            raise ValueError(f"{path}: the row of trial {trial} under {supervisor} does not start where the sweep "
                             f"drew it ({f.name}); nothing is replayed")


def replay_scenario(sweep: str | os.PathLike[str], trial: int, supervisor: str | None = None) -> Scenario:
    """The scenario of one trial of a sweep folder, under ``supervisor``: what :func:`replay_trial` simulates.

    Parameters
    ----------
    sweep : path
        Output folder of ``formation sweep`` (holds ``sweep.json``).
    trial : int
        The trial number (the ``trial`` column; a sweep of scenario files: the scenario's place in the list).
    supervisor : str, optional
        One of the sweep's supervisors; may be left out when it ran only one.

    Returns
    -------
    Scenario
        The base scenario (its name too) with the trial's draw put in, its ``supervisor`` set.

    Raises
    ------
    ValueError
        One line: no such folder or ``sweep.json``, a damaged or edited record (the rebuilt spec does not
        give the recorded fingerprint, or the row's starts differ), a trial out of range, a supervisor the
        sweep did not run.
    """
    expect(sweep, (str, os.PathLike), "replay_trial: sweep", "the path of a sweep folder")
    if isinstance(trial, bool) or not isinstance(trial, int | np.integer):
        raise TypeError(f"replay_trial: trial: expected an int, got {type(trial).__name__}")
    if supervisor is not None:
        expect(supervisor, str, "replay_trial: supervisor", "a supervisor name")
    folder = Path(sweep)
    record = _read_record(folder)
    path = folder / _MANIFEST
    sup = _supervisor(record, supervisor, path)
    trial = int(trial)
    if record["kind"] == "random":
        spec = _spec(record, path)
        if not 0 <= trial < spec.trials:
            raise ValueError(f"trial: expected 0 ... {spec.trials - 1} (the sweep's trials), got {trial}")
        seed = int(trial_seeds(spec.seed, [trial])[0])
        sc = trial_scenario(spec.base, draw_trials(spec, [trial])[0], sup)
        if Uncertainty.of(sc.noise, sc.disturbance, sc.comm) is not None:  # the trial's noise: its own seed
            sc = replace(sc, noise=sc.noise.replace(seed=seed))
    else:
        scenarios = _scenarios(record, path)
        if not 0 <= trial < len(scenarios):
            raise ValueError(f"trial: expected 0 ... {len(scenarios) - 1} (the sweep's scenarios), got {trial}")
        sc = scenarios[trial]
    _check_row(folder, sup, trial, sc)
    return sc.with_options(supervisor=sup)


def replay_trial(
    sweep: str | os.PathLike[str], trial: int, supervisor: str | None = None, *, backend: str | None = None
) -> Run:
    """Simulate one trial of a finished sweep again, as a single run with its trajectory.

    ``formation.io.write_run(replay_trial(SWEEP, N, S), OUT)`` is ``formation replay SWEEP --trial N
    --supervisor S --out OUT``: a run folder that ``formation plot``, ``animate`` and ``view`` read. Its
    metrics are those of the sweep's row (a batch of one and a batch of many give the same runs).

    Parameters
    ----------
    sweep : path
        Output folder of ``formation sweep``.
    trial : int
        The ``trial`` column of the row.
    supervisor : str, optional
        The ``supervisor`` column of the row; may be left out when the sweep ran one.
    backend : {"numpy", "numba", "auto"}, optional
        The engine (default: the sweep's); the results are the same.

    Returns
    -------
    formation.run.Run

    Raises
    ------
    ValueError
        As :func:`replay_scenario`.
    formation.SimulationError
        When the trial goes non-finite (its row's ``error``).
    """
    sc = replay_scenario(sweep, trial, supervisor)
    return simulate(sc, backend=backend)

