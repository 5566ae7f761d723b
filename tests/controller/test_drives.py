"""DriveBus (canopen BaseNode402 masters) against fake CiA 402 drives on the virtual bus."""

from __future__ import annotations

import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import canopen
import pytest
from canopen.sdo.exceptions import SdoAbortedError
from hypothesis import given
from hypothesis import strategies as st

from controller.clock import MonotonicClock
from controller.config import CanConfig
from controller.drives import DriveBus, DriveRole, unwrap_int32
from controller.errors import DriveError
from tests.controller import helpers
from tests.controller.fakes import FakeDrive
from tests.controller.helpers import plant_config

# Waiting for frames across threads on a noisy 2-core machine: 3 s is generous against
# the 10 ms TPDO event timer and the 100 ms heartbeat.
WAIT_S = 3.0


def wait_for(predicate: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
    return helpers.wait_for(predicate, timeout_s)


@dataclass
class Bench:
    bus: DriveBus
    drives: dict[DriveRole, FakeDrive]
    network: canopen.Network


@pytest.fixture
def bench() -> Iterator[Bench]:
    channel = f"ctl-{uuid.uuid4().hex}"
    cfg = plant_config()
    can_cfg = CanConfig.model_validate(
        {
            **cfg.can.model_dump(),
            "interface": "virtual",
            "channel": channel,
            "bitrate": None,
            "heartbeat_timeout_s": 0.5,
        }
    )
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    drives = {
        DriveRole.C1: FakeDrive(network=network, role=DriveRole.C1, node_id=1),
        DriveRole.C2: FakeDrive(network=network, role=DriveRole.C2, node_id=2),
        DriveRole.SINGULATOR: FakeDrive(network=network, role=DriveRole.SINGULATOR, node_id=3),
    }
    bus = DriveBus(config=can_cfg, singulation=cfg.singulation, clock=MonotonicClock())
    try:
        bus.open()
        yield Bench(bus=bus, drives=drives, network=network)
    finally:
        bus.close()
        for drive in drives.values():
            drive.close()
        network.disconnect()


def test_start_configures_and_enables_every_drive(bench: Bench) -> None:
    # the fakes' dictionaries start from the controller's own mapping, so the mapping's
    # values alone prove nothing: record the SDO writes of the CiA 301 procedure
    writes: dict[DriveRole, list[tuple[int, int, bytes]]] = {role: [] for role in bench.drives}
    for role, drive in bench.drives.items():

        def record(
            *, index: int, subindex: int, od: object, data: bytes, role: DriveRole = role
        ) -> None:
            del od
            writes[role].append((index, subindex, bytes(data)))

        drive.node.add_write_callback(record)
    bench.bus.start()
    for role, drive in bench.drives.items():
        assert drive.statusword & 0x6F == 0x27, role
        od = drive.node
        assert od.sdo[0x1017].raw == 100  # heartbeat producer written by SDO
        expected_mode = 1 if role is DriveRole.SINGULATOR else 3
        assert od.sdo[0x6060].raw == expected_mode
        if role is DriveRole.SINGULATOR:
            assert od.sdo[0x6084].raw == 0  # the drum's own profile is left alone
        else:
            assert od.sdo[0x6084].raw == 4000  # 4 m/s^2 in mm/s^2 (plant.yaml)
        # the PDO mapping was written (and re-enabled): TPDO1 starts with the statusword
        assert od.sdo[0x1A00][1].raw == 0x6041_0010
        assert od.sdo[0x1800][1].raw & 0x8000_0000 == 0
        assert (0x1A00, 1, (0x6041_0010).to_bytes(4, "little")) in writes[role]
        cob_writes = [
            int.from_bytes(data, "little") for i, s, data in writes[role] if (i, s) == (0x1800, 1)
        ]
        # disabled (bit 31) while mapping, then enabled again
        assert [bool(v & 0x8000_0000) for v in cob_writes] == [True, False], role


def test_speeds_actuals_and_trigger(bench: Bench) -> None:
    bench.bus.start()
    bench.bus.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    assert wait_for(lambda: bench.drives[DriveRole.C1].target == 300)
    assert bench.drives[DriveRole.C2].target == 460
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).velocity_m_s == 0.3
    )
    act = bench.bus.actuals(DriveRole.C1, now_s=time.monotonic())
    assert act.fault is None
    assert act.heartbeat_ok
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).position_m > 0.0
    )
    bench.bus.trigger()
    bench.bus.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)  # drops bit 4
    bench.bus.trigger()
    drum = bench.drives[DriveRole.SINGULATOR]
    assert wait_for(lambda: len(drum.set_points) == 2)
    assert drum.set_points == [1571, 3142]  # one finger pitch each, rising bit 4 each


