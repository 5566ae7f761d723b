"""--controller external: which connection is the controller's (the station's
one-writer rule), the refusals, the stated wait without a controller, and a run against
a controller started by hand on loopback beside a second writer."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from rig.cli.main import main
from rig.records.schema import ModbusRecord
from rig.run.external import (
    FOREIGN_WRITER,
    ControllerConnections,
    ExternalControllerError,
    OperatorKey,
    wait_for_start,
)
from rig.run.interfaces import Bind, Interfaces, parse_bind
from rig.run.progress import Progress
from tests.rig.external_helpers import ROOT, end, env, json_lines, start_rig, wait_for_endpoints

EXAMPLE3_REAL = ROOT / "scenarios" / "real_time" / "example3_real_time.yaml"
INPUT, OUTPUT = 0x0000, 0x0800


class _Events:
    def __init__(self) -> None:
        self.events: list[tuple[str, dict[str, Any]]] = []

    def event(self, kind: str, **detail: Any) -> None:
        self.events.append((kind, detail))


def _tracker(*, own: frozenset[str] = frozenset()) -> tuple[ControllerConnections, _Events]:
    taps = _Events()
    tracker = ControllerConnections(
        taps=taps,
        input_register=INPUT,
        output_register=OUTPUT,
        owned_by_rig=lambda peer: peer in own,
    )
    return tracker, taps


def _poll(client: str) -> ModbusRecord:
    return ModbusRecord(
        clock_s=0.0,
        kind="request",
        client=client,
        function_code=3,
        address=INPUT,
        count=10,
        response="ok",
    )


def _write(client: str, *, ok: bool = True, address: int = OUTPUT) -> ModbusRecord:
    return ModbusRecord(
        clock_s=0.0,
        kind="request",
        client=client,
        function_code=6,
        address=address,
        count=1,
        values=(4,),
        response="ok" if ok else "exception",
        exception_code=None if ok else 1,
    )


def _gone(client: str) -> ModbusRecord:
    return ModbusRecord(clock_s=0.0, kind="disconnect", client=client)


def test_the_first_to_poll_and_write_is_the_controller_and_a_second_writer_foreign() -> None:
    tracker, taps = _tracker()
    for record in (_poll("10.0.0.2:5000"), _write("10.0.0.2:5000")):
        tracker.observe(record)
    assert tracker.clients == {"10.0.0.2:5000"}
    # a second master polls and writes too, refused by the one-writer station: foreign
    tracker.observe(_poll("10.0.0.2:6000"))
    tracker.observe(_write("10.0.0.2:6000", ok=False))
    # one that writes without polling, on a station that lets it: foreign as well
    tracker.observe(_write("10.0.0.9:7000"))
    assert tracker.clients == {"10.0.0.2:5000"}
    assert tracker.foreign == {"10.0.0.2:6000", "10.0.0.9:7000"}
    foreign = [d for k, d in taps.events if k == FOREIGN_WRITER]
    assert [(d["client"], d["accepted"]) for d in foreign] == [
        ("10.0.0.2:6000", False),
        ("10.0.0.9:7000", True),
    ]
    # only the controller's polls count as its polls
    tracker.observe(_poll("10.0.0.2:6000"))
    tracker.observe(_poll("10.0.0.2:5000"))
    assert tracker.polls == 2


def test_a_reconnect_from_the_controllers_host_is_the_controller_and_another_host_is_not() -> None:
    tracker, _ = _tracker()
    for record in (_poll("10.0.0.2:5000"), _write("10.0.0.2:5000"), _gone("10.0.0.2:5000")):
        tracker.observe(record)
    # another host polls and writes while the controller is away: not the controller
    tracker.observe(_poll("10.0.0.7:1000"))
    tracker.observe(_write("10.0.0.7:1000"))
    # the controller reconnects and writes its outputs before it polls again
    tracker.observe(_write("10.0.0.2:5001"))
    tracker.observe(_poll("10.0.0.2:5001"))
    assert tracker.clients == {"10.0.0.2:5000", "10.0.0.2:5001"}
    assert tracker.foreign == {"10.0.0.7:1000"}
    # while it is open, another connection from its host is a second writer
    tracker.observe(_write("10.0.0.2:5002", ok=False))
    assert tracker.foreign == {"10.0.0.7:1000", "10.0.0.2:5002"}


def test_a_reconnect_refused_while_the_old_connection_was_open_is_the_controller_after() -> None:
    """Seen under load: the controller's new connection wrote before the gateway had
    seen its old one close, and the station refused it; once the old one is gone its
    accepted write makes it the controller's."""
    tracker, taps = _tracker()
    for record in (_poll("10.0.0.2:5000"), _write("10.0.0.2:5000")):
        tracker.observe(record)
    tracker.observe(_write("10.0.0.2:5001", ok=False))
    assert tracker.foreign == {"10.0.0.2:5001"}
    tracker.observe(_gone("10.0.0.2:5000"))
    tracker.observe(_poll("10.0.0.2:5001"))
    tracker.observe(_write("10.0.0.2:5001"))
    assert tracker.clients == {"10.0.0.2:5000", "10.0.0.2:5001"}
    assert tracker.polls == 2  # one on each
    kinds = [(k, d["client"]) for k, d in taps.events]
    assert kinds[-1] == ("controller_connection", "10.0.0.2:5001")


