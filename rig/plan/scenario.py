"""Scenario files: what `hilrig run` sets up, does and checks. Reference: docs/scenarios.md.

A scenario names the plant set-up (surface, conveyors, objects), the sensors, the
station, controller overrides, faults on a schedule and the expectations. Loading one
validates it with errors that name the file, the line and the field.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import Field, model_validator

from fmu.variables import MAX_OBJECTS
from rig.faults.kinds import Fault, NonNegative, Positive, PositiveS, StrictModel
from rig.plan.stream import StreamSpec
from rig.plan.yaml_source import Loc, YamlValidationError, load_yaml, validate

# ---------------------------------------------------------------- plant set-up


class WalkStep(StrictModel):
    """From ``at_s`` on, the object walks at ``speed_m_s`` relative to its surface."""

    at_s: NonNegative
    speed_m_s: float


class ObjectSpec(StrictModel):
    shape: Literal["box", "triangle", "broiler", "rod"] = "broiler"
    length_m: Positive = 0.25
    height_m: Positive = 0.20
    # bottom of the silhouette above the surface; negative: under it (Example 2's rods)
    y0_m: float = 0.0
    mass_kg: NonNegative = 2.0
    mu_s: NonNegative = 0.6
    mu_k: NonNegative = 0.5
    # exactly one of: the front's position at start, or the gap to the object before it
    # in the list (rear of that one to the front of this one)
    x0_m: float | None = None
    gap_m: NonNegative | None = None
    walk: tuple[WalkStep, ...] = ()

    @model_validator(mode="after")
    def _friction_and_place(self) -> Self:
        if self.mu_k > self.mu_s:
            raise ValueError(f"mu_k = {self.mu_k} exceeds mu_s = {self.mu_s}")
        if (self.x0_m is None) == (self.gap_m is None):
            raise ValueError("give exactly one of x0_m (front at start) and gap_m")
        return self


class ConveyorSpec(StrictModel):
    tau_s: PositiveS = 0.25
    initial_speed_m_s: float = 0.0


class PlatformSpec(StrictModel):
    """Example 2's spring platform, Table V by default."""

    mass_kg: Positive = 2.1945
    damping_N_s_m: NonNegative = 2.9317
    spring_N_m: Positive = 267.0
    x0_m: float = 0.0


class SingulatorSpec(StrictModel):
    fingers: int = Field(default=4, ge=1)
    # None: derived from the controller's E_D (rig.run.runner.geometry_parameters)
    reach_m: NonNegative | None = None


class PlantSpec(StrictModel):
    surface: Literal["c1", "platform"] = "c1"
    c1: ConveyorSpec = ConveyorSpec()
    c2: ConveyorSpec = ConveyorSpec()
    platform: PlatformSpec = PlatformSpec()
    singulator: SingulatorSpec = SingulatorSpec()
    # None: the drum stands just downstream of the controller's E_D (geometry_parameters)
    c1_end_m: float | None = None
    c2_entry_m: float | None = None
    objects: tuple[ObjectSpec, ...] = Field(default=(), max_length=MAX_OBJECTS)
    # a stream of birds besides (after) the objects, through the plant's slots
    stream: StreamSpec | None = None
    # raw FMU parameters (docs/plant.md), applied last: for what the fields above lack
    parameters: dict[str, float | int | bool] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _first_object_placed(self) -> Self:
        if self.objects and self.objects[0].x0_m is None:
            raise ValueError("the first object needs x0_m: there is nothing before it")
        if self.stream is not None and self.surface != "c1":
            raise ValueError("a stream rides conveyor C1: surface must be c1")
        return self


class ArraySpec(StrictModel):
    """Overrides of one line array's FMU parameters; unset fields keep the defaults."""

    beams: int | None = Field(default=None, ge=1, le=4096)
    pitch_m: Positive | None = None
    x_m: float | None = None
    height_m: float | None = None
    scan_period_s: PositiveS | None = None
    scan_phase_s: NonNegative | None = None