def test_emcy_and_fault_then_reset(bench: Bench) -> None:
    bench.bus.start()
    bench.drives[DriveRole.C2].fault(0x2310)
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault is not None
    )
    bench.bus.reset_faults()
    assert bench.drives[DriveRole.C2].statusword & 0x6F == 0x27
    assert wait_for(lambda: bench.bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault is None)


def test_heartbeat_loss_is_seen(bench: Bench) -> None:
    bench.bus.start()
    assert wait_for(lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).heartbeat_ok)
    bench.drives[DriveRole.C1].node.nmt.stop_heartbeat()
    # 0.5 s consumer timeout; the predicate turns after it
    assert wait_for(
        lambda: not bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).heartbeat_ok
    )
    assert bench.bus.actuals(DriveRole.C2, now_s=time.monotonic()).heartbeat_ok


@given(
    st.integers(-(2**31), 2**31 - 1),
    st.lists(st.integers(-200_000, 200_000), min_size=1, max_size=50),
)
def test_position_unwrap_follows_int32_wraparound(start: int, steps: list[int]) -> None:
    # the drive's INT32 counter wraps; the unwrapped count is the true sum of the steps
    raw = start
    unwrapped = unwrap_int32(previous_raw=None, raw=raw, accumulated=0)
    truth = start
    for step in steps:
        truth += step
        new_raw = (raw + step + 2**31) % 2**32 - 2**31
        unwrapped = unwrap_int32(previous_raw=raw, raw=new_raw, accumulated=unwrapped)
        raw = new_raw
    assert unwrapped == truth


def test_a_rebooted_drive_is_configured_again_on_reset(bench: Bench) -> None:
    bench.bus.start()
    c2 = bench.drives[DriveRole.C2]
    c2.reboot()
    assert wait_for(
        lambda: "rebooted" in (bench.bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault or "")
    )
    bench.bus.reset_faults()  # full start of node 2: NMT, SDO configuration, enable
    assert c2.statusword & 0x6F == 0x27
    assert wait_for(lambda: bench.bus.actuals(DriveRole.C2, now_s=time.monotonic()).fault is None)
    bench.bus.command_speeds(c1_speed_m_s=0.1, c2_speed_m_s=0.2)
    assert wait_for(lambda: c2.target == 200)


def test_tpdo_age_is_the_time_since_the_older_tpdo_arrived(bench: Bench) -> None:
    bench.bus.start()

    def age() -> float:
        value = bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).age.tpdo_age_s
        assert value is not None
        return value

    assert wait_for(lambda: age() < 0.05)  # the fake sends both TPDOs every 10 ms
    bench.drives[DriveRole.C1].tpdo_paused = True  # heartbeat goes on, TPDOs stop
    assert wait_for(lambda: age() > 0.3)
    actuals = bench.bus.actuals(DriveRole.C1, now_s=time.monotonic())
    assert actuals.heartbeat_ok
    assert actuals.fault is None  # stale data are judged by the core (drive-data-stale)
    bench.drives[DriveRole.C1].tpdo_paused = False
    assert wait_for(lambda: age() < 0.05)


