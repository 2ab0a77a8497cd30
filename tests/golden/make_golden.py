"""Digests of every output the architecture must keep bit-identical.

Run from the repository root with the package installed::

    python tests/golden/make_golden.py            # print the digests as JSON
    python tests/golden/make_golden.py --write    # (re)write tests/golden/digests.json

``tests/test_golden.py`` computes the same digests with the code under test
and compares them with ``digests.json``, which was written by the commit
named in it. Regenerate the file only when a change is meant to change
results (and say so in the commit message).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("paper", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "examples" / "scenarios").glob("*.toml")))
SUPERVISORS = ("vr-only", "baseline", "proposed", "cbf", "orca")
#: The sweep whose rows are compared: paper-varied's draws (starts, headings, offsets, gains), 500 trials.
SWEEP = {"spec": "examples/sweeps/paper-varied.toml", "trials": 500, "duration": 20.0}
RUN_FILES = ("trajectory.csv", "events.csv", "summary.json", "scenario.toml")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def run_digests(scenario: str, supervisor: str, duration: float | None = None) -> dict[str, str]:
    """sha256 of each file of ``formation run`` (no figures) for one scenario and supervisor."""
    import formation as fm
    from formation.io import write_run

    sc = fm.load_scenario(str(ROOT / scenario) if scenario.endswith(".toml") else scenario)
    res = fm.simulate(sc, supervisor, duration=duration)
    with tempfile.TemporaryDirectory() as tmp:
        out = write_run(res, Path(tmp) / "run", figures=False)
        return {f: _sha((out / f).read_bytes()) for f in RUN_FILES}


def frame_digest(df) -> str:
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


def sweep_digests() -> dict[str, str]:
    """sha256 of the rows of each supervisor in a 500-trial sweep."""
    from dataclasses import replace

    from formation.sweep import load_sweep_spec, run_sweep

    spec = load_sweep_spec(ROOT / SWEEP["spec"])
    spec = replace(
        spec, base=spec.base.with_options(duration=SWEEP["duration"]), trials=SWEEP["trials"], supervisors=SUPERVISORS
    )
    with tempfile.TemporaryDirectory() as tmp:
        df = run_sweep(spec, Path(tmp) / "sweep", executor="inprocess")
    out = {}
    for sup in SUPERVISORS:
        rows = df[df["supervisor"] == sup].sort_values("trial").reset_index(drop=True)
        out[sup] = frame_digest(rows)
    return out


def all_digests() -> dict[str, object]:
    runs = {f"{sc}|{sup}": run_digests(sc, sup) for sc in SCENARIOS for sup in SUPERVISORS}
    return {"runs": runs, "sweep": sweep_digests()}


def main() -> None:
    digests = all_digests()
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    doc = {"commit": commit, "sweep_settings": SWEEP, **digests}
    text = json.dumps(doc, indent=1, sort_keys=True) + "\n"
    if "--write" in sys.argv:
        (Path(__file__).parent / "digests.json").write_text(text)
    else:
        sys.stdout.write(text)


if __name__ == "__main__":
    main()
