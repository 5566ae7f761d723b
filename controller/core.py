"""The controller's logic for one poll: pure in the sense of the architecture.

:class:`ControllerCore` holds the estimators' state but does no I/O and reads no clock:
each :meth:`ControllerCore.step` gets the instant ``now_s``, the input image (or the
reason there is none) and the drives' actual values, and returns what to command.  The
runtime shell (controller/runtime.py) does the I/O around it.

Per poll:

1. decode the input image (station.py) and feed the safety supervisor (safety.py);
2. slip: LAH1 against C1 and LAH2 against C2, with the configured estimator (the
   paper's (5)+(6) or our drift detector); the slip alarm (do0) is held for
   ``slip.alarm_hold_s`` after the last slipping sample, after which the drift
   detector takes the object's new place on the belt as its reference;
3. singulation: the front of the downstream-most object on LAH1 is tracked as belt
   position + offset; C1 follows law (14) towards E_D within [v_min, v_max]; the
   trigger is predicted and scheduled between polls (or, in ``next-poll`` mode, fired
   at the first poll whose reading is at E_D);
4. LAV: spacing d_s to the next object when its front reaches the LAV (checked against
   the envelope (15)), and the object's profile placed by object-based calibration
   (DC-C) logged when it has passed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from controller.config import (
    ControllerConfig,
    LineArrayConfig,
    SlipEstimator,
    SpeedLaw,
    SurfaceReference,
    TriggerMode,
)
from controller.drive_health import DataAgeJudge, DataAgeReading, TrackingJudge, echo_wanted
from controller.edges import EdgePair, StuckBeamFilter
from controller.errors import ScalingError
from controller.plausibility import (
    EdgeMonitor,
    LavPass,
    LavSample,
    RecurrenceCounter,
    StaleImageMonitor,
    beside_a_plausible_edge,
    lah_offset_interval,
    lav_pass_at_height,
)
from controller.profile import LavColumn, lav_column, object_length_m, reconstruct_profile
from controller.safety import Mode, SafeCause, SafetySupervisor
from controller.scaling import ChannelStatus
from controller.singulation import (
    STANDARD_GRAVITY_M_S2,
    TriggerPlan,
    arrival_cap_m_s,
    baseline_trigger_due,
    belt_travel_m,
    blind_speed_m_s,
    desired_speed_m_s,
    lag_aware_speed_m_s,
    plan_trigger,
    predict_crossing_at_s,
    spacing_envelope,
    time_to_travel_s,
)
from controller.station import StationReading, decode_image, output_word
from controller.surface import SurfaceTracker
from controller.tracking import ObjectQueue, TrackedObject
from controller.velocity import DriftSlipDetector, PaperSlipDetector, SlipEstimate


@dataclass(frozen=True, kw_only=True)
class DriveActuals:
    """What the runtime knows about one drive at the poll instant.

    Attributes:
        velocity_m_s: velocity actual (0x606C, mm/s on the wire).
        position_m: position actual (0x6064, um on the wire).
        fault: a fault description (statusword FAULT or EMCY), ``None`` when healthy.
        heartbeat_ok: the drive's heartbeat was seen within the timeout.
        age: what the adapter measured of the data's age (controller/drive_health.py).
        position_received_m: the position actual as received, not carried (m).
        position_received_at_s: its arrival (s); ``None``: no position TPDO yet.
    """

    velocity_m_s: float
    position_m: float
    fault: str | None = None
    heartbeat_ok: bool = True
    age: DataAgeReading = field(default_factory=DataAgeReading)
    position_received_m: float = 0.0
    position_received_at_s: float | None = None


@dataclass(frozen=True, kw_only=True)
class PollInputs:
    """Inputs of one poll.

    Attributes:
        now_s: the poll instant on the runtime's monotonic clock (s): when the image
            was sampled, to within ``image_uncertainty_s``; the drive actuals are given
            at this instant.
        next_poll_at_s: the next poll's deadline (s): triggers before it are scheduled.
        image: the packed input image, ``None`` if the read failed.
        image_uncertainty_s: half the read's round trip (s): the image was sampled
            within this of ``now_s``.
        gateway_error: why there is no image.
        c1, c2, singulator: drive actual values (``None``: not available).
        consecutive_overruns: poll deadlines missed in a row.
        outputs_refused: while the output word cannot be written (the runtime's count
            of failed writes, already debounced), why: the cause outputs-refused.
    """

    now_s: float
    next_poll_at_s: float
    image: Sequence[int] | None
    image_uncertainty_s: float = 0.0
    gateway_error: str | None = None
    c1: DriveActuals | None = None
    c2: DriveActuals | None = None
    singulator: DriveActuals | None = None
    consecutive_overruns: int = 0
    outputs_refused: Sequence[str] = ()


@dataclass(frozen=True, kw_only=True)
class Commands:
    """What the runtime must do after this poll.

    Attributes:
        c1_speed_m_s, c2_speed_m_s: target velocities (0 in the safe state).
        output_word: value for the output register (0x0800).
        trigger: when to send the singulator's next set-point, if due before next poll.
        safe_state: the line is in the safe state.
        reset_drive_faults: send a fault reset (bit 7) and re-enable: on recovery, and
            every ``safety.recovery_healthy_polls`` polls while a drive fault is the
            only cause (it cannot clear without one).
        events: records for the event log.
        echo_drives: drives (``c1``, ``c2``, ``singulator``) whose data must be shown
            fresh by an echo (disable and re-enable operation; safe state, standing).
    """

    c1_speed_m_s: float
    c2_speed_m_s: float
    output_word: int
    trigger: TriggerPlan | None
    safe_state: bool
    reset_drive_faults: bool
    events: tuple[dict[str, Any], ...]
    echo_drives: frozenset[str] = frozenset()


def _make_detector(
    config: ControllerConfig, *, array: LineArrayConfig, settle_s: float = 0.0
) -> PaperSlipDetector | DriftSlipDetector:
    slip = config.slip
    if slip.estimator is SlipEstimator.PAPER:
        return PaperSlipDetector(
            period_s=config.gateway.poll_period_s, threshold_m_s=slip.v_m_m_s, jump_m=slip.jump_m
        )
    return DriftSlipDetector(
        threshold_m=slip.drift_threshold_m,
        reference_samples=slip.reference_samples,
        quantization_m=array.pitch_m,
        quantization_per_speed_s=array.latency_spread_s,
        smoothing_samples=slip.smoothing_samples,
        jump_m=slip.jump_m,
        settle_samples=max(1, math.ceil(settle_s / config.gateway.poll_period_s - 1e-9)),
        threshold_per_speed_s=slip.drift_per_speed_s,
    )


CYCLE_BAND = 0.10
"""A cycle within this fraction of t_c is held; ``cycle_lost`` is logged for one that
cannot be (the bench's and the scenarios' bound)."""


def sighting_delay_s(config: ControllerConfig) -> float:
    """From an object's front reaching the LAV to law (14) acting on it (s): the LAV's
    latency, a poll (its onset is seen at the first poll after), and a poll more (the
    LAV is read after the speed is chosen)."""
    return config.sensors.lav.latency_s + 2.0 * config.gateway.poll_period_s


def c1_decel_m_s2(config: ControllerConfig) -> float:
    """C1's deceleration: its profile deceleration, within the friction limit."""
    return min(config.can.safe_stop_decel_m_s2, config.singulation.mu * STANDARD_GRAVITY_M_S2)


def _beam_m(beam: int | None, array: LineArrayConfig) -> float | None:
    """Position of a decoded beam on its array's axis (m), None for nothing blocked."""
    return None if beam is None else array.first_beam_m + (beam - 1) * array.pitch_m


