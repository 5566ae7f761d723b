"""`hilrig run`: one compiled plan, closed loop, in real time.

One asyncio process holds the plant (locked to the monotonic clock), the gateway
emulator, the CAN hub and the three drive emulators; the production controller runs as
a subprocess with a config that differs from ``controller/config/plant.yaml`` only in its
endpoints (plus the scenario's explicit overrides, validated when the plan was compiled).

A run is four phases inside one exit stack, which closes everything it started in
reverse order and lets no error pass unseen:

- **set up**: files, hub, gateway server, drives, fault scheduler, the controller;
- **settle**: hold the plant at t = 0 until the controller is up at the interfaces (its
  first output-image write and all three drives OPERATION ENABLED), then ``settle_s``;
- **run**: plant time 0 is now; the ticker advances the plant to ``duration_s``;
- **stop**: the controller is stopped first (SIGTERM, by its PID), then the drives, the
  server, the hub, and the files are closed.

Files (docs/architecture.md "Runs, files and names") are written as the run goes, so a
run cut short leaves readable files and a ``run.json`` that says so.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import gc
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import yaml

from common.clock import Clock, MonotonicClock
from common.errors import RigError
from common.signals import SIGNALS
from controller.config import ClockConfig, ClockKind, ControllerConfig, with_endpoints
from emulators.bl20.gateway import Bl20Gateway
from emulators.bl20.modbus_server import Bl20ModbusServer
from emulators.canbus.asc_recorder import CanRecorder
from emulators.canbus.blf_recorder import BlfRecorder
from emulators.canbus.bus_attachment import AttachedBus, CanSpec
from emulators.canbus.cia402_drive import Cia402Drive, build_rig_drives
from emulators.canbus.cia402_state_machine import State402
from emulators.canbus.drive_host import DriveHost
from emulators.canbus.drive_roster import RIG_DRIVES
from emulators.canbus.hub import CanFrame, CanHub, HubConfig
from rig.faults.scheduler import FaultScheduler, FaultTargets
from rig.plan.plan import RunPlan
from rig.plan.scenario import TimeMode
from rig.plant.fmi import Plant, Value, fmu_guid
from rig.plant.locked import LockedPlant
from rig.plant.simulate import ensure_fmu
from rig.records.canopen import controlword_cob_ids
from rig.records.provenance import Provenance, provenance
from rig.records.schema import (
    CAN_FILE,
    CONTROLLER_CONNECTION,
    STOP_REQUESTED,
    RunInfo,
    gzip_file,
)
from rig.records.trace import ORIGIN_KEY, PROVENANCE_KEY, TraceRecorder
from rig.run import external
from rig.run.feed import StreamFeed
from rig.run.host_load import BusyProcesses
from rig.run.interfaces import RIG_DEFAULT, Interfaces
from rig.run.peers import peer_belongs_to
from rig.run.progress import Progress
from rig.run.taps import InterfaceTaps
from rig.run.virtual_time import (
    Grid,
    LoopClock,
    PeerCounts,
    TimeMaster,
    VirtualEventLoop,
    run_virtual,
    wall_timeout,
)

CONTROLLER_START_TIMEOUT_S = 30.0
CONTROLLER_STOP_TIMEOUT_S = 5.0
HUNG_CONTROLLER_STOP_TIMEOUT_S = 1.0  # a controller that stopped asking for time
# The plant ticker: truth record and input-filter feed between events (2 ms: a quarter
# of the 20 Hz filter's time constant; events get their own exact rows); the drives
# tick at the same period (docs/canbus.md).
TICK_S = 0.002
# How often the ticker pushes the recorded lines to the OS: a run killed at any
# instant loses at most this much of its interface record (a flush per line cost a
# system call per CAN frame, some 3,000 a second). In virtual time the period is of
# wall time (a crash happens in wall time; 0.05 s of plant time passes in a few
# milliseconds there, and each flush first writes the records queued for the
# controller's turns, rig.run.virtual_time.IdleWork).
FLUSH_EVERY_S = 0.05
ANALOG = tuple(s.fmu_variable for s in SIGNALS)
DEFAULT_CAN_BITRATE = 500_000  # the wire model's rate when neither scenario nor config sets one
STALE_FILES = (
    "trace.parquet",
    "trace.arrows",
    "metrics.json",
    "report.html",
    "can.blf",
    "can.jsonl.gz",
)


class RunError(RigError):
    """The run could not be set up or was cut short by the rig itself."""


@dataclass(kw_only=True)
class RunResult:
    out: Path
    complete: bool
    reason: str
    origin_clock_s: float | None
    controller_exit_code: int | None


def with_rig_endpoints(
    config: ControllerConfig,
    *,
    gateway_port: int,
    can_host: str,
    can_port: int,
    can_channel: str,
    time_service_port: int | None = None,
    gateway_host: str = "127.0.0.1",
    can: CanSpec | None = None,
) -> ControllerConfig:
    """The same config pointed at the rig: the gateway on 127.0.0.1 (or
    ``gateway_host``), CAN on the hub (or the python-can bus ``can``), and (virtual time)
    the clock served by the rig's time service."""
    clock = (
        None
        if time_service_port is None
        else ClockConfig(kind=ClockKind.SERVED, host="127.0.0.1", port=time_service_port)
    )
    return with_endpoints(
        config,
        gateway_host=gateway_host,
        gateway_port=gateway_port,
        can_interface="socketcand" if can is None else can.interface,
        can_channel=can_channel if can is None else can.channel,
        can_bitrate=None if can is None else config.can.bitrate,
        can_options={"host": can_host, "port": can_port} if can is None else dict(can.options),
        clock=clock,
    )


