"""The runtime shell: a fixed-period loop on an injected clock around the pure core.

- :class:`~controller.clock.Clock` is the only way time enters the controller;
  :class:`~controller.clock.MonotonicClock` is production's, tests use a manual one.
- :class:`FixedPeriodLoop` calls a body every ``period_s`` on absolute deadlines
  (k * period from the start, no drift).  A cycle that starts more than one period late
  is an overrun: the missed slots are counted and skipped, never caught up in a burst.
- :class:`ControllerRuntime` does, per poll: read the gateway's input image, take the
  drives' actual values, run :class:`~controller.core.ControllerCore`, send the speeds,
  write the output word, and, if the core scheduled a trigger before the next poll,
  sleep until that instant and send the singulator's set-point.

Start-up: if the drives cannot be enabled the controller does not exit; it runs in the
safe state (cause drive-fault/heartbeat-loss), keeps polling the gateway and retries
the drives every ``DRIVE_RETRY_S``.  Shutdown (SIGTERM/SIGINT set the stop event):
conveyors commanded to 0, outputs written 0, connections closed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from controller.clock import Clock
from controller.config import ControllerConfig
from controller.core import ControllerCore, DriveActuals, PollInputs
from controller.drives import DriveRole
from controller.errors import (
    ControllerError,
    DriveError,
    GatewayError,
    GatewayUnavailableError,
    OutputsRefusedError,
)
from controller.eventlog import EventLog
from controller.singulation import TriggerPlan

DRIVE_RETRY_S = 5.0
"""Seconds between attempts to enable drives that failed to start."""

GATEWAY_ERROR_LOG_S = 1.0
"""Minimum spacing of gateway error records in the event log (s)."""

IMMEDIATE_TRIGGER_S = 0.003
"""A trigger due within this of the poll (the time the poll's other I/O may take) is sent
at its instant before that I/O (s)."""

ACK_POLL_S = 0.0005
"""How often the runtime looks for the drum's set-point acknowledge after a trigger (s)."""


@dataclass
class LoopStats:
    """Counters of the fixed-period loop.

    Attributes:
        cycles: bodies run.
        overruns: poll slots missed (a cycle started > 1 period late).
        consecutive_overruns: cycles in a row that started late.
        max_lateness_s: the latest a cycle started after its deadline (s).
    """

    cycles: int = 0
    overruns: int = 0
    consecutive_overruns: int = 0
    max_lateness_s: float = 0.0


class FixedPeriodLoop:
    """Calls ``body(now_s, next_deadline_s)`` every ``period_s`` on absolute deadlines.

    Raises:
        ControllerError: ``period_s`` <= 0.
    """

    def __init__(self, *, period_s: float, clock: Clock) -> None:
        if period_s <= 0.0:
            raise ControllerError(f"period must be > 0 s, got {period_s}")
        self.period_s = period_s
        self.clock = clock
        self.stats = LoopStats()

    def run(
        self,
        body: Callable[[float, float], None],
        *,
        stop: threading.Event,
        max_cycles: int | None = None,
    ) -> LoopStats:
        """Run until ``stop`` is set (or ``max_cycles`` bodies ran)."""
        deadline = self.clock.now_s()
        stats = self.stats
        while not stop.is_set() and (max_cycles is None or stats.cycles < max_cycles):
            if not self.clock.sleep_until(deadline, stop):
                break
            now = self.clock.now_s()
            lateness = now - deadline
            stats.max_lateness_s = max(stats.max_lateness_s, lateness)
            if lateness > self.period_s:
                missed = int(lateness // self.period_s)
                stats.overruns += missed
                stats.consecutive_overruns += 1
                deadline += missed * self.period_s
            else:
                stats.consecutive_overruns = 0
            next_deadline = deadline + self.period_s
            body(now, next_deadline)
            stats.cycles += 1
            deadline = next_deadline
        return stats


@dataclass(kw_only=True)
class OutputWriteWatch:
    """Counts the polls in a row whose output write failed (pure; the runtime feeds it).

    A refused write (the station answered exception 01, or the word read back differs:
    it will not take our outputs) is definite: ``refused_polls`` of them in a row are
    the cause outputs-refused.  Any other failed write (a timeout, another exception, a
    lost connection) is tolerated like a lost read: more than ``loss_polls`` in a row
    are the same cause.  A write that succeeds clears both counts.  Polls that write
    nothing (no input image) leave them as they are.
    """

    refused_polls: int
    loss_polls: int
    refused: int = 0
    failed: int = 0
    last_error: str = ""

    def ok(self) -> None:
        self.refused = 0
        self.failed = 0

    def note_refused(self, error: str) -> None:
        self.refused += 1
        self.failed += 1
        self.last_error = error

    def note_failed(self, error: str) -> None:
        self.refused = 0
        self.failed += 1
        self.last_error = error

    def cause_details(self) -> tuple[str, ...]:
        """One detail line while the cause is present, none otherwise."""
        if self.refused >= self.refused_polls or self.failed > self.loss_polls:
            return (f"{self.failed} output writes in a row failed: {self.last_error}",)
        return ()


class GatewayPort(Protocol):
    """What the runtime needs from the gateway adapter (controller.modbus_io)."""

    def read_inputs(self, *, now_s: float) -> list[int]:
        """The packed input image."""
        ...

    def write_outputs(self, *, now_s: float, word: int) -> None:
        """Write the output word."""
        ...

    def send_outputs_unconfirmed(self, *, now_s: float, word: int) -> None:
        """Send the output word without waiting for the answer."""
        ...

    def close(self) -> None:
        """Close the connection."""
        ...


class DrivesPort(Protocol):
    """What the runtime needs from the drive adapter (controller.drives)."""

    def start(self) -> None:
        """Configure and enable the drives."""
        ...

    def command_speeds(
        self, *, c1_speed_m_s: float, c2_speed_m_s: float, echo: frozenset[str] = ...
    ) -> None:
        """Send the conveyor target velocities (and run the freshness echo of the drives
        named in ``echo``)."""
        ...

    def trigger(self) -> None:
        """Send one singulator set-point."""
        ...

    def repeat_trigger(self) -> None:
        """Send the last singulator set-point again."""
        ...

    def trigger_acknowledged(self) -> bool:
        """The singulator has acknowledged the last set-point."""
        ...

    def actuals(self, role: DriveRole, *, now_s: float) -> DriveActuals:
        """Latest actual values of one drive."""
        ...

    def reset_faults(self) -> None:
        """Fault reset and re-enable."""
        ...

    def close(self) -> None:
        """Disconnect."""
        ...


class ControllerRuntime:
    """The production controller process minus argument parsing (see module docstring)."""

    def __init__(
        self,
        *,
        config: ControllerConfig,
        clock: Clock,
        gateway: GatewayPort,
        drives: DrivesPort,
        log: EventLog,
    ) -> None:
        self.config = config
        self.clock = clock
        self.gateway = gateway
        self.drives = drives
        self.log = log
        self.core = ControllerCore(config=config)
        self.loop = FixedPeriodLoop(period_s=config.gateway.poll_period_s, clock=clock)
        self.stop = threading.Event()
        self._drives_ok = False
        self._next_drive_attempt_s = float("-inf")
        self._gateway_error_logged_at_s = float("-inf")
        self._gateway_errors_suppressed = 0
        self.output_writes = OutputWriteWatch(
            refused_polls=config.gateway.refused_writes_to_safe_state,
            loss_polls=config.gateway.write_loss_polls_to_safe_state,
        )

    def _start_drives(self, now_s: float) -> None:
        if self._drives_ok or now_s < self._next_drive_attempt_s:
            return
        try:
            self.drives.start()
        except DriveError as exc:
            self._next_drive_attempt_s = now_s + DRIVE_RETRY_S
            self.log.write(
                {
                    "event": "drives_start_failed",
                    "at_s": now_s,
                    "error": str(exc),
                    "retry_in_s": DRIVE_RETRY_S,
                }
            )
            return
        self._drives_ok = True
        self.log.write({"event": "drives_enabled", "at_s": self.clock.now_s()})

    def _actuals(self, now_s: float) -> dict[DriveRole, DriveActuals | None]:
        out: dict[DriveRole, DriveActuals | None] = {}
        for role in DriveRole:
            if not self._drives_ok:
                out[role] = None
                continue
            try:
                out[role] = self.drives.actuals(role, now_s=now_s)
            except DriveError as exc:
                self.log.write(
                    {"event": "drive_error", "at_s": now_s, "drive": role.value, "error": str(exc)}
                )
                out[role] = None
        return out

    def poll(self, now_s: float, next_poll_at_s: float) -> None:
        """One cycle (the loop body)."""
        self._start_drives(now_s)
        image: list[int] | None = None
        gateway_error: str | None = None
        reachable = True
        requested_at_s = now_s
        try:
            image = self.gateway.read_inputs(now_s=now_s)
        except GatewayUnavailableError as exc:
            gateway_error = str(exc)
            reachable = False
        except GatewayError as exc:
            gateway_error = str(exc)
            self._log_gateway_error(now_s=now_s, error=gateway_error)
        answered_at_s = self.clock.now_s()
        # The gateway sampled its image somewhere between the request and the answer:
        # the poll's instant is the middle, and the drives' actual values are carried to
        # it, so edges and belt positions are compared at one instant.
        now_s = 0.5 * (requested_at_s + answered_at_s)
        actuals = self._actuals(now_s)
        commands = self.core.step(
            PollInputs(
                now_s=now_s,
                next_poll_at_s=next_poll_at_s,
                image=image,
                image_uncertainty_s=0.5 * (answered_at_s - requested_at_s),
                gateway_error=gateway_error,
                c1=actuals[DriveRole.C1],
                c2=actuals[DriveRole.C2],
                singulator=actuals[DriveRole.SINGULATOR],
                consecutive_overruns=self.loop.stats.consecutive_overruns,
                outputs_refused=self.output_writes.cause_details(),
            )
        )
        trigger = commands.trigger if self._drives_ok else None
        # Due before the rest of this poll's I/O could be done: wait for the instant and
        # send the set-point first; otherwise after that I/O.
        early = (
            trigger is not None and trigger.fire_at_s <= self.clock.now_s() + IMMEDIATE_TRIGGER_S
        )
        if early and trigger is not None and not self._fire(trigger, now_s=now_s):
            return
        for event in commands.events:
            self.log.write(event)
        if self._drives_ok:
            try:
                if commands.reset_drive_faults:
                    self.drives.reset_faults()
                self.drives.command_speeds(
                    c1_speed_m_s=commands.c1_speed_m_s,
                    c2_speed_m_s=commands.c2_speed_m_s,
                    echo=commands.echo_drives,
                )
            except DriveError as exc:
                self.log.write({"event": "drive_error", "at_s": now_s, "error": str(exc)})
        try:
            if image is not None:
                self.gateway.write_outputs(now_s=now_s, word=commands.output_word)
                self.output_writes.ok()
            elif reachable:
                # The read failed on a gateway that may still listen (late answers):
                # send the outputs (e.g. the safe-state lamp) without waiting for them.
                self.gateway.send_outputs_unconfirmed(now_s=now_s, word=commands.output_word)
        except OutputsRefusedError as exc:
            # the connection stays: refusals count towards outputs-refused (next poll)
            if exc.definite:
                self.output_writes.note_refused(str(exc))
            else:
                self.output_writes.note_failed(str(exc))
            self._log_gateway_error(now_s=now_s, error=str(exc))
        except GatewayUnavailableError as exc:
            if image is not None:
                self.output_writes.note_failed(str(exc))
        except GatewayError as exc:
            if image is not None:
                self.output_writes.note_failed(str(exc))
            self._log_gateway_error(now_s=now_s, error=str(exc))
        if trigger is not None and not early:
            self._fire(trigger, now_s=now_s)

    def _fire(self, trigger: TriggerPlan, *, now_s: float) -> bool:
        """Sleep to the trigger's instant and send it; False when stopped meanwhile."""
        if not self.clock.sleep_until(trigger.fire_at_s, self.stop):
            return False
        self._send_trigger(planned_at_s=trigger.fire_at_s, now_s=now_s)
        return True

    def _log_gateway_error(self, *, now_s: float, error: str) -> None:
        """At most one gateway error record per second (an outage fails every poll);
        the count of those left out goes with the next record."""
        if now_s - self._gateway_error_logged_at_s < GATEWAY_ERROR_LOG_S:
            self._gateway_errors_suppressed += 1
            return
        self.log.write(
            {
                "event": "gateway_error",
                "at_s": now_s,
                "error": error,
                "suppressed_since_last": self._gateway_errors_suppressed,
            }
        )
        self._gateway_error_logged_at_s = now_s
        self._gateway_errors_suppressed = 0

    def _send_trigger(self, *, planned_at_s: float, now_s: float) -> None:
        try:
            self.drives.trigger()
        except DriveError as exc:
            self.log.write({"event": "drive_error", "at_s": now_s, "error": str(exc)})
            return
        sent_at = self.clock.now_s()
        self.core.note_trigger_sent(at_s=sent_at)
        self.log.write(
            {
                "event": "trigger_sent",
                "at_s": sent_at,
                "planned_at_s": planned_at_s,
                "late_s": sent_at - planned_at_s,
            }
        )
        self._await_trigger_ack(sent_at_s=sent_at)

    def _await_trigger_ack(self, *, sent_at_s: float) -> None:
        """Repeat an unacknowledged trigger after ``can.trigger_ack_timeout_s``.

        A CAN frame is not confirmed; the drive's set-point acknowledge (statusword bit
        12, in TPDO1 on change) is.  Without it the frame is taken as lost and sent
        again, up to ``can.trigger_repeats`` times; then the next poll's drum frame
        still carries bit 4 (see :meth:`DriveBus.command_speeds`).
        """
        cfg = self.config.can
        attempt_at_s = sent_at_s
        for repeat in range(1, cfg.trigger_repeats + 1):
            if (
                self._acknowledged_by(attempt_at_s + cfg.trigger_ack_timeout_s)
                or self.stop.is_set()
            ):
                return
            try:
                self.drives.repeat_trigger()
            except DriveError as exc:
                self.log.write(
                    {"event": "drive_error", "at_s": self.clock.now_s(), "error": str(exc)}
                )
                return
            attempt_at_s = self.clock.now_s()
            self.log.write(
                {
                    "event": "trigger_repeated",
                    "at_s": attempt_at_s,
                    "repeat": repeat,
                    "after_s": attempt_at_s - sent_at_s,
                }
            )

    def _acknowledged_by(self, deadline_s: float) -> bool:
        """Wait for the drum's set-point acknowledge until ``deadline_s`` (or a stop)."""
        while not self.drives.trigger_acknowledged():
            now = self.clock.now_s()
            if now >= deadline_s:
                return False
            if not self.clock.sleep_until(min(deadline_s, now + ACK_POLL_S), self.stop):
                return False
        return True

    def run(self, *, max_cycles: int | None = None) -> LoopStats:
        """Run the loop until :attr:`stop` is set; then shut down safely."""
        self.log.write(
            {
                "event": "controller_started",
                "at_s": self.clock.now_s(),
                "gateway": f"{self.config.gateway.host}:{self.config.gateway.port}",
                "can": f"{self.config.can.interface}:{self.config.can.channel}",
            }
        )
        try:
            stats = self.loop.run(self.poll, stop=self.stop, max_cycles=max_cycles)
        finally:
            self.shutdown()
        return stats

    def shutdown(self) -> None:
        """Conveyors to 0, outputs to 0, close everything (idempotent, never raises)."""
        now = self.clock.now_s()
        if self._drives_ok:
            try:
                self.drives.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)
            except DriveError as exc:
                self.log.write({"event": "drive_error", "at_s": now, "error": str(exc)})
        try:
            self.gateway.write_outputs(now_s=now, word=0)
        except GatewayError as exc:
            self.log.write({"event": "gateway_error", "at_s": now, "error": str(exc)})
        except ControllerError as exc:
            # the clock itself failed (a served clock lost its time service): the write
            # cannot wait for its answer; the run is ending on that error anyway
            self.log.write({"event": "clock_error", "at_s": now, "error": str(exc)})
        self.gateway.close()
        try:
            self.drives.close()
        except DriveError as exc:
            self.log.write({"event": "drive_error", "at_s": now, "error": str(exc)})
        stats = self.loop.stats
        self.log.write(
            {
                "event": "controller_stopped",
                "at_s": now,
                "cycles": stats.cycles,
                "overruns": stats.overruns,
                "max_lateness_s": stats.max_lateness_s,
                "triggers": self.core.triggers,
            }
        )