class SensorsSpec(StrictModel):
    lah1: ArraySpec = ArraySpec()
    lah2: ArraySpec = ArraySpec()
    lav: ArraySpec = ArraySpec()


# ---------------------------------------------------------------- expectations


class _Expect(StrictModel):
    why: str = ""  # the margin's reason, shown in the report


class SlipDetected(_Expect):
    kind: Literal["slip_detected"]
    within_s: PositiveS
    objects: tuple[int, ...] | None = None  # 1-based; None: every object that slipped


class NoFalseSlipAlarm(_Expect):
    kind: Literal["no_false_slip_alarm"]
    # an alarm within this long after a true slip ends still counts as that slip's
    hold_s: NonNegative = 0.5


class TriggerError(_Expect):
    kind: Literal["trigger_error"]
    p95_m: Positive | None = None
    max_m: Positive | None = None


class CycleTime(_Expect):
    """Every cycle (presentation to presentation) within ``max_error_s`` of ``target_s``;
    with ``lost_max`` > 0, up to that many cycles may be longer or shorter (birds beyond
    the envelope cost a cycle each), and each of them must be followed by one within
    it (the cycle regained)."""

    kind: Literal["cycle_time"]
    target_s: PositiveS
    max_error_s: PositiveS
    lost_max: int = Field(default=0, ge=0)


class C2Pitch(_Expect):
    """The birds' pitch on C2 (the line downstream of the singulator): between each bird
    and the one laid before it, ``settle_s`` after it landed (both riding C2 then),
    every one within ``max_error_m`` of ``pitch_m``. ``between``: rear to rear (the drum
    lays every bird's rear at one place, so this is C2's travel between two landings)
    or front to front (that plus the difference of the two birds' lengths)."""

    kind: Literal["c2_pitch"]
    pitch_m: Positive
    max_error_m: Positive
    settle_s: NonNegative = 0.3
    between: Literal["rears", "fronts"] = "rears"


class AllPresented(_Expect):
    kind: Literal["all_presented"]
    count: int = Field(ge=1)


class SafeState(_Expect):
    kind: Literal["safe_state"]
    within_s: PositiveS  # after the first fault's start


class Recovery(_Expect):
    kind: Literal["recovery"]
    within_s: PositiveS  # after the fault is removed


class SensorFault(_Expect):
    kind: Literal["sensor_fault"]
    within_s: PositiveS


class ProfileError(_Expect):
    """Example 1 / Fig. 4: the x-error of the LAV profile for DC-A, DC-B and DC-C."""

    kind: Literal["profile_error"]
    object: int = 1
    dc_c_max_m: Positive  # DC-C stays within this (sensor resolution)
    dc_a_growth: Positive = 2.0  # DC-A's last error is at least this many times DC-C's max
    # after the slip DC-B's error stays within this of the travel the slip lost (truth)
    dc_b_steady_m: Positive = 0.005


class PlatformIdentified(_Expect):
    """Example 2: m_p and c by log decrement from LAH2 within a relative tolerance."""

    kind: Literal["platform_identified"]
    mass_kg: Positive
    damping_N_s_m: Positive
    spring_N_m: Positive  # k, known to the engineer (Table V)
    tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.05


class SensorAccuracy(_Expect):
    """Table IV: the LAH1 readings the controller got of an object against the truth:
    mean, standard deviation, max and min of the absolute position, velocity ((5) on the
    edge) and acceleration ((5) on those velocities) errors over ``readings`` polls from
    ``from_s``. The position statistics are taken once the constant offset (the mean
    signed error: an edge's half beam, the chain's latency) is removed, and that offset
    is judged on its own."""

    kind: Literal["sensor_accuracy"]
    object: int = 1
    readings: int = Field(default=50, ge=3)
    from_s: NonNegative = 0.0
    position_offset_max_m: Positive
    position_mean_max_m: Positive
    position_std_max_m: Positive
    velocity_mean_max_m_s: Positive | None = None
    velocity_std_max_m_s: Positive | None = None
    acceleration_mean_max_m_s2: Positive | None = None
    acceleration_std_max_m_s2: Positive | None = None