def test_echo_disables_and_re_enables_and_measures_its_round_trip(bench: Bench) -> None:
    bench.bus.start()
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)
    drive = bench.drives[DriveRole.C1]
    assert wait_for(lambda: drive.statusword & 0x6F == 0x27)
    states: set[int] = set()

    def echoed() -> bool:
        bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0, echo=frozenset({"c1"}))
        states.add(drive.statusword & 0x6F)
        age = bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).age
        return age.echo_done_at_s is not None

    assert wait_for(echoed)
    assert 0x23 in states  # it went through SWITCHED ON
    age = bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).age
    assert age.echo_round_trip_s is not None
    # the fake answers on its 10 ms timer: each half within a few of them
    assert 0.0 < age.echo_round_trip_s < 0.1
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)  # no longer asked
    assert wait_for(lambda: drive.statusword & 0x6F == 0x27)
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).age.echo_pending_s is None
    )


def test_an_echo_not_answered_reports_how_long_it_waits(bench: Bench) -> None:
    bench.bus.start()
    drive = bench.drives[DriveRole.C2]
    with drive.lock:
        drive.tpdo_paused = True
    time.sleep(0.05)
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0, echo=frozenset({"c2"}))
    sent = time.monotonic()
    pending = bench.bus.actuals(DriveRole.C2, now_s=sent + 0.2).age.echo_pending_s
    assert pending is not None
    assert 0.2 <= pending < 0.25
    with drive.lock:
        drive.tpdo_paused = False
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)  # withdrawn: re-enabled
    assert wait_for(lambda: drive.statusword & 0x6F == 0x27)


def test_new_set_point_bit_is_held_until_acknowledged(bench: Bench) -> None:
    bench.bus.start()
    drum = bench.drives[DriveRole.SINGULATOR]
    bench.bus.trigger()
    assert wait_for(lambda: len(drum.set_points) == 1)
    # the drive acknowledges (statusword bit 12); the next poll's frame drops bit 4
    assert wait_for(bench.bus.trigger_acknowledged)
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)
    assert wait_for(lambda: drum.controlword & 0x10 == 0)
    bench.bus.trigger()
    assert wait_for(lambda: len(drum.set_points) == 2)


def test_a_lost_trigger_frame_is_repeated_by_the_next_poll(bench: Bench) -> None:
    bench.bus.start()
    drum = bench.drives[DriveRole.SINGULATOR]
    with drum.lock:
        drum.deaf = True  # the next RPDO frames are lost
    bench.bus.trigger()
    time.sleep(0.05)
    assert drum.set_points == []
    with drum.lock:
        drum.deaf = False
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)  # the next poll
    assert wait_for(lambda: drum.set_points == [1571])


def test_a_repeated_trigger_asks_for_the_same_absolute_target(bench: Bench) -> None:
    bench.bus.start()
    drum = bench.drives[DriveRole.SINGULATOR]
    with drum.lock:
        drum.deaf = True  # the trigger's frames are lost
    bench.bus.trigger()
    time.sleep(0.05)
    assert not bench.bus.trigger_acknowledged()
    with drum.lock:
        drum.deaf = False
    bench.bus.repeat_trigger()
    assert wait_for(bench.bus.trigger_acknowledged)
    assert drum.set_points == [1571]
    # a repeat the drive did not need (its acknowledge was only late): the same target
    # again, so the drum stays where the one trigger sent it
    bench.bus.repeat_trigger()
    assert wait_for(lambda: len(drum.set_points) == 2)
    assert drum.set_points == [1571, 1571]
    assert drum.position_um == 1571
    bench.bus.command_speeds(c1_speed_m_s=0.0, c2_speed_m_s=0.0)  # ack seen: bit 4 drops
    assert wait_for(lambda: not bench.bus.trigger_acknowledged())
    bench.bus.trigger()  # the next trigger is one pitch further
    assert wait_for(lambda: drum.set_points == [1571, 1571, 3142])


