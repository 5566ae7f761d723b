"""`hilrig gateway`: serve a BL20 station on its own, fed by a static or scripted source.

For trying a PLC, a SCADA client or the controller against the emulator without the plant:

    hilrig gateway --port 5020                  (the default station)
    hilrig gateway --station emulators/bl20/stations/default.yaml --port 5020
    hilrig gateway --station default.yaml --port 5020 --set lah1_leading_mA=12.5
    hilrig gateway --station default.yaml --port 5020 --script demo.yaml

Binds 127.0.0.1 unless ``--host`` says otherwise. The script format (``steps`` with
``at_s`` and ``set`` / ``ramp``; ``faults``, the wiring and Modbus fault entries of a
scenario) is in docs/gateway.md. Digital output changes and fault switches are printed
as they happen.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from common.clock import Clock, MonotonicClock
from common.errors import RigError
from controller.config import line_of
from emulators.bl20.bl20_4do import DoChange
from emulators.bl20.gateway import Bl20Gateway
from emulators.bl20.modbus_faults import ProtocolFaults
from emulators.bl20.modbus_server import Bl20ModbusServer, ModbusServerError
from emulators.bl20.station import DEFAULT_STATION_PATH, PLANT_SIGNALS, load_station
from rig.faults.kinds import REGISTRY, Fault, kinds_in
from rig.faults.scheduler import FaultLogEntry, FaultScheduler
from rig.faults.targets import GROUP_TARGETS, FaultTargets, Group
from rig.plan.yaml_source import Loc, YamlValidationError, load_yaml, validate

DEFAULT_VALUES: Mapping[str, float] = {
    name: (12.0 if unit == "mA" else 5.0) for name, unit in PLANT_SIGNALS.items()
}
"""Static values of signals not given with --set: mid-scale, 12 mA or 5 V."""

STANDALONE_GROUPS: frozenset[Group] = frozenset({Group.WIRING, Group.MODBUS})
"""The fault groups the standalone gateway has ports for (:func:`standalone_targets`)."""


class GatewayCliError(RigError):
    """Bad arguments or script for `hilrig gateway`."""


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Ramp(_Strict):
    """Move ``signal`` linearly from its value at the step to ``to`` over ``over_s``."""

    signal: str
    to: float
    over_s: float = Field(gt=0.0)


class Step(_Strict):
    """One scripted step at ``at_s`` (s after start): plant values (mA or V by plant
    signal name) to ``set``, and a ``ramp``."""

    at_s: float = Field(ge=0.0)
    set: dict[str, float] = {}
    ramp: Ramp | None = None


class Script(_Strict):
    """A signal script: ``steps`` in time order, and ``faults``, the same entries as a
    scenario's (rig/faults/kinds.py; wiring and Modbus kinds only), on the script's time.
    ``repeat`` restarts both after ``period_s`` (default: 1 s after the last step, fault
    start or fault end). Fault ``i`` draws its random numbers from ``seed + i``."""

    steps: tuple[Step, ...] = ()
    faults: tuple[Fault, ...] = ()
    repeat: bool = False
    period_s: float | None = Field(default=None, gt=0.0)
    seed: int = 0

    def cycle_s(self) -> float | None:
        """The length of one cycle (s) with ``repeat``, else None."""
        if not self.repeat:
            return None
        if self.period_s is not None:
            return self.period_s
        instants = [step.at_s for step in self.steps]
        for fault in self.faults:
            instants += [fault.at_s] if fault.end_s is None else [fault.at_s, fault.end_s]
        return max(instants, default=0.0) + 1.0


def load_script(path: Path) -> Script:
    """Read and validate a signal script. Raises GatewayCliError, one line per problem
    as ``file:line: field: reason``."""
    try:
        data, lines = load_yaml(path)
        problems = _outdated_actions(data, lines, path) + _foreign_faults(data, lines, path)
        if problems:
            raise GatewayCliError("\n".join(problems))
        script = validate(Script, data, source=path, lines=lines)
    except YamlValidationError as exc:
        raise GatewayCliError(str(exc)) from exc
    problems = _unknown_signals(script, lines, path) + _outside_the_cycle(script, lines, path)
    if problems:
        raise GatewayCliError("\n".join(problems))
    return script


def _entries(data: Any, key: str) -> list[tuple[int, dict[str, Any]]]:
    """The mappings listed under ``key`` of the script's top level, with their index."""
    items = data.get(key) if isinstance(data, dict) else None
    if not isinstance(items, list):
        return []
    return [(i, item) for i, item in enumerate(items) if isinstance(item, dict)]


