"""The runtime shell end to end: real pymodbus server, fake drives on the virtual bus,
real monotonic clock; gateway loss -> safe state -> recovery, drive fault, trigger."""

from __future__ import annotations

import contextlib
import json
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import canopen
import pytest

from controller.clock import MonotonicClock
from controller.config import ControllerConfig, with_endpoints
from controller.core import DriveActuals
from controller.drives import DriveBus, DriveRole
from controller.eventlog import EventLog
from controller.modbus_io import GatewayClient
from controller.runtime import ControllerRuntime, FixedPeriodLoop
from tests.controller import helpers
from tests.controller.fakes import FakeDrive, GatewayServer
from tests.controller.helpers import image, lah_beam_of, plant_config

# Real-time waits: generous against 40 ms polls on a noisy 2-core machine.
WAIT_S = 8.0


def wait_for(predicate: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
    return helpers.wait_for(predicate, timeout_s)


class ManualClock:
    """A clock the test moves by hand; sleeping advances it."""

    def __init__(self) -> None:
        self.t = 0.0

    def now_s(self) -> float:
        return self.t

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        self.t = max(self.t, at_s)
        return not stop.is_set()


def test_fixed_period_loop_counts_and_skips_overruns() -> None:
    clock = ManualClock()
    loop = FixedPeriodLoop(period_s=0.04, clock=clock)
    starts: list[float] = []

    def body(now: float, next_deadline: float) -> None:
        starts.append(now)
        if len(starts) == 3:
            clock.t += 0.13  # this cycle's work takes 130 ms: 3 slots missed

    loop.run(body, stop=threading.Event(), max_cycles=6)
    assert starts[:3] == pytest.approx([0.0, 0.04, 0.08])
    # the 4th starts at 0.21 (late), counted as 3 missed slots, then back on the grid
    assert starts[3] == pytest.approx(0.21)
    assert loop.stats.overruns == 2
    assert starts[4:] == pytest.approx([0.24, 0.28])
    assert loop.stats.consecutive_overruns == 0


@dataclass
class Rig:
    server: GatewayServer
    drives: dict[DriveRole, FakeDrive]
    runtime: ControllerRuntime
    log_path: Path
    thread: threading.Thread

    def events(self) -> list[dict[str, Any]]:
        return [json.loads(line) for line in self.log_path.read_text().splitlines() if line]

    def has_event(self, name: str, *, cause: str | None = None, **fields: Any) -> bool:
        """An event of that name with those fields (and, for the safe state, that cause
        among possibly others: on a loaded machine a second cause may join)."""
        return any(
            e["event"] == name
            and all(e.get(k) == v for k, v in fields.items())
            and (cause is None or cause in e.get("causes", []))
            for e in self.events()
        )


def rig_config(
    server: GatewayServer, channel: str, log_path: Path, **over: Any
) -> ControllerConfig:
    plant = plant_config()
    cfg = with_endpoints(
        plant,
        gateway_host="127.0.0.1",
        gateway_port=server.port,
        can_interface="virtual",
        can_channel=channel,
    )
    data = cfg.model_dump(mode="json")
    data["gateway"].update(request_timeout_s=0.1, reconnect_initial_s=0.05, reconnect_max_s=0.2)
    data["safety"].update(recovery_healthy_polls=5)
    data["log"]["path"] = str(log_path)
    for section, values in over.items():
        data[section].update(values)
    return ControllerConfig.model_validate(data)


@pytest.fixture
def make_rig(tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    created: list[tuple[Rig, canopen.Network]] = []

    def make(**over: Any) -> Rig:
        server = GatewayServer()
        server.start()
        server.inputs = image()
        channel = f"rt-{uuid.uuid4().hex}"
        network = canopen.Network()
        network.connect(interface="virtual", channel=channel)
        drives = {
            role: FakeDrive(network=network, role=role, node_id=nid)
            for role, nid in ((DriveRole.C1, 1), (DriveRole.C2, 2), (DriveRole.SINGULATOR, 3))
        }
        log_path = tmp_path / f"events-{len(created)}.jsonl"
        cfg = rig_config(server, channel, log_path, **over)
        clock = MonotonicClock()
        bus = DriveBus(config=cfg.can, singulation=cfg.singulation, clock=clock)
        bus.open()
        runtime = ControllerRuntime(
            config=cfg,
            clock=clock,
            gateway=GatewayClient(gateway=cfg.gateway, station=cfg.station, clock=clock),
            drives=bus,
            log=EventLog(path=log_path),
        )
        thread = threading.Thread(target=runtime.run, name="controller-loop", daemon=True)
        rig = Rig(server=server, drives=drives, runtime=runtime, log_path=log_path, thread=thread)
        created.append((rig, network))
        thread.start()
        return rig

    yield make
    for rig, network in created:
        rig.runtime.stop.set()
        rig.thread.join(10.0)
        rig.runtime.log.close()
        rig.server.stop()
        for drive in rig.drives.values():
            drive.close()
        network.disconnect()


def test_gateway_loss_safe_state_and_recovery(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig()
    c1 = rig.drives[DriveRole.C1]
    assert wait_for(lambda: rig.has_event("drives_enabled"))
    assert wait_for(lambda: c1.target == 300)  # nominal C1 0.30 m/s, no object
    # the running lamp (do2) toggles every 0.5 s
    assert wait_for(lambda: any(w & 0b100 for w in rig.server.writes))
    assert wait_for(lambda: any(not w & 0b100 for w in rig.server.writes))

    rig.server.stop()
    assert wait_for(lambda: rig.has_event("safe_state_entered", cause="gateway-loss"))
    # conveyors commanded to stop: C1's and C2's RPDOs are two frames, taken in one
    # after the other by the fake drives' listener, so each is waited for
    assert wait_for(lambda: c1.target == 0)
    assert wait_for(lambda: rig.drives[DriveRole.C2].target == 0)

    writes_before = len(rig.server.writes)
    rig.server.start()
    assert wait_for(lambda: rig.has_event("safe_state_left"))
    assert wait_for(lambda: c1.target == 300)
    assert wait_for(lambda: len(rig.server.writes) > writes_before)
    # the first writes after the reconnect carry the safe-state lamp (do3), then not
    new = rig.server.writes[writes_before:]
    assert new[0] & 0b1000
    assert wait_for(lambda: not rig.server.writes[-1] & 0b1000)
    # every poll of the outage failed, but the log holds at most one record a second
    # (the outage here lasts well under 2 s)
    errors = [e for e in rig.events() if e["event"] == "gateway_error"]
    assert 1 <= len(errors) <= 2


def test_sensor_fault_sets_do1_and_drive_fault_recovers_by_reset(
    make_rig: Callable[..., Rig],
) -> None:
    rig = make_rig()
    assert wait_for(lambda: rig.drives[DriveRole.C1].target == 300)
    rig.server.inputs = image(lah1_lead_mA=1.0)  # wire break
    assert wait_for(lambda: rig.has_event("safe_state_entered", cause="sensor-fault"))
    assert wait_for(lambda: bool(rig.server.writes[-1] & 0b10))  # do1
    rig.server.inputs = image()
    assert wait_for(lambda: rig.has_event("safe_state_left"))

    rig.drives[DriveRole.C2].fault(0x2310)
    assert wait_for(lambda: rig.has_event("safe_state_entered", cause="drive-fault"))
    assert wait_for(lambda: rig.has_event("drive_fault_reset"))
    assert wait_for(lambda: sum(e["event"] == "safe_state_left" for e in rig.events()) == 2)
    assert wait_for(lambda: rig.drives[DriveRole.C2].target == 460)


def test_closed_loop_trigger_between_polls(make_rig: Callable[..., Rig]) -> None:
    # A tiny plant in the test: the object rides C1 (position from the fake drive) and
    # the server's LAH1 image follows it every 2 ms. Law (14) off: C1 at 0.30 m/s.
    rig = make_rig(singulation={"use_law_14": False, "e_d_m": 0.45})
    c1 = rig.drives[DriveRole.C1]
    front0 = 0.12
    stop = threading.Event()
    crossing: list[float] = []

    def plant() -> None:
        while not stop.wait(0.002):
            with c1.lock:
                belt_m = c1.position_um / 1e6
            front = front0 + belt_m
            if front >= 0.45 and not crossing:
                crossing.append(time.monotonic())
            lead = lah_beam_of(front)
            trail = lah_beam_of(front - 0.2)
            rig.server.inputs = image(lah1=(lead, None if trail is None else trail + 1))

    assert wait_for(lambda: c1.target == 300)
    thread = threading.Thread(target=plant, name="mini-plant", daemon=True)
    thread.start()
    try:
        drum = rig.drives[DriveRole.SINGULATOR]
        assert wait_for(lambda: len(drum.set_points) >= 1)
        # the drum takes the set-point before the runtime writes its trigger_sent record
        # (the frame goes out first, then the log): wait for the record too
        assert wait_for(lambda: rig.has_event("trigger_sent"))
        sent = [e for e in rig.events() if e["event"] == "trigger_sent"]
        assert len(sent) == 1
        # a trigger due at once is sent before its poll's events are written (runtime
        # poll: early trigger first): its trigger_planned may follow a moment later
        assert wait_for(lambda: rig.has_event("trigger_planned"))
        planned = [e for e in rig.events() if e["event"] == "trigger_planned"]
        # planned within the poll interval, not deferred to the next poll (the fire
        # instant may be the poll's own when the crossing is already due then: the
        # timing of this real-time test decides which)
        period_s = plant_config().gateway.poll_period_s
        assert planned[0]["at_s"] <= planned[0]["fire_at_s"] < planned[0]["at_s"] + period_s
        # one trigger, one pitch: the fake drum sends its acknowledge only every 10 ms,
        # so the runtime may repeat the set-point (4 ms timeout), with the same target
        assert set(drum.set_points) == {1571}
        assert drum.position_um == 1571
        # the trigger may come a little before the truth crossing: let the plant reach it
        assert wait_for(lambda: bool(crossing))
    finally:
        stop.set()
        thread.join(2.0)
    # The fake drive integrates in 10 ms steps and the test's plant samples every 2 ms
    # on a loaded machine: only a coarse timing check is meaningful here (the accuracy
    # figures come from bench/trigger.py): within 3 poll periods of the crossing.
    assert crossing
    # the runtime's clock is time.monotonic, the same clock the plant thread stamps with
    assert abs(sent[0]["at_s"] - crossing[0]) < 3 * 0.04


def test_clean_shutdown_zeroes_outputs_and_speeds(make_rig: Callable[..., Rig]) -> None:
    rig = make_rig()
    assert wait_for(lambda: rig.drives[DriveRole.C1].target == 300)
    rig.runtime.stop.set()
    rig.thread.join(10.0)
    assert not rig.thread.is_alive()
    assert rig.server.writes[-1] == 0
    assert wait_for(lambda: rig.drives[DriveRole.C1].target == 0)
    assert rig.has_event("controller_stopped")


class _SlowGateway:
    """A gateway whose read takes ``read_s`` on the manual clock; all words 0."""

    def __init__(self, clock: ManualClock, *, read_s: float, words: int) -> None:
        self.clock, self.read_s, self.words = clock, read_s, words

    def read_inputs(self, *, now_s: float) -> list[int]:
        del now_s
        self.clock.t += self.read_s
        return [0] * self.words

    def write_outputs(self, *, now_s: float, word: int) -> None:
        del now_s, word

    def send_outputs_unconfirmed(self, *, now_s: float, word: int) -> None:
        del now_s, word

    def close(self) -> None:
        pass


class _RecordingDrives:
    """Drives that are always healthy and record the instants they are asked about.

    The drum acknowledges a set-point after ``ack_after`` sends of it (trigger and
    repeats; ``None``: never) and ``ack_delay_s`` on the clock.
    """

    def __init__(
        self,
        clock: ManualClock | None = None,
        *,
        ack_after: int | None = 1,
        ack_delay_s: float = 0.001,
    ) -> None:
        self.clock = clock
        self.ack_after, self.ack_delay_s = ack_after, ack_delay_s
        self.asked_at_s: list[float] = []
        self.sends_at_s: list[float] = []

    def start(self) -> None:
        pass

    def command_speeds(
        self, *, c1_speed_m_s: float, c2_speed_m_s: float, echo: frozenset[str] = frozenset()
    ) -> None:
        del c1_speed_m_s, c2_speed_m_s, echo

    def _now(self) -> float:
        return 0.0 if self.clock is None else self.clock.t

    def trigger(self) -> None:
        self.sends_at_s = [self._now()]

    def repeat_trigger(self) -> None:
        self.sends_at_s.append(self._now())

    def trigger_acknowledged(self) -> bool:
        if self.ack_after is None or len(self.sends_at_s) < self.ack_after:
            return False
        return self._now() >= self.sends_at_s[self.ack_after - 1] + self.ack_delay_s

    def actuals(self, role: DriveRole, *, now_s: float) -> DriveActuals:
        del role
        self.asked_at_s.append(now_s)
        return DriveActuals(velocity_m_s=0.3, position_m=0.3 * now_s)

    def reset_faults(self) -> None:
        pass

    def close(self) -> None:
        pass


@contextlib.contextmanager
def _manual_runtime(
    tmp_path: Path, clock: ManualClock, drives: _RecordingDrives, *, read_s: float
) -> Iterator[ControllerRuntime]:
    """A runtime on the manual clock, a gateway whose reads take ``read_s`` and the log
    at ``tmp_path / "log.jsonl"`` (closed, with the runtime, at the end)."""
    cfg = plant_config()
    log = EventLog(path=tmp_path / "log.jsonl")
    runtime = ControllerRuntime(
        config=cfg,
        clock=clock,
        gateway=_SlowGateway(clock, read_s=read_s, words=cfg.station.input_words()),
        drives=drives,
        log=log,
    )
    try:
        yield runtime
    finally:
        runtime.shutdown()
        log.close()


def test_the_poll_instant_is_the_middle_of_the_read_and_the_drives_are_asked_at_it(
    tmp_path: Path,
) -> None:
    clock = ManualClock()
    clock.t = 100.0
    drives = _RecordingDrives()
    with _manual_runtime(tmp_path, clock, drives, read_s=0.012) as runtime:
        runtime.poll(100.0, 100.04)
        # requested at 100.000 s, answered at 100.012 s: the image is of 100.006 s +- 6 ms
        assert drives.asked_at_s == pytest.approx([100.006] * 3)


@pytest.mark.parametrize(
    ("ack_after", "repeats_expected"),
    [(1, 0), (2, 1), (3, 2), (None, 2)],
    ids=["acknowledged", "first-lost", "two-lost", "never"],
)
def test_an_unacknowledged_trigger_is_repeated_after_the_ack_timeout(
    tmp_path: Path, ack_after: int | None, repeats_expected: int
) -> None:
    clock = ManualClock()
    clock.t = 50.0
    drives = _RecordingDrives(clock, ack_after=ack_after)
    with _manual_runtime(tmp_path, clock, drives, read_s=0.0) as runtime:
        runtime._send_trigger(planned_at_s=50.0, now_s=50.0)  # the unit under test
        sends_at_s = list(drives.sends_at_s)  # (before the shutdown's own frames)
    cfg = runtime.config
    timeout = cfg.can.trigger_ack_timeout_s
    assert cfg.can.trigger_repeats == 2
    # every repeat follows the previous send by the ack timeout (to the 0.5 ms ack poll)
    assert sends_at_s == pytest.approx(
        [50.0 + k * timeout for k in range(repeats_expected + 1)], abs=1e-9
    )
    events = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    repeated = [e for e in events if e["event"] == "trigger_repeated"]
    assert [e["repeat"] for e in repeated] == list(range(1, repeats_expected + 1))
    assert runtime.core.triggers == 1  # one trigger, however many frames it took
