"""Electrical faults between a plant signal and an analog input channel.

The plant (FMU) puts a current (mA) or a voltage (V) on the wire; the :class:`Wiring`
applies the faults switched on for that channel and hands the module the value it would
measure. Faults are frozen dataclasses; a channel carries an ordered tuple of them
(e.g. offset then noise). Everything is a pure function of the plant value, the instant
and the fault's start instant, so a run is reproducible: the random faults take a seed.

- :class:`WireBreak`: an open loop, 0 mA / 0 V.
- :class:`ShortToSupply`: the signal line shorted to the 24 V supply; a 4-20 mA loop then
  carries more than 21 mA (NAMUR NE 43 failure band), default 24 mA; a voltage input sees
  the supply, default 24 V.
- :class:`Stuck`: the value frozen (at ``value``, or at the value when the fault began).
- :class:`Noise`: additive Gaussian noise of ``rms`` (in the signal's unit), one sample per
  feed; the module's 20 Hz filter then smooths it as it would on the real wire.
- :class:`Offset`, :class:`Drift`: a constant error and one growing at ``rate_per_s``.
- :class:`IntermittentContact`: the contact opens and closes at random, exponentially
  distributed open and closed durations; open reads as a wire break.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


class WiringError(ValueError):
    """A fault was addressed to a channel or signal that the station does not have."""


@dataclass(frozen=True, kw_only=True)
class WireBreak:
    """Open circuit: the channel measures 0 mA or 0 V."""

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return 0.0 regardless of the plant value."""
        _ = value, state
        return 0.0


@dataclass(frozen=True, kw_only=True)
class ShortToSupply:
    """Signal shorted to the supply: ``value`` mA (default 24 mA > 21 mA) or V."""

    value: float = 24.0

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return the supply value."""
        _ = value, state
        return self.value


@dataclass(frozen=True, kw_only=True)
class Stuck:
    """The signal frozen at ``value`` or, if None, at the value when the fault began."""

    value: float | None = None

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return the stuck value (captured on the first call if ``value`` is None)."""
        if self.value is not None:
            return self.value
        if state.stuck_value is None:
            state.stuck_value = value
        return state.stuck_value


@dataclass(frozen=True, kw_only=True)
class Noise:
    """Additive Gaussian noise, ``rms`` in the signal's unit, reproducible by ``seed``."""

    rms: float
    seed: int = 0

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return ``value`` plus one noise sample."""
        return value + self.rms * float(state.rng(self.seed).standard_normal())


@dataclass(frozen=True, kw_only=True)
class Offset:
    """A constant error of ``offset`` in the signal's unit."""

    offset: float

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return ``value + offset``."""
        _ = state
        return value + self.offset


@dataclass(frozen=True, kw_only=True)
class Drift:
    """An error growing at ``rate_per_s`` (signal unit per second) from the fault's start."""

    rate_per_s: float

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return ``value + rate_per_s * (now - start)``."""
        return value + self.rate_per_s * (state.now_s - state.started_at_s)


@dataclass(frozen=True, kw_only=True)
class IntermittentContact:
    """A loose contact: open for exponentially distributed durations of mean
    ``mean_open_s``, closed for mean ``mean_closed_s``; starts closed. Open reads 0."""

    mean_open_s: float
    mean_closed_s: float
    seed: int = 0

    def apply(self, *, value: float, state: FaultState) -> float:
        """Return 0.0 while the contact is open, else ``value``."""
        return 0.0 if state.contact_open(self) else value


WiringFault = WireBreak | ShortToSupply | Stuck | Noise | Offset | Drift | IntermittentContact


@dataclass(kw_only=True)
class FaultState:
    """The run-time state of one channel's faults (captured values, random streams)."""

    started_at_s: float
    now_s: float = 0.0
    stuck_value: float | None = None
    _rngs: dict[int, np.random.Generator] = field(default_factory=dict)
    _toggles_at_s: list[float] = field(default_factory=list)
    _open_after_last_toggle: bool = False

    def rng(self, seed: int) -> np.random.Generator:
        """The random stream of ``seed`` for this channel."""
        if seed not in self._rngs:
            self._rngs[seed] = np.random.default_rng(seed)
        return self._rngs[seed]

    def contact_open(self, fault: IntermittentContact) -> bool:
        """Whether the contact is open at ``now_s``; switching instants are drawn lazily
        from the fault's seed, so they do not depend on how often the channel is fed."""
        rng = self.rng(fault.seed)
        if not self._toggles_at_s:
            self._toggles_at_s.append(
                self.started_at_s + float(rng.exponential(fault.mean_closed_s))
            )
        while self._toggles_at_s[-1] <= self.now_s:
            opening = len(self._toggles_at_s) % 2 == 1  # odd-numbered toggles open
            mean_s = fault.mean_open_s if opening else fault.mean_closed_s
            self._toggles_at_s.append(self._toggles_at_s[-1] + float(rng.exponential(mean_s)))
        # Toggle i (0-based) opens for even i and closes for odd i; count those passed.
        return bisect.bisect_right(self._toggles_at_s, self.now_s) % 2 == 1


@dataclass(frozen=True, kw_only=True)
class ChannelKey:
    """A channel address: ``slot`` (1-based) and ``channel`` (0-based)."""

    slot: int
    channel: int


class Wiring:
    """Per-channel electrical faults between the plant's signals and the input channels.

    ``channels`` lists the channels that exist (the station's input channels). A fault for
    any other channel raises :class:`WiringError`.
    """

    def __init__(self, *, channels: Sequence[ChannelKey]) -> None:
        self._channels = frozenset(channels)
        self._faults: dict[ChannelKey, tuple[WiringFault, ...]] = {}
        self._states: dict[ChannelKey, FaultState] = {}

    def set_faults(self, *, key: ChannelKey, faults: Sequence[WiringFault], at_s: float) -> None:
        """Switch ``faults`` (applied in order) on for one channel from ``at_s`` (s);
        an empty sequence clears the channel. Replaces any faults already set."""
        if key not in self._channels:
            raise WiringError(f"no analog input channel at slot {key.slot} channel {key.channel}")
        if faults:
            self._faults[key] = tuple(faults)
            self._states[key] = FaultState(started_at_s=at_s, now_s=at_s)
        else:
            self._faults.pop(key, None)
            self._states.pop(key, None)

    @property
    def faulted(self) -> Mapping[ChannelKey, tuple[WiringFault, ...]]:
        """The channels with faults switched on (read-only view)."""
        return self._faults

    def faults(self, key: ChannelKey) -> tuple[WiringFault, ...]:
        """The faults switched on for ``key`` (empty if none)."""
        return self._faults.get(key, ())

    def clear_all(self) -> None:
        """Switch every fault off."""
        self._faults.clear()
        self._states.clear()

    def apply(self, *, key: ChannelKey, value: float, at_s: float) -> float:
        """The value the channel measures at ``at_s`` when the plant drives ``value``."""
        faults = self._faults.get(key)
        if not faults:
            return value
        state = self._states[key]
        state.now_s = at_s
        for fault in faults:
            value = fault.apply(value=value, state=state)
        return value
