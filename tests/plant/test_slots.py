"""Slot reuse in the plant model (docs/plant.md "Slots"): a slot takes the next object
only once its object has left the end of C2, out of every line array's sight and off the
drum; the FMU refuses a placement anywhere else, by name."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from rig.plant.fmi import Plant, PlantError, Value

# the rig's geometry (rig.plan.plan.geometry_parameters with plant.yaml): LAH1 1.0-1.6 m,
# LAV at 1.1 m, the drum at 1.55 m, C2 from 1.75 m, LAH2 1.8-2.4 m
GEOMETRY: dict[str, Value] = {
    "lah1_x_m": 1.0,
    "lav_x_m": 1.1,
    "lah2_x_m": 1.8,
    "c1_end_m": 1.55,
    "c2_entry_m": 1.75,
    "singulator_reach_m": 0.12,
    "c2_end_m": 2.6,
}
ONE_BIRD: dict[str, Value] = {
    **GEOMETRY,
    "n_objects": 1,
    "obj1_shape": 2,
    "obj1_length_m": 0.25,
    "obj1_height_m": 0.2,
    "obj1_x0_m": 0.9,
}
NEXT: dict[str, Value] = {
    "obj1_next_shape": 2,
    "obj1_next_length_m": 0.3,
    "obj1_next_height_m": 0.15,
    "obj1_next_mass_kg": 2.5,
    "obj1_next_mu_s": 0.7,
    "obj1_next_mu_k": 0.6,
    "obj1_next_x0_m": 0.8,
}
OUT = ["obj1_front_m", "obj1_in_use", "obj1_on_c2", "obj1_held", "obj1_placed"]
BEAMS = ["lah1_leading_beam", "lah2_leading_beam", "lav_leading_beam"]


def _present_and_depart(plant: Plant) -> float:
    """Run C1 and C2, turn the drum one pitch once the bird is held, step until the
    bird has left C2; returns the plant time it left."""
    plant.set({"c1_speed_cmd_m_s": 0.5, "c2_speed_cmd_m_s": 0.5})
    for _ in range(4000):
        plant.step(0.002)
        v = plant.get(OUT + BEAMS)
        if v["obj1_held"]:
            # a quarter turn in 0.1 s: one finger pitch of four
            plant.set({"singulator_speed_cmd_rad_s": 15.7079633})
        if v["obj1_on_c2"]:
            plant.set({"singulator_speed_cmd_rad_s": 0.0})
        if not v["obj1_in_use"]:
            # off the end: no array sees it any more
            assert all(v[b] == 0 for b in BEAMS)
            return plant.time_s
    raise AssertionError("the bird never left C2")


def test_a_slot_is_reused_once_its_object_left_the_end_of_c2(
    open_plant: Callable[..., Plant],
) -> None:
    plant = open_plant(parameters=ONE_BIRD)
    assert plant.get(OUT)["obj1_in_use"] is True
    left_s = _present_and_depart(plant)
    gone = plant.get(["obj1_rear_m", "obj1_on_c2", "obj1_speed_m_s", "obj1_placed"])
    assert gone["obj1_rear_m"] >= 2.6
    assert gone["obj1_on_c2"] is True
    assert gone["obj1_speed_m_s"] == 0.0
    assert gone["obj1_placed"] == 0
    # the free slot takes the next object at the given place, with its own figures
    plant.set({**NEXT, "obj1_place": 1})
    plant.step(0.002)
    v = plant.get([*OUT, "obj1_rear_m", "obj1_speed_m_s"])
    assert v["obj1_in_use"] is True
    assert v["obj1_on_c2"] is False
    assert v["obj1_placed"] == 1
    assert v["obj1_front_m"] == pytest.approx(0.8 + 0.5 * 0.002, abs=1e-6)
    assert v["obj1_front_m"] - v["obj1_rear_m"] == pytest.approx(0.3)
    assert v["obj1_speed_m_s"] == pytest.approx(0.5, abs=1e-3)
    # it rides into LAH1 and is seen there like any other object
    seen = False
    for _ in range(400):
        plant.step(0.002)
        seen = seen or plant.get(["lah1_leading_beam"])["lah1_leading_beam"] > 0
    assert seen
    assert left_s > 0


@pytest.mark.parametrize(
    ("stage", "why"),
    [("on_c1", "on C1"), ("held", "held at the drum"), ("on_c2", "on C2")],
)
def test_a_slot_in_use_is_never_reused(
    open_plant: Callable[..., Plant], stage: str, why: str
) -> None:
    plant = open_plant(parameters=ONE_BIRD, inputs={"c1_speed_cmd_m_s": 0.5})
    plant.set({"c2_speed_cmd_m_s": 0.5})
    for _ in range(3000):
        plant.step(0.002)
        v = plant.get(OUT)
        if stage == "on_c1" and 1.0 < float(v["obj1_front_m"]) < 1.5:
            break  # in front of LAH1 and the LAV
        if stage == "held" and v["obj1_held"]:
            break
        if stage == "on_c2" and v["obj1_on_c2"]:
            break  # in front of LAH2
        if v["obj1_held"]:
            plant.set({"singulator_speed_cmd_rad_s": 15.7079633})
    plant.set({**NEXT, "obj1_place": 1})
    with pytest.raises(PlantError, match=f"obj1_place: slot 1 still holds an object.*{why}"):
        plant.step(0.002)


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"obj1_next_x0_m": 1.05}, "obj1_next_x0_m .* upstream of every line array"),
        ({"obj1_next_length_m": 0.0}, "obj1_next_length_m"),
        ({"obj1_next_mu_k": 0.9}, "obj1_next_mu_k"),
        ({"obj1_next_shape": 3}, "obj1_next_shape"),
        ({"obj1_place": 2}, "obj1_place = 2 must count up by one"),
    ],
)
def test_a_bad_placement_is_refused_by_name(
    open_plant: Callable[..., Plant], change: dict[str, Value], named: str
) -> None:
    # slot 2 was never used: it is free from the start
    plant = open_plant(parameters=ONE_BIRD)
    values = {k.replace("obj1", "obj2"): v for k, v in {**NEXT, "obj1_place": 1, **change}.items()}
    plant.set(values)
    with pytest.raises(PlantError, match=named.replace("obj1", "obj2")):
        plant.step(0.002)


def test_a_placement_overlapping_an_object_on_c1_is_refused(
    open_plant: Callable[..., Plant],
) -> None:
    plant = open_plant(parameters=ONE_BIRD)
    values = {k.replace("obj1", "obj2"): v for k, v in NEXT.items()}
    plant.set({**values, "obj2_next_x0_m": 0.95, "obj2_place": 1})
    with pytest.raises(PlantError, match=r"obj2_next_x0_m = 0\.95 .*overlaps object 1"):
        plant.step(0.002)


@pytest.mark.parametrize(
    ("parameters", "named"),
    [
        ({"c2_end_m": 1.7}, "c2_end_m = 1.7 must be 0 \\(no end\\) or beyond c2_entry_m"),
        ({"c2_end_m": 2.3}, "c2_end_m = 2.3 must lie beyond lah2_x_m's last beam"),
    ],
)
def test_c2_must_end_out_of_every_arrays_sight(
    fmu_path: object, parameters: dict[str, Value], named: str
) -> None:
    with pytest.raises(PlantError, match=named):
        Plant(fmu_path, parameters={**ONE_BIRD, **parameters})  # type: ignore[arg-type]


def test_without_an_end_of_c2_nothing_leaves(open_plant: Callable[..., Plant]) -> None:
    plant = open_plant(parameters={**ONE_BIRD, "c2_end_m": 0.0})
    plant.set({"c1_speed_cmd_m_s": 0.5, "c2_speed_cmd_m_s": 0.5})
    for _ in range(3000):
        plant.step(0.002)
        v = plant.get(OUT)
        if v["obj1_held"]:
            plant.set({"singulator_speed_cmd_rad_s": 15.7079633})
    v = plant.get(OUT)
    assert v["obj1_on_c2"] is True
    assert v["obj1_in_use"] is True
    assert float(v["obj1_front_m"]) > 4.0
