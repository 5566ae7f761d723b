"""The time master on its own: the virtual loop's jumps, the protocol with a scripted
controller clock (a thread speaking docs/virtual-time.md's messages), socket
waits and the watchdog."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from typing import Any

import pytest

from rig.run import virtual_time
from rig.run.virtual_time import PeerCounts, TimeMaster, run_virtual, wall_timeout


class FakeWires:
    """Wires with a settable state (what is in flight, which sockets are readable)."""

    def __init__(self) -> None:
        self.written = 0
        self.flight: str | None = None
        self.readable_socks: set[str] = set()

    def in_flight(self, counts: PeerCounts | None) -> str | None:
        return self.flight

    def readable(self, sock: str, read_bytes: int) -> bool:
        return sock in self.readable_socks

    def frames_written(self) -> int:
        return self.written


class ScriptedClock:
    """The controller's side of the protocol, by hand, in a thread."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.file = self.sock.makefile("rwb")
        self.seen: list[dict[str, Any]] = []

    def send(self, **message: Any) -> None:
        self.file.write(json.dumps(message).encode() + b"\n")
        self.file.flush()

    def receive(self) -> dict[str, Any]:
        line = self.file.readline()
        assert line, "the master closed the time service"
        message: dict[str, Any] = json.loads(line)
        self.seen.append(message)
        return message

    def close(self) -> None:
        self.file.close()
        self.sock.close()


def test_time_jumps_to_the_next_timer_without_waiting() -> None:
    async def main(master: TimeMaster) -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        started = time.monotonic()
        await asyncio.sleep(3600.0)
        return loop.time(), time.monotonic() - started

    virtual_s, wall_s = run_virtual(main)
    assert virtual_s == pytest.approx(3600.0)
    assert wall_s < 1.0  # an hour of virtual time costs (almost) nothing


def test_timers_fire_in_order_at_their_instants() -> None:
    async def main(master: TimeMaster) -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        fired: list[tuple[str, float]] = []
        for name, at_s in (("c", 0.3), ("a", 0.1), ("b", 0.2)):
            loop.call_later(at_s, lambda n=name: fired.append((n, loop.time())))
        await asyncio.sleep(0.5)
        return fired

    fired = run_virtual(main)
    assert [n for n, _ in fired] == ["a", "b", "c"]
    assert [t for _, t in fired] == pytest.approx([0.1, 0.2, 0.3])


def _serve_one(master: TimeMaster, script: Any) -> Any:
    """Start the service, run ``script(clock)`` in a thread against it, return its result."""

    async def main(_: TimeMaster) -> Any:
        await master.start()
        result: dict[str, Any] = {}

        def body() -> None:
            clock = ScriptedClock(master.port)
            try:
                result["value"] = script(clock)
            except BaseException as exc:  # reported in the loop below
                result["error"] = exc
            finally:
                clock.close()

        with master.hold("connecting"):
            thread = threading.Thread(target=body, daemon=True)
            master.expect_controller(pid=0)
            thread.start()
        while thread.is_alive():
            await asyncio.sleep(0.01)
        await master.close()
        if "error" in result:
            raise result["error"]
        return result["value"]

    with asyncio.Runner(loop_factory=lambda: virtual_time.VirtualEventLoop(master)) as runner:
        return runner.run(main(master))


def test_a_sleeping_controller_is_granted_at_its_instant_and_time_waits_for_it() -> None:
    master = TimeMaster()
    master.wires = FakeWires()

    def script(clock: ScriptedClock) -> list[float]:
        clock.send(op="hello", pid=1)
        first = clock.receive()
        assert first["op"] == "time"
        assert first["t"] == 0.0
        clock.send(op="ack", counts={})
        granted = []
        for seq, until in enumerate((0.04, 0.08, 0.12), start=1):
            clock.send(op="wait", seq=seq, until=until, sock=None, counts={})
            grant = clock.receive()
            assert grant["op"] == "grant"
            assert grant["seq"] == seq
            granted.append(grant["t"])
            time.sleep(0.05)  # the controller computes: time must not move meanwhile
        clock.send(op="bye")
        return granted

    assert _serve_one(master, script) == pytest.approx([0.04, 0.08, 0.12])
    assert master.grants == 3


def test_a_socket_wait_ends_when_the_rig_has_written_or_at_its_deadline() -> None:
    master = TimeMaster()
    wires = FakeWires()
    master.wires = wires

    def script(clock: ScriptedClock) -> list[tuple[float, bool]]:
        clock.send(op="hello", pid=1)
        clock.receive()
        clock.send(op="ack", counts={})
        clock.send(op="wait", seq=1, until=0.030, sock="127.0.0.1:1", counts={})
        timeout = clock.receive()
        wires.readable_socks.add("127.0.0.1:1")
        clock.send(op="wait", seq=2, until=0.060, sock="127.0.0.1:1", counts={})
        answered = clock.receive()
        clock.send(op="bye")
        return [(m["t"], m["readable"]) for m in (timeout, answered)]

    (t_timeout, r_timeout), (t_answer, r_answer) = _serve_one(master, script)
    assert (t_timeout, r_timeout) == (pytest.approx(0.030), False)
    assert (t_answer, r_answer) == (pytest.approx(0.030), True)  # at once: data is there


