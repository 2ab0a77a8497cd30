"""Inputs that are valid but would make the work unbounded, and API edges: refused at once, with one line.

Backup plans (the start certificate of every run, the backup filter) of at most
``MAX_PLAN_STEPS`` steps; what a supervisor cannot run refused when the scenario
is read; supervisor names of at most ``MAX_WRAPPERS`` wrappers; the samplers'
arguments; the exact step count of the run-size message (docs/errors.md,
docs/outputs.md principle 4).
"""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources

import numpy as np
import pytest

import formation as fm
from _main import run_main as run
from formation.safety import BackupFilter, BackupParams, FilterParams, SafetyFilter, start_status
from formation.safety import backup as backup_mod
from formation.sampling import random_starts, trial_starts
from formation.supervisor.base import (
    MAX_WRAPPERS,
    UnknownSupervisorError,
    get_supervisor,
    is_supervisor_name,
    register,
)
from formation.sweep import Draw, SweepSpec

PAPER = resources.files("formation.scenarios").joinpath("paper.toml").read_text(encoding="utf-8")


def paper(robot: str = "", extra: str = "", **sim: str) -> str:
    """The paper's scenario file with lines added to ``[robot]``, tables appended and ``[sim]`` values replaced."""
    text = PAPER.replace("delta = 0.1\n", "delta = 0.1\n" + robot)
    for key, value in sim.items():
        old = next(line for line in text.splitlines() if line.startswith(f"{key} = "))
        text = text.replace(old + "\n", f"{key} = {value}\n")
    return text + extra


def with_supervisor(text: str, sup: str) -> str:
    """``text`` with ``[supervisor] name = sup`` (beside a ``[supervisor.backup]`` table if it has one)."""
    table = f'[supervisor]\nname = "{sup}"\n'
    if "[supervisor.backup]" in text:
        return text.replace("[supervisor.backup]", table + "[supervisor.backup]")
    return text + "\n" + table


def scenario(text: str) -> fm.Scenario:
    return fm.parse_scenario(tomllib.loads(text), "s.toml")


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("formation: ") and "internal error" not in err, err
    return lines[0]


ACCEL_TINY = '\n[dynamics]\nmodel = "unicycle-accel"\naccel = 1e-300\nalpha = 1e-300\n'
TINY = [
    pytest.param(paper("omega_max = 1e-300\n"), id="omega_max-1e-300"),
    pytest.param(paper("v_max = 5e-324\nomega_max = 5e-324\n"), id="limits-subnormal"),
    pytest.param(paper(dt="1e-320", duration="1e-318"), id="dt-subnormal"),
    pytest.param(paper(extra=ACCEL_TINY), id="accel-alpha-1e-300"),
]


# -- N5: backup plans are bounded ----------------------------------------------------------------


@pytest.mark.parametrize("text", TINY)
def test_tiny_limits_or_dt_give_no_start_certificate_instead_of_unbounded_work(text):
    sc = scenario(text)
    sc = sc.with_options(duration=min(sc.sim.duration, 100 * sc.sim.dt))
    assert list(start_status(sc.to_plant())) == ["none"]
    assert fm.simulate(sc).summary["start_certificate"] == "none"
    assert any("no start certificate (start_certificate = none): backup plans too long" in w for w in sc.warnings())


