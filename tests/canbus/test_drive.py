"""The drive emulators in one process: python-can's virtual bus, a manual clock.

Frames to a drive go in through the canopen network's ``notify`` (what its notifier
would call); what the drives transmit is read from a second virtual bus on the same
channel. Nothing here sleeps: time moves only when the test advances the clock.
"""

from __future__ import annotations

import itertools
import math
import struct
import uuid
from collections.abc import Iterator
from dataclasses import dataclass

import can
import canopen
import pytest

from common.clock import ManualClock
from emulators.canbus.cia402_drive import Cia402Drive, DriveFault, NmtState
from emulators.canbus.cia402_state_machine import DriveError, State402
from emulators.canbus.drive_port import (
    DEFAULT_LAG_AXES,
    FirstOrderPlant,
    LagAxisConfig,
    PlantPortError,
)
from emulators.canbus.drive_roster import C1_DRIVE, C2_DRIVE, RIG_DRIVES, SINGULATOR_DRIVE

TICK_S = 0.002


@dataclass
class Bench:
    clock: ManualClock
    plant: FirstOrderPlant
    network: canopen.Network
    observer: can.BusABC
    drives: dict[int, Cia402Drive]

    def notify(self, can_id: int, data: bytes) -> None:
        self.network.notify(can_id, bytearray(data), self.clock.now_s())

    def run(self, duration_s: float) -> None:
        for _ in range(round(duration_s / TICK_S)):
            self.clock.advance(by_s=TICK_S)
            for drive in self.drives.values():
                drive.tick()

    backlog: list[tuple[int, bytes]]

    def frames(self) -> list[tuple[int, bytes]]:
        """Every frame the drives sent since the last call, in order."""
        out, self.backlog = self.backlog, []
        while (message := self.observer.recv(timeout=0)) is not None:
            out.append((message.arbitration_id, bytes(message.data)))
        return out

    def _sdo(self, node_id: int, request: bytes) -> bytes:
        self.backlog = self.frames()
        mark = len(self.backlog)
        self.notify(0x600 + node_id, request)
        self.backlog = self.frames()
        new = self.backlog[mark:]
        replies = [data for can_id, data in new if can_id == 0x580 + node_id]
        assert len(replies) == 1
        # Keep everything but the reply (an EMCY may come before it) for frames().
        self.backlog = self.backlog[:mark] + [f for f in new if f[0] != 0x580 + node_id]
        return replies[0]

    def start_nodes(self) -> None:
        self.notify(0x000, bytes([1, 0]))  # NMT start all nodes

    def controlword(self, node_id: int, value: int) -> None:
        self.notify(0x200 + node_id, struct.pack("<H", value))

    def enable(self, node_id: int) -> None:
        for value in (0x06, 0x07, 0x0F):
            self.controlword(node_id, value)

    def sdo_write(self, node_id: int, index: int, subindex: int, raw: bytes) -> bytes:
        command = {1: 0x2F, 2: 0x2B, 4: 0x23}[len(raw)]
        return self._sdo(
            node_id, struct.pack("<BHB", command, index, subindex) + raw.ljust(4, b"\0")
        )

    def sdo_read(self, node_id: int, index: int, subindex: int = 0) -> bytes:
        return self._sdo(node_id, struct.pack("<BHB", 0x40, index, subindex) + bytes(4))


def abort_code(reply: bytes) -> int | None:
    """The SDO abort code in a server reply, or None if it is not an abort (CiA 301)."""
    if reply[0] != 0x80:
        return None
    return int(struct.unpack_from("<I", reply, 4)[0])


def make_bench(*, plant: FirstOrderPlant | None = None) -> Bench:
    clock = ManualClock(start_s=100.0)
    plant = plant or FirstOrderPlant(start_s=100.0)
    channel = f"drive-test-{uuid.uuid4()}"
    bus = can.Bus(interface="virtual", channel=channel)
    observer = can.Bus(interface="virtual", channel=channel)
    network = canopen.Network(bus)
    drives = {}
    for config in RIG_DRIVES:
        drive = Cia402Drive(config=config, plant=plant, clock=clock)
        drive.attach(network)
        drive.start()
        drives[config.node_id] = drive
    return Bench(
        clock=clock, plant=plant, network=network, observer=observer, drives=drives, backlog=[]
    )