def _foreign_faults(data: Any, lines: dict[Loc, int], path: Path) -> list[str]:
    """Fault entries of a group the standalone gateway has no port for."""
    problems = []
    for i, entry in _entries(data, "faults"):
        kind = entry.get("kind")
        known = REGISTRY.get(kind) if isinstance(kind, str) else None
        if known is not None and known.group not in STANDALONE_GROUPS:
            problems.append(
                f"{path}:{line_of(lines, ('faults', i, 'kind'))}: faults[{i}].kind: "
                f"{known.name} acts on {GROUP_TARGETS[known.group]}, which hilrig gateway "
                "does not have: it serves the BL20 station alone, so a script takes the "
                f"wiring and Modbus kinds only ({', '.join(kinds_in(STANDALONE_GROUPS))})"
            )
    return problems


_OLD_PROTOCOL_KEYS: Mapping[str, tuple[str, str | None]] = {
    "delay_s": ("modbus_delay", "delay_s"),
    "drop_fraction": ("modbus_drop", "fraction"),
    "exception_code": ("modbus_exception", "code"),
    "offline_s": ("gateway_reboot", "offline_s"),
    "freeze_inputs": ("freeze_inputs", None),
    "reset_connections": ("modbus_reset", None),
}
"""Keys of the former ``protocol`` step action -> the fault kind and field now."""


def _outdated_actions(data: Any, lines: dict[Loc, int], path: Path) -> list[str]:
    """Steps with the former ``wiring`` / ``protocol`` actions, and what to write now."""
    problems = []
    for i, step in _entries(data, "steps"):
        for key in ("wiring", "protocol"):
            if key not in step:
                continue
            hint = (_wiring_hint if key == "wiring" else _protocol_hint)(
                step[key], step.get("at_s")
            )
            problems.append(
                f"{path}:{line_of(lines, ('steps', i, key))}: steps[{i}].{key}: wiring and "
                "protocol steps are gone; a script's faults are its faults list, entries as "
                f'in a scenario\'s faults (docs/gateway.md, "Signal scripts"): {hint}'
            )
    return problems


def _wiring_hint(old: Any, at_s: Any) -> str:
    if not isinstance(old, dict):
        return "use a wiring kind (wire_break, noise, ...)"
    signal = str(old.get("signal", "?")).removesuffix("_mA").removesuffix("_V")
    if old.get("fault") == "none":
        return f"instead of this step, give the fault it ended on {signal} a duration_s"
    kind = {"stuck": "stuck_signal"}.get(str(old.get("fault")), str(old.get("fault")))
    where = f"signals: [{signal}]" if kind == "noise" else f"signal: {signal}"
    kept = {"stuck_signal": ("value",), "noise": ("rms",), "offset": ("offset",)}.get(
        kind, ("rate_per_s", "mean_open_s", "mean_closed_s")
    )  # short_to_supply's value and every seed have no field now
    fields = "".join(f", {name}: {value}" for name, value in old.items() if name in kept)
    return (
        f"write {{kind: {kind}, {where}{fields}, at_s: {at_s}}} there (a fault's signal "
        "is named without its unit; duration_s ends it)"
    )


def _protocol_hint(old: Any, at_s: Any) -> str:
    if not isinstance(old, dict):
        return "use a Modbus kind (modbus_delay, gateway_reboot, ...)"
    hints = []
    for key, value in old.items():
        if key == "clear" or value in (None, False, 0):
            hints.append(f"instead of {key}: {value}, give the faults it ended a duration_s")
        elif key in _OLD_PROTOCOL_KEYS:
            kind, field = _OLD_PROTOCOL_KEYS[key]
            argument = "" if field is None else f", {field}: {value}"
            hints.append(f"write {{kind: {kind}{argument}, at_s: {at_s}}} there")
    return "; ".join(hints) or "use a Modbus kind (modbus_delay, gateway_reboot, ...)"