def test_a_write_without_a_poll_or_a_refused_write_does_not_make_a_controller() -> None:
    tracker, taps = _tracker()
    tracker.observe(_write("10.0.0.2:5000", ok=False))  # refused, nobody open: waiting
    tracker.observe(_write("10.0.0.2:5000", address=0x1130))  # not the output image
    assert not tracker.clients
    assert not tracker.foreign
    assert not taps.events
    tracker.observe(_write("10.0.0.3:5000"))  # accepted, but it never polled
    assert not tracker.clients
    assert tracker.foreign == {"10.0.0.3:5000"}


def test_the_rigs_own_connection_is_never_the_controller() -> None:
    tracker, _ = _tracker(own=frozenset({"127.0.0.1:4000"}))
    tracker.observe(_poll("127.0.0.1:4000"))
    tracker.observe(_write("127.0.0.1:4000"))
    assert not tracker.clients
    assert tracker.foreign == {"127.0.0.1:4000"}
    tracker.observe(_poll("127.0.0.1:4001"))
    tracker.observe(_write("127.0.0.1:4001"))
    assert tracker.clients == {"127.0.0.1:4001"}


def test_bind_addresses_parse_and_beyond_loopback_is_warned_of() -> None:
    assert parse_bind("192.168.1.254:502", option="--gateway-bind") == Bind(
        host="192.168.1.254", port=502
    )
    assert parse_bind("[::1]:0", option="--hub-bind") == Bind(host="::1", port=0)
    for bad in ("502", "host:", ":502", "h:70000"):
        with pytest.raises(Exception, match="HOST:PORT"):
            parse_bind(bad, option="--gateway-bind")
    assert Interfaces().warnings() == []
    lines = Interfaces(gateway=Bind(host="0.0.0.0", port=502)).warnings()
    assert len(lines) == 1
    assert "0.0.0.0:502" in lines[0]
    assert "not loopback" in lines[0]
    lines = Interfaces(hub=Bind(host="10.213.7.1", port=0)).warnings()
    assert len(lines) == 1
    assert "10.213.7.1:0" in lines[0]


def test_the_virtual_bus_is_refused_for_the_rigs_own_controller(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", str(EXAMPLE3_REAL), "--can", "virtual:x", "--dry-run"]) == 2
    assert "python-can's virtual bus lives inside one process" in capsys.readouterr().err


def test_the_cli_warns_of_a_bind_beyond_loopback(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "run",
            str(EXAMPLE3_REAL),
            "--dry-run",
            "--controller",
            "external",
            "--gateway-bind",
            "0.0.0.0:5020",
        ]
    )
    assert code == 0
    assert "warning: the gateway listens on 0.0.0.0:5020, not loopback" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--controller", "external"], "an external controller"),
        (["--can", "socketcan:can0"], "--can socketcan:can0"),
    ],
)
def test_virtual_time_is_refused_before_anything_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:
    out = tmp_path / "run"
    code = main(["run", str(EXAMPLE3_REAL), "--time", "virtual", "--out", str(out), *extra])
    assert code == 2
    err = capsys.readouterr().err
    assert "virtual time" in err
    assert says in err
    assert "--time real" in err
    assert not out.exists()


