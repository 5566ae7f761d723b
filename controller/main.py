"""``singulator-controller --config FILE [--check-config]``: the production controller.

Exit codes: 0 clean stop (SIGTERM/SIGINT) or valid config with ``--check-config``;
2 invalid config or arguments; 3 the controller could not start (e.g. CAN interface
missing, or a served clock's time service unreachable); 4 the run ended on an error
(e.g. a served clock lost its time service or the time protocol broke).  SIGUSR1
acknowledges the safe state (operator reset) when ``safety.auto_recover`` is off.

The clock is the config's ``clock:`` section (:func:`controller.clock.make_clock`):
``monotonic`` in production, ``served`` under the rig's virtual time; every adapter
gets the same one, and it is closed last (a served clock says ``bye``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from types import FrameType

from controller.clock import Clock, make_clock
from controller.config import ControllerConfig, load_config
from controller.drives import DriveBus
from controller.errors import ConfigError, ControllerError
from controller.eventlog import EventLog
from controller.modbus_io import GatewayClient
from controller.runtime import ControllerRuntime


def _version() -> str:
    """The installed distribution's version ("unknown" in a tree never installed)."""
    try:
        return version("conveyor-hil")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog="singulator-controller",
        description="Production controller: line-array sensing, slip detection, singulation.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--config", required=True, help="controller YAML config")
    parser.add_argument(
        "--check-config", action="store_true", help="validate the config, print a summary and exit"
    )
    parser.add_argument(
        "--max-cycles",
        type=int,
        default=None,
        help="stop after this many polls (commissioning, tests)",
    )
    return parser


def _summary(config: ControllerConfig) -> str:
    return (
        f"config OK: gateway {config.gateway.host}:{config.gateway.port} unit "
        f"{config.gateway.unit_id}, poll {config.gateway.poll_period_s * 1000:.0f} ms; "
        f"CAN {config.can.interface}:{config.can.channel} nodes C1={config.can.c1_node_id} "
        f"C2={config.can.c2_node_id} drum={config.can.singulator_node_id}; "
        f"slip estimator {config.slip.estimator.value}; trigger "
        f"{config.singulation.trigger_mode.value}"
    )


GIL_SWITCH_INTERVAL_S = 0.0005
"""How long a thread may hold the interpreter lock while another waits for it (Python's
default is 5 ms). python-can's notifier thread decodes every CAN frame (over 1,500 a
second from three drives): with the default, the poll loop woken for a trigger instant
waited up to 5 ms for the lock: a trigger sent that late is off by 5 mm at 1 m/s."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config)
    except ConfigError as exc:
        print(f"singulator-controller: {exc}", file=sys.stderr)
        return 2
    if args.check_config:
        print(_summary(config))
        return 0
    try:
        clock = make_clock(config.clock)
    except ControllerError as exc:
        print(f"singulator-controller: clock: {exc}", file=sys.stderr)
        return 3
    try:
        return _run(config, clock=clock, max_cycles=args.max_cycles)
    finally:
        clock.close()


def _ask_for_realtime(priority: int | None, *, log: EventLog, clock: Clock) -> None:
    """Put this (the poll loop's) thread under SCHED_FIFO at ``priority``, after the CAN
    reader thread exists (threads inherit their creator's policy). Measured on a 2-core
    machine beside the rig, Example 3 in real time: with it, triggers went out at most
    2.3 ms late over seven runs; without it (the switch interval alone), up to 5.1 ms
    late over four. The trigger error moves with more than that (the instants of the
    polls and of the drives' data): its p95 was 1.8 to 5.4 mm over those seven runs."""
    if priority is None:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:  # AttributeError: not Linux
        log.write({"event": "realtime_refused", "at_s": clock.now_s(), "error": str(exc)})
        return
    log.write(
        {"event": "realtime", "at_s": clock.now_s(), "policy": "SCHED_FIFO", "priority": priority}
    )


def _run(config: ControllerConfig, *, clock: Clock, max_cycles: int | None) -> int:
    """Open the adapters on ``clock`` and run until stopped; the exit code."""
    try:
        log = EventLog(path=config.log.path)
    except ControllerError as exc:
        print(f"singulator-controller: {exc}", file=sys.stderr)
        return 3
    gateway = GatewayClient(gateway=config.gateway, station=config.station, clock=clock)
    drives = DriveBus(config=config.can, singulation=config.singulation, clock=clock)
    try:
        drives.open()
    except ControllerError as exc:
        log.write({"event": "start_failed", "at_s": clock.now_s(), "error": str(exc)})
        log.close()
        gateway.close()
        print(f"singulator-controller: {exc}", file=sys.stderr)
        return 3
    runtime = ControllerRuntime(config=config, clock=clock, gateway=gateway, drives=drives, log=log)
    _ask_for_realtime(config.process.realtime_priority, log=log, clock=clock)

    def on_stop(signum: int, frame: FrameType | None) -> None:
        del frame
        log.write({"event": "signal", "at_s": clock.now_s(), "signal": signal.Signals(signum).name})
        runtime.stop.set()

    def on_acknowledge(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        log.write({"event": "operator_acknowledge", "at_s": clock.now_s()})
        runtime.core.safety.acknowledge()

    previous = {
        signal.SIGTERM: signal.signal(signal.SIGTERM, on_stop),
        signal.SIGINT: signal.signal(signal.SIGINT, on_stop),
        signal.SIGUSR1: signal.signal(signal.SIGUSR1, on_acknowledge),
    }
    try:
        runtime.run(max_cycles=max_cycles)
    except ControllerError as exc:
        # The adapters' errors are handled per poll: what gets here ends the run, e.g.
        # a served clock that lost its time service (the shutdown has run).
        log.write({"event": "run_failed", "at_s": clock.now_s(), "error": str(exc)})
        print(f"singulator-controller: run ended: {exc}", file=sys.stderr)
        return 4
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