@dataclass(kw_only=True)
class _SlipChannel:
    name: str
    detector: PaperSlipDetector | DriftSlipDetector
    alarm_until_s: float | None = None
    # The poll whose sample first exceeded the threshold, waiting for the next poll to
    # confirm it (see ``ControllerCore._slip_step``).
    pending_since_s: float | None = None
    # the drift when the alarm's hold was last renewed, and the surface speed it was
    # read at (the drift detector's channels)
    alarm_drift_m: float = 0.0
    alarm_speed_m_s: float = 0.0

    def update(
        self,
        *,
        now_s: float,
        leading_m: float | None,
        trailing_m: float | None,
        drive: DriveActuals,
        belt_position_m: float,
        same_object: bool,
        timing_uncertainty_s: float,
        leading_unconfirmed: bool = False,
    ) -> SlipEstimate:
        if isinstance(self.detector, PaperSlipDetector):
            return self.detector.update(
                now_s=now_s,
                leading_m=leading_m,
                trailing_m=trailing_m,
                belt_speed_m_s=drive.velocity_m_s,
            )
        return self.detector.update(
            now_s=now_s,
            leading_m=leading_m,
            trailing_m=trailing_m,
            belt_position_m=belt_position_m,
            belt_speed_m_s=drive.velocity_m_s,
            same_object=same_object,
            timing_uncertainty_s=timing_uncertainty_s,
            leading_unconfirmed=leading_unconfirmed,
        )

    def reset(self) -> None:
        if isinstance(self.detector, PaperSlipDetector):
            self.detector.reset()
        else:
            self.detector.rereference()


