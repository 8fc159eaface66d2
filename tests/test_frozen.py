"""Frozen dataclasses are frozen all the way down: no dict, list or writeable array is
reachable from their fields, in everything the shipped study files load and build."""

from __future__ import annotations

import dataclasses
import json
import pickle

import numpy as np
import pytest

from headdesign._frozen import FrozenDict
from headdesign.checks import build_evaluator, build_motions, load_study
from headdesign.checks.metrics import ServoTerms
from headdesign.design import build_assembly
from headdesign.dynamics import build_inertial_basis, build_regressor
from headdesign.servo import load_register_map

from conftest import STUDIES


def _mutable_reachable(obj, path="", seen=None) -> list[str]:
    """Paths of the mutable containers reachable from the frozen dataclasses in ``obj``."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return []
    seen.add(id(obj))
    out = []
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        frozen = obj.__dataclass_params__.frozen
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            where = f"{path}.{f.name}" if path else f"{type(obj).__name__}.{f.name}"
            if frozen and ((isinstance(v, dict) and not isinstance(v, FrozenDict)) or isinstance(v, (list, set))
                           or (isinstance(v, np.ndarray) and v.flags.writeable)):
                out.append(f"{where}: {type(v).__name__}")
            if frozen:
                out += _mutable_reachable(v, where, seen)
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            out += _mutable_reachable(v, f"{path}[{i}]", seen)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out += _mutable_reachable(v, f"{path}[{k!r}]", seen)
    return out


@pytest.fixture(scope="module")
def built(bbcpd):
    studies = [load_study(p) for p in sorted(STUDIES.glob("*.toml"))]
    env = next(s for s in studies if type(s).__name__ == "EnvelopeStudy")
    basis = build_inertial_basis(bbcpd)
    motions = build_motions(env, basis.head)
    terms = {j: ServoTerms.from_model(s, env.servos[s]) for j, s in env.designs["bbcpd"].servos.items()}
    ev = build_evaluator(basis, motions, {"servos": terms})
    q = np.zeros((3, basis.head.model.nv))
    return {"studies": studies, "assembly": build_assembly(bbcpd), "design": bbcpd, "basis": basis, "evaluator": ev,
            "regressor": build_regressor(basis.head, q, q, q),
            "register_map": load_register_map(STUDIES / "servos" / "registers_sms_sts.toml")}


def test_walker_finds_a_mutable_field():
    @dataclasses.dataclass(frozen=True)
    class Leaky:
        table: dict
        rows: np.ndarray

    assert sorted(_mutable_reachable(Leaky({"a": 1}, np.zeros(2)))) == ["Leaky.rows: ndarray", "Leaky.table: dict"]


@pytest.mark.parametrize("name", ["studies", "assembly", "design", "basis", "evaluator", "regressor", "register_map"])
def test_nothing_mutable_is_reachable(built, name):
    assert _mutable_reachable(built[name]) == []


def test_changing_a_frozen_value_is_refused(built):
    d, asm = built["design"], built["assembly"]
    with pytest.raises(TypeError, match="read-only"):
        d.joints["tilt"] = None
    with pytest.raises(ValueError, match="read-only"):
        asm.parts[0].solids[0].center_m[0] = 1.0
    servo = next(iter(built["studies"][0].servos.values()))
    with pytest.raises(TypeError):
        servo.sources.update(x="y")


def test_frozen_values_pickle_and_serialise_as_dicts(built):
    ev = built["evaluator"]
    back = pickle.loads(pickle.dumps(ev))
    assert isinstance(back.servo_sets, FrozenDict) and back.servo_sets == ev.servo_sets
    np.testing.assert_array_equal(back.regressor.U, ev.regressor.U)
    fd = FrozenDict({"a": 1, "b": [1, 2]})
    assert json.loads(json.dumps(fd)) == {"a": 1, "b": [1, 2]} and fd == {"a": 1, "b": [1, 2]}
    assert {**fd, "c": 3} == {"a": 1, "b": [1, 2], "c": 3}
