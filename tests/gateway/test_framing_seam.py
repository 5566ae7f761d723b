"""Why Bl20FramingSeam exists: the same byte streams against bare pymodbus 3.16 and the
emulator. If a pymodbus upgrade fixes a misbehaviour, the "bare" half of a case fails:
re-check the seam then (emulators/bl20/modbus_server.py, Bl20FramingSeam).

pymodbus 3.16.3 fixed three of the four (pipelined requests, the exception function byte,
the exception code of an illegal count): their bare answers now equal the emulator's. The
malformed MBAP header still leaves bare pymodbus stuck."""

from __future__ import annotations

import asyncio
import contextlib
import struct

import pytest
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from common.clock import ManualClock
from emulators.bl20.modbus_server import Bl20ModbusServer
from tests.gateway.helpers import run_async, steady_gateway

QUIET_S = 0.5  # "no answer" = nothing within 0.5 s; answers on loopback take < 10 ms


def read(tid: int, address: int = 0, count: int = 1, pid: int = 0) -> bytes:
    return struct.pack(">HHHBBHH", tid, pid, 6, 1, 3, address, count)


async def exchange(port: int, data: bytes) -> tuple[bytes, bool]:
    """Send ``data``; return what came back within QUIET_S and whether the peer closed."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(data)
    await writer.drain()
    received = b""
    closed = False
    try:
        while True:
            chunk = await asyncio.wait_for(reader.read(4096), QUIET_S)
            if not chunk:
                closed = True
                break
            received += chunk
    except TimeoutError:
        pass
    except ConnectionResetError:
        closed = True
    writer.close()
    with contextlib.suppress(ConnectionResetError):
        await writer.wait_closed()
    return received, closed


CASES = {
    # name: (bytes sent, bare pymodbus answer, emulator answer, emulator closes)
    "pipelined": (
        read(1) + read(2) + read(3),
        b"".join(
            struct.pack(">HHHBBBH", t, 0, 5, 1, 3, 2, 16384) for t in (1, 2, 3)
        ),  # 3.16.2 answered only the first; 3.16.3 answers all three
        b"".join(
            struct.pack(">HHHBBBH", t, 0, 5, 1, 3, 2, 16384) for t in (1, 2, 3)
        ),  # all three, in order (register 0 = 12 mA = 16384)
        False,
    ),
    "malformed MBAP": (
        read(1, pid=1) + read(2),
        b"",  # silently stuck: no answer, connection left open
        b"",  # the emulator closes the connection instead
        True,
    ),
    "unknown function code": (
        struct.pack(">HHHBB", 1, 0, 2, 1, 0x41),
        bytes.fromhex("00010000000301" + "c101"),  # 3.16.2: function byte 0x80
        bytes.fromhex("00010000000301" + "c101"),  # 0x41 | 0x80, exception 01
        False,
    ),
    "illegal count": (
        read(1, count=0),
        bytes.fromhex("00010000000301" + "8303"),  # 3.16.2: 0x80, exception 01
        bytes.fromhex("00010000000301" + "8303"),  # 0x83, exception 03
        False,
    ),
}


@pytest.mark.parametrize(("sent", "bare", "seam", "seam_closes"), CASES.values(), ids=CASES.keys())
def test_bare_pymodbus_misbehaves_and_the_seam_does_not(
    sent: bytes, bare: bytes, seam: bytes, seam_closes: bool
) -> None:
    async def body() -> None:
        device = SimDevice(
            0, simdata=[SimData(0, count=16, values=16384, datatype=DataType.REGISTERS)]
        )
        plain = ModbusTcpServer(device, address=("127.0.0.1", 0))
        await plain.serve_forever(background=True)
        try:
            plain_port = plain.transport.sockets[0].getsockname()[1]  # type: ignore[attr-defined]
            got, closed = await exchange(plain_port, sent)
            assert got == bare
            assert not closed
        finally:
            plain.close()
            await asyncio.sleep(0.05)  # let pymodbus' transports finish closing
        async with Bl20ModbusServer(
            gateway=steady_gateway(), clock=ManualClock(start_s=100.0)
        ) as srv:
            got, closed = await exchange(srv.port, sent)
            assert got == seam
            assert closed == seam_closes

    run_async(body)
