"""Fuzzing: mutated copies of valid scenarios through ``formation check`` and ``formation run``.

Every document is a valid scenario (the built-in paper scenario and
the built-in examples) with a few mutations: dropped keys, wrong
types, extreme and non-finite values (TOML has ``inf`` and ``nan``), unicode
names and keys, deep nesting, random extra keys, tables and lists swapped,
and raw-text damage. It is written with the small TOML writer below and run
in-process through ``formation.cli.main`` (a subprocess per document would be
too slow). Either a command succeeds (exit 0) or it exits 2 with exactly one
line ``formation: ...``; never a traceback, another exit code, or an output
folder left behind by a failed run.

``run`` gets ``--duration 0.05 --dt 0.01`` (5 steps), so that no valid
document can make a run long: the overrides apply only after the document's
own values have been validated, and the run-size limits (MAX_STEPS,
MAX_SAMPLES) are checked on those.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import shutil
import tempfile
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from formation.cli import main

#: 500 in CI; FORMATION_FUZZ_EXAMPLES=5000 for a longer hunt.
EXAMPLES = int(os.environ.get("FORMATION_FUZZ_EXAMPLES", "500"))
SEEDS = [resources.files("formation.scenarios").joinpath(f"{name}.toml").read_text("utf-8") for name in (
    "paper", "case1", "case2", "case3", "case4", "figure6", "target-near-line", "wedge5")]
DOCS = [tomllib.loads(text) for text in SEEDS]

# -- a small TOML writer -------------------------------------------------------------

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _string(s: str) -> str:
    # JSON escapes are TOML escapes; TOML also forbids a raw DEL.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else _string(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """Scalars first, then ``[table]`` for tables and ``[[name]]`` for arrays of tables."""
    lines, tables = [], []
    for k, v in doc.items():
        if isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)):
            tables.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in tables:
        for body in [v] if isinstance(v, dict) else v:
            lines += ["", f"[{_key(k)}]" if isinstance(v, dict) else f"[[{_key(k)}]]"]
            lines += [f"{_key(kk)} = {_value(x)}" for kk, x in body.items()]
    return "\n".join(lines) + "\n"


def test_writer_round_trips_the_seeds():
    for doc in DOCS:
        assert tomllib.loads(to_toml(doc)) == doc
    odd = {"a": [math.inf, -0.0, 1e308], "é\n": {"x": "\x00\x7f☃"}, "f": [{"b": 1}, {"b": {"c": [[]]}}]}
    back = tomllib.loads(to_toml(odd))
    assert back["a"][0] == math.inf and back["é\n"] == odd["é\n"] and back["f"] == odd["f"]


# -- mutations -------------------------------------------------------------------------

text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
names = st.one_of(
    text,
    st.sampled_from(["R", "F1", "F2", "", " ", "F,1", 'F"1', "F\n1", "☃", "Ω-robot", "..", "a/b", "ℝ" * 40]),
    st.sampled_from(["Робот", "ロボット", "F\u00e9", "🤖", "F 1", "x" * 200]),
)
extreme_floats = st.sampled_from(
    [math.inf, -math.inf, math.nan, 1e308, -1e308, 1e300, -1e300, 1e10, 1e9, 5e-324, 1e-300, 0.0, -0.0, -1.0,
     0.5, 2.0, 1e-9]
)
extreme_ints = st.sampled_from([0, -1, 1, 2, 10**9, 2**63 - 1, -(2**63), 10**18])


def nested(depth: int) -> Any:
    node: Any = 1.0
    for k in range(depth):
        node = [node] if k % 2 else {"k": node}
    return node


values = st.one_of(
    extreme_floats,
    extreme_ints,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.booleans(),
    names,
    st.lists(extreme_floats, max_size=4),
    st.lists(st.one_of(extreme_floats, text, st.booleans()), min_size=2, max_size=3),
    st.dictionaries(text, extreme_floats, max_size=3),
    st.integers(1, 60).map(nested),
    st.builds(list),  # fresh objects: a mutation may later add to them
    st.builds(dict),
)


def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every location in the document (not the root)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        out.append((*prefix, k))
        out += paths(v, (*prefix, k))
    return out


def containers(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every table of the document, root included."""
    out = [prefix] if isinstance(node, dict) else []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        out += containers(v, (*prefix, k))
    return out