def _unknown_signals(script: Script, lines: dict[Loc, int], path: Path) -> list[str]:
    problems = []
    for i, step in enumerate(script.steps):
        named = [(name, ("set", name)) for name in step.set]
        if step.ramp is not None:
            named.append((step.ramp.signal, ("ramp", "signal")))
        for name, where in named:
            if name not in PLANT_SIGNALS:
                problems.append(
                    f"{path}:{line_of(lines, ('steps', i, *where))}: steps[{i}]: unknown "
                    f"signal {name!r} (plant signals: {', '.join(PLANT_SIGNALS)})"
                )
    return problems


def _outside_the_cycle(script: Script, lines: dict[Loc, int], path: Path) -> list[str]:
    """With ``repeat``, every fault must start and end within one cycle."""
    cycle_s = script.cycle_s()
    if cycle_s is None:
        return []
    problems = []
    for i, fault in enumerate(script.faults):
        end_s = fault.end_s
        if fault.at_s >= cycle_s or (end_s is not None and end_s > cycle_s):
            problems.append(
                f"{path}:{line_of(lines, ('faults', i))}: faults[{i}]: {fault.kind} from "
                f"{fault.at_s} s to {end_s if end_s is not None else 'the end'} s does not lie "
                f"within the cycle of period_s = {cycle_s} s (repeat: true; a fault without "
                "an end lasts to the end of its cycle)"
            )
    return problems


class SignalSource:
    """Plant values over time: static values, changed by an optional script.

    :meth:`values_at` gives every signal's value at ``t_s`` (s since start).
    """

    def __init__(self, *, static: Mapping[str, float], script: Script | None) -> None:
        self._static = dict(static)
        self._script = script
        self._cycle_s = None if script is None else script.cycle_s()

    def values_at(self, t_s: float) -> dict[str, float]:
        """Every plant signal's value at ``t_s`` (mA or V)."""
        values = dict(self._static)
        if self._script is None:
            return values
        local_s = t_s if self._cycle_s is None else t_s % self._cycle_s
        for step in self._script.steps:
            if step.at_s > local_s:
                break
            values.update(step.set)
            if step.ramp is not None:
                ramp = step.ramp
                start = values[ramp.signal]
                progress = min(1.0, (local_s - step.at_s) / ramp.over_s)
                values[ramp.signal] = start + (ramp.to - start) * progress
        return values


def standalone_targets(
    *,
    gateway: Bl20Gateway,
    protocol: ProtocolFaults,
    clock: Clock,
    seed: int = 0,
) -> FaultTargets:
    """What a script's faults act on here: the wiring (the station, on ``clock``'s time
    base, s) and the Modbus server's protocol faults; no bus, drives or plant. ``seed``:
    the script's."""
    return FaultTargets(gateway=gateway, protocol=protocol, clock=clock, seed=seed)


class ScriptFaults:
    """A script's faults on the script's time (s since start), through ``targets``.

    With ``repeat``, each cycle replays them shifted by the cycle's start; at a cycle's
    end the faults still on are switched off. Each switch goes to ``on_switch``.
    Raises FaultError, at construction, for a fault the targets cannot carry, and from
    :meth:`poll` for one the emulator refuses.
    """

    def __init__(
        self,
        *,
        script: Script,
        targets: FaultTargets,
        on_switch: Callable[[FaultLogEntry], None] | None = None,
    ) -> None:
        self._faults = script.faults
        self._cycle_s = script.cycle_s()
        self._targets = targets
        self._on_switch = on_switch
        self._cycle = 0
        self._scheduler = self._schedule(cycle=0)

    def _schedule(self, *, cycle: int) -> FaultScheduler:
        start_s = 0.0 if self._cycle_s is None else cycle * self._cycle_s
        faults = [f.model_copy(update={"at_s": f.at_s + start_s}) for f in self._faults]
        return FaultScheduler(faults, targets=self._targets, on_switch=self._on_switch)

    def poll(self, t_s: float) -> None:
        """Switch whatever is due at ``t_s`` (s since start)."""
        if self._cycle_s is not None and t_s >= (self._cycle + 1) * self._cycle_s:
            end_s = (self._cycle + 1) * self._cycle_s
            self._scheduler.poll(end_s)  # what ends with the cycle ends at its instant
            self._scheduler.finish(end_s)
            self._cycle = int(t_s // self._cycle_s)
            self._scheduler = self._schedule(cycle=self._cycle)
        self._scheduler.poll(t_s)


def _parse_set(items: list[str]) -> dict[str, float]:
    values: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in PLANT_SIGNALS:
            raise GatewayCliError(
                f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(PLANT_SIGNALS)}"
            )
        try:
            values[name] = float(text)
        except ValueError as exc:
            raise GatewayCliError(f"--set {item!r}: {text!r} is not a number") from exc
    return values


