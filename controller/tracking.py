"""Objects on C1 between the LAV and E_D: which one to singulate next, and where it is.

Pure logic (no I/O, no clock).  The LAH's analog outputs carry only the outermost edges:
its leading output (last beam blocked) shows the front of the downstream-most object in
the array, never the fronts behind it.  So the queue combines two sources, as the paper
does (the LAH for the object being singulated, the LAV for the front of the next):

- the LAV onset (nothing -> something blocked) registers a new object whose front is at
  the LAV's position (plus half a poll of travel, the mean detection delay);
- the LAH leading edge follows the downstream-most object.  Its value only ever steps
  *upstream* when that object leaves the array (singulated) and the next one's front
  becomes the outermost edge; a held object (pressed against the drum) keeps its value
  and a moving one increases it.  On such a step the leaving object is dropped and the
  edge is matched to the next queued object (or a new one when the LAV had not seen it,
  e.g. at start-up).  A step must hold for two polls (the analog input filter passes
  through intermediate values on a large step).

Positions are kept as offsets ``front - belt`` against the conveyor position (the C1
drive's position actual), so objects riding the belt keep constant offsets; the caller
passes the belt position compensated for each sensor's latency (``belt - v * latency``)
with the measurements, and the true present belt position for predictions.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

from controller.singulation import FrontEdgeEstimator

CONFIRM_POLLS = 2
"""Polls a step of the LAH reading (new object, empty array) must hold to be believed."""


@dataclass(kw_only=True)
class TrackedObject:
    """One object on C1.

    Attributes:
        ident: running number (for the log).
        offset_m: front position minus belt position (m).
        triggered: its singulator set-point was planned.
        approached: it was seen upstream of E_D (never fire for one first seen beyond).
        source: ``"lav"`` or ``"lah"``, where its position comes from now.
        ridden_offset_m: the offset when its trigger was planned (m): where its front
            lay on the belt while it rode it.  After that the drum holds and pushes it
            and the belt slides under it, so ``offset_m`` (still followed on the LAH)
            no longer says where it lay on the belt; spacings to it use this.
        length_m: its length (m), from its LAV profile and then LAH1's span while it is
            alone in the array; ``None`` until measured.
        length_source: ``"lav"`` or ``"lah"``.
    """

    ident: int
    offset_m: float
    triggered: bool = False
    approached: bool = False
    source: str = "lav"
    ridden_offset_m: float | None = None
    length_m: float | None = None
    length_source: str | None = None
    _spans_m: list[float] = field(default_factory=list, repr=False)

    @property
    def belt_offset_m(self) -> float:
        """Its front's place on the belt (m, against the belt position): the offset it
        had while it rode the belt."""
        return self.offset_m if self.ridden_offset_m is None else self.ridden_offset_m

    def add_span(self, span_m: float) -> None:
        """One poll of LAH1's span (leading - trailing + a pitch) while it is alone in
        the array: its length is their mean from then on."""
        self._spans_m.append(span_m)
        self.length_m = sum(self._spans_m) / len(self._spans_m)
        self.length_source = "lah"

    def set_profile_length(self, length_m: float) -> None:
        """Its LAV profile's length, used until LAH1 measures its span."""
        if self.length_source != "lah":
            self.length_m = length_m
            self.length_source = "lav"


