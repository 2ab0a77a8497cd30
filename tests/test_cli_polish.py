"""How the command line presents itself: command lists, metavars, choices, check of sweep specs, one
supervisor order, aligned summaries, --quiet and shell completion."""

from __future__ import annotations

import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from formation.cli import app, main
from formation.engine import BACKENDS
from formation.engine.batch import SUPPORTED_SUPERVISORS
from formation.supervisor import supervisor_names
from formation.supervisor.base import wrapper_suffixes
from formation.sweep import EXECUTORS, builtin_sweeps, load_sweep_spec

COMMANDS = [info.name or info.callback.__name__ for info in app.registered_commands]  # type: ignore[union-attr]
#: What typer shows for a Python type: ``<str>``, ``<int>``, ``<float>``, ``<path>``, ``<list[Path]>`` ...
PYTHON_TYPE = re.compile(r"<(?:str|int|float|bool|path|file|dir|list\[[^\]]*\])>", re.IGNORECASE)


def cli(*args: str, env: dict[str, str] | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "formation", *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})}, cwd=cwd)


def in_process(capsys, *args: str) -> tuple[int, str, str]:
    """``formation ARGS`` through :func:`formation.cli.main`: exit code, stdout, stderr."""
    try:
        main(list(args))
        code = 0
    except SystemExit as err:
        code = int(err.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def squeeze(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("columns", ["80", "250"])
def test_command_list_holds_each_commands_whole_first_line(columns):
    r = cli("--help", env={"COLUMNS": columns})
    assert r.returncode == 0, r.stderr
    section = r.stdout.split("Commands:", 1)[1]
    assert "..." not in section
    for info in app.registered_commands:
        first = (inspect.getdoc(info.callback) or "").split("\n\n")[0]
        name = info.name or info.callback.__name__  # type: ignore[union-attr]
        assert f"{name} {squeeze(first)}" in squeeze(section).replace("- ", "-"), name


@pytest.mark.parametrize("command", COMMANDS)
def test_help_shows_no_python_types(command, capsys):
    code, out, _ = in_process(capsys, command, "--help")
    assert code == 0 and out.startswith("Usage: formation ")
    assert PYTHON_TYPE.findall(out) == [], out


def test_supervisor_backend_and_executor_choices_are_listed(capsys):
    _, run_help, _ = in_process(capsys, "run", "--help")
    _, sweep_help, _ = in_process(capsys, "sweep", "--help")
    for text in (run_help, sweep_help):
        flat = squeeze(text).replace("- ", "-")
        assert ", ".join(supervisor_names()) in flat
        for suffix in wrapper_suffixes():
            assert f"NAME+{suffix}" in flat
        assert "--backend [" + "|".join(BACKENDS) + "]" in text
    assert "--executor [" + "|".join(EXECUTORS) + "]" in sweep_help
    assert "--supervisor NAME" in run_help and "--supervisors NAME,..." in sweep_help


def test_one_supervisor_order():
    from formation.supervisor import supervisor_order
    from formation.sweep.spec import DEFAULT_SUPERVISORS

    names = supervisor_names()
    assert list(SUPPORTED_SUPERVISORS) == [n for n in names if n in SUPPORTED_SUPERVISORS]
    assert supervisor_order(DEFAULT_SUPERVISORS) == list(DEFAULT_SUPERVISORS)
    wrapped = [f"{n}+{w}" for n in reversed(names) for w in reversed(wrapper_suffixes())]
    ordered = supervisor_order([*wrapped, "nobody", *reversed(names)])
    assert [n.split("+")[0] for n in ordered[:-1]] == [n for n in names for _ in range(1 + len(wrapper_suffixes()))]
    assert ordered[0] == names[0] and ordered[-1] == "nobody"
    for spec in builtin_sweeps():  # the shipped specs list them in that order too
        sups = load_sweep_spec(spec).supervisors
        assert supervisor_order(sups) == list(sups), spec


def _rows(sups: list[str], n: int, rng: np.random.Generator) -> pd.DataFrame:
    """Result rows in the columns of results.parquet that the summaries read, supervisors interleaved."""
    k = len(sups) * n
    return pd.DataFrame({
        "trial": np.tile(np.arange(n), len(sups)), "supervisor": np.repeat(sups, n)[rng.permutation(k)],
        "contact": rng.random(k) < 0.3, "min_distance": rng.uniform(2, 9, k), "reached": rng.random(k) < 0.9,
        "time_to_formation": rng.uniform(5, 30, k), "switches": rng.integers(0, 20, k),
        "interventions": rng.integers(0, 5, k), "path_length": rng.uniform(10, 50, k),
        "control_effort": rng.uniform(1, 9, k), "error": [""] * k,
    })


def _columns(lines: list[str], word: str) -> set[int]:
    return {line.index(word) for line in lines}


def test_sweep_and_report_summaries_are_aligned_and_in_order():
    from formation.report import report_lines, report_table
    from formation.supervisor import supervisor_order
    from formation.sweep import summarize

    sups = ["proposed+filter", "orca", "vr-only", "baseline"]
    df = _rows(sups, 40, np.random.default_rng(3))
    df.loc[df.index[:3], "switches"] = 120  # a wider value in one row
    lines = summarize(df)
    assert [line.split()[0] for line in lines] == supervisor_order(sups)
    for word in ("contact", "reached", "median time to formation", "mean switches", "("):
        assert len(_columns(lines, word)) == 1, (word, lines)
    assert len({line.index(" s  mean") for line in lines}) == 1  # values right-aligned: their ends line up
    for line in lines:
        g = df[df["supervisor"] == line.split()[0]]
        assert f"contact {g['contact'].mean():.3f}" in line
        assert f"mean switches {g['switches'].mean():.2f}" in squeeze(line)
    table = report_table(df)
    assert list(table.index) == supervisor_order(sups)
    rep = report_lines(table)
    for word in ("contact", "reached", "min distance p5", "("):
        assert len(_columns(rep, word)) == 1, (word, rep)


def test_check_summarizes_a_builtin_sweep_spec(capsys):
    spec = load_sweep_spec("paper-10k")
    code, out, err = in_process(capsys, "check", "paper-10k")
    assert code == 0 and err == ""
    first = out.splitlines()[0]
    assert first.startswith("paper-10k: ok") and f"{spec.trials:,} trials" in first
    assert f"supervisors: {', '.join(spec.supervisors)}" in out
    assert f"base scenario: {spec.base.name!r}" in out and "draw: starts at" in out


def test_check_summarizes_a_sweep_spec_file(tmp_path, capsys):
    f = tmp_path / "mine.toml"
    f.write_text('scenario = "paper"\ntrials = 7\nseed = 4\nsupervisors = ["proposed", "vr-only"]\n'
                 "[draw]\nradius = [12.0, 30.0]\n", encoding="utf-8")
    code, out, err = in_process(capsys, "check", str(f))
    assert code == 0 and err == "", err
    assert "7 trials x 2 supervisors" in out and "seed=4" in out and "starts at 12-30 m" in out
    assert "supervisors: proposed, vr-only" in out  # as the spec lists them
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "paper"\nseed = 1\ntrials = 0\n', encoding="utf-8")
    code, out, err = in_process(capsys, "check", str(bad))
    assert code == 2 and out == ""
    assert err.startswith(f"formation: {bad}") and "trials" in err and len(err.splitlines()) == 1


def test_quiet_prints_nothing_but_errors(tmp_path):
    loud = cli("run", "paper", "--out", str(tmp_path / "a"), "--no-figures", "--duration", "2")
    assert loud.returncode == 0 and loud.stdout
    r = cli("--quiet", "run", "paper", "--out", str(tmp_path / "b"), "--no-figures", "--duration", "2")
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    assert (tmp_path / "b" / "trajectory.csv").read_text() == (tmp_path / "a" / "trajectory.csv").read_text()
    r = cli("-q", "sweep", "paper-10k", "--trials", "2", "--supervisors", "vr-only", "--out", str(tmp_path / "s"))
    assert (r.returncode, r.stdout, r.stderr) == (0, "", "")
    assert len(pd.read_parquet(tmp_path / "s" / "results.parquet")) == 2
    r = cli("-q", "check", str(tmp_path / "nonesuch.toml"))
    assert r.returncode == 2 and r.stdout == "" and r.stderr.startswith("formation: ")
    assert len(r.stderr.splitlines()) == 1


@pytest.mark.parametrize("shell, marker", [("bash", "complete -o default -F"), ("zsh", "compdef"),
                                           ("fish", "complete --command formation")])
def test_completion_prints_a_script(shell, marker, capsys):
    code, out, err = in_process(capsys, "completion", shell)
    assert code == 0 and err == ""
    assert marker in out and "_FORMATION_COMPLETE" in out


def test_completion_answers_the_shell():
    """What the bash script asks (its environment) gets the commands and options that match."""
    env = {"_FORMATION_COMPLETE": "complete_bash", "COMP_WORDS": "formation sw", "COMP_CWORD": "1"}
    r = cli(env=env)
    assert r.returncode == 0 and r.stdout.split() == ["sweep"], r.stderr
    r = cli(env={**env, "COMP_WORDS": "formation run --sup", "COMP_CWORD": "2"})
    assert r.returncode == 0 and r.stdout.split() == ["--supervisor"], r.stderr


def test_completion_for_an_unknown_shell_is_bad_input(capsys):
    code, out, err = in_process(capsys, "completion", "tcsh")
    assert code == 2 and out == ""
    assert err == "formation: completion: expected one of bash, zsh, fish, got 'tcsh'\n"


def test_a_scenario_with_a_stray_sweep_key_is_checked_as_a_scenario(tmp_path, capsys):
    """A scenario file with a top-level ``dt`` (a sweep spec's key) fails in check exactly as in run."""
    from pathlib import Path

    text = (Path(__file__).parents[1] / "src/formation/scenarios/paper.toml").read_text()
    f = tmp_path / "stray.toml"
    f.write_text("dt = 0.01\n" + text)
    from formation.cli import main

    codes = []
    errs = []
    for argv in (["check", str(f)], ["run", str(f), "--out", str(tmp_path / "o"), "--no-figures"]):
        try:
            main(argv)
            codes.append(0)
        except SystemExit as e:
            codes.append(e.code)
        errs.append(capsys.readouterr().err)
    assert codes == [2, 2]
    assert errs[0] == errs[1] and "dt: unknown key" in errs[0]
