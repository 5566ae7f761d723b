"""A scenario compiled into one frozen :class:`RunPlan` before any process or socket
starts: the plant parameters and geometry (computed once, read by the run and the
evaluation alike), the validated controller config, the station, the input, walk and
fault schedules and the truth columns.

:func:`load_plans` reads a scenario file and compiles every run it describes, so that
every error of the file (the scenario's own fields and its ``controller:`` overrides)
is reported at once as ``file:line: field: reason`` and nothing starts on a bad file.
A run folder keeps its plan as ``plan.json``; the evaluation and ``hilrig report`` read
it back with :meth:`RunPlan.read`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from common.field_hints import extra_key_hint
from common.signals import BY_NAME
from controller.config import PACKAGED_PLANT_CONFIG, ControllerConfig, load_config
from emulators.bl20.station import DEFAULT_STATION_PATH, AiSlotSpec, StationSpec, load_station
from emulators.canbus.drive_roster import RIG_DRIVES
from fmu.variables import MAX_OBJECTS, SHAPES, SURFACES, expand
from rig.faults.kinds import Fault
from rig.plan.scenario import (
    ArraySpec,
    CycleTime,
    NoFalseSlipAlarm,
    Scenario,
    TimeMode,
    deep_merge,
    load_scenario_sources,
)
from rig.plan.stream import ResolvedStream, resolve_stream
from rig.plan.yaml_source import Loc, YamlValidationError, dotted, error_path, line_of

PLAN_FILE = "plan.json"
EXTERNAL = "external"  # controller: external (the rig starts no controller)
Value = float | int | bool
# Where the controller's frame (LAH1 axis, metres) sits on the plant's x axis.
PLANT_X_ORIGIN_M = 1.0
# A slip alarm within this long after a true slip ends still counts as that slip's
# (the default of no_false_slip_alarm's hold_s).
DEFAULT_ALARM_HOLD_S = 0.5


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """Where things are on the plant's x axis (m), derived once from the controller's
    config (its LAH1 frame starts at ``PLANT_X_ORIGIN_M``) and the scenario's overrides."""

    lah1_x_m: float
    lah2_x_m: float
    lav_x_m: float
    c1_end_m: float
    c2_entry_m: float
    # E_D, the singulator's trigger target, on the plant's x: the front of the object
    # at the trigger instant minus this is the trigger error
    trigger_target_m: float


@dataclass(frozen=True, kw_only=True)
class RunPlan:
    """Everything a run and its evaluation need, validated and computed once."""

    scenario: Scenario
    scenario_path: Path
    station_path: Path
    station: StationSpec
    controller: ControllerConfig  # plant.yaml + overrides; the rig's endpoints come at run time
    plant_parameters: Mapping[str, Value]
    geometry: Geometry
    walks: tuple[tuple[float, Mapping[str, Value]], ...]
    truth_columns: tuple[str, ...]
    cycle_target_s: float
    alarm_hold_s: float
    # the scenario's stream with its numbers resolved (None: its objects only)
    stream: ResolvedStream | None = None

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def time(self) -> TimeMode:
        """Who keeps time in this run (the scenario's ``time``, or the command line's)."""
        return self.scenario.time

    def with_time(self, mode: TimeMode | None) -> RunPlan:
        """The same plan in ``mode`` (None: as it is): the command line's ``--time``."""
        if mode is None or mode is self.scenario.time:
            return self
        return dataclasses.replace(self, scenario=self.scenario.model_copy(update={"time": mode}))

    def with_seed(self, seed: int | None) -> RunPlan:
        """The same plan with another random seed (None: as it is): the command line's
        ``--seed``. Nothing compiled depends on the seed; the run's faults draw from it."""
        if seed is None or seed == self.scenario.seed:
            return self
        return dataclasses.replace(self, scenario=self.scenario.model_copy(update={"seed": seed}))

    @property
    def external_controller(self) -> bool:
        """Whether the scenario says ``controller: external`` (the rig starts none)."""
        return self.scenario.controller == EXTERNAL

    @property
    def faults(self) -> tuple[Fault, ...]:
        return self.scenario.faults

    @property
    def n_objects(self) -> int:
        """The plant slots the run uses: every one with a stream (docs/plant.md
        "Slots"), else one per listed object."""
        return MAX_OBJECTS if self.scenario.plant.stream else len(self.scenario.plant.objects)

    def to_json(self) -> dict[str, Any]:
        """What ``plan.json`` holds: the inputs of the plan; :meth:`from_json` compiles
        them again (same code, same numbers) and refuses a folder whose recorded plant
        parameters differ from the recompiled ones."""
        return {
            "scenario": self.scenario.model_dump(mode="json"),
            "scenario_path": str(self.scenario_path),
            "station_path": str(self.station_path),
            "controller": self.controller.model_dump(mode="json"),
            "plant_parameters": dict(self.plant_parameters),
        }

    def write(self, folder: Path) -> Path:
        path = Path(folder) / PLAN_FILE
        path.write_text(json.dumps(self.to_json(), indent=2, sort_keys=True), encoding="utf-8")
        return path

    @classmethod
    def read(cls, folder: Path) -> RunPlan:
        """The plan a run folder was run with. Raises YamlValidationError when the folder
        has no plan.json or it does not validate."""
        path = Path(folder) / PLAN_FILE
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise YamlValidationError(f"{path}: not a readable run plan: {exc}") from exc
        try:
            scenario = Scenario.model_validate(doc["scenario"])
            controller = ControllerConfig.model_validate(doc["controller"])
        except (KeyError, ValidationError) as exc:
            raise YamlValidationError(f"{path}: not a valid run plan: {exc}") from exc
        plan = compile_plan(
            scenario,
            scenario_path=Path(doc["scenario_path"]),
            controller=controller,
            station_path=Path(doc["station_path"]),
        )
        recorded = doc.get("plant_parameters", {})
        differ = sorted(
            k
            for k in {*recorded, *plan.plant_parameters}
            if recorded.get(k) != plan.plant_parameters.get(k)
        )
        if differ:
            # the run was built by other code: judging it with today's geometry would be wrong
            raise YamlValidationError(
                f"{path}: the plant this run was built with differs from the plan compiled "
                f"now in {', '.join(differ[:5])}{' ...' if len(differ) > 5 else ''}"
            )
        return plan