def test_messages_in_flight_hold_time() -> None:
    master = TimeMaster()
    wires = FakeWires()
    wires.flight = "frames from the drives to the hub"
    master.wires = wires

    async def main(_: TimeMaster) -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        threading.Timer(0.3, lambda: setattr(wires, "flight", None)).start()
        started = time.monotonic()
        await asyncio.sleep(1.0)
        return loop.time(), time.monotonic() - started

    with asyncio.Runner(loop_factory=lambda: virtual_time.VirtualEventLoop(master)) as runner:
        virtual_s, wall_s = runner.run(main(master))
    assert virtual_s == pytest.approx(1.0)
    assert wall_s >= 0.25  # time stood still until the frames were taken in


def test_a_controller_that_stops_asking_for_time_is_named_by_the_watchdog(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(virtual_time, "WATCHDOG_S", 0.5)
    master = TimeMaster()
    wires = FakeWires()
    master.wires = wires

    def script(clock: ScriptedClock) -> str | None:
        clock.send(op="hello", pid=4242)
        clock.receive()
        clock.send(op="ack", counts={})
        deadline = time.monotonic() + 5.0
        while master.hang is None and time.monotonic() < deadline:
            time.sleep(0.05)  # a busy controller that never waits
        return master.hang

    hang = _serve_one(master, script)
    assert hang is not None
    assert "pid 4242" in hang
    assert "did not ask for time" in hang


def test_wall_timeout_runs_on_the_wall_clock() -> None:
    async def main(_: TimeMaster) -> float:
        loop = asyncio.get_running_loop()
        never: asyncio.Future[None] = loop.create_future()
        started = time.monotonic()
        with pytest.raises(TimeoutError):
            await wall_timeout(never, 0.2)
        return time.monotonic() - started

    assert 0.15 <= run_virtual(main) < 2.0


# ---- the grid: the drives' and the plant's ticks, run by the selector


def test_grid_instants_are_whole_multiples_of_the_tick_and_never_drift() -> None:
    async def main(master: TimeMaster) -> list[float]:
        grid = master.make_grid(0.002)
        seen: list[float] = []
        grid.subscribe(lambda: seen.append(master.now_s), on_error=pytest.fail)
        await asyncio.sleep(20.0)  # 10,000 ticks
        return seen

    seen = run_virtual(main)
    assert len(seen) == 10_000
    # each instant is k * tick computed from k, not a running sum (which drifts by
    # ulps: 0.002 added 10,000 times is not 20.0)
    assert seen == [k * 0.002 for k in range(1, 10_001)]
    running = 0.0
    for _ in range(10_000):
        running += 0.002
    assert running != seen[-1]


def test_at_an_instant_the_grid_ticks_in_subscription_order_before_timers() -> None:
    async def main(master: TimeMaster) -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        grid = master.make_grid(0.002)
        order: list[tuple[str, float]] = []
        grid.subscribe(lambda: order.append(("drives", master.now_s)), on_error=pytest.fail)
        grid.subscribe(lambda: order.append(("plant", master.now_s)), on_error=pytest.fail)
        # a timer exactly on the third instant, and one between two instants
        loop.call_at(3 * 0.002, lambda: order.append(("timer", loop.time())))
        loop.call_at(0.0071, lambda: order.append(("between", loop.time())))
        await asyncio.sleep(0.0081)
        return order

    order = run_virtual(main)
    assert order == [
        ("drives", 0.002),
        ("plant", 0.002),
        ("drives", 0.004),
        ("plant", 0.004),
        ("drives", 0.006),
        ("plant", 0.006),
        ("timer", 0.006),  # the rig's timers at a grid instant run after its ticks
        ("between", 0.0071),  # the ticks stop at a timer and go on after it
        ("drives", 0.008),
        ("plant", 0.008),
    ]


def test_a_tick_that_schedules_work_hands_over_to_the_loop_at_its_instant() -> None:
    async def main(master: TimeMaster) -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        grid = master.make_grid(0.002)
        order: list[tuple[str, float]] = []

        def tick() -> None:
            order.append(("tick", master.now_s))
            if len(order) == 1:  # a frame for someone: its handler runs before the next tick
                loop.call_soon(lambda: order.append(("soon", loop.time())))
                loop.call_later(0.0005, lambda: order.append(("later", loop.time())))

        grid.subscribe(tick, on_error=pytest.fail)
        await asyncio.sleep(0.005)
        return order

    assert run_virtual(main) == [
        ("tick", 0.002),
        ("soon", 0.002),
        ("later", 0.0025),
        ("tick", 0.004),
    ]


def test_a_failing_tick_is_unsubscribed_and_reported_and_the_others_go_on() -> None:
    async def main(master: TimeMaster) -> tuple[list[BaseException], int, float]:
        grid = master.make_grid(0.002)
        errors: list[BaseException] = []
        ticks = [0]

        def failing() -> None:
            raise RuntimeError("plant port broke")

        grid.subscribe(failing, on_error=errors.append)
        grid.subscribe(lambda: ticks.__setitem__(0, ticks[0] + 1), on_error=pytest.fail)
        at_s = await grid.next_instant()
        await asyncio.sleep(0.0099)
        return errors, ticks[0], at_s

    errors, ticks, first_s = run_virtual(main)
    assert [str(e) for e in errors] == ["plant port broke"]  # once: then unsubscribed
    assert ticks == 5
    assert first_s == 0.002
