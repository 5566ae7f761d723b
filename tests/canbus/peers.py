"""Bus peers run as separate processes by the tests: ``python -m tests.canbus.peers ...``.

Each joins the hub with python-can's stock socketcand interface, prints ``READY`` and
then a JSON result line on stdout. Frame payloads carry a 32-bit sequence number so
the receiver can check order and loss independently of the hub.
"""

from __future__ import annotations

import argparse
import itertools
import json
import struct
import sys
import time

import can

# After joining, the hub holds frames for a new client for join_settle_s (50 ms): wait
# well past it before saying READY, so the test's sender does not race the handshake.
SETTLE_S = 0.3


def _bus(port: int) -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")


def send(*, port: int, count: int, rate_hz: float, can_id: int) -> dict[str, float]:
    bus = _bus(port)
    try:
        time.sleep(SETTLE_S)
        print("READY sender", flush=True)
        start_s = time.perf_counter()
        for seq in range(count):
            due_s = start_s + seq / rate_hz
            while (ahead_s := due_s - time.perf_counter()) > 0.0:
                time.sleep(min(ahead_s, 0.001))
            bus.send(
                can.Message(
                    arbitration_id=can_id,
                    data=struct.pack("<I", seq) + b"\xa5\x5a\x00\xff",
                    is_extended_id=False,
                )
            )
        elapsed_s = time.perf_counter() - start_s
    finally:
        bus.shutdown()
    return {"sent": count, "elapsed_s": elapsed_s, "rate_hz": count / elapsed_s}


def receive(*, port: int, count: int, timeout_s: float, can_id: int) -> dict[str, object]:
    bus = _bus(port)
    received = 0
    first_bad: str | None = None
    timestamps: list[float] = []
    try:
        time.sleep(SETTLE_S)
        print("READY receiver", flush=True)
        deadline_s = time.monotonic() + timeout_s
        while received < count and time.monotonic() < deadline_s:
            message = bus.recv(timeout=0.5)
            if message is None:
                continue
            if message.arbitration_id != can_id:
                continue
            (seq,) = struct.unpack_from("<I", message.data)
            if first_bad is None and (
                seq != received or bytes(message.data[4:]) != b"\xa5\x5a\x00\xff"
            ):
                first_bad = f"frame {received}: seq {seq} data {bytes(message.data).hex()}"
            received += 1
            timestamps.append(message.timestamp)
    finally:
        bus.shutdown()
    ordered_stamps = all(b >= a for a, b in itertools.pairwise(timestamps))
    return {
        "received": received,
        "first_bad": first_bad,
        "hub_timestamps_monotonic": ordered_stamps,
    }


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("role", choices=["send", "receive"])
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--rate-hz", type=float, default=5000.0)
    parser.add_argument("--timeout-s", type=float, default=30.0)
    parser.add_argument("--can-id", type=lambda text: int(text, 0), default=0x123)
    args = parser.parse_args()
    if args.role == "send":
        result: dict[str, object] = dict(
            send(port=args.port, count=args.count, rate_hz=args.rate_hz, can_id=args.can_id)
        )
    else:
        result = receive(
            port=args.port, count=args.count, timeout_s=args.timeout_s, can_id=args.can_id
        )
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
