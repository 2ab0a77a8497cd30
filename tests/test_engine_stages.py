"""Every kernel stage against its numpy twin: one table, one randomized equality test, one completeness test.

:data:`STAGES` maps each public function of the kernel modules (``engine/_*.py`` of
:data:`formation.engine.cache.KERNEL_SOURCES`) to either

* a :class:`Twin`: the numpy function it mirrors, called on a batch of random rows;
  the kernel is called row by row from Python and every output must be the
  same to the last bit (NaN where NaN, the sign of a zero included); or
* a :class:`Through`: a stage that works on a scenario's scratch arrays (a pass
  over pairs, a QP, a supervisor's step), whose numpy twin is a whole
  supervisor or wrapper; the named tests compare the whole outputs of both
  engines (tally, states, commands, events) bit for bit, and this file checks
  that they exist.

A key is ``module.function``, or the function's name alone where no other kernel
module has a public function of that name (a supervisor's step: moving it to a
module of its own leaves its entry as it is). :func:`test_every_kernel_stage_has_an_entry`
fails when a kernel has no entry (or an entry names no kernel). Bit-identity is a property of one machine: both
halves run here, with the same libm and numpy.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation import arcs, kinematics
from formation.control import ll
from formation.engine.cache import KERNEL_SOURCES
from formation.safety import discs
from formation.supervisor import baseline, proposed, switching

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "formation"
TESTS = Path(__file__).resolve().parent
Columns = tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Twin:
    """``numpy(*columns)`` (a tuple of output columns (n,)) against the kernel row by row.

    ``draw(rng, n)`` gives the input columns (n,) each; ``args(row)`` the kernel's
    arguments from one row of them (default: the row itself).
    """

    numpy: Callable[..., Columns]
    draw: Callable[[np.random.Generator, int], Columns]
    args: Callable[[tuple[float, ...]], tuple[object, ...]] | None = None


@dataclass(frozen=True)
class Through:
    """A stage compared through whole runs: ``tests`` are ``file.py::test_name`` of those comparisons."""

    tests: tuple[str, ...]


# -- random inputs ------------------------------------------------------------------------------------


def values(rng: np.random.Generator, n: int, *, lo: float = -8, hi: float = 3, nan: bool = False) -> np.ndarray:
    """Floats of either sign over ``10**lo .. 10**hi``, with exact zeros, ``-0.0`` and (``nan``) NaNs among them."""
    x = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(lo, hi, n)
    pick = rng.uniform(size=n)
    x[pick < 0.04] = 0.0
    x[(pick >= 0.04) & (pick < 0.06)] = -0.0
    if nan:
        x[(pick >= 0.06) & (pick < 0.09)] = np.nan
    return x


def positive(rng: np.random.Generator, n: int, lo: float = -3, hi: float = 2) -> np.ndarray:
    return 10.0 ** rng.uniform(lo, hi, n)


def near(rng: np.random.Generator, base: np.ndarray, scale: float) -> np.ndarray:
    """``base`` moved by up to ``scale``, sometimes by nothing (coinciding points)."""
    moved = base + rng.normal(0.0, scale, base.shape)
    return np.where(rng.uniform(size=base.shape) < 0.05, base, moved)


def cols(*arrays: np.ndarray) -> Columns:
    return tuple(np.asarray(a, dtype=float) for a in arrays)


def xy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a, b], axis=-1)


def split(*arrays: np.ndarray) -> Columns:
    """Output columns of (n,) and (n, k) arrays, each (n, k) as k columns."""
    out: list[np.ndarray] = []
    for a in arrays:
        a = np.asarray(a, dtype=float)
        out.extend([a] if a.ndim == 1 else [a[:, k] for k in range(a.shape[1])])
    return tuple(out)


# -- the numpy twins on columns ------------------------------------------------------------------------


def _step(x, y, th, v, w, dt):
    return split(kinematics.step(np.stack([x, y, th], -1), xy(v, w), dt))


def _endpoint(x, y, th, v, w, vmax, wmax, dt):
    return _step(x, y, th, np.clip(v, -vmax, vmax), np.clip(w, -wmax, wmax), dt)


def _arc_to_point(qx, qy, th, px, py, dt):
    return split(discs.arc_to_point(np.stack([qx, qy, th], -1), xy(px, py), float(dt[0])))


def _crossing(c1x, c1y, r1, c2x, c2y, r2, sign):
    p, q, _ = discs.circle_crossings(xy(c1x, c1y), r1, xy(c2x, c2y), r2)
    return split(np.where((sign > 0)[:, None], p, q))


def _accessible(pax, pay, pbx, pby, ox, oy, tx, ty, R, m):
    return split(baseline.accessible_point(xy(pax, pay), xy(pbx, pby), xy(ox, oy), xy(tx, ty), R, float(m[0])))


def _unit_towards(px, py, lx, ly, e0, e1, min_length):
    length, n = ll._unit_towards(xy(px, py), xy(lx, ly), xy(e0, e1), float(min_length[0]))
    return split(length, n)


def _position(x, y, th, v, w, t):
    return split(*arcs._position(np.stack([x, y, th, v, w]), 0, t))  # arcs._constants' rows x, y, th, v, w


# -- the kernels' arguments from rows --------------------------------------------------------------------


def _draw_step(rng, n):
    return cols(values(rng, n, hi=2), values(rng, n, hi=2), rng.uniform(-10, 10, n), values(rng, n, hi=3),
                values(rng, n, lo=-14, hi=2), np.full(n, [0.01, 0.05, 0.1][rng.integers(3)]))


def _draw_points(k: int, scale: float = 10.0):
    def draw(rng, n):
        return cols(*(rng.normal(0.0, scale, n) for _ in range(k)))

    return draw


def _draw_pair_vector(rng, n):
    d = values(rng, n, lo=-14, hi=2)
    return cols(d, np.where(rng.uniform(size=n) < 0.3, 0.0, values(rng, n, lo=-14, hi=2)))


def _draw_rear(rng, n):
    pj = rng.normal(0, 10, (2, n))
    pi = near(rng, pj, 3.0)
    return cols(pi[0], pi[1], pj[0], pj[1], positive(rng, n, -1, 1.5), rng.choice([-1.0, 1.0], n))


def _draw_feasible(rng, n):
    return cols(positive(rng, n, -3, 2), positive(rng, n, -1, 1.5), positive(rng, n, -1, 1.5),
                np.full(n, [0.0, 1e-3, 0.1][rng.integers(3)]))


def _draw_unit_towards(rng, n):
    leader = rng.normal(0, 10, (2, n))
    p = near(rng, leader, 2.0)
    th = rng.uniform(-np.pi, np.pi, n)
    floor = np.full(n, [1e-9, 1e-3, 0.5][rng.integers(3)])
    return cols(p[0], p[1], leader[0], leader[1], np.cos(th), np.sin(th), floor)


def _draw_accessible(rng, n):
    pa = rng.normal(0, 10, (2, n))
    pb = pa + rng.normal(0, 3, (2, n))
    own = rng.normal(0, 10, (2, n))
    target = near(rng, pa, 4.0)
    return cols(pa[0], pa[1], pb[0], pb[1], own[0], own[1], target[0], target[1], positive(rng, n, -1, 1),
                np.full(n, [0.0, 0.2, 1.0][rng.integers(3)]))


def _draw_crossing(rng, n):
    c1 = rng.normal(0, 5, (2, n))
    c2 = near(rng, c1, 3.0)
    return cols(c1[0], c1[1], positive(rng, n, -1, 1), c2[0], c2[1], positive(rng, n, -1, 1),
                rng.choice([-1.0, 1.0], n))


def _draw_angles(rng, n):
    """Angles of any size, with exact multiples of pi (and pi's neighbours) among them."""
    a = values(rng, n, lo=-9, hi=5, nan=True)
    pick = rng.uniform(size=n)
    k = rng.integers(-7, 8, n).astype(float)
    a[pick > 0.8] = (k * np.pi)[pick > 0.8]
    side = (pick > 0.7) & (pick <= 0.8)
    a[side] = np.nextafter(k * np.pi, rng.choice([-np.inf, np.inf], n))[side]
    return cols(a)


def _draw_arc_to_point(rng, n):
    q = rng.normal(0, 10, (2, n))
    p = near(rng, q, 1.0)
    return cols(q[0], q[1], rng.uniform(-10, 10, n), p[0], p[1], np.full(n, [0.01, 0.05, 0.1][rng.integers(3)]))


def _draw_clip(rng, n):
    lo = values(rng, n, hi=2)
    return cols(values(rng, n, hi=3, nan=True), lo, lo + positive(rng, n, -3, 2) * (rng.uniform(size=n) > 0.05))


def _draw_endpoint(rng, n):
    x, y, th, v, w, dt = _draw_step(rng, n)
    return cols(x, y, th, v, w, positive(rng, n, -1, 2), positive(rng, n, -1, 1), dt)


def _draw_position(rng, n):
    x, y, th, v, w, dt = _draw_step(rng, n)
    return cols(x, y, th, v, w, dt * rng.uniform(0, 1, n))


def _draw_cubic(rng, n):
    sl = rng.uniform(-1, 1, n)
    return cols(values(rng, n, hi=2), values(rng, n, hi=2), values(rng, n, hi=2), values(rng, n, lo=-14, hi=2),
                sl, sl + positive(rng, n, -6, 0))


def _draw_pair_motion(rng, n):
    """A pair's relative position, velocity, acceleration, ``r0 >= |r|`` and the bounds of the arcs' laws."""
    d = [values(rng, n, lo=-6, hi=2) for _ in range(6)]
    r0 = np.hypot(d[0], d[1]) * (1.0 + rng.uniform(0.0, 0.1, n))
    w, curv, jerk, speed = (positive(rng, n, -3, 2) for _ in range(4))
    dt = np.full(n, [0.01, 0.05, 0.1][rng.integers(3)])
    return cols(*d, r0, w, speed, curv, jerk, dt, positive(rng, n, 0, 3))


def _taylor(dx, dy, dvx, dvy, dax, day, r0, w, speed, curv, jerk, dt, scale):
    return split(arcs.taylor_bound(dx, dy, dvx, dvy, dax, day, r0, w, curv, jerk, float(dt[0])))


def _monotone(dx, dy, dvx, dvy, dax, day, r0, w, speed, curv, jerk, dt, scale):
    return split(arcs.monotone(dx, dy, dvx, dvy, dax, day, r0, w, speed, curv, jerk, float(dt[0]), scale))


def _draw_infinite(rng, n):
    return cols(np.where(rng.uniform(size=n) < 0.1, rng.choice([-np.inf, np.inf], n), values(rng, n, nan=True)))


def _draw_two(nan: bool):
    def draw(rng, n):
        return cols(values(rng, n, nan=nan), values(rng, n, nan=nan))

    return draw


STAGES: dict[str, Twin | Through] = {
    # one robot, floats in and out (engine/_scalar.py and the filter's, discs' and arcs' scalars)
    "_scalar.side_of_line": Twin(
        lambda ax, ay, bx, by, px, py: split(kinematics.side_of_line(xy(ax, ay), xy(bx, by), xy(px, py))),
        _draw_points(6)),
    "_scalar.minimum": Twin(lambda a, b: split(np.minimum(a, b)), _draw_two(nan=True)),
    "_scalar.maximum": Twin(lambda a, b: split(np.maximum(a, b)), _draw_two(nan=True)),
    "_scalar.sinc": Twin(lambda a: split(kinematics._sinc(a)), lambda rng, n: cols(values(rng, n, lo=-9, hi=1))),
    "_scalar.arc_step": Twin(_step, _draw_step),
    "_scalar.clip": Twin(lambda x, lo, hi: split(np.clip(x, lo, hi)), _draw_clip),
    "_scalar.unit_or_x": Twin(lambda dx, dy: split(proposed._unit(xy(dx, dy))), _draw_pair_vector),
    "_scalar.rear_point": Twin(
        lambda pix, piy, pjx, pjy, r, side: split(proposed.rear_point(xy(pix, piy), xy(pjx, pjy), r, side)),
        _draw_rear),
    "_scalar.feasible_length": Twin(
        lambda s, l1, l2, m: split(switching.feasible_lengths(s, l1, l2, float(m[0]))), _draw_feasible),
    "_scalar.unit_towards": Twin(_unit_towards, _draw_unit_towards),
    "_scalar.accessible_point": Twin(_accessible, _draw_accessible),
    "_discs.crossing": Twin(_crossing, _draw_crossing),
    "_backup.wrap_angle": Twin(lambda a: split(kinematics.wrap_angle(a)), _draw_angles),
    "_filter.arctan2": Twin(lambda y, x: split(np.arctan2(y, x)), _draw_two(nan=True)),
    "_filter.endpoint": Twin(_endpoint, _draw_endpoint),
    "_filter.arc_to_point": Twin(_arc_to_point, _draw_arc_to_point),
    "_orca.nan_to_num": Twin(lambda t: split(np.nan_to_num(t)), _draw_infinite),
    "_cbf.npclip": Twin(lambda x, lo, hi: split(np.clip(x, lo[0], hi[0])),
                        lambda rng, n: cols(values(rng, n, nan=True), np.full(n, -1.0), np.full(n, 2.0))),
    "_arcs.position": Twin(_position, _draw_position),
    "_arcs.poly": Twin(lambda f0, c1, c2, c3, s: split(arcs._poly(f0, c1, c2, c3, s)),
                       lambda rng, n: cols(*(values(rng, n, hi=2) for _ in range(4)), rng.uniform(-1, 1, n))),
    "_arcs.cubic_min": Twin(lambda *a: split(*arcs._cubic_min(*a)), _draw_cubic),
    "_arcs.norm": Twin(lambda x, y: split(arcs._norm(x, y)), _draw_two(nan=False)),
    "_arcs.pick": Twin(lambda x, b: split(arcs._pick(x, b)), _draw_two(nan=True)),
    # a pair's bounds of the arcs' pass (engine/_pairs.py)
    "_pairs.taylor_bound": Twin(
        _taylor, _draw_pair_motion,
        lambda r: ((r[0], r[1]), (r[2], r[3]), (r[4], r[5]), r[6], r[7], r[9], r[10], r[11])),
    "_pairs.monotone": Twin(
        _monotone, _draw_pair_motion,
        lambda r: ((r[0], r[1]), (r[2], r[3]), (r[4], r[5]), r[6], r[7], r[8], r[9], r[10], r[11], r[12])),
}


#: Stages on a scenario's scratch arrays, compared through whole runs of both engines (tally, states, commands,
#: events bit for bit) or through their own batched comparison.
WHOLE_RUN = ("test_engine.py::test_paper_run", "test_engine.py::test_random_starts_hypothesis",
             "test_engine.py::test_random_starts_saved_every")
FILTERED = ("test_engine_filter.py::test_random_starts", "test_engine_filter.py::test_random_starts_hypothesis",
            "test_engine_filter.py::test_rescues_along_the_step",
            "test_engine_filter.py::test_the_engine_tries_the_rescues_numpy_tries",
            "test_engine_filter.py::test_best_effort_when_no_candidate_keeps_every_floor")
CBF = ("test_engine_cbf.py::test_random_starts", "test_engine_cbf.py::test_variants",
       "test_engine_cbf.py::test_actuator_limits")
ORCA = ("test_engine_orca.py::test_random_starts", "test_engine_orca.py::test_variants_five_robots",
        "test_engine_orca.py::test_actuator_limits")
ARCS = ("test_arcs.py::test_numba_mirror_on_random_batches", "test_arcs.py::test_numba_mirror_bit_for_bit")
TALLY = ("test_engine_scale.py::test_lazy_tally_is_tally_observe", *WHOLE_RUN)
BACKED = ("test_engine_backup.py::test_the_built_in_scenarios",
          "test_engine_backup.py::test_random_starts_under_limits", "test_engine_backup.py::test_parameters",
          "test_engine_backup.py::test_lowered_and_infeasible_starts")

_THROUGH: dict[tuple[str, ...], tuple[str, ...]] = {
    WHOLE_RUN: ("_scalar.opening_speed", "_scalar.leader", "_scalar.ll_control", "_scalar.wins",
                "conflicts", "keep_state", "proposed_step", "baseline_step", "_loop.run_scenario", "_loop.run_batch",
                "_loop.run_batch_serial",
                "_memory.keep_alive", "_tuples.at", "_tuples.fresh", "_tuples.copy_at", "_tuples.nest"),
    TALLY: ("_scalar.beyond", "_scalar.keep_nearest", "_pairs.distance", "_pairs.start_pairs",
            "_pairs.observe_pairs", "_pairs.settle_pairs", "_pairs.start_arcs", "_pairs.arc_pairs",
            "_pairs.settle_arcs"),
    FILTERED: ("_scalar.out_of_reach", "_along.pair_clears", "_along.floor_of", "_along.clears", "_along.far_off",
               "_along.below_required", "_along.still_clears", "_along.below_floor", "_along.clears_below",
               "_filter.misses", "_filter.misses_below", "_filter.discs", "_filter.smooth_candidate",
               "_far.far_apart", "_filter.misses_near", "_filter.filter_step"),
    ("test_engine_scale.py::test_nearest_outside_is_numpy", *FILTERED): ("_discs.nearest_outside",),
    ("test_engine_scale.py::test_qp_is_numpy_solve_qp2", *FILTERED): ("_qp.solve_qp2",),
    CBF: ("_cbf.sumprod", "_cbf.argmax_np", "_cbf.argmin_np", "_cbf.cubes", "_cbf.nnqp", "_cbf.active_set",
          "_cbf.box_qp", "_cbf.joint_rows", "_cbf.joint", "_cbf.ordered", "_cbf.scratch", "_cbf.cbf_step",
          "_lapack.numpy_dgesv"),
    ORCA: ("_orca.orca_line", "_orca.lp1", "_orca.lp2", "_orca.lp3", "_orca.solve_follower", "_orca.orca_step"),
    BACKED: ("_backup.backup_step",),
    ARCS: ("_arcs.scratch", "_arcs.distance", "_arcs.evaluate", "_arcs.constants", "_arcs.arc_min",
           "_arcs.arc_min_batch"),
}
STAGES.update({stage: Through(tests) for tests, stages in _THROUGH.items() for stage in stages})


# -- the equality test of the twins ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def kernels():
    """The kernel modules, imported with the engine's numba cache (as :func:`formation.engine.kernels`)."""
    pytest.importorskip("numba")
    from formation.engine._loads import checked_loads
    from formation.engine.cache import numba_cache_dir

    with numba_cache_dir() as folder, checked_loads(folder):
        return {m: importlib.import_module(f"formation.engine.{m}") for m in kernel_modules()}


def kernel_modules() -> list[str]:
    return [Path(rel).stem for rel in KERNEL_SOURCES if rel.startswith("engine/")]


def same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))


