"""Singulation over the spacing envelope: does the controller hold its cycle time?

    python bench/singulation.py [--cycles 0.6,0.8,1.0,1.2,1.5] [--spacings 9] [--seeds 3]
                                [--birds 6] [--jobs 2] [--rig] [--c2-pitch]
                                [--out out/bench/singulation]

For every cycle time t_c and every front-to-front spacing d of a grid from below (15)'s
d_min to above the observable envelope's d_max (controller/singulation.py,
:func:`observable_envelope`), a stream of ``--birds`` broilers of random length
(0.20-0.30 m, seeded) at spacing d is run through the FMU plant with the controller's
core in this process (:func:`run_in_process`: the BL20 station model and the drives'
motion profiles between them, polls every 40 ms on a simulated clock, no sockets); with
``--rig`` through the whole rig in virtual time instead (``hilrig run --time virtual``:
the production controller process, the emulated gateway and drives on their wires).
Per cell (over its seeds) it prints the cycle-time error of the cycles after the first
(p95 and max of |t - t_c|, from the plant's truth of each presentation), the birds
presented, the cycles beyond 10 %, the ``cycle_lost`` records the controller logged and
the lost cycles it did not log, the trigger error p95, C2's worst pitch error (how far C2
moved between two landings against ``c2_speed x t_c``; in-process only), and whether d
lies inside (15) and inside the observable envelope; and it draws both envelopes against
t_c with each cell marked held (every cycle within 10 %) or not and the achieved
envelope, as a PNG.  ``--c2-pitch`` runs the controller with ``singulation.c2_pitch``.

The first cycle is left out: its start is the run's, not a presentation's. Bounded: at
most ``--max-runs`` runs (default 400); a rig run has a 300 s wall-clock cap.
"""

from __future__ import annotations

import argparse
import configparser
import functools
import itertools
import json
import math
import random
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controller.config import PACKAGED_PLANT_CONFIG, ControllerConfig, load_config
from controller.core import (
    CYCLE_BAND,
    ControllerCore,
    DriveActuals,
    PollInputs,
    c1_decel_m_s2,
    sighting_delay_s,
)
from controller.singulation import blind_speed_m_s, observable_envelope, spacing_envelope
from emulators.bl20.gateway import Bl20Gateway
from emulators.canbus.drive_roster import C1_DRIVE, C2_DRIVE, SINGULATOR_DRIVE
from emulators.canbus.motion_profile import (
    MODE_PROFILE_POSITION,
    MODE_PROFILE_VELOCITY,
    MotionProfile,
    ProfileLimits,
)
from rig.plan.plan import RunPlan, load_plan
from rig.plant.fmi import Plant
from rig.plant.simulate import ensure_fmu
from rig.run.runner import ANALOG

C2_SPEED_M_S = load_config(PACKAGED_PLANT_CONFIG).singulation.c2_speed_m_s  # the pitch's speed
RUN_WALL_CAP_S = 300.0


@dataclass(frozen=True)
class Envelopes:
    """(15) and the observable envelope for one t_c (m)."""

    d_min_15_m: float
    d_max_15_m: float
    d_min_obs_m: float
    d_max_obs_m: float
    d_max_obs_worst_m: float