class StreamExpect(_Expect):
    """A stream run (``plant.stream``) per bird and per minute: at least
    ``presented_min`` birds presented, at most ``lost_max`` lost (every bird is
    presented, still on C1 at the end, or lost with its reason); in every full minute
    at least ``presented_per_min_min`` presented and the p95 of the cycle-time and
    trigger errors within their limits; at most ``missed_slips_max`` true slips without
    an alarm (given, the run must have a true slip: a bound on missed slips where
    nothing slipped shows nothing) and ``false_alarms_per_h_max`` false alarms an hour
    over the run."""

    kind: Literal["stream"]
    presented_min: int = Field(ge=1)
    lost_max: int = Field(default=0, ge=0)
    presented_per_min_min: Positive | None = None
    cycle_error_p95_max_s: PositiveS | None = None
    trigger_error_p95_max_m: Positive | None = None
    missed_slips_max: int | None = Field(default=None, ge=0)
    false_alarms_per_h_max: NonNegative | None = None


class RealTime(_Expect):
    kind: Literal["real_time"]
    max_plant_lag_s: PositiveS = 0.005
    max_poll_period_error_s: PositiveS = 0.020


Expectation = Annotated[
    SlipDetected
    | NoFalseSlipAlarm
    | TriggerError
    | CycleTime
    | C2Pitch
    | AllPresented
    | SafeState
    | Recovery
    | SensorFault
    | RealTime
    | ProfileError
    | PlatformIdentified
    | SensorAccuracy
    | StreamExpect,
    Field(discriminator="kind"),
]


class TimeMode(enum.StrEnum):
    """Who keeps time in a run (docs/virtual-time.md)."""

    REAL = "real"  # the wall clock: every participant runs as fast as the host lets it
    VIRTUAL = "virtual"  # the rig is the time master: deterministic, faster than real time


class VirtualTimeSpec(StrictModel):
    """The wire's latencies modelled in virtual time (docs/virtual-time.md gives the
    source of each default). ``can_bitrate`` None: the controller's configured bit rate.

    ``origin_delay_ticks``: plant time 0 this many 2 ms ticks later than the instant
    the settling ends on. Virtual time runs one phase of the controller's polls against
    the plant; this moves it (0..19 cover a 40 ms poll period), so that a campaign can
    sweep it and show whether a verdict holds at every phase (docs/virtual-time.md,
    "One phase per run")."""

    gateway_response_time_s: NonNegative = 0.001
    can_bitrate: Annotated[int, Field(gt=0)] | None = None
    origin_delay_ticks: Annotated[int, Field(ge=0, le=10_000)] = 0


class Scenario(StrictModel):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = 0
    duration_s: PositiveS
    # once the controller is up, the plant is held still this long before t = 0, so
    # that the controller's estimators start from a still scene, as on a line that has
    # been running (a real release, such as Example 2's, starts from rest too)
    settle_s: NonNegative = 0.5
    # who keeps time (the command line's --time wins)
    time: TimeMode = TimeMode.REAL
    virtual_time: VirtualTimeSpec = VirtualTimeSpec()
    plant: PlantSpec = PlantSpec()
    sensors: SensorsSpec = SensorsSpec()
    # a station YAML relative to the scenario file; None: emulators/bl20/stations/default.yaml
    station: str | None = None
    # merged into the controller config the rig derives from controller/config/plant.yaml;
    # or `external`: the rig starts no controller and waits for one at its interfaces
    # (docs/fat.md; the command line's --controller wins)
    controller: dict[str, Any] | Literal["external"] = Field(default_factory=dict)
    # plant inputs at t = 0 (conveyor commands come from the controller through the drives)
    inputs: dict[str, float | int | bool] = Field(default_factory=dict)
    faults: tuple[Fault, ...] = ()
    expect: tuple[Expectation, ...] = ()

    @model_validator(mode="after")
    def _faults_inside_the_run(self) -> Self:
        for index, fault in enumerate(self.faults):
            if fault.at_s >= self.duration_s:
                raise ValueError(
                    f"faults[{index}] at_s = {fault.at_s} is not before duration_s = "
                    f"{self.duration_s}"
                )
        for index, e in enumerate(self.expect):
            if isinstance(e, StreamExpect) and self.plant.stream is None:
                raise ValueError(f"expect[{index}] kind stream needs plant.stream")
        return self