def load_plans(path: Path) -> list[RunPlan]:
    """Every run a scenario file describes, compiled. Raises YamlValidationError listing
    every problem of the file as ``file:line: field: reason``, the ``controller:``
    overrides included."""
    path = Path(path)
    plans: list[RunPlan] = []
    problems: list[str] = []
    for source in load_scenario_sources(path):
        try:
            controller = controller_config(
                overrides_of(source.scenario), source=path, lines=source.lines
            )
            plan = compile_plan(source.scenario, scenario_path=path, controller=controller)
        except YamlValidationError as exc:
            problems.append(str(exc))
            continue
        problems += [
            f"{path}:{line_of(source.lines, loc)}: {dotted(loc)}: {why}"
            for loc, why in against_the_plan(plan)
        ]
        plans.append(plan)
    if problems:
        raise YamlValidationError("\n".join(problems))
    return plans


def load_plan(path: Path) -> RunPlan:
    """The one run of a scenario file without variants. Raises YamlValidationError."""
    plans = load_plans(path)
    if len(plans) != 1:
        raise YamlValidationError(f"{path}: holds {len(plans)} variants; name one")
    return plans[0]


def against_the_plan(plan: RunPlan) -> list[tuple[Loc, str]]:
    """What the scenario names that this plan's plant, station or bus does not have:
    (field path, why) for each, so that nothing fails two seconds into the run."""
    problems: list[tuple[Loc, str]] = []
    inputs = _fmu_inputs(plan.n_objects)
    for name in plan.scenario.inputs:
        if name not in inputs:
            problems.append((("inputs", name), f"the plant has no input {name!r}"))
    wired = {c.signal for s in plan.station.slots if isinstance(s, AiSlotSpec) for c in s.channels}
    nodes = {d.node_id for d in RIG_DRIVES}
    for index, fault in enumerate(plan.faults):
        loc: Loc = ("faults", index)
        for field, why in _fault_problems(
            fault, plan=plan, inputs=inputs, wired=wired, nodes=nodes
        ):
            problems.append(((*loc, field), why))
    return problems


def _fault_problems(
    fault: Fault, *, plan: RunPlan, inputs: frozenset[str], wired: set[str], nodes: set[int]
) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for signal in _signals_of(fault):
        if BY_NAME[signal].fmu_variable not in wired:
            out.append(("signal", f"{signal} feeds no channel of station {plan.station.name}"))
    beam = getattr(fault, "beam", None)
    array = getattr(fault, "array", None)
    if beam is not None and array is not None:
        beams = int(plan.plant_parameters[f"{array}_beams"])
        if beam > beams:
            out.append(("beam", f"beam {beam} is beyond {array}'s {beams} beams"))
    node = getattr(fault, "node", None)
    if node is not None and node not in nodes:
        out.append(("node", f"no drive with node id {node} on the bus (drives: {sorted(nodes)})"))
    for can_id in getattr(fault, "can_ids", None) or ():
        if not 0 <= can_id <= 0x7FF:
            out.append(("can_ids", f"{can_id:#x} is not an 11-bit CAN identifier"))
    for name in getattr(fault, "values", None) or {}:
        if name not in inputs:
            out.append(("values", f"the plant has no input {name!r}"))
    return out


