"""Scenario files (TOML) -> frozen, validated :class:`Scenario` objects.

The file format is in ``docs/scenarios.md`` and the contract. Every problem is
reported as a :class:`ScenarioError` whose message is one line naming the
file, the key path (``follower[1].offset``) and what was expected. Unknown
keys are errors, with a "did you mean" suggestion.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from formation.params import Gains, LLParams, RobotParams, SimParams, SwitchParams
from formation.plant import Plant

__all__ = [
    "MAX_MAGNITUDE",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MIN_LENGTH",
    "FollowerSpec",
    "ReferenceSpec",
    "Scenario",
    "ScenarioError",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
]

#: Largest number of saved robot samples ((steps / save_every + 1) x robots) a
#: run may hold. A saved sample takes about ``BYTES_PER_SAMPLE`` bytes of memory
#: while the run is simulated and about ``CSV_BYTES_PER_SAMPLE`` bytes of
#: ``trajectory.csv``. A run past it is refused; shrink it with ``sim.save_every``,
#: ``sim.dt`` or ``sim.duration``, or change this number from Python.
MAX_SAMPLES = 20_000_000
#: Largest number of integration steps (``duration / dt``) of a run, saved or not
#: (about a day of computing at 1 ms a step).
MAX_STEPS = 100_000_000
#: Largest magnitude of any finite number in a scenario except ``sim.duration``
#: and ``sim.dt`` (those are bounded through ``MAX_STEPS``). Positions of 1e9 m
#: still resolve 1e-7 m in double precision; beyond, squares of distances and
#: gains times errors head for overflow.
MAX_MAGNITUDE = 1e9
#: Smallest body radius ``D`` and VR clearance ``l`` [m], and smallest l-l
#: ``damping``: inputs scale as ``1 / l``, ``1 / D`` and ``1 / damping``.
MIN_LENGTH = 1e-6
#: Rough memory per saved sample while simulating [bytes] (measured: 45; the
#: trajectory is preallocated, positions, inputs and a one-byte mode).
BYTES_PER_SAMPLE = 60
#: Rough size of one row of ``trajectory.csv`` [bytes] (measured: 44).
CSV_BYTES_PER_SAMPLE = 45
#: Largest scenario file read [bytes].
MAX_FILE_BYTES = 10_000_000


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newline, tab, NUL ...) escaped."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str(err)`` is one line for the user.

    Attributes
    ----------
    source : str
        The file (or built-in name) the scenario came from.
    key : str
        The key path, e.g. ``follower[1].offset`` (empty for file-level problems).
    message : str
        What was expected.
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(one_line(where + message))


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference robot: its name, initial pose and constant input."""

    name: str = "R"
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float] = (1.0, 0.0)