class _RunWires:
    """What the time master needs of this run's wires (rig.run.virtual_time.Wires): the
    hub's clients (``internal``: the drive host's connection; every other client is the
    controller's, watched), the drive host's counts and the gateway's byte counts."""

    def __init__(self, *, hub: CanHub, drives: DriveHost, server: Bl20ModbusServer) -> None:
        self.hub = hub
        self.drives = drives
        self.server = server
        self.internal = frozenset(hub.client_names)
        hub.watch(lambda name: name not in self.internal)
        hub.batch_watched()

    def in_flight(self, counts: PeerCounts | None) -> str | None:
        hub = self.hub
        if self.drives.frames_sent > sum(hub.frames_received_from(n) for n in self.internal):
            return "frames from the drives to the hub"
        if sum(hub.frames_written_to(n) for n in self.internal) > self.drives.frames_taken:
            return "frames from the hub to the drives"
        if counts is None:
            return None
        if counts.can_sent > hub.frames_received_from_watched():
            return "frames from the controller to the hub"
        for sock, sent in counts.tcp_sent.items():
            traffic = self.server.traffic.get(sock)
            if traffic is None or (not traffic.closed and traffic.received_bytes < sent):
                return f"bytes from the controller ({sock}) to the gateway"
        return None

    def readable(self, sock: str, read_bytes: int) -> bool:
        traffic = self.server.traffic.get(sock)
        return traffic is not None and (traffic.sent_bytes > read_bytes or traffic.closed)

    def frames_written(self) -> int:
        self.hub.flush_watched()
        return self.hub.watched_frames_written()


DRIVE_OUTPUTS = tuple(
    name
    for drive in RIG_DRIVES
    for name in (drive.axis.speed_output, drive.axis.position_output)
    if name is not None
)
"""The plant outputs the drives read (every drive tick): read together, once per instant."""


class _PlantPort:
    """The drives' view of the plant (emulators.canbus.drive_port.PlantPort) on the
    locked plant; the plant stays at t = 0 until the run starts.

    Two shortcuts, both exact for the plant FMU (its fmi2SetReal stores the value, its
    outputs change only in a step): an input is written only when its value differs
    from what this port last wrote (every drive commands its speed every tick, mostly
    the same; :meth:`forget_inputs` when someone else may have written the inputs), and
    the drives' outputs are read in one call per plant instant.
    """

    def __init__(self, locked: LockedPlant) -> None:
        self.locked = locked
        # inputs held by a drive_local_speed fault: the drive's own command is ignored
        self.overrides: dict[str, float] = {}
        self._written: dict[str, float] = {}
        self._outputs: dict[str, float] = {}
        self._outputs_at_s = math.nan

    def forget_inputs(self) -> None:
        """The plant's inputs may have been written by others: write the next ones."""
        self._written.clear()

    def override(self, node_id: int, speed_m_s: float | None) -> None:
        name = {1: "c1_speed_cmd_m_s", 2: "c2_speed_cmd_m_s"}[node_id]
        if speed_m_s is None:
            self.overrides.pop(name, None)
        else:
            self.overrides[name] = speed_m_s
            self._set(name, speed_m_s)

    def advance_to(self, *, t_s: float) -> None:
        if self.locked.started:
            self.locked.advance_to_now()

    def set_input(self, *, name: str, value: float) -> None:
        self._set(name, self.overrides.get(name, value))

    def _set(self, name: str, value: float) -> None:
        if self._written.get(name) == value:
            return  # the plant holds it already
        self._written[name] = value
        self._outputs_at_s = math.nan
        if self.locked.started:
            self.locked.set_inputs({name: value})
        else:
            self.locked.plant.set({name: value}, allow={"input"})

    def get_output(self, *, name: str) -> float:
        plant = self.locked.plant
        if plant.time_s != self._outputs_at_s or name not in self._outputs:
            names = DRIVE_OUTPUTS if name in DRIVE_OUTPUTS else (name,)
            self._outputs = {k: float(v) for k, v in plant.get(names).items()}
            self._outputs_at_s = plant.time_s
        return self._outputs[name]


def controller_command(config_path: Path) -> list[str]:
    """The production controller on the rig's config, through rig.run.child so that it
    dies with the rig."""
    script = shutil.which("singulator-controller")
    program = (
        [script, "--config", str(config_path)]
        if script
        else [sys.executable, "-m", "controller.main", "--config", str(config_path)]
    )
    return [sys.executable, "-m", "rig.run.child", "--", *program]


