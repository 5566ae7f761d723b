"""``birds.jsonl``: every bird of a stream the rig placed in a plant slot, as it happens.

One record per placement: the bird's number in the stream, the slot (1-based) it took,
when it was due and when it was placed (plant time, s), where its front entered and its
drawn figures. With the truth trace's ``obj<k>_placed`` count it names which bird a
slot held at any instant: the evaluation accounts for every bird from it
(:mod:`rig.evaluate.stream`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

from rig.records.schema import JsonLinesWriter, read_json_lines

BIRDS_FILE = "birds.jsonl"


@dataclass(frozen=True, kw_only=True)
class BirdPlaced:
    """Bird ``bird`` of the stream placed in slot ``slot`` as its ``occupant``-th object
    (the slot's ``obj<k>_placed`` count once the FMU took it)."""

    FILE: ClassVar[str] = BIRDS_FILE

    clock_s: float
    plant_time_s: float
    bird: int
    slot: int
    occupant: int
    due_s: float
    x0_m: float
    shape: int
    length_m: float
    height_m: float
    mass_kg: float
    mu_s: float
    mu_k: float
    walk_speed_m_s: float = 0.0
    walk_s: float = 0.0

    @property
    def late_s(self) -> float:
        return max(0.0, self.plant_time_s - self.due_s)

    @property
    def walker(self) -> bool:
        return self.walk_speed_m_s != 0.0 and self.walk_s > 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> BirdPlaced:
        return cls(**doc)


class BirdWriter:
    """The one writer of ``birds.jsonl`` (flushed with the other records)."""

    def __init__(self, folder: Path) -> None:
        self._file = JsonLinesWriter(Path(folder) / BIRDS_FILE)

    def write(self, record: BirdPlaced) -> None:
        self._file.write(record.to_json())

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_birds(folder: Path) -> Iterator[BirdPlaced]:
    """The placements of a run folder in order (none for a run without a stream)."""
    for doc in read_json_lines(Path(folder) / BIRDS_FILE):
        yield BirdPlaced.from_json(doc)