@dataclass(frozen=True, kw_only=True)
class ScenarioSource:
    """One run a scenario file describes, with the line of every key (for errors that
    name the line, such as those of the ``controller:`` overrides)."""

    scenario: Scenario
    lines: dict[Loc, int]


def load_scenario_sources(path: Path) -> list[ScenarioSource]:
    """Every run a scenario file describes: the file itself, or one per entry of its
    ``variants`` list, each the file's fields with the variant's merged in (mappings
    recursively; lists such as ``expect`` replaced) and named ``<name>_<variant name>``.
    Raises YamlValidationError (file:line: field)."""
    path = Path(path)
    data, lines = load_yaml(path)
    if not isinstance(data, dict) or "variants" not in data:
        return [
            ScenarioSource(scenario=validate(Scenario, data, source=path, lines=lines), lines=lines)
        ]
    variants = data["variants"]
    if not isinstance(variants, list) or not variants:
        line = lines.get(("variants",), 1)
        raise YamlValidationError(f"{path}:{line}: variants: a non-empty list of mappings")
    base = {k: v for k, v in data.items() if k != "variants"}
    out = []
    for index, variant in enumerate(variants):
        prefix: Loc = ("variants", index)
        if not isinstance(variant, dict) or not isinstance(variant.get("name"), str):
            raise YamlValidationError(
                f"{path}:{lines.get(prefix, 1)}: variants[{index}]: needs a name"
            )
        merged = deep_merge(base, {k: v for k, v in variant.items() if k != "name"})
        merged["name"] = f"{base.get('name', 'scenario')}_{variant['name']}"
        # an error inside the variant points at the variant's line, else at the base's
        variant_lines = dict(lines)
        variant_lines.update(
            {loc[2:]: line for loc, line in lines.items() if loc[:2] == prefix and len(loc) > 2}
        )
        scenario = validate(Scenario, merged, source=path, lines=variant_lines)
        out.append(ScenarioSource(scenario=scenario, lines=variant_lines))
    names = [s.scenario.name for s in out]
    if len(set(names)) != len(names):
        raise YamlValidationError(f"{path}: variant names repeat: {names}")
    return out


def deep_merge(base: dict[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``override`` merged into a copy of ``base``: mappings recursively, the rest replaced."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def scenario_file_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file: :class:`Scenario`'s, plus the ``variants``
    list :func:`load_scenario_sources` reads. A variant is merged into the file's fields,
    so it holds any of them in part: the schema checks its top-level keys and its name,
    the merged result is validated when the file is compiled."""
    schema = Scenario.model_json_schema()
    fields = sorted(set(Scenario.model_fields) - {"name"})
    schema["properties"]["variants"] = {
        "title": "Variants",
        "description": "one run per entry: the file's fields with the entry's merged in "
        "(mappings recursively, lists replaced), named <name>_<entry's name>",
        "type": "array",
        "minItems": 1,
        "items": {
            "type": "object",
            "required": ["name"],
            "properties": {"name": {"type": "string", "pattern": r"^[A-Za-z0-9_.-]+$"}},
            "propertyNames": {"enum": ["name", *fields]},
        },
    }
    return schema