def test_check_of_tiny_omega_max_warns_and_exits_0(tmp_path, capsys):
    path = tmp_path / "om.toml"
    path.write_text(paper("omega_max = 1e-300\n"))
    code, out, err = run(["check", str(path)], capsys)
    assert (code, err) == (0, "")
    assert "warning: no start certificate (start_certificate = none): backup plans too long" in out
    assert f"exceed the limit of {backup_mod.MAX_PLAN_STEPS:,}" in out


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (paper("omega_max = 1e-6\n"), "314,159,"),  # pi / 1e-6 s at dt = 0.01: the 14 GiB of plans
        (paper(extra="\n[supervisor.backup]\nhorizon = 1e6\n"), "100,000,000 steps (horizon 1e+06 s"),
        (paper(extra=ACCEL_TINY), "about 5e+304 steps"),
        (paper("v_max = 5e-324\nomega_max = 5e-324\n"), "more than 1e308 steps"),
    ],
    ids=["omega_max-1e-6", "horizon-1e6", "accel-tiny", "limits-subnormal"],
)
def test_backup_filter_with_too_long_plans_is_refused_by_check_and_run(tmp_path, capsys, text, fragment):
    path = tmp_path / "s.toml"
    path.write_text(text)
    code, _, err = run(["run", str(path), "--supervisor", "cbf+backup", "--no-figures", "--out", str(tmp_path / "o")],
                       capsys)
    assert code == 2 and "supervisor.backup.horizon: supervisor 'cbf+backup'" in one_line(err)
    assert not (tmp_path / "o").exists()
    path.write_text(with_supervisor(text, "proposed+backup"))
    code, _, err = run(["check", str(path)], capsys)
    line = one_line(err)
    assert code == 2
    assert line.startswith(f"formation: {path}: supervisor.backup.horizon: supervisor 'proposed+backup': "
                           "backup plans too long: ")
    assert fragment in line and "(formation.safety.backup.MAX_PLAN_STEPS)" in line


def test_the_plan_limit_is_on_the_steps_exactly():
    sc = fm.load_scenario("paper")
    dt = sc.sim.dt
    at = BackupParams(horizon=backup_mod.MAX_PLAN_STEPS * dt)
    over = BackupParams(horizon=(backup_mod.MAX_PLAN_STEPS + 1) * dt)
    plant = sc.to_plant()
    assert at.steps(plant) == backup_mod.MAX_PLAN_STEPS
    assert BackupFilter.refuses(plant, at) is None
    with pytest.raises(ValueError, match=r"backup plans too long: 100,001 steps"):
        over.steps(plant)
    key, message = BackupFilter.refuses(plant, over)
    assert key == "supervisor.backup.horizon" and message.startswith("backup plans too long: 100,001 steps")
    with pytest.raises(fm.ScenarioError, match=r"supervisor\.backup\.horizon"):
        dataclasses.replace(sc, supervisor="proposed+backup", supervisor_params=(("backup", over),))
    dataclasses.replace(sc, supervisor="proposed+backup", supervisor_params=(("backup", at),))


# -- N7: what passes check runs ------------------------------------------------------------------

DEEP = "proposed" + "+filter" * 3000


