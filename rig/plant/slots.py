"""Feeding a stream of objects through the plant's eight slots (docs/plant.md "Slots").

The FMU holds at most eight objects; a stream of thousands rides through them: once an
object has left the end of C2 (``obj<k>_in_use`` false), its slot takes the next bird of
the stream, placed with its front at the entry point upstream of every line array.
:class:`SlotFeeder` decides, on every truth row, which bird is due and which slot is free,
and returns the plant inputs that place it (``obj<k>_next_*`` and ``obj<k>_place``
counted up by one). The FMU refuses a placement in a slot still in use, so a slot is
never reused while its bird is visible to a sensor or on the drum, whatever this code
does.

A bird is due in one of two ways:

- **on the belt** (``spacing_m``): the stream rides C1 at drawn front-to-front spacings,
  as on an infeed that is one with C1: bird i is due once C1 has carried its front to the
  entry point; it is placed where its front is then (a tick's travel past the entry at
  most);
- **in time** (``interval_s``): an infeed of its own pace delivers bird i at the drawn
  interval after bird i - 1, at the entry point.

A due bird that finds no free slot, or would overlap an object still at the entry, waits
at the infeed (its lateness is recorded); the spacing to the next bird on the belt counts
from where it was placed. Nothing here reads a clock: the row's plant time is the time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from fmu.variables import MAX_OBJECTS

Value = float | int | bool

# A belt-due bird is placed where its front is, if that is within this of the entry
# point (a tick's travel at C1's top speed, 2 ms x 2 m/s, with margin); further on, it
# was held at the infeed and is placed at the entry point.
PLACE_TOLERANCE_M = 0.01


@dataclass(frozen=True, kw_only=True)
class Bird:
    """One bird of a stream, as drawn: ``index`` counts from 1 in the stream; exactly
    one of ``spacing_m`` (front to front behind the bird before, on the belt) and
    ``interval_s`` (after the bird before, in time) is set. A walker walks at
    ``walk_speed_m_s`` relative to the belt for ``walk_s`` after it is placed."""

    index: int
    shape: int
    length_m: float
    height_m: float
    mass_kg: float
    mu_s: float
    mu_k: float
    spacing_m: float | None = None
    interval_s: float | None = None
    walk_speed_m_s: float = 0.0
    walk_s: float = 0.0

    @property
    def walker(self) -> bool:
        return self.walk_speed_m_s != 0.0 and self.walk_s > 0.0


@dataclass(frozen=True, kw_only=True)
class Placement:
    """A bird placed in slot ``slot`` (1-based) at ``plant_time_s`` with its front at
    ``x0_m``; ``due_s``: when it was due (``late_s`` later it found a slot and room)."""

    bird: Bird
    slot: int
    plant_time_s: float
    due_s: float
    x0_m: float

    @property
    def late_s(self) -> float:
        return max(0.0, self.plant_time_s - self.due_s)


class SlotFeeder:
    """Places the birds of ``birds`` into free slots as they fall due.

    ``entry_m``: the front position a bird enters at (upstream of every array);
    ``reference_front_m``: on the belt, the front the first spacing counts from (the
    last listed object's, at t = 0), None: the first bird is at the entry point at t = 0
    (the stream's head); ``in_use``: the slots (1-based) the scenario's
    own objects hold at t = 0; ``count``: the stream's length (None: no end)."""

    def __init__(
        self,
        birds: Iterator[Bird],
        *,
        entry_m: float,
        reference_front_m: float | None = None,
        in_use: frozenset[int] = frozenset(),
        count: int | None = None,
        slots: int = MAX_OBJECTS,
        stand_at_m: float | None = None,
    ) -> None:
        self._birds = birds
        self.entry_m = entry_m
        self.count = count
        self.slots = slots
        self.stand_at_m = stand_at_m
        self._placed = dict.fromkeys(range(1, slots + 1), 0)  # placements asked per slot
        self._in_use = set(in_use)
        self._walk_ends: dict[int, float] = {}  # slot -> plant time its walker stops
        self._next: Bird | None = None
        self._issued = 0
        # on the belt: the next bird's front at C1 travel 0 is this minus its spacing
        # (None: the first bird is at the entry point at t = 0, the stream's head)
        self._front_at_zero_m = reference_front_m
        self._last_due_s = 0.0  # in time: when the last bird was due
        self._next_due_s: float | None = None
        self.placements = 0
        self.waiting_since_s: float | None = None  # a due bird waits at the infeed

    @property
    def exhausted(self) -> bool:
        return self.count is not None and self._issued >= self.count and self._next is None

    def _peek(self) -> Bird | None:
        if self._next is None and (self.count is None or self._issued < self.count):
            self._next = next(self._birds, None)
            if self._next is not None:
                self._issued += 1
        return self._next

    def _due_s(self, bird: Bird, row: Mapping[str, Value]) -> tuple[float | None, float]:
        """(the instant the bird fell due or None if it is not due yet, its front now)."""
        t_s = float(row["plant_time_s"])
        if bird.interval_s is not None:
            due_s = self._last_due_s + bird.interval_s
            return (due_s if t_s >= due_s else None), self.entry_m
        assert bird.spacing_m is not None
        if self._front_at_zero_m is None:
            front_m = self.entry_m + float(row["c1_position_m"])
        else:
            front_m = self._front_at_zero_m - bird.spacing_m + float(row["c1_position_m"])
        if front_m < self.entry_m:
            return None, front_m
        if self._next_due_s is None:
            self._next_due_s = t_s
        return self._next_due_s, front_m

    def _free_slot(self, row: Mapping[str, Value]) -> int | None:
        for k in range(1, self.slots + 1):
            name = f"obj{k}_in_use"
            in_use = bool(row[name]) if name in row else k in self._in_use
            # the FMU has applied every placement asked of this slot, and it is free
            applied = name not in row or int(row[f"obj{k}_placed"]) == self._placed[k]
            if applied and not in_use:
                return k
        return None

    def _room(self, row: Mapping[str, Value], *, x0_m: float, length_m: float) -> bool:
        """No object on C1 overlaps [x0 - length, x0] (the FMU would refuse it)."""
        for k in range(1, self.slots + 1):
            if not bool(row.get(f"obj{k}_in_use", False)) or bool(row.get(f"obj{k}_on_c2")):
                continue
            front_m, rear_m = float(row[f"obj{k}_front_m"]), float(row[f"obj{k}_rear_m"])
            if x0_m - length_m < front_m and rear_m < x0_m:
                return False
        return True

    def on_row(self, row: Mapping[str, Value]) -> tuple[dict[str, Value], list[Placement]]:
        """The plant inputs to set after this truth row, and the birds they place."""
        t_s = float(row["plant_time_s"])
        inputs: dict[str, Value] = {}
        for slot, end_s in list(self._walk_ends.items()):
            # the slot's front once the plant holds this walker (not its last occupant's)
            applied = int(row.get(f"obj{slot}_placed", -1)) == self._placed[slot]
            front_m = float(row[f"obj{slot}_front_m"]) if applied else -math.inf
            if t_s >= end_s or (self.stand_at_m is not None and front_m >= self.stand_at_m):
                inputs[f"obj{slot}_walk_speed_m_s"] = 0.0
                del self._walk_ends[slot]
        placed: list[Placement] = []
        while (bird := self._peek()) is not None:
            due_s, front_m = self._due_s(bird, row)
            if due_s is None:
                break
            x0_m = front_m if front_m <= self.entry_m + PLACE_TOLERANCE_M else self.entry_m
            free = self._free_slot(row)
            if free is None or not self._room(row, x0_m=x0_m, length_m=bird.length_m):
                self.waiting_since_s = due_s
                break
            slot = free
            self._placed[slot] += 1
            self._in_use.add(slot)
            self._walk_ends.pop(slot, None)
            inputs.update(_place_inputs(slot, bird, x0_m=x0_m, count=self._placed[slot]))
            if bird.walker:
                self._walk_ends[slot] = t_s + bird.walk_s
            placed.append(Placement(bird=bird, slot=slot, plant_time_s=t_s, due_s=due_s, x0_m=x0_m))
            self.placements += 1
            self.waiting_since_s = None
            self._next = None
            self._next_due_s = None
            if bird.spacing_m is not None:
                # the next spacing counts from where this one was placed
                self._front_at_zero_m = x0_m - float(row["c1_position_m"])
            else:
                self._last_due_s = due_s
            # a row reports the slot as it was: mark it taken until the FMU has applied it
            row = {**row, f"obj{slot}_in_use": True, f"obj{slot}_on_c2": False}
            row[f"obj{slot}_front_m"] = x0_m
            row[f"obj{slot}_rear_m"] = x0_m - bird.length_m
            row[f"obj{slot}_placed"] = self._placed[slot]
        return inputs, placed


def _place_inputs(slot: int, bird: Bird, *, x0_m: float, count: int) -> dict[str, Value]:
    k = slot
    return {
        f"obj{k}_next_shape": bird.shape,
        f"obj{k}_next_length_m": bird.length_m,
        f"obj{k}_next_height_m": bird.height_m,
        f"obj{k}_next_mass_kg": bird.mass_kg,
        f"obj{k}_next_mu_s": bird.mu_s,
        f"obj{k}_next_mu_k": bird.mu_k,
        f"obj{k}_next_x0_m": x0_m,
        f"obj{k}_walk_speed_m_s": bird.walk_speed_m_s if bird.walker else 0.0,
        f"obj{k}_place": count,
    }
