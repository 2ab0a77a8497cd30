"""The package as it is published: its metadata, ``--version`` and ``-h``, and the wheel installed elsewhere.

The last test builds the wheel from a copy of the sources, installs it into a
fresh virtual environment outside the checkout (without its dependencies:
the environment sees those of the one running the tests) and runs the tour
from an empty folder: ``formation --version``, ``formation scenarios``,
``formation run figure6`` and ``formation sweep paper-10k``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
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


def _setuptools_problem() -> str | None:
    """Why the wheel cannot be built here without the network (``None``: it can)."""
    from importlib.metadata import PackageNotFoundError, version

    from packaging.version import Version

    try:
        have = version("setuptools")
    except PackageNotFoundError:
        have = None
    if have is None or Version(have) < Version("77"):
        return (f"building the wheel offline needs setuptools >= 77 (SPDX licences) in this environment, found "
                f"{have or 'none'}: pip install -e '.[test]'")
    return None


def _copy_sources(dest: Path) -> Path:
    """What the wheel is built from (pyproject.toml, README.md, LICENSE, src/), copied: the checkout stays as it is."""
    dest.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, dest / name)
    shutil.copytree(ROOT / "src", dest / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    return dest


def _clean_env(**extra: str) -> dict[str, str]:
    """This environment without what would put the checkout's sources on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    return {**env, "MPLBACKEND": "Agg", **extra}


def _ok(r: subprocess.CompletedProcess, what: str) -> str:
    assert r.returncode == 0, f"{what}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "warning" not in r.stderr.lower(), f"{what}: {r.stderr}"
    return r.stdout


@pytest.mark.skipif(_setuptools_problem() is not None, reason=_setuptools_problem() or "")
def test_the_wheel_installed_elsewhere_runs_the_tour(tmp_path):
    """Done when: the wheel, in a fresh environment outside the checkout, runs the tour from an empty folder."""
    import zipfile

    src = _copy_sources(tmp_path / "sources")
    dist = tmp_path / "dist"
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "--quiet",
         "--wheel-dir", str(dist), str(src)],
        capture_output=True, text=True, timeout=600, env=_clean_env(), cwd=tmp_path,
    )
    _ok(built, "pip wheel")
    (wheel,) = dist.glob("formation_control-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        (meta_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = zf.read(meta_name).decode()
    shipped = {n.removeprefix("formation/scenarios/") for n in names if n.startswith("formation/scenarios/")}
    assert {f"{p.stem}.toml" for p in (ROOT / "src/formation/scenarios").glob("*.toml")} <= shipped
    assert {f"sweeps/{p.stem}.toml" for p in (ROOT / "src/formation/scenarios/sweeps").glob("*.toml")} <= shipped
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "\nName: formation-control\n" in meta and "\nLicense-Expression: MIT\n" in meta
    assert f"\nVersion: {fm.__version__}\n" in meta and "\nLicense: " not in meta

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300,
                   env=_clean_env())
    python = venv / "bin" / "python"
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True, env=_clean_env()).stdout.strip()
    # The dependencies from this environment (offline), after the venv's own packages; a plain path line, so
    # that this environment's own .pth files (an editable install of the checkout) are not run.
    outer = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    Path(site, "_outer_dependencies.pth").write_text("".join(f"{p}\n" for p in outer))
    installed = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "--quiet",
         str(wheel)],
        capture_output=True, text=True, timeout=600, env=_clean_env(),
    )
    _ok(installed, "pip install")

    empty = tmp_path / "empty"
    empty.mkdir()
    env = _clean_env(NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    formation = str(venv / "bin" / "formation")

    def cli(*args: str) -> str:
        return _ok(subprocess.run([formation, *args], capture_output=True, text=True, timeout=600, env=env,
                                  cwd=empty), f"formation {' '.join(args)}")

    where = _ok(subprocess.run([python, "-c", "import formation; print(formation.__file__)"], capture_output=True,
                               text=True, env=env, cwd=empty), "import formation")
    assert Path(where.strip()).is_relative_to(venv), where  # the installed copy, not the checkout's
    assert cli("--version") == f"formation {fm.__version__} (formation-control)\n"
    scenarios, specs = cli("scenarios").split("sweep specs (formation sweep NAME):\n")
    assert scenarios.startswith("scenarios (formation run NAME):\n")
    for section in (scenarios, specs):
        assert len([line for line in section.splitlines() if line.startswith("  ")]) >= 8, section
    assert "figure6 [proposed]: contact=false" in cli("run", "figure6", "--out", "f6")
    assert (empty / "f6" / "trajectories.png").is_file() and (empty / "f6" / "summary.json").is_file()
    out = cli("sweep", "paper-10k", "--trials", "20", "--supervisors", "vr-only,proposed", "--out", "s",
              "--no-progress")
    assert "40 rows -> s/results.parquet" in out
    assert sorted(p.name for p in empty.iterdir()) == ["f6", "s"]