def _signals_of(fault: Fault) -> tuple[str, ...]:
    signals = getattr(fault, "signals", None)
    if signals is not None:
        return tuple(signals)
    signal = getattr(fault, "signal", None)
    return () if signal is None else (signal,)


def _fmu_inputs(n_objects: int) -> frozenset[str]:
    """The FMU's input variables (docs/plant.md), those of objects 1..``n_objects``."""
    return frozenset(
        v.name
        for v in expand()
        if v.causality == "input" and not (v.group.startswith("obj{k}") and v.index >= n_objects)
    )


def overrides_of(scenario: Scenario) -> Mapping[str, Any]:
    """The scenario's ``controller:`` overrides (none for ``controller: external``)."""
    return scenario.controller if isinstance(scenario.controller, dict) else {}


def controller_config(
    overrides: Mapping[str, Any], *, source: Path, lines: dict[Loc, int]
) -> ControllerConfig:
    """``controller/config/plant.yaml`` with the scenario's ``controller:`` overrides
    merged in (mappings recursively), validated as a controller config. Raises
    YamlValidationError naming the scenario file, the override's line and its field."""
    base = load_config(PACKAGED_PLANT_CONFIG)
    if not overrides:
        return base
    data = deep_merge(base.model_dump(mode="json"), overrides)
    try:
        return ControllerConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for error in exc.errors():
            loc = ("controller", *error_path(data, tuple(error["loc"])))
            hint = extra_key_hint(ControllerConfig, error)
            problems.append(f"{source}:{line_of(lines, loc)}: {dotted(loc)}: {error['msg']}{hint}")
        raise YamlValidationError("\n".join(problems)) from exc


def compile_plan(
    scenario: Scenario,
    *,
    scenario_path: Path,
    controller: ControllerConfig,
    station_path: Path | None = None,
) -> RunPlan:
    """Compile a validated scenario. ``station_path``: None resolves the scenario's
    ``station`` against its file (or the default station). Raises RigError subclasses
    for a station that does not load."""
    if station_path is None:
        station_path = (
            (scenario_path.parent / scenario.station).resolve()
            if scenario.station
            else DEFAULT_STATION_PATH
        )
    station = load_station(station_path)
    params: dict[str, Value] = {**geometry_parameters(controller), **plant_parameters(scenario)}
    stream = None
    if scenario.plant.stream is not None:
        params = {"c2_end_m": stream_c2_end_m(params), **params}
        stream = resolve_stream(
            scenario.plant.stream,
            seed=scenario.seed,
            config=controller,
            first_array_m=min(float(params["lah1_x_m"]), float(params["lav_x_m"])),
        )
    geometry = Geometry(
        lah1_x_m=float(params["lah1_x_m"]),
        lah2_x_m=float(params["lah2_x_m"]),
        lav_x_m=float(params["lav_x_m"]),
        c1_end_m=float(params["c1_end_m"]),
        c2_entry_m=float(params["c2_entry_m"]),
        trigger_target_m=float(params["lah1_x_m"])
        - controller.sensors.lah1.first_beam_m
        + controller.singulation.e_d_m,
    )
    cycle = next((e.target_s for e in scenario.expect if isinstance(e, CycleTime)), None)
    hold = next((e.hold_s for e in scenario.expect if isinstance(e, NoFalseSlipAlarm)), None)
    return RunPlan(
        scenario=scenario,
        scenario_path=scenario_path.resolve(),
        station_path=station_path,
        station=station,
        controller=controller,
        plant_parameters=params,
        geometry=geometry,
        walks=tuple((at_s, dict(values)) for at_s, values in walk_schedule(scenario)),
        truth_columns=tuple(
            truth_columns(MAX_OBJECTS if stream is not None else len(scenario.plant.objects))
        ),
        cycle_target_s=cycle if cycle is not None else controller.singulation.cycle_s,
        alarm_hold_s=hold if hold is not None else DEFAULT_ALARM_HOLD_S,
        stream=stream,
    )


# With a stream, C2 ends this far past LAH2's last beam: a bird's slot is free once its
# rear has passed it (docs/plant.md "Slots")
C2_END_PAST_LAH2_M = 0.1


def stream_c2_end_m(params: Mapping[str, Value]) -> float:
    """Where C2's modelled length ends in a stream run: past LAH2's last beam."""
    lah2_end_m = float(params["lah2_x_m"]) + (int(params["lah2_beams"]) - 1) * float(
        params["lah2_pitch_m"]
    )
    return round(lah2_end_m + C2_END_PAST_LAH2_M, 6)


