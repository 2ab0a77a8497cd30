"""Results stay the same across refactors, on any CPU.

``tests/golden/`` holds what every case of ``make_golden.cases()`` (every
example under every supervisor; the safety filters, actuator limits and the
``unicycle-accel`` model on the paper's robots) and each supervisor's rows of
a 500-trial sweep gave on the machine that wrote them
(``python tests/golden/make_golden.py --write``; the commit and platform are
named in ``digests.json``). A change that is meant to change results
regenerates the files and says so.

What is compared, and why not always bit for bit
------------------------------------------------

Two platform libraries decide last bits:

* **LAPACK.** cbf solves its QPs with ``np.linalg.solve``; OpenBLAS picks
  its kernels by CPU (``Haswell`` here, ``SkylakeX`` on AVX-512 CPUs, ...)
  and they round differently: the writing machine's digests of cbf differed
  from the previous ones, written on another CPU. Forcing
  ``OPENBLAS_CORETYPE=Sandybridge`` on the writing machine moved cbf's
  poses by up to 2e-13 m and commands by 2e-12 over the 20 s cbf cases
  (4e-11 m and 5e-10 over wedge5's full 60 s: the QPs of a crowded scene
  condition worse as it goes on, so the cbf cases are kept short), and the
  sweep's cbf rows of 23 of 500 trials apart altogether: trials whose
  followers average more than twice the reference's speed (their QP drives
  them towards its 1000 m/s box bound), which are chaotic. No other
  supervisor calls BLAS or LAPACK (the safety filters' 2-variable QPs and
  everything else are elementwise).
* **The math functions.** Every run calls ``np.sin``, ``np.cos``,
  ``np.arctan2``; glibc picks an FMA or a non-FMA version by CPU. Forcing
  the non-FMA ones (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX``)
  left every written file of vr-only, baseline and proposed unchanged, moved
  the proposed sweep rows by 1e-13, and moved orca's paper run by 1.6 cm:
  orca's velocity obstacles amplify last bits (its sweep rows of 12 trials
  changed their event counts). numpy's own SIMD dispatch
  (``NPY_DISABLE_CPU_FEATURES=X86_V3``) changed nothing.

So ``digests.json`` records the writing platform: a fingerprint of those math
functions on fixed inputs and the LAPACK in use (``make_golden.platform``).

* Where both match, every digest is compared exactly (bit-identical files
  and rows; this is the case on the writing machine).
* Where the math matches but the LAPACK does not (another CPU family), the
  non-cbf digests are still compared exactly, and cbf's values within
  tolerances: poses and commands within ``ATOL = 1e-9`` (metres, radians,
  m/s, rad/s), modes exactly (the same case sequences), events exactly in
  time (to the step), robot, kind, case, leaders and other robot, their
  places and lengths within ``ATOL`` or ``RTOL = 1e-9``, summary numbers
  likewise and everything else exactly; the sweep's cbf rows likewise,
  except the degenerate trials, which must stay degenerate.
* Where the math does not match (another C library, a CPU without FMA),
  every case is compared by values within those tolerances, except orca's,
  which are skipped (chaotic in the last bits).

The numba engine must give numpy's results bit for bit on any machine
(``docs/performance.md``): its runs are compared with the golden digests
where they hold, else with numpy's run here. Skipped without numba.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import make_golden as golden

GOLDEN = Path(__file__).parent / "golden"
DIGESTS = json.loads((GOLDEN / "digests.json").read_text())
VALUES = json.loads((GOLDEN / "values.json").read_text())["runs"]
#: Poses and commands: within ATOL (m, rad, m/s, rad/s; absolute: a position's size depends on the origin).
#: Summary numbers, events' places and lengths, the sweep's floats: within ATOL or RTOL of their size.
RTOL = 1e-9
ATOL = 1e-9
CASES = golden.cases()


@pytest.fixture(scope="module")
def arrays():
    with np.load(GOLDEN / "values.npz") as f:
        return {k: f[k] for k in f.files}


@functools.cache
def _here() -> dict[str, str]:
    return golden.platform()


def _same_platform(part: str) -> bool:
    return _here()[part] == DIGESTS["platform"][part] != "unknown"


def exact_here(case: golden.Case) -> bool:
    """Whether ``case``'s digests hold on this platform (see the module docstring)."""
    return _same_platform("math") and (not case.uses(golden.LAPACK) or _same_platform("lapack"))


def _skip_chaotic(case: golden.Case) -> None:
    if case.uses(golden.CHAOTIC) and not _same_platform("math"):
        pytest.skip(f"{case.supervisor} amplifies last bits of sin/cos/atan2, which differ on this platform")


# -- comparing values ------------------------------------------------------------------------------------