def envelopes(cycle_s: float) -> Envelopes:
    """Both envelopes with the packaged plant.yaml's figures."""
    cfg = load_config(PACKAGED_PLANT_CONFIG)
    sing = cfg.singulation
    sighting = sing.e_d_m - cfg.sensors.lav.x_m
    delay = sighting_delay_s(cfg)  # the controller's own figures, as it uses them
    decel = c1_decel_m_s2(cfg)
    e15 = spacing_envelope(
        cycle_s=cycle_s,
        tau_s=sing.tau_s,
        mu=sing.mu,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
    )
    common = {
        "cycle_s": cycle_s,
        "sighting_m": sighting,
        "tau_s": sing.tau_s,
        "accel_m_s2": cfg.can.profile_accel_m_s2,
        "decel_m_s2": decel,
        "v_min_m_s": sing.v_min_m_s,
        "v_max_m_s": sing.v_max_m_s,
        "sighting_delay_s": delay,
    }
    cap = blind_speed_m_s(
        elapsed_s=0.0,
        cycle_s=cycle_s,
        sighting_m=sighting,
        tau_s=sing.tau_s,
        decel_m_s2=decel,
        v_min_m_s=sing.v_min_m_s,
        v_max_m_s=sing.v_max_m_s,
        sighting_delay_s=delay,
    )
    at_cap = observable_envelope(**common, start_speed_m_s=sing.v_max_m_s if cap is None else cap)
    worst = observable_envelope(**common, start_speed_m_s=sing.v_min_m_s)
    return Envelopes(
        d_min_15_m=e15.d_min_m,
        d_max_15_m=e15.d_max_m,
        d_min_obs_m=max(e15.d_min_m, at_cap.d_min_m),
        d_max_obs_m=min(e15.d_max_m, at_cap.d_max_m),
        d_max_obs_worst_m=min(e15.d_max_m, worst.d_max_m),
    )


def scenario(
    *, cycle_s: float, spacing_m: float, birds: int, seed: int, c2_pitch: bool = False
) -> dict[str, object]:
    """A stream of ``birds`` broilers at front-to-front ``spacing_m``, lengths seeded."""
    rng = random.Random(seed)
    lengths = [round(rng.uniform(0.20, 0.30), 3) for _ in range(birds)]
    bird = {"shape": "broiler", "height_m": 0.20, "mass_kg": 2.0, "mu_s": 0.6, "mu_k": 0.5}
    objects = [{**bird, "length_m": lengths[0], "x0_m": 0.996}]
    for ahead, length in itertools.pairwise(lengths):
        objects.append({**bird, "length_m": length, "gap_m": round(spacing_m - ahead, 4)})
    return {
        "name": f"sweep_tc{cycle_s:g}_d{spacing_m:.3f}_s{seed}",
        "description": "bench/singulation.py cell",
        "seed": seed,
        "duration_s": round(2.5 + birds * cycle_s + spacing_m / 0.3, 2),
        "controller": {"singulation": {"cycle_s": cycle_s, "c2_pitch": c2_pitch}},
        "plant": {
            "surface": "c1",
            "c1": {"tau_s": 0.25},
            "c2": {"tau_s": 0.25},
            "objects": objects,
        },
        "expect": [{"kind": "all_presented", "count": birds}],
    }


# ---- the in-process loop ---------------------------------------------------------------

TICK_S = 0.002  # the rig's ticker (rig/run/runner.py): drive cycles and gateway feeds


def _eds_defaults(path: Path, indices: tuple[int, ...]) -> dict[int, int]:
    """DefaultValue of each object in an EDS (INI) file, as the drive emulator loads it."""
    eds = configparser.ConfigParser()
    eds.read(path, encoding="utf-8")
    return {i: int(eds[f"{i:04X}"]["DefaultValue"], 0) for i in indices}


def _drive_profiles(cfg: ControllerConfig) -> dict[str, MotionProfile]:
    """The three drives' motion profiles as the controller leaves them after start-up:
    conveyors with its 0x6083/0x6084 (``can.profile_accel_m_s2``,
    ``can.safe_stop_decel_m_s2``), the drum with its EDS's own profile."""
    limits = (0x607F, 0x6083, 0x6084, 0x6085)
    conv = _eds_defaults(C1_DRIVE.eds_path, limits)
    conveyor = ProfileLimits(
        max_velocity=float(conv[0x607F]),
        acceleration=float(round(cfg.can.profile_accel_m_s2 * 1000)),
        deceleration=float(round(cfg.can.safe_stop_decel_m_s2 * 1000)),
        quick_stop_deceleration=float(conv[0x6085]),
    )
    drum = _eds_defaults(SINGULATOR_DRIVE.eds_path, (*limits, 0x6081))
    return {
        "c1": MotionProfile(mode=MODE_PROFILE_VELOCITY, limits=conveyor),
        "c2": MotionProfile(mode=MODE_PROFILE_VELOCITY, limits=conveyor),
        "singulator": MotionProfile(
            mode=MODE_PROFILE_POSITION,
            limits=ProfileLimits(
                max_velocity=float(drum[0x607F]),
                acceleration=float(drum[0x6083]),
                deceleration=float(drum[0x6084]),
                quick_stop_deceleration=float(drum[0x6085]),
                profile_velocity=float(drum[0x6081]),
            ),
        ),
    }