TWINS = sorted(k for k, v in STAGES.items() if isinstance(v, Twin))


@pytest.mark.parametrize("stage", TWINS)
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 48))
def test_a_stage_equals_its_numpy_twin(kernels, stage, seed, n):
    twin = STAGES[stage]
    assert isinstance(twin, Twin)
    module, name = qualified(stage).split(".")
    kernel = getattr(kernels[module], name)
    inputs = twin.draw(np.random.default_rng(seed), n)
    with np.errstate(all="ignore"):
        want = twin.numpy(*inputs)
    rows = [tuple(float(c[r]) for c in inputs) for r in range(n)]
    got_rows = [kernel(*(twin.args(row) if twin.args else row)) for row in rows]
    got = split(np.array([g if isinstance(g, tuple) else (g,) for g in got_rows], dtype=float))
    assert len(got) == len(want), (len(got), len(want))
    for k, (w, g) in enumerate(zip(want, got, strict=True)):
        ok = same_bits(np.asarray(w, dtype=float), g)
        bad = np.flatnonzero(~ok)
        assert ok.all(), (stage, f"output {k}", [rows[r] for r in bad[:3]], w[bad[:3]], g[bad[:3]])


# -- completeness ----------------------------------------------------------------------------------------


def public_stages() -> set[str]:
    """``module.function`` of every public top-level function of the kernel modules."""
    found = set()
    for m in kernel_modules():
        tree = ast.parse((PACKAGE / "engine" / f"{m}.py").read_text())
        found |= {f"{m}.{n.name}" for n in tree.body if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")}
    return found


def qualified(key: str) -> str:
    """``module.function`` of a :data:`STAGES` key (a bare name must name exactly one public kernel function)."""
    if "." in key:
        return key
    where = [s for s in public_stages() if s.split(".")[1] == key]
    assert len(where) == 1, f"STAGES key {key!r}: {len(where)} kernel functions of that name ({where})"
    return where[0]


def test_every_kernel_stage_has_an_entry():
    stages = public_stages()
    covered = {qualified(k) for k in STAGES}
    assert sorted(stages - covered) == [], "a kernel without an entry in STAGES"
    assert sorted(covered - stages) == [], "an entry of STAGES that names no kernel"
    assert len(covered) == len(STAGES), "two entries of STAGES for one kernel"


def test_the_whole_run_comparisons_exist():
    """Each :class:`Through` names tests that are there (a renamed test would leave a stage uncompared)."""
    defined: dict[str, set[str]] = {}
    for entry in STAGES.values():
        if isinstance(entry, Through):
            assert entry.tests
            for test in entry.tests:
                file, name = test.split("::")
                if file not in defined:
                    tree = ast.parse((TESTS / file).read_text())
                    defined[file] = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
                assert name in defined[file], test
