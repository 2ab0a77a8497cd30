"""Throughput of the batched engine: robot-steps per wall second, numpy and numba side by side, and RVO2.

    python benchmarks/throughput.py [--supervisors proposed+filter ...] [--robots 3 10 50 100]
                                    [--batches 1 100 10000] [--steps S] [--quick] [--repeat R]
                                    [--workers W] [--backend numpy numba] [--against OLD_SRC]
                                    [--pyrvo | --no-pyrvo] [--pyrvo-robots N] [--pyrvo-steps S]

For each supervisor, number of robots ``N`` (``--robots``) and batch size
``B`` this times ``formation.sim.simulate_batch(plant, supervisor,
backend=...)`` (``record=False``) on ``B`` random starts
(:func:`formation.sampling.random_starts` with ``--seed``, library default
gains, ``dt = 0.01``) over a fixed number of steps, under every engine of
``--backend`` (default: numpy and numba) in the same run, and prints
``robot-steps/s = B * N * steps / wall`` (best of ``--repeat``) of each and
the ratio of the last engine to the first (numba/numpy). A supervisor the
numba engine does not run shows ``-``. The kernels are loaded (or compiled)
before the timing. Supervisor names may be wrapped: ``proposed+filter``.

The formations (:func:`formation_scenario`): N = 3 is the paper scenario,
N = 5 the built-in scenario ``wedge5``, N = 10
``ten`` (a wedge with a tail), each with its
sweep's start annulus; any other N is a lattice of ``N - 1`` places 12 m
apart behind the paper's reference, followers started in an annulus wide
enough for :func:`~formation.sampling.random_starts` to find starts without
overlap. By default N = 3 runs at B = 1, 100 and 10,000, N = 10 at B = 1 and
100, N = 50 and 100 at B = 1; ``--batches`` gives every N the same batches.
The default number of steps depends on ``B`` and ``N`` (:func:`default_steps`,
a few seconds per cell); ``--steps`` fixes it for every cell, ``--quick``
divides the defaults by 10.

``cores``: ``1`` is one process with numba on one thread
(``numba.set_num_threads(1)``); for the largest batch of each ``N`` (if
``B >= 2``) two more rows: ``2 thr`` one process, numba's ``prange`` over the
batch on all of numba's threads (numpy is single-threaded: ``-``), and
``2 proc`` the batch split in ``--workers`` parts simulated concurrently in
worker processes (:class:`ProcessPoolExecutor`; each runs its part in its
own thread, as the sweep workers do), wall time of all.

``--pyrvo`` (on by default; needs ``pyrvo``) then times, at ``N =
--pyrvo-robots`` (100) on one scenario (the start of that N's B = 1 cell),
``proposed+filter`` (numba if it runs, else numpy) against RVO2's own
simulator (:func:`pyrvo_run`: a ``pyrvo.RVOSimulator`` with one agent per
robot, its kd-tree, preferred velocities set from Python at every step) over
the same steps, and prints agent-steps/s of both and the ratio.

``--against OLD_SRC`` compares two versions of the library in one run (one
``--backend``): every cell is run in a fresh subprocess, once with
``PYTHONPATH=OLD_SRC`` (e.g. a ``git archive`` of an older commit's ``src``)
and once with this checkout's ``src``, alternating which goes first, and the
ratio new/old is printed. CPU time is shared on most machines, so quote
ratios measured in one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from formation import Plant, Scenario

SUPERVISORS = ("vr-only", "baseline", "proposed", "proposed+filter", "cbf", "orca")
ROBOTS = (3, 10, 50, 100)
#: Batch sizes of each N when ``--batches`` is not given (other N: one scenario).
BATCHES = {3: (1, 100, 10_000), 10: (1, 100), 50: (1,), 100: (1,)}
#: Steps of the default cells (numpy ``proposed+filter`` took about 0.2, 0.9, 30, 1.5, 20, 15 and 100 ms
#: a step, loaded machine).
STEPS = {(3, 1): 3000, (3, 100): 3000, (3, 10_000): 200, (10, 1): 3000, (10, 100): 300, (50, 1): 300, (100, 1): 100}
#: The supervisors of the default list that run at N > 3 too: the ones the numba engine runs (``cbf`` took
#: 0.2 s a step at N = 10 and B = 100 with numpy, a minute at N = 50).
MANY = ("vr-only", "baseline", "proposed", "proposed+filter")
DT = 0.01
ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
#: The named formations: scenario (built-in name or file) and the start annulus of its sweep.
NAMED = {
    3: ("paper", (10.0, 40.0)),
    5: ("wedge5", (10.0, 50.0)),
    10: ("ten", (10.0, 60.0)),
}
#: Distance between neighbouring places of the lattice formations [m] (> 2(D + d) = 8 m).
SPACING = 12.0
#: The supervisor compared with RVO2.
PYRVO_SUPERVISOR = "proposed+filter"


def default_steps(B: int, N: int = 3, quick: bool = False) -> int:
    """Steps per cell: a few seconds of the slower engine (numpy ``proposed+filter``); a tenth with ``quick``.

    :data:`STEPS` for the default cells (3000 at B = 1 and N <= 10, 200 at
    B = 10,000, 100 at N = 100); other cells about the same work per cell,
    at most 3000.
    """
    if (N, B) in STEPS:
        steps = STEPS[N, B]
    else:
        steps = max(20, min(3000, round(2_000_000 / B if N <= 3 else 3_000_000 / (B * N * N))))
    return max(10, steps // 10) if quick else steps


def formation_scenario(N: int) -> tuple[Scenario, tuple[float, float]]:
    """The scenario of ``N`` robots and the start annulus [m] of its random starts (module docstring).

    The lattice: rows of ``ceil(sqrt(N - 1))`` places :data:`SPACING` apart,
    the first row one spacing behind the reference, centred on its path
    (``offset = (r, l)``, :func:`formation.kinematics.vrr_point`); the
    annulus reaches past the farthest place and is wide enough that a draw of
    ``N`` robots has about three pairs closer than ``2D`` (which
    :func:`~formation.sampling.random_starts` draws again).
    """
    import formation as fm

    if N < 2:
        raise ValueError(f"expected at least 2 robots, got {N}")
    if N in NAMED:
        spec, radius = NAMED[N]
        return fm.load_scenario(spec), radius
    paper = fm.load_scenario("paper")
    side = math.ceil(math.sqrt(N - 1))
    x0, y0 = paper.reference.pose[:2]
    followers = []
    for k in range(N - 1):
        row, col = divmod(k, side)
        offset = (SPACING * (col - side // 2), SPACING * (row + 1))
        followers.append(fm.FollowerSpec(f"F{k + 1}", (x0 - SPACING * (k + 1), y0, 0.0), offset))
    sc = dataclasses.replace(paper, name=f"lattice{N}", followers=tuple(followers))
    reach = max(math.hypot(*f.offset) for f in followers)
    return sc, (10.0, max(reach + 10.0, 2.0 * sc.robot.D * math.sqrt(N * (N - 1) / 6.0)))


def make_plant(B: int, steps: int, seed: int, N: int = 3) -> Plant:
    """``B`` random starts of the ``N``-robot formation, ``steps`` steps of ``DT``."""
    import formation as fm
    from formation.sampling import random_starts

    sc, radius = formation_scenario(N)
    base = dataclasses.replace(sc, gains=fm.Gains()).with_options(dt=DT, duration=steps * DT)
    plant = random_starts(base, B, np.random.default_rng(seed), radius=radius)
    assert plant.steps == steps and plant.N == N, (plant.steps, steps, plant.N, N)
    return plant


def timed_run(plant: Plant, supervisor: str, backend: str = "numpy") -> float:
    """Wall time [s] of one ``simulate_batch`` call (``record=False``)."""
    from formation.sim import simulate_batch

    t0 = time.perf_counter()
    simulate_batch(plant, supervisor, backend=backend)
    return time.perf_counter() - t0


def _warm(supervisor: str, backend: str = "numpy") -> float:
    """Import the library and run a few steps (a worker's first task; loads the numba kernels, both of them)."""
    return sum(timed_run(make_plant(B, 5, 0), supervisor, backend) for B in (1, 4))


def runs_on(supervisor: str, backend: str, N: int = 3) -> bool:
    """Whether ``backend`` runs ``supervisor`` on the benchmark's plants of ``N`` robots."""
    from formation.sim import BackendError, resolve_backend

    try:
        resolve_backend(backend, make_plant(1, 1, 0, N), supervisor)
    except BackendError:
        return False
    return True


def numba_threads() -> int:
    """numba's thread count (its ``prange``), 1 if numba is not installed."""
    try:
        import numba
    except ImportError:
        return 1
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set at import


def _set_threads(n: int) -> None:
    import numba

    numba.set_num_threads(n)


def measure(
    supervisor: str, B: int, steps: int, seed: int, repeat: int, workers: int = 1, backend: str = "numpy",
    N: int = 3, threads: int | None = 1,
) -> dict:
    """Best wall time of ``repeat`` runs of one cell.

    ``workers > 1`` splits the batch over processes; ``threads`` is numba's
    thread count in this process (``None``: all), ignored by numpy.
    """
    plant = make_plant(B, steps, seed, N)
    _warm(supervisor, backend)
    best = float("inf")
    if workers == 1:
        if backend == "numba":
            _set_threads(threads or numba_threads())
        try:
            for _ in range(repeat):
                best = min(best, timed_run(plant, supervisor, backend))
        finally:
            if backend == "numba":
                _set_threads(numba_threads())
    else:
        edges = np.linspace(0, B, workers + 1).round().astype(int)
        parts = [plant.take(slice(int(a), int(b))) for a, b in itertools.pairwise(edges)]
        with ProcessPoolExecutor(max_workers=workers) as pool:
            list(pool.map(_warm, [supervisor] * workers, [backend] * workers))
            for _ in range(repeat):
                t0 = time.perf_counter()
                list(pool.map(timed_run, parts, [supervisor] * workers, [backend] * workers))
                best = min(best, time.perf_counter() - t0)
    return {
        "supervisor": supervisor, "backend": backend, "B": B, "N": N, "steps": steps, "workers": workers,
        "threads": threads, "wall": best, "rate": B * N * steps / best, "us_per_step": 1e6 * best / steps,
    }


class Cell(NamedTuple):
    """One row of the table: ``workers`` processes; ``threads`` numba threads in one (``None``: all)."""

    supervisor: str
    N: int
    B: int
    steps: int
    workers: int
    threads: int | None

    @property
    def cores(self) -> str:
        if self.workers > 1:
            return f"{self.workers} proc"
        return "1" if self.threads == 1 else f"{numba_threads()} thr"


def measure_in(src: Path, c: Cell, backend: str, seed: int, repeat: int) -> dict:
    """:func:`measure` of cell ``c`` in a fresh interpreter importing ``formation`` from ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [
        sys.executable, __file__, "--one", c.supervisor, str(c.N), str(c.B), str(c.steps), str(c.workers), backend,
        "--seed", str(seed), "--repeat", str(repeat),
    ]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def cells(args: argparse.Namespace) -> list[Cell]:
    """Every cell: by supervisor, then N, then B; the multi-core rows after each N's largest batch.

    Without ``--supervisors``, the supervisors outside :data:`MANY` run at N <= 3 only.
    """
    out = []
    for sup in args.supervisors or SUPERVISORS:
        for N in args.robots:
            if args.supervisors is None and N > 3 and sup not in MANY:
                continue
            batches = args.batches or BATCHES.get(N, (1,))
            for B in batches:
                steps = args.steps or default_steps(B, N, args.quick)
                out.append(Cell(sup, N, B, steps, 1, 1))
                if B != max(batches) or B < 2:
                    continue
                if "numba" in args.backend and numba_threads() > 1 and args.against is None:
                    out.append(Cell(sup, N, B, steps, 1, None))
                if args.workers > 1:
                    out.append(Cell(sup, N, B, steps, args.workers, 1))
    return out


def _rate(x: float | None, width: int) -> str:
    return f"{'-':>{width}s}" if x is None else f"{x:{width}.3g}"


HEAD = f"{'supervisor':16s} {'N':>4s} {'B':>6s} {'cores':>6s} {'steps':>6s}"


def _row(c: Cell) -> str:
    return f"{c.supervisor:16s} {c.N:4d} {c.B:6d} {c.cores:>6s} {c.steps:6d}"


def side_by_side(args: argparse.Namespace) -> None:
    """Every cell under each backend of ``args.backend`` (robot-steps/s), and the ratio of the last to the first."""
    first, last = args.backend[0], args.backend[-1]
    ratio = len(args.backend) > 1
    print(HEAD + " " + " ".join(f"{b:>10s}" for b in args.backend)
          + (f" {last + '/' + first:>12s}" if ratio else ""), flush=True)
    for c in cells(args):
        res: dict[str, float] = {}
        for backend in args.backend:
            if c.threads is None and backend != "numba":
                continue  # numpy runs in one thread: its figure is the row above
            if runs_on(c.supervisor, backend, c.N):
                r = measure(c.supervisor, c.B, c.steps, args.seed, args.repeat, c.workers, backend, c.N, c.threads)
                res[backend] = r["rate"]
        if c.threads is None and not res:
            continue  # a numba row of a supervisor numba does not run
        cols = " ".join(_rate(res.get(b), 10) for b in args.backend)
        tail = ""
        if ratio:
            tail = f" {res[last] / res[first]:12.2f}" if first in res and last in res else f" {'-':>12s}"
        print(f"{_row(c)} {cols}{tail}", flush=True)


def against(args: argparse.Namespace) -> None:
    """Every cell with the old and the new library, each in a fresh interpreter, and new/old."""
    print(f"{HEAD} {'wall [s]':>9s} {'us/step':>10s} {'old r-s/s':>12s} {'new r-s/s':>12s} {'new/old':>8s}")
    for k, c in enumerate(cells(args)):
        order = [("old", args.against), ("new", SRC)]
        if k % 2:
            order.reverse()
        res = {name: measure_in(src, c, args.backend[0], args.seed, args.repeat) for name, src in order}
        old, new = res["old"], res["new"]
        print(f"{_row(c)} {new['wall']:9.2f} {new['us_per_step']:10.1f} "
              f"{old['rate']:12.3g} {new['rate']:12.3g} {new['rate'] / old['rate']:8.2f}", flush=True)


def pyrvo_run(plant: Plant, *, tau: float, max_speed: float) -> dict[str, Any]:
    """RVO2's own simulator driving the first start of ``plant`` towards its formation for ``plant.steps`` steps.

    One ``pyrvo.RVOSimulator`` (time step ``plant.dt``), one agent per robot
    at its start position (followers at rest, the reference at its
    velocity): radius ``D + d`` (ORCA keeps the points ``2(D + d)`` apart,
    eq. 9's collision distance, the supervisors' conflict threshold), time
    horizon ``tau``, speed limit ``max_speed``, neighbour distance
    ``2(D + d) + 2 max_speed tau`` (every pair that can come within
    ``2(D + d)`` inside the horizon; found by RVO2's kd-tree) and every other
    agent as a possible neighbour (``max_neighbors = N - 1``); the reference
    is an agent with ``max_neighbors = 0`` (it avoids no one). At every step,
    as a user of pyrvo would: the goals are the followers' places
    (:func:`formation.kinematics.vrr_point` of the reference's closed-form
    pose) and their velocities; the agents' positions are read
    (``get_agent_position``), each follower's preferred velocity is VR
    tracking's single-integrator law ``place velocity + k_vr (place -
    position)``, clipped to ``max_speed``, the reference's its own velocity,
    each set with ``set_agent_pref_velocity``; then ``do_step``.

    Returns ``wall`` (the whole run, the simulator's construction included),
    ``do_step`` (the sum of the ``do_step`` calls alone), ``neighbor_dist``,
    and the mean follower distance to its place at the start and the end [m].
    """
    import pyrvo

    from formation.kinematics import heading, vrr_point, vrr_velocity

    N, dt, steps = plant.N, plant.dt, plant.steps
    q0, off, u_ref, k = plant.q0[0], plant.offset[0, 1:], plant.u_ref[0], plant.k_vr[0]
    radius = float(plant.D[0] + plant.d[0])
    nd = 2.0 * radius + 2.0 * max_speed * tau
    v_ref = (u_ref[0] * heading(q0[0, 2])).tolist()
    t0 = time.perf_counter()
    sim = pyrvo.RVOSimulator()
    sim.set_time_step(float(dt))
    for i, (x, y) in enumerate(q0[:, :2].tolist()):
        vel = (v_ref[0], v_ref[1]) if i == 0 else (0.0, 0.0)
        sim.add_agent((x, y), nd, 0 if i == 0 else N - 1, float(tau), float(tau), radius, float(max_speed), vel)
    in_step, gap0 = 0.0, None
    for n in range(steps):
        q_ref = plant.reference_pose(n * dt)[0]
        goal = vrr_point(q_ref, off)
        err = goal - _positions(sim, N)
        pref = vrr_velocity(q_ref, u_ref, off) + k * err
        speed = np.hypot(pref[:, 0], pref[:, 1])
        pref *= np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))[:, None]
        if gap0 is None:
            gap0 = float(np.hypot(err[:, 0], err[:, 1]).mean())
        v = (u_ref[0] * heading(q_ref[2])).tolist()
        sim.set_agent_pref_velocity(0, (v[0], v[1]))
        for i, (vx, vy) in enumerate(pref.tolist(), start=1):
            sim.set_agent_pref_velocity(i, (vx, vy))
        t1 = time.perf_counter()
        sim.do_step()
        in_step += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    goal = vrr_point(plant.reference_pose(steps * dt)[0], off)
    err = goal - _positions(sim, N)
    gap1 = float(np.hypot(err[:, 0], err[:, 1]).mean())
    return {"wall": wall, "do_step": in_step, "neighbor_dist": nd, "gap0": gap0, "gap1": gap1}


def _positions(sim: Any, N: int) -> np.ndarray:
    """The followers' positions in a pyrvo simulator, (N - 1, 2)."""
    return np.array([(p.x, p.y) for p in map(sim.get_agent_position, range(1, N))])


def versus_pyrvo(args: argparse.Namespace) -> None:
    """``PYRVO_SUPERVISOR`` on one scenario against :func:`pyrvo_run` on its start, the same steps."""
    from formation.comparators.orca import DEFAULT_ORCA

    N = args.pyrvo_robots
    steps = args.pyrvo_steps or (300 if args.quick else 3000)
    try:
        import pyrvo  # noqa: F401
    except ImportError:
        print(f"\npyrvo at N = {N}: not run, pyrvo is not installed (pip install pyrvo)")
        return
    backend = "numba" if runs_on(PYRVO_SUPERVISOR, "numba", N) else "numpy"
    ours = measure(PYRVO_SUPERVISOR, 1, steps, args.seed, args.repeat, 1, backend, N)
    plant = make_plant(1, steps, args.seed, N)
    tau, vmax = DEFAULT_ORCA.time_horizon, DEFAULT_ORCA.max_speed
    runs = [pyrvo_run(plant, tau=tau, max_speed=vmax) for _ in range(args.repeat)]
    rvo = min(runs, key=lambda r: r["wall"])
    in_step = min(r["do_step"] for r in runs)
    one = measure(PYRVO_SUPERVISOR, 1, 1, args.seed, args.repeat, 1, backend, N)  # the same start, one step
    per_step = [  # wall time per step [s]
        (f"{PYRVO_SUPERVISOR}, {backend}, B = 1", ours["wall"] / steps),
        ("  less its 1-step run (set-up)", max(ours["wall"] - one["wall"], 1e-12) / max(steps - 1, 1)),
        ("pyrvo: Python loop + do_step", rvo["wall"] / steps),
        ("pyrvo: do_step alone", in_step / steps),
    ]
    print(f"\nN = {N}, one scenario (seed {args.seed}), {steps} steps of dt = {DT:g}")
    loop, alone = per_step[2][1], per_step[3][1]
    print(f"{'':34s} {'agent-steps/s':>13s} {'us/step':>9s} {'vs loop':>8s} {'vs do_step':>10s}")
    for name, wall in per_step:  # vs: this rate over pyrvo's (> 1: faster than pyrvo)
        print(f"{name:34s} {N / wall:13.3g} {1e6 * wall:9.1f} {loop / wall:8.3g} {alone / wall:10.3g}")
    print(f"pyrvo: radius {float(plant.D[0] + plant.d[0]):g} m, time horizon {tau:g} s, max speed {vmax:g} m/s, "
          f"neighbour distance {rvo['neighbor_dist']:g} m, max neighbours {N - 1}; mean distance to place "
          f"{rvo['gap0']:.1f} m at the start, {rvo['gap1']:.1f} m at the end", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--supervisors", nargs="+", default=None,
                    help=f"default: {' '.join(SUPERVISORS)} (at N > 3: {' '.join(MANY)})")
    ap.add_argument("--robots", nargs="+", type=int, default=list(ROBOTS), help="N: robots per scenario")
    ap.add_argument("--batches", nargs="+", type=int, default=None,
                    help="batch sizes of every N (default: 1 100 10000 at N = 3, 1 100 at N = 10, else 1)")
    ap.add_argument("--steps", type=int, default=None, help="steps per cell (default: by batch size and N)")
    ap.add_argument("--quick", action="store_true", help="a tenth of the default steps")
    ap.add_argument("--repeat", type=int, default=1, help="best of this many runs per cell")
    ap.add_argument("--workers", type=int, default=2, help="processes of the multi-core row (1: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, help="src folder of a version to compare with")
    ap.add_argument("--backend", nargs="+", default=None, choices=["numpy", "numba"],
                    help="engine(s) (default: numpy and numba; numpy without numba or with --against)")
    ap.add_argument("--pyrvo", action=argparse.BooleanOptionalAction, default=True,
                    help=f"time {PYRVO_SUPERVISOR} against pyrvo's RVOSimulator on one scenario (default: on)")
    ap.add_argument("--pyrvo-robots", type=int, default=100, help="N of the pyrvo comparison")
    ap.add_argument("--pyrvo-steps", type=int, default=None, help="steps of the pyrvo comparison (default 3000)")
    ap.add_argument("--one", nargs=6, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.backend is None and args.against is None:
        from formation import engine

        args.backend = ["numpy", "numba"] if engine.available() else ["numpy"]
    args.backend = args.backend or ["numpy"]
    if args.against is not None and len(args.backend) > 1:
        ap.error("--against compares versions of one backend; give one --backend")

    if args.one:  # one cell in this interpreter, JSON out (used by --against)
        sup, N, B, steps, workers, backend = args.one
        print(json.dumps(measure(sup, int(B), int(steps), args.seed, args.repeat, int(workers), backend, int(N))))
        return
    if args.against is not None:
        against(args)
        return
    side_by_side(args)
    if args.pyrvo:
        versus_pyrvo(args)


if __name__ == "__main__":
    main()
