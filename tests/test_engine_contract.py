"""The compiled engine's contract: arguments generated from the declarations, one registry, small signatures.

These tests read the engine's sources and its layout module; none needs numba.
"""

from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

import formation as fm
from formation.comparators.cbf import CBFParams
from formation.comparators.orca import ORCAParams
from formation.engine import layout, registry
from formation.metrics import Tally
from formation.params import LLParams, SwitchParams
from formation.plant import Plant
from formation.safety.backup import BackupParams
from formation.safety.filter import FilterParams
from formation.supervisor.base import supervisor_class, supervisor_names
from formation.supervisor.switching import LLState

ENGINE = Path(fm.__file__).parent / "engine"
#: The most parameters an engine function takes.
MAX_PARAMETERS = 10


def _functions(path: Path) -> list[tuple[str, int]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            a = node.args
            count = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
            out.append((getattr(node, "name", "<lambda>"), count))
    return out


def test_no_engine_function_takes_more_than_ten_parameters():
    """Stages take named groups (engine/_frames.py, the layout's packs), not dozens of arrays."""
    wide = sorted(f"{p.name}:{name} ({n})" for p in ENGINE.glob("*.py") for name, n in _functions(p)
                  if n > MAX_PARAMETERS)
    assert wide == [], "engine functions with more than 10 parameters:\n" + "\n".join(wide)


def test_the_parameter_count_check_sees_a_wide_function(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def f(a, b, c, d, e, f, g, h, i, j, k):\n    pass\ndef g(*a, **k):\n    pass\n")
    assert dict(_functions(path)) == {"f": 11, "g": 2}


def test_no_packing_table_or_literal_index_remains():
    """No ``*_FIELDS`` table and no parameter array read by a literal index (``swp[0]``) in the engine."""
    bad = []
    for p in ENGINE.glob("*.py"):
        text = p.read_text()
        bad += [f"{p.name}: {m}" for m in re.findall(r"\b[A-Z]{2}_FIELDS\b", text)]
        bad += [f"{p.name}: {m}" for m in re.findall(r"\b(?:swp|llp|fp|cp|op)\[\w+\]", text)]
    assert bad == []


def test_no_class_checks_in_the_engine_glue():
    """The registry replaces ``type(sup) is ...`` in engine/batch.py."""
    assert re.search(r"\btype\(", (ENGINE / "batch.py").read_text()) is None


@pytest.mark.parametrize(("pack", "decl"), [
    (layout.LLPack, LLParams), (layout.SwitchPack, SwitchParams), (layout.FilterPack, FilterParams),
    (layout.CBFPack, CBFParams), (layout.ORCAPack, ORCAParams),
])
def test_each_pack_holds_its_declarations_number_fields(pack, decl):
    """Every number field of the declaration is in its pack, under its own name, in its order."""
    numbers = [n for n, f in decl.model_fields.items() if f.annotation in (float, int, bool)]
    assert list(pack._fields[: len(numbers)]) == numbers
    assert pack.At._fields == pack._fields


def test_a_new_parameter_reaches_the_pack():
    """A field added to a declaration is a field of the generated pack (no table to edit)."""

    class Wider(SwitchParams):
        extra_margin: float = 0.25

    spec = layout._Spec("WiderPack", Wider, {"px_zero": layout._flag("px_velocity", "zero")})
    plant = fm.load_scenario("paper").to_plant()
    packed = spec.pack(Wider(), plant, "switching")
    assert packed.extra_margin == 0.25 and packed.px_zero is False


def test_state_plant_and_tally_packs_follow_their_dataclasses():
    assert layout.LLStatePack._fields == tuple(f.name for f in dataclasses.fields(LLState))
    assert layout.TallyPack._fields == tuple(f.name for f in dataclasses.fields(Tally))
    arrays = [f.name for f in dataclasses.fields(Plant) if f.type == "Array"]
    assert list(layout.PlantPack._fields[: len(arrays)]) == arrays


def test_the_packs_are_the_numpy_values():
    """Derived values are computed once on the numpy side, as the numpy supervisors compute them."""
    plant = fm.load_scenario("paper").to_plant()
    packed = layout.pack_plant(plant)
    assert np.array_equal(packed.safety, plant.safety) and np.array_equal(packed.ll_clearance, plant.ll_clearance)
    sup = layout.pack_supervisor(plant, 1, {}, fm.get_supervisor("proposed").modes, {})
    assert sup.ll.damping2 == plant.ll.damping**2
    assert np.array_equal(sup.filter.barrier, FilterParams().barrier(plant.D))
    assert np.array_equal(sup.cbf.safety_distance, CBFParams().safety_distance(plant.D, plant.d))
    assert np.array_equal(sup.backup.barrier, BackupParams().barrier(plant.D))
    assert np.array_equal(sup.backup.offsets, np.tile(BackupParams().offsets, (plant.B, 1)))
    assert (sup.prediction, sup.backed) == (0, 0)
    state = layout.pack_state(LLState.initial(plant))
    assert all(np.array_equal(getattr(state, f), getattr(LLState.initial(plant), f), equal_nan=True)
               for f in state._fields)


def test_an_integer_beyond_a_pack_is_refused():
    with pytest.raises(layout.UnfitError, match=r"max_iter = 9007199254740993 \(it runs integer parameters up to"):
        layout._CBF.pack(CBFParams(max_iter=2**53 + 1), fm.load_scenario("paper").to_plant(), "cbf")


def test_every_compiled_supervisor_is_registered_and_coded_once():
    codes = [e.code for e in registry.SUPERVISORS.values()]
    assert len(set(codes)) == len(codes)
    assert set(registry.SUPERVISORS) <= set(supervisor_names())
    assert registry.SUPPORTED_SUPERVISORS == tuple(registry.SUPERVISORS)
    for name, entry in registry.SUPERVISORS.items():
        assert entry.pack in ("", *layout.SupervisorPack._fields), name
    for w in registry.WRAPPERS.values():
        assert w.pack in layout.SupervisorPack._fields and w.head in layout.SupervisorPack._fields
        assert set(w.models) <= set(registry.MODELS)
        assert supervisor_class(f"proposed+{w.suffix}") is not None


def test_the_loop_dispatches_every_registered_code():
    """Each registered code is a constant of engine/_loop.py that ``_decide`` tests (or the default branch)."""
    text = (ENGINE / "_loop.py").read_text()
    line = re.search(r"^VR_ONLY, PROPOSED, BASELINE_SUP, CBF_SUP, ORCA_SUP = (.+)$", text, re.M)
    assert line is not None
    names = ["VR_ONLY", "PROPOSED", "BASELINE_SUP", "CBF_SUP", "ORCA_SUP"]
    consts = dict(zip(names, (int(v) for v in line.group(1).split(",")), strict=True))
    by_name = {"vr-only": "VR_ONLY", "proposed": "PROPOSED", "baseline": "BASELINE_SUP", "cbf": "CBF_SUP",
               "orca": "ORCA_SUP"}
    assert {n: registry.SUPERVISORS[n].code for n in by_name} == {n: consts[c] for n, c in by_name.items()}


def test_the_loop_steps_every_registered_model():
    """Each registered model's code is a constant of engine/_loop.py that its clip or its step tests."""
    text = (ENGINE / "_loop.py").read_text()
    line = re.search(r"^MODEL_UNICYCLE, MODEL_UNICYCLE_ACCEL, MODEL_BICYCLE = (.+)$", text, re.M)
    assert line is not None
    consts = dict(zip(("unicycle", "unicycle-accel", "bicycle"), (int(v) for v in line.group(1).split(",")),
                      strict=True))
    assert {n: m.code for n, m in registry.MODELS.items()} == consts
    for name in ("MODEL_UNICYCLE_ACCEL", "MODEL_BICYCLE"):
        assert f"sc.model == {name}" in text, name
    # the backup filter's first step ramps as _loop._advance does (engine/_backup.py cannot import _loop)
    backup = (ENGINE / "_backup.py").read_text()
    ramps = re.search(r"^_RAMPS = (\d+)$", backup, re.M)
    assert ramps is not None and int(ramps.group(1)) == registry.MODELS["unicycle-accel"].code
    assert "sc.model == _RAMPS" in backup


def test_a_subclass_runs_on_numpy():
    """A subclass of a compiled supervisor is not the registered class: the lookup refuses it by name."""
    from formation.supervisor.proposed import Proposed

    class Mine(Proposed):
        pass

    plant = fm.load_scenario("paper").to_plant()
    assert registry.resolve(plant, Mine()) == (
        "supervisor 'proposed' (it runs vr-only, baseline, proposed, cbf, orca, each also +filter, +backup)")


def test_the_tuple_helpers_in_python():
    """``at``, ``fresh``, ``copy_at`` and ``nest`` do in Python what their compiled overloads do."""
    from formation.engine._tuples import at, copy_at, fresh, nest

    plant = fm.load_scenario("paper").to_plant()
    packed = layout.pack_plant(plant)
    view = at(packed, 0)
    assert type(view) is layout.PlantPack.At and view.D == plant.D[0] and view.q0.shape == (plant.N, 3)
    state = layout.pack_state(LLState.initial(plant))
    a, b = fresh(state, 0), fresh(state, 0)
    a.mode[1] = 7
    assert state.mode[0, 1] != 7
    copy_at(a, b, 1)
    assert b.mode[1] == 7
    sup = layout.pack_supervisor(plant, 1, {}, fm.get_supervisor("proposed").modes, {})
    again = nest(*layout.flat(sup))
    assert type(again) is type(sup) and again.switch == sup.switch and again.ll == sup.ll
    assert np.array_equal(again.cbf.safety_distance, sup.cbf.safety_distance)
