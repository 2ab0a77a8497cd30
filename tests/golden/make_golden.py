"""Golden outputs: what the runs and a sweep give, kept to compare refactors against.

Run from the repository root with the package installed::

    python tests/golden/make_golden.py            # print digests.json to stdout
    python tests/golden/make_golden.py --write    # (re)write digests.json, values.json, values.npz

Three files, written by the commit named in ``digests.json`` (``--write``
refuses while ``src/`` or this script has uncommitted changes):

* ``digests.json``: sha256 of ``trajectory.csv``, ``events.csv``,
  ``summary.json`` and ``scenario.toml`` of every case of :func:`cases`, of
  each supervisor's rows of the sweep :data:`SWEEP`, and the ``platform``
  they were written on (:func:`platform`);
* ``values.json``: every case's summary and events;
* ``values.npz``: the saved poses and commands (every :data:`EVERY`-th
  sample) and modes of the cases that use LAPACK (``run:KEY:q``, ...), and
  every column of the sweep's rows (``sweep:SUPERVISOR:COLUMN``; the
  columns the same for every supervisor, the draws, once as ``sweep:*:COLUMN``).

``tests/test_golden.py`` says which are compared exactly and which within
tolerances, and why. Regenerate only when a change is meant to change
results (and say so in the commit message).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
#: The built-in scenarios (formation/scenarios/) run under every supervisor: the paper's and the examples.
SCENARIOS = ("paper", "case1", "case2", "case3", "case4", "figure6", "target-near-line", "wedge5")
SUPERVISORS = ("vr-only", "baseline", "proposed", "cbf", "orca")
#: Supervisors that solve linear systems with LAPACK (``np.linalg.solve`` in cbf's box QP): OpenBLAS picks its
#: kernels by CPU, and they round differently.
LAPACK = ("cbf",)
#: Supervisors whose runs amplify last-bit differences of ``np.sin``/``np.cos``/``np.arctan2`` (the C library's,
#: chosen by CPU: glibc has FMA and non-FMA versions) to centimetres: orca's velocity obstacles (see test_golden.py).
CHAOTIC = ("orca",)
#: Length of the runs added for coverage and of the cbf runs [s] (cbf's crowded scenes condition its QPs worse
#: as they go on: wedge5's last-bit differences grow from 1e-13 to 1e-10 after 40 s).
SHORT = 20.0
LIMITS = "paper-limits"  # the paper's robots with v_max = 5, omega_max = 2
ACCEL = "paper-accel"  # and the unicycle-accel model (2 m/s^2, 4 rad/s^2)
#: Cases beyond every example under every supervisor, where the safety filters act (interventions > 0),
#: under actuator limits and under the unicycle-accel model.
EXTRA = (
    ("paper", "vr-only+filter"),
    ("target-near-line", "proposed+filter"),
    ("wedge5", "vr-only+filter"),
    ("target-near-line", "proposed+backup"),
    (LIMITS, "proposed"),
    (LIMITS, "proposed+filter"),
    (LIMITS, "proposed+backup"),
    (LIMITS, "vr-only+backup"),
    (LIMITS, "cbf"),
    (LIMITS, "orca"),
    (ACCEL, "vr-only"),
    (ACCEL, "proposed"),
    (ACCEL, "proposed+backup"),
)
#: The sweep whose rows are compared: paper-varied's draws (starts, headings, offsets, gains), 500 trials.
SWEEP = {"spec": "paper-varied", "trials": 500, "duration": 20.0}
RUN_FILES = ("trajectory.csv", "events.csv", "summary.json", "scenario.toml")
#: values.npz keeps every EVERY-th saved sample of a LAPACK case's poses and commands (all of its modes).
EVERY = 10


@dataclass(frozen=True)
class Case:
    """One golden run: a scenario (built-in name, or a path from the root), a supervisor, a duration override."""

    scenario: str
    supervisor: str
    duration: float | None = None

    @property
    def key(self) -> str:
        tail = "" if self.duration is None else f"|{self.duration:g}s"
        return f"{self.scenario}|{self.supervisor}{tail}"

    def uses(self, names: tuple[str, ...]) -> bool:
        """Whether a part of the supervisor's name (``cbf`` of ``cbf+filter``) is one of ``names``."""
        return any(part in names for part in self.supervisor.split("+"))

    def load(self, backend: str = "numpy") -> Any:
        import formation as fm

        sc = fm.load_scenario(str(ROOT / self.scenario) if self.scenario.endswith(".toml") else self.scenario)
        return sc.with_options(duration=self.duration, backend=backend)


def cases() -> tuple[Case, ...]:
    """Every example under every supervisor (cbf for SHORT s), then :data:`EXTRA` for SHORT s."""
    base = tuple(
        Case(sc, sup, SHORT if sup in LAPACK else None) for sc in SCENARIOS for sup in SUPERVISORS
    )
    return base + tuple(Case(sc, sup, SHORT) for sc, sup in EXTRA)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True, eq=False)
class Record:
    """What a case gives: the digests of its files and its values."""

    digests: dict[str, str]
    summary: dict[str, Any]
    events: list[dict[str, Any]]
    arrays: dict[str, np.ndarray]


@functools.cache
def record(case: Case, backend: str = "numpy") -> Record:
    """Run ``case`` (``formation run`` without figures) and keep its digests and values."""
    import formation as fm
    from formation.io import write_run

    res = fm.simulate(case.load(backend), case.supervisor)
    with tempfile.TemporaryDirectory() as tmp:
        out = write_run(res, Path(tmp) / "run", figures=False)
        digests = {f: _sha((out / f).read_bytes()) for f in RUN_FILES}
        summary = json.loads((out / "summary.json").read_text())
    events = [{k: v for k, v in e.items()} for e in res.events]
    arrays = {"q": res.q[::EVERY], "u": res.u[::EVERY], "mode": res.mode}
    return Record(digests, summary, json.loads(json.dumps(events)), arrays)


