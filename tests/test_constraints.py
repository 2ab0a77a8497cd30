"""``constraints.txt`` (the versions the published tables were measured with) agrees with ``pyproject.toml``.

Every dependency ``pyproject.toml`` declares (core and every extra) is pinned
there exactly once, to a version its specifier admits: ``pip install -c
constraints.txt -e '.[fast,test]'`` then resolves, and a raised lower bound
cannot leave the constraints behind unnoticed.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def pins() -> dict[str, Version]:
    out: dict[str, Version] = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep, f"constraints.txt: {line!r} is not NAME==VERSION"
        key = canonicalize_name(name)
        assert key not in out, f"constraints.txt: {name} pinned twice"
        out[key] = Version(version)
    return out


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in project["optional-dependencies"].values():
        reqs += [Requirement(r) for r in extra]
    return reqs


def test_every_dependency_pinned_within_its_bounds():
    pinned = pins()
    for req in declared():
        key = canonicalize_name(req.name)
        assert key in pinned, f"constraints.txt has no pin of {req.name}"
        assert req.specifier.contains(pinned[key], prereleases=True), f"{req.name}=={pinned[key]} not in {req}"
