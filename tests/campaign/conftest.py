"""Fixtures for the campaign tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.leaks import no_leaks as leak_check


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """No thread, socket or child process (a Dask scheduler or worker, a campaign)
    outlives a test; 10 s covers a worker's shutdown on a loaded machine."""
    with leak_check(grace_s=10.0):
        yield