def close_bench(bench: Bench) -> None:
    for drive in bench.drives.values():
        drive.detach()
    bench.network.bus.shutdown()
    bench.observer.shutdown()


@pytest.fixture
def bench() -> Iterator[Bench]:
    b = make_bench()
    yield b
    close_bench(b)


def test_boot_up_then_pre_operational_heartbeats_and_no_pdos(bench: Bench) -> None:
    frames = bench.frames()
    assert [f for f in frames if f[0] >= 0x700] == [(0x701, b"\0"), (0x702, b"\0"), (0x703, b"\0")]
    bench.run(0.5)
    frames = bench.frames()
    heartbeats = [data for can_id, data in frames if can_id == 0x701]
    # 0x1017 = 100 ms: 5 heartbeats in 0.5 s, reporting PRE-OPERATIONAL (127).
    assert heartbeats == [bytes([127])] * 5
    assert not [f for f in frames if 0x180 <= f[0] < 0x500]
    # An RPDO before NMT start is not acted on (CiA 301: PDOs only when OPERATIONAL).
    bench.controlword(1, 0x06)
    assert bench.drives[1].state is State402.SWITCH_ON_DISABLED


def test_operational_tpdo_event_timer_and_heartbeat(bench: Bench) -> None:
    bench.start_nodes()
    bench.frames()
    bench.run(1.0)
    frames = bench.frames()
    tpdo1 = [data for can_id, data in frames if can_id == 0x181]
    tpdo2 = [data for can_id, data in frames if can_id == 0x281]
    # Event timer 10 ms, 2 ms ticks: one TPDO every 10 ms, 100 in 1 s (first at 0).
    assert 99 <= len(tpdo1) <= 101
    assert 99 <= len(tpdo2) <= 101
    statusword, mode = struct.unpack("<Hb", tpdo1[-1])
    assert statusword & 0x4F == 0x40  # SWITCH ON DISABLED
    assert mode == 3  # profile velocity
    assert [d for c, d in frames if c == 0x701] == [bytes([5])] * 10
    assert bench.drives[1].nmt_state is NmtState.OPERATIONAL


def test_statusword_follows_every_state_on_the_wire(bench: Bench) -> None:
    bench.start_nodes()
    bench.frames()
    seen = []
    for value in (0x06, 0x07, 0x0F, 0x07, 0x06, 0x00):
        bench.controlword(1, value)
        sent = [data for can_id, data in bench.frames() if can_id == 0x181]
        # TPDO1 is type 255: the changed statusword goes out at once, not on the timer.
        assert len(sent) == 1
        seen.append(struct.unpack_from("<H", sent[0])[0] & 0x6F)
    assert seen == [0x21, 0x23, 0x27, 0x23, 0x21, 0x40]


def test_profile_velocity_ramps_the_plant_and_reports_speed_and_position(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 1000))  # RPDO2: target 1000 mm/s
    bench.run(2.0)
    drive = bench.drives[1]
    # The plant got the command in SI: 1000 mm/s is 1.0 m/s.
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == pytest.approx(1.0)
    tpdo2 = [data for can_id, data in bench.frames() if can_id == 0x281]
    velocity_mm_s, _ = struct.unpack("<ii", tpdo2[-1])
    # Ramp 2000 mm/s^2 to 1000 mm/s takes 0.5 s; the 100 ms lag has settled by 2 s.
    assert velocity_mm_s == pytest.approx(1000, abs=1)
    # The last TPDO2 may be 10 ms old (event timer); SDO reads the value of this instant.
    (position_um,) = struct.unpack("<i", bench.sdo_read(1, 0x6064)[4:8])
    # Lag following a ramp: x = integral(u) - tau*v = (250 + 1500) - 100 = 1650 mm; the
    # 2 ms ticks hold each ramp step for a tick, worth a few mm, hence +-5 mm.
    assert position_um == pytest.approx(1_650_000, abs=5_000)
    statusword = drive.statusword
    assert statusword & 0x6F == 0x27
    assert statusword & (1 << 10)  # target reached
    assert not statusword & (1 << 12)  # speed is not zero


