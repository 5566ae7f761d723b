"""Fixtures for the rig tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.simulate import ensure_fmu


@pytest.fixture(scope="session")
def fmu_path() -> Path:
    return ensure_fmu()
