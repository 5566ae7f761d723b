"""Checks of the sensor readings against each other and against the belt (pure).

No I/O, no clock reads: every check is fed one poll at a time with ``now_s`` and what
that poll measured.  docs/controller.md ("Sensor checks") gives the bands and times and
what these checks can and cannot see.

- :class:`StaleImageMonitor`: the packed input image, word for word, does not change
  while something in view should be moving (an object riding a running belt under an
  LAH).  The BL20-4AI-U/I's value behind its 20 Hz input filter moves with every beam
  an edge crosses, and between crossings it is still settling: at 0.1 m/s an edge
  crosses a 5 mm beam every 50 ms, and the filter needs tau ln(2 x 273) = 50 ms to come
  within half an LSB of a 273-LSB beam step, so a riding edge's word never repeats
  exactly from one poll to the next.  A frozen image (a gateway that answers with an
  old image, a module bus that stopped) repeats exactly.  With nothing riding in view
  the words stand still legitimately (nothing blocked, an object held at the drum):
  then the image is not judged.
- :class:`EdgeMonitor`: each LAH edge of an object riding the belt against where the
  LAV put the same object's front and rear at the LAH's height as it passed (offsets
  against the belt's position, each as the interval its quantization allows), and the
  order of the two edges (the last beam blocked never lies upstream of the first).  An
  offset, a drift or a stuck value moves one edge against the belt; an object that
  rides it does not move.
- :class:`RecurrenceCounter`: faulty episodes recurring within a window (an
  intermittent contact whose openings are shorter than two polls).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

# ---------------------------------------------------------------- stale image


@dataclass(frozen=True, kw_only=True)
class StaleVerdict:
    """One poll's judgement of the input image.

    Attributes:
        repeated: the image is word for word the previous poll's.
        stale: it has not changed for ``stale_after_s`` while motion was expected
            (latched until the image changes).
        unchanged_s: how long it has been unchanged while judged (s; 0 when it changed).
    """

    repeated: bool
    stale: bool
    unchanged_s: float


@dataclass(kw_only=True)
class StaleImageMonitor:
    """Notices an input image that stops changing while the scene must move.

    Attributes:
        stale_after_s: an image unchanged for this long while motion is expected is
            stale (s).
    """

    stale_after_s: float
    stale: bool = False
    _last: tuple[int, ...] | None = field(default=None, repr=False)
    _last_at_s: float | None = field(default=None, repr=False)
    _since_s: float | None = field(default=None, repr=False)

    def reset(self) -> None:
        """Forget the last image (after a gateway loss: the next image starts afresh)."""
        self._last = None
        self._last_at_s = None
        self._since_s = None
        self.stale = False

    def update(self, *, now_s: float, image: Sequence[int], motion_expected: bool) -> StaleVerdict:
        """Feed one poll's image.

        ``motion_expected``: at this poll something in view rides a belt that runs (the
        caller's judgement: an untriggered object's edge in an LAH's range, its belt's
        speed actual above a threshold).  Once stale, the verdict holds until the image
        changes, whatever ``motion_expected`` says (the safe state stops the belts).
        """
        words = tuple(image)
        repeated = self._last is not None and words == self._last
        previous_at_s = self._last_at_s
        self._last, self._last_at_s = words, now_s
        if not repeated:
            self._since_s = None
            self.stale = False
            return StaleVerdict(repeated=False, stale=False, unchanged_s=0.0)
        if not self.stale:
            if not motion_expected:
                self._since_s = None
            elif self._since_s is None:
                # Unchanged since the previous poll at least.
                self._since_s = now_s if previous_at_s is None else previous_at_s
        unchanged = 0.0 if self._since_s is None else now_s - self._since_s
        if not self.stale and self._since_s is not None and unchanged >= self.stale_after_s - 1e-9:
            self.stale = True
        return StaleVerdict(repeated=True, stale=self.stale, unchanged_s=unchanged)


# ---------------------------------------------------------------- edges against the LAV


@dataclass(frozen=True, kw_only=True)
class Interval:
    """The values a quantized measurement allows (m): ``low_m <= true <= high_m``."""

    low_m: float
    high_m: float

    def gap_m(self, other: Interval) -> float:
        """How far apart two intervals are (m); 0 when they overlap."""
        return max(0.0, self.low_m - other.high_m, other.low_m - self.high_m)

    def widened(self, by_m: float) -> Interval:
        """The interval grown by ``by_m`` at each end."""
        return Interval(low_m=self.low_m - by_m, high_m=self.high_m + by_m)


def lah_offset_interval(
    *, edge_m: float, belt_m: float, pitch_m: float, leading: bool, spread_m: float = 0.0
) -> Interval:
    """Where an LAH edge reading puts the object's front (``leading``) or rear against
    the belt (``edge - belt``, m).

    The last beam blocked lies at or behind the front and within a pitch of it, so the
    front lies in ``[lead, lead + pitch]``; the rear in ``[trail - pitch, trail]``.
    ``spread_m``: the belt's travel in the time the reading's age varies (its hold).
    """
    low = edge_m - belt_m if leading else edge_m - pitch_m - belt_m
    return Interval(low_m=low, high_m=low + pitch_m).widened(spread_m)


@dataclass(frozen=True, kw_only=True)
class LavSample:
    """One LAV poll: the belt position of the reading (m, latency-compensated) and the
    blocked span's lowest and highest beam heights (m above the belt), None if empty."""

    belt_m: float
    bottom_m: float | None
    top_m: float | None