def test_target_velocity_is_limited_by_max_profile_velocity(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(2)
    bench.notify(0x302, struct.pack("<i", 9000))  # above 0x607F = 3000 mm/s
    bench.run(3.0)
    assert bench.plant.get_output(name="c2_speed_cmd_m_s") == pytest.approx(3.0)
    assert bench.drives[2].statusword & (1 << 11)  # internal limit active


def test_halt_holds_the_axis_and_disable_stops_the_command(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 500))
    bench.controlword(1, 0x010F)  # enable operation + halt
    bench.run(0.5)
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == 0.0
    bench.controlword(1, 0x000F)
    bench.run(1.0)
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == pytest.approx(0.5)
    bench.controlword(1, 0x0006)  # shutdown: the power stage is off
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == 0.0


def test_quick_stop_ramps_down_then_switch_on_disabled(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 1000))
    bench.run(1.0)
    bench.controlword(1, 0x000B)  # quick stop
    assert bench.drives[1].state is State402.QUICK_STOP_ACTIVE
    bench.run(0.1)  # 5000 mm/s^2 from 1000 mm/s: 0.2 s to stop
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == pytest.approx(0.5, abs=0.01)
    bench.run(0.2)
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == 0.0
    assert bench.drives[1].state is State402.SWITCH_ON_DISABLED  # 0x605A = 2


def test_refused_controlwords_leave_the_state_and_are_recorded(bench: Bench) -> None:
    bench.start_nodes()
    bench.controlword(1, 0x0F)  # enable operation straight from SWITCH ON DISABLED
    drive = bench.drives[1]
    assert drive.state is State402.SWITCH_ON_DISABLED
    assert drive.refused_commands == [
        "CiA 402 has no transition from SWITCH ON DISABLED to OPERATION ENABLED "
        "(command 'enable operation')"
    ]


def test_sdo_aborts_carry_the_proper_codes(bench: Bench) -> None:
    assert abort_code(bench.sdo_write(1, 0x6041, 0, b"\x01\x00")) == 0x06010002  # read-only
    assert abort_code(bench.sdo_write(1, 0x5FFF, 0, b"\x01\x00")) == 0x06020000  # unknown
    assert abort_code(bench.sdo_write(1, 0x1018, 9, b"\x01\0\0\0")) == 0x06090011  # no sub
    assert abort_code(bench.sdo_write(1, 0x607F, 0, struct.pack("<I", 6000))) == 0x06090031
    assert abort_code(bench.sdo_write(1, 0x6083, 0, struct.pack("<I", 0))) == 0x06090032
    assert abort_code(bench.sdo_write(1, 0x6060, 0, struct.pack("<b", 1))) == 0x06090030
    assert abort_code(bench.sdo_write(3, 0x60FF, 0, struct.pack("<i", 1))) == 0x06020000
    assert abort_code(bench.sdo_write(1, 0x6040, 0, b"\x06")) == 0x06070010  # wrong length
    # A good write is acknowledged (0x60) and takes effect.
    assert bench.sdo_write(1, 0x607F, 0, struct.pack("<I", 2000)) == bytes(
        [0x60, 0x7F, 0x60, 0x00, 0, 0, 0, 0]
    )
    assert bench.sdo_read(1, 0x607F)[4:8] == struct.pack("<I", 2000)
    assert bench.sdo_read(1, 0x6041)[4:6] == struct.pack("<H", 0x0240)  # SOD + remote


def test_sdo_controlword_and_heartbeat_time(bench: Bench) -> None:
    bench.start_nodes()
    for value in (0x06, 0x07, 0x0F):
        assert abort_code(bench.sdo_write(1, 0x6040, 0, struct.pack("<H", value))) is None
    assert bench.drives[1].state is State402.OPERATION_ENABLED
    bench.sdo_write(1, 0x1017, 0, struct.pack("<H", 50))
    bench.frames()
    bench.run(0.5)
    assert len([c for c, _ in bench.frames() if c == 0x701]) == 10


def test_an_overcurrent_trip_sends_emcy_faults_and_resets(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 1000))
    bench.run(1.0)
    bench.frames()
    bench.sdo_write(1, 0x2100, 0, bytes([1]))  # emulator: overcurrent trip
    frames = bench.frames()
    emcy = [data for can_id, data in frames if can_id == 0x81]
    # CiA 301 EMCY: code 0x2310 LE, error register 0x03 (generic + current), 5 zero bytes.
    assert emcy == [bytes([0x10, 0x23, 0x03, 0, 0, 0, 0, 0])]
    assert bench.plant.get_output(name="c1_speed_cmd_m_s") == 0.0  # power stage off
    bench.run(0.01)
    drive = bench.drives[1]
    assert drive.state is State402.FAULT
    assert bench.sdo_read(1, 0x603F)[4:6] == struct.pack("<H", 0x2310)
    assert bench.sdo_read(1, 0x1001)[4] == 0x03
    bench.controlword(1, 0x0F)  # not a fault reset: refused
    assert drive.state is State402.FAULT
    bench.frames()
    bench.controlword(1, 0x80)  # rising edge of bit 7
    assert drive.state is State402.SWITCH_ON_DISABLED
    assert [d for c, d in bench.frames() if c == 0x81] == [bytes(8)]  # EMCY "no error"
    assert bench.sdo_read(1, 0x603F)[4:6] == b"\0\0"
    bench.controlword(1, 0x00)
    bench.enable(1)
    assert drive.state is State402.OPERATION_ENABLED