def at(doc: Any, path: tuple) -> Any:
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def documents(draw) -> str:
    doc = copy.deepcopy(draw(st.sampled_from(DOCS)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["drop", "set", "set", "scale", "tweak", "tweak", "extra", "rename", "swap"]))
        locs = paths(doc)
        if kind == "extra":
            where = draw(st.sampled_from(containers(doc)))
            at(doc, where)[draw(st.one_of(text, st.sampled_from(["D", "dt", "offset", "Name", "velocity"])))] = (
                draw(values)
            )
            continue
        if not locs:
            break
        path = draw(st.sampled_from(locs))
        parent, key = at(doc, path[:-1]), path[-1]
        if kind == "drop":
            del parent[key]
        elif kind == "set":
            parent[key] = draw(values)
        elif kind == "scale" and isinstance(parent[key], int | float) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-300, 1e300, 10**12, math.inf]))
        elif kind == "tweak" and isinstance(parent[key], int | float) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.floats(0.5, 2.0)) + draw(st.sampled_from([0.0, 0.0, 1e-6, -3.0, 7.5]))
        elif kind == "rename" and "follower" in doc and isinstance(doc["follower"], list) and doc["follower"]:
            f = draw(st.sampled_from(doc["follower"]))
            if isinstance(f, dict):
                f["name"] = draw(names)
        elif kind == "swap":
            v = parent[key]
            parent[key] = [v] if isinstance(v, dict) else ({"x": v} if isinstance(v, list) else {"v": v})
    out = to_toml(doc)
    damage = draw(st.sampled_from(["none"] * 8 + ["truncate", "insert", "duplicate", "deep", "bom"]))
    if damage == "truncate":
        out = out[: draw(st.integers(0, len(out)))]
    elif damage == "insert":
        i = draw(st.integers(0, len(out)))
        out = out[:i] + draw(st.sampled_from(["=", "[", "]", '"', "\n", "{", "#", "\x00", "é"])) + out[i:]
    elif damage == "duplicate":
        lines = out.splitlines()
        i = draw(st.integers(0, len(lines) - 1)) if lines else 0
        out = "\n".join(lines[: i + 1] + lines[i:]) + "\n"
    elif damage == "deep":
        depth = draw(st.sampled_from([100, 900, 5000]))
        out = "deep = " + "[" * depth + "]" * depth + "\n" + out
    elif damage == "bom":
        out = "\ufeff" + out
    return out


# -- the fuzz test ---------------------------------------------------------------------


