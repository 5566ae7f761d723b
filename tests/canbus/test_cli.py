"""`hilrig canbus` and `hilrig drives` as a user runs them."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from rig.cli import main
from tests.canbus.conftest import Peer, python_peer
from tests.canbus.helpers import recv_all, stock_bus


def test_hilrig_canbus_serves_records_and_stops_on_sigterm(tmp_path: Path) -> None:
    record = tmp_path / "can.asc"
    hub = Peer(python_peer("rig.cli", "canbus", "--port", "0", "--record", str(record)))
    try:
        url = hub.ready_line.split()[1]
        assert url.startswith("socketcand://127.0.0.1:")
        assert url.endswith("/can0")
        port = int(url.rsplit(":", 1)[1].split("/")[0])
        with stock_bus(port) as a, stock_bus(port) as b:
            a.send(can.Message(arbitration_id=0x77, data=[1, 2], is_extended_id=False))
            assert len(recv_all(b, count=1, timeout_s=5.0)) == 1
    finally:
        _, err = hub.stop()
    assert hub.process.returncode == 0, err
    assert "frames received 1, delivered 1" in err
    with can.ASCReader(str(record)) as reader:
        assert [(m.arbitration_id, bytes(m.data)) for m in reader] == [(0x77, b"\x01\x02")]


@pytest.mark.parametrize(
    "argv",
    [
        ["canbus", "--duration-s", "-1"],
        ["canbus", "--port", "70000"],
        ["drives", "--bus", "tcp://127.0.0.1:5/can0"],
        ["drives", "--bus", "socketcand://127.0.0.1:5/can0", "--nodes", "1,7"],
        ["drives", "--bus", "socketcand://127.0.0.1:5/can0", "--nodes", "one"],
    ],
)
def test_bad_arguments_are_user_errors(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    assert "error:" in capsys.readouterr().err


def test_hilrig_canbus_on_a_taken_port_is_a_user_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    hub = Peer(python_peer("rig.cli", "canbus", "--port", "0"))
    try:
        port = hub.ready_line.split()[1].rsplit(":", 1)[1].split("/")[0]
        assert main(["canbus", "--port", port, "--duration-s", "0.1"]) == 2
        assert "cannot listen" in capsys.readouterr().err
    finally:
        hub.stop()
