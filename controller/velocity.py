"""Object velocity and slip: the paper's (5) + (6), and our drift tracker.

Pure logic: every method takes the instant ``now_s`` and the measurements; nothing here
reads a clock or does I/O, and nothing mutates the caller's data.

- :func:`backward_difference_velocity_m_s` is the paper's second-order backward
  difference (5): ``v(k) = [3 E(k) - 4 E(k-1) + E(k-2)] * d_x / (2 T)``, here on edge
  positions already in metres so d_x is folded in.
- :class:`PaperSlipDetector` applies (6): slip when ``|v_c(k) - v(k)| > v_m``.
- :class:`DriftSlipDetector` is ours.  It compares the object's position against the
  integrated belt position (the drive's position actual, 0x6064): without slip the
  offset ``edge - belt`` is constant, so slip is a drift of that offset.  It fuses the
  leading and the trailing edge (each re-referenced whenever its signal jumps to another
  object or drops out) and alarms when the fused drift exceeds a threshold.  The drift
  is counted beyond what quantization allows (:class:`ReferenceBand`), so without slip
  it is zero.  A velocity estimate comes out of the same state: belt speed plus the
  slope of the offset.

Why the drift is the better statistic: (5) differentiates a signal quantized to one
beam pitch, so quantization alone makes up to ``2 d_x / T`` of velocity noise
(0.25 m/s at 5 mm and 40 ms) and the threshold v_m must sit above it; the drift is
the integral of the relative speed, quantization only delays it by up to a pitch, so a
relative speed dv is seen after roughly ``(threshold + pitch / 2) / dv`` instead of never.
"""

from __future__ import annotations

import statistics
from collections import deque
from dataclasses import dataclass, field

from controller.errors import ControllerError


def backward_difference_velocity_m_s(
    *, edge_m: float, previous_edge_m: float, before_previous_edge_m: float, period_s: float
) -> float:
    """Paper (5) on positions in metres: ``(3 E(k) - 4 E(k-1) + E(k-2)) / (2 T)`` in m/s.

    Raises:
        ControllerError: ``period_s`` is not positive.
    """
    if period_s <= 0.0:
        raise ControllerError(f"sample period must be > 0 s, got {period_s}")
    return (3.0 * edge_m - 4.0 * previous_edge_m + before_previous_edge_m) / (2.0 * period_s)


def is_slipping(*, belt_speed_m_s: float, object_speed_m_s: float, threshold_m_s: float) -> bool:
    """Paper (6): slip when ``|v_c - v| > v_m`` (v_m > 0, m/s).

    Raises:
        ControllerError: ``threshold_m_s`` is not positive (the paper requires v_m != 0).
    """
    if threshold_m_s <= 0.0:
        raise ControllerError(f"slip threshold v_m must be > 0 m/s, got {threshold_m_s}")
    return abs(belt_speed_m_s - object_speed_m_s) > threshold_m_s


@dataclass(frozen=True, kw_only=True)
class SlipEstimate:
    """One detector output.

    Attributes:
        at_s: the instant of the measurement (s, runtime clock).
        object_speed_m_s: the estimated object speed, ``None`` until enough samples.
        statistic: the value compared against the threshold (m/s or m).
        slipping: the threshold is exceeded at this sample.
    """

    at_s: float
    object_speed_m_s: float | None
    statistic: float | None
    slipping: bool


@dataclass(kw_only=True)
class PaperSlipDetector:
    """(5) + (6) on one edge signal (the leading edge, else the trailing edge).

    Attributes:
        period_s: T of (5), the nominal poll period (s).
        threshold_m_s: v_m of (6) (m/s).
        jump_m: an edge step larger than this between two polls is another object or a
            drop-out: the difference history restarts (m).
    """

    period_s: float
    threshold_m_s: float
    jump_m: float
    _history: deque[float] = field(default_factory=lambda: deque(maxlen=3), repr=False)
    _source: str = field(default="", repr=False)

    def reset(self) -> None:
        """Forget the edge history (new object or sensor drop-out)."""
        self._history.clear()
        self._source = ""

    def update(
        self,
        *,
        now_s: float,
        leading_m: float | None,
        trailing_m: float | None,
        belt_speed_m_s: float,
    ) -> SlipEstimate:
        """Feed one poll; returns the velocity (5) and the slip test (6)."""
        source, edge = ("leading", leading_m) if leading_m is not None else ("trailing", trailing_m)
        if edge is None:
            self.reset()
            return SlipEstimate(at_s=now_s, object_speed_m_s=None, statistic=None, slipping=False)
        if source != self._source or (
            self._history and abs(edge - self._history[-1]) > self.jump_m
        ):
            self.reset()
            self._source = source
        self._history.append(edge)
        if len(self._history) < 3:
            return SlipEstimate(at_s=now_s, object_speed_m_s=None, statistic=None, slipping=False)
        e2, e1, e0 = self._history
        speed = backward_difference_velocity_m_s(
            edge_m=e0, previous_edge_m=e1, before_previous_edge_m=e2, period_s=self.period_s
        )
        statistic = abs(belt_speed_m_s - speed)
        return SlipEstimate(
            at_s=now_s,
            object_speed_m_s=speed,
            statistic=statistic,
            slipping=is_slipping(
                belt_speed_m_s=belt_speed_m_s,
                object_speed_m_s=speed,
                threshold_m_s=self.threshold_m_s,
            ),
        )