def test_position_is_carried_from_its_tpdo_to_the_instant_asked_for(bench: Bench) -> None:
    bench.bus.start()
    bench.bus.command_speeds(c1_speed_m_s=0.3, c2_speed_m_s=0.46)
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).velocity_m_s == 0.3
    )
    drive = bench.drives[DriveRole.C1]
    with drive.lock:
        drive.tpdo_paused = True
    time.sleep(0.05)  # the last TPDO in flight has arrived
    now = time.monotonic()
    at_now = bench.bus.actuals(DriveRole.C1, now_s=now).position_m
    later = bench.bus.actuals(DriveRole.C1, now_s=now + 0.1).position_m
    # the same TPDO carried 100 ms further at the 0.3 m/s velocity actual
    assert later - at_now == pytest.approx(0.3 * 0.1, abs=1e-9)
    # never further than the staleness limit (0.25 s) past the TPDO's arrival
    far = bench.bus.actuals(DriveRole.C1, now_s=now + 10.0)
    assert far.age.tpdo_age_s is not None
    assert far.age.tpdo_age_s > 10.0
    assert far.position_received_m < at_now  # as received, not carried
    assert far.position_m - at_now <= 0.3 * 0.25 + 1e-9
    assert far.position_m - at_now == pytest.approx(0.3 * (0.25 - 0.05), abs=0.3 * 0.05)
    # a poll instant before the TPDO's arrival (its middle of a slow Modbus read): the
    # position is carried back to it
    arrived = bench.bus.actuals(DriveRole.C1, now_s=now).position_received_at_s
    assert arrived is not None
    earlier = bench.bus.actuals(DriveRole.C1, now_s=arrived - 0.01)
    assert earlier.position_m == pytest.approx(earlier.position_received_m - 0.3 * 0.01, abs=1e-9)


class LeapingClock:
    """The monotonic clock until :attr:`leaping` is set; from then on every sleep jumps
    straight to its instant, taking no wall time (a wait that nothing answers ends at
    once, after its full length on this clock)."""

    def __init__(self) -> None:
        self._wall = MonotonicClock()
        self.traffic = self._wall.traffic
        self.offset_s = 0.0
        self.leaping = False

    def now_s(self) -> float:
        return self._wall.now_s() + self.offset_s

    def sleep_until(self, at_s: float, stop: threading.Event) -> bool:
        if not self.leaping:
            return self._wall.sleep_until(at_s - self.offset_s, stop)
        self.offset_s += max(0.0, at_s - self.now_s())
        return not stop.is_set()

    def wait_readable(self, sock: socket.socket, deadline_s: float, stop: threading.Event) -> bool:
        return self._wall.wait_readable(sock, deadline_s - self.offset_s, stop)

    def on_frame(self, stamp_s: float | None) -> None:
        del stamp_s  # stamps with its own time


def can_config(channel: str, **over: object) -> CanConfig:
    return CanConfig.model_validate(
        {
            **plant_config().can.model_dump(),
            "interface": "virtual",
            "channel": channel,
            "bitrate": None,
            **over,
        }
    )


def record_controlwords(bench: Bench) -> dict[DriveRole, list[int]]:
    """Every controlword the controller sends each drive by RPDO1, seen on the bus."""
    sent: dict[DriveRole, list[int]] = {role: [] for role in bench.drives}
    for role, drive in bench.drives.items():

        def on_rpdo1(
            can_id: int, data: bytearray, timestamp: float, role: DriveRole = role
        ) -> None:
            del can_id, timestamp
            sent[role].append(int.from_bytes(data[:2], "little"))

        bench.network.subscribe(0x200 + drive.node_id, on_rpdo1)
    return sent