@dataclass(frozen=True)
class LoopFacts:
    """What one in-process run measured (truth from the plant, as the rig's facts)."""

    presentations_at_s: list[float]
    trigger_error_m: list[float]
    events: list[dict[str, Any]]
    c2_spacings_m: list[float]
    """rear to rear of each object and the one before it on C2, as it landed (m): how far
    C2 moved between the two landings"""

    @property
    def cycle_times_s(self) -> list[float]:
        return [b - a for a, b in itertools.pairwise(self.presentations_at_s)]


def run_in_process(plan: RunPlan, *, fmu_path: Path) -> LoopFacts:
    """One scenario through the FMU plant with the controller's core in this process.

    The core is given what the gateway and the drives would give it, every
    ``gateway.poll_period_s`` on a simulated clock: the packed input image of the BL20
    station model (emulators/bl20: its modules' 20 Hz filter, scaling, diagnostics), fed
    the plant's analog outputs every 2 ms tick; and the drives' actual values from the
    CiA 402 motion profiles (emulators/canbus/motion_profile.py: the speed ramps, the
    drum's profile position move), in their wire units (mm/s, um, mrad).  A trigger is
    applied at its planned instant.  No sockets and no wire latencies (docs/controller.md,
    "The in-process loop").
    """
    cfg = plan.controller
    core = ControllerCore(config=cfg)
    gateway = Bl20Gateway(station=plan.station, start_at_s=0.0)
    drives = _drive_profiles(cfg)
    axes = {"c1": C1_DRIVE, "c2": C2_DRIVE, "singulator": SINGULATOR_DRIVE}
    station = cfg.station
    n = plan.n_objects
    fronts = [f"obj{k}_front_m" for k in range(1, n + 1)]
    rears = [f"obj{k}_rear_m" for k in range(1, n + 1)]
    on_c2 = [f"obj{k}_on_c2" for k in range(1, n + 1)]
    truth = [*fronts, *rears, *on_c2, "singulator_transfers"]
    actual_names = sorted(
        {
            name
            for d in axes.values()
            for name in (d.axis.speed_output, d.axis.position_output)
            if name is not None
        }
    )
    period_s = cfg.gateway.poll_period_s
    end_s = float(plan.scenario.duration_s)
    target_m = plan.geometry.trigger_target_m
    presentations: list[float] = []
    trigger_errors: list[float] = []
    events: list[dict[str, Any]] = []
    c2_spacings: list[float] = []
    placed: list[int] = []  # objects on C2, in the order they landed
    with Plant(
        fmu_path, parameters=dict(plan.plant_parameters), inputs=plan.scenario.inputs
    ) as plant:
        position = dict.fromkeys(axes, 0.0)  # drive units, exact
        transfers = int(plant.get(["singulator_transfers"])["singulator_transfers"])

        speed = dict.fromkeys(axes, 0.0)  # SI

        def read_actuals(dt_s: float) -> None:
            """Each drive's actual values after a tick of ``dt_s``, as the drive emulator
            reads them: the plant's truth, a position integrated from the speed
            (trapezoid) where the plant has none (C2), a speed from the position where
            it has no speed (the drum)."""
            values = plant.get(actual_names)
            for name, drive in axes.items():
                axis = drive.axis
                previous_m = position[name] * drive.position_unit_si
                new_speed = speed[name]
                if axis.speed_output is not None:
                    new_speed = float(values[axis.speed_output])
                if axis.position_output is not None:
                    new_position = float(values[axis.position_output])
                    if axis.speed_output is None and dt_s > 0.0:
                        new_speed = (new_position - previous_m) / dt_s
                else:
                    new_position = previous_m + 0.5 * (new_speed + speed[name]) * dt_s
                position[name] = new_position / drive.position_unit_si
                speed[name] = new_speed

        def actuals() -> dict[str, tuple[int, int]]:
            """(velocity actual, position actual) of each drive, in its wire units."""
            return {
                name: (round(speed[name] / drive.velocity_unit_si), round(position[name]))
                for name, drive in axes.items()
            }

        def advance(to_s: float) -> None:
            """Drive cycles and gateway feeds every tick up to ``to_s``."""
            nonlocal transfers
            while plant.time_s < to_s - 1e-12:
                step_s = min(TICK_S, to_s - plant.time_s)
                now_s = plant.time_s
                for name, profile in drives.items():
                    profile.move(
                        dt_s=step_s, now_s=now_s, position_actual=position[name], halt=False
                    )
                    command = profile.velocity_command(position_actual=position[name], enabled=True)
                    plant.set(
                        {axes[name].axis.speed_cmd_input: command * axes[name].velocity_unit_si},
                        allow={"input"},
                    )
                plant.advance_to(now_s + step_s)
                read_actuals(step_s)
                values = plant.get(list(ANALOG))
                gateway.feed(values={k: float(v) for k, v in values.items()}, at_s=plant.time_s)
                count = int(plant.get(["singulator_transfers"])["singulator_transfers"])
                if count > transfers:
                    presentations.append(plant.time_s)
                    state = plant.get(truth)
                    landed = [k for k, c in enumerate(on_c2) if state[c] and k not in placed]
                    if landed and placed:
                        # the pitch on C2: how far the one before has moved since it landed
                        # (rear to rear: the plant lays each object's rear at one place)
                        c2_spacings.append(
                            float(state[rears[placed[-1]]]) - float(state[rears[landed[0]]])
                        )
                    placed.extend(landed)
                transfers = count

        poll_at_s = 0.0
        while poll_at_s < end_s:
            advance(poll_at_s)
            gateway.advance_to(poll_at_s)
            image = gateway.read_registers(
                address=station.input_start_register, count=station.input_words()
            )
            wire = actuals()
            at = {
                name: DriveActuals(
                    velocity_m_s=wire[name][0] * drive.velocity_unit_si,
                    position_m=wire[name][1] * drive.position_unit_si,
                    position_received_m=wire[name][1] * drive.position_unit_si,
                    position_received_at_s=poll_at_s,
                )
                for name, drive in axes.items()
            }
            commands = core.step(
                PollInputs(
                    now_s=poll_at_s,
                    next_poll_at_s=poll_at_s + period_s,
                    image=image,
                    c1=at["c1"],
                    c2=at["c2"],
                    singulator=at["singulator"],
                )
            )
            events.extend(commands.events)
            drives["c1"].target_velocity = round(commands.c1_speed_m_s * 1000)
            drives["c2"].target_velocity = round(commands.c2_speed_m_s * 1000)
            if commands.trigger is not None:
                fire_s = max(poll_at_s, commands.trigger.fire_at_s)
                advance(fire_s)
                state = plant.get(truth)
                riding = [
                    float(state[f]) for f, c in zip(fronts, on_c2, strict=True) if not state[c]
                ]
                if riding:
                    trigger_errors.append(max(riding) - target_m)
                drum = drives["singulator"]
                drum.write_target_position(cfg.singulation.finger_pitch_counts)
                drum.accept_set_point(relative=True)
                drum.close_latch()
                core.note_trigger_sent(at_s=fire_s)
                events.append({"event": "trigger_sent", "at_s": fire_s})
            poll_at_s += period_s
    return LoopFacts(
        presentations_at_s=presentations,
        trigger_error_m=trigger_errors,
        events=events,
        c2_spacings_m=c2_spacings,
    )