@dataclass(frozen=True, kw_only=True)
class LavPass:
    """Where one LAV pass puts an object's front and rear at one height, as offsets
    against the belt (``position - belt``, m)."""

    front: Interval
    rear: Interval


def lav_pass_at_height(
    *, samples: Sequence[LavSample], height_m: float, pitch_m: float, lav_x_m: float
) -> LavPass | None:
    """The object's front and rear at ``height_m`` from one LAV pass.

    ``samples``: the polls of one pass in order, starting with the last empty poll
    before the object and ending with the first empty poll after it (belt positions
    increasing).  A column surely covers the height when its lowest and highest blocked
    beams enclose it, and may cover it when they do within a beam pitch (the silhouette
    reaches up to a pitch beyond the outermost blocked beams).  The front at that height
    reached the LAV (at ``lav_x_m``) after the last column before those that may cover
    it and by the first that surely does; the rear left it after the last column that
    surely covers it and before the first after those that may.  None when no column
    surely covers the height, or the pass is not bounded by empty polls.
    """
    if len(samples) < 3 or samples[0].bottom_m is not None or samples[-1].bottom_m is not None:
        return None
    sure = [
        i
        for i, s in enumerate(samples)
        if s.bottom_m is not None and s.top_m is not None and s.bottom_m <= height_m <= s.top_m
    ]
    maybe = [
        i
        for i, s in enumerate(samples)
        if s.bottom_m is not None
        and s.top_m is not None
        and s.bottom_m - pitch_m < height_m < s.top_m + pitch_m
    ]
    if not sure:
        return None
    before, first, last, after = (
        samples[maybe[0] - 1].belt_m,
        samples[sure[0]].belt_m,
        samples[sure[-1]].belt_m,
        samples[maybe[-1] + 1].belt_m,
    )
    return LavPass(
        front=Interval(low_m=lav_x_m - first, high_m=lav_x_m - before),
        rear=Interval(low_m=lav_x_m - after, high_m=lav_x_m - last),
    )


EdgeAgainstLav = tuple[Interval, Interval]
"""An LAH edge's offset interval and the LAV's for the same end of the same object."""


def beside_a_plausible_edge(
    front: EdgeAgainstLav | None, rear: EdgeAgainstLav | None, *, band_m: float
) -> tuple[EdgeAgainstLav | None, EdgeAgainstLav | None]:
    """After a slip alarm on an object: which of its edges may still be judged.

    A slip moves the whole object on the belt, so both of its edges leave where the LAV
    put them; a fault of one channel (an offset, a drift, a stuck value: read as slip
    while that edge was the only one in view) moves one edge only.  So an edge is judged
    only while the other one is in view and still lies within ``band_m`` of the LAV's
    (the object has not moved on the belt); when both have moved (a slip) or the other
    is not in view, neither is.
    """

    def plausible(pair: EdgeAgainstLav | None) -> bool:
        return pair is not None and pair[0].gap_m(pair[1]) <= band_m

    return (front if plausible(rear) else None, rear if plausible(front) else None)