@dataclass(kw_only=True)
class ObjectQueue:
    """The objects on C1, downstream first (see the module docstring).

    Attributes:
        pitch_m: LAH beam pitch (m), for centring the quantized leading edge.
        window: polls averaged in the LAH front estimate.
        jump_m: an upstream step of the leading edge larger than this is a switch to
            the next object (m).
        match_m: a new LAH object or LAV onset within this of a queued object's front is
            that object (m).
        target_m: E_D (m), for the ``approached`` flag.
    """

    pitch_m: float
    window: int
    jump_m: float
    match_m: float
    target_m: float
    objects: list[TrackedObject] = field(default_factory=list)
    _lbb: TrackedObject | None = field(default=None, repr=False)
    _estimator: FrontEdgeEstimator = field(init=False, repr=False)
    _last_lead_m: float | None = field(default=None, repr=False)
    _next_ident: int = field(default=1, repr=False)
    _candidate: tuple[float, float] | None = field(default=None, repr=False)
    _empty_polls: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        self._estimator = FrontEdgeEstimator(
            pitch_m=self.pitch_m, window=self.window, jump_m=self.jump_m
        )

    def clear(self) -> None:
        """Forget every object (nothing in view, or after a recovery)."""
        self._candidate = None
        self.objects.clear()
        self._lbb = None
        self._estimator.reset()
        self._last_lead_m = None

    def _new(self, *, offset_m: float, source: str, front_m: float) -> TrackedObject:
        obj = TrackedObject(
            ident=self._next_ident,
            offset_m=offset_m,
            source=source,
            approached=front_m < self.target_m,
        )
        self._next_ident += 1
        return obj

    def _match(self, *, front_m: float, belt_m: float) -> TrackedObject | None:
        best: TrackedObject | None = None
        for obj in self.objects:
            if abs(obj.offset_m + belt_m - front_m) <= self.match_m and (
                best is None
                or abs(obj.offset_m + belt_m - front_m) < abs(best.offset_m + belt_m - front_m)
            ):
                best = obj
        return best

    @property
    def lbb_object(self) -> TrackedObject | None:
        """The object whose front the LAH leading output shows."""
        return self._lbb

    def update_lah(
        self, *, leading_m: float | None, occupied: bool, belt_m: float, at_s: float
    ) -> list[dict[str, Any]]:
        """One poll of the LAH leading edge (m) at the (latency-compensated) belt (m)."""
        events: list[dict[str, Any]] = []
        if not occupied:
            # Two polls in a row: one empty reading can be the input filter passing
            # through the nothing-blocked value on a large step.
            self._empty_polls += 1
            if self._empty_polls >= CONFIRM_POLLS:
                if self.objects:
                    events.append(
                        {
                            "event": "array_empty",
                            "at_s": at_s,
                            "dropped": [o.ident for o in self.objects],
                        }
                    )
                self.clear()
            return events
        self._empty_polls = 0
        if leading_m is None:
            # The downstream object reaches the array's end (or only a trailing edge is
            # in view): keep what we know.
            self._last_lead_m = None
            return events
        front = leading_m + 0.5 * self.pitch_m
        same = (
            self._lbb is not None
            and self._last_lead_m is not None
            and leading_m >= self._last_lead_m - self.jump_m
        )
        if not same:
            # A step of the leading edge is believed only when the next poll confirms
            # it: the BL20's 20 Hz input filter makes a large step pass through
            # intermediate values, which decode as edges that are not there.
            candidate, self._candidate = self._candidate, (leading_m, belt_m)
            if (
                candidate is None
                or abs((leading_m - belt_m) - (candidate[0] - candidate[1]))
                > abs(belt_m - candidate[1]) + self.jump_m
            ):
                return events
        self._candidate = None
        if not same:
            predicted = None if self._lbb is None else self._lbb.offset_m + belt_m
            if (
                self._lbb is not None
                and self._last_lead_m is None
                and predicted is not None
                and abs(predicted - front) <= self.match_m
            ):
                same = True  # the same object came back after a drop-out
            elif self._lbb is not None:
                leaving = self._lbb
                self.objects = [o for o in self.objects if o is not leaving]
                events.append(
                    {
                        "event": "object_left",
                        "at_s": at_s,
                        "object": leaving.ident,
                        "triggered": leaving.triggered,
                    }
                )
                self._lbb = None
        if not same:
            obj = self._match(front_m=front, belt_m=belt_m)
            if obj is None:
                obj = self._new(offset_m=front - belt_m, source="lah", front_m=front)
                self.objects.insert(0, obj)
                events.append(
                    {
                        "event": "object_seen",
                        "at_s": at_s,
                        "object": obj.ident,
                        "by": "lah",
                        "front_m": front,
                    }
                )
            else:
                events.append(
                    {"event": "next_object", "at_s": at_s, "object": obj.ident, "front_m": front}
                )
            self._lbb = obj
            obj.source = "lah"
            self._estimator.reset()
        self._estimator.update(leading_m=leading_m, belt_position_m=belt_m)
        estimate = self._estimator.front_m(belt_position_m=belt_m)
        if self._lbb is not None and estimate is not None:
            self._lbb.offset_m = estimate - belt_m
            if estimate < self.target_m:
                self._lbb.approached = True
        self._last_lead_m = leading_m
        return events

    def lav_onset(self, *, front_m: float, belt_m: float, at_s: float) -> dict[str, Any] | None:
        """The LAV starts seeing an object whose front is at ``front_m`` (m)."""
        if self._match(front_m=front_m, belt_m=belt_m) is not None:
            return None  # already known (the LAH saw it enter first)
        obj = self._new(offset_m=front_m - belt_m, source="lav", front_m=front_m)
        self.objects.append(obj)
        self.objects.sort(key=lambda o: o.offset_m, reverse=True)
        return {
            "event": "object_seen",
            "at_s": at_s,
            "object": obj.ident,
            "by": "lav",
            "front_m": front_m,
        }

    def target(self) -> TrackedObject | None:
        """The next object to singulate: the downstream-most one not yet triggered."""
        for obj in self.objects:
            if not obj.triggered:
                return obj
        return None

    def behind(self, obj: TrackedObject) -> TrackedObject | None:
        """The object just upstream of ``obj`` (the next one after it), if known."""
        for ahead, other in itertools.pairwise(self.objects):
            if ahead is obj:
                return other
        return None

    def ahead_of(self, obj: TrackedObject) -> TrackedObject | None:
        """The object just downstream of ``obj`` (for the spacing d_s)."""
        previous = None
        for other in self.objects:
            if other is obj:
                return previous
            previous = other
        return None

    def samples(self, obj: TrackedObject) -> int:
        """LAH samples behind the object's estimate (0 for an LAV-only estimate)."""
        return self._estimator.samples if obj is self._lbb else 0
