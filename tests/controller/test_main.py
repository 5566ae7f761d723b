"""The console script: --check-config, bad configs, and clean shutdown on SIGTERM/SIGINT
of a real subprocess polling a real Modbus server on 127.0.0.1."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from controller.config import PACKAGED_PLANT_CONFIG, with_endpoints
from controller.main import main
from tests.controller.fakes import GatewayServer
from tests.controller.helpers import image, plant_config

REPO = Path(__file__).resolve().parents[2]


def test_check_config_accepts_plant_yaml(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--config", str(PACKAGED_PLANT_CONFIG), "--check-config"]) == 0
    out = capsys.readouterr().out
    assert "config OK" in out
    assert "192.168.1.254:502" in out  # printed, never contacted


def test_bad_config_exits_2_naming_file_line_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.yaml"
    text = PACKAGED_PLANT_CONFIG.read_text().replace("port: 502", "port: 99999")
    path.write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), start=1) if "port: 99999" in t)
    assert main(["--config", str(path), "--check-config"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:{line}: gateway.port:" in err


@pytest.fixture
def server() -> Iterator[GatewayServer]:
    srv = GatewayServer()
    srv.start()
    srv.inputs = image()
    try:
        yield srv
    finally:
        srv.stop()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_clean_shutdown_on_signal(server: GatewayServer, tmp_path: Path, signum: int) -> None:
    # No drives on this virtual bus: the controller runs in the safe state (drives
    # cannot be enabled) and keeps polling the gateway, which is what we observe.
    cfg = with_endpoints(
        plant_config(),
        gateway_host="127.0.0.1",
        gateway_port=server.port,
        can_interface="virtual",
        can_channel=f"main-{uuid.uuid4().hex}",
    )
    data = cfg.model_dump(mode="json")
    log_path = tmp_path / "events.jsonl"
    data["log"]["path"] = str(log_path)
    data["can"]["sdo_timeout_s"] = 0.05
    config_path = tmp_path / "controller.yaml"
    config_path.write_text(yaml.safe_dump(data))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller.main", "--config", str(config_path)],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        # 15 s for interpreter start-up and the first polls on a loaded machine
        deadline = time.monotonic() + 15.0
        while time.monotonic() < deadline and len(server.writes) < 5:
            time.sleep(0.05)
        assert len(server.writes) >= 5, "controller did not poll"
        assert server.writes[-1] & 0b1000  # safe-state lamp: no drives
        proc.send_signal(signum)
        code = proc.wait(timeout=15.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
        assert proc.stderr is not None
        proc.stderr.close()
    assert code == 0
    assert server.writes[-1] == 0  # outputs dropped on the way out
    events = [json.loads(line) for line in log_path.read_text().splitlines()]
    names = [e["event"] for e in events]
    assert "drives_start_failed" in names
    assert {"event": "signal", "signal": signal.Signals(signum).name}.items() <= next(
        e for e in events if e["event"] == "signal"
    ).items()
    assert names[-1] == "controller_stopped"


def loopback_config(tmp_path: Path, *, port: int, can_interface: str, can_channel: str) -> Path:
    cfg = with_endpoints(
        plant_config(),
        gateway_host="127.0.0.1",
        gateway_port=port,
        can_interface=can_interface,
        can_channel=can_channel,
    )
    data = cfg.model_dump(mode="json")
    data["log"]["path"] = str(tmp_path / "events.jsonl")
    data["can"]["sdo_timeout_s"] = 0.05
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_max_cycles_runs_that_many_polls_and_stops(server: GatewayServer, tmp_path: Path) -> None:
    path = loopback_config(
        tmp_path,
        port=server.port,
        can_interface="virtual",
        can_channel=f"cycles-{uuid.uuid4().hex}",
    )
    handler_before = signal.getsignal(signal.SIGINT)
    assert main(["--config", str(path), "--max-cycles", "5"]) == 0
    assert signal.getsignal(signal.SIGINT) is handler_before  # restored
    # 5 polls, each writing the output word, plus the final 0 at shutdown
    assert len(server.writes) == 6
    assert server.writes[-1] == 0
    stopped = json.loads((tmp_path / "events.jsonl").read_text().splitlines()[-1])
    assert stopped["event"] == "controller_stopped"
    assert stopped["cycles"] == 5


def test_missing_can_interface_exits_3_before_any_gateway_traffic(
    server: GatewayServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = loopback_config(
        tmp_path, port=server.port, can_interface="socketcan", can_channel="nosuchcan0"
    )
    assert main(["--config", str(path)]) == 3
    assert "cannot open CAN socketcan:nosuchcan0" in capsys.readouterr().err
    assert server.requests == 0


def test_a_served_clock_that_cannot_connect_exits_3(
    server: GatewayServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = loopback_config(
        tmp_path,
        port=server.port,
        can_interface="virtual",
        can_channel=f"clock-{uuid.uuid4().hex}",
    )
    with socket.create_server(("127.0.0.1", 0)) as probe:
        dead_port = probe.getsockname()[1]  # nothing listens there once closed
    data = yaml.safe_load(path.read_text())
    data["clock"] = {"kind": "served", "port": dead_port, "connect_timeout_s": 1.0}
    path.write_text(yaml.safe_dump(data))
    assert main(["--config", str(path)]) == 3
    err = capsys.readouterr().err
    assert f"time service 127.0.0.1:{dead_port}: cannot connect" in err
    assert server.requests == 0  # nothing started


class GrantingTimeService:
    """A time service that grants every wait at once: a sleep at its instant, a socket
    wait as readable at the current instant (the loopback server answers in well under
    the 30 ms of pymodbus' own read). Records what the controller sent."""

    def __init__(self, *, hang_up_after_waits: int | None = None) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.hang_up_after_waits = hang_up_after_waits
        self.messages: list[dict[str, Any]] = []
        self._thread = threading.Thread(target=self._serve, name="granting-time-service")
        self._thread.start()

    def _serve(self) -> None:
        self.listener.settimeout(15.0)  # a controller that never comes: end anyway
        try:
            conn, _ = self.listener.accept()
        except TimeoutError:
            return
        conn.settimeout(None)
        now_s = 0.0
        with conn, conn.makefile("rwb") as stream:
            for raw in stream:
                message = json.loads(raw)
                self.messages.append(message)
                reply: dict[str, Any] | None = None
                if message["op"] == "hello":
                    reply = {"op": "time", "t": now_s, "expect_can": 0}
                elif message["op"] == "wait":
                    if message["seq"] == self.hang_up_after_waits:
                        return  # the rig goes away in the middle of the run
                    if message["sock"] is None:
                        now_s = max(now_s, message["until"])
                    readable = message["sock"] is not None
                    reply = {"op": "grant", "seq": message["seq"], "t": now_s, "expect_can": 0}
                    reply["readable"] = readable
                if reply is not None:
                    stream.write((json.dumps(reply) + "\n").encode())
                    stream.flush()

    def close(self) -> None:
        self._thread.join(15.0)
        self.listener.close()


def test_the_controller_runs_on_a_served_clock(server: GatewayServer, tmp_path: Path) -> None:
    service = GrantingTimeService()
    try:
        path = loopback_config(
            tmp_path,
            port=server.port,
            can_interface="virtual",
            can_channel=f"served-{uuid.uuid4().hex}",
        )
        data = yaml.safe_load(path.read_text())
        data["clock"] = {"kind": "served", "port": service.port}
        path.write_text(yaml.safe_dump(data))
        assert main(["--config", str(path), "--max-cycles", "5"]) == 0
    finally:
        service.close()
    assert len(server.writes) == 6  # 5 polls and the shutdown's 0, as on the wall clock
    ops = [m["op"] for m in service.messages]
    assert (ops[0], ops[1], ops[-1]) == ("hello", "ack", "bye")
    waits = [m for m in service.messages if m["op"] == "wait"]
    assert [m["seq"] for m in waits] == list(range(1, len(waits) + 1))
    # every Modbus answer was waited for on the clock, on the gateway connection
    socket_waits = [m for m in waits if m["sock"] is not None]
    assert len(socket_waits) >= 11  # 5 reads, 5 writes, the shutdown write (+ the claim)
    assert all(m["sock"].startswith("127.0.0.1:") for m in socket_waits)
    last = socket_waits[-1]
    assert last["counts"]["tcp"][last["sock"]]["sent"] > 0
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    stopped = events[-1]
    assert stopped["event"] == "controller_stopped"
    assert stopped["cycles"] == 5
    # virtual time, whatever the wall clock did meanwhile: the first poll at 0 waits
    # 0.05 s for the absent drives' SDO answer, the second starts at once at 0.05 (late
    # for its 0.04 slot), then 0.08, 0.12, 0.16; the shutdown waits for nothing but the
    # gateway, which answers within the same instant
    started = next(e for e in events if e["event"] == "drives_start_failed")
    assert started["at_s"] == 0.0
    assert stopped["at_s"] == pytest.approx(0.16, abs=1e-12)


def test_a_time_service_lost_in_the_run_ends_it_with_exit_4(
    server: GatewayServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    service = GrantingTimeService(hang_up_after_waits=20)
    try:
        path = loopback_config(
            tmp_path,
            port=server.port,
            can_interface="virtual",
            can_channel=f"lost-{uuid.uuid4().hex}",
        )
        data = yaml.safe_load(path.read_text())
        data["clock"] = {"kind": "served", "port": service.port}
        path.write_text(yaml.safe_dump(data))
        assert main(["--config", str(path)]) == 4
    finally:
        service.close()
    assert "time service 127.0.0.1:" in capsys.readouterr().err
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    names = [e["event"] for e in events]
    assert names[-2:] == ["controller_stopped", "run_failed"]  # the shutdown ran first
    assert "closed the connection (EOF)" in events[-1]["error"]