def run_cell(out: Path, spec: dict[str, object]) -> dict[str, Any]:
    """Run one cell through the whole rig in virtual time; its facts (from metrics.json
    and the controller's log)."""
    folder = out / str(spec["name"])
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "rig.cli.main",
            "run",
            str(path),
            "--time",
            "virtual",
            "--out",
            str(folder / "run"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=RUN_WALL_CAP_S,
        check=False,
    )
    metrics = folder / "run" / "metrics.json"
    if not metrics.exists():
        return {"error": "no metrics.json"}
    facts: dict[str, Any] = json.loads(metrics.read_text())["facts"]
    log = folder / "run" / "controller.log"
    lines = log.read_text(encoding="utf-8").splitlines() if log.exists() else []
    events = [json.loads(line) for line in lines if line.startswith("{")]
    facts["lost_logged"] = lost_logged(events)
    facts["unlogged"] = unlogged_lost(
        events, list(facts["cycle_times_s"]), cycle_s=float(facts["cycle_target_s"])
    )
    return facts


@functools.cache
def _fmu() -> Path:
    return ensure_fmu()


def lost_logged(events: list[dict[str, Any]]) -> int:
    """``cycle_lost`` events of cycles a trigger ended (not the wait after the last bird)."""
    sent = [e["at_s"] for e in events if e["event"] == "trigger_sent"]
    last = max(sent, default=-math.inf)
    return sum(e["event"] == "cycle_lost" and e["cycle_started_at_s"] < last for e in events)


