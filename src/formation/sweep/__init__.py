"""Monte Carlo sweeps: many random trials of one scenario, or many scenarios, under several supervisors.

A :class:`SweepSpec` names a base scenario, the number of trials, a seed, the
supervisors and a :class:`Draw`: what is drawn per trial (follower starts in
an annulus around the reference, headings, offsets from a list, gains).
:func:`run_sweep` runs it and returns one row per trial x supervisor;
:func:`run_scenarios` runs given scenarios as they are::

    import formation as fm
    from formation.sweep import Draw, SweepSpec, run_sweep

    spec = SweepSpec(fm.load_scenario("paper"), trials=1000, seed=1,
                     supervisors=("vr-only", "baseline", "proposed"), draw=Draw(radius=(10.0, 40.0)))
    df = run_sweep(spec, "out/sweep", executor="processes", workers=2)   # or executor=Processes(workers=2)
    df = run_sweep(fm.load_sweep_spec("paper-10k"), "out/sweep-paper-10k")   # a built-in spec, by name

The built-in specs (:func:`builtin_sweeps`, ``formation scenarios`` lists
them) ship with the package.

Randomness: ``numpy.random.SeedSequence(seed).spawn(trials)`` gives each trial
its own child; the child's state gives the trial's integer ``seed`` (the
column of the same name) and the trial's generator is
``numpy.random.default_rng(seed)``, from which :func:`draw_trial` draws, in
order, the follower starts (:func:`formation.sampling.trial_starts`), the
offset set and the gains. A trial's draw therefore depends only on
``(spec.seed, trial)``, never on the chunk size or the executor, and
``draw_trial(base, spec.draw, default_rng(row.seed))`` repeats it. A spec
with ``L`` levels (:class:`Level`: settings of ``[noise]``, ``[disturbance]``,
``[comm]``, ``[control]``) runs level ``k % L`` on draw ``k // L`` as trial
``k``: every level on the same starts, each trial with its own noise seed
(:func:`draw_trials` repeats it). A spec's ``[draw.obstacles]`` (:class:`FieldDraw`)
draws an obstacle field for every ``share`` draws, from a stream of its own
(:mod:`~formation.sweep.field`); each trial's starts are drawn among its obstacles.

Trials run in chunks of ``spec.chunk`` (one :func:`formation.sim.simulate_batch`
call per chunk x supervisor). Each finished chunk is written at once, atomically,
to ``OUT/chunks/<supervisor>-<chunk>.parquet``; at the end all chunks are merged
into ``OUT/results.parquet`` (sorted by supervisor, trial). ``resume=True``
skips chunks whose file exists; ``OUT/sweep.json`` records the spec (so that a
resume with a different spec is refused) and how long each chunk took.
:mod:`formation.report` turns the folder into a report.

The modules: :mod:`~formation.sweep.spec` (:class:`Draw`, :class:`SweepSpec`), :mod:`~formation.sweep.levels`
(:class:`Level`), :mod:`~formation.sweep.field` (:class:`FieldDraw`),
:mod:`~formation.sweep.draws` (seeds and per-trial draws),
:mod:`~formation.sweep.rows` (result rows), :mod:`~formation.sweep.chunks`
(the unit of work), :mod:`~formation.sweep.executors` (:class:`InProcess`,
:class:`Processes` of :mod:`~formation.sweep.processes`, :class:`Dask`), :mod:`~formation.sweep.manifest`
(``sweep.json``, ``results.parquet``), :mod:`~formation.sweep.load` (spec
files), :mod:`~formation.sweep.run` (:func:`run_sweep`,
:func:`run_scenarios`) and :mod:`~formation.sweep.replay` (:func:`replay_trial`:
one trial of a finished sweep simulated again, as a single run). Everything public is importable from
``formation.sweep``.
"""


from formation.sweep.chunks import ChunkResult, ChunkTask, chunk_path, run_chunk
from formation.sweep.draws import TrialDraw, apply_draws, draw_starts, draw_trial, draw_trials, trial_seeds
from formation.sweep.executors import (
    EXECUTORS,
    Dask,
    Executor,
    InProcess,
    Processes,
    SchedulerUnreachableError,
    WorkerDiedError,
    check_scheduler,
    get_executor,
)
from formation.sweep.field import FieldDraw, draw_field, field_rng
from formation.sweep.levels import LEVEL_TABLES, Level
from formation.sweep.load import MAX_SPEC_BYTES, builtin_sweeps, is_sweep_spec, load_sweep_spec, scenario_paths
from formation.sweep.replay import replay_scenario, replay_trial, trial_scenario
from formation.sweep.rows import RESULT_COLUMNS, batch_rows, completed, simulate_rows, summarize
from formation.sweep.run import run_scenarios, run_sweep
from formation.sweep.spec import MAX_TRIALS, Draw, SweepSpec

__all__ = [
    "EXECUTORS",
    "LEVEL_TABLES",
    "MAX_SPEC_BYTES",
    "MAX_TRIALS",
    "RESULT_COLUMNS",
    "ChunkResult",
    "ChunkTask",
    "Dask",
    "Draw",
    "Executor",
    "FieldDraw",
    "InProcess",
    "Level",
    "Processes",
    "SchedulerUnreachableError",
    "SweepSpec",
    "TrialDraw",
    "WorkerDiedError",
    "apply_draws",
    "batch_rows",
    "builtin_sweeps",
    "check_scheduler",
    "chunk_path",
    "completed",
    "draw_field",
    "draw_starts",
    "draw_trial",
    "draw_trials",
    "field_rng",
    "get_executor",
    "is_sweep_spec",
    "load_sweep_spec",
    "replay_scenario",
    "replay_trial",
    "run_chunk",
    "run_scenarios",
    "run_sweep",
    "scenario_paths",
    "simulate_rows",
    "summarize",
    "trial_scenario",
    "trial_seeds",
]