@dataclass(frozen=True)
class FollowerSpec:
    """A follower: name, initial pose and the ``(r, l)`` clearances of its VR."""

    name: str
    pose: tuple[float, float, float]
    offset: tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Followers are in priority order (first = highest).

    Build one from a file with :func:`load_scenario`, from a dict with
    :func:`parse_scenario`, or directly; :meth:`validate` runs on construction.
    """

    reference: ReferenceSpec
    followers: tuple[FollowerSpec, ...]
    name: str = "scenario"
    supervisor: str = "proposed"
    robot: RobotParams = field(default_factory=RobotParams)
    sim: SimParams = field(default_factory=SimParams)
    gains: Gains = field(default_factory=Gains)
    ll: LLParams = field(default_factory=LLParams)
    switching: SwitchParams = field(default_factory=SwitchParams)
    source: str = "<scenario>"

    def __post_init__(self) -> None:
        self.validate()

    # -- derived ---------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """Robot names, reference first."""
        return (self.reference.name, *(f.name for f in self.followers))

    def with_options(
        self,
        *,
        dt: float | None = None,
        duration: float | None = None,
        supervisor: str | None = None,
    ) -> Scenario:
        """A copy with simulation options overridden (validated again)."""
        sim = self.sim
        if dt is not None:
            sim = replace(sim, dt=float(dt))
        if duration is not None:
            sim = replace(sim, duration=float(duration))
        return replace(self, sim=sim, supervisor=supervisor or self.supervisor)

    def to_plant(self) -> Plant:
        """This scenario as a batch of one (:class:`formation.plant.Plant`)."""
        rp = self.robot
        q0 = np.array([self.reference.pose, *(f.pose for f in self.followers)], dtype=float)
        offset = np.array([(0.0, 0.0), *(f.offset for f in self.followers)], dtype=float)

        def one(x: float) -> np.ndarray:
            return np.array([x], dtype=float)

        return Plant(
            names=self.names,
            q0=q0[None],
            offset=offset[None],
            u_ref=np.array([self.reference.velocity], dtype=float),
            D=one(rp.D),
            d=one(rp.d),
            delta=one(rp.delta),
            v_max=one(rp.v_max),
            omega_max=one(rp.omega_max),
            comm_range=one(rp.comm_range),
            k_vr=np.array([self.gains.vr], dtype=float),
            k_ll=np.array([self.gains.ll], dtype=float),
            dt=self.sim.dt,
            steps=self.sim.steps,
            save_every=self.sim.save_every,
            ll=self.ll,
            switch=self.switching,
        )

    def warnings(self) -> list[str]:
        """Things that are allowed but worth telling (robots starting inside a safety circle)."""
        out = []
        poses = [self.reference.pose, *(f.pose for f in self.followers)]
        names = self.names
        thr = self.robot.safety
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                rho = math.dist(poses[i][:2], poses[j][:2])
                if rho <= thr:
                    out.append(
                        f"{names[i]} and {names[j]} start {rho:.3g} m apart, inside the "
                        f"safety distance 2(D+d) = {thr:.3g} m"
                    )
        return out

    # -- validation ------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`ScenarioError` on the first problem found."""
        src = self.source
        rp, sp = self.robot, self.sim

        def need(ok: bool, key: str, msg: str) -> None:
            if not ok:
                raise ScenarioError(src, key, msg)

        self._check_numbers(need)
        need(rp.D > 0, "robot.D", f"expected a body radius > 0, got {rp.D:g}")
        need(rp.D >= MIN_LENGTH, "robot.D", f"expected a body radius >= {MIN_LENGTH:g} m (l-l inputs scale as 1/D), "
             f"got {rp.D:g}")
        need(rp.d >= 0, "robot.d", f"expected a clearance >= 0, got {rp.d:g}")
        need(rp.delta > 0, "robot.delta", f"expected a margin > 0, got {rp.delta:g}")
        for k in ("v_max", "omega_max", "comm_range"):
            need(getattr(rp, k) > 0, f"robot.{k}", f"expected a limit > 0, got {getattr(rp, k):g}")
        need(sp.dt > 0, "sim.dt", f"expected a step > 0, got {sp.dt:g}")
        need(sp.duration > 0, "sim.duration", f"expected a duration > 0, got {sp.duration:g}")
        need(sp.dt <= sp.duration, "sim.dt", f"expected dt <= duration ({sp.duration:g}), got {sp.dt:g}")
        need(sp.save_every >= 1, "sim.save_every", f"expected an integer >= 1, got {sp.save_every}")
        for k in ("vr", "ll"):
            g = getattr(self.gains, k)
            need(all(x > 0 for x in g), f"gains.{k}", f"expected gains > 0, got {list(g)}")
            need(
                max(g) * sp.dt < 2,
                f"gains.{k}",
                f"expected gain x dt < 2 (with a larger step each correction overshoots and the loop diverges), "
                f"got {max(g):g} x {sp.dt:g} = {max(g) * sp.dt:g}; lower gains.{k} or sim.dt",
            )
        need(self.ll.sing_threshold > 0, "ll.sing_threshold", "expected a value > 0")
        need(self.ll.damping > 0, "ll.damping", "expected a value > 0")
        need(self.ll.damping >= MIN_LENGTH, "ll.damping", f"expected a value >= {MIN_LENGTH:g} "
             f"(l-l inputs near the singular line scale as 1/damping), got {self.ll.damping:g}")
        need(self.ll.min_length > 0, "ll.min_length", "expected a value > 0")
        swp = self.switching
        for k in ("min_dwell", "hysteresis", "circle_margin", "line_margin"):
            need(getattr(swp, k) >= 0, f"switching.{k}", f"expected a value >= 0, got {getattr(swp, k):g}")
        for k in ("exit_tol", "max_dwell"):
            need(getattr(swp, k) > 0, f"switching.{k}", f"expected a value > 0, got {getattr(swp, k):g}")
        from formation.supervisor.base import is_supervisor_name, unknown_supervisor

        need(is_supervisor_name(self.supervisor), "supervisor", str(unknown_supervisor(self.supervisor)))
        need(_folder_name_ok(self.name), "name", f"expected a name usable as a folder name {_NAME_RULE}, "
             f"got {self.name!r}")
        need(len(self.followers) >= 1, "follower", "expected at least one [[follower]] table")
        v_ref = self.reference.velocity[0]
        need(v_ref > 0, "reference.velocity", f"expected v > 0 (paper assumption iii), got {v_ref:g}")
        _check_robot_name(need, self.reference.name, "reference.name")
        seen: dict[str, str] = {self.reference.name: "reference.name"}
        for i, f in enumerate(self.followers):
            key = f"follower[{i}]"
            _check_robot_name(need, f.name, f"{key}.name")
            if f.name in seen:
                need(False, f"{key}.name", f"name {f.name!r} is already used by {seen[f.name]}")
            seen[f.name] = f"{key}.name"
            need(
                f.offset[1] > 0,
                f"{key}.offset",
                f"expected l > 0 in (r, l) (VR tracking is unstable for l <= 0: a follower "
                f"cannot trail abreast or ahead; see docs/control.md), got l = {f.offset[1]:g}",
            )
            need(
                f.offset[1] >= MIN_LENGTH,
                f"{key}.offset",
                f"expected l >= {MIN_LENGTH:g} m in (r, l) (VR tracking inputs scale as 1/l), got l = {f.offset[1]:g}",
            )
        poses = [self.reference.pose, *(f.pose for f in self.followers)]
        names = self.names
        keys = ["reference.pose", *(f"follower[{i}].pose" for i in range(len(self.followers)))]
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                rho = math.dist(poses[i][:2], poses[j][:2])
                need(
                    rho >= 2 * rp.D,
                    keys[j],
                    f"{names[j]} overlaps {names[i]} at the start ({rho:.3g} m apart, "
                    f"bodies need 2D = {2 * rp.D:g} m)",
                )
        ratio = sp.duration / sp.dt  # inf when it overflows
        need(
            ratio <= MAX_STEPS,
            "sim",
            f"run too large: {f'{ratio:.3g}' if math.isfinite(ratio) else 'more than 1e308'} steps "
            f"(sim.duration / sim.dt) exceeds the limit of {MAX_STEPS:,} "
            f"(formation.scenario.MAX_STEPS); raise sim.dt or lower sim.duration",
        )
        steps = sp.steps
        samples = (steps // sp.save_every + 1) * len(poses)
        need(
            samples <= MAX_SAMPLES,
            "sim",
            f"run too large: {samples:,} saved samples ((steps / save_every + 1) x robots = "
            f"({steps:,} / {sp.save_every} + 1) x {len(poses)}; about {_size(samples * BYTES_PER_SAMPLE)} "
            f"of memory and {_size(samples * CSV_BYTES_PER_SAMPLE)} of trajectory.csv) exceeds the limit of "
            f"{MAX_SAMPLES:,} (formation.scenario.MAX_SAMPLES); raise sim.save_every or sim.dt, "
            f"or lower sim.duration",
        )

    def _check_numbers(self, need: Any) -> None:
        """Types, shapes, finiteness and magnitude of every number (files and Python alike)."""
        rp, sp = self.robot, self.sim

        def num(key: str, x: Any, inf_ok: bool = False, bounded: bool = True) -> None:
            need(isinstance(x, Real) and not isinstance(x, bool), key, f"expected a number, got {_kind(x)}")
            try:
                xf = float(x)
            except OverflowError:
                need(False, key, "expected a number, got an integer too large for a float")
            need(not math.isnan(xf), key, "expected a finite number, got nan")
            need(inf_ok or not math.isinf(xf), key, f"expected a finite number, got {xf}")
            need(not bounded or not math.isfinite(xf) or abs(xf) <= MAX_MAGNITUDE, key, _too_big(xf))

        def vec(key: str, v: Any, n: int, what: str) -> None:
            need(isinstance(v, tuple | list) and len(v) == n, key, f"expected {what} ({n} numbers), got {_kind(v)}")
            for i, x in enumerate(v):
                num(f"{key}[{i}]", x)

        for k in ("D", "d", "delta"):
            num(f"robot.{k}", getattr(rp, k))
        for k in ("v_max", "omega_max", "comm_range"):
            num(f"robot.{k}", getattr(rp, k), inf_ok=True)
        num("sim.duration", sp.duration, bounded=False)
        num("sim.dt", sp.dt, bounded=False)
        need(
            isinstance(sp.save_every, Integral) and not isinstance(sp.save_every, bool),
            "sim.save_every",
            f"expected an integer, got {_kind(sp.save_every)}",
        )
        vec("gains.vr", self.gains.vr, 2, "gains [kx, ky]")
        vec("gains.ll", self.gains.ll, 2, "gains [a1, a2]")
        for k in ("sing_threshold", "damping", "min_length"):
            num(f"ll.{k}", getattr(self.ll, k))
        for k in ("min_dwell", "hysteresis", "exit_tol", "circle_margin", "line_margin"):
            num(f"switching.{k}", getattr(self.switching, k))
        num("switching.max_dwell", self.switching.max_dwell, inf_ok=True)
        vec("reference.pose", self.reference.pose, 3, "a pose [x, y, theta]")
        vec("reference.velocity", self.reference.velocity, 2, "an input [v, omega]")
        for i, f in enumerate(self.followers):
            vec(f"follower[{i}].pose", f.pose, 3, "a pose [x, y, theta]")
            vec(f"follower[{i}].offset", f.offset, 2, "clearances [r, l]")


_NAME_RULE = "(not empty, not '.' or '..', no '/' or '\\', no control characters or edge spaces)"


def _folder_name_ok(name: Any) -> bool:
    """A scenario name that ``out/<name>`` can use without leaving ``out/``."""
    return (
        isinstance(name, str)
        and name not in ("", ".", "..")
        and name.isprintable()
        and name == name.strip()
        and "/" not in name
        and "\\" not in name
    )


def _check_robot_name(need: Any, name: Any, key: str) -> None:
    """Robot names go unquoted into CSV rows: no commas, quotes or control characters."""
    need(isinstance(name, str), key, f"expected a string, got {_kind(name)}")
    need(name != "", key, "expected a non-empty name")
    need(
        name.isprintable() and name == name.strip() and "," not in name and '"' not in name,
        key,
        f"expected a name without commas, double quotes, control characters or edge spaces, got {name!r}",
    )


def _too_big(x: float) -> str:
    return (
        f"expected a number between {-MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g} "
        f"(formation.scenario.MAX_MAGNITUDE), got {x:g}"
    )


def _size(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


# ---------------------------------------------------------------------------
# TOML parsing
# ---------------------------------------------------------------------------

_TOP_KEYS = ("name", "supervisor", "robot", "sim", "gains", "ll", "switching", "reference", "follower")
_REF_KEYS = ("name", "pose", "velocity")
_FOL_KEYS = ("name", "pose", "offset")


class _Reader:
    """Typed access to a TOML table with key paths for messages."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(self.source, key, msg)

    def table(self, data: Any, key: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            raise self.fail(key, f"expected a table, got {_kind(data)}")
        for k in data:
            if k not in allowed:
                hint = difflib.get_close_matches(str(k)[:100], allowed, n=1)
                more = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(allowed)}"
                shown = str(k) if len(str(k)) <= 60 else str(k)[:60] + "..."
                raise self.fail(f"{key}.{shown}" if key else shown, f"unknown key{more}")
        return data

    def number(self, value: Any, key: str, *, finite: bool = True, bounded: bool = True) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {_kind(value)}")
        try:
            x = float(value)
        except OverflowError:
            raise self.fail(key, "expected a number, got an integer too large for a float") from None
        if math.isnan(x) or (finite and math.isinf(x)):
            raise self.fail(key, f"expected a finite number, got {value}")
        if bounded and math.isfinite(x) and abs(x) > MAX_MAGNITUDE:
            raise self.fail(key, _too_big(x))
        return x

    def integer(self, value: Any, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_kind(value)}")
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {_kind(value)}")
        return value

    def vector(self, value: Any, key: str, n: int, what: str) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(key, f"expected {what} (a list of {n} numbers), got {_kind(value)}")
        return tuple(self.number(x, f"{key}[{i}]") for i, x in enumerate(value))

    def pair_or_scalar(self, value: Any, key: str) -> tuple[float, float]:
        if isinstance(value, list):
            return self.vector(value, key, 2, "a number or [x, y]")  # type: ignore[return-value]
        x = self.number(value, key)
        return (x, x)

    def params(self, data: Any, key: str, cls: type, infinite_ok: tuple[str, ...] = ()) -> Any:
        names = tuple(f.name for f in fields(cls))
        tbl = self.table(data, key, names)
        kw: dict[str, Any] = {}
        types = {f.name: f.type for f in fields(cls)}
        for k, v in tbl.items():
            kk = f"{key}.{k}"
            t = types[k]
            if t in ("int", int):
                kw[k] = self.integer(v, kk)
            elif t in ("str", str):
                kw[k] = self.string(v, kk)
            elif "tuple" in str(t):
                kw[k] = self.pair_or_scalar(v, kk)
            else:
                kw[k] = self.number(v, kk, finite=k not in infinite_ok, bounded=cls is not SimParams)
        try:
            return cls(**kw)
        except ValueError as err:  # a dataclass's own check, e.g. "damping: expected a value > 0, got -1"
            msg = str(err)
            field_name, sep, rest = msg.partition(": ")
            if sep and field_name in names:
                raise self.fail(f"{key}.{field_name}", rest) from None
            raise self.fail(key, msg) from None


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 40 else "a string"
    if isinstance(value, int | float):
        text = str(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
        return f"a number ({text})"
    if isinstance(value, tuple):
        return f"a tuple of {len(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document (a dict)."""
    rd = _Reader(source)
    top = rd.table(data, "", _TOP_KEYS)
    kw: dict[str, Any] = {"source": source}
    if "name" in top:
        kw["name"] = rd.string(top["name"], "name")
    else:
        kw["name"] = Path(source).stem if source.endswith(".toml") else "scenario"
    if "supervisor" in top:
        from formation.supervisor.base import is_supervisor_name, unknown_supervisor

        sup = rd.string(top["supervisor"], "supervisor")
        if not is_supervisor_name(sup):
            raise rd.fail("supervisor", str(unknown_supervisor(sup)))
        kw["supervisor"] = sup
    if "robot" in top:
        kw["robot"] = rd.params(top["robot"], "robot", RobotParams, ("v_max", "omega_max", "comm_range"))
    if "sim" in top:
        kw["sim"] = rd.params(top["sim"], "sim", SimParams)
    if "gains" in top:
        kw["gains"] = rd.params(top["gains"], "gains", Gains)
    if "ll" in top:
        kw["ll"] = rd.params(top["ll"], "ll", LLParams)
    if "switching" in top:
        kw["switching"] = rd.params(top["switching"], "switching", SwitchParams, ("max_dwell",))
    if "reference" not in top:
        raise rd.fail("reference", "missing required table [reference]")
    ref = rd.table(top["reference"], "reference", _REF_KEYS)
    for k in ("pose", "velocity"):
        if k not in ref:
            raise rd.fail(f"reference.{k}", "missing required key")
    kw["reference"] = ReferenceSpec(
        name=rd.string(ref.get("name", "R"), "reference.name"),
        pose=rd.vector(ref["pose"], "reference.pose", 3, "a pose [x, y, theta]"),  # type: ignore[arg-type]
        velocity=rd.vector(ref["velocity"], "reference.velocity", 2, "an input [v, omega]"),  # type: ignore[arg-type]
    )
    if "follower" not in top:
        raise rd.fail("follower", "missing required [[follower]] tables (at least one)")
    fols = top["follower"]
    if not isinstance(fols, list):
        raise rd.fail("follower", f"expected an array of tables [[follower]], got {_kind(fols)}")
    followers = []
    for i, f in enumerate(fols):
        key = f"follower[{i}]"
        tbl = rd.table(f, key, _FOL_KEYS)
        for k in _FOL_KEYS:
            if k not in tbl:
                raise rd.fail(f"{key}.{k}", "missing required key")
        followers.append(
            FollowerSpec(
                name=rd.string(tbl["name"], f"{key}.name"),
                pose=rd.vector(tbl["pose"], f"{key}.pose", 3, "a pose [x, y, theta]"),  # type: ignore[arg-type]
                offset=rd.vector(tbl["offset"], f"{key}.offset", 2, "clearances [r, l]"),  # type: ignore[arg-type]
            )
        )
    kw["followers"] = tuple(followers)
    return Scenario(**kw)


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names and their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("formation.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            text = entry.read_text(encoding="utf-8")
            first = text.splitlines()[0] if text else ""
            out[entry.name[:-5]] = first.lstrip("# ").strip()
    return out


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a TOML file path or a built-in name (``paper``).

    Raises
    ------
    ScenarioError
        With a one-line message for every problem: missing or unreadable
        file, TOML syntax (with line and column), schema and values.
    """
    spec_s = str(spec)
    if not spec_s.strip():
        raise ScenarioError("''", "", "expected a scenario file (.toml) or a built-in name")
    path = Path(spec_s)
    try:
        exists = path.exists()
    except (OSError, ValueError) as err:  # a name too long, a NUL byte
        raise ScenarioError(spec_s, "", f"cannot read file ({getattr(err, 'strerror', None) or err})") from None
    if not spec_s.endswith(".toml") and not exists and "/" not in spec_s and "\\" not in spec_s:
        known = builtin_scenarios()
        if spec_s not in known:
            raise ScenarioError(
                spec_s, "", f"no such file and no built-in scenario of that name; built-ins: {', '.join(known)}"
            )
        text = resources.files("formation.scenarios").joinpath(spec_s + ".toml").read_text("utf-8")
        source = spec_s
    else:
        source = spec_s
        if not exists:
            raise ScenarioError(source, "", "file not found")
        if path.is_dir():
            raise ScenarioError(source, "", "is a directory, expected a scenario file (.toml)")
        try:
            with path.open("rb") as fh:
                raw = fh.read(MAX_FILE_BYTES + 1)
        except OSError as err:
            raise ScenarioError(source, "", f"cannot read file ({err.strerror or err})") from None
        if len(raw) > MAX_FILE_BYTES:
            raise ScenarioError(
                source, "", f"file too large for a scenario (more than {MAX_FILE_BYTES:,} bytes); expected a TOML file"
            )
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ScenarioError(source, "", "not a text file (expected UTF-8 TOML)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "", f"TOML syntax error: {err}") from None
    except RecursionError:
        raise ScenarioError(source, "", "TOML syntax error: arrays or tables nested too deep") from None
    except ValueError as err:  # an integer of more than 4300 digits
        what = "an integer has too many digits" if "digits" in str(err) else str(err)
        raise ScenarioError(source, "", f"TOML syntax error: {what}") from None
    return parse_scenario(data, source)