def test_deeply_nested_wrappers_are_one_line_from_the_command_line_and_a_file(tmp_path, capsys):
    code, _, err = run(["run", "paper", "--duration", "1", "--no-figures", "--supervisor", DEEP,
                        "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    line = one_line(err)
    assert line.startswith("formation: --supervisor: supervisor 'proposed+filter+filter")
    assert f"3,000 wrappers around 'proposed'; expected at most {MAX_WRAPPERS}" in line and len(line) < 300
    path = tmp_path / "deep.toml"
    path.write_text(PAPER + f'\n[supervisor]\nname = "{DEEP}"\n')
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2 and f"{path}: supervisor: supervisor 'proposed+filter" in one_line(err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("extra", "key", "fragment"),
    [
        ('\n[dynamics]\nmodel = "bicycle"\n', "dynamics.model", "does not cover robot model 'bicycle'"),
    ],
    ids=["bicycle"],
)
@pytest.mark.parametrize("sup", ["proposed+backup", "cbf+backup"])
def test_what_the_backup_filter_does_not_cover_is_refused_at_once(tmp_path, capsys, extra, key, fragment, sup):
    text = PAPER + extra
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert run(["check", str(path)], capsys)[0] == 0  # other supervisors run it
    code, _, err = run(["run", str(path), "--supervisor", sup, "--no-figures", "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert one_line(err).startswith(f"formation: {path}: {key}: supervisor '{sup}': the backup filter ")
    assert fragment in err and not (tmp_path / "o").exists()
    path.write_text(with_supervisor(text, sup))
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2 and f"{key}: supervisor '{sup}'" in one_line(err)


def test_a_sweep_of_a_supervisor_that_cannot_run_its_base_is_refused():
    base = scenario(PAPER + '\n[dynamics]\nmodel = "bicycle"\n')
    SweepSpec(base, trials=2, seed=1, supervisors=("proposed",))
    with pytest.raises(ValueError, match=r"^supervisors: 'proposed\+backup' cannot run scenario 'paper' "
                       r"\(dynamics.model: the backup filter does not cover"):
        SweepSpec(base, trials=2, seed=1, supervisors=("proposed", "proposed+backup"))


def test_cbf_qp_solver_must_be_one_qpsolvers_has(tmp_path, capsys):
    qpsolvers = pytest.importorskip("qpsolvers")
    table = '\n[supervisor]\nname = "cbf"\n[supervisor.cbf]\nsolver = "qpsolvers"\nqp_solver = "{}"\n'
    path = tmp_path / "qp.toml"
    path.write_text(PAPER + table.format("nonexistent"))
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2
    assert one_line(err) == (f"formation: {path}: supervisor.cbf.qp_solver: expected a solver qpsolvers has "
                             f"installed ({', '.join(qpsolvers.available_solvers)}), got 'nonexistent'")
    path.write_text(PAPER + table.format(qpsolvers.available_solvers[0]))
    assert run(["check", str(path)], capsys)[0] == 0
    path.write_text(PAPER + table.format("nonexistent").replace('"qpsolvers"', '"batched"'))  # not used: any name
    assert run(["check", str(path)], capsys)[0] == 0


# -- N11, E10r: the Python API's edges -------------------------------------------------------------


def test_wrapper_depth_is_bounded_with_a_value_error():
    assert issubclass(UnknownSupervisorError, ValueError) and issubclass(UnknownSupervisorError, KeyError)
    with pytest.raises(ValueError, match=r"5,000 wrappers around 'proposed'; expected at most 10"):
        get_supervisor("proposed" + "+filter" * 5000)
    sc = fm.load_scenario("paper").with_options(duration=0.05)
    with pytest.raises(ValueError, match="wrappers around 'proposed'"):
        fm.simulate(sc, "proposed" + "+filter" * 1000)
    deepest = get_supervisor("proposed" + "+filter" * MAX_WRAPPERS)
    assert deepest.name.count("+filter") == MAX_WRAPPERS
    with pytest.raises(ValueError, match=f"{MAX_WRAPPERS + 1} wrappers around 'proposed'"):
        SafetyFilter(deepest)
    with pytest.raises(ValueError, match=f"{MAX_WRAPPERS + 1} wrappers around 'proposed'"):
        BackupFilter(deepest)
    assert not is_supervisor_name("proposed" + "+filter" * (MAX_WRAPPERS + 1))


def test_supervisor_params_of_the_wrong_type_are_a_type_error():
    from formation.comparators.cbf import CBFParams

    with pytest.raises(TypeError, match=r"^params of supervisor 'cbf' must be CBFParams, got dict$"):
        get_supervisor("cbf", params={"gamma": 2.0})
    with pytest.raises(TypeError, match=r"^supervisor 'proposed' takes no parameters \(its class declares no "
                       r"params_type\), got params of type CBFParams"):
        get_supervisor("proposed", params=CBFParams())
    with pytest.raises(TypeError, match=r"^params of supervisor 'filter' must be FilterParams, got dict$"):
        get_supervisor("cbf+filter", params={"margin": 2.0})
    assert get_supervisor("cbf", params=CBFParams(gamma=2.0)).params.gamma == 2.0
    two = get_supervisor("proposed+filter+filter", params=FilterParams(margin=2.0))
    assert (two.params.margin, two.inner.params.margin) == (2.0, 1.0)  # the outermost wrapper's


@pytest.mark.parametrize("name", ["", "a+b", "+", "mine+"])
def test_register_refuses_names_that_cannot_be_looked_up(name):
    with pytest.raises(ValueError, match="expected a non-empty name without '\\+'"):
        register(name)
    assert name not in fm.supervisor_names()


def test_register_and_filters_refuse_wrong_types():
    with pytest.raises(TypeError, match="register: name must be a str, got int"):
        register(3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^safety filter: inner must be a supervisor .*got NoneType$"):
        SafetyFilter(None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^backup filter: inner must be a supervisor .*got int$"):
        BackupFilter(3)  # type: ignore[arg-type]


def test_random_starts_is_bounded_and_takes_only_a_generator(monkeypatch):
    import formation.sampling as sampling

    sc = fm.load_scenario("paper")
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match=r"random_starts: n: expected 1 to 10,000,000 scenarios .* got 1,000,000,000"):
        random_starts(sc, 10**9, rng)
    monkeypatch.setattr(sampling, "MAX_STARTS", 5)
    assert random_starts(sc, 5, rng).B == 5
    with pytest.raises(ValueError, match="expected 1 to 5 scenarios"):
        random_starts(sc, 6, rng)
    for bad in (0, -1):
        with pytest.raises(ValueError, match="random_starts: n: expected"):
            random_starts(sc, bad, rng)
    with pytest.raises(TypeError, match="random_starts: n must be an int, got float"):
        random_starts(sc, 2.0, rng)  # type: ignore[arg-type]
    for call in (lambda: random_starts(sc, 2, 42), lambda: trial_starts(sc, 42)):
        with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator, got int; "
                           r"pass numpy.random.default_rng\(seed\)"):
            call()  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"random_starts: base must be a formation\.Scenario, got str"):
        random_starts("paper", 2, rng)  # type: ignore[arg-type]
    for radius in ((0.0, 1e300), (5.0, 5.0), (-1.0, 5.0), (0.0, float("nan"))):
        with pytest.raises(ValueError, match=r"radius: expected 0 <= min < max <= 1e\+09"):
            random_starts(sc, 2, rng, radius=radius)
        with pytest.raises(ValueError, match=r"trial_starts: radius: expected"):
            trial_starts(sc, rng, radius=radius)


def test_draw_ranges_are_bounded():
    for kw, key in ((dict(radius=(0.0, 1e300)), "radius"), (dict(heading=(-1e300, 1e300)), "heading"),
                    (dict(vr=(0.1, 1e10)), "vr"), (dict(ll=(0.1, 1e300)), "ll")):
        with pytest.raises(ValueError, match=f"^{key}: expected values of magnitude at most 1e\\+09"):
            Draw(**kw)
    assert Draw(radius=(0.0, 1e9)).radius == (0.0, 1e9)


def test_parse_scenario_source_and_plant_counts_are_checked():
    doc = {"reference": {"pose": [0, 0, 0], "velocity": [1, 0]},
           "follower": [{"name": "F", "pose": [-10, 0, 0], "offset": [0, 10]}]}
    with pytest.raises(TypeError, match=r"parse_scenario: source must be a str .*got NoneType"):
        fm.parse_scenario(doc, source=None)  # type: ignore[arg-type]
    plant = fm.parse_scenario(doc).to_plant()
    for kw, err, what in ((dict(steps=-5), ValueError, "steps: expected an integer >= 0, got -5"),
                          (dict(steps=2.5), TypeError, "steps must be an int, got float"),
                          (dict(save_every=0), ValueError, "save_every: expected an integer >= 1, got 0"),
                          (dict(dt=float("nan")), ValueError, "dt: expected a finite number > 0, got nan"),
                          (dict(dt=-0.01), ValueError, "dt: expected a finite number > 0")):
        with pytest.raises(err, match=f"^Plant: {what}"):
            dataclasses.replace(plant, **kw)


# -- N17: the exact step count -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("sim", "steps"),
    [(dict(duration="1000000.01"), "100,000,001"), (dict(duration="1e7"), "1,000,000,000")],
    ids=["limit-plus-one", "1e9"],
)
def test_run_size_message_gives_the_exact_step_count(tmp_path, capsys, sim, steps):
    path = tmp_path / "s.toml"
    path.write_text(paper(**sim))
    code, _, err = run(["check", str(path)], capsys)
    assert code == 2
    assert one_line(err) == (f"formation: {path}: sim: run too large: {steps} steps (sim.duration / sim.dt) exceeds "
                             "the limit of 100,000,000 (formation.scenario.MAX_STEPS); raise sim.dt or lower "
                             "sim.duration")