@dataclass(kw_only=True)
class EdgeMonitor:
    """Judges one LAH's edges: their order, and each edge against where the LAV put
    the same object's front and rear.

    Each of the three checks (``order``, ``leading``, ``trailing``) keeps its own
    count and verdict: it is reported after ``polls`` implausible judged polls in a row,
    holds over polls it cannot judge, and clears at the first judged poll of its own
    that is plausible.

    Attributes:
        band_m: an edge's interval and the LAV's may lie this far apart (m): what
            their quantization does not cover (noise, a live object, timing).
        polls: implausible polls in a row before a check reports.
    """

    band_m: float
    polls: int
    _counts: dict[str, int] = field(default_factory=dict, repr=False)
    _found: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def implausible(self) -> bool:
        """A check reports an implausible edge."""
        return bool(self._found)

    @property
    def detail(self) -> str | None:
        """What the reporting checks found."""
        return "; ".join(self._found.values()) if self._found else None

    def reset(self) -> None:
        """Forget the verdicts (the array reads nothing blocked, or after a recovery)."""
        self._counts.clear()
        self._found.clear()

    def _judge(self, check: str, problem: str | None) -> None:
        if problem is None:
            self._counts.pop(check, None)
            self._found.pop(check, None)
            return
        self._counts[check] = self._counts.get(check, 0) + 1
        if self._counts[check] >= self.polls:
            self._found[check] = problem

    def update(
        self,
        *,
        leading_m: float | None,
        trailing_m: float | None,
        empty: bool,
        front: EdgeAgainstLav | None = None,
        rear: EdgeAgainstLav | None = None,
    ) -> bool:
        """Feed one poll; returns the verdict (latched).

        ``front``/``rear``: (the LAH edge's offset interval, the LAV's) for an edge that
        belongs to an object the LAV measured and that rides the belt since, else None
        (not judged).  ``empty``: the array reads nothing blocked; the verdicts are
        dropped (the next object is judged afresh).  ``order`` is judged when both
        edges are in range: the leading edge may not lie upstream of the trailing edge;
        ``leading``/``trailing``: the edge's interval may lie at most ``band_m`` from
        the LAV's.
        """
        if empty:
            self.reset()
            return False
        if leading_m is not None and trailing_m is not None:
            self._judge(
                "order",
                f"leading edge {leading_m:.3f} m upstream of trailing edge {trailing_m:.3f} m"
                if leading_m < trailing_m - 1e-9
                else None,
            )
        for name, pair in (("leading", front), ("trailing", rear)):
            if pair is None:
                continue
            gap = pair[0].gap_m(pair[1])
            self._judge(
                name,
                f"{name} edge {gap * 1000:.0f} mm from where the LAV saw it"
                if gap > self.band_m
                else None,
            )
        return self.implausible


# ---------------------------------------------------------------- recurring faults


@dataclass(kw_only=True)
class RecurrenceCounter:
    """Episodes of faulty polls (runs of faulty polls in a row) counted in a sliding
    window: a contact that opens again and again, each time for less than the consecutive
    debounce, is a fault; one long fault is one episode (the consecutive debounce
    reports it).

    Attributes:
        count: this many episodes starting within ``window_s`` are a fault.
        window_s: the window (s).
    """

    count: int
    window_s: float
    _starts: deque[float] = field(default_factory=deque, repr=False)
    _faulty: bool = field(default=False, repr=False)

    def update(self, *, now_s: float, faulty: bool) -> int | None:
        """Feed one poll; returns the episodes in the window when they reach ``count``
        (the fault is present), else None."""
        if faulty and not self._faulty:
            self._starts.append(now_s)
        self._faulty = faulty
        while self._starts and self._starts[0] <= now_s - self.window_s:
            self._starts.popleft()
        return len(self._starts) if len(self._starts) >= self.count else None
