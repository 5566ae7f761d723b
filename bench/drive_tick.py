"""CPU per drive cycle: the rig's three CiA 402 drives ticked every 2 ms in one process.

    python bench/drive_tick.py [--ticks 5000] [--repeat 5]

The drives run as in a run (a manual clock, the first-order plant of the drive tests,
and a bus that only counts what is sent: the hub's share of a frame is not measured):
NMT operational, the conveyors enabled at 1 m/s and 0.5 m/s with the TPDO inhibit time
the controller configures (8 ms), the singulator enabled and holding. Prints the CPU
microseconds per tick of the three (best and median of the repeats; process time, so
another busy process moves it little) and the frames sent. This is the loop virtual
time runs 5,500 times for Example 3's 11 s.
"""

from __future__ import annotations

import argparse
import statistics
import struct
import sys
import time
from pathlib import Path

import can
import canopen

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.clock import ManualClock
from emulators.canbus.cia402_drive import Cia402Drive
from emulators.canbus.drive_port import FirstOrderPlant
from emulators.canbus.drive_roster import RIG_DRIVES

TICK_S = 0.002
INHIBIT_100US = 80  # the controller's can.actuals_inhibit_time_ms = 8


def _sdo_download(network: canopen.Network, node_id: int, index: int, sub: int, raw: bytes) -> None:
    command = {1: 0x2F, 2: 0x2B, 4: 0x23}[len(raw)]
    request = struct.pack("<BHB", command, index, sub) + raw.ljust(4, b"\0")
    network.notify(0x600 + node_id, bytearray(request), 0.0)


class CountingBus(can.BusABC):
    """A bus that keeps nothing: it counts the frames sent."""

    def __init__(self) -> None:
        super().__init__(channel="count")
        self.sent = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


def run(ticks: int) -> tuple[float, int]:
    clock = ManualClock(start_s=100.0)
    plant = FirstOrderPlant(start_s=100.0)
    bus = CountingBus()
    network = canopen.Network(bus)
    drives = []
    for config in RIG_DRIVES:
        drive = Cia402Drive(config=config, plant=plant, clock=clock)
        drive.attach(network)
        drive.start()
        drives.append(drive)
    for node_id in (1, 2):
        for tpdo in (0x1800, 0x1801):
            _sdo_download(network, node_id, tpdo, 3, struct.pack("<H", INHIBIT_100US))
    network.notify(0x000, bytearray([1, 0]), 0.0)  # NMT start all
    for node_id in (1, 2, 3):
        for word in (0x06, 0x07, 0x0F):
            network.notify(0x200 + node_id, bytearray(struct.pack("<H", word)), 0.0)
    network.notify(0x301, bytearray(struct.pack("<i", 1000)), 0.0)
    network.notify(0x302, bytearray(struct.pack("<i", 500)), 0.0)
    for _ in range(500):  # ramps done, lags settled: the steady state of a run
        clock.advance(by_s=TICK_S)
        for drive in drives:
            drive.tick()
    sent_before = bus.sent
    started = time.process_time()
    for _ in range(ticks):
        clock.advance(by_s=TICK_S)
        for drive in drives:
            drive.tick()
    cpu_s = time.process_time() - started
    frames = bus.sent - sent_before
    for drive in drives:
        drive.detach()
    bus.shutdown()
    return cpu_s, frames


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    if not 1 <= args.ticks <= 1_000_000 or not 1 <= args.repeat <= 100:
        parser.error("--ticks within 1..1e6, --repeat within 1..100")
    per_tick_us = []
    frames = 0
    for _ in range(args.repeat):
        cpu_s, frames = run(args.ticks)
        per_tick_us.append(cpu_s / args.ticks * 1e6)
    print(
        f"three drives, {args.ticks} ticks x {args.repeat}: "
        f"best {min(per_tick_us):.1f} us, median {statistics.median(per_tick_us):.1f} us "
        f"of CPU per tick; {frames} frames sent a run "
        f"({frames / (args.ticks * TICK_S):.0f} frames/s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