def call(capsys, args: list[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException as exc:  # anything else escaping main is a bug
        raise AssertionError(f"formation {' '.join(args[:1])} raised {type(exc).__name__}: {exc}") from exc
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_failure(code: int, err: str, doc: str) -> None:
    assert code in (0, 2), f"exit {code}: {err!r}\n--- document ---\n{doc}"
    assert "Traceback" not in err, err
    if code == 2:
        assert err.endswith("\n") and err.count("\n") == 1 and err.startswith("formation: "), repr(err)


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(doc=documents())
def test_fuzz_check_and_run(doc, capsys, tmp_path_factory):
    work = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    try:
        f = work / "doc.toml"
        f.write_text(doc, encoding="utf-8", errors="surrogatepass")
        code_c, _, err_c = call(capsys, ["check", str(f)])
        assert_clean_failure(code_c, err_c, doc)
        reason = err_c.split(": ")[2] if err_c.count(": ") >= 3 else "file"
        event("valid" if code_c == 0 else "syntax" if "TOML syntax" in err_c else reason.split(".")[0][:12])
        out = work / "OUT"
        code_r, _, err_r = call(
            capsys, ["run", str(f), "--duration", "0.05", "--dt", "0.01", "--no-figures", "--out", str(out)]
        )
        assert_clean_failure(code_r, err_r, doc)
        if code_r == 0:
            assert (out / "trajectory.csv").is_file() and (out / "summary.json").is_file()
        else:
            assert not out.exists(), err_r
        assert sorted(p.name for p in work.iterdir()) == (["OUT", "doc.toml"] if code_r == 0 else ["doc.toml"])
        if code_c == 2:  # the same document fails the same way in run
            assert code_r == 2 and err_r == err_c, (err_c, err_r)
        else:
            assert code_r == 0, f"check passed but run failed: {err_r}\n--- document ---\n{doc}"
    finally:
        shutil.rmtree(work, ignore_errors=True)


# -- sweep specs (issue 12) ---------------------------------------------------------------------------

#: Mutated sweep specs per run (each one read, and run when it is valid and short).
SPEC_EXAMPLES = int(os.environ.get("FORMATION_FUZZ_SPEC_EXAMPLES", "60"))
SPEC_DOCS = [
    {"scenario": "paper", "trials": 2, "seed": 3, "supervisors": ["vr-only"], "chunk": 1, "duration": 0.5,
     "dt": 0.05},
    {"scenario": "paper", "trials": 2, "seed": 1, "supervisors": ["vr-only", "proposed"], "duration": 0.5,
     "dt": 0.05, "gains": {"vr": 1.0, "ll": [1.0, 0.8]},
     "draw": {"radius": [12.0, 30.0], "heading": [-0.5, 0.5], "vr": [0.5, 2.0], "ll": [0.3, 1.5],
              "offsets": [[[10.0, 10.0], [-10.0, 1.0]], [[-10.0, 10.0], [10.0, 2.0]]]}},
]


@st.composite
def spec_documents(draw) -> str:
    doc = copy.deepcopy(draw(st.sampled_from(SPEC_DOCS)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["drop", "set", "set", "scale", "extra"]))
        locs = paths(doc)
        if kind == "extra":
            at(doc, draw(st.sampled_from(containers(doc))))[
                draw(st.one_of(text, st.sampled_from(["radius", "trials", "seed", "draw", "vr"])))
            ] = draw(values)
            continue
        path = draw(st.sampled_from(locs))
        parent, key = at(doc, path[:-1]), path[-1]
        if kind == "drop":
            del parent[key]
        elif kind == "set":
            parent[key] = draw(values)
        elif isinstance(parent[key], int | float) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e-300, 1e300, 10**12, math.inf]))
    out = to_toml(doc)
    damage = draw(st.sampled_from(["none"] * 6 + ["truncate", "insert", "deep", "bom"]))
    if damage == "truncate":
        out = out[: draw(st.integers(0, len(out)))]
    elif damage == "insert":
        i = draw(st.integers(0, len(out)))
        out = out[:i] + draw(st.sampled_from(["=", "[", "]", '"', "\n", "{", "\x00"])) + out[i:]
    elif damage == "deep":
        out = "deep = " + "[" * 5000 + "]" * 5000 + "\n" + out
    elif damage == "bom":
        out = "\ufeff" + out
    return out


def _short(path: Path) -> bool:
    """Whether the spec, if valid, is a short sweep (so that running it is cheap); invalid ones are run."""
    from formation.scenario import ScenarioError
    from formation.sweep import is_sweep_spec, load_sweep_spec

    if not is_sweep_spec(path):
        return True
    try:
        sp = load_sweep_spec(path)
    except ScenarioError:
        return True
    return sp.trials * len(sp.supervisors) * sp.base.sim.steps <= 2_000


@settings(
    max_examples=SPEC_EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(doc=spec_documents())
def test_fuzz_sweep_specs(doc, capsys, tmp_path_factory):
    """Mutated sweep specs: exit 0, or exit 2 with one line ``formation: ...`` and no output folder; no traceback."""
    work = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    try:
        f = work / "spec.toml"
        f.write_text(doc, encoding="utf-8", errors="surrogatepass")
        if not _short(f):
            event("valid, long: not run")
            return
        out = work / "OUT"
        code, _, err = call(capsys, ["sweep", str(f), "--out", str(out), "--no-progress"])
        assert_clean_failure(code, err, doc)
        event("ok" if code == 0 else err.split(": ")[2][:20] if err.count(": ") >= 3 else "file")
        if code == 0:
            assert (out / "results.parquet").is_file() and (out / "sweep.json").is_file()
        else:
            assert not out.exists(), err
    finally:
        shutil.rmtree(work, ignore_errors=True)
