"""The drives joined to the hub in-process (virtual time's arrangement, CanHub.attach_local)
put the same frames on the bus at the same instants as the drives on a socketcand
connection, given the same frames from a master: the wire, stamps included, is equal."""

from __future__ import annotations

import asyncio
import struct

import can

from emulators.canbus.cia402_drive import build_rig_drives
from emulators.canbus.drive_host import DriveHost
from emulators.canbus.drive_port import FirstOrderPlant
from emulators.canbus.hub import CanFrame, CanHub
from rig.run.virtual_time import LoopClock, PeerCounts, TimeMaster, run_virtual

RUN_S = 0.6
# A master's frames (at virtual s): NMT start all, then C1 through the CiA 402 states
# to OPERATION ENABLED and a target velocity, a speed change, a halt.
SCRIPT = [
    (0.10, 0x000, bytes([1, 0])),
    (0.12, 0x201, struct.pack("<H", 0x06)),
    (0.14, 0x201, struct.pack("<H", 0x07)),
    (0.16, 0x201, struct.pack("<H", 0x0F)),
    (0.16, 0x301, struct.pack("<i", 20_000)),
    (0.2511, 0x301, struct.pack("<i", -5_000)),
    (0.40, 0x201, struct.pack("<H", 0x010F)),
    (0.45, 0x601, bytes([0x40, 0x64, 0x60, 0, 0, 0, 0, 0])),  # SDO upload 0x6064
]


class _Wires:
    """The time master's ledger for a hub, a drive host and a master on the loop."""

    def __init__(self, hub: CanHub, host: DriveHost, internal: str) -> None:
        self.hub, self.host, self.internal = hub, host, internal

    def in_flight(self, counts: PeerCounts | None) -> str | None:
        del counts
        if self.host.frames_sent > self.hub.frames_received_from(self.internal):
            return "frames from the drives"
        if self.hub.frames_written_to(self.internal) > self.host.frames_taken:
            return "frames to the drives"
        return None

    def readable(self, sock: str, read_bytes: int) -> bool:
        return False

    def frames_written(self) -> int:
        return 0


def _run(*, local: bool) -> list[tuple[float, int, bytes, bool]]:
    async def main(master: TimeMaster) -> list[tuple[float, int, bytes, bool]]:
        clock = LoopClock(asyncio.get_running_loop())
        hub = CanHub(clock=clock)
        hub.model_wire(bitrate=500_000)
        await hub.start()
        wire: list[tuple[float, int, bytes, bool]] = []
        taken: list[can.Message] = []

        def tap(frame: CanFrame) -> None:
            wire.append((frame.delivered_at_s, frame.can_id, frame.data, frame.sender == "m"))

        hub.add_tap(tap)
        drives = build_rig_drives(plant=FirstOrderPlant(start_s=clock.now_s()), clock=clock)
        host = DriveHost(bus_url=hub.url, drives=drives, clock=clock, local=hub if local else None)
        with master.hold("setting up"):
            await host.start()
            internal = next(n for n in hub.client_names)
            master.wires = _Wires(hub, host, internal)
            bus = hub.attach_local(name="m", on_message=taken.append)
        try:
            for at_s, can_id, data in SCRIPT:
                await asyncio.sleep(at_s - clock.now_s())
                bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            await asyncio.sleep(RUN_S - clock.now_s())
        finally:
            bus.shutdown()
            await host.close()
            await hub.close()
        # the master got the drives' frames in the wire's order (those of the last
        # instant may not have reached it before the close)
        got = [(m.arbitration_id, bytes(m.data)) for m in taken]
        sent = [(c, d) for _, c, d, own in wire if not own]
        assert got == sent[: len(got)]
        assert len(got) >= len(sent) - 3
        return wire

    return run_virtual(main)


def test_in_process_drives_put_the_same_frames_on_the_wire_as_socket_drives() -> None:
    on_socket = _run(local=False)
    in_process = _run(local=True)
    assert in_process == on_socket
    # not an empty comparison: boot-ups, heartbeats, the enabled drive's TPDOs (its
    # statusword OPERATION ENABLED) and the SDO answer are on the wire
    ids = {can_id for _, can_id, _, _ in on_socket}
    assert {0x701, 0x702, 0x703, 0x181, 0x281, 0x581} <= ids
    statuswords = {struct.unpack_from("<H", d)[0] & 0x6F for _, i, d, _ in on_socket if i == 0x181}
    assert 0x27 in statuswords
    assert len(on_socket) > 200
