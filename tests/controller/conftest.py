"""Leak checks for the controller tests: no thread, socket or child process outlives a test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.leaks import no_leaks as leak_check

# A test's own clean-up may need a moment (a notifier thread joining, a server task
# closing its socket); 3 s is generous on the noisy 2-core machine and still short.
LEAK_GRACE_S = 3.0


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail the test if it leaves threads, sockets or child processes behind."""
    with leak_check(grace_s=LEAK_GRACE_S):
        yield