def _close(got: Any, want: Any, where: str) -> None:
    """Numbers within RTOL/ATOL (None for NaN alike), everything else equal, recursively."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for k in want:
            _close(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want, strict=True)):
            _close(g, w, f"{where}[{k}]")
    elif isinstance(want, float) and not isinstance(got, bool) and isinstance(got, int | float):
        assert math.isclose(got, want, rel_tol=RTOL, abs_tol=ATOL), (where, got, want)
    else:
        assert got == want and type(got) is type(want), (where, got, want)


def check_events(got: list[dict], want: list[dict]) -> None:
    """The same events: time to the step, kind, robots, case and leaders exactly, places and lengths close."""
    assert len(got) == len(want)
    for k, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g["t"] == w["t"], (k, g, w)
        for field in ("x", "y", "l13d", "l23d"):
            _close(g[field], w[field], f"events[{k}].{field}")
        rest = set(w) - {"x", "y", "l13d", "l23d"}
        assert {f: g[f] for f in rest} == {f: w[f] for f in rest}, k


def check_values(rec: golden.Record, case: golden.Case, arrays: dict[str, np.ndarray]) -> None:
    want = VALUES[case.key]
    check_events(rec.events, want["events"])
    _close(rec.summary, want["summary"], "summary")
    if case.uses(golden.LAPACK):
        for name in ("q", "u"):
            np.testing.assert_allclose(rec.arrays[name], arrays[f"run:{case.key}:{name}"], rtol=0, atol=ATOL)
        np.testing.assert_array_equal(rec.arrays["mode"], arrays[f"run:{case.key}:mode"])


def check_rows(got, sup: str, arrays: dict[str, np.ndarray]) -> None:
    """A supervisor's sweep rows against values.npz: exact but for floats; cbf's degenerate trials apart."""
    ok = np.ones(len(got), dtype=bool)
    if sup in golden.LAPACK:  # the degenerate trials stay degenerate, the others are compared
        wild = arrays[f"sweep:{sup}:path_length"] > golden.degenerate_path()
        assert np.array_equal(got["path_length"].to_numpy() > golden.degenerate_path(), wild)
        ok = ~wild
    for col in got.columns:
        want = arrays.get(f"sweep:{sup}:{col}", arrays.get(f"sweep:*:{col}"))
        x = got[col].to_numpy()
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x[ok], want[ok], rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=col)
        else:
            np.testing.assert_array_equal(x[ok].astype(want.dtype), want[ok], err_msg=col)


# -- the tests ------------------------------------------------------------------------------------------


def test_every_case_has_its_golden_values(arrays):
    want = {c.key for c in CASES}
    assert set(DIGESTS["runs"]) == want and set(VALUES) == want
    assert DIGESTS["sweep_settings"] == golden.SWEEP and set(DIGESTS["sweep"]) == set(golden.SUPERVISORS)
    lapack = {c.key for c in CASES if c.uses(golden.LAPACK)}
    assert {k.split(":")[1] for k in arrays if k.startswith("run:")} == lapack
    # The cases meant to cover the safety filters do make them act.
    for wrapper in ("+filter", "+backup"):
        assert any(VALUES[c.key]["summary"]["interventions"] > 0 for c in CASES if wrapper in c.supervisor)


@pytest.mark.parametrize("case", CASES, ids=[c.key for c in CASES])
def test_run(case, arrays):
    _skip_chaotic(case)
    rec = golden.record(case)
    check_values(rec, case, arrays)
    if exact_here(case):
        assert rec.digests == DIGESTS["runs"][case.key]


def test_sweep_rows(arrays):
    rows = golden.sweep_rows()
    for sup, df in rows.items():
        case = golden.Case("sweep", sup)
        if case.uses(golden.CHAOTIC) and not _same_platform("math"):
            continue
        check_rows(df, sup, arrays)
        if exact_here(case):
            assert golden.frame_digest(df) == DIGESTS["sweep"][sup], sup


def _numba_cases() -> list[golden.Case]:
    """The cases the numba engine runs (the unicycle; no backup filter)."""
    from formation.engine.batch import unsupported

    out = []
    for case in CASES:
        sc = case.load()
        if unsupported(sc.to_plant(), sc.make_supervisor(case.supervisor)) is None:
            out.append(case)
    return out


NUMBA_CASES = _numba_cases()


@pytest.mark.parametrize("case", NUMBA_CASES, ids=[c.key for c in NUMBA_CASES])
def test_numba_run(case):
    pytest.importorskip("numba")
    got = golden.record(case, "numba").digests
    assert got == (DIGESTS["runs"][case.key] if exact_here(case) else golden.record(case).digests)


def test_numba_sweep_rows():
    pytest.importorskip("numba")
    rows = golden.sweep_rows("numba")
    for sup, df in rows.items():
        exact = exact_here(golden.Case("sweep", sup))
        want = DIGESTS["sweep"][sup] if exact else golden.frame_digest(golden.sweep_rows()[sup])
        assert golden.frame_digest(df) == want, sup
