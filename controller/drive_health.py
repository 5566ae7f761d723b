"""Judging the drives' actual values: their age, and whether a conveyor follows its command.

Pure (no I/O, no clock reads: ``now_s`` is given).  Two judges, one per drive each:

- :class:`DataAgeJudge`: the drive's data are too old (``drive-data-stale``) when the
  last TPDO arrived longer ago than the limit, or when the last *echo* (a controlword
  change the controller made and the statusword in the drive's TPDO1 answering it)
  took longer than the limit, or has been waiting longer.  Once judged stale, the data
  stay suspect until an echo sent after that judgement comes back within the limit:
  arrival gaps cannot prove freshness (a delayed bus delivers old frames at a regular
  pace), an echo through the drive's own TPDO1 can.  The echo disables and re-enables
  operation (CiA 402 transitions 5 and 4), so it is only asked for in the safe state
  with the conveyors commanded to 0 for a while and seen standing.
- :class:`TrackingJudge` (conveyors): the velocity actual must stay within a band of
  the velocities the command implies: between the drive's demand (the command through
  its ramp, 0x6083 up and 0x6084 down) and that demand through the largest first-order
  lag the belt may add (``tracking_lag_s``), allowing any value either took within the
  last ``tracking_window_s`` (the data's age, the poll's phase); and it must
  agree with the rate of the position actual over ``tracking_window_s``.  Out of band for
  ``tracking_fault_s`` in a row is ``drive-tracking``.  From a (re)start the judge waits
  until the conveyor first runs at a command other than 0 (within the band), at most
  ``tracking_start_s``: a belt starting from
  rest may be held a moment (and the rig holds its plant still while it settles).

And :class:`FrameArrivals`, which dates a frame by the bus's own stamp rather than by
the moment the controller's listener got to it.

Figures and limits: docs/controller.md ("Drive data: age and tracking").
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from controller.config import DrivesConfig

# The echo is asked for only once the conveyor reads standing: within this of 0 (m/s).
STANDING_M_S = 0.02


@dataclass(kw_only=True)
class FrameArrivals:
    """When a CAN frame arrived, on the controller's clock, from the bus's stamp.

    A frame's listener runs in python-can's notifier thread, which a busy host can hold
    back by tens of milliseconds (seen on a 2-core host with a busy process and other
    work beside the run: 4 ms median, 21-36 ms at the 90th percentile, 86 ms at worst,
    in two runs); a position actual dated by that moment is
    carried too little (0.5 m/s x 20 ms = 10 mm), which reads as slip. The bus interface
    stamps each frame as it takes it (SocketCAN in the kernel, socketcand at its server,
    the rig's hub at its send) on a clock of its own (wall time for SocketCAN), so the
    stamp's offset to the controller's clock is learnt: the least ``receipt - stamp``
    over the last ``window_s`` is that offset plus the bus's own least latency, and a
    frame arrived at its stamp plus that. The arrival is kept within
    ``[receipt - max_lateness_s, receipt]``: a stamp clock that stepped, or a frame
    without a stamp, falls back to its receipt.

    Attributes:
        window_s: the span of receipts the least offset is taken over (s): long enough
            to hold frames that came at once, short enough to follow a stamp clock's drift.
        max_lateness_s: the most a frame's receipt is believed to lag its arrival (s).
    """

    window_s: float = 2.0
    max_lateness_s: float = 0.2
    _offsets: deque[tuple[float, float]] = field(default_factory=deque, repr=False)

    def arrival_s(self, *, stamp_s: float | None, receipt_s: float) -> float:
        """The frame's arrival on the controller's clock (s) from its bus stamp
        ``stamp_s`` and the instant its listener ran, ``receipt_s``."""
        if stamp_s is None or not math.isfinite(stamp_s) or stamp_s <= 0.0:
            return receipt_s
        offset = receipt_s - stamp_s
        # A sliding-window minimum: the deque's offsets increase from front to back.
        while self._offsets and self._offsets[-1][1] >= offset:
            self._offsets.pop()
        self._offsets.append((receipt_s, offset))
        while self._offsets[0][0] < receipt_s - self.window_s:
            self._offsets.popleft()
        arrival = stamp_s + self._offsets[0][1]
        return min(receipt_s, max(arrival, receipt_s - self.max_lateness_s))


@dataclass(frozen=True, kw_only=True)
class DataAgeReading:
    """What the drive adapter measured of one drive's data age at the poll instant.

    Attributes:
        tpdo_age_s: time since the oldest of the drive's TPDOs last arrived (TPDO1, and
            the position TPDO of a conveyor); ``None`` before the first.
        echo_round_trip_s: the last completed echo's round trip (the longer of its two
            halves), ``None`` before the first.
        echo_done_at_s: when that echo completed (its answer's arrival).
        echo_pending_s: how long the echo under way has waited, ``None`` when none is.
    """

    tpdo_age_s: float | None = None
    echo_round_trip_s: float | None = None
    echo_done_at_s: float | None = None
    echo_pending_s: float | None = None


@dataclass(kw_only=True)
class DataAgeJudge:
    """One drive's data age (see the module docstring).

    Attributes:
        limit_s: the oldest data acted on (``can.tpdo_timeout_s``).
    """

    limit_s: float
    suspect: bool = False
    _last_stale_at_s: float | None = field(default=None, repr=False)

    def update(self, *, now_s: float, reading: DataAgeReading) -> list[str]:
        """This poll's reasons the data are stale (empty: fresh)."""
        reasons: list[str] = []
        limit = self.limit_s
        if reading.tpdo_age_s is not None and reading.tpdo_age_s > limit:
            reasons.append(f"last TPDO {reading.tpdo_age_s:.3f} s ago")
        if reading.echo_pending_s is not None and reading.echo_pending_s > limit:
            reasons.append(f"echo unanswered for {reading.echo_pending_s:.3f} s")
        if reading.echo_round_trip_s is not None and reading.echo_round_trip_s > limit:
            reasons.append(f"echo round trip {reading.echo_round_trip_s:.3f} s")
        if reasons:
            self.suspect = True
            self._last_stale_at_s = now_s
            return [f"{r} (limit {limit:.3f} s)" for r in reasons]
        if self.suspect:
            done = reading.echo_done_at_s
            last = self._last_stale_at_s
            if done is not None and (last is None or done > last):
                self.suspect = False  # an echo after the last stale poll came back in time
            else:
                return ["data not shown fresh since they were stale (waiting for an echo)"]
        return []

    def reset(self) -> None:
        """Forget (the drive is not available: its absence is judged elsewhere)."""
        self.suspect = False
        self._last_stale_at_s = None


def echo_wanted(
    *,
    judge: DataAgeJudge,
    safe: bool,
    commanded_zero_for_s: float,
    velocity_m_s: float,
    after_stop_s: float,
) -> bool:
    """Ask the adapter for an echo: the data are suspect, the line is in its safe state,
    the conveyors have been commanded to 0 for ``after_stop_s`` and this drive reads
    standing (the drum: ``velocity_m_s`` 0)."""
    return (
        judge.suspect
        and safe
        and commanded_zero_for_s >= after_stop_s
        and abs(velocity_m_s) <= STANDING_M_S
    )


@dataclass(kw_only=True)
class _Ramp:
    """The drive's velocity demand: the command through its profile's ramp."""

    accel_m_s2: float
    decel_m_s2: float
    demand_m_s: float = 0.0

    def step(self, *, command_m_s: float, dt_s: float) -> float:
        up = abs(command_m_s) > abs(self.demand_m_s) and command_m_s * self.demand_m_s >= 0.0
        limit = (self.accel_m_s2 if up else self.decel_m_s2) * dt_s
        delta = command_m_s - self.demand_m_s
        self.demand_m_s += max(-limit, min(limit, delta))
        return self.demand_m_s


@dataclass(kw_only=True)
class TrackingJudge:
    """One conveyor: does its velocity actual follow its command (module docstring)?

    Attributes:
        name: the drive's name in the details (``c1``, ``c2``).
        config: the ``drives`` section.
        accel_m_s2, decel_m_s2: the drive's profile acceleration and deceleration
            (0x6083, 0x6084 as the controller writes them).
    """

    name: str
    config: DrivesConfig
    accel_m_s2: float
    decel_m_s2: float
    _ramp: _Ramp | None = field(default=None, repr=False)
    _expected_m_s: float = field(default=0.0, repr=False)
    _last_at_s: float | None = field(default=None, repr=False)
    _model: deque[tuple[float, float, float]] = field(default_factory=deque, repr=False)
    _samples: deque[tuple[float, float, float, float]] = field(default_factory=deque, repr=False)
    _out_since_s: float | None = field(default=None, repr=False)
    _started_at_s: float | None = field(default=None, repr=False)
    _armed: bool = field(default=False, repr=False)

    def reset(self) -> None:
        """Start again from the next sample (drive unavailable, or data not trusted)."""
        self._started_at_s = None
        self._armed = False
        self._ramp = None
        self._last_at_s = None
        self._model.clear()
        self._samples.clear()
        self._out_since_s = None

    def expected_m_s(self) -> float:
        """The velocity the commands imply now through the largest lag (m/s)."""
        return self._expected_m_s

    def update(
        self,
        *,
        now_s: float,
        command_m_s: float,
        velocity_m_s: float,
        position_m: float,
        position_at_s: float | None,
    ) -> str | None:
        """Feed one poll; returns the fault's details once out of band for ``fault_s``.

        ``command_m_s`` is the target velocity the drive holds over the interval ending
        now (the last poll's command); ``position_m`` the position actual as received
        (not carried), ``position_at_s`` its arrival.
        """
        cfg = self.config
        if self._ramp is None or self._last_at_s is None or now_s <= self._last_at_s:
            # Start from what the drive reads: its demand and the belt as they are.
            self._ramp = _Ramp(
                accel_m_s2=self.accel_m_s2, decel_m_s2=self.decel_m_s2, demand_m_s=velocity_m_s
            )
            self._expected_m_s = velocity_m_s
            demand = velocity_m_s
        else:
            dt = now_s - self._last_at_s
            demand = self._ramp.step(command_m_s=command_m_s, dt_s=dt)
            lag = cfg.tracking_lag_s
            decay = math.exp(-dt / lag) if lag > 0.0 else 0.0
            self._expected_m_s = demand + (self._expected_m_s - demand) * decay
        self._last_at_s = now_s
        self._model.append(
            (now_s, min(demand, self._expected_m_s), max(demand, self._expected_m_s))
        )
        while self._model and self._model[0][0] < now_s - cfg.tracking_window_s - 1e-9:
            self._model.popleft()
        if position_at_s is not None:
            self._samples.append((now_s, velocity_m_s, position_m, position_at_s))
        if self._started_at_s is None:
            self._started_at_s = now_s
        problem = self._follows_command(velocity_m_s) or self._consistent(now_s)
        if (
            problem is None
            and abs(command_m_s) > self.band_m_s(command_m_s)
            and abs(velocity_m_s - command_m_s) <= self.band_m_s(command_m_s)
        ):
            self._armed = True  # it has run at a command other than standing once
        if problem is None or not (
            self._armed or now_s - self._started_at_s + 1e-9 >= cfg.tracking_start_s
        ):
            self._out_since_s = None
            return None
        if self._out_since_s is None:
            self._out_since_s = now_s
        if now_s - self._out_since_s + 1e-9 >= cfg.tracking_fault_s:
            return f"{self.name}: {problem} for {now_s - self._out_since_s:.3f} s"
        return None

    def band_m_s(self, speed_m_s: float) -> float:
        """The tracking band around ``speed_m_s``: max(band, fraction x |speed|)."""
        cfg = self.config
        return max(cfg.tracking_band_m_s, cfg.tracking_band_fraction * abs(speed_m_s))

    def _follows_command(self, velocity_m_s: float) -> str | None:
        low = min(m[1] for m in self._model)
        high = max(m[2] for m in self._model)
        if low - self.band_m_s(low) <= velocity_m_s <= high + self.band_m_s(high):
            return None
        return (
            f"velocity actual {velocity_m_s:.3f} m/s, command implies "
            f"{low:.3f}..{high:.3f} m/s (band {self.band_m_s(self._expected_m_s):.3f} m/s)"
        )

    def _consistent(self, now_s: float) -> str | None:
        """The velocity actual against the position actual's rate over the window."""
        window = self.config.tracking_window_s
        samples = self._samples
        while len(samples) > 2 and samples[1][3] <= samples[-1][3] - window:
            samples.popleft()
        if len(samples) < 2:
            return None
        first, last = samples[0], samples[-1]
        span = last[3] - first[3]
        if span < window - 1e-9:
            return None
        rate = (last[2] - first[2]) / span
        velocities = [s[1] for s in samples]
        mean_velocity = sum(velocities) / len(velocities)
        # Samples taken at the polls and positions at their arrivals do not cover the
        # same instants: while the speed changes, the mean may differ from the rate by
        # up to half the change.
        slack = 0.5 * (max(velocities) - min(velocities))
        if abs(mean_velocity - rate) <= self.band_m_s(rate) + slack:
            return None
        del now_s
        return f"velocity actual {mean_velocity:.3f} m/s, position moves at {rate:.3f} m/s"
