"""The "a BL20 station" suite's fixtures.

Point it at a real station with ``BL20_ADDRESS=host:port`` (e.g. ``BL20_ADDRESS=
192.168.1.20:502 pytest tests/conformance``); without it, the suite starts the emulator
with the default station on a free loopback port, which is what CI runs. The suite only
writes back values it has just read, so it leaves a real station's outputs as they were;
it expects no other client to be connected (the connection-limit test counts to 8).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from tests.gateway.helpers import ThreadedServer
from tests.leaks import no_leaks

ADDRESS_ENV = "BL20_ADDRESS"


@pytest.fixture(autouse=True)
def leak_check() -> Iterator[None]:
    with no_leaks(grace_s=2.0):  # closed sockets and reaped children settle quickly
        yield


@pytest.fixture
def station_address() -> Iterator[tuple[str, int]]:
    """(host, port) of the station under test."""
    text = os.environ.get(ADDRESS_ENV)
    if text:
        host, _, port = text.rpartition(":")
        yield host, int(port)
        return
    with ThreadedServer() as srv:
        yield "127.0.0.1", srv.port