def test_a_scenario_that_says_external_is_refused_in_virtual_time_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = EXAMPLE3_REAL.read_text(encoding="utf-8").replace("time: real", "time: virtual")
    scenario = tmp_path / "ext.yaml"
    scenario.write_text(text + "controller: external\n", encoding="utf-8")
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 2
    assert "an external controller" in capsys.readouterr().err
    # the command line wins: --controller rig runs it as the rig's own (here: only listed)
    assert main(["run", str(scenario), "--controller", "rig", "--dry-run"]) == 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_without_a_controller_the_rig_ends_after_the_stated_wait_and_leaves_nothing(
    tmp_path: Path, fmu_path: Path
) -> None:
    out = tmp_path / "run"
    gateway_port, hub_port = _free_port(), _free_port()
    started = time.monotonic()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig.cli.main",
            "run",
            str(EXAMPLE3_REAL),
            "--out",
            str(out),
            "--controller",
            "external",
            "--wait-controller",
            "2",
            "--no-progress",
            "--gateway-bind",
            f"127.0.0.1:{gateway_port}",
            "--hub-bind",
            f"127.0.0.1:{hub_port}",
        ],
        capture_output=True,
        text=True,
        env=env(),
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    took_s = time.monotonic() - started
    # 1, as for a spawned controller that does not come up: nothing ran to be judged
    assert done.returncode == 1, done.stderr
    said = done.stdout + done.stderr
    assert "no external controller came up within 2 s (--wait-controller)" in said
    assert "nothing polled the gateway" in said
    assert f"Modbus TCP 127.0.0.1:{gateway_port}" in said  # the endpoints were printed
    assert took_s > 2.0
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert run["state"] == "cut_short"
    assert "no external controller" in run["reason"]
    assert (out / "controller.yaml").is_file()
    # no port left behind: both can be bound again at once
    for port in (gateway_port, hub_port):
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))
    # no process left behind that belongs to the run
    for pid in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError):
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            assert str(out).encode() not in cmdline, f"process {pid} outlived the rig"


def _modbus(sock: socket.socket, tid: int, pdu: bytes) -> bytes:
    sock.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + 1, 1) + pdu)
    head = sock.recv(7)
    _, _, length, _ = struct.unpack(">HHHB", head)
    return sock.recv(length - 1)


@pytest.mark.realtime
def test_a_run_against_a_controller_started_by_hand_with_a_second_writer(
    tmp_path: Path, fmu_path: Path
) -> None:
    """The production controller started by the test on loopback passes Example 3 in
    real time; a second master that polls and writes meanwhile is refused by the
    station (one writer) and recorded as a foreign writer, not taken for the
    controller, and its polls are not the controller's."""
    out = tmp_path / "run"
    rig = controller = None
    try:
        rig = start_rig(
            [
                str(EXAMPLE3_REAL),
                "--out",
                str(out),
                "--controller",
                "external",
                "--wait-controller",
                "60",
            ],
            log=tmp_path / "rig.log",
        )
        wait_for_endpoints(out, rig, timeout_s=60.0)
        with (tmp_path / "controller.log").open("wb") as log:
            controller = subprocess.Popen(
                [sys.executable, "-m", "controller.main", "--config", str(out / "controller.yaml")],
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env(),
                cwd=ROOT,
            )
        port = int(
            next(
                line.split(":")[1]
                for line in (out / "controller.yaml").read_text().splitlines()
                if line.strip().startswith("port:")
            )
        )
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not any(
            e["event"] == "controller_up" for e in json_lines(out / "events.jsonl")
        ):
            time.sleep(0.1)
        replies = []
        with socket.create_connection(("127.0.0.1", port), timeout=5.0) as second:
            second_client = f"127.0.0.1:{second.getsockname()[1]}"
            replies.append(_modbus(second, 1, struct.pack(">BHH", 3, INPUT, 10)))
            replies.append(_modbus(second, 2, struct.pack(">BHH", 6, OUTPUT, 0)))
        assert replies[0][0] == 3  # its poll is answered
        assert replies[1] == bytes([0x86, 0x01])  # its write refused: the controller holds it
        code = rig.wait(timeout=240.0)
        assert code == 0, (tmp_path / "rig.log").read_text(errors="replace")
    finally:
        end(controller)
        end(rig)
    events = json_lines(out / "events.jsonl")
    ours = [e for e in events if e["event"] == "controller_connection"]
    foreign = [e for e in events if e["event"] == FOREIGN_WRITER]
    # the controller's (one, or more if a slow answer made it reconnect), not the second's
    assert ours
    assert second_client not in {e["client"] for e in ours}
    theirs = [e for e in foreign if e["client"] == second_client]
    assert len(theirs) == 1
    assert theirs[0]["accepted"] is False
    assert theirs[0]["controller"] in {e["client"] for e in ours}