@dataclass(kw_only=True)
class ControllerCore:
    """One production controller's logic (see the module docstring)."""

    config: ControllerConfig
    safety: SafetySupervisor = field(init=False)
    _slip: dict[str, _SlipChannel] = field(init=False, repr=False)
    _queue: ObjectQueue = field(init=False, repr=False)
    _stuck: dict[str, StuckBeamFilter] = field(init=False, repr=False)
    _surface: SurfaceTracker = field(init=False, repr=False)
    _surface_prev: tuple[float, float] | None = field(default=None, repr=False)
    _cycle_start_s: float | None = field(default=None, repr=False)
    _cycle_lost: bool = field(default=False, repr=False)
    _last_trigger_s: float | None = field(default=None, repr=False)
    _prev_c1: tuple[float, float] | None = field(default=None, repr=False)
    _lav_columns: list[LavColumn | None] = field(default_factory=list, repr=False)
    _lav_speeds: list[float] = field(default_factory=list, repr=False)
    _lav_occupied: bool = field(default=False, repr=False)
    triggers: int = 0
    _fault_reset_countdown: int = field(default=0, repr=False)
    _age: dict[str, DataAgeJudge] = field(init=False, repr=False)
    _tracking: dict[str, TrackingJudge] = field(init=False, repr=False)
    _commanded: dict[str, float] = field(default_factory=dict, repr=False)
    _zero_since_s: float | None = field(default=None, repr=False)
    _stale: StaleImageMonitor = field(init=False, repr=False)
    _edges: dict[str, EdgeMonitor] = field(init=False, repr=False)
    _recurring: RecurrenceCounter = field(init=False, repr=False)
    _lah2_seen_since_s: float | None = field(default=None, repr=False)
    # An LAH1 leading edge at the array's entry with no trailing edge: (edge, belt
    # position) when first seen, and the judged polls in a row it stood still since.
    _entry_edge: tuple[float, float] | None = field(default=None, repr=False)
    _entry_standing_polls: int = field(default=0, repr=False)
    _entry_seen_polls: int = field(default=0, repr=False)
    _entry_detail: str | None = field(default=None, repr=False)
    _lav_pass: list[LavSample] = field(default_factory=list, repr=False)
    _lav_last_empty: LavSample | None = field(default=None, repr=False)
    _lav_ref: tuple[int, LavPass] | None = field(default=None, repr=False)
    _lav_ref_slipped: bool = field(default=False, repr=False)
    _lav_pass_spoilt: bool = field(default=False, repr=False)
    _lav_at_s: float | None = field(default=None, repr=False)
    _now_s: float = field(default=0.0, repr=False)
    _last_triggered: TrackedObject | None = field(default=None, repr=False)
    _eta_s: float | None = field(default=None, repr=False)
    _c2_mark_m: float | None = field(default=None, repr=False)
    _landing_at_s: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        cfg = self.config
        self.safety = SafetySupervisor(
            gateway_loss_polls=cfg.gateway.loss_polls_to_safe_state,
            sensor_fault_polls=cfg.safety.sensor_fault_polls,
            recovery_healthy_polls=cfg.safety.recovery_healthy_polls,
            max_consecutive_overruns=cfg.safety.max_consecutive_overruns,
            auto_recover=cfg.safety.auto_recover,
        )
        self._slip = {
            "lah1": _SlipChannel(name="lah1", detector=_make_detector(cfg, array=cfg.sensors.lah1)),
            "lah2": _SlipChannel(
                name="lah2",
                detector=_make_detector(
                    cfg, array=cfg.sensors.lah2, settle_s=cfg.slip.lah2_settle_s
                ),
            ),
        }
        self._stuck = {
            name: StuckBeamFilter(
                stuck_after_s=cfg.sensors.stuck_beam_s,
                first_beam_m=array.first_beam_m,
                pitch_m=array.pitch_m,
            )
            for name, array in (("lah1", cfg.sensors.lah1), ("lah2", cfg.sensors.lah2))
        }
        self._surface = SurfaceTracker(jump_m=cfg.slip.surface_jump_m)
        self._age = {
            name: DataAgeJudge(limit_s=cfg.can.tpdo_timeout_s)
            for name in ("c1", "c2", "singulator")
        }
        self._tracking = {
            name: TrackingJudge(
                name=name,
                config=cfg.drives,
                accel_m_s2=cfg.can.profile_accel_m_s2,
                decel_m_s2=cfg.can.safe_stop_decel_m_s2,
            )
            for name in ("c1", "c2")
        }
        checks = cfg.sensor_checks
        self._stale = StaleImageMonitor(stale_after_s=checks.stale_after_s)
        self._edges = {
            name: EdgeMonitor(band_m=checks.edge_band_m, polls=checks.implausible_polls)
            for name in ("lah1", "lah2")
        }
        self._recurring = RecurrenceCounter(
            count=checks.fault_recurrences, window_s=checks.fault_window_s
        )
        self._queue = ObjectQueue(
            pitch_m=cfg.sensors.lah1.pitch_m,
            window=cfg.singulation.front_window,
            jump_m=cfg.slip.jump_m,
            match_m=cfg.singulation.match_tolerance_m,
            target_m=cfg.singulation.e_d_m,
        )

    def _last_rides_c1(self) -> bool:
        """The upstream-most known object (whose rear LAH1's trailing edge shows) is
        untriggered."""
        objects = self._queue.objects
        return bool(objects) and not objects[-1].triggered

    def _surface_step(self, *, now: float, reading: StationReading) -> DriveActuals | None:
        """The LAH2-measured surface as if it were a drive (``surface_reference: lah2``;
        called only then)."""
        pair = reading.lah2
        epoch = self._surface.epoch
        position = self._surface.update(
            leading_m=None if pair is None else pair.leading_m,
            trailing_m=None if pair is None else pair.trailing_m,
        )
        if position is None or self._surface.epoch != epoch:
            self._slip["lah1"].reset()  # continuity lost: re-reference the objects
            self._surface_prev = None
            return None if position is None else DriveActuals(velocity_m_s=0.0, position_m=position)
        speed = 0.0
        if self._surface_prev is not None and now > self._surface_prev[0]:
            speed = (position - self._surface_prev[1]) / (now - self._surface_prev[0])
        self._surface_prev = (now, position)
        return DriveActuals(velocity_m_s=speed, position_m=position)

    def _hide_stuck_beams(
        self, *, now: float, reading: StationReading, events: list[dict[str, Any]]
    ) -> StationReading:
        pairs: dict[str, EdgePair | None] = {}
        for name, pair in (("lah1", reading.lah1), ("lah2", reading.lah2)):
            filtered, event = self._stuck[name].apply(
                now_s=now,
                leading_beam=reading.channels[f"{name}_leading"].beam,
                trailing_beam=reading.channels[f"{name}_trailing"].beam,
                pair=pair,
            )
            if event is not None:
                events.append({**event, "sensor": name})
            pairs[name] = filtered
        return replace(reading, lah1=pairs["lah1"], lah2=pairs["lah2"])

    # -- sensor checks (controller/plausibility.py) ----------------------------------

    def _sensor_checks(
        self,
        *,
        now: float,
        inputs: PollInputs,
        reading: StationReading | None,
        sensor_faults: Sequence[str],
    ) -> tuple[dict[SafeCause, list[str]], bool, bool]:
        """The checks beyond the electrical diagnostics: faults recurring in a window,
        an input image that stops changing, implausible edges.  Returns the causes
        present (for the supervisor), whether this poll's edges must be held back
        (the image repeats while motion is expected) and whether the image repeats the
        previous poll's word for word."""
        checks = self.config.sensor_checks
        causes: dict[SafeCause, list[str]] = {}
        self._now_s = now
        if reading is None:
            return causes, False, False
        recurring = self._recurring.update(now_s=now, faulty=bool(sensor_faults))
        if recurring is not None:
            causes[SafeCause.SENSOR_FAULT] = [
                f"{recurring} sensor fault episodes within {checks.fault_window_s:g} s"
            ]
        assert inputs.image is not None
        expected = self._motion_expected(now=now, inputs=inputs, reading=reading)
        verdict = self._stale.update(now_s=now, image=inputs.image, motion_expected=expected)
        if verdict.stale:
            causes[SafeCause.STALE_INPUTS] = [
                f"input image unchanged for {verdict.unchanged_s:.2f} s while the belt moves"
            ]
        hold = verdict.repeated and expected and not verdict.stale
        implausible = [
            f"{name}: {monitor.detail}"
            for name, monitor in self._edge_step(
                inputs=inputs, reading=reading, hold=hold, repeated=verdict.repeated
            ).items()
            if monitor.implausible
        ]
        if not hold:
            standing = self._entry_edge_standing(reading=reading, c1=inputs.c1)
            if standing is not None:
                implausible.append(standing)
        if implausible:
            causes[SafeCause.SENSOR_IMPLAUSIBLE] = implausible
        return causes, hold, verdict.repeated

    def _entry_edge_standing(
        self, *, reading: StationReading, c1: DriveActuals | None
    ) -> str | None:
        """An LAH1 leading edge upstream of the LAV with no trailing edge (see
        ``_entering_unseen``) that stays put while C1 carries the belt on: an object
        entering the array rides the belt, so its leading edge moves with it.  One that
        moved less than half the belt's travel since it was taken (at its second poll)
        and lags it by more than a pitch plus ``sensor_checks.edge_band_m``, for
        ``sensor_checks.implausible_polls`` judged polls in a row, is the leading loop
        reading a value with nothing there (a drift or an offset of an empty array), or
        an object jammed at the entry: either way the line must stop."""
        checks, lah1 = self.config.sensor_checks, self.config.sensors.lah1
        pair = reading.lah1
        empty = pair is None or (pair.leading_m is None and pair.trailing_m is None)
        if self._entry_detail is not None:
            # Reported: it holds until LAH1 reads nothing blocked at all (the jammed
            # object taken away, the loop mended).  The safe state stops the belt, which
            # must not clear it, and an object that came in meanwhile hides the loop.
            if not empty:
                return self._entry_detail
            self._entry_detail = None
        if pair is None or not self._entering_unseen(pair):
            self._forget_entry_edge()
            return None
        if c1 is None or abs(c1.velocity_m_s) < checks.stale_min_speed_m_s:
            return None  # not judged: the belt does not carry an entering object on
        assert pair.leading_m is not None
        if self._entry_edge is None or self._entry_seen_polls < 2:
            # The first sighting may be the input filter on its way from the edge of the
            # object that just left (a step passes through intermediate values): the
            # edge is taken where the second poll reads it.
            self._entry_edge = (pair.leading_m, c1.position_m)
            self._entry_seen_polls += 1
            self._entry_standing_polls = 0
            return None
        edge0_m, belt0_m = self._entry_edge
        belt_travel_m = abs(c1.position_m - belt0_m)
        edge_travel_m = abs(pair.leading_m - edge0_m)
        lag_m = belt_travel_m - edge_travel_m
        # Standing, not merely slow: a bird that walks against the belt as it enters
        # still moves with it by more than half its travel.
        if lag_m > lah1.pitch_m + checks.edge_band_m and edge_travel_m < 0.5 * belt_travel_m:
            self._entry_standing_polls += 1
        else:
            self._entry_standing_polls = 0
        if self._entry_standing_polls < checks.implausible_polls:
            return None
        self._entry_detail = (
            f"lah1: leading edge at {pair.leading_m:.3f} m (no trailing edge) lags the belt "
            f"by {1000 * lag_m:.0f} mm since it appeared"
        )
        return self._entry_detail

    def _motion_expected(self, *, now: float, inputs: PollInputs, reading: StationReading) -> bool:
        """Something in view rides a running belt, so the image must change: an edge of an
        untriggered object on LAH1 over C1, or an edge on LAH2 over C2 that has been in
        view for ``slip.lah2_settle_s``.  Not judged on a surface LAH2 measures."""
        cfg = self.config
        if cfg.slip.surface_reference is not SurfaceReference.DRIVE:
            return False
        floor = cfg.sensor_checks.stale_min_speed_m_s
        lah2 = reading.lah2
        if lah2 is None or not lah2.occupied:
            self._lah2_seen_since_s = None
        elif self._lah2_seen_since_s is None:
            self._lah2_seen_since_s = now
        lah1 = reading.lah1
        c1 = inputs.c1
        if lah1 is not None and c1 is not None and abs(c1.velocity_m_s) >= floor:
            if lah1.leading_m is not None and self._lbb_riding(lah1.leading_m):
                return True
            if lah1.trailing_m is not None and self._last_riding(c1):
                return True
        return (
            lah2 is not None
            and (lah2.leading_m is not None or lah2.trailing_m is not None)
            and self._lah2_seen_since_s is not None
            and now - self._lah2_seen_since_s >= cfg.slip.lah2_settle_s
            and inputs.c2 is not None
            and abs(inputs.c2.velocity_m_s) >= floor
        )

    def _edge_step(
        self, *, inputs: PollInputs, reading: StationReading, hold: bool, repeated: bool
    ) -> dict[str, EdgeMonitor]:
        """The edges of each LAH: their order; on LAH1 each edge of an object riding C1
        against where the LAV put it.  ``hold``: the image says nothing new (not judged);
        ``repeated``: it is the previous poll's (a LAV pass across it is not used)."""
        sensors = self.config.sensors
        c1 = inputs.c1
        front = rear = None
        if c1 is not None and self.config.slip.surface_reference is SurfaceReference.DRIVE:
            self._lav_track(reading=reading, c1=c1, live=not repeated)
            if self._slip["lah1"].alarm_until_s is not None and self._lav_ref is not None:
                # A slip moves the whole object on the belt: both edges leave where the
                # LAV put them.  An edge that leaves while the other stays is the edge's
                # fault (a drift, an offset, a stuck value read as slip): from here on
                # each edge is judged only while the other one is plausible.
                self._lav_ref_slipped = True
            lah1 = reading.lah1
            if self._lav_ref is not None and lah1 is not None and not hold:
                ident, seen = self._lav_ref
                speed = abs(c1.velocity_m_s)
                belt = self._belt_at_measurement_m(c1, sensors.lah1.latency_s)
                # Half the spread of a reading's age each side (as the slip detector's
                # quantization), and the belt's travel in the read's uncertainty.
                spread = speed * (0.5 * sensors.lah1.latency_spread_s + inputs.image_uncertainty_s)
                lav_spread = speed * 0.5 * sensors.lav.latency_spread_s
                lbb = self._queue.lbb_object
                if (
                    lah1.leading_m is not None
                    and lbb is not None
                    and lbb.ident == ident
                    and self._lbb_riding(lah1.leading_m)
                ):
                    front = (
                        lah_offset_interval(
                            edge_m=lah1.leading_m,
                            belt_m=belt,
                            pitch_m=sensors.lah1.pitch_m,
                            leading=True,
                            spread_m=spread,
                        ),
                        seen.front.widened(lav_spread),
                    )
                objects = self._queue.objects
                if (
                    lah1.trailing_m is not None
                    and objects
                    and objects[-1].ident == ident
                    and self._last_riding(c1)
                    and lah1.trailing_m > sensors.lav.x_m + sensors.lah1.pitch_m
                ):
                    rear = (
                        lah_offset_interval(
                            edge_m=lah1.trailing_m,
                            belt_m=belt,
                            pitch_m=sensors.lah1.pitch_m,
                            leading=False,
                            spread_m=spread,
                        ),
                        seen.rear.widened(lav_spread),
                    )
        if self._lav_ref_slipped:
            front, rear = beside_a_plausible_edge(
                front, rear, band_m=self.config.sensor_checks.edge_band_m
            )
        if not hold:
            for name, array, pair_front, pair_rear in (
                ("lah1", sensors.lah1, front, rear),
                ("lah2", sensors.lah2, None, None),
            ):
                # The order is judged on the beams as decoded, before the run-length
                # filter beta, which reads an inverted pair as nothing blocked.
                lead, trail = (reading.channels[f"{name}_{end}"] for end in ("leading", "trailing"))
                ok = lead.status is ChannelStatus.OK and trail.status is ChannelStatus.OK
                self._edges[name].update(
                    leading_m=_beam_m(lead.beam, array) if ok else None,
                    trailing_m=_beam_m(trail.beam, array) if ok else None,
                    empty=ok and lead.beam is None and trail.beam is None,
                    front=pair_front,
                    rear=pair_rear,
                )
        return self._edges

    def _lav_track(self, *, reading: StationReading, c1: DriveActuals, live: bool) -> None:
        """Collect one LAV pass (bounded by empty polls) and, at its end, where it put
        the front and rear at LAH1's height of the object it measured (the upstream-most
        one known).  A pass with a repeated image (``live`` false) or a poll without one
        in it is not used: its columns may not be the belt's positions."""
        lav = self.config.sensors.lav
        now, period = self._now_s, self.config.gateway.poll_period_s
        column = lav_column(
            first_beam=reading.lav_first_beam,
            last_beam=reading.lav_last_beam,
            first_beam_m=lav.first_beam_m,
            pitch_m=lav.pitch_m,
        )
        sample = LavSample(
            belt_m=self._belt_at_measurement_m(c1, lav.latency_s),
            bottom_m=None if column is None else column.bottom_m,
            top_m=None if column is None else column.top_m,
        )
        gap = self._lav_at_s is not None and now - self._lav_at_s > 1.5 * period
        self._lav_at_s = now
        if not live or gap:
            self._lav_pass_spoilt = bool(self._lav_pass) or column is not None
        if column is not None:
            if not self._lav_pass and self._lav_last_empty is not None:
                self._lav_pass.append(self._lav_last_empty)
            self._lav_pass.append(sample)
            return
        self._lav_last_empty = sample
        if not self._lav_pass:
            self._lav_pass_spoilt = False
            return
        self._lav_pass.append(sample)
        if self._lav_pass_spoilt:
            self._lav_pass.clear()
            self._lav_pass_spoilt = False
            self._lav_ref = None
            return
        seen = lav_pass_at_height(
            samples=self._lav_pass,
            height_m=self.config.sensors.lah1.height_m,
            pitch_m=lav.pitch_m,
            lav_x_m=lav.x_m,
        )
        objects = self._queue.objects
        self._lav_ref = None if seen is None or not objects else (objects[-1].ident, seen)
        self._lav_ref_slipped = False
        self._lav_pass.clear()

    def _lbb_riding(self, leading_m: float) -> bool:
        """The object LAH1's leading edge shows rides C1: untriggered and upstream of
        E_D (beyond it, it may be held at the drum while the belt slides under it)."""
        obj = self._queue.lbb_object
        return obj is not None and not obj.triggered and leading_m < self.config.singulation.e_d_m

    def _last_riding(self, c1: DriveActuals) -> bool:
        """The upstream-most known object (its rear on LAH1's trailing edge) rides C1."""
        objects = self._queue.objects
        return (
            bool(objects)
            and not objects[-1].triggered
            and c1.position_m + objects[-1].offset_m < self.config.singulation.e_d_m
        )

    def _entering_unseen(self, pair: EdgePair) -> bool:
        """LAH1 shows a leading edge upstream of the LAV with no trailing edge: an
        object entering the array (its rear upstream of the first beam, which reads as
        nothing blocked), or an empty array whose leading loop has drifted into the
        first beams.  Nothing else in view tells them apart until the edge rides the
        belt or reaches the LAV."""
        return (
            self.config.slip.surface_reference is SurfaceReference.DRIVE
            and pair.trailing_m is None
            and pair.leading_m is not None
            and pair.leading_m < self.config.sensors.lav.x_m
        )

    def _drop_pending_slip(self) -> None:
        for channel in self._slip.values():
            channel.pending_since_s = None

    def _slip_alarm_held(self, now: float) -> bool:
        """The slip alarm as held from earlier polls (no new sample this poll)."""
        return any(
            channel.alarm_until_s is not None and now < channel.alarm_until_s
            for channel in self._slip.values()
        )

    def _lbb_rides_c1(self) -> bool:
        """The object LAH1's leading edge shows is untriggered (it rides C1, unpushed)."""
        obj = self._queue.lbb_object
        return obj is not None and not obj.triggered

    # -- one poll -------------------------------------------------------------------

    def step(self, inputs: PollInputs) -> Commands:
        """Run one poll's logic (no I/O, no clock)."""
        cfg = self.config
        now = inputs.now_s
        events: list[dict[str, Any]] = []
        reading: StationReading | None = None
        gateway_ok = inputs.image is not None
        sensor_faults: list[str] = []
        if inputs.image is not None:
            try:
                reading = decode_image(image=inputs.image, station=cfg.station, sensors=cfg.sensors)
                sensor_faults = list(reading.faults)
            except ScalingError as exc:
                gateway_ok = False
                events.append({"event": "bad_image", "at_s": now, "error": str(exc)})
        if reading is not None:
            reading = self._hide_stuck_beams(now=now, reading=reading, events=events)
        sensor_causes, hold_edges, sensor_repeated = self._sensor_checks(
            now=now, inputs=inputs, reading=reading, sensor_faults=sensor_faults
        )
        drive_faults, heartbeat_losses = self._drive_health(inputs)
        status = self.safety.update(
            now_s=now,
            gateway_ok=gateway_ok,
            sensor_faults=sensor_faults,
            drive_faults=drive_faults,
            heartbeat_losses=heartbeat_losses,
            consecutive_overruns=inputs.consecutive_overruns,
            other_causes={
                **self._drive_checks(inputs),
                **sensor_causes,
                SafeCause.OUTPUTS_REFUSED: inputs.outputs_refused,
            },
        )
        events.extend(status.events)
        if status.recovered:
            self._reset_tracking()
        reset_faults = status.recovered
        if status.mode is Mode.SAFE and status.causes == {SafeCause.DRIVE_FAULT}:
            # Only a drive fault keeps the line down: try a fault reset now and then
            # (it cannot clear by itself), at the recovery pace.
            self._fault_reset_countdown -= 1
            if self._fault_reset_countdown <= 0:
                self._fault_reset_countdown = cfg.safety.recovery_healthy_polls
                reset_faults = True
                events.append({"event": "drive_fault_reset", "at_s": now})
        else:
            self._fault_reset_countdown = cfg.safety.recovery_healthy_polls
        slip_alarm = False
        slip_sampled = False
        trigger: TriggerPlan | None = None
        c1_speed = 0.0
        c2_speed = 0.0
        if status.mode is Mode.RUNNING and reading is not None and inputs.c1 is not None:
            if hold_edges:
                # The image repeats word for word while its edges should move: it says
                # nothing new.  The slip alarm holds, the objects go on with the belt.
                slip_alarm = self._slip_alarm_held(now)
                reading = replace(reading, lah1=None, lah2=None)
            else:
                slip_sampled = True
                slip_alarm = self._slip_step(
                    now=now,
                    reading=reading,
                    inputs=inputs,
                    events=events,
                    repeated=sensor_repeated,
                )
            c1_speed, trigger = self._singulation_step(
                now=now,
                reading=reading,
                c1=inputs.c1,
                next_poll_at_s=inputs.next_poll_at_s,
                events=events,
            )
            c2_speed = self._c2_speed_m_s(now=now, c2=inputs.c2, trigger=trigger)
            self._lav_step(now=now, reading=reading, c1=inputs.c1, events=events)
        elif status.mode is Mode.RUNNING:
            # Running but without a fresh image (inside the loss allowance): hold the
            # nominal line speeds, no new decisions.
            c1_speed = cfg.singulation.c1_speed_m_s
            c2_speed = cfg.singulation.c2_speed_m_s
        if not slip_sampled:
            # No fresh sample this poll (an image that repeats the one a waiting sample
            # came from, none at all, not running): nothing can confirm a waiting one.
            self._drop_pending_slip()
        running_lamp = status.mode is Mode.RUNNING and (
            int(now / cfg.station.running_toggle_s) % 2 == 0
        )
        word = output_word(
            station=cfg.station,
            slip_alarm=slip_alarm,
            sensor_fault=status.sensor_fault
            or bool(sensor_causes.get(SafeCause.SENSOR_FAULT))
            or bool(sensor_causes.get(SafeCause.SENSOR_IMPLAUSIBLE)),
            running=running_lamp,
            safe_state=status.mode is Mode.SAFE,
        )
        if inputs.c1 is not None:
            self._prev_c1 = (now, inputs.c1.velocity_m_s)
        echo = self._echo_drives(inputs, safe=status.mode is Mode.SAFE)
        self._note_commands(now_s=now, c1_speed_m_s=c1_speed, c2_speed_m_s=c2_speed)
        return Commands(
            c1_speed_m_s=c1_speed,
            c2_speed_m_s=c2_speed,
            output_word=word,
            trigger=trigger,
            safe_state=status.mode is Mode.SAFE,
            reset_drive_faults=reset_faults,
            events=tuple(events),
            echo_drives=echo,
        )

    def note_trigger_sent(self, *, at_s: float) -> None:
        """The runtime sent the set-point at ``at_s``: a new cycle starts."""
        self._last_trigger_s = at_s
        self._cycle_start_s = at_s
        self._cycle_lost = False
        self.triggers += 1

    # -- pieces ---------------------------------------------------------------------

    @staticmethod
    def _drive_health(inputs: PollInputs) -> tuple[list[str], list[str]]:
        faults: list[str] = []
        lost: list[str] = []
        for name, drive in (
            ("c1", inputs.c1),
            ("c2", inputs.c2),
            ("singulator", inputs.singulator),
        ):
            if drive is None:
                faults.append(f"{name}: no actual values")
                continue
            if drive.fault is not None:
                faults.append(f"{name}: {drive.fault}")
            if not drive.heartbeat_ok:
                lost.append(f"{name}: heartbeat lost")
        return faults, lost

    def _drive_checks(self, inputs: PollInputs) -> dict[SafeCause, list[str]]:
        """The drives' data age (``drive-data-stale``) and the conveyors' tracking
        (``drive-tracking``), judged by controller/drive_health.py."""
        stale: list[str] = []
        tracking: list[str] = []
        now = inputs.now_s
        for name, drive in (
            ("c1", inputs.c1),
            ("c2", inputs.c2),
            ("singulator", inputs.singulator),
        ):
            judge = self._tracking.get(name)
            if drive is None:
                self._age[name].reset()
                if judge is not None:
                    judge.reset()
                continue
            reasons = self._age[name].update(now_s=now, reading=drive.age)
            stale.extend(f"{name}: {reason}" for reason in reasons)
            if judge is None:
                continue
            if reasons or drive.fault is not None or not self.config.drives.tracking_check:
                judge.reset()  # untrusted or faulted data, or the check is off
                continue
            problem = judge.update(
                now_s=now,
                command_m_s=self._commanded.get(name, 0.0),
                velocity_m_s=drive.velocity_m_s,
                position_m=drive.position_received_m,
                position_at_s=drive.position_received_at_s,
            )
            if problem is not None:
                tracking.append(problem)
        return {SafeCause.DRIVE_DATA_STALE: stale, SafeCause.DRIVE_TRACKING: tracking}

    def _echo_drives(self, inputs: PollInputs, *, safe: bool) -> frozenset[str]:
        """Drives whose suspect data are to be shown fresh by an echo this poll."""
        zero_for = 0.0 if self._zero_since_s is None else inputs.now_s - self._zero_since_s
        out: set[str] = set()
        for name, drive in (
            ("c1", inputs.c1),
            ("c2", inputs.c2),
            ("singulator", inputs.singulator),
        ):
            if drive is not None and echo_wanted(
                judge=self._age[name],
                safe=safe,
                commanded_zero_for_s=zero_for,
                velocity_m_s=drive.velocity_m_s,
                after_stop_s=self.config.drives.echo_after_stop_s,
            ):
                out.add(name)
        return frozenset(out)

    def _note_commands(self, *, now_s: float, c1_speed_m_s: float, c2_speed_m_s: float) -> None:
        """What the drives hold until the next poll (the tracking model's input)."""
        self._commanded = {"c1": c1_speed_m_s, "c2": c2_speed_m_s}
        if c1_speed_m_s != 0.0 or c2_speed_m_s != 0.0:
            self._zero_since_s = None
        elif self._zero_since_s is None:
            self._zero_since_s = now_s

    def _forget_entry_edge(self) -> None:
        self._entry_edge = None
        self._entry_seen_polls = 0
        self._entry_standing_polls = 0

    def _reset_tracking(self) -> None:
        self._forget_entry_edge()
        self._entry_detail = None
        for channel in self._slip.values():
            channel.reset()
            channel.alarm_until_s = None
            channel.pending_since_s = None
        self._queue.clear()
        self._last_triggered = None
        self._eta_s = None
        self._c2_mark_m = None
        self._landing_at_s = None
        self._cycle_start_s = None
        self._lav_columns.clear()
        self._lav_speeds.clear()
        self._lav_occupied = False

    def _slip_step(
        self,
        *,
        now: float,
        reading: StationReading,
        inputs: PollInputs,
        events: list[dict[str, Any]],
        repeated: bool,
    ) -> bool:
        """The slip detectors' poll; ``repeated``: the image is word for word the
        previous poll's (it cannot confirm a pending slip sample)."""
        alarm = False
        sensors = self.config.sensors
        channels: tuple[tuple[str, EdgePair | None, DriveActuals | None, float], ...] = (
            ("lah1", reading.lah1, inputs.c1, sensors.lah1.latency_s),
            ("lah2", reading.lah2, inputs.c2, sensors.lah2.latency_s),
        )
        # the belt reference read from the same image as the edges (see below)
        same_image = self.config.slip.surface_reference is SurfaceReference.LAH2
        if same_image:
            # LAH2 measures the surface itself; both arrays are read in the same poll,
            # so there is no latency between them.
            surface = self._surface_step(now=now, reading=reading)
            channels = (("lah1", reading.lah1, surface, 0.0),)
        for name, pair, drive, latency_s in channels:
            channel = self._slip[name]
            if drive is None or pair is None:
                channel.reset()
                continue
            leading_m, trailing_m = pair.leading_m, pair.trailing_m
            if name == "lah1" and self.config.slip.surface_reference is not SurfaceReference.LAH2:
                # A singulated object (pushed, held at the drum) does not ride C1: its
                # edges are not watched.  The leading edge is the downstream-most
                # object's, the trailing edge the upstream-most's.  (On a surface LAH2
                # measures, such as Example 2's platform, nothing is singulated: an
                # object swinging past E_D and back is still on its surface.)
                if not self._lbb_rides_c1():
                    leading_m = None
                if not self._last_rides_c1():
                    trailing_m = None
            estimate = channel.update(
                now_s=now,
                leading_m=leading_m,
                trailing_m=trailing_m,
                drive=drive,
                belt_position_m=self._belt_at_measurement_m(drive, latency_s),
                same_object=name == "lah1" and len(self._queue.objects) == 1,
                timing_uncertainty_s=inputs.image_uncertainty_s,
                leading_unconfirmed=name == "lah1" and self._entering_unseen(pair),
            )
            if (
                estimate.slipping
                and channel.alarm_until_s is None
                and not same_image
                and (channel.pending_since_s is None or repeated)
            ):
                # A first sample beyond the threshold may come from an image up to a poll
                # old (a gateway that froze since the previous poll answers with the image
                # it had then, which still differs from the previous one): its edges lag
                # the belt by the belt's travel since.  Only the next image tells: a
                # repeat of this one is stale (its edges are held back, and this sample
                # is dropped), a fresh one that still shows slip confirms it.  The cost:
                # a slip alarm is set one poll later than its first sample.  A surface
                # that LAH2 measures is read from the same image as the edges: a stale
                # image holds both back together and shows no drift, so there the first
                # sample is alarmed at once.  (Until December 2026 it waited too, and a
                # confirming sample taken while the platform ran fast, its quantization
                # wide, could fall under the threshold and start the wait again: Example
                # 2's slip at x0 = 145 mm was alarmed 229-249 ms after its onset at 6 of
                # the 20 poll phases.)
                channel.pending_since_s = now
                estimate = replace(estimate, slipping=False)
            elif not estimate.slipping:
                channel.pending_since_s = None
            if estimate.slipping:
                channel.pending_since_s = None
                drift_m = estimate.statistic or 0.0
                if channel.alarm_until_s is None:
                    events.append(
                        {
                            "event": "slip_alarm_set",
                            "at_s": now,
                            "sensor": name,
                            "statistic": estimate.statistic,
                            "object_speed_m_s": estimate.object_speed_m_s,
                            "belt_speed_m_s": drive.velocity_m_s,
                        }
                    )
                    channel.alarm_until_s = now + self.config.slip.alarm_hold_s
                    channel.alarm_drift_m = drift_m
                    channel.alarm_speed_m_s = abs(drive.velocity_m_s)
                elif not isinstance(channel.detector, DriftSlipDetector) or (
                    drift_m >= channel.alarm_drift_m + self._drift_growth_m(channel, drive)
                ):
                    # Still slipping: the hold is renewed. The drift detector's statistic
                    # is a displacement, which stays when a short slip has ended and the
                    # object rides on where it went; only its growth (a threshold more
                    # since the last renewal) says the object still moves against the
                    # belt. (Until December 2026 any drift over the threshold renewed it,
                    # and the alarm stayed lit for as long as the object stayed displaced:
                    # Example 2's x0 = 145 mm kept do0 on to the end of the run.)
                    channel.alarm_until_s = now + self.config.slip.alarm_hold_s
                    channel.alarm_drift_m = drift_m
                    channel.alarm_speed_m_s = abs(drive.velocity_m_s)
            if channel.alarm_until_s is not None:
                if now >= channel.alarm_until_s:
                    events.append({"event": "slip_alarm_cleared", "at_s": now, "sensor": name})
                    channel.alarm_until_s = None
                    channel.reset()
                else:
                    alarm = True
        return alarm

    def _drift_growth_m(self, channel: _SlipChannel, drive: DriveActuals) -> float:
        """How much a drift must exceed the one at the last renewal to renew the hold:
        the threshold, and the speed allowance of each of the two drifts.

        Each drift carries an error in proportion to the surface speed at its poll
        (the latency compensation's error, and the arrays' scans, which are not taken
        at one instant: ``slip.drift_per_speed_s``), the allowance the detector's
        threshold gives one sample.  A difference of two drifts is growth only beyond
        both.  (Until December 2026 the threshold alone was asked: a drift read while
        Example 2's platform ran at 1.5 m/s, against later ones read near its turning
        points, renewed the hold of a slip that had ended up to 0.5 s after its end,
        and one real-time run held the alarm past its judge's limit.)"""
        per_speed_s = self.config.slip.drift_per_speed_s
        speeds_m_s = channel.alarm_speed_m_s + abs(drive.velocity_m_s)
        return self.config.slip.drift_threshold_m + per_speed_s * speeds_m_s

    def _belt_at_measurement_m(self, drive: DriveActuals, latency_s: float) -> float:
        """Belt position when a sensor's reading was taken: ``belt - v * latency`` (m)."""
        return drive.position_m - drive.velocity_m_s * latency_s

    def _singulation_step(
        self,
        *,
        now: float,
        reading: StationReading,
        c1: DriveActuals,
        next_poll_at_s: float,
        events: list[dict[str, Any]],
    ) -> tuple[float, TriggerPlan | None]:
        sing = self.config.singulation
        pair = reading.lah1
        lead = None if pair is None else pair.leading_m
        belt_lah = self._belt_at_measurement_m(c1, self.config.sensors.lah1.latency_s)
        if pair is not None:
            seen = self._queue.update_lah(
                leading_m=lead, occupied=pair.occupied, belt_m=belt_lah, at_s=now
            )
            events.extend(seen)
            for event in seen:
                if event["event"] == "object_seen":
                    self._spacing_record(ident=event["object"], now=now, events=events)
        self._measure_span(pair=pair, c1=c1)
        target = self._queue.target()
        if target is None:
            # nothing in view: the next presentation is planned for the cycle's end (not
            # known once the cycle is lost to an object not yet seen)
            start = self._cycle_start_s
            if sing.c2_pitch:  # the only reader of the ETA (_c2_speed_m_s)
                self._eta_s = None if start is None or self._cycle_lost else start + sing.cycle_s
            empty = pair is not None and not pair.occupied
            return self._blind_speed_m_s(now=now, lah_empty=empty, events=events), None
        # The offset is against the belt at measurement time: the front now is the
        # present belt position plus the offset.
        front = c1.position_m + target.offset_m
        if front < sing.e_d_m:
            target.approached = True
        elif not target.approached:
            # First seen already at or past E_D (e.g. after a recovery): it may have been
            # singulated before; never fire twice, take the next object.
            target.triggered = True
            events.append(
                {"event": "object_past_e_d", "at_s": now, "object": target.ident, "front_m": front}
            )
            return sing.c1_speed_m_s, None
        if self._cycle_start_s is None:
            self._cycle_start_s = now
        self._judge_cycle(now=now, distance_m=sing.e_d_m - front, c1=c1, events=events)
        if sing.c2_pitch:  # the only reader of the ETA; up to 800 integration steps a poll
            self._eta_s = self._arrival_eta_s(now=now, distance_m=sing.e_d_m - front, c1=c1)
        if sing.use_law_14 and sing.law is SpeedLaw.LAG_AWARE:
            speed = lag_aware_speed_m_s(
                distance_to_go_m=sing.e_d_m - front,
                elapsed_s=now - self._cycle_start_s,
                cycle_s=sing.cycle_s,
                belt_speed_m_s=c1.velocity_m_s,
                tau_s=sing.tau_s,
                v_min_m_s=sing.v_min_m_s,
                v_max_m_s=sing.v_max_m_s,
            )
        elif sing.use_law_14:
            speed = desired_speed_m_s(
                distance_to_go_m=sing.e_d_m - front,
                elapsed_s=now - self._cycle_start_s,
                cycle_s=sing.cycle_s,
                v_min_m_s=sing.v_min_m_s,
                v_max_m_s=sing.v_max_m_s,
            )
        else:
            speed = sing.c1_speed_m_s
        if sing.use_law_14 and sing.blind_speed:
            speed = min(
                speed,
                arrival_cap_m_s(
                    distance_m=sing.e_d_m - front,
                    arrival_speed_m_s=self._follower_cap_m_s(target=target),
                    belt_speed_m_s=c1.velocity_m_s,
                    tau_s=sing.tau_s,
                    decel_m_s2=c1_decel_m_s2(self.config),
                    v_min_m_s=sing.v_min_m_s,
                ),
            )
        if (
            self._last_trigger_s is not None
            and now - self._last_trigger_s < sing.min_trigger_interval_s
        ):
            return speed, None
        plan: TriggerPlan | None = None
        if sing.trigger_mode is TriggerMode.NEXT_POLL:
            measured = lead if target is self._queue.lbb_object else front
            if baseline_trigger_due(measured_front_m=measured, target_m=sing.e_d_m):
                plan = TriggerPlan(fire_at_s=now, predicted_crossing_at_s=now)
        else:
            accel = 0.0
            if self._prev_c1 is not None and now > self._prev_c1[0]:
                accel = (c1.velocity_m_s - self._prev_c1[1]) / (now - self._prev_c1[0])
            crossing = predict_crossing_at_s(
                now_s=now,
                front_m=front,
                target_m=sing.e_d_m,
                speed_m_s=c1.velocity_m_s,
                accel_m_s2=accel,
            )
            plan = plan_trigger(
                now_s=now,
                next_poll_at_s=next_poll_at_s,
                crossing_at_s=crossing,
                latency_s=sing.trigger_latency_s,
            )
        if plan is not None:
            target.triggered = True
            target.ridden_offset_m = target.offset_m
            self._last_triggered = target
            events.append(
                {
                    "event": "trigger_planned",
                    "at_s": now,
                    "fire_at_s": plan.fire_at_s,
                    "object": target.ident,
                    "source": target.source,
                    "lah_samples": self._queue.samples(target),
                    "front_m": front,
                    "e_d_m": sing.e_d_m,
                    "mode": sing.trigger_mode.value,
                }
            )
        return speed, plan

    def _arrival_eta_s(self, *, now: float, distance_m: float, c1: DriveActuals) -> float:
        """When the target will reach E_D (s): at the cycle's end while it can; after
        a ``cycle_lost`` as soon as the belt can bring it (law (14) then asks for v_max
        when it is late, v_min when it is early)."""
        sing = self.config.singulation
        assert self._cycle_start_s is not None
        end_s = self._cycle_start_s + sing.cycle_s
        if not self._cycle_lost:
            return max(now, end_s)
        late = now >= end_s or (
            belt_travel_m(
                time_s=end_s - now,
                speed_m_s=c1.velocity_m_s,
                command_m_s=sing.v_max_m_s,
                tau_s=sing.tau_s,
                ramp_m_s2=self.config.can.profile_accel_m_s2,
            )
            < distance_m
        )
        command = sing.v_max_m_s if late else sing.v_min_m_s
        ramp = self.config.can.profile_accel_m_s2 if late else c1_decel_m_s2(self.config)
        return now + time_to_travel_s(
            distance_m=distance_m,
            speed_m_s=c1.velocity_m_s,
            command_m_s=command,
            tau_s=sing.tau_s,
            ramp_m_s2=ramp,
            limit_s=4.0 * sing.cycle_s,
        )

    def _c2_speed_m_s(
        self, *, now: float, c2: DriveActuals | None, trigger: TriggerPlan | None
    ) -> float:
        """C2's command: its nominal speed, or with ``singulation.c2_pitch`` the speed that
        lays the objects on C2 at the pitch ``c2_speed_m_s * cycle_s`` whatever the
        interval between their presentations (the paper's additional degree of freedom:
        C2 waits for a late object, hurries for an early one, docs/controller.md "C2 as
        the additional degree of freedom").  From each trigger, C2 must have travelled
        the pitch when the next one is due (:meth:`_arrival_eta_s`): law (14) for C2,
        through its lag ``c2_tau_s``, within [0, ``c2_v_max_m_s``].  Measured between the
        landings (``transfer_delay_s`` after each set-point), where the pitch is made."""
        sing = self.config.singulation
        if not sing.c2_pitch or c2 is None:
            return sing.c2_speed_m_s
        if trigger is not None:
            # the object lands on C2 this long after the set-point: the pitch is between
            # landings
            self._landing_at_s = trigger.fire_at_s + sing.transfer_delay_s
            self._eta_s = trigger.fire_at_s + sing.cycle_s
        if self._landing_at_s is not None and now >= self._landing_at_s:
            # landed: C2's place then (carried back from now) starts the next pitch
            self._c2_mark_m = c2.position_m - c2.velocity_m_s * (now - self._landing_at_s)
            self._landing_at_s = None
        if self._c2_mark_m is None:
            return sing.c2_speed_m_s
        pitch = sing.c2_speed_m_s * sing.cycle_s
        left = pitch - (c2.position_m - self._c2_mark_m)
        if left <= 0.0:
            return 0.0
        due_s = self._landing_at_s
        if due_s is None and self._eta_s is not None:
            due_s = self._eta_s + sing.transfer_delay_s
        if due_s is None:
            return sing.c2_speed_m_s  # when is not known: on to the pitch, then wait
        if due_s <= now:
            # due and not yet landed: close the pitch within a poll and wait there
            return min(sing.c2_v_max_m_s, left / self.config.gateway.poll_period_s)
        return lag_aware_speed_m_s(
            distance_to_go_m=left,
            elapsed_s=0.0,
            cycle_s=due_s - now,
            belt_speed_m_s=c2.velocity_m_s,
            tau_s=sing.c2_tau_s,
            v_min_m_s=0.0,
            v_max_m_s=sing.c2_v_max_m_s,
        )

    def _judge_cycle(
        self, *, now: float, distance_m: float, c1: DriveActuals, events: list[dict[str, Any]]
    ) -> None:
        """Log ``cycle_lost`` (once per cycle, from the second cycle on) when the target
        can no longer reach E_D within ``CYCLE_BAND`` of t_c: too far for the most the
        belt can cover from its present speed by t_c (1 + band) (``late``), or so close
        that the least it covers by t_c (1 - band) already takes it past (``early``).
        The spacing was outside the envelope this belt speed and geometry can hold."""
        sing = self.config.singulation
        if (
            self._cycle_lost
            or self._cycle_start_s is None
            or self._last_trigger_s is None
            or not (sing.use_law_14 and sing.blind_speed)
        ):
            return
        left_s = sing.cycle_s - (now - self._cycle_start_s)
        band_s = CYCLE_BAND * sing.cycle_s
        # The drive's demand lies between the belt's speed and the last command: each
        # bound takes it where it claims least (the violation only when it is sure).
        last = self._commanded.get("c1", c1.velocity_m_s)
        reach = belt_travel_m(
            time_s=max(0.0, left_s + band_s),
            speed_m_s=c1.velocity_m_s,
            demand_m_s=max(c1.velocity_m_s, last),
            command_m_s=sing.v_max_m_s,
            tau_s=sing.tau_s,
            ramp_m_s2=min(self.config.can.profile_accel_m_s2, sing.mu * STANDARD_GRAVITY_M_S2),
        )
        # arriving early is judged only while the band's first instant is still ahead
        least = (
            belt_travel_m(
                time_s=left_s - band_s,
                speed_m_s=c1.velocity_m_s,
                demand_m_s=min(c1.velocity_m_s, last),
                command_m_s=sing.v_min_m_s,
                tau_s=sing.tau_s,
                ramp_m_s2=c1_decel_m_s2(self.config),
            )
            if left_s > band_s
            else -math.inf
        )
        kind = "late" if reach < distance_m else "early" if least > distance_m else None
        if kind is None:
            return
        self._cycle_lost = True
        events.append(
            {
                "event": "cycle_lost",
                "at_s": now,
                "cycle_started_at_s": self._cycle_start_s,
                "cycle_s": sing.cycle_s,
                "kind": kind,
                "distance_m": distance_m,
                "belt_speed_m_s": c1.velocity_m_s,
                "reason": f"the object cannot reach E_D within {CYCLE_BAND:.0%} of t_c "
                f"({'too far' if kind == 'late' else 'too close'} for the belt's speed)",
            }
        )

    def _follower_cap_m_s(self, *, target: TrackedObject) -> float:
        """The fastest C1 may run when ``target`` reaches E_D: the speed from which the
        next object can still be slowed to arrive no earlier than a cycle later
        (:func:`blind_speed_m_s` at the next cycle's start), over its spacing when it is
        known, else over the LAV's distance to E_D (an object not yet seen may appear
        there at once).  v_max when nothing limits it.  So a target may arrive late (one
        cycle off, the next one held) rather than the next one early."""
        sing = self.config.singulation
        follower = self._queue.behind(target)
        distance, delay = sing.e_d_m - self.config.sensors.lav.x_m, sighting_delay_s(self.config)
        if follower is not None and not follower.triggered:
            distance, delay = max(0.0, target.offset_m - follower.offset_m), 0.0
        cap = blind_speed_m_s(
            elapsed_s=0.0,
            cycle_s=sing.cycle_s,
            sighting_m=distance,
            tau_s=sing.tau_s,
            decel_m_s2=c1_decel_m_s2(self.config),
            v_min_m_s=sing.v_min_m_s,
            v_max_m_s=sing.v_max_m_s,
            sighting_delay_s=delay,
        )
        return sing.v_max_m_s if cap is None else cap

    def _blind_speed_m_s(
        self, *, now: float, lah_empty: bool, events: list[dict[str, Any]]
    ) -> float:
        """C1's command while no next object is known (controller/singulation.py,
        :func:`blind_speed_m_s`): within a cycle, the fastest speed from which an object
        first seen at the LAV can still be slowed to E_D by the cycle's end; the nominal
        speed before the first trigger, once the cycle is lost to an unseen object (logged
        once as ``cycle_lost``), and with law (14) or ``blind_speed`` off."""
        sing = self.config.singulation
        if not (sing.use_law_14 and sing.blind_speed) or self._cycle_start_s is None:
            return sing.c1_speed_m_s
        sighting = self._sighting_m(lah_empty=lah_empty)
        speed = blind_speed_m_s(
            elapsed_s=now - self._cycle_start_s,
            cycle_s=sing.cycle_s,
            sighting_m=sighting,
            tau_s=sing.tau_s,
            decel_m_s2=c1_decel_m_s2(self.config),
            v_min_m_s=sing.v_min_m_s,
            v_max_m_s=sing.v_max_m_s,
            sighting_delay_s=sighting_delay_s(self.config),
        )
        if speed is not None:
            return speed
        # The cycle is lost to an object not yet seen once even one seen now, chased at
        # v_max, would arrive beyond the band (logged once; until then it could still be
        # held within it, and a seen object is judged by :meth:`_judge_cycle`).
        left_s = sing.cycle_s - (now - self._cycle_start_s) - sighting_delay_s(self.config)
        hopeless = sing.v_max_m_s * (left_s + CYCLE_BAND * sing.cycle_s) < sighting
        if hopeless and not self._cycle_lost:
            self._cycle_lost = True
            events.append(
                {
                    "event": "cycle_lost",
                    "at_s": now,
                    "cycle_started_at_s": self._cycle_start_s,
                    "cycle_s": sing.cycle_s,
                    "kind": "unseen",
                    "reason": "no next object seen in time to present it at t_c",
                }
            )
        return sing.c1_speed_m_s

    def _spacing_record(self, *, ident: int, now: float, events: list[dict[str, Any]]) -> None:
        """Log the spacing d_s of a newly seen object to the one ahead of it (front to
        front on the belt) against (15) and the observable envelope.  The one ahead is
        taken where it rode the belt (``ridden_offset_m``): once triggered, the drum
        holds it while the belt slides under it, and its present offset would make the
        spacing short by that slide.  After LAH1 has emptied, the one ahead is the last
        object triggered."""
        new = next((o for o in self._queue.objects if o.ident == ident), None)
        if new is None:
            return
        ahead = self._queue.ahead_of(new)
        if ahead is None:
            ahead = self._last_triggered
        if ahead is None or ahead is new:
            return
        spacing = ahead.belt_offset_m - new.offset_m
        sing = self.config.singulation
        env = spacing_envelope(
            cycle_s=sing.cycle_s,
            tau_s=sing.tau_s,
            mu=sing.mu,
            v_min_m_s=sing.v_min_m_s,
            v_max_m_s=sing.v_max_m_s,
        )
        events.append(
            {
                "event": "spacing",
                "at_s": now,
                "object": new.ident,
                "spacing_m": spacing,
                "ahead": ahead.ident,
                "ahead_length_m": ahead.length_m,
                "ahead_length_source": ahead.length_source,
                "gap_m": None if ahead.length_m is None else spacing - ahead.length_m,
                "d_min_m": env.d_min_m,
                "d_max_m": env.d_max_m,
                "within_envelope": env.admits(spacing),
            }
        )

    def _measure_span(self, *, pair: EdgePair | None, c1: DriveActuals) -> None:
        """LAH1's span as the length of the one object it shows, while that object
        rides C1 wholly inside the array (its rear past the LAV, its front short of
        E_D): both edges are then its own."""
        objects = self._queue.objects
        if (
            pair is None
            or pair.leading_m is None
            or pair.trailing_m is None
            or len(objects) != 1
            or objects[0] is not self._queue.lbb_object
            or objects[0].triggered
            or pair.trailing_m <= self.config.sensors.lav.x_m
            or c1.position_m + objects[0].offset_m >= self.config.singulation.e_d_m
        ):
            return
        objects[0].add_span(pair.leading_m - pair.trailing_m + self.config.sensors.lah1.pitch_m)

    def _sighting_m(self, *, lah_empty: bool) -> float:
        """How far upstream of E_D an object not yet known is first seen (m): at the LAV,
        or, while LAH1 sees nothing at all (``singulation.lah_sighting``), at LAH1's
        first beam, where its leading edge shows an object entering the window."""
        sensors, sing = self.config.sensors, self.config.singulation
        lav_m = sing.e_d_m - sensors.lav.x_m
        if lah_empty and sing.lah_sighting:
            return max(lav_m, sing.e_d_m - sensors.lah1.first_beam_m)
        return lav_m

    def _lav_step(
        self,
        *,
        now: float,
        reading: StationReading,
        c1: DriveActuals,
        events: list[dict[str, Any]],
    ) -> None:
        lav = self.config.sensors.lav
        column = lav_column(
            first_beam=reading.lav_first_beam,
            last_beam=reading.lav_last_beam,
            first_beam_m=lav.first_beam_m,
            pitch_m=lav.pitch_m,
        )
        if column is not None and not self._lav_occupied:
            self._lav_occupied = True
            # The front crossed the LAV on average half a poll before the reading.
            new_front = lav.x_m + 0.5 * self.config.gateway.poll_period_s * c1.velocity_m_s
            belt_lav = self._belt_at_measurement_m(c1, lav.latency_s)
            seen = self._queue.lav_onset(front_m=new_front, belt_m=belt_lav, at_s=now)
            if seen is not None:
                events.append(seen)
            if seen is not None:
                self._spacing_record(ident=seen["object"], now=now, events=events)
        if self._lav_occupied:
            self._lav_columns.append(column)
            estimate_speed = c1.velocity_m_s
            detector = self._slip["lah1"].detector
            if isinstance(detector, DriftSlipDetector) and self._lbb_rides_c1():
                speed = detector.last_speed_m_s
                if speed is not None:
                    estimate_speed = speed
            self._lav_speeds.append(estimate_speed)
        if column is None and self._lav_occupied:
            self._lav_occupied = False
            profile = reconstruct_profile(
                columns=self._lav_columns,
                speeds_m_s=self._lav_speeds,
                period_s=self.config.gateway.poll_period_s,
            )
            length = object_length_m(profile)
            passed = self._queue.objects[-1] if self._queue.objects else None
            if passed is not None and profile:
                passed.set_profile_length(length)
            events.append(
                {
                    "event": "profile",
                    "at_s": now,
                    "object": None if passed is None else passed.ident,
                    "columns": len(profile),
                    "length_m": length,
                    "height_m": max((p.top_m for p in profile), default=0.0),
                }
            )
            self._lav_columns.clear()
            self._lav_speeds.clear()
