"""The plant locked to the rig's monotonic clock.

Plant time 0 is the clock reading at :meth:`LockedPlant.start`. Before the gateway
answers a request or a CAN frame is applied, the rig calls :meth:`advance_to_now` (or
:meth:`set_inputs`, which advances first), so that what a client reads is the plant at
the instant it asked and an input takes effect from the instant it arrived. A ticker
(:meth:`run_ticker`) advances the plant between events so that the arrays' scans and the
truth recording keep their own rates; it counts its overruns and the plant's lag behind
the clock, the real-time health the rig reports with every run.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from common.clock import Clock
from common.errors import RigError
from rig.plant.fmi import Plant, Value
from rig.plant.histogram import DurationHistogram

Row = dict[str, Value]


@dataclass
class RealTimeHealth:
    """What the rig can say about keeping real time, in seconds. The plant's lag is
    kept as a histogram (a fixed size however long the run): its percentiles are the
    upper edges of their bins, within 1.8 % above the true value (rig.plant.histogram)."""

    ticks: int = 0
    overruns: int = 0  # ticks that started more than one period late
    lag: DurationHistogram = field(default_factory=DurationHistogram)

    def summary(self) -> dict[str, float | int]:
        return {
            "ticks": self.ticks,
            "ticker_overruns": self.overruns,
            "plant_lag_p50_s": self.lag.percentile_s(50),
            "plant_lag_p99_s": self.lag.percentile_s(99),
            "plant_lag_max_s": self.lag.max_s,
        }


class LockedPlant:
    """A :class:`Plant` whose time follows ``clock``.

    ``record`` names the plant variables written with every tick to ``on_row`` (for
    instance a :class:`~rig.records.trace.TraceRecorder`'s ``append``), each row stamped with
    ``rig_time_s`` (the clock) and ``plant_time_s``.
    """

    def __init__(
        self,
        plant: Plant,
        *,
        clock: Clock,
        tick_s: float = 0.001,
        record: Sequence[str] = (),
        on_row: Callable[[Row], None] | None = None,
    ) -> None:
        if tick_s <= 0:
            raise RigError(f"the plant ticker period must be > 0 s, not {tick_s}")
        self.plant = plant
        self.clock = clock
        self.tick_s = tick_s
        self.record = list(record)
        self.on_row = on_row
        self.health = RealTimeHealth()
        self._origin_s: float | None = None

    @property
    def started(self) -> bool:
        return self._origin_s is not None

    def start(self) -> None:
        """Lock plant time 0 to the clock's current reading."""
        if self._origin_s is not None:
            raise RigError("the plant is already running")
        self._origin_s = self.clock.now_s() - self.plant.time_s

    @property
    def origin_clock_s(self) -> float:
        """The clock's reading at plant time 0 (s)."""
        if self._origin_s is None:
            raise RigError("the plant has not been started")
        return self._origin_s

    def rig_time_s(self) -> float:
        """The clock's reading in plant-time terms (seconds since start)."""
        if self._origin_s is None:
            raise RigError("the plant has not been started")
        return self.clock.now_s() - self._origin_s

    def advance_to_now(self) -> float:
        """Advance the plant to the clock's present instant; returns the plant time."""
        self.plant.advance_to(self.rig_time_s())
        return self.plant.time_s

    def set_inputs(self, values: Mapping[str, Value]) -> float:
        """Advance to now, then set inputs, so they take effect from this instant."""
        time_s = self.advance_to_now()
        self.plant.set(values, allow={"input"})
        return time_s

    def read(self, names: Sequence[str]) -> dict[str, Value]:
        """Advance to now and read variables."""
        self.advance_to_now()
        return self.plant.get(names)

    def tick(self) -> None:
        """One ticker step: advance to now, record a row, note the lag behind the clock."""
        self.record_now()
        self.health.ticks += 1
        # what stepping and recording cost shows as the clock running ahead of the plant
        self.health.lag.add(max(0.0, self.rig_time_s() - self.plant.time_s))

    def record_now(self) -> None:
        """Advance to now and record a row: the ticker's, and also one at each interface
        event that metrics are read at (a request, a drum frame), so that the truth there
        is exact whatever the ticker's timing."""
        if not self.started:
            return
        self.advance_to_now()
        if self.on_row is not None and self.record:
            row: Row = {"rig_time_s": self.rig_time_s(), "plant_time_s": self.plant.time_s}
            row.update(self.plant.get(self.record))
            self.on_row(row)

    async def run_ticker(self, stop: asyncio.Event, *, until_s: float | None = None) -> None:
        """Tick every ``tick_s`` until ``stop`` is set or plant time reaches ``until_s``."""
        if not self.started:
            self.start()
        next_s = self.rig_time_s()
        while not stop.is_set():
            now_s = self.rig_time_s()
            if now_s - next_s > self.tick_s:
                # more than a whole period late: count it and skip the missed ticks
                self.health.overruns += 1
                next_s = now_s
            self.tick()
            if until_s is not None and self.plant.time_s >= until_s:
                return
            next_s += self.tick_s
            # a plain sleep: the stop event is looked at every tick, at most tick_s late
            await asyncio.sleep(max(0.0, next_s - self.rig_time_s()))