def test_the_402_walk_sends_each_transition_once(bench: Bench) -> None:
    sent = record_controlwords(bench)
    bench.bus.start()
    for role, drive in bench.drives.items():
        assert drive.statusword & 0x6F == 0x27, role
        # from SWITCH ON DISABLED: shutdown, switch on, enable operation
        assert wait_for(lambda role=role: sent[role] == [0x0006, 0x0007, 0x000F]), sent
    for words in sent.values():
        words.clear()
    bench.drives[DriveRole.C1].fault()
    assert wait_for(
        lambda: bench.bus.actuals(DriveRole.C1, now_s=time.monotonic()).fault is not None
    )
    assert wait_for(lambda: bench.bus.statusword(DriveRole.C1) & 0x4F == 0x08)  # FAULT shown
    bench.bus.reset_faults()
    assert bench.drives[DriveRole.C1].statusword & 0x6F == 0x27
    # the rising bit 7, then the walk; the drives that were enabled get nothing
    assert wait_for(lambda: sent[DriveRole.C1] == [0x0000, 0x0080, 0x0006, 0x0007, 0x000F])
    assert sent[DriveRole.C2] == sent[DriveRole.SINGULATOR] == []


def test_a_drive_that_never_answers_the_reset_fails_on_the_clock() -> None:
    channel = f"leap-{uuid.uuid4().hex}"
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    drives = [
        FakeDrive(network=network, role=role, node_id=node_id)
        for role, node_id in ((DriveRole.C1, 1), (DriveRole.C2, 2), (DriveRole.SINGULATOR, 3))
    ]
    clock = LeapingClock()
    cfg = plant_config()
    bus = DriveBus(
        config=can_config(channel, enable_timeout_s=30.0),
        singulation=cfg.singulation,
        clock=clock,
    )
    try:
        bus.open()
        bus.start()
        c2 = drives[1]
        c2.fault()
        assert wait_for(lambda: bus.statusword(DriveRole.C2) & 0x4F == 0x08)
        with c2.lock:
            c2.deaf = True  # it no longer takes RPDOs: the reset edge is never seen
        clock.leaping = True
        wall_started, clock_started = time.monotonic(), clock.now_s()
        with pytest.raises(DriveError, match=r"c2 \(node 2\): still FAULT .* 30.0 s after"):
            bus.reset_faults()
        # the 30 s timeout ran on the clock, not on the wall
        assert clock.now_s() - clock_started >= 30.0
        assert time.monotonic() - wall_started < 10.0
    finally:
        bus.close()
        for drive in drives:
            drive.close()
        network.disconnect()


def test_the_sdo_response_timeout_runs_on_the_clock() -> None:
    channel = f"nodrives-{uuid.uuid4().hex}"
    clock = LeapingClock()
    clock.leaping = True
    bus = DriveBus(
        config=can_config(channel, sdo_timeout_s=60.0),
        singulation=plant_config().singulation,
        clock=clock,
    )
    try:
        bus.open()
        wall_started, clock_started = time.monotonic(), clock.now_s()
        with pytest.raises(DriveError, match="No SDO response received"):
            bus.start()  # nobody on this bus answers the first SDO request
        wall_s = time.monotonic() - wall_started
        assert wall_s < 10.0
        # one request, its whole timeout on the clock (plus the wall time it took)
        assert 60.0 <= clock.now_s() - clock_started <= 60.0 + wall_s + 0.01
    finally:
        bus.close()


def test_an_sdo_abort_is_raised_as_canopen_does(bench: Bench) -> None:
    bench.bus.start()
    node = bench.bus._drives[DriveRole.C1].node
    with pytest.raises(SdoAbortedError) as info:
        node.sdo.upload(0x2345, 0)  # not in the drive's dictionary
    assert info.value.code == 0x0602_0000  # "object does not exist" (CiA 301)
    assert node.sdo.upload(0x6060, 0) == bytes([3])  # and the next request goes through


def test_closing_the_bus_does_not_wait_for_the_notifiers_read_to_time_out(bench: Bench) -> None:
    # canopen's notifier reads with a 1 s timeout by default and its disconnect joins
    # the reader thread: a quiet bus then took up to 1 s to close (every run's stop)
    network = bench.bus._network
    assert network is not None
    assert network.notifier is not None
    assert network.NOTIFIER_CYCLE <= 0.1
    time.sleep(0.3)  # the bus is quiet: the reader sits in a read
    started = time.monotonic()
    bench.bus.close()
    # 0.1 s read cycle; 0.5 s leaves room for a loaded machine's scheduling
    assert time.monotonic() - started < 0.5
