"""Two separate processes on python-can's stock socketcand interface, through the hub."""

from __future__ import annotations

import json

from tests.canbus.conftest import HubHandle, Peer, python_peer

COUNT = 10_000  # 2 s at 5,000 frames/s: bounded in count
RATE_HZ = 5000.0


def test_two_processes_exchange_5000_frames_per_s_in_order_without_loss(hub: HubHandle) -> None:
    port = str(hub.port)
    receiver = Peer(
        python_peer(
            "tests.canbus.peers",
            "receive",
            "--port",
            port,
            "--count",
            str(COUNT),
            "--timeout-s",
            "60",
        )
    )
    try:
        sender = Peer(
            python_peer(
                "tests.canbus.peers",
                "send",
                "--port",
                port,
                "--count",
                str(COUNT),
                "--rate-hz",
                str(RATE_HZ),
            )
        )
        try:
            # Bounded in time: 2 s of sending; 60 s covers a badly loaded 2-core machine.
            code, out, err = sender.wait(timeout_s=60.0)
        finally:
            sender.stop()
        assert code == 0, err
        sent = json.loads(out.strip().splitlines()[-1])
        code, out, err = receiver.wait(timeout_s=90.0)
    finally:
        receiver.stop()
    assert code == 0, err
    got = json.loads(out.strip().splitlines()[-1])
    assert sent["sent"] == COUNT
    # The offered rate really was the design rate: the sender paces on a schedule and
    # only catches up in bursts when descheduled; 95 % allows for the start-up ramp.
    assert sent["rate_hz"] >= 0.95 * RATE_HZ
    assert got["received"] == COUNT
    assert got["first_bad"] is None
    assert got["hub_timestamps_monotonic"] is True
    stats = hub.call(lambda: hub.hub.stats)
    assert stats.frames_received == COUNT
    assert stats.frames_dropped == 0