# ------------------------------------------------------------ when the run starts


class _Clock:
    def __init__(self) -> None:
        self.t_s = 0.0

    def now_s(self) -> float:
        return self.t_s


def _start(
    interfaces: Interfaces,
    tracker: ControllerConnections,
    *,
    enabled_at_s: float = 0.0,
    key_at_s: float | None = None,
) -> tuple[str, float, list[str]]:
    """wait_for_start on a clock that moves 0.1 s a hold; (why, when, printed lines)."""
    clock = _Clock()
    key = OperatorKey()
    said: list[str] = []

    async def hold(show: Progress, phase: str) -> None:
        del show, phase
        clock.t_s += 0.1
        if key_at_s is not None and clock.t_s >= key_at_s:
            key.pressed = True

    async def go() -> str:
        return await wait_for_start(
            interfaces=interfaces,
            connections=tracker,
            drives_enabled=lambda: [] if clock.t_s >= enabled_at_s else ["c1"],
            now_s=clock.now_s,
            hold=hold,
            show=Progress(duration_s=1.0, enabled=False),
            key=key,
            out=Path("RUN"),
            print_line=said.append,
        )

    why = asyncio.run(go())
    return why, clock.t_s, said


def _up() -> ControllerConnections:
    tracker, _ = _tracker()
    tracker.observe(_poll("10.0.0.2:5000"))
    tracker.observe(_write("10.0.0.2:5000"))
    return tracker


def test_the_run_starts_when_the_controller_is_up_or_when_the_operator_says() -> None:
    why, at_s, _ = _start(Interfaces(external=True), _up(), enabled_at_s=0.45)
    assert why == "the controller came up at the interfaces"
    assert at_s == pytest.approx(0.5)  # the first look after every drive was enabled
    # --start-after: not before its time, although the controller is up at once
    why, at_s, _ = _start(Interfaces(external=True, start_after_s=2.0), _up())
    assert why == "--start-after 2 s"
    assert at_s == pytest.approx(2.0)
    # a key press: at once, up or not
    why, at_s, _ = _start(Interfaces(external=True), _up(), enabled_at_s=99.0, key_at_s=0.3)
    assert why == "the operator's key press"
    assert at_s == pytest.approx(0.3)


def test_the_operator_cannot_start_a_run_nothing_polls() -> None:
    tracker, _ = _tracker()
    with pytest.raises(ExternalControllerError, match=r"within 3 s .*nothing polled") as err:
        _start(Interfaces(external=True, wait_controller_s=3.0, start_after_s=1.0), tracker)
    assert "RUN/controller.yaml" in str(err.value)


def test_the_wait_says_what_it_saw() -> None:
    tracker, _ = _tracker()
    tracker.observe(_poll("10.0.0.2:5000"))  # it polls, but never writes
    with pytest.raises(ExternalControllerError, match="a client polled, but none wrote"):
        _start(Interfaces(external=True, wait_controller_s=1.0), tracker)
    with pytest.raises(ExternalControllerError, match="drives not OPERATION ENABLED: c1"):
        _start(Interfaces(external=True, wait_controller_s=1.0), _up(), enabled_at_s=99.0)
