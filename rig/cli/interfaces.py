"""The options of `hilrig run` and `hilrig fat` that say where the run's interfaces are
and who the controller is (docs/fat.md): ``--controller``, ``--gateway-bind``,
``--hub-bind``, ``--can``, ``--wait-controller``, ``--start-after``."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from emulators.canbus.bus_attachment import parse_can_spec
from rig.plan.plan import RunPlan
from rig.run.external import refuse_virtual_time
from rig.run.interfaces import DEFAULT_WAIT_CONTROLLER_S, Interfaces, parse_bind


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r}: seconds must be >= 0")
    return value


def add_interface_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "interfaces", "where the rig listens and who the controller is (docs/fat.md)"
    )
    group.add_argument(
        "--controller",
        choices=("rig", "external"),
        default=None,
        help="rig: the rig starts singulator-controller itself; external: it starts none "
        "and waits for one at its interfaces (a cabinet, a PLC); default: the scenario's "
        "`controller` (external when it says so)",
    )
    group.add_argument(
        "--gateway-bind",
        metavar="HOST:PORT",
        default="127.0.0.1:0",
        help="where the emulated BL20 listens (default 127.0.0.1 on a free port; a "
        "BL20's factory address is 192.168.1.254:502); any other than loopback is warned of",
    )
    group.add_argument(
        "--hub-bind",
        metavar="HOST:PORT",
        default="127.0.0.1:0",
        help="where the rig's CAN hub (socketcand protocol) listens (default 127.0.0.1, a "
        "free port); any other than loopback is warned of",
    )
    group.add_argument(
        "--can",
        metavar="INTERFACE:CHANNEL",
        default=None,
        help="put the emulated drives on this python-can bus instead of the hub: "
        "socketcan:can0, pcan:PCAN_USBBUS1, kvaser:0, socketcand:HOST:PORT, virtual:NAME",
    )
    group.add_argument(
        "--wait-controller",
        metavar="S",
        type=_seconds,
        default=DEFAULT_WAIT_CONTROLLER_S,
        help="external: how long to wait for the controller to come up before the run "
        f"ends without starting (default {DEFAULT_WAIT_CONTROLLER_S:g} s)",
    )
    group.add_argument(
        "--start-after",
        metavar="S",
        type=_seconds,
        default=None,
        help="external: start the run S seconds after the rig is ready (the operator's "
        "time), not the moment the controller is seen up; on a terminal, Enter starts it "
        "at once",
    )


def interfaces_from(args: argparse.Namespace) -> Interfaces:
    """The interfaces the command line asks for (the controller decided per plan).
    Raises RigError for an address or a CAN spec that does not parse."""
    return Interfaces(
        gateway=parse_bind(args.gateway_bind, option="--gateway-bind"),
        hub=parse_bind(args.hub_bind, option="--hub-bind"),
        can=None if args.can is None else parse_can_spec(args.can),
        wait_controller_s=args.wait_controller,
        start_after_s=args.start_after,
    )


def for_plan(interfaces: Interfaces, plan: RunPlan, args: argparse.Namespace) -> Interfaces:
    """The interfaces of one plan: external when ``--controller external`` says so, or
    the scenario does and the command line does not say otherwise. Raises RigError for
    virtual time with an external controller or another CAN bus."""
    chosen: str | None = args.controller
    external = plan.external_controller if chosen is None else chosen == "external"
    out = dataclasses.replace(interfaces, external=external)
    refuse_virtual_time(plan_name=plan.name, virtual=plan.time.value == "virtual", interfaces=out)
    return out


def checked(plans: list[RunPlan], args: argparse.Namespace) -> list[Interfaces]:
    """Every plan's interfaces, checked before anything starts, and the warnings of
    listeners beyond loopback printed once."""
    interfaces = interfaces_from(args)
    each = [for_plan(interfaces, plan, args) for plan in plans]
    for line in interfaces.warnings():
        print(f"hilrig: {line}", file=sys.stderr)
    return each
