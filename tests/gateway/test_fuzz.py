"""A hypothesis-driven frame fuzzer: whatever bytes arrive, the gateway answers with
well-formed Modbus TCP responses or closes that connection, and keeps serving.

Bounded in count (max_examples) and in time (TIME_BUDGET_S: examples drawn after the
budget is spent return at once, so a slow machine cannot push the test past its timeout).
"""

from __future__ import annotations

import socket
import struct
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conformance.mbap import MbapClient, adu
from tests.gateway.helpers import ThreadedServer

MAX_EXAMPLES = 1000
TIME_BUDGET_S = 60.0
ALLOWED_EXCEPTIONS = {0x01, 0x02, 0x03, 0x04, 0x0B}
SUPPORTED = [1, 2, 3, 4, 5, 6, 15, 16, 23]

function_codes = st.one_of(st.sampled_from(SUPPORTED), st.integers(0, 255))
pdus = st.builds(
    lambda fc, data: bytes([fc]) + data, function_codes, st.binary(min_size=0, max_size=40)
)
plausible_pdus = st.builds(
    lambda fc, address, count, extra: struct.pack(">BHH", fc, address, count) + extra,
    st.sampled_from(SUPPORTED),
    st.one_of(st.integers(0, 0xFFFF), st.sampled_from([0, 0x800, 0x1000, 0x100C, 0x8000])),
    st.one_of(st.integers(0, 0xFFFF), st.integers(0, 130)),
    st.binary(max_size=12),
)
well_framed = st.builds(
    lambda tid, unit, pdu: adu(transaction_id=tid, unit_id=unit, pdu=pdu),
    st.integers(0, 0xFFFF),
    st.integers(0, 255),
    st.one_of(pdus, plausible_pdus),
)
badly_framed = st.builds(
    lambda tid, pid, length, body: struct.pack(">HHH", tid, pid, length) + body,
    st.integers(0, 0xFFFF),
    st.one_of(st.just(0), st.integers(0, 0xFFFF)),
    st.integers(0, 0xFFFF),
    st.binary(max_size=300),
)
streams = st.one_of(
    st.binary(max_size=300),
    well_framed,
    badly_framed,
    st.lists(st.one_of(well_framed, badly_framed), min_size=1, max_size=8).map(b"".join),
)


def parse_responses(data: bytes) -> list[tuple[int, int, bytes]]:
    """Split what the server sent into ADUs; fails on anything malformed."""
    out = []
    while data:
        assert len(data) >= 9, f"truncated response {data.hex()}"
        tid, pid, length, _unit = struct.unpack_from(">HHHB", data)
        assert pid == 0, f"protocol id {pid} in a response"
        assert 3 <= length <= 254, f"response length {length}"
        assert len(data) >= 6 + length, f"truncated response {data.hex()}"
        body = data[7 : 6 + length]
        out.append((tid, body[0], body[1:]))
        data = data[6 + length :]
    return out


def test_fuzzed_frames_never_break_the_server() -> None:
    with ThreadedServer() as srv:
        deadline = time.monotonic() + TIME_BUDGET_S
        examples = [0]

        @settings(
            max_examples=MAX_EXAMPLES,
            deadline=None,
            database=None,
            suppress_health_check=[HealthCheck.too_slow],
        )
        @given(stream=streams)
        def one(stream: bytes) -> None:
            if time.monotonic() > deadline:
                return
            examples[0] += 1
            with socket.create_connection(("127.0.0.1", srv.port), timeout=2.0) as sock:
                sock.sendall(stream)
                sock.shutdown(socket.SHUT_WR)  # EOF: the server answers what it has, closes
                received = b""
                while True:
                    try:
                        chunk = sock.recv(65536)
                    except ConnectionResetError:
                        break  # a reset is a close too
                    if not chunk:
                        break
                    received += chunk
            for _tid, function, data in parse_responses(received):
                if function & 0x80:
                    assert len(data) == 1, f"exception body {data.hex()}"
                    assert data[0] in ALLOWED_EXCEPTIONS, f"exception {data[0]:#x}"
                else:
                    assert function in SUPPORTED, f"answered function {function}"
            # and the gateway still answers a correct request correctly
            with MbapClient("127.0.0.1", srv.port) as probe:
                assert probe.read_registers(0x1000, 5) == [0x424C, 0x3230, 0x2D50, 0x472D, 0x454E]

        one()
        assert examples[0] >= 50, f"only {examples[0]} examples ran within the time budget"
        # every fuzz connection was closed; the server notices the last close within ms
        for _ in range(200):
            if srv.call(lambda: srv.server.connection_count if srv.server else -1) == 0:
                break
            time.sleep(0.01)
        assert srv.call(lambda: srv.server.connection_count if srv.server else -1) == 0