async def serve(
    *,
    station_path: Path,
    host: str,
    port: int,
    static: Mapping[str, float],
    script: Script | None,
    tick_s: float,
    duration_s: float | None,
    clock: Clock | None = None,
    out: Callable[[str], None] = print,
) -> None:
    """Run the standalone gateway until SIGINT/SIGTERM or ``duration_s``. Raises RigError."""
    station = load_station(station_path)
    clock = clock or MonotonicClock()
    t0_s = clock.now_s()

    def on_change(change: DoChange) -> None:
        out(
            f"do slot {change.slot} ch {change.channel} -> {int(change.value)} "
            f"at {change.at_s - t0_s:.3f} s"
        )

    gateway = Bl20Gateway(station=station, start_at_s=t0_s, on_output_change=on_change)
    source = SignalSource(static={**DEFAULT_VALUES, **static}, script=script)
    protocol = ProtocolFaults()
    gateway.feed(values=source.values_at(0.0), at_s=t0_s)

    def before_request(now_s: float) -> None:
        gateway.feed(values=source.values_at(now_s - t0_s), at_s=now_s)

    def on_switch(entry: FaultLogEntry) -> None:
        out(f"fault {entry.index} {entry.kind} {entry.action} at {entry.plant_time_s:.3f} s")

    server = Bl20ModbusServer(
        gateway=gateway,
        clock=clock,
        host=host,
        port=port,
        before_request=before_request,
        faults=protocol,
    )
    script = script or Script()
    faults = ScriptFaults(
        script=script,
        targets=standalone_targets(
            gateway=gateway, protocol=protocol, clock=clock, seed=script.seed
        ),
        on_switch=on_switch,
    )  # before serving: a fault the station cannot carry stops here
    try:
        await server.start()
    except ModbusServerError as exc:
        raise GatewayCliError(str(exc)) from exc
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    out(f"hilrig gateway: station {station.name!r} on {host}:{server.port}")
    try:
        while not stop.is_set():
            now_s = clock.now_s()
            t_s = now_s - t0_s
            if duration_s is not None and t_s >= duration_s:
                break
            faults.poll(t_s)
            gateway.feed(values=source.values_at(t_s), at_s=now_s)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=tick_s)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await server.stop()
    out("hilrig gateway: stopped")


def handler(args: argparse.Namespace) -> int:
    """Entry point of `hilrig gateway`."""
    script = load_script(Path(args.script)) if args.script else None
    asyncio.run(
        serve(
            station_path=Path(args.station),
            host=args.host,
            port=args.port,
            static=_parse_set(args.set or []),
            script=script,
            tick_s=args.tick_ms / 1000.0,
            duration_s=args.duration_s,
            out=lambda line: print(line, flush=True),
        )
    )
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the `gateway` subcommand to `hilrig`."""
    parser = subparsers.add_parser(
        "gateway",
        help="serve a BL20-PG-EN station over Modbus TCP (static or scripted signals)",
        description=sys.modules[__name__].__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--station",
        default=str(DEFAULT_STATION_PATH),
        help="station YAML file (default: the default station, emulators/bl20/stations/"
        "default.yaml)",
    )
    parser.add_argument("--port", type=int, required=True, help="TCP port; 0 picks a free one")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="static value of a plant signal, mA or V (repeatable); others mid-scale",
    )
    parser.add_argument("--script", help="signal script YAML (docs/gateway.md)")
    parser.add_argument(
        "--tick-ms", type=float, default=1.0, help="period of the signal ticker, ms (default 1)"
    )
    parser.add_argument(
        "--duration-s", type=float, default=None, help="stop after this many seconds"
    )
    parser.set_defaults(func=handler)
