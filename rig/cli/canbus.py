"""`hilrig canbus` (the CAN hub alone) and `hilrig drives` (the three drive emulators).

    hilrig canbus --port 29536 [--record can.asc] [--duration-s 60]
    hilrig drives --bus socketcand://127.0.0.1:29536/can0 [--duration-s 60]

Both print one line ``READY <url>`` on stdout once they serve, then run until Ctrl-C,
SIGTERM or the optional duration. ``drives`` puts nodes 1 (C1), 2 (C2) and 3 (singulator)
on the bus with the built-in first-order plant (emulators/canbus/drive_port.py).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any

from common.clock import MonotonicClock
from common.errors import RigError
from emulators.canbus.asc_recorder import CanRecorder
from emulators.canbus.cia402_drive import Cia402Drive
from emulators.canbus.drive_host import DriveHost
from emulators.canbus.drive_port import FirstOrderPlant
from emulators.canbus.drive_roster import RIG_DRIVES
from emulators.canbus.hub import CanHub, HubConfig, parse_bus_url


class CanCliError(RigError):
    """A bad command-line value for ``hilrig canbus`` / ``hilrig drives``."""


def register(subparsers: Any) -> None:
    """Add the ``canbus`` and ``drives`` subcommands."""
    hub = subparsers.add_parser(
        "canbus",
        help="run the emulated CAN bus (socketcand protocol hub) alone",
        description="Run the CAN hub on loopback. Clients join with python-can's "
        "socketcand interface (host, port, channel).",
    )
    hub.add_argument("--port", type=int, default=0, help="TCP port (0: a free one)")
    hub.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback)")
    hub.add_argument("--channel", default="can0", help="the channel name clients open")
    hub.add_argument("--record", type=Path, help="write every frame to this ASC file")
    hub.add_argument("--duration-s", type=float, help="stop after this many seconds")
    hub.set_defaults(func=run_canbus)

    drives = subparsers.add_parser(
        "drives",
        help="run the three CiA 402 drive emulators on a hub, with a first-order plant",
        description="Nodes 1 (C1), 2 (C2) and 3 (singulator) on the bus at URL.",
    )
    drives.add_argument(
        "--bus", required=True, help="bus URL, e.g. socketcand://127.0.0.1:29536/can0"
    )
    drives.add_argument(
        "--nodes", default="1,2,3", help="comma-separated node ids to run (default 1,2,3)"
    )
    drives.add_argument("--tick-ms", type=float, default=2.0, help="drive tick period, ms")
    drives.add_argument("--duration-s", type=float, help="stop after this many seconds")
    drives.set_defaults(func=run_drives)


async def _wait_for_stop(duration_s: float | None) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, stop.set)
    try:
        if duration_s is None:
            await stop.wait()
        else:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=duration_s)
    finally:
        for signum in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(signum)


def _check_duration(duration_s: float | None) -> None:
    if duration_s is not None and not duration_s > 0.0:
        raise CanCliError(f"--duration-s must be > 0, got {duration_s}")


def run_canbus(args: argparse.Namespace) -> int:
    """Serve the hub until stopped. Raises CanHubError if the port cannot be bound."""
    _check_duration(args.duration_s)
    if not 0 <= args.port <= 65535:
        raise CanCliError(f"--port must be within 0..65535, got {args.port}")

    async def main() -> None:
        clock = MonotonicClock()
        hub = CanHub(
            clock=clock, config=HubConfig(host=args.host, port=args.port, channel=args.channel)
        )
        # the record's stamps in wall-clock epoch seconds, as a run's can.asc
        recorder = (
            CanRecorder(path=args.record, epoch_offset_s=time.time() - clock.now_s())
            if args.record is not None
            else None
        )
        if recorder is not None:
            hub.add_tap(recorder)
        await hub.start()
        try:
            print(f"READY {hub.url}", flush=True)
            await _wait_for_stop(args.duration_s)
        finally:
            await hub.close()
            if recorder is not None:
                recorder.close()
        stats = hub.stats
        print(
            f"frames received {stats.frames_received}, delivered {stats.frames_delivered}, "
            f"dropped {stats.frames_dropped}; clients {stats.clients_connected}, "
            f"disconnected for errors {stats.clients_disconnected_for_errors}",
            file=sys.stderr,
        )

    asyncio.run(main())
    return 0


def run_drives(args: argparse.Namespace) -> int:
    """Run the drives until stopped. Raises CanHubError / DriveError on a bad bus."""
    _check_duration(args.duration_s)
    url = parse_bus_url(args.bus)
    try:
        wanted = {int(text) for text in args.nodes.split(",") if text.strip()}
    except ValueError:
        raise CanCliError(f"--nodes must be comma-separated integers, got {args.nodes!r}") from None
    configs = [config for config in RIG_DRIVES if config.node_id in wanted]
    unknown = wanted - {config.node_id for config in RIG_DRIVES}
    if unknown or not configs:
        raise CanCliError(f"--nodes: the rig has nodes 1, 2, 3; got {args.nodes!r}")

    # python-can's socketcand client logs a WARNING whenever one recv() ends inside a
    # frame ("Got incomplete message"), which is ordinary TCP behaviour under load.
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

    async def main() -> None:
        clock = MonotonicClock()
        plant = FirstOrderPlant(start_s=clock.now_s())
        drives = [Cia402Drive(config=config, plant=plant, clock=clock) for config in configs]
        host = DriveHost(bus_url=url, drives=drives, clock=clock, tick_s=args.tick_ms / 1000.0)
        await host.start()
        try:
            names = ", ".join(f"{d.config.name}=node {d.config.node_id}" for d in drives)
            print(f"READY {url} {names}", flush=True)
            await _wait_for_stop(args.duration_s)
        finally:
            await host.close()
        print(f"drive ticks overrun: {host.tick_overruns}", file=sys.stderr)

    asyncio.run(main())
    return 0