def _say(line: str) -> None:
    """A line for the person at the rig (standard error, as the run's other messages)."""
    print(line, file=sys.stderr, flush=True)


def _wall_time(epoch_s: float | None = None) -> str:
    """An epoch instant (default: now) as local ISO 8601 with its UTC offset."""
    at = datetime.fromtimestamp(time.time() if epoch_s is None else epoch_s).astimezone()
    return at.isoformat(timespec="milliseconds")


# What can.asc's stamps are in each time mode (its header says so; docs/scenarios.md,
# "can.asc").
ASC_STAMPS = {
    TimeMode.REAL: "time real: stamps are wall-clock instants (the rig's monotonic clock "
    "set to the epoch when the run started)",
    TimeMode.VIRTUAL: "time virtual: stamps are the run's wall-clock start plus virtual "
    "time, not the wall-clock instants the frames were carried at",
}


class _Run:
    """One run's parts, made in :meth:`set_up` and owned by the exit stack given there."""

    def __init__(
        self,
        plan: RunPlan,
        *,
        out: Path,
        clock: Clock,
        info: RunInfo,
        provenance: Provenance,
        epoch_offset_s: float,
        master: TimeMaster | None = None,
        interfaces: Interfaces = RIG_DEFAULT,
    ) -> None:
        self.plan = plan
        self.interfaces = interfaces
        # --controller external: who the controller's connections are (None: the rig's
        # own subprocess, told by its PID)
        self.external: external.ControllerConnections | None = None
        self.provenance = provenance
        self.epoch_offset_s = epoch_offset_s  # epoch = rig clock + this
        self.master = master  # virtual time: the time master (None: real time)
        self.grid: Grid | None = None  # virtual time: the drives' and the plant's ticks
        self.out = out
        self.clock = clock
        self.info = info
        self.taps = InterfaceTaps(out, clock=clock)
        self.gateway = Bl20Gateway(
            station=plan.station, start_at_s=clock.now_s(), on_output_change=self.taps.output_change
        )
        self.reason = "complete"
        self.controller_clients: set[str] = set()
        # the frames that carry the drum's controlword (looked up on every CAN frame)
        self._drum_ids = controlword_cob_ids(plan.controller.can.singulator_node_id)

    async def set_up(
        self,
        stack: contextlib.AsyncExitStack,
        *,
        fmu_path: Path,
        command: Callable[[Path], list[str]],
    ) -> None:
        """Start everything in order; each part's closing is pushed on ``stack`` as soon
        as it exists. In virtual time, time stands still until the controller is
        started (the rig's set-up waits on threads and handshakes)."""
        if self.master is None:
            await self._set_up(stack, fmu_path=fmu_path, command=command)
            return
        await self.master.start()
        stack.push_async_callback(self.master.close)
        with self.master.hold("setting up"):
            await self._set_up(stack, fmu_path=fmu_path, command=command)

    async def _set_up(
        self,
        stack: contextlib.AsyncExitStack,
        *,
        fmu_path: Path,
        command: Callable[[Path], list[str]],
    ) -> None:
        if self.plan.stream is not None:
            # after the taps have closed it (the stack runs this later): an hour of a
            # stream's bus record is gzipped, ten times smaller (docs/scenarios.md)
            stack.callback(gzip_file, self.out / CAN_FILE)
        stack.callback(self.taps.close)
        trace = TraceRecorder(
            self.out, flush_rows=250, metadata={PROVENANCE_KEY: self.provenance.to_json()}
        )
        stack.callback(trace.close)
        can_asc = self._can_recorder()
        stack.callback(can_asc.close)
        stack.callback(self._drain_records)  # before the files above close
        self._can_asc = can_asc
        self.plant = Plant(
            fmu_path, parameters=dict(self.plan.plant_parameters), inputs=self.plan.scenario.inputs
        )
        stack.callback(self.plant.close)
        trace.units.update(
            {"rig_time_s": "s", "plant_time_s": "s", **self.plant.units(self.plan.truth_columns)}
        )
        self.locked = LockedPlant(
            self.plant, clock=self.clock, tick_s=TICK_S, record=self.plan.truth_columns
        )
        self.hub = CanHub(
            clock=self.clock,
            config=HubConfig(host=self.interfaces.hub.host, port=self.interfaces.hub.port),
        )
        if self.master is not None:
            self.hub.model_wire(
                bitrate=self.plan.scenario.virtual_time.can_bitrate
                or self.plan.controller.can.bitrate
                or DEFAULT_CAN_BITRATE
            )
        await self._start_bus(stack, can_asc)
        self.feed_now()
        self.server = Bl20ModbusServer(
            gateway=self.gateway,
            clock=self.clock,
            host=self.interfaces.gateway.host,
            port=self.interfaces.gateway.port,
            before_request=self._before_request,
            recorder=self.taps.modbus_event,
            response_time_s=(
                self.plan.scenario.virtual_time.gateway_response_time_s if self.master else 0.0
            ),
        )
        await self.server.start()
        stack.push_async_callback(self.server.stop)
        port = _PlantPort(self.locked)
        self._port = port
        self._drives_host = await self._start_drives(stack, port)
        self.host_load = BusyProcesses(share_cpu_with=self._controller_pid)
        stack.callback(self.host_load.close)
        self.faults = self._fault_scheduler(port, {d.config.node_id: d for d in self.drives})
        self._trace = trace
        await self._start_controller(stack, command)

    async def _start_drives(self, stack: contextlib.AsyncExitStack, port: _PlantPort) -> DriveHost:
        """The three drives on the run's bus; in virtual time joined to the hub in this
        process (no socket, no thread) and ticked on the master's grid, the plant after
        them at each instant."""
        self.drives = build_rig_drives(plant=port, clock=self.clock)
        drives_host = DriveHost(
            bus_url=self.hub.url if self.attached is None else self.attached,
            drives=self.drives,
            clock=self.clock,
            tick_s=TICK_S,
            path=self.attached,
            local=self.hub if self.master is not None else None,
            ticked_by_owner=self.master is not None,
        )
        await drives_host.start()
        stack.push_async_callback(drives_host.close)
        if self.master is not None:
            self.grid = self.master.make_grid(TICK_S)
            self.grid.subscribe(drives_host.tick, on_error=drives_host.tick_failed)
            stack.callback(self.grid.unsubscribe, drives_host.tick)
            self.master.wires = _RunWires(hub=self.hub, drives=drives_host, server=self.server)
        return drives_host

    async def _start_bus(
        self, stack: contextlib.AsyncExitStack, can_asc: CanRecorder | BlfRecorder
    ) -> None:
        """The drives' bus with the run's taps: the hub, or with ``--can`` another
        python-can bus whose faults and record sit in the drives' own send and receive
        path (emulators/canbus/bus_attachment.py; no hub then)."""
        self.attached = (
            None
            if self.interfaces.can is None
            else AttachedBus(
                spec=self.interfaces.can, clock=self.clock, bitrate=self.plan.controller.can.bitrate
            )
        )
        bus = self.hub if self.attached is None else self.attached
        if self.attached is None:
            await self.hub.start()
            stack.push_async_callback(self.hub.close)
        else:
            stack.callback(self.attached.close)
        if self.master is None:
            bus.add_tap(can_asc)
            bus.add_tap(self.taps.can_frame)
        else:
            # virtual time: the records are written while the controller computes
            later = self.master.idle_work.put
            bus.add_tap(lambda frame: later(can_asc, frame))
            bus.add_tap(lambda frame: later(self.taps.can_frame, frame))
        bus.add_tap(self._truth_at_drum_frame)

    def _can_recorder(self) -> CanRecorder | BlfRecorder:
        """can.asc; for a stream, which may last an hour, can.blf (compressed)."""
        if self.plan.stream is not None:
            return BlfRecorder(path=self.out / "can.blf", epoch_offset_s=self.epoch_offset_s)
        return CanRecorder(
            path=self.out / "can.asc",
            epoch_offset_s=self.epoch_offset_s,
            notes=(
                f"conveyor-hil run of {self.plan.name}; hub clock = the rig clock",
                ASC_STAMPS[self.plan.time],
            ),
        )

    def _controller_pid(self) -> int | None:
        """The controller subprocess's PID once it is started (the host-load port's)."""
        proc = getattr(self, "proc", None)
        return None if proc is None else int(proc.pid)

    def _fault_scheduler(
        self, port: _PlantPort, drives: Mapping[int, Cia402Drive]
    ) -> FaultScheduler:
        def set_plant_inputs(values: Mapping[str, Value]) -> None:
            self.locked.set_inputs(values)
            port.forget_inputs()

        return FaultScheduler(
            self.plan.faults,
            targets=FaultTargets(
                gateway=self.gateway,
                protocol=self.server.faults,
                hub=self.hub if self.attached is None else self.attached,
                drives=drives,
                set_plant_inputs=set_plant_inputs,
                get_plant_inputs=self.locked.read,
                override_drive_speed=port.override,
                clock=self.clock,
                host=self.host_load,
                seed=self.plan.scenario.seed,
            ),
            on_switch=self.taps.fault,
        )

    async def _start_controller(
        self, stack: contextlib.AsyncExitStack, command: Callable[[Path], list[str]]
    ) -> None:
        config = with_rig_endpoints(
            self.plan.controller,
            gateway_port=self.server.port,
            can_host=external.connect_host(self.interfaces.hub),
            can_port=self.hub.port,
            can_channel=self.hub.url.channel,
            time_service_port=self.master.port if self.master is not None else None,
            gateway_host=external.connect_host(self.interfaces.gateway),
            can=self.interfaces.can,
        )
        config_path = self.out / "controller.yaml"
        config_path.write_text(yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False))
        if self.interfaces.external:
            self._await_external(stack, config, config_path)
            return
        log = stack.enter_context((self.out / "controller.log").open("wb"))
        argv = command(config_path)
        self.proc = await asyncio.create_subprocess_exec(
            *argv,
            stdin=asyncio.subprocess.DEVNULL,
            stdout=log,
            stderr=log,
            start_new_session=True,
        )
        stack.push_async_callback(self._stop_controller)
        if self.master is not None:
            master = self.master
            master.expect_controller(self.proc.pid)
            exited = asyncio.ensure_future(self.proc.wait())
            exited.add_done_callback(lambda _: master.controller_exited())
        self.taps.on_connect = self._gateway_connected
        self.taps.event("controller_started", pid=self.proc.pid, argv=argv)
        self.info.state = "waiting_for_controller"
        self.info.controller_pid = self.proc.pid
        self.info.write(self.out)

    def _await_external(
        self, stack: contextlib.AsyncExitStack, config: ControllerConfig, config_path: Path
    ) -> None:
        """--controller external: start none; tell where to connect (rig/run/external.py)."""
        station = self.plan.controller.station
        self.external = external.ControllerConnections(
            taps=self.taps,
            input_register=station.input_start_register,
            output_register=station.output_register,
            owned_by_rig=self.server.foreign_clients.__contains__,
        )
        self.controller_clients = self.external.clients  # the same set, filled as found
        self.taps.observers.append(self.external.observe)
        self.operator_key = external.OperatorKey()
        self.operator_key.open()
        stack.callback(self.operator_key.close)
        stack.push_async_callback(self._stop_external)
        external.announce(
            interfaces=self.interfaces, config=config, config_path=config_path, print_line=_say
        )
        self.taps.event(
            "waiting_for_external_controller",
            gateway=f"{config.gateway.host}:{config.gateway.port}",
            can=str(self.interfaces.can or self.hub.url),
        )
        self.info.state = "waiting_for_controller"
        self.info.write(self.out)

    async def _stop_external(self) -> None:
        """The run's end for a controller the rig did not start: nothing to signal;
        what it does from here on is not judged (as a spawned one's shutdown)."""
        self.taps.event(STOP_REQUESTED)

    # ---- the interfaces' hooks

    def _gateway_connected(self, client: str) -> None:
        """Find out off the loop whether a new gateway connection is the controller's:
        the kernel's tables tell (/proc, several ms on a busy machine: on the loop it
        delayed the connection's first answer past an 8 ms request timeout, and every
        reconnect again). In virtual time, time stands still until it is known."""
        if self.external is not None:
            return  # told by its polls and writes (rig/run/external.py)
        loop = asyncio.get_running_loop()
        hold = (
            self.master.hold(f"looking up the owner of {client}")
            if self.master is not None
            else contextlib.nullcontext()
        )
        hold.__enter__()
        lookup = loop.run_in_executor(
            None,
            functools.partial(
                peer_belongs_to, self.proc.pid, peer=client, server_port=self.server.port
            ),
        )

        def known(done: asyncio.Future[bool | None]) -> None:
            hold.__exit__(None, None, None)
            owner = None if done.cancelled() or done.exception() else done.result()
            self._owner_known(client, owner)

        lookup.add_done_callback(known)

    def _owner_known(self, client: str, owner: bool | None) -> None:
        """Record a gateway connection the controller holds (the kernel tells whose it
        is); where it cannot tell, the first connection after the controller started."""
        if owner is None and not self.controller_clients:
            self.controller_clients.add(client)
            self.taps.event(CONTROLLER_CONNECTION, client=client, by="first connection")
        elif owner:
            self.controller_clients.add(client)
            self.taps.event(CONTROLLER_CONNECTION, client=client, by="process")

    @property
    def controller_writes(self) -> int:
        return sum(self.taps.writes_by_client[c] for c in self.controller_clients)

    def feed_now(self) -> None:
        values = self.plant.get(list(ANALOG))
        self.gateway.feed(values={k: float(v) for k, v in values.items()}, at_s=self.clock.now_s())

    def _before_request(self, now_s: float) -> None:
        # a truth row at the instant of the request (the row's hook feeds the gateway)
        if self.locked.started and self.locked.on_row is not None:
            self.locked.record_now()
        else:
            self.feed_now()

    def _truth_at_drum_frame(self, frame: CanFrame) -> None:
        # the trigger is read at the drum's controlword frames: truth exactly there
        if frame.can_id in self._drum_ids:
            self.locked.record_now()

    # ---- the phases

    async def settle(self, show: Progress) -> None:
        """Hold the plant at t = 0 until the controller is up, then ``settle_s`` more.
        Raises RunError when the controller exits or does not come up in time."""
        if self.external is not None:
            why = await external.wait_for_start(
                interfaces=self.interfaces,
                connections=self.external,
                drives_enabled=self._drives_not_enabled,
                now_s=self.clock.now_s,
                hold=self._hold,
                show=show,
                key=self.operator_key,
                out=self.out,
                print_line=_say,
            )
            self.taps.event("controller_up", by=why)
            await self._settle_still(show)
            return
        deadline_s = self.clock.now_s() + CONTROLLER_START_TIMEOUT_S
        while not self._controller_up():
            if self.clock.now_s() > deadline_s:
                raise RunError(
                    f"the controller did not come up within {CONTROLLER_START_TIMEOUT_S:.0f} s "
                    f"(drives: {[d.state.name for d in self.drives]}, output writes: "
                    f"{self.controller_writes}); see {self.out / 'controller.log'}"
                )
            await self._hold(show, "waiting for the controller")
        self.taps.event("controller_up")
        await self._settle_still(show)

    async def _settle_still(self, show: Progress) -> None:
        settle_until_s = self.clock.now_s() + self.plan.scenario.settle_s
        while self.clock.now_s() < settle_until_s:
            await self._hold(show, "settling")

    def _drives_not_enabled(self) -> list[str]:
        return [d.config.name for d in self.drives if d.state is not State402.OPERATION_ENABLED]

    def _controller_up(self) -> bool:
        if self.master is not None and self.master.hang is not None:
            raise RunError(self.master.hang)
        if self.proc.returncode is not None:
            raise RunError(
                f"the controller exited with code {self.proc.returncode} before it "
                f"came up; see {self.out / 'controller.log'}"
            )
        enabled = all(d.state is State402.OPERATION_ENABLED for d in self.drives)
        return enabled and self.controller_writes > 0

    async def _hold(self, show: Progress, phase: str) -> None:
        self.feed_now()
        show.show(plant_time_s=0.0, phase=phase)
        self._drain_records()
        self.taps.flush()
        await asyncio.sleep(0.01)

    async def run(self, show: Progress) -> None:
        """Plant time 0 now; tick to ``duration_s`` unless the controller exits first.

        In virtual time plant time 0 is a grid instant after the drives ticked there:
        this one if the settling ended on one (it ends on the 10 ms of its holds), else
        the next, then ``virtual_time.origin_delay_ticks`` ticks later; from then on the
        plant ticks on the same grid, after the drives at each instant
        (rig.run.virtual_time.Grid)."""
        if self.grid is not None:
            await self._to_origin_instant(self.grid)
        self.locked.start()
        origin_clock_s = self.locked.origin_clock_s
        self.info.state = "running"
        self.info.origin_clock_s = origin_clock_s
        self.info.origin_epoch_s = origin_clock_s + self.epoch_offset_s
        self.info.write(self.out)
        self._can_asc.mark_origin(clock_s=origin_clock_s)
        self._trace.set_metadata(
            ORIGIN_KEY, {"clock_s": origin_clock_s, "epoch_s": self.info.origin_epoch_s}
        )
        self.taps.event("origin", plant_time_s=0.0)
        self._next_flush_s = 0.0
        self._walks = list(self.plan.walks)
        self._feed = (
            StreamFeed(self.plan, out=self.out, origin_clock_s=origin_clock_s)
            if self.plan.stream is not None
            else None
        )
        self.locked.on_row = self._on_row
        stop = asyncio.Event()
        until_s = self.plan.scenario.duration_s
        ticker: asyncio.Future[None] = (
            asyncio.create_task(self.locked.run_ticker(stop, until_s=until_s))
            if self.grid is None
            else self._grid_ticker(self.grid, stop, until_s=until_s)
        )
        started_wall_s = time.monotonic()
        started_cpu = self._cpu_s()
        try:
            while not ticker.done():
                if self.external is None and self.proc.returncode is not None:
                    self.reason = f"controller exited early with code {self.proc.returncode}"
                    break
                if self.master is not None and self.master.hang is not None:
                    raise RunError(self.master.hang)
                show.show(
                    plant_time_s=self.plant.time_s,
                    phase="running",
                    extra=f"polls {self.taps.requests}",
                )
                # woken at once when the ticker ends: the stop follows the run's last
                # instant, not up to 50 ms of the controller running on after it
                await asyncio.wait({ticker}, timeout=0.05)
        finally:
            stop.set()
            try:
                await ticker  # re-raises a plant error
            finally:
                # the truth covers the run: rows at the controller's shutdown (whose
                # instant follows a signal) would make two equal runs' tables differ
                self.locked.on_row = None
                if self._feed is not None:
                    self._feed.close()
        show.end()
        self._note_run_figures(started_wall_s=started_wall_s, started_cpu=started_cpu)

    def _note_run_figures(self, *, started_wall_s: float, started_cpu: dict[str, float]) -> None:
        """run.json's figures of the run phase: wall and CPU seconds, the real-time
        factor, virtual time's counts, the plant's health, the bus's counts."""
        wall_s = time.monotonic() - started_wall_s
        self.info.cpu_s = {k: v - started_cpu.get(k, 0.0) for k, v in self._cpu_s().items()}
        self.info.wall_s = wall_s
        self.info.real_time_factor = self.plant.time_s / wall_s if wall_s > 0 else None
        if self.master is not None:
            self.info.virtual_time = {
                "grants": self.master.grants,
                "instants": self.master.instants,
                # records written in the controller's turns (the rest before a flush)
                "records_in_controller_turns": self.master.idle_work.done_idle,
            }
        self.info.health = self.locked.health.summary()
        self.info.drive_tick_overruns = self._drives_host.tick_overruns
        stats = self.hub.stats if self.attached is None else self.attached.stats
        self.info.hub = {
            "frames_delivered": stats.frames_delivered,
            "frames_dropped": stats.frames_dropped,
        }

    async def _to_origin_instant(self, grid: Grid) -> None:
        """Virtual time: on to plant time 0's grid instant (see :meth:`run`)."""
        if not grid.ticked_at(self.clock.now_s()):
            await grid.next_instant()
        for _ in range(self.plan.scenario.virtual_time.origin_delay_ticks):
            await grid.next_instant()

    def _grid_ticker(
        self, grid: Grid, stop: asyncio.Event, *, until_s: float
    ) -> asyncio.Future[None]:
        """The plant ticker on the grid (virtual time): what ``LockedPlant.run_ticker``
        does, a tick now (plant time 0) and then one at each grid instant, after the
        drives', until plant time reaches ``until_s`` or ``stop`` is set. The future is
        done then, or carries the error a tick raised."""
        done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        locked = self.locked

        def tick() -> None:
            locked.tick()
            if locked.plant.time_s >= until_s and not done.done():
                done.set_result(None)  # finished() below unsubscribes it

        def failed(exc: BaseException) -> None:
            if not done.done():
                done.set_exception(exc)

        try:
            tick()
        except Exception as exc:
            failed(exc)
        if done.done():
            return done
        grid.subscribe(tick, on_error=failed)
        stop_waiter = asyncio.ensure_future(stop.wait())

        def stopped(_: object) -> None:
            if not done.done():
                done.set_result(None)

        def finished(_: object) -> None:
            stop_waiter.cancel()
            grid.unsubscribe(tick)

        stop_waiter.add_done_callback(stopped)
        done.add_done_callback(finished)
        return done

    def _drain_records(self) -> None:
        """Write the records still queued for the controller's turns (virtual time)."""
        if self.master is not None:
            self.master.idle_work.drain()

    def _cpu_s(self) -> dict[str, float]:
        """CPU seconds (user + system) so far of the rig process (every thread) and of
        the controller process (from /proc; absent where it cannot be read)."""
        rig = os.times()
        cpu_s = {"rig": rig.user + rig.system}
        if self.external is not None:
            return cpu_s  # not the rig's process: its CPU is not the rig's to read
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rpartition(")")[2].split()
            ticks = os.sysconf("SC_CLK_TCK")
            cpu_s["controller"] = (int(fields[11]) + int(fields[12])) / ticks  # utime, stime
        return cpu_s

    def _on_row(self, row: dict[str, Value]) -> None:
        plant_time_s = float(row["plant_time_s"])
        if self.master is None:
            self._trace.append(row)
        else:
            # a row of its own (LockedPlant makes one per row), written while the
            # controller computes, as the frames' records are
            self.master.idle_work.put(self._trace.append, row)
        flush_clock_s = plant_time_s if self.master is None else time.monotonic()
        if flush_clock_s >= self._next_flush_s:
            self._drain_records()
            self.taps.flush()
            self._next_flush_s = flush_clock_s + FLUSH_EVERY_S
        self.gateway.feed(
            values={n: float(row[n]) for n in ANALOG},
            at_s=float(row["rig_time_s"]) + self.locked.origin_clock_s,
        )
        self.faults.poll(plant_time_s)
        while self._walks and self._walks[0][0] <= plant_time_s:
            self.plant.set(self._walks.pop(0)[1], allow={"input"})
            self._port.forget_inputs()
        if self._feed is not None:
            self._feed.on_row(row, self.plant)  # a stream's next birds into free slots

    async def _stop_controller(self) -> None:
        """SIGTERM the controller we started (by its PID), then SIGKILL if it lingers."""
        proc = self.proc
        if proc.returncode is None:
            # from here on, what the controller does is its shutdown (not judged)
            self.taps.event(STOP_REQUESTED)
            master = self.master
            if master is not None:
                master.stopping = True  # once the controller has gone, time stands still
            with contextlib.suppress(ProcessLookupError):  # it may end between the two
                proc.send_signal(signal.SIGTERM)
            hung = master is not None and master.hang is not None
            timeout_s = HUNG_CONTROLLER_STOP_TIMEOUT_S if hung else CONTROLLER_STOP_TIMEOUT_S
            try:
                # on the wall clock: virtual time may run ahead while it shuts down
                await wall_timeout(proc.wait(), timeout_s)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        self.info.controller_exit_code = proc.returncode