@dataclass(frozen=True, kw_only=True)
class ReferenceBand:
    """The offsets ``edge - belt`` consistent with every reference sample (metres).

    An edge reading quantized to ``q`` (one beam pitch, plus the travel while the
    reading is held between the array's scans and the module's conversions) puts the
    true offset within ``q / 2`` of the sample; the offset of an object that does not
    slip lies in the intersection of those intervals, which narrows as the belt carries
    the edge across the beam grid.  When the samples spread wider than that (jitter,
    noise) there is no intersection and the band is their midrange alone.
    """

    low_m: float
    high_m: float

    @classmethod
    def of(cls, samples: list[tuple[float, float]]) -> ReferenceBand:
        """Band of ``(offset_m, quantization_m)`` samples."""
        low = max(m - 0.5 * q for m, q in samples)
        high = min(m + 0.5 * q for m, q in samples)
        if low > high:
            offsets = [m for m, _ in samples]
            low = high = 0.5 * (max(offsets) + min(offsets))
        return cls(low_m=low, high_m=high)

    @property
    def centre_m(self) -> float:
        return 0.5 * (self.low_m + self.high_m)

    def excess_m(self, offset_m: float, *, quantization_m: float) -> float:
        """Signed gap between a sample's interval (``offset_m +- q / 2``) and the band:
        how far the object must have moved; 0 when they overlap."""
        half = 0.5 * quantization_m
        if offset_m - half > self.high_m:
            return offset_m - half - self.high_m
        if offset_m + half < self.low_m:
            return offset_m + half - self.low_m
        return 0.0


@dataclass(frozen=True, kw_only=True)
class _Drift:
    excess_m: float  # outside the reference band: the alarm statistic
    raw_m: float  # from the band's centre: the speed estimate


@dataclass(kw_only=True)
class _EdgeDrift:
    """Offset ``edge - belt`` of one edge signal against its reference band (metres)."""

    reference_samples: int
    settle_samples: int = 0
    suspect_step_m: float = 0.015
    _skipped: int = 0
    _samples: list[tuple[float, float, bool]] = field(default_factory=list)
    _reference: ReferenceBand | None = None
    _last_offset_m: float | None = None
    _pending_m: float | None = None

    def reset(self) -> None:
        self._samples.clear()
        self._reference = None
        self._last_offset_m = None
        self._pending_m = None
        self._skipped = 0

    def update(
        self,
        *,
        offset_m: float | None,
        allowed_step_m: float,
        quantization_m: float,
        tolerance_m: float = 0.0,
        unconfirmed: bool = False,
    ) -> _Drift | None:
        """One sample.  ``unconfirmed``: nothing but the edge itself says an object is
        there (see :meth:`DriftSlipDetector.update`); while the reference samples
        disagree by more than ``tolerance_m`` beyond their quantization, such samples
        are dropped from the reference, oldest first, instead of being averaged in."""
        if offset_m is None:
            self.reset()
            return None
        last = self._last_offset_m
        # Another object's edge: a step beyond what one poll's travel allows, from the
        # last sample believed and from the one held back (after a held-back step the
        # last believed sample is two polls' travel behind: an object held still on a
        # belt faster than ``jump_m`` per poll steps so every poll).
        pending = self._pending_m
        if (
            last is not None
            and abs(offset_m - last) > allowed_step_m
            and (pending is None or abs(offset_m - pending) > allowed_step_m)
        ):
            self.reset()
            last = None
        if last is not None and abs(offset_m - last) > self.suspect_step_m:
            # A large step may be the analog input filter passing through intermediate
            # values on the way to another object's edge: hold it back one poll.  It is
            # believed when the next sample continues it in a straight line (an object
            # held still while the belt runs on) or stays where it went (a short slip
            # that has ended: the object rides on, displaced); otherwise the edge is
            # re-referenced.  (Until December 2026 a step that stayed was re-referenced
            # too, and a slip of 15 to 20 mm within a poll or two was taken for the
            # object's new normal: Example 2's slip at x0 = 145 mm went unseen at one
            # phase of the polls in 20.)
            pending, self._pending_m = self._pending_m, offset_m
            if pending is None:
                return None
            continues = abs(offset_m - (2.0 * pending - last)) <= self.suspect_step_m
            stays = abs(offset_m - pending) <= self.suspect_step_m
            if not (continues or stays):
                self.reset()
                self._last_offset_m = offset_m
                return None
            self._pending_m = None
        else:
            self._pending_m = None
        self._last_offset_m = offset_m
        if self._skipped < self.settle_samples:
            self._skipped += 1  # the object may still be settling on this belt
            return None
        if self._reference is None:
            self._samples.append((offset_m, quantization_m, unconfirmed))
            if len(self._samples) < self.reference_samples:
                return None
            while (
                self._samples
                and self._samples[0][2]
                and _spread_beyond_m(self._samples) > tolerance_m
            ):
                # An edge that did not ride the belt while it was referenced is no
                # object's edge yet (a drifted empty reading at the array's entry):
                # averaging it in would make the real edge, when it comes, a drift.
                self._samples.pop(0)
            if len(self._samples) < self.reference_samples:
                return None
            self._reference = ReferenceBand.of([(m, q) for m, q, _ in self._samples])
            return None
        return _Drift(
            excess_m=self._reference.excess_m(offset_m, quantization_m=quantization_m),
            raw_m=offset_m - self._reference.centre_m,
        )


