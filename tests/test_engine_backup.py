"""The backup filter on the compiled engine: ``<name>+backup`` gives numpy's results to the last bit.

The kernels start from the numpy filter's committed plans (its start
certificate) and then go down the priority chain as ``backup_inputs`` does:
the escape rule, the nominal, slide, smooth and fallback first steps, each
followed by the family's backups rolled out and checked against the other
robots' plans, and the committed backup when none passes. Every test here
compares the two engines with :func:`test_engine.both` (tally, events, saved
states, commands and modes, exactly), and the paths the numpy runs took are
checked to cover every stage.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

numba = pytest.importorskip("numba")

import formation as fm  # noqa: E402
import formation.safety.backup_chain as chain  # noqa: E402
import formation.safety.backup_filter as backup_filter  # noqa: E402
from formation.safety import BackupFilter, BackupParams  # noqa: E402
from formation.sampling import random_starts  # noqa: E402
from formation.sim import BackendError, simulate_batch  # noqa: E402
from test_engine import Spy, both, same_sweep_rows  # noqa: E402


def stages_spy(seen: set[int] | None = None) -> Spy:
    """A spy of the numpy chain adding the stages it gave (but 0) to ``seen``."""
    seen = set() if seen is None else seen

    def wrap(real):
        def spy(*args, **kwargs):
            u, stage, unmet, plans = real(*args, **kwargs)
            seen.update(int(s) for s in np.unique(stage[:, 1:]))
            return u, stage, unmet, plans

        return spy

    return (backup_filter, "backup_inputs", wrap)


def limited(plant: fm.Plant, v_max: float = 5.0, omega_max: float = 2.0) -> fm.Plant:
    return dataclasses.replace(plant, v_max=np.full(plant.B, v_max), omega_max=np.full(plant.B, omega_max))


@pytest.mark.parametrize("name", ["paper-limits", "paper-accel"])
def test_the_built_in_scenarios(name):
    """paper-limits (kinematic unicycle) and paper-accel (unicycle-accel), 30 s of each."""
    sc = fm.load_scenario(name).with_options(duration=30.0)
    a, _ = both(sc.to_plant(), "proposed+backup", spies=[stages_spy()])
    assert a.q is not None and a.q.shape[-1] == len(sc.dynamics.states)


@pytest.mark.parametrize("model", ["unicycle", "unicycle-accel"])
def test_random_starts_under_limits(paper, model):
    """24 random starts, 12 s at dt = 0.02, every 5th step saved, per-scenario speed limits.

    The numpy runs go through the slide candidate, the committed backup and (``unicycle-accel``) the smooth
    candidate; the fallback arc is accepted in none of this module's runs (its pieces, ``nearest_outside`` and
    ``arc_to_point``, are the one-step filter's, compared there and in ``test_engine_stages.py``).
    """
    base = paper.with_options(duration=12.0, dt=0.02)
    base = dataclasses.replace(base, sim=base.sim.replace(save_every=5), dynamics=fm.get_dynamics(model))
    plant = limited(random_starts(base, 24, np.random.default_rng(11)))
    plant = dataclasses.replace(plant, v_max=np.linspace(3.0, 6.0, plant.B))
    seen: set[int] = set()
    a, _ = both(plant, "proposed+backup", spies=[stages_spy(seen)])
    assert a.tally.interventions.sum() > 0
    assert seen >= {chain.SLIDE, chain.BACKUP, *([chain.SMOOTH] if model == "unicycle-accel" else [])}, seen


@pytest.mark.parametrize(
    "params",
    [
        BackupParams(smooth=False, fallback=False),
        BackupParams(offsets=(0.0, 0.5), push=0.0),
        BackupParams(escape_after=0.3, escape_for=0.5, retry_after=2, retry_every=3),
        BackupParams(margin=2.5, tol=1e-4, buffer=3.0, L=1.5, escape_after=math.inf),
        BackupParams(horizon=4.0, escape_for=math.inf),
    ],
    ids=["no-smooth-no-fallback", "two-offsets", "escape-retry", "margins", "horizon"],
)
def test_parameters(paper, params):
    """The filter's parameters reach the kernels: each variant on 12 random starts, 8 s, under limits."""
    sc = paper.with_options(duration=8.0, dt=0.02)
    plant = limited(random_starts(sc, 12, np.random.default_rng(12), radius=(8.0, 25.0)), v_max=4.0, omega_max=1.5)
    sup = BackupFilter("proposed", params)
    a, _ = both(plant, sup, spies=[stages_spy()])
    assert a.supervisor == "proposed+backup"


@pytest.mark.parametrize("inner", ["vr-only", "baseline", "cbf", "orca"])
def test_every_compiled_supervisor_inside(paper, inner):
    plant = limited(random_starts(paper.with_options(duration=6.0, dt=0.02), 8, np.random.default_rng(13)))
    both(plant, f"{inner}+backup", spies=[stages_spy()])


def test_lowered_and_infeasible_starts(paper):
    """Starts closer than the barrier (lowered) and one no input keeps out of contact (infeasible), in one batch."""
    sc = dataclasses.replace(paper.with_options(duration=6.0), dynamics=fm.get_dynamics("unicycle-accel"))
    plant = limited(random_starts(sc, 6, np.random.default_rng(14)))
    q0 = plant.q0.copy()
    q0[1, 1] = [q0[1, 0, 0], q0[1, 0, 1] + 6.5, 0.0]  # beside the reference, closer than s: lowered
    q0[2, 1] = [q0[2, 0, 0] + 6.8, q0[2, 0, 1], math.pi]  # in front of the reference, facing it: infeasible
    plant = dataclasses.replace(plant, q0=q0)
    a, b = both(plant, "proposed+backup", spies=[stages_spy()])
    assert list(a.start) == list(b.start)
    assert a.start[1] == "lowered" and a.start[2] == "infeasible"


def test_cli_outputs_are_the_same_bytes(tmp_path, capsys):
    """``formation run paper-limits --supervisor proposed+backup``: the same files under both engines."""
    from _main import run_main

    folders = {}
    for backend in ("numpy", "numba"):
        out = tmp_path / backend
        code, _, err = run_main(["run", "paper-limits", "--supervisor", "proposed+backup", "--duration", "10",
                                 "--no-figures", "--backend", backend, "--out", str(out)], capsys)
        assert code == 0, err
        folders[backend] = out
    for name in ("trajectory.csv", "events.csv", "summary.json", "scenario.toml"):
        assert (folders["numba"] / name).read_bytes() == (folders["numpy"] / name).read_bytes(), name


def test_a_sweep_gives_the_same_rows(tmp_path, capsys):
    """``formation sweep`` of paper-limits' starts under proposed+backup: identical rows under both engines."""
    same_sweep_rows(tmp_path, capsys, 'scenario = "paper-limits"\ntrials = 6\nseed = 5\n'
                    'supervisors = ["proposed+backup"]\nchunk = 4\nduration = 8.0\ndt = 0.02\n')


def test_bicycle_is_refused_in_one_line(paper):
    """The backups are built for the unicycles: bicycle under +backup is refused (and by numpy too)."""
    plant = dataclasses.replace(paper.with_options(duration=1.0), dynamics=fm.get_dynamics("bicycle")).to_plant()
    want = ("backend 'numba' does not run supervisor 'proposed+backup' with robot model 'bicycle' "
            "(it runs +backup on 'unicycle', 'unicycle-accel')")
    with pytest.raises(BackendError, match=re.escape(want)):
        simulate_batch(plant, "proposed+backup", backend="numba")
