"""Test helpers: build BL20 input images by the data sheet's formulas (written out here,
independently of controller.scaling)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from controller.config import PACKAGED_PLANT_CONFIG, ControllerConfig, load_config


def plant_config() -> ControllerConfig:
    """The shipped plant.yaml (endpoints are never contacted by the tests)."""
    return load_config(PACKAGED_PLANT_CONFIG)


def raw_mA(current_mA: float) -> int:
    """16-bit standard 4-20 mA: round((I - 4) / 16 * 32767) as a register value."""
    value = round((current_mA - 4.0) / 16.0 * 32767)
    # The 16-bit word saturates: values beyond 20 mA cannot exceed 0x7FFF.
    return max(-0x8000, min(0x7FFF, value)) & 0xFFFF


def raw_V(voltage_V: float) -> int:
    """16-bit standard 0-10 V: round(V / 10 * 32767)."""
    return round(voltage_V / 10.0 * 32767) & 0xFFFF


def lah_mA(beam: int | None) -> float:
    """Banner LAH output for beam b of 120: 4 + 16 * b / 120 mA (4 mA: nothing blocked)."""
    return 4.0 if beam is None else 4.0 + 16.0 * beam / 120


def lav_V(beam: int | None) -> float:
    """LAV output for beam b of 128: 10 * b / 128 V (0 V: nothing blocked)."""
    return 0.0 if beam is None else 10.0 * beam / 128


def lah_beam_of(
    position_m: float, *, first_beam_m: float = 0.0, pitch_m: float = 0.005
) -> int | None:
    """Last beam blocked by a front at position_m (beam i at first + (i-1) pitch)."""
    beam = math.floor((position_m - first_beam_m) / pitch_m) + 1
    if beam < 1:
        return None
    return min(beam, 120)


def image(
    *,
    lah1: tuple[int | None, int | None] = (None, None),
    lah2: tuple[int | None, int | None] = (None, None),
    lav: tuple[int | None, int | None] = (None, None),
    status: int = 0,
    group: int = 0,
    lah1_lead_mA: float | None = None,
) -> list[int]:
    """Packed input image 0x0000-0x0009 of the default station."""
    lead1 = lah_mA(lah1[0]) if lah1_lead_mA is None else lah1_lead_mA
    return [
        raw_mA(lead1),
        raw_mA(lah_mA(lah1[1])),
        raw_mA(lah_mA(lah2[0])),
        raw_mA(lah_mA(lah2[1])),
        raw_V(lav_V(lav[0])),
        raw_V(lav_V(lav[1])),
        0,
        0,
        status,
        group,
    ]


def wait_for(
    predicate: Callable[[], bool], timeout_s: float = 3.0, *, interval_s: float = 0.01
) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` passes; its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval_s)
    return predicate()


def watch_slipping(detector: Any, over_s: list[float] | None = None) -> list[float]:
    """The polls (``now_s``) at which ``detector`` says slipping, appended to ``over_s``
    (a new list if none) as they come: its ``update`` is wrapped in place (a test's look
    inside the unit under test)."""
    over_s = [] if over_s is None else over_s
    update = detector.update

    def watched(**kw: Any) -> Any:
        estimate = update(**kw)
        if estimate.slipping:
            over_s.append(kw["now_s"])
        return estimate

    detector.update = watched
    return over_s