def _start_info(
    plan: RunPlan, *, clock: Clock, fmu_path: Path
) -> tuple[RunInfo, Provenance, float]:
    """run.json at the start, the run's provenance and the offset from the rig clock to
    the epoch (epoch = clock + offset). The rig clock is read against the
    wall clock here, once: can.asc's stamps and the origin's epoch follow from their
    difference (in virtual time: the wall-clock start plus virtual time)."""
    started_epoch_s = time.time()
    epoch_offset_s = started_epoch_s - clock.now_s()
    started = _wall_time(started_epoch_s)
    made = provenance(
        scenario=plan.name,
        scenario_file=plan.scenario_path,
        seed=plan.scenario.seed,
        time_mode=plan.time.value,
        fmu_path=fmu_path,
        fmu_guid=fmu_guid(fmu_path),
        started_wall_time=started,
    )
    info = RunInfo(
        scenario=plan.name,
        scenario_path=str(plan.scenario_path),
        pid=os.getpid(),
        started_wall_time=started,
        time=plan.time.value,
        clock_epoch_offset_s=epoch_offset_s,
        provenance=made.to_json(),
    )
    return info, made, epoch_offset_s


async def run_plan(
    plan: RunPlan,
    *,
    out: Path,
    clock: Clock | None = None,
    progress: bool = True,
    command: Callable[[Path], list[str]] = controller_command,
    interfaces: Interfaces = RIG_DEFAULT,
) -> RunResult:
    """Run ``plan`` closed loop and write its files to ``out``. Evaluation is separate
    (:mod:`rig.evaluate`). Raises RunError (or another RigError) when the run cannot be
    set up; run.json says how far it got in every case. ``interfaces``: where the
    gateway and the bus are and whether the rig starts the controller
    (rig/run/interfaces.py)."""
    external.refuse_virtual_time(
        plan_name=plan.name, virtual=plan.time is TimeMode.VIRTUAL, interfaces=interfaces
    )
    loop = asyncio.get_running_loop()
    master = loop.master if isinstance(loop, VirtualEventLoop) else None
    if (plan.time is TimeMode.VIRTUAL) != (master is not None):
        raise RunError(
            f"{plan.name}: a {plan.time.value}-time plan needs "
            + ("run_plan_blocking or a VirtualEventLoop" if master is None else "a real-time loop")
        )
    clock = clock or (LoopClock(loop) if master is not None else MonotonicClock())
    out.mkdir(parents=True, exist_ok=True)
    for stale in STALE_FILES:
        (out / stale).unlink(missing_ok=True)
    fmu_path = ensure_fmu()
    info, made, epoch_offset_s = _start_info(plan, clock=clock, fmu_path=fmu_path)
    info.write(out)
    plan.write(out)  # the evaluation and `hilrig report` read the plan back from here
    run = _Run(
        plan,
        out=out,
        clock=clock,
        info=info,
        provenance=made,
        epoch_offset_s=epoch_offset_s,
        master=master,
        interfaces=interfaces,
    )
    show = Progress(duration_s=plan.scenario.duration_s, enabled=progress)
    try:
        async with contextlib.AsyncExitStack() as stack:
            await run.set_up(stack, fmu_path=fmu_path, command=command)
            await run.settle(show)
            await run.run(show)
    except (KeyboardInterrupt, asyncio.CancelledError):
        run.reason = "interrupted"
        raise
    except RigError as exc:
        run.reason = str(exc)
        raise
    finally:
        info.complete = run.reason == "complete"
        info.state = "complete" if info.complete else "cut_short"
        info.reason = run.reason
        info.ended_wall_time = _wall_time()
        info.write(out)
    return RunResult(
        out=out,
        complete=info.complete,
        reason=run.reason,
        origin_clock_s=info.origin_clock_s,
        controller_exit_code=info.controller_exit_code,
    )