def _spread_beyond_m(samples: list[tuple[float, float, bool]]) -> float:
    """How far the samples' intervals (offset +- quantization / 2) fail to overlap (m;
    0 or less when they do)."""
    low = max(m - 0.5 * q for m, q, _ in samples)
    high = min(m + 0.5 * q for m, q, _ in samples)
    return low - high


@dataclass(kw_only=True)
class DriftSlipDetector:
    """Our slip detector: drift of the object against the integrated belt position.

    Attributes:
        threshold_m: alarm when the fused drift magnitude exceeds this (m).
        reference_samples: polls that fix each edge's reference band.
        quantization_m: the edge readings' quantization (the array's beam pitch, m).
            Each sample bounds the true offset to within half of the quantization; the
            drift is the gap between a sample's interval and the band that all the
            reference samples allow, so quantization alone makes no drift (0: point
            samples, the reference is their midrange).
        quantization_per_speed_s: the quantization grows by this times the belt speed
            (s): a reading is held between the array's scans and the input module's
            conversions, and the belt moves on meanwhile.
        jump_m: an offset step larger than the belt's own step plus this, between two
            polls, means the edge signal now belongs to another object: re-reference that
            edge (m).  The belt's step is allowed because an object held still (stuck,
            pressed against a barrier) changes its offset by exactly that much, and
            that is the largest slip there is, not another object.
        smoothing_samples: median over this many fused drifts (1 = none); a median of 3
            rejects the single-poll outliers (analog noise rounding to the neighbour
            beam) that would otherwise set the threshold.
        slope_samples: window of the least-squares slope for the speed estimate.
        settle_samples: polls ignored after an edge is (re)acquired before its reference
            is taken: at least the first (it may be the input filter's transient on the
            way to the new edge), more where an object handed over from another belt or
            the drum is still settling on this one.
        threshold_per_speed_s: the threshold grows by this times the belt speed (s):
            an error of the sensor latency compensation shows as a drift proportional
            to the speed (1 ms at 1.2 m/s is 1.2 mm).
    """

    threshold_m: float
    reference_samples: int = 3
    quantization_m: float = 0.0
    quantization_per_speed_s: float = 0.0
    jump_m: float = 0.03
    smoothing_samples: int = 1
    slope_samples: int = 5
    settle_samples: int = 1
    threshold_per_speed_s: float = 0.0
    _lead: _EdgeDrift = field(init=False, repr=False)
    _trail: _EdgeDrift = field(init=False, repr=False)
    _fused: deque[float] = field(init=False, repr=False)
    _track: deque[tuple[float, float]] = field(init=False, repr=False)
    _last_belt_m: float | None = field(default=None, init=False, repr=False)
    last_speed_m_s: float | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if self.threshold_m <= 0.0:
            raise ControllerError(f"drift threshold must be > 0 m, got {self.threshold_m}")
        if self.reference_samples < 1 or self.smoothing_samples < 1 or self.slope_samples < 2:
            raise ControllerError("sample counts must be >= 1 (slope window >= 2)")
        if self.quantization_m < 0.0 or self.quantization_per_speed_s < 0.0:
            raise ControllerError("quantization (m and s per m/s) must be >= 0")
        self._lead, self._trail = (
            _EdgeDrift(reference_samples=self.reference_samples, settle_samples=self.settle_samples)
            for _ in range(2)
        )
        self._fused = deque(maxlen=self.smoothing_samples)
        self._track = deque(maxlen=self.slope_samples)

    def rereference(self) -> None:
        """Accept the object's present position on the belt as its new normal.

        Called by the safety logic after a slip alarm has been held, so that an object
        that slipped once and then rides on is not alarmed forever.
        """
        self._lead.reset()
        self._trail.reset()
        self._fused.clear()
        self._track.clear()

    def update(
        self,
        *,
        now_s: float,
        leading_m: float | None,
        trailing_m: float | None,
        belt_position_m: float,
        belt_speed_m_s: float,
        same_object: bool = False,
        timing_uncertainty_s: float = 0.0,
        leading_unconfirmed: bool = False,
    ) -> SlipEstimate:
        """Feed one poll (edges in m on the LAH, belt position in m, belt speed in m/s).

        ``same_object``: the leading and the trailing edge belong to one object (it is
        the only one in view); its two drifts must then agree.
        ``timing_uncertainty_s``: the readings were taken within this of ``now_s`` (half
        a slow read's round trip); the belt's travel in it widens their quantization.
        """
        belt_step = 0.0 if self._last_belt_m is None else abs(belt_position_m - self._last_belt_m)
        self._last_belt_m = belt_position_m
        allowed = belt_step + self.jump_m
        quantization = self.quantization_m + (
            self.quantization_per_speed_s + 2.0 * timing_uncertainty_s
        ) * abs(belt_speed_m_s)
        threshold = self.threshold_m + self.threshold_per_speed_s * abs(belt_speed_m_s)
        drifts = [
            d
            for d in (
                self._lead.update(
                    offset_m=None if leading_m is None else leading_m - belt_position_m,
                    allowed_step_m=allowed,
                    quantization_m=quantization,
                    tolerance_m=threshold,
                    unconfirmed=leading_unconfirmed,
                ),
                self._trail.update(
                    offset_m=None if trailing_m is None else trailing_m - belt_position_m,
                    allowed_step_m=allowed,
                    quantization_m=quantization,
                ),
            )
            if d is not None
        ]
        if not drifts:
            if leading_m is None and trailing_m is None:
                # Nothing to follow: forget the history.  (A sample merely held back or
                # still referencing keeps it.)
                self._fused.clear()
                self._track.clear()
                self.last_speed_m_s = None
            return SlipEstimate(
                at_s=now_s, object_speed_m_s=self.last_speed_m_s, statistic=None, slipping=False
            )
        excess = [d.excess_m for d in drifts]
        if same_object and len(drifts) == 2:
            # Both edges of one rigid object: a slip moves both.  Take the smaller drift
            # when they agree in sign and none when they disagree (one edge alone moving
            # is a stretch of a live object, or a false edge such as a stuck beam).
            lead_d, trail_d = excess
            fused = min(lead_d, trail_d, key=abs) if (lead_d > 0) == (trail_d > 0) else 0.0
        else:
            fused = sum(excess) / len(excess)
        self._fused.append(fused)
        drift_m = statistics.median(self._fused)
        self._track.append((now_s, sum(d.raw_m for d in drifts) / len(drifts)))
        speed = None
        if len(self._track) >= 2:
            speed = belt_speed_m_s + _slope(self._track)
        self.last_speed_m_s = speed
        statistic = abs(drift_m)
        # The only object in view with both edges read, one of them not yet giving a
        # drift (settling, referencing, a step held back): the other's drift alone may
        # be that edge's fault (a drifting loop), which the second edge contradicts
        # once it gives one (a rigid object's edges drift together).  Wait for it.
        waiting = (
            same_object and leading_m is not None and trailing_m is not None and len(drifts) < 2
        )
        return SlipEstimate(
            at_s=now_s,
            object_speed_m_s=speed,
            statistic=statistic,
            slipping=statistic > threshold and not waiting,
        )


def _slope(points: deque[tuple[float, float]]) -> float:
    """Least-squares slope of (t, y) pairs (y per second)."""
    n = len(points)
    mean_t = sum(t for t, _ in points) / n
    mean_y = sum(y for _, y in points) / n
    den = sum((t - mean_t) ** 2 for t, _ in points)
    if den == 0.0:
        return 0.0
    return sum((t - mean_t) * (y - mean_y) for t, y in points) / den
