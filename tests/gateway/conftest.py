"""Gateway tests: every test is checked for leaked threads, sockets and subprocesses."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.leaks import no_leaks


@pytest.fixture(autouse=True)
def leak_check() -> Iterator[None]:
    with no_leaks(grace_s=2.0):  # closed sockets and reaped children settle quickly
        yield