def test_a_real_following_error_trips_the_singulator() -> None:
    # A drum whose drive cannot move it: 100 s lag instead of 20 ms.
    stuck = tuple(
        LagAxisConfig(
            speed_cmd_input=a.speed_cmd_input,
            speed_output=a.speed_output,
            position_output=a.position_output,
            tau_s=100.0 if a.speed_cmd_input.startswith("singulator") else a.tau_s,
        )
        for a in DEFAULT_LAG_AXES
    )
    bench = make_bench(plant=FirstOrderPlant(axes=stuck, start_s=100.0))
    try:
        bench.start_nodes()
        bench.sdo_write(3, 0x6065, 0, struct.pack("<I", 50))  # window 50 mrad
        bench.enable(3)
        bench.notify(0x303, struct.pack("<i", 1571))
        bench.controlword(3, 0x5F)  # new set-point, relative
        bench.frames()
        bench.run(0.5)
        emcy = [data for can_id, data in bench.frames() if can_id == 0x83]
        assert emcy == [bytes([0x11, 0x86, 0x21, 0, 0, 0, 0, 0])]  # 0x8611, generic+profile
        assert bench.drives[3].state is State402.FAULT
    finally:
        close_bench(bench)


def test_a_frozen_velocity_actual_holds_while_the_plant_moves(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 500))
    bench.run(1.0)
    bench.drives[1].inject_fault(DriveFault.FROZEN_VELOCITY_ACTUAL)
    bench.notify(0x301, struct.pack("<i", 1000))
    bench.run(1.0)
    assert bench.sdo_read(1, 0x606C)[4:8] == struct.pack("<i", 500)
    assert bench.plant.get_output(name="c1_speed_m_s") == pytest.approx(1.0, abs=0.001)
    bench.sdo_write(1, 0x2100, 0, bytes([0]))
    bench.run(0.01)
    assert bench.sdo_read(1, 0x606C)[4:8] == struct.pack("<i", 1000)
    with pytest.raises(DriveError):
        bench.drives[1].clear_fault(DriveFault.OVERCURRENT_TRIP)


def test_a_stopped_heartbeat_and_its_return(bench: Bench) -> None:
    bench.start_nodes()
    bench.sdo_write(2, 0x2100, 0, bytes([4]))
    bench.frames()
    bench.run(0.5)
    frames = bench.frames()
    assert not [c for c, _ in frames if c == 0x702]
    assert [c for c, _ in frames if c == 0x701]  # the others beat on
    assert [c for c, _ in frames if c == 0x182]  # node 2 still sends its PDOs
    bench.sdo_write(2, 0x2100, 0, bytes([0]))
    bench.run(0.5)
    assert len([c for c, _ in bench.frames() if c == 0x702]) == 5