def run_plan_blocking(
    plan: RunPlan,
    *,
    out: Path,
    progress: bool = True,
    command: Callable[[Path], list[str]] = controller_command,
    interfaces: Interfaces = RIG_DEFAULT,
) -> RunResult:
    """:func:`run_plan` on a loop of its own: a real-time one, or (``plan.time`` virtual)
    a :class:`~rig.run.virtual_time.VirtualEventLoop` whose time master is the rig."""
    external.refuse_virtual_time(
        plan_name=plan.name, virtual=plan.time is TimeMode.VIRTUAL, interfaces=interfaces
    )
    if plan.time is TimeMode.VIRTUAL:
        return run_virtual(
            lambda master: run_plan(
                plan, out=out, progress=progress, command=command, interfaces=interfaces
            )
        )
    with _no_full_collections():
        return asyncio.run(
            run_plan(plan, out=out, progress=progress, command=command, interfaces=interfaces)
        )


@contextlib.contextmanager
def _no_full_collections() -> Iterator[None]:
    """A real-time run without the long pauses of Python's cyclic garbage collector.

    A process that has run other plans before (a FAT suite, pytest's scenario suite)
    holds their objects, and a full collection scans them all. A real-time run here, the
    fifth in its pytest process, had the gateway answer one request 190 ms late with no
    fault on (then the controller's safe state before its fault, and a failed verdict);
    a full collection is one pause that long. Everything alive at the start is collected
    once and frozen (``gc.freeze``: never scanned again), so the collections during the
    run see only what the run made; unfrozen at its end.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
