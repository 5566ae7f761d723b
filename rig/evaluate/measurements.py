"""Typed measurements: what a judge measured, in SI units, against which limits.

A :class:`Measurement` is a number (or none, when nothing could be measured) with its
unit and its limits; a :class:`Judgement` is one expectation's measurements and its
outcome. metrics.json holds them as numbers (:meth:`Judgement.to_json`); text is made
only at the edges, by the console and the report (:mod:`rig.report.text`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

# Units are SI or counts: "s", "m", "m/s", "m/s2", "kg", "N s/m", "1" (a count or a ratio),
# and the rates of a stream: "1/min" (birds a minute), "1/h" (false alarms an hour).
COUNT = "1"
PER_MIN = "1/min"
PER_H = "1/h"


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """One measured quantity. ``value`` is what the limits judge (None: not measured,
    which never passes); ``values`` are the samples it was taken from, where there are
    several (per event). Limits: ``low <= value``, ``value > above``, ``value <= high``."""

    name: str
    unit: str
    value: float | None
    low: float | None = None
    above: float | None = None
    high: float | None = None
    values: tuple[float | None, ...] | None = None

    @property
    def passed(self) -> bool:
        if self.value is None:
            return False
        return (
            (self.low is None or self.value >= self.low)
            and (self.above is None or self.value > self.above)
            and (self.high is None or self.value <= self.high)
        )

    def to_json(self) -> dict[str, Any]:
        limits = {
            k: v
            for k, v in (("min", self.low), ("above", self.above), ("max", self.high))
            if v is not None
        }
        doc: dict[str, Any] = {
            "name": self.name,
            "unit": self.unit,
            "value": self.value,
            "limits": limits,
            "passed": self.passed,
        }
        if self.values is not None:
            doc["values"] = list(self.values)
        return doc

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Measurement:
        limits = doc.get("limits", {})
        values = doc.get("values")
        return cls(
            name=doc["name"],
            unit=doc["unit"],
            value=doc["value"],
            low=limits.get("min"),
            above=limits.get("above"),
            high=limits.get("max"),
            values=None if values is None else tuple(values),
        )


def count(name: str, n: int, *, low: float | None = None, high: float | None = None) -> Measurement:
    """A count (unit "1")."""
    return Measurement(name=name, unit=COUNT, value=float(n), low=low, high=high)


@dataclass(frozen=True, kw_only=True)
class Judgement:
    """One expectation (or one of the rig's own requirements) judged.

    ``kind`` is the expectation kind (``trigger_error``) or the rig's requirement
    (``rig_real_time``, ``run_complete``, ``run_set_up``); ``why`` the margin's reason
    from the scenario; ``note`` what could not be measured and why (empty otherwise)."""

    kind: str
    measurements: tuple[Measurement, ...]
    why: str = ""
    note: str = ""

    @property
    def passed(self) -> bool:
        return bool(self.measurements) and all(m.passed for m in self.measurements)

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "passed": self.passed,
            "measurements": [m.to_json() for m in self.measurements],
            "why": self.why,
            "note": self.note,
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Judgement:
        return cls(
            kind=doc["kind"],
            measurements=tuple(Measurement.from_json(m) for m in doc["measurements"]),
            why=doc.get("why", ""),
            note=doc.get("note", ""),
        )