def test_singulator_one_trigger_is_one_finger_pitch(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(3)
    assert bench.sdo_read(3, 0x2000)[4:8] == struct.pack("<I", 1571)
    bench.notify(0x303, struct.pack("<i", 1571))  # RPDO2: one pitch
    bench.controlword(3, 0x5F)  # bit 4 rising (new set-point), bit 6 relative
    assert bench.drives[3].statusword & (1 << 12)  # set-point acknowledged
    bench.controlword(3, 0x4F)
    bench.run(1.0)
    drive = bench.drives[3]
    _, position_mrad = struct.unpack(
        "<ii", bench.sdo_read(3, 0x606C)[4:8] + bench.sdo_read(3, 0x6064)[4:8]
    )
    assert position_mrad == pytest.approx(1571, abs=10)  # POSITION_WINDOW
    assert bench.plant.get_output(name="singulator_angle_rad") == pytest.approx(1.571, abs=0.01)
    assert drive.statusword & (1 << 10)  # target reached
    bench.controlword(3, 0x5F)
    bench.controlword(3, 0x4F)
    bench.run(1.0)
    assert bench.sdo_read(3, 0x2001)[4:8] == struct.pack("<I", 2)
    assert bench.plant.get_output(name="singulator_angle_rad") == pytest.approx(3.142, abs=0.01)


def test_profile_position_respects_the_profile_velocity(bench: Bench) -> None:
    bench.start_nodes()
    bench.sdo_write(3, 0x6081, 0, struct.pack("<I", 2000))  # 2 rad/s
    bench.enable(3)
    bench.notify(0x303, struct.pack("<i", 10_000))
    bench.controlword(3, 0x1F)  # absolute 10 rad
    bench.controlword(3, 0x0F)
    bench.run(2.0)
    speed_cmd = bench.plant.get_output(name="singulator_speed_cmd_rad_s")
    assert speed_cmd == pytest.approx(2.0, abs=0.05)  # cruising; the position loop adds little
    bench.run(5.0)
    assert bench.plant.get_output(name="singulator_angle_rad") == pytest.approx(10.0, abs=0.01)


def test_nmt_reset_node_boots_again(bench: Bench) -> None:
    bench.start_nodes()
    bench.enable(1)
    bench.frames()
    bench.notify(0x000, bytes([129, 1]))
    assert bench.frames()[:1] == [(0x701, b"\0")]
    assert bench.drives[1].state is State402.SWITCH_ON_DISABLED
    assert bench.drives[1].nmt_state is NmtState.PRE_OPERATIONAL
    assert bench.drives[2].nmt_state is NmtState.OPERATIONAL


def test_tpdo_on_sync_after_remapping_the_transmission_type(bench: Bench) -> None:
    bench.sdo_write(1, 0x1800, 2, bytes([1]))  # TPDO1: every SYNC
    bench.start_nodes()
    bench.run(0.1)
    bench.frames()
    bench.run(0.1)
    assert not [c for c, _ in bench.frames() if c == 0x181]  # no event-timer sends now
    for _ in range(3):
        bench.notify(0x080, b"")
    assert len([c for c, _ in bench.frames() if c == 0x181]) == 3


def test_c2_position_is_integrated_from_the_speed(bench: Bench) -> None:
    # The FMU has no c2_position_m; the built-in plant has one to check against.
    assert C2_DRIVE.axis.position_output is None
    bench.start_nodes()
    bench.enable(2)
    bench.notify(0x302, struct.pack("<i", 800))
    bench.run(2.0)
    position_um = struct.unpack("<i", bench.sdo_read(2, 0x6064)[4:8])[0]
    truth_um = bench.plant.get_output(name="c2_position_m") * 1e6
    # Trapezoid integration at 2 ms of a smooth speed: well under 1 mm off.
    assert position_um == pytest.approx(truth_um, abs=1000)


def test_the_built_in_plant_is_the_exact_first_order_lag() -> None:
    coarse = FirstOrderPlant()
    fine = FirstOrderPlant()
    for plant in (coarse, fine):
        plant.set_input(name="c1_speed_cmd_m_s", value=2.0)
    coarse.advance_to(t_s=0.3)
    for k in range(1, 301):
        fine.advance_to(t_s=k * 0.001)
    tau_s, t_s = 0.1, 0.3
    speed = 2.0 * (1 - math.exp(-t_s / tau_s))
    position = 2.0 * (t_s - tau_s * (1 - math.exp(-t_s / tau_s)))
    for plant in (coarse, fine):
        assert plant.get_output(name="c1_speed_m_s") == pytest.approx(speed, rel=1e-9)
        assert plant.get_output(name="c1_position_m") == pytest.approx(position, rel=1e-9)
    with pytest.raises(PlantPortError):
        coarse.set_input(name="c3_speed_cmd_m_s", value=1.0)
    with pytest.raises(PlantPortError):
        coarse.get_output(name="nothing")
    with pytest.raises(PlantPortError):
        coarse.set_input(name="c1_speed_cmd_m_s", value=math.nan)


def test_rig_drive_contract() -> None:
    assert [(c.node_id, c.mode) for c in RIG_DRIVES] == [(1, 3), (2, 3), (3, 1)]
    assert C1_DRIVE.axis.speed_output == "c1_speed_m_s"
    assert C1_DRIVE.axis.position_output == "c1_position_m"
    assert SINGULATOR_DRIVE.axis.position_output == "singulator_angle_rad"
    assert SINGULATOR_DRIVE.axis.speed_cmd_input == "singulator_speed_cmd_rad_s"


def test_a_target_in_the_frame_that_raises_the_set_point_bit_is_the_one_taken(
    bench: Bench,
) -> None:
    """A PDO applies atomically on a real drive; canopen writes its objects one by one,
    controlword first when it is mapped first (the controller's RPDO1: 0x6040, 0x607A).
    A frame that raises bit 4 and carries a new target must move to that target, not to
    the one before (seen in the rig: a lost target-only frame left the drum parked)."""
    bench.start_nodes()
    bench.enable(3)
    # bit 4 rising (absolute), then, before the drive's next tick, the target: the order
    # in which canopen applies a frame mapping controlword before 0x607A
    bench.controlword(3, 0x1F)
    bench.notify(0x303, struct.pack("<i", 1571))
    bench.controlword(3, 0x0F)
    bench.run(1.0)
    position_mrad = struct.unpack("<i", bench.sdo_read(3, 0x6064)[4:8])[0]
    assert position_mrad == pytest.approx(1571, abs=10)  # POSITION_WINDOW
    assert bench.sdo_read(3, 0x2001)[4:8] == struct.pack("<I", 1)


def test_the_tpdo_fill_gives_canopens_bytes_in_every_state(bench: Bench) -> None:
    """Cia402Drive._fill builds byte-aligned TPDOs itself: at every tick of a sequence
    through states, ramps, a halt, a trip and the singulator's moves, each TPDO's bytes
    are those canopen's own fill (LocalNode.get_data, PdoVariable.set_data) gives."""
    compared = 0
    contents: set[bytes] = set()

    def check() -> None:
        nonlocal compared
        for drive in bench.drives.values():
            for tpdo in drive._tpdos:
                assert tpdo.slices is not None  # the rig's mappings are byte-aligned
                own = drive._fill(tpdo)
                assert own == drive._fill_by_canopen(tpdo)
                contents.add(own)
                compared += 1

    def run(duration_s: float) -> None:
        for _ in range(round(duration_s / TICK_S)):
            bench.run(TICK_S)
            check()

    check()
    bench.start_nodes()
    for node_id in (1, 2, 3):
        bench.enable(node_id)
    bench.notify(0x301, struct.pack("<i", 800))  # C1 800 mm/s
    bench.notify(0x302, struct.pack("<i", -300))  # C2 backwards
    run(0.3)
    bench.notify(0x303, struct.pack("<i", 2_000))  # the drum's target position
    bench.controlword(3, 0x1F)  # new set-point
    run(0.2)
    bench.controlword(1, 0x010F)  # halt C1
    run(0.2)
    bench.drives[2].inject_fault(DriveFault.OVERCURRENT_TRIP)
    run(0.1)
    bench.controlword(1, 0x02)  # quick stop
    run(0.2)
    assert compared > 2_000
    assert len(contents) > 100  # the contents changed: not a comparison of zeros


def test_position_actual_wraps_over_int32_as_a_drive_counter_does(bench: Bench) -> None:
    # 2^31 um is 2147.48 m: a conveyor at 1 m/s passes it after 36 minutes (the hour's
    # soak did, at plant minute 48). A saturated count would stand still there and the
    # controller would rightly take the drive for one that no longer tracks.
    bench.start_nodes()
    bench.enable(1)
    bench.notify(0x301, struct.pack("<i", 1000))  # RPDO2: target 1000 mm/s
    bench.run(1.0)  # ramped up and settled at 1 m/s
    bench.plant._axes[0].position = 2147.40  # m: 80 mm before the count runs over
    bench.frames()
    bench.run(0.2)
    positions = [
        struct.unpack("<ii", data)[1] for can_id, data in bench.frames() if can_id == 0x281
    ]
    steps = [((b - a + 2**31) % 2**32) - 2**31 for a, b in itertools.pairwise(positions)]
    assert max(positions) > 2**31 - 100_000  # it got to the top of the range
    assert min(positions) < -(2**31) + 200_000  # and went on from the bottom
    assert all(0 < step < 20_000 for step in steps)  # every TPDO moved on: 1 m/s x <= 20 ms
