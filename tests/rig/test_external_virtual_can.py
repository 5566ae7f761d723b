"""A whole run with the drives on python-can's ``virtual`` bus (``--can virtual:NAME``)
and the production controller on that bus: the virtual bus lives in one process, so
the controller's runtime runs on a thread of the test's process, started from the
run folder's controller.yaml as an external controller would be. The run reaches its
end, and the interfaces' record (can.jsonl, can.asc from the drives' own path) holds
the controller's triggers, from which the evaluation judges as always.

The verdicts here are about the path, not about real-time figures: the rig and the
controller share one interpreter (its lock) on a loaded 2-core machine."""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path

import can
import pytest

from controller.clock import MonotonicClock
from controller.config import load_config
from controller.drives import DriveBus
from controller.eventlog import EventLog
from controller.modbus_io import GatewayClient
from controller.runtime import ControllerRuntime
from emulators.canbus.bus_attachment import parse_can_spec
from rig.evaluate.evaluate import evaluate
from rig.plan.plan import load_plan
from rig.run.interfaces import Interfaces
from rig.run.runner import RunResult, run_plan_blocking
from tests.rig.external_helpers import ROOT, WAITING

SCENARIO = ROOT / "scenarios" / "real_time" / "example3_real_time.yaml"


@pytest.mark.realtime
def test_a_run_with_the_drives_and_the_controller_on_the_virtual_bus(
    tmp_path: Path, fmu_path: Path
) -> None:
    out = tmp_path / "run"
    spec = parse_can_spec(f"virtual:rig-{uuid.uuid4().hex}")
    plan = load_plan(SCENARIO)
    result: list[RunResult | BaseException] = []

    def rig() -> None:
        try:
            interfaces = Interfaces(external=True, can=spec, wait_controller_s=60.0)
            result.append(run_plan_blocking(plan, out=out, progress=False, interfaces=interfaces))
        except BaseException as exc:  # handed to the test's thread
            result.append(exc)

    rig_thread = threading.Thread(target=rig, name="test-rig")
    rig_thread.start()
    runtime = None
    controller_thread = None
    try:
        deadline = time.monotonic() + 60.0
        events = out / "events.jsonl"
        while not (events.is_file() and WAITING in events.read_text(encoding="utf-8")):
            assert rig_thread.is_alive(), result
            assert time.monotonic() < deadline, "the rig did not wait for a controller"
            time.sleep(0.05)
        config = load_config(out / "controller.yaml")
        assert (config.can.interface, config.can.channel) == ("virtual", spec.channel)
        clock = MonotonicClock()
        drives = DriveBus(config=config.can, singulation=config.singulation, clock=clock)
        drives.open()
        runtime = ControllerRuntime(
            config=config,
            clock=clock,
            gateway=GatewayClient(gateway=config.gateway, station=config.station, clock=clock),
            drives=drives,
            log=EventLog(path=tmp_path / "controller.jsonl"),
        )
        controller_thread = threading.Thread(target=runtime.run, name="test-controller")
        controller_thread.start()
        rig_thread.join(timeout=240.0)
        assert not rig_thread.is_alive()
    finally:
        if runtime is not None:
            runtime.stop.set()
        if controller_thread is not None:
            controller_thread.join(timeout=30.0)
        rig_thread.join(timeout=60.0)
        if runtime is not None:
            runtime.log.close()
    assert len(result) == 1
    run = result[0]
    assert isinstance(run, RunResult), run
    assert run.complete, run.reason
    evaluation = evaluate(out)
    facts = evaluation.facts
    # the controller enabled the drives over the virtual bus and triggered the drum there
    assert len(facts.triggers_at_s) >= 3
    assert len(facts.presentations_at_s) >= 3
    with can.ASCReader(str(out / "can.asc")) as reader:
        ids = {m.arbitration_id for m in reader}
    assert {0x181, 0x182, 0x183, 0x201, 0x203}.issubset(ids)  # both sides of the bus