def unlogged_lost(events: list[dict[str, Any]], cycles_s: list[float], *, cycle_s: float) -> int:
    """Cycles (after the first) beyond 10 % of t_c with no ``cycle_lost`` logged for the
    cycle the trigger before them started."""
    sent = [e["at_s"] for e in events if e["event"] == "trigger_sent"]
    logged = {round(e["cycle_started_at_s"], 6) for e in events if e["event"] == "cycle_lost"}
    count = 0
    for k, cycle in enumerate(cycles_s):
        if k == 0 or abs(cycle - cycle_s) <= CYCLE_BAND * cycle_s or k >= len(sent):
            continue
        count += round(sent[k], 6) not in logged
    return count


def run_cell_in_process(spec: dict[str, object]) -> dict[str, Any]:
    """Run one cell with :func:`run_in_process`; its facts, keyed as the rig's."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scenario.yaml"
        path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
        plan = load_plan(path)
        facts = run_in_process(plan, fmu_path=_fmu())
    return {
        "cycle_times_s": facts.cycle_times_s,
        "trigger_error_m": facts.trigger_error_m,
        "presentations_at_s": facts.presentations_at_s,
        "lost_logged": lost_logged(facts.events),
        "c2_spacings_m": facts.c2_spacings_m,
        "unlogged": unlogged_lost(facts.events, facts.cycle_times_s, cycle_s=plan.cycle_target_s),
    }


def p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]


@dataclass
class Cell:
    """One (t_c, d) cell over its seeds."""

    cycle_s: float
    spacing_m: float
    env: Envelopes
    errors_s: list[float]
    triggers_m: list[float]
    presented: list[int]
    lost_logged: int
    failed: int
    pitch_errors_m: list[float]
    unlogged: int

    @property
    def held(self) -> bool:
        return bool(self.errors_s) and max(self.errors_s) <= CYCLE_BAND * self.cycle_s

    @property
    def inside(self) -> bool:
        return self.env.d_min_obs_m <= self.spacing_m <= self.env.d_max_obs_m


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", default="0.6,0.8,1.0,1.2,1.5")
    parser.add_argument("--spacings", type=int, default=9, help="grid points per t_c")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--birds", type=int, default=6)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--max-runs", type=int, default=400)
    parser.add_argument("--rig", action="store_true", help="run the whole rig in virtual time")
    parser.add_argument(
        "--c2-pitch", action="store_true", help="singulation.c2_pitch on (C2 keeps the pitch)"
    )
    parser.add_argument("--out", type=Path, default=Path("out/bench/singulation"))
    args = parser.parse_args()
    if not 2 <= args.birds <= 8:
        parser.error("--birds must be 2..8 (the FMU's object slots)")
    cycles = [float(c) for c in args.cycles.split(",")]
    grid: list[tuple[float, float, Envelopes]] = []
    for cycle_s in cycles:
        env = envelopes(cycle_s)
        low = 0.75 * env.d_min_15_m
        high = 1.5 * env.d_max_obs_m
        for i in range(args.spacings):
            spacing = low + (high - low) * i / max(1, args.spacings - 1)
            grid.append((cycle_s, round(spacing, 3), env))
    runs = [(c, d, seed) for c, d, _ in grid for seed in range(1, args.seeds + 1)]
    if len(runs) > args.max_runs:
        parser.error(f"{len(runs)} runs exceed --max-runs {args.max_runs}")
    specs = [
        scenario(cycle_s=c, spacing_m=d, birds=args.birds, seed=s, c2_pitch=args.c2_pitch)
        for c, d, s in runs
    ]
    how = "through the rig in virtual time" if args.rig else "in-process"
    print(f"{len(runs)} runs {how}, {args.jobs} at a time", flush=True)
    started = time.monotonic()
    results: list[dict[str, Any]] = []
    if args.rig:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for k, facts in enumerate(pool.map(lambda spec: run_cell(args.out, spec), specs)):
                results.append(facts)
                print(f"  {k + 1}/{len(runs)}", end="\r", flush=True)
    else:
        ensure_fmu()  # build once before the workers start
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for k, facts in enumerate(pool.map(run_cell_in_process, specs)):
                results.append(facts)
                print(f"  {k + 1}/{len(runs)}", end="\r", flush=True)
    wall_s = time.monotonic() - started
    cells = []
    for cycle_s, spacing, env in grid:
        mine = [
            f for (c, d, _), f in zip(runs, results, strict=True) if (c, d) == (cycle_s, spacing)
        ]
        ok = [f for f in mine if "error" not in f]
        cells.append(
            Cell(
                cycle_s=cycle_s,
                spacing_m=spacing,
                env=env,
                errors_s=[abs(c - cycle_s) for f in ok for c in list(f["cycle_times_s"])[1:]],
                triggers_m=[abs(e) for f in ok for e in f["trigger_error_m"] if e is not None],
                presented=[len(f["presentations_at_s"]) for f in ok],
                lost_logged=sum(int(f.get("lost_logged", 0)) for f in ok),
                failed=len(mine) - len(ok),
                pitch_errors_m=[
                    abs(x - C2_SPEED_M_S * cycle_s)
                    for f in ok
                    for x in list(f.get("c2_spacings_m", []))[1:]  # as the cycles: not the first
                ],
                unlogged=sum(int(f.get("unlogged", 0)) for f in ok),
            )
        )
    print(
        f"{'t_c s':>6} {'d m':>6} {'(15)':>5} {'obs':>4} {'pres':>9} "
        f"{'cyc p95 ms':>10} {'cyc max ms':>10} {'held':>5} {'lost>10%':>8} {'logged':>6} "
        f"{'unlogged':>8} {'trig p95 mm':>11} {'C2 pitch max mm':>15}"
    )
    for cell in cells:
        env = cell.env
        errors = cell.errors_s
        in15 = env.d_min_15_m <= cell.spacing_m <= env.d_max_15_m
        late = sum(e > CYCLE_BAND * cell.cycle_s for e in errors)
        presented = f"{min(cell.presented, default=0)}/{args.birds}x{len(cell.presented)}"
        print(
            f"{cell.cycle_s:6.2f} {cell.spacing_m:6.3f} {'in' if in15 else 'out':>5} "
            f"{'in' if cell.inside else 'out':>4} {presented:>9} "
            f"{1000 * p95(errors) if errors else math.nan:10.0f} "
            f"{1000 * max(errors) if errors else math.nan:10.0f} "
            f"{'yes' if cell.held else 'no':>5} {late:8d} {cell.lost_logged:6d} {cell.unlogged:8d} "
            f"{1000 * p95(cell.triggers_m) if cell.triggers_m else math.nan:11.2f} "
            f"{1000 * max(cell.pitch_errors_m, default=math.nan):15.0f}"
            + (f"  ({cell.failed} runs failed)" if cell.failed else "")
        )
    print("\nenvelopes (m): t_c, (15) d_min..d_max, observable d_min..d_max (start at the cap),")
    print("               observable d_max from a start at v_min")
    for cycle_s in cycles:
        env = envelopes(cycle_s)
        print(
            f"  {cycle_s:4.2f}  {env.d_min_15_m:.3f}..{env.d_max_15_m:.3f}  "
            f"{env.d_min_obs_m:.3f}..{env.d_max_obs_m:.3f}  {env.d_max_obs_worst_m:.3f}"
        )
    inside = [c for c in cells if c.inside]
    if inside:
        held = sum(c.held for c in inside)
        trig = [t for c in inside for t in c.triggers_m]
        print(
            f"\ninside the observable envelope: {held} of {len(inside)} cells held "
            f"(every cycle of every seed within 10 %), trigger p95 {1000 * p95(trig):.2f} mm"
        )
    print(f"wall time {wall_s:.0f} s for {len(runs)} runs ({wall_s / len(runs):.2f} s per run)")
    png = args.out / "envelope.png"
    plot(png, cycles, [(c.cycle_s, c.spacing_m, c.held, c.inside) for c in cells])
    print(f"plot: {png}")
    return 0


def plot(path: Path, cycles: list[float], rows: list[tuple[float, float, bool, bool]]) -> None:
    """Both envelopes against t_c, each cell marked held or not."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = [0.5 + 0.01 * i for i in range(111)]
    env = [envelopes(t) for t in grid]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(grid, [e.d_min_15_m for e in env], "k-", label="(15) d_min")
    ax.plot(grid, [e.d_max_15_m for e in env], "k--", label="(15) d_max")
    ax.plot(grid, [e.d_min_obs_m for e in env], "b-", label="observable d_min")
    ax.plot(grid, [e.d_max_obs_m for e in env], "b--", label="observable d_max (start at cap)")
    ax.plot(grid, [e.d_max_obs_worst_m for e in env], "b:", label="observable d_max (start v_min)")
    # the achieved envelope: at each t_c the spacings from the least to the largest of
    # the run of held cells around the observable envelope's middle
    achieved: list[tuple[float, float, float]] = []
    for cycle_s in cycles:
        mine = sorted((d, held) for c, d, held, _ in rows if c == cycle_s)
        env_c = envelopes(cycle_s)
        middle = 0.5 * (env_c.d_min_obs_m + env_c.d_max_obs_m)
        if not mine:
            continue
        k = min(range(len(mine)), key=lambda i: abs(mine[i][0] - middle))
        if not mine[k][1]:
            continue
        lo = hi = k
        while lo > 0 and mine[lo - 1][1]:
            lo -= 1
        while hi < len(mine) - 1 and mine[hi + 1][1]:
            hi += 1
        achieved.append((cycle_s, mine[lo][0], mine[hi][0]))
    if achieved:
        ax.plot([a[0] for a in achieved], [a[2] for a in achieved], "g-", label="achieved d_max")
        ax.plot(
            [a[0] for a in achieved],
            [a[1] for a in achieved],
            "g--",
            lw=0.8,
            label="least spacing run (held)",
        )
    for flag, marker, label in ((True, "go", "held"), (False, "rx", "not held")):
        pts = [(c, d) for c, d, held, _ in rows if held is flag]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker, label=label)
    ax.set_xlabel("cycle time t_c (s)")
    ax.set_ylabel("front-to-front spacing d (m)")
    ax.set_title("Spacing envelopes and the cells the controller held (in-process sweep)")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    del cycles


if __name__ == "__main__":
    sys.exit(main())
