"""What happened in a recorded run, in numbers: the facts the judges measure against
their limits. Read only from the run's records and truth, never from the controller's
own log.

Where each fact comes from:
- slip alarm, sensor fault, safe-state lamp: the output image (``outputs.jsonl``, the
  gateway's record of every output change) at the bits named in the controller's config;
- triggers: the singulator drive's controlword frames on the bus (``can.jsonl``): RPDO1
  of the drum's node or an SDO download to 0x6040, new-set-point bit 4 rising;
- conveyor stops: the target velocities the controller sent to C1 and C2;
- slips, positions, presentations: the plant truth (``trace.parquet``);
- fault instants: the fault events (``events.jsonl``);
- the poll period: the input-image reads arriving at the gateway (``modbus.jsonl``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controller.drives import CW_ENABLE_OPERATION, CW_NEW_SET_POINT, SW_FAULT
from controller.errors import ControllerError
from controller.sysid import PlatformIdentification
from emulators.bl20.station import DoSlotSpec
from emulators.canbus.cia402_state_machine import CW_HALT
from rig.evaluate import analysis
from rig.evaluate import metrics as m
from rig.evaluate.loaded import RunData
from rig.plan.scenario import C2Pitch, PlatformIdentified, ProfileError, SensorAccuracy
from rig.records.canopen import RPDO1, RPDO2, SDO_RX

# True slips shorter than this cannot show in 40 ms polls and are not counted as events.
MIN_SLIP_EVENT_S = 0.04


@dataclass(frozen=True, kw_only=True)
class SlipEvent:
    """A true slip of ``object`` (1-based) and the alarm that answered it (plant time, s)."""

    object: int
    onset_s: float
    end_s: float
    alarm_at_s: float | None

    @property
    def latency_s(self) -> float | None:
        return None if self.alarm_at_s is None else self.alarm_at_s - self.onset_s


@dataclass(frozen=True, kw_only=True)
class FaultReaction:
    """When the faults acted and what the controller showed at the interfaces (plant
    time, s; None where it did not happen)."""

    first_fault_s: float | None
    last_fault_off_s: float | None
    safe_state_at_s: float | None
    sensor_fault_at_s: float | None
    recovered_at_s: float | None
    # instants a conveyor was left or commanded moving while the lamp showed the safe
    # state, and before the safe state's cause was gone (see :func:`standing_owed`)
    moving_in_safe_state_at_s: tuple[float, ...] = ()
    released_before_cause_ended_at_s: tuple[float, ...] = ()
    # the lamp's and the sensor-fault output's rises before the first fault: a reaction
    # shown with nothing to react to (one that blinks its outputs would otherwise meet
    # any latency)
    safe_state_before_fault_at_s: tuple[float, ...] = ()
    sensor_fault_before_fault_at_s: tuple[float, ...] = ()

    def since_first_fault(self, at_s: float | None) -> float | None:
        if at_s is None or self.first_fault_s is None:
            return None
        return at_s - self.first_fault_s

    @property
    def recovery_s(self) -> float | None:
        if self.recovered_at_s is None or self.last_fault_off_s is None:
            return None
        return self.recovered_at_s - self.last_fault_off_s


@dataclass(frozen=True, kw_only=True)
class Timing:
    """The controller's polls and the rig's own real-time health (s)."""

    poll_periods_s: tuple[float, ...]
    poll_period_target_s: float  # the controller's configured period
    gateway_response_s: tuple[float, ...]
    plant_lag_p99_s: float | None
    plant_lag_max_s: float | None
    ticker_overruns: int | None
    drive_tick_overruns: int | None
    time_mode: str = "real"  # who kept time (run.json): in "virtual" the host is not measured


@dataclass(frozen=True, kw_only=True)
class ProfileFacts:
    """Example 1: the LAV profile's x-error per design configuration at each imaged
    column (m), and the travel the object lost while it slipped (truth, m)."""

    times_s: tuple[float, ...]
    errors_m: dict[str, tuple[float, ...]]  # "DC-A", "DC-B", "DC-C"
    lost_travel_m: float


@dataclass(frozen=True, kw_only=True)
class PlatformFacts:
    """Example 2: the identification from LAH2, or why there is none."""

    identification: PlatformIdentification | None
    error: str = ""


@dataclass(frozen=True, kw_only=True)
class RunFacts:
    scenario: str
    complete: bool
    cut_short_reason: str
    duration_s: float
    slip_events: tuple[SlipEvent, ...]
    false_alarms_at_s: tuple[float, ...]
    triggers_at_s: tuple[float, ...]
    trigger_target_m: float
    trigger_errors_m: tuple[float | None, ...]  # None: nothing on C1 at that trigger
    presentations_at_s: tuple[float, ...]
    cycle_target_s: float
    faults: FaultReaction
    timing: Timing
    # the paper analyses the expectations ask for: by object, and by spring stiffness
    profiles: dict[int, ProfileFacts] = field(default_factory=dict)
    platforms: dict[float, PlatformFacts] = field(default_factory=dict)
    # Table IV's reading errors, by object
    accuracy: dict[int, analysis.ReadingErrors] = field(default_factory=dict)
    # each bird laid on C2 after another: its landing instant and its pitch to the bird
    # before it, settled (None: either no longer on C2 to tell)
    c2_pitches: tuple[tuple[float, float | None], ...] = ()
    # a stream run's birds and windows (rig.evaluate.stream.StreamFacts; None: no stream)
    stream: Any = None

    @property
    def cycle_times_s(self) -> list[float]:
        return m.cycle_times(self.presentations_at_s)

    @property
    def cycle_errors_s(self) -> list[float]:
        return [c - self.cycle_target_s for c in self.cycle_times_s]

    def to_json(self) -> dict[str, Any]:
        """The facts as numbers with their units in their names."""
        f = self.faults
        return {
            "complete": self.complete,
            "duration_s": self.duration_s,
            "slip_events": [
                {
                    "object": e.object,
                    "onset_s": e.onset_s,
                    "end_s": e.end_s,
                    "alarm_at_s": e.alarm_at_s,
                    "latency_s": e.latency_s,
                }
                for e in self.slip_events
            ],
            "false_slip_alarm_at_s": list(self.false_alarms_at_s),
            "triggers_at_s": list(self.triggers_at_s),
            "trigger_target_m": self.trigger_target_m,
            "trigger_error_m": list(self.trigger_errors_m),
            "presentations_at_s": list(self.presentations_at_s),
            "c2_pitches": [{"landed_at_s": t, "pitch_m": p} for t, p in self.c2_pitches],
            "cycle_target_s": self.cycle_target_s,
            "cycle_times_s": self.cycle_times_s,
            "first_fault_s": f.first_fault_s,
            "last_fault_off_s": f.last_fault_off_s,
            "safe_state_at_s": f.safe_state_at_s,
            "sensor_fault_at_s": f.sensor_fault_at_s,
            "recovered_at_s": f.recovered_at_s,
            "moving_in_safe_state_at_s": list(f.moving_in_safe_state_at_s),
            "released_before_cause_ended_at_s": list(f.released_before_cause_ended_at_s),
            "safe_state_before_fault_at_s": list(f.safe_state_before_fault_at_s),
            "sensor_fault_before_fault_at_s": list(f.sensor_fault_before_fault_at_s),
            "poll_period_s": m.stats(self.timing.poll_periods_s),
            "gateway_response_s": m.stats(self.timing.gateway_response_s),
            "plant_lag_p99_s": self.timing.plant_lag_p99_s,
            "plant_lag_max_s": self.timing.plant_lag_max_s,
            "ticker_overruns": self.timing.ticker_overruns,
            "drive_tick_overruns": self.timing.drive_tick_overruns,
            "profiles": {
                str(k): {
                    "times_s": list(p.times_s),
                    "errors_m": {dc: list(v) for dc, v in p.errors_m.items()},
                    "lost_travel_m": p.lost_travel_m,
                }
                for k, p in self.profiles.items()
            },
            "platforms": {str(k): _platform_json(p) for k, p in self.platforms.items()},
            "accuracy": {
                str(k): {
                    "times_s": list(a.times_s),
                    "position_error_m": list(a.position_m),
                    "velocity_error_m_s": list(a.velocity_m_s),
                    "acceleration_error_m_s2": list(a.acceleration_m_s2),
                }
                for k, a in self.accuracy.items()
            },
            **({} if self.stream is None else {"stream": self.stream.to_json()}),
        }


def _platform_json(p: PlatformFacts) -> dict[str, Any]:
    ident = p.identification
    if ident is None:
        return {"error": p.error}
    return {
        "mass_kg": ident.mass_kg,
        "damping_N_s_m": ident.damping_N_s_m,
        "damping_ratio": ident.damping_ratio,
        "damped_period_s": ident.damped_period_s,
        "delta": ident.delta,
        "peaks": [[pk.at_s, pk.value_m] for pk in ident.peaks],
    }


# ---------------------------------------------------------------- interface signals


def output_bit(data: RunData, bit: int | None) -> list[tuple[float, bool]]:
    """Changes of one bit of the output image as (plant time, value). The gateway packs
    the output image from its DO modules in slot order, four bits each (docs/gateway.md):
    bit b is channel b % 4 of the (b // 4)-th DO slot; a bit no slot has never changes."""
    if bit is None:
        return []
    do_slots = [s.slot for s in data.plan.station.slots if isinstance(s, DoSlotSpec)]
    if bit // 4 >= len(do_slots):
        return []
    slot, channel = do_slots[bit // 4], bit % 4
    return [
        (data.t(o.clock_s), o.value)
        for o in data.records.outputs
        if o.slot == slot and o.channel == channel
    ]


def trigger_instants(data: RunData) -> list[float]:
    """Instants of the new-set-point bit rising in the drum's controlword with a target
    other than the last trigger's.

    The controller repeats a set-point the drum has not acknowledged (its frame may be
    lost) with the same absolute target; a repeat whose original did arrive is not a
    second trigger."""
    node_id = data.config.can.singulator_node_id
    out: list[float] = []
    previous = 0
    triggered_target: object = object()  # no trigger yet: any target is new
    for cw in data.decoder.controlwords(node_id, drum=True):
        rising = cw.word & CW_NEW_SET_POINT and not previous & CW_NEW_SET_POINT
        if rising and cw.target != triggered_target:
            out.append(data.t(cw.clock_s))
            triggered_target = cw.target
        previous = cw.word
    return out


def conveyor_stop_instants(
    timelines: Sequence[list[tuple[float, bool]]],
) -> tuple[list[float], list[float]]:
    """Instants both conveyors became commanded to stand (:func:`_standing_timeline`,
    one per conveyor), and instants the line was running again after such a stop: both
    commanded to move (the later of the two commands). One conveyor started alone is no
    restart of the line (until December 2026 it was, and a controller that recovered
    with C1 only, C2 left standing, passed every fault scenario's recovery)."""
    events = sorted((t, k, standing) for k, tl in enumerate(timelines) for t, standing in tl)
    standing_now: dict[int, bool] = {}
    stopped = False
    stops: list[float] = []
    restarts: list[float] = []
    for t, k, standing in events:
        standing_now[k] = standing
        known = len(standing_now) == len(timelines)
        if known and all(standing_now.values()) and not stopped:
            stops.append(t)
            stopped = True
        elif stopped and known and not any(standing_now.values()):
            restarts.append(t)
            stopped = False
    return stops, restarts


def poll_instants(data: RunData) -> list[float]:
    """Plant times of the controller's input-image reads arriving at the gateway (on
    its own connections: another client's reads are not its polls)."""
    start = data.config.station.input_start_register
    clients = data.records.controller_clients
    return [
        data.t(r.clock_s)
        for r in data.records.modbus
        if r.client in clients and r.reads_registers_at(start)
    ]


# ---------------------------------------------------------------- facts


def true_slips(data: RunData) -> list[tuple[int, m.Interval]]:
    """Slip intervals of each object in truth, while it is on C1 in front of the sensors
    and not held against the drum (there the belt slides under it by design)."""
    t = data.trace["plant_time_s"]
    out = []
    for k in range(1, data.plan.n_objects + 1):
        held = data.trace[f"obj{k}_held"].astype(bool)
        on_c2 = data.trace[f"obj{k}_on_c2"].astype(bool)
        flags = data.trace[f"obj{k}_slipping"].astype(bool) & ~held & ~on_c2
        out += [(k, iv) for iv in m.runs(t, flags) if iv.duration_s >= MIN_SLIP_EVENT_S]
    return out


def slip_facts(data: RunData) -> tuple[tuple[SlipEvent, ...], tuple[float, ...]]:
    """Each true slip with the alarm that answered it, and the alarms no slip explains."""
    alarm = output_bit(data, data.config.station.slip_alarm_bit)
    slips = true_slips(data)
    hold_s = data.plan.alarm_hold_s
    # the controller holds its alarm this long after the last slip it saw (its config)
    latch_s = data.config.slip.alarm_hold_s
    intervals = [iv for _, iv in slips]
    detections = m.slip_detections(intervals, alarm, hold_s=hold_s, latch_s=latch_s)
    events = tuple(
        SlipEvent(object=k, onset_s=d.onset_s, end_s=d.end_s, alarm_at_s=d.alarm_at_s)
        for (k, _), d in zip(slips, detections, strict=True)
    )
    t = data.trace["plant_time_s"]
    end_s = float(t[-1]) if len(t) else 0.0
    false = m.false_alarms(intervals, alarm, hold_s=hold_s, latch_s=latch_s, end_s=end_s)
    return events, tuple(false)


def trigger_errors(data: RunData, triggers: list[float]) -> list[float | None]:
    """Truth front of the downstream-most object still on C1 at each trigger, minus E_D;
    None for a trigger with nothing on C1 (or no truth to tell), which never passes."""
    t = data.trace["plant_time_s"]
    target_m = data.plan.geometry.trigger_target_m
    errors: list[float | None] = []
    for at_s in triggers:
        if not len(t):
            errors.append(None)
            continue
        idx = min(int(np.searchsorted(t, at_s)), len(t) - 1)
        fronts = [
            m.interpolate(t, data.trace[f"obj{k}_front_m"], at_s)
            for k in range(1, data.plan.n_objects + 1)
            if not bool(data.trace[f"obj{k}_on_c2"][idx])
            # a free slot (a stream's, docs/plant.md "Slots") holds nothing
            and (f"obj{k}_in_use" not in data.trace or bool(data.trace[f"obj{k}_in_use"][idx]))
        ]
        errors.append(max(fronts) - target_m if fronts else None)
    return errors


def presentations(data: RunData) -> list[float]:
    """Instants the singulator moved an object onto C2 (truth: its transfer count)."""
    t = data.trace["plant_time_s"]
    transfers = data.trace.get("singulator_transfers", np.zeros_like(t))
    return [float(t[i]) for i in np.flatnonzero(np.diff(transfers) > 0) + 1]


def c2_landings(data: RunData) -> list[tuple[float, int]]:
    """Each instant an object came onto C2 (its ``on_c2`` truth rising), with its
    object number, in time order."""
    t = data.trace["plant_time_s"]
    landings = []
    for k in range(1, data.plan.n_objects + 1):
        on_c2 = np.asarray(data.trace[f"obj{k}_on_c2"]).astype(np.int8)
        landings += [(float(t[i]), k) for i in np.flatnonzero(np.diff(on_c2) > 0) + 1]
    return sorted(landings)


def c2_pitches(
    data: RunData, *, settle_s: float, edge: str = "rear"
) -> list[tuple[float, float | None]]:
    """The pitch on C2 between each bird and the one laid before it, ``settle_s`` after
    it landed (truth), from their ``edge`` ("rear" or "front"). None where either is no
    longer on C2 then, or the run ended first: a pitch that cannot be told never passes."""
    t = data.trace["plant_time_s"]
    landings = c2_landings(data)
    pitches: list[tuple[float, float | None]] = []
    for (_, before), (landed_s, k) in itertools.pairwise(landings):
        at_s = landed_s + settle_s
        idx = int(np.searchsorted(t, at_s))
        if idx >= len(t) or not (
            bool(data.trace[f"obj{k}_on_c2"][idx]) and bool(data.trace[f"obj{before}_on_c2"][idx])
        ):
            pitches.append((landed_s, None))
            continue
        ahead = m.interpolate(t, data.trace[f"obj{before}_{edge}_m"], at_s)
        behind = m.interpolate(t, data.trace[f"obj{k}_{edge}_m"], at_s)
        pitches.append((landed_s, ahead - behind))
    return pitches


def fault_reaction(data: RunData) -> FaultReaction:
    """When the first fault started and the last ended, and when the controller showed
    its safe state, a sensor fault and its recovery at the interfaces."""
    cfg = data.config.station
    on = [f.plant_time_s for f in data.records.faults if f.action == "on"]
    off = [f.plant_time_s for f in data.records.faults if f.action == "off"]
    first = min(on) if on else None
    if first is None:
        return FaultReaction(
            first_fault_s=None,
            last_fault_off_s=None,
            safe_state_at_s=None,
            sensor_fault_at_s=None,
            recovered_at_s=None,
        )
    safe = output_bit(data, cfg.safe_state_bit)
    check = _StandingCheck(data)
    stops, restarts = conveyor_stop_instants(check.timelines)
    # the safe state shows at the interfaces as the lamp, or, while the gateway cannot be
    # written (a reboot), as both conveyors commanded to 0 on the bus
    safe_at = _earliest(
        m.first_at_or_after(m.rising_edges(safe), first), m.first_at_or_after(stops, first)
    )
    sensor = output_bit(data, cfg.sensor_fault_bit)
    last_off = max(off) if off else None
    if last_off is None and safe_at is not None:
        # a fault with no duration that ends by itself (a reboot, a trip): recover after it
        last_off = safe_at
    recovered = (
        _recovered_at(safe, stops, restarts, first_s=first, after_s=last_off)
        if last_off is not None
        else None
    )
    moving, released = standing_owed(data, check, safe, first_s=first, safe_at_s=safe_at)
    return FaultReaction(
        first_fault_s=first,
        last_fault_off_s=last_off,
        safe_state_at_s=safe_at,
        sensor_fault_at_s=m.first_at_or_after(m.rising_edges(sensor), first),
        recovered_at_s=recovered,
        moving_in_safe_state_at_s=moving,
        released_before_cause_ended_at_s=released,
        safe_state_before_fault_at_s=_rises_before(safe, first),
        sensor_fault_before_fault_at_s=_rises_before(sensor, first),
    )


def _rises_before(output: list[tuple[float, bool]], first_s: float) -> tuple[float, ...]:
    """An output's rises in the run proper (plant time 0 on: a controller may start up
    in its safe state) before the first fault."""
    return tuple(t for t in m.rising_edges(output) if 0.0 <= t < first_s)


def standing_owed(
    data: RunData,
    check: _StandingCheck,
    safe: list[tuple[float, bool]],
    *,
    first_s: float,
    safe_at_s: float | None,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Instants a conveyor was left moving, or commanded to move, on the bus when the
    safe state owed the line standing, as two tuples: while the lamp showed it, and
    before its cause was gone. The safe state a controller owes is the line stopped, not
    a lamp, and held for as long as its cause lasts.

    A conveyor stands when it is commanded to (target velocity 0, or a controlword that
    takes it out of OPERATION ENABLED or halts it). It is owed standing:

    - each time the lamp rises (at or after ``first_s``) until it falls (or the run
      ends), from two poll periods after the rise (the stop and the lamp go out in one
      poll, in either order) to two before the fall (the recovery's restart and the
      lamp's clearing, likewise);
    - from two poll periods after the safe state's first sign (``safe_at_s``) to the
      last fault's end as the schedule tells it (``safe_owed_until_s``: a fault that
      stays, to the run's end);
    - while a conveyor reports FAULT on the bus (its statusword) after the first fault,
      from two poll periods after it does (a trip lasts until the controller resets it).

    Where a fault kept the controller's frames to the conveyors off the bus when such a
    span began (a bus-off, frames to them dropped or delayed), it starts that long after
    the fault's end instead; a span too short is not judged. The command in force at the
    span's start counts, and every change during it."""
    grace_s = check.grace_s
    end_s = data.plan.scenario.duration_s
    lamp_spans = [
        (on.start_s + grace_s, on.end_s - grace_s)
        for on in m.on_intervals(safe, end_s=end_s)
        if on.start_s >= first_s
    ]
    cause_spans = []
    if safe_at_s is not None:
        owed = [f.safe_owed_until_s(end_s) for f in data.plan.scenario.faults]
        if owed:
            cause_spans.append((safe_at_s + grace_s, max(owed)))
        for node in check.nodes:
            words = [(data.t(t), bool(w & SW_FAULT)) for t, w in data.decoder.statuswords(node)]
            cause_spans += [
                (on.start_s + grace_s, on.end_s)
                for on in m.on_intervals(words, end_s=end_s)
                if on.start_s >= first_s
            ]
    return check.moving(lamp_spans), check.moving(cause_spans)


class _StandingCheck:
    """Whether the conveyors were commanded to stand over spans of a run (see
    :func:`standing_owed`)."""

    def __init__(self, data: RunData) -> None:
        cfg = data.config.can
        self.grace_s = 2.0 * data.config.gateway.poll_period_s
        self.nodes = (cfg.c1_node_id, cfg.c2_node_id)
        # the frames that carry a conveyor's controlword and target (both PDO layouts)
        cob_ids = frozenset(base + node for node in self.nodes for base in (RPDO1, RPDO2, SDO_RX))
        end_s = data.plan.scenario.duration_s
        self.held: list[tuple[float, float]] = []
        for fault in data.plan.scenario.faults:
            after_s = fault.holds_frames_s(cob_ids)
            if after_s is not None:
                fault_end_s = fault.end_s
                self.held.append(
                    (fault.at_s, end_s if fault_end_s is None else fault_end_s + after_s)
                )
        self.timelines = [_standing_timeline(data, node) for node in self.nodes]

    def moving(self, spans: list[tuple[float, float]]) -> tuple[float, ...]:
        moving: set[float] = set()
        for span_start_s, end_s in spans:
            start_s = span_start_s
            for on_s, off_s in self.held:
                if on_s <= start_s and off_s >= start_s - self.grace_s:
                    start_s = max(start_s, off_s + self.grace_s)
            if start_s >= end_s:
                continue
            for timeline in self.timelines:
                standing_then = [standing for t, standing in timeline if t <= start_s]
                if not standing_then or not standing_then[-1]:
                    moving.add(start_s)
                moving.update(t for t, standing in timeline if start_s < t < end_s and not standing)
        return tuple(sorted(moving))


def _standing_timeline(data: RunData, node_id: int) -> list[tuple[float, bool]]:
    """(plant time, commanded to stand) at each target velocity or controlword sent to
    a conveyor; before its first controlword the drive counts as enabled."""
    targets = [(data.t(t), 0, v) for t, v in data.decoder.target_velocities(node_id)]
    words = [(data.t(c.clock_s), 1, c.word) for c in data.decoder.controlwords(node_id, drum=False)]
    events = sorted(targets + words)
    target: int | None = None
    word = CW_ENABLE_OPERATION
    out: list[tuple[float, bool]] = []
    for t, kind, value in events:
        if kind == 0:
            target = value
        else:
            word = value
        # the drive runs its profile only in OPERATION ENABLED (the command bits 0-3
        # all set: switch on, enable voltage, no quick stop, enable operation), unhalted
        enabled = word & CW_ENABLE_OPERATION == CW_ENABLE_OPERATION
        standing = target == 0 or not enabled or bool(word & CW_HALT)
        if out and out[-1][0] == t:
            out[-1] = (t, standing)  # one frame carries both (RPDO1): its state after both
        else:
            out.append((t, standing))
    return out


def _earliest(*values: float | None) -> float | None:
    present = [v for v in values if v is not None]
    return min(present) if present else None


def _recovered_at(
    safe: list[tuple[float, bool]],
    stops: list[float],
    restarts: list[float],
    *,
    first_s: float,
    after_s: float,
) -> float | None:
    """When every sign of the safe state the controller showed since the first fault
    (``first_s``) was undone after the fault's end (``after_s``): the lamp fell, and the
    conveyors it stopped on the bus were commanded to move again. None when no sign was
    shown (nothing to recover from) or one of them was never undone."""
    undone: list[float | None] = []
    lamp_on = m.first_at_or_after(m.rising_edges(safe), first_s)
    if lamp_on is not None:
        undone.append(m.first_at_or_after(m.falling_edges(safe), max(after_s, lamp_on)))
    stopped = m.first_at_or_after(stops, first_s)
    if stopped is not None:
        undone.append(m.first_at_or_after(restarts, max(after_s, stopped)))
    if not undone or any(u is None for u in undone):
        return None
    return max(u for u in undone if u is not None)


def timing(data: RunData) -> Timing:
    responses = [
        r.answered_clock_s - r.clock_s
        for r in data.records.modbus
        if r.is_request and r.answered_clock_s is not None
    ]
    health = data.info.health
    return Timing(
        poll_periods_s=tuple(m.cycle_times(poll_instants(data))),
        poll_period_target_s=data.config.gateway.poll_period_s,
        gateway_response_s=tuple(responses),
        plant_lag_p99_s=_float_or_none(health.get("plant_lag_p99_s")),
        plant_lag_max_s=_float_or_none(health.get("plant_lag_max_s")),
        ticker_overruns=_int_or_none(health.get("ticker_overruns")),
        drive_tick_overruns=data.info.drive_tick_overruns,
        time_mode=data.info.time,
    )


def _float_or_none(value: float | int | None) -> float | None:
    return None if value is None else float(value)


def _int_or_none(value: float | int | None) -> int | None:
    return None if value is None else int(value)


def paper_analyses(data: RunData) -> tuple[dict[int, ProfileFacts], dict[float, PlatformFacts]]:
    """The analyses the scenario's expectations ask for (rig.evaluate.analysis)."""
    profiles: dict[int, ProfileFacts] = {}
    platforms: dict[float, PlatformFacts] = {}
    for e in data.plan.scenario.expect:
        if isinstance(e, ProfileError) and e.object not in profiles:
            prof = analysis.profile_errors(data, object_index=e.object)
            profiles[e.object] = ProfileFacts(
                times_s=tuple(prof.times_s),
                errors_m={dc: tuple(v) for dc, v in prof.errors_m.items()},
                lost_travel_m=analysis.lost_travel_m(data, object_index=e.object),
            )
        if isinstance(e, PlatformIdentified) and e.spring_N_m not in platforms:
            try:
                ident = analysis.platform_identification(data, spring_N_m=e.spring_N_m)
                platforms[e.spring_N_m] = PlatformFacts(identification=ident)
            except ControllerError as exc:
                platforms[e.spring_N_m] = PlatformFacts(identification=None, error=str(exc))
    return profiles, platforms


def accuracy_analyses(data: RunData) -> dict[int, analysis.ReadingErrors]:
    """Table IV's reading errors for each object a sensor_accuracy expectation names."""
    out: dict[int, analysis.ReadingErrors] = {}
    for e in data.plan.scenario.expect:
        if isinstance(e, SensorAccuracy) and e.object not in out:
            out[e.object] = analysis.sensor_accuracy(
                data, object_index=e.object, readings=e.readings, from_s=e.from_s
            )
    return out


def run_facts(data: RunData) -> RunFacts:
    t = data.trace["plant_time_s"]
    slips, false = slip_facts(data)
    triggers = trigger_instants(data)
    profiles, platforms = paper_analyses(data)
    return RunFacts(
        scenario=data.plan.name,
        complete=data.complete,
        cut_short_reason="" if data.complete else data.info.cut_short_reason(),
        duration_s=float(t[-1]) if len(t) else 0.0,
        slip_events=slips,
        false_alarms_at_s=false,
        triggers_at_s=tuple(triggers),
        trigger_target_m=data.plan.geometry.trigger_target_m,
        trigger_errors_m=tuple(trigger_errors(data, triggers)),
        presentations_at_s=tuple(presentations(data)),
        cycle_target_s=data.plan.cycle_target_s,
        faults=fault_reaction(data),
        timing=timing(data),
        profiles=profiles,
        platforms=platforms,
        accuracy=accuracy_analyses(data),
        c2_pitches=tuple(_c2_pitches(data)),
    )


def _c2_pitches(data: RunData) -> list[tuple[float, float | None]]:
    """The pitches as the scenario's first ``c2_pitch`` expectation reads them (how long
    after each landing, between which edges); none where it has no such expectation."""
    wanted = next((e for e in data.plan.scenario.expect if isinstance(e, C2Pitch)), None)
    if wanted is None:
        return []
    return c2_pitches(data, settle_s=wanted.settle_s, edge=wanted.between[:-1])