def geometry_parameters(config: ControllerConfig) -> dict[str, Value]:
    """Plant sensor and drum geometry that matches what the controller is configured
    for. The controller's LAH1 frame (its E_D, its LAV position) starts at
    PLANT_X_ORIGIN_M on the plant's x; the drum stands just downstream of E_D, so that a
    front at E_D is within a finger's reach; LAH2 watches C2 (the controller tracks C2's
    objects with it), its frame starting 50 mm after the C2 entry."""
    s = config.sensors
    e_d_m = PLANT_X_ORIGIN_M + config.singulation.e_d_m
    c1_end_m = e_d_m + 0.05
    c2_entry_m = c1_end_m + 0.2
    return {
        "lah1_beams": s.lah1.beams,
        "lah1_pitch_m": s.lah1.pitch_m,
        "lah1_x_m": PLANT_X_ORIGIN_M + s.lah1.first_beam_m,
        "lah1_height_m": s.lah1.height_m,
        "lah2_beams": s.lah2.beams,
        "lah2_pitch_m": s.lah2.pitch_m,
        "lah2_x_m": c2_entry_m + 0.05 + s.lah2.first_beam_m,
        "lah2_height_m": s.lah2.height_m,
        "lav_beams": s.lav.beams,
        "lav_pitch_m": s.lav.pitch_m,
        "lav_x_m": PLANT_X_ORIGIN_M + s.lav.x_m,
        "lav_height_m": s.lav.first_beam_m,
        "c1_end_m": c1_end_m,
        "c2_entry_m": c2_entry_m,
        "singulator_reach_m": 0.12,
    }


def truth_columns(n_objects: int) -> list[str]:
    """The plant variables recorded with every truth row (besides the two clocks), from
    the FMU's variable declaration: every output (those of objects 1..``n_objects``
    only) and the conveyor and drum commands (the inputs that are not per object or per
    array)."""
    names = []
    for var in expand():
        per_object = var.group.startswith("obj{k}")
        if per_object and var.index >= n_objects:
            continue
        if var.causality == "output" or (var.causality == "input" and var.group == var.name):
            names.append(var.name)
    return names


def plant_parameters(scenario: Scenario) -> dict[str, float | int | bool]:
    """The FMU parameters for the scenario's plant and sensors (docs/plant.md)."""
    plant = scenario.plant
    params: dict[str, float | int | bool] = {
        "surface": SURFACES[plant.surface],
        "c1_tau_s": plant.c1.tau_s,
        "c1_initial_speed_m_s": plant.c1.initial_speed_m_s,
        "c2_tau_s": plant.c2.tau_s,
        "c2_initial_speed_m_s": plant.c2.initial_speed_m_s,
        "platform_mass_kg": plant.platform.mass_kg,
        "platform_damping_N_s_m": plant.platform.damping_N_s_m,
        "platform_spring_N_m": plant.platform.spring_N_m,
        "platform_x0_m": plant.platform.x0_m,
        "singulator_fingers": plant.singulator.fingers,
        "n_objects": len(plant.objects),
    }
    for name, value in (
        ("singulator_reach_m", plant.singulator.reach_m),
        ("c1_end_m", plant.c1_end_m),
        ("c2_entry_m", plant.c2_entry_m),
    ):
        if value is not None:
            params[name] = value
    front_m = 0.0
    previous_length_m = 0.0
    for k, obj in enumerate(plant.objects, start=1):
        if obj.x0_m is not None:
            front_m = obj.x0_m
        else:
            assert obj.gap_m is not None
            front_m = front_m - previous_length_m - obj.gap_m
        previous_length_m = obj.length_m
        # on the platform, positions are given with the platform at rest: they move with
        # its initial displacement
        shift_m = plant.platform.x0_m if plant.surface == "platform" else 0.0
        params.update(
            {
                f"obj{k}_shape": SHAPES[obj.shape],
                f"obj{k}_length_m": obj.length_m,
                f"obj{k}_height_m": obj.height_m,
                f"obj{k}_y0_m": obj.y0_m,
                f"obj{k}_x0_m": front_m + shift_m,
                f"obj{k}_mass_kg": obj.mass_kg,
                f"obj{k}_mu_s": obj.mu_s,
                f"obj{k}_mu_k": obj.mu_k,
            }
        )
    for array in ("lah1", "lah2", "lav"):
        spec: ArraySpec = getattr(scenario.sensors, array)
        for field, value in spec.model_dump(exclude_none=True).items():
            params[f"{array}_{field}"] = value
    params.update(plant.parameters)
    return params


def walk_schedule(scenario: Scenario) -> list[tuple[float, dict[str, float | int | bool]]]:
    """(time, plant inputs) for every object's walking steps."""
    events: list[tuple[float, dict[str, float | int | bool]]] = []
    for k, obj in enumerate(scenario.plant.objects, start=1):
        for step in obj.walk:
            events.append((step.at_s, {f"obj{k}_walk_speed_m_s": step.speed_m_s}))
    return sorted(events, key=lambda e: e[0])
