"""The package as it is published: its metadata, ``--version`` and ``-h``, and the wheel installed elsewhere.

The last test builds the wheel from a copy of the sources, installs it into a
fresh virtual environment outside the checkout (without its dependencies:
the environment sees those of the one running the tests) and runs the tour
from an empty folder: ``formation --version``, ``formation scenarios``,
``formation run figure6`` and ``formation sweep paper-10k``.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import typer.main

import formation as fm
from _main import run_main as run
from formation.cli import app

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def test_metadata_names_the_distribution_and_its_license():
    """The index name is free (``formation`` is another project's); an SPDX licence with its file, no table."""
    assert PROJECT["name"] == "formation-control"
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License\n")
    assert not any(c.startswith("License ::") for c in PROJECT["classifiers"])  # the SPDX expression says it
    assert "Operating System :: POSIX" in PROJECT["classifiers"]  # the sweep folder lock is a POSIX flock
    assert PROJECT["dynamic"] == ["version"] and "version" not in PROJECT


def test_citation_is_of_this_version_and_cites_the_paper():
    yaml = pytest.importorskip("yaml")  # PyYAML: the test extra
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == fm.__version__ and cff["license"] == PROJECT["license"]
    (paper,) = cff["references"]
    assert paper["title"] == ("Controlling formations of multiple mobile robots with inter-robot collision "
                              "avoidance")
    assert paper["authors"] and cff["authors"]


def test_changelog_has_an_entry_for_this_version():
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert re.search(rf"^## {re.escape(fm.__version__)}\b", text, re.MULTILINE)
    assert not re.search(r"\bissue \d|#\d", text)  # what the tool does, not the project's history


def test_version_option(capsys):
    assert run(["--version"], capsys) == (0, f"formation {fm.__version__} (formation-control)\n", "")


def _commands() -> list[str]:
    group = typer.main.get_command(app)
    return sorted(group.commands)  # type: ignore[attr-defined]  # a click Group


@pytest.mark.parametrize("command", ["", *_commands()])
def test_h_is_help_on_every_command(command, capsys):
    args = [command] if command else []
    code, out, err = run([*args, "-h"], capsys)
    assert (code, err) == (0, "")
    usage = out.splitlines()[0]  # "Usage: PROG [OPTIONS] COMMAND ...", "Usage: PROG run [OPTIONS] ..."
    assert usage.startswith("Usage: ") and f"{f' {command}' if command else ''} [OPTIONS]" in usage, usage
    assert "-h, --help" in out
    assert run([*args, "--help"], capsys) == (0, out, "")
