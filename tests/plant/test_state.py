"""FMU state snapshots: restoring one replays the run bit for bit."""

from __future__ import annotations

from collections.abc import Callable

from rig.plant.fmi import Plant
from rig.plant.setups import example1

NAMES = ["obj1_front_m", "obj1_speed_m_s", "c1_speed_m_s", "lah1_leading_mA", "lav_leading_V"]


def test_snapshot_restore_replays_exactly(open_plant: Callable[..., Plant]) -> None:
    setup = example1()
    plant = open_plant(parameters=setup.parameters, inputs=setup.initial_inputs)
    plant.advance_to(1.5)
    snap = plant.snapshot()
    plant.set({"c1_speed_cmd_m_s": 1.2})
    first = []
    for _ in range(50):
        plant.step(0.01)
        first.append(plant.get(NAMES))
    plant.restore(snap)
    assert plant.time_s == 1.5
    plant.set({"c1_speed_cmd_m_s": 1.2})
    for expected in first:
        plant.step(0.01)
        assert plant.get(NAMES) == expected
    # the run slipped in that window, so the snapshot held the contact state too
    assert any(v["obj1_speed_m_s"] < v["c1_speed_m_s"] - 0.01 for v in first)


def test_get_reads_what_fmpys_own_getters_read(open_plant: Callable[..., Plant]) -> None:
    """Plant.get calls the FMU's getters itself (rig.plant.fmi._Getter, arrays made once):
    every Real, Integer and Boolean variable reads what fmpy's getReal/getInteger/
    getBoolean read, at every step of a run with a slip in it."""
    setup = example1()
    plant = open_plant(parameters=setup.parameters, inputs=setup.initial_inputs)
    refs = list(plant._vars.values())
    kinds = {r.type for r in refs}
    assert {"Real", "Boolean"} <= kinds
    names = [r.name for r in refs if r.type in ("Real", "Integer", "Boolean")]
    fmu = plant._fmu
    seen = set()
    for step in range(200):
        plant.step(0.01)
        if step == 100:
            plant.set({"c1_speed_cmd_m_s": 1.2})
        got = plant.get(names)
        for kind, read in (("Real", fmu.getReal), ("Integer", fmu.getInteger)):
            chosen = [r for r in refs if r.type == kind]
            if chosen:
                own = [got[r.name] for r in chosen]
                assert own == read([r.value_reference for r in chosen])
        booleans = [r for r in refs if r.type == "Boolean"]
        own_b = [got[r.name] for r in booleans]
        assert own_b == [bool(v) for v in fmu.getBoolean([r.value_reference for r in booleans])]
        assert all(type(v) is bool for v in own_b)
        seen.add(tuple(own_b))
    assert len(seen) > 1  # the Booleans changed during the run: not a comparison of constants


def test_one_type_reads_come_back_in_the_order_asked(open_plant: Callable[..., Plant]) -> None:
    """A list of names of one type is returned as its getter read it (no reordering
    pass): in the order asked, a repeated name once, each value fmpy's own getter's."""
    setup = example1()
    plant = open_plant(parameters=setup.parameters, inputs=setup.initial_inputs)
    reals = [r for r in plant._vars.values() if r.type == "Real"]
    booleans = [r for r in plant._vars.values() if r.type == "Boolean"]
    fmu = plant._fmu
    for step in range(60):
        plant.step(0.01)
        chosen = reals[step % 7 :: 3][::-1] + reals[:1]  # a reversed slice, one repeated
        got = plant.get([r.name for r in chosen])
        expected = dict(
            zip(
                [r.name for r in chosen],
                fmu.getReal([r.value_reference for r in chosen]),
                strict=True,
            )
        )
        assert list(got) == list(expected)
        assert got == expected
        flags = plant.get([r.name for r in booleans])
        assert list(flags.values()) == [
            bool(v) for v in fmu.getBoolean([r.value_reference for r in booleans])
        ]
        assert all(type(v) is bool for v in flags.values())


def test_mixed_type_reads_come_back_in_the_order_asked(open_plant: Callable[..., Plant]) -> None:
    """Names of all types interleaved (one repeated): each value is what fmpy's getter
    of its type reads, in the order asked (Plant.get puts the getters' values back
    in that order by a map made once per name list)."""
    setup = example1()
    plant = open_plant(parameters=setup.parameters, inputs=setup.initial_inputs)
    refs = list(plant._vars.values())
    by_type = {t: [r for r in refs if r.type == t] for t in ("Real", "Integer", "Boolean")}
    mixed = []
    for k in range(max(len(v) for v in by_type.values())):
        for kind in ("Boolean", "Real", "Integer"):
            if k < len(by_type[kind]):
                mixed.append(by_type[kind][k])
    mixed.append(by_type["Real"][0])
    fmu = plant._fmu
    read = {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean}
    for _ in range(60):
        plant.step(0.01)
        got = plant.get([r.name for r in mixed])
        assert list(got) == list(dict.fromkeys(r.name for r in mixed))
        for r in mixed:
            (raw,) = read[r.type]([r.value_reference])
            assert got[r.name] == (bool(raw) if r.type == "Boolean" else raw)
            assert type(got[r.name]) is type(bool(raw) if r.type == "Boolean" else raw)