def _probe_inputs() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(20260101)  # uniform draws: exact arithmetic on PCG64's integers, the same anywhere
    return rng.uniform(-60.0, 60.0, 100_000), rng.uniform(-60.0, 60.0, 100_000)


def math_fingerprint() -> str:
    """sha256 of ``np.sin``, ``np.cos``, ``np.arctan2``, ``np.hypot`` on fixed inputs: this platform's last bits."""
    x, y = _probe_inputs()
    h = hashlib.sha256()
    for out in (np.sin(x), np.cos(x), np.arctan2(x, y), np.hypot(x, y)):
        h.update(np.ascontiguousarray(out).tobytes())
    return h.hexdigest()


def lapack_id() -> str:
    """numpy's version and the OpenBLAS kernels it runs (``unknown`` where that cannot be told)."""
    try:
        from numpy.linalg import _umath_linalg

        lib = ctypes.CDLL(_umath_linalg.__file__)
    except (ImportError, OSError, AttributeError, TypeError):
        return "unknown"
    for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_", "openblas_get_corename"):
        fn = getattr(lib, name, None)
        if fn is not None:
            fn.restype = ctypes.c_char_p
            return f"numpy {np.__version__}, OpenBLAS {fn().decode()}"
    return "unknown"


def platform() -> dict[str, str]:
    """What decides the last bits here: the math functions' fingerprint and the LAPACK in use."""
    return {"math": math_fingerprint(), "lapack": lapack_id()}


def frame_digest(df: Any) -> str:
    """sha256 of a DataFrame's column names, dtypes and exact values (NaN-aware, order kept)."""
    h = hashlib.sha256()
    for col in df.columns:
        x = df[col].to_numpy()
        h.update(f"{col}:{x.dtype}\n".encode())
        if x.dtype == object:
            h.update("\x1f".join(map(str, x)).encode())
        else:
            h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


@functools.cache
def sweep_rows(backend: str = "numpy") -> dict[str, Any]:
    """Each supervisor's rows (sorted by trial) of the SWEEP-trial sweep, with ``backend``."""
    from formation.sweep import load_sweep_spec, run_sweep

    spec = load_sweep_spec(SWEEP["spec"])
    base = spec.base.with_options(duration=SWEEP["duration"], backend=backend)
    spec = replace(spec, base=base, trials=SWEEP["trials"], supervisors=SUPERVISORS)
    with tempfile.TemporaryDirectory() as tmp:
        df = run_sweep(spec, Path(tmp) / "sweep", executor="inprocess")
    return {sup: df[df["supervisor"] == sup].sort_values("trial").reset_index(drop=True) for sup in SUPERVISORS}


def degenerate_path() -> float:
    """The sweep's followers' summed path above which a trial is degenerate [m].

    Beyond it they averaged more than twice the reference's speed: cbf's QP
    drove them towards its box bound, and such trials are chaotic.
    """
    import formation as fm

    base = fm.load_sweep_spec(SWEEP["spec"]).base
    return 2.0 * abs(base.reference.velocity[0]) * SWEEP["duration"] * len(base.followers)


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def build() -> tuple[dict[str, Any], dict[str, Any], dict[str, np.ndarray]]:
    """The contents of digests.json, values.json and values.npz."""
    runs, values, arrays = {}, {}, {}
    for case in cases():
        rec = record(case)
        runs[case.key] = rec.digests
        values[case.key] = {"summary": rec.summary, "events": rec.events}
        if case.uses(LAPACK):
            arrays.update({f"run:{case.key}:{k}": v for k, v in rec.arrays.items()})
    rows = sweep_rows()
    for col in rows[SUPERVISORS[0]].columns:
        cols = [df[col].to_numpy() for df in rows.values()]
        cols = [x.astype(str) if x.dtype == object else x for x in cols]
        if all(np.array_equal(x, cols[0], equal_nan=x.dtype.kind == "f") for x in cols):
            arrays[f"sweep:*:{col}"] = cols[0]  # the draws: the same for every supervisor
        else:
            arrays.update({f"sweep:{sup}:{col}": x for sup, x in zip(rows, cols, strict=True)})
    digests = {
        "commit": _git("rev-parse", "HEAD"),
        "platform": platform(),
        "sweep_settings": SWEEP,
        "runs": runs,
        "sweep": {sup: frame_digest(df) for sup, df in rows.items()},
    }
    return digests, values, arrays


def _dump(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=1, sort_keys=True) + "\n"


def main() -> None:
    write = "--write" in sys.argv
    if write and _git("status", "--porcelain", "--", "src", str(Path(__file__).relative_to(ROOT))):
        sys.exit("make_golden: src/ or make_golden.py has uncommitted changes: commit them first, so that "
                 "digests.json names the commit that wrote it")
    digests, values, arrays = build()
    if not write:
        sys.stdout.write(_dump(digests))
        return
    (HERE / "digests.json").write_text(_dump(digests))
    lines = (f"{json.dumps(k)}: {json.dumps(v, sort_keys=True, separators=(',', ':'))}" for k, v in values.items())
    (HERE / "values.json").write_text('{"runs": {\n' + ",\n".join(lines) + "\n}}\n")  # a case a line
    np.savez_compressed(HERE / "values.npz", **arrays)


if __name__ == "__main__":
    main()
