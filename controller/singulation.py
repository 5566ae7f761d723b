"""Singulation: spacing, the law (14), the envelope (15), the sampling bound (13), the trigger.

Pure functions and small stateful estimators; no I/O, no clock reads (``now_s`` is
always an argument).

- (13) ``v_max * t_s <= 0.5 r_s``: the longest poll period that resolves a feature.
- (14) ``v_d(t) = d_x (E_D - E_T) / (t_c - t)``, 0 <= t < t_c: the C1 speed that brings
  the object's front to E_D at the end of the cycle; clamped to [v_min, v_max].  Ours,
  :func:`lag_aware_speed_m_s`: the same target through C1's first-order lag (9).
- (15) the conservative spacing envelope d_min <= d_s <= d_max with (15a)-(15c).
- The trigger: predict the instant the front edge reaches E_D from the belt position
  and speed (drive actual values) and the front's offset on the belt (LAH), and
  schedule the singulator's set-point for that instant between polls, instead of
  acting at the first poll after it (the baseline, whose error reaches v * t_s).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from controller.errors import ControllerError

STANDARD_GRAVITY_M_S2 = 9.80665


def max_sample_period_s(*, feature_size_m: float, max_speed_m_s: float) -> float:
    """(13): the longest t_s with ``v_max * t_s <= 0.5 r_s`` (s).

    Raises:
        ControllerError: a non-positive size or speed.
    """
    if feature_size_m <= 0.0 or max_speed_m_s <= 0.0:
        raise ControllerError("feature size and speed must be > 0")
    return 0.5 * feature_size_m / max_speed_m_s


@dataclass(frozen=True, kw_only=True)
class SpacingEnvelope:
    """(15): the spacing bounds for one cycle time.

    Attributes:
        slip_time_s: t_s of (15c), the time the belt needs before it may accelerate at
            the friction limit (s).  Not the poll period.
        d_min_m: lower spacing bound (m).
        d_max_m: upper spacing bound (m).
    """

    slip_time_s: float
    d_min_m: float
    d_max_m: float

    def admits(self, spacing_m: float) -> bool:
        """True when ``d_min <= spacing <= d_max``."""
        return self.d_min_m <= spacing_m <= self.d_max_m


def spacing_envelope(
    *,
    cycle_s: float,
    tau_s: float,
    mu: float,
    v_min_m_s: float,
    v_max_m_s: float,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
) -> SpacingEnvelope:
    """(15a)-(15c) for a first-order conveyor (tau) and Coulomb friction (mu).

    Raises:
        ControllerError: non-positive cycle, tau or mu, or ``v_max <= v_min``.
    """
    if cycle_s <= 0.0 or tau_s <= 0.0 or mu <= 0.0:
        raise ControllerError("cycle time, tau and mu must be > 0")
    dv = v_max_m_s - v_min_m_s
    if dv <= 0.0:
        raise ControllerError(f"v_max ({v_max_m_s}) must exceed v_min ({v_min_m_s})")
    friction_term = mu * gravity_m_s2 * tau_s
    slip_time_s = 0.0 if friction_term >= dv else -tau_s * math.log(friction_term / dv)
    bracket = (
        (cycle_s - slip_time_s) / tau_s
        + math.exp(-cycle_s / tau_s)
        - math.exp(-slip_time_s / tau_s)
    )
    d_max = cycle_s * v_min_m_s + dv * tau_s * bracket
    d_min = cycle_s * v_max_m_s - dv * tau_s * bracket
    return SpacingEnvelope(slip_time_s=slip_time_s, d_min_m=d_min, d_max_m=d_max)


def spacings_m(front_positions_m: Sequence[float]) -> list[float]:
    """Front-to-front spacings d_s between consecutive objects (m, each >= 0).

    The positions may come in any order; they are sorted downstream-first.
    """
    ordered = sorted(front_positions_m, reverse=True)
    return [a - b for a, b in itertools.pairwise(ordered)]


def desired_speed_m_s(
    *,
    distance_to_go_m: float,
    elapsed_s: float,
    cycle_s: float,
    v_min_m_s: float,
    v_max_m_s: float,
) -> float:
    """(14) ``v_d = (E_D - E) / (t_c - t)`` clamped to [v_min, v_max] (m/s).

    At or past the end of the cycle with distance still to go the law asks for
    infinite speed: the result is v_max.  With nothing left to go it is v_min.

    Raises:
        ControllerError: ``cycle_s`` <= 0 or ``v_max < v_min``.
    """
    if cycle_s <= 0.0:
        raise ControllerError(f"cycle time must be > 0 s, got {cycle_s}")
    if v_max_m_s < v_min_m_s:
        raise ControllerError("v_max must be >= v_min")
    if distance_to_go_m <= 0.0:
        return v_min_m_s
    time_left_s = cycle_s - elapsed_s
    if time_left_s <= 0.0:
        return v_max_m_s
    return min(v_max_m_s, max(v_min_m_s, distance_to_go_m / time_left_s))


def lag_aware_speed_m_s(
    *,
    distance_to_go_m: float,
    elapsed_s: float,
    cycle_s: float,
    belt_speed_m_s: float,
    tau_s: float,
    v_min_m_s: float,
    v_max_m_s: float,
) -> float:
    """(14) for a first-order conveyor (9): the constant command u that covers the distance
    in the time left, given the belt's present speed v and its lag tau.

    Holding u for the remaining time T, a first-order belt travels
    ``u T + (v - u) tau (1 - exp(-T / tau))``; solving for u gives
    ``u = (D - v k) / (T - k)`` with ``k = tau (1 - exp(-T / tau))``.  With tau -> 0 this
    is (14).  Re-evaluated every poll, clamped to [v_min, v_max] (m/s).

    Raises:
        ControllerError: ``cycle_s`` <= 0, ``tau_s`` < 0 or ``v_max < v_min``.
    """
    if cycle_s <= 0.0 or tau_s < 0.0:
        raise ControllerError("cycle time must be > 0 s and tau >= 0 s")
    if v_max_m_s < v_min_m_s:
        raise ControllerError("v_max must be >= v_min")
    if distance_to_go_m <= 0.0:
        return v_min_m_s
    time_left_s = cycle_s - elapsed_s
    if time_left_s <= 0.0:
        return v_max_m_s
    k = 0.0 if tau_s == 0.0 else tau_s * (1.0 - math.exp(-time_left_s / tau_s))
    if time_left_s - k <= 1e-9:
        return v_max_m_s
    command = (distance_to_go_m - belt_speed_m_s * k) / (time_left_s - k)
    return min(v_max_m_s, max(v_min_m_s, command))


def belt_travel_m(
    *,
    time_s: float,
    speed_m_s: float,
    command_m_s: float,
    tau_s: float,
    ramp_m_s2: float,
    demand_m_s: float | None = None,
    step_s: float = 0.005,
) -> float:
    """How far a belt at ``speed`` travels in ``time_s`` (m) when commanded to
    ``command``: the drive's demand ramps from ``demand`` (default: the belt's speed) at
    ``ramp`` and the belt follows it through its first-order lag tau (9).  Stepped at
    ``step_s`` (the lag integrated exactly over each step, the demand held), so within
    a millimetre over a second's travel.

    Raises:
        ControllerError: non-positive tau, ramp or step.
    """
    if tau_s <= 0.0 or ramp_m_s2 <= 0.0 or step_s <= 0.0:
        raise ControllerError("tau, ramp and step must be > 0")
    speed = speed_m_s
    demand = speed_m_s if demand_m_s is None else demand_m_s
    travel = 0.0
    steps = max(0, math.ceil(time_s / step_s - 1e-9))
    # The arithmetic of the plain loop, operation for operation (the same floats): a
    # full step's ramp bounds and decay, which every step but a short last one uses,
    # are worked out once, and min/max are written as the comparisons they make. The
    # core calls this every poll of a cycle, for up to a second of 5 ms steps.
    full_hi = ramp_m_s2 * step_s
    full_lo = -ramp_m_s2 * step_s
    full_decay = 1.0 - math.exp(-step_s / tau_s)
    for k in range(steps):
        rest = time_s - k * step_s
        if rest < step_s:  # min(step_s, rest) is rest only then
            dt, hi, lo = rest, ramp_m_s2 * rest, -ramp_m_s2 * rest
            decay = 1.0 - math.exp(-rest / tau_s)
        else:
            dt, hi, lo, decay = step_s, full_hi, full_lo, full_decay
        gap = command_m_s - demand
        bounded = gap if gap < hi else hi  # min(hi, gap)
        demand += bounded if bounded > lo else lo  # max(lo, ...)
        travel += demand * dt + (speed - demand) * tau_s * decay
        speed += (demand - speed) * decay
    return travel


def time_to_travel_s(
    *,
    distance_m: float,
    speed_m_s: float,
    command_m_s: float,
    tau_s: float,
    ramp_m_s2: float,
    limit_s: float,
    step_s: float = 0.005,
) -> float:
    """How long a belt at ``speed`` commanded to ``command`` takes to travel
    ``distance_m`` (s; as :func:`belt_travel_m`), at most ``limit_s``.

    Raises:
        ControllerError: non-positive tau, ramp or step.
    """
    if tau_s <= 0.0 or ramp_m_s2 <= 0.0 or step_s <= 0.0:
        raise ControllerError("tau, ramp and step must be > 0")
    demand = speed = speed_m_s
    travel = elapsed = 0.0
    while travel < distance_m and elapsed < limit_s:
        demand += max(-ramp_m_s2 * step_s, min(ramp_m_s2 * step_s, command_m_s - demand))
        decay = 1.0 - math.exp(-step_s / tau_s)
        travel += demand * step_s + (speed - demand) * tau_s * decay
        speed += (demand - speed) * decay
        if speed <= 1e-6 and demand <= 0.0:
            return limit_s
        elapsed += step_s
    return min(elapsed, limit_s)


def min_travel_m(
    *, time_s: float, speed_m_s: float, tau_s: float, decel_m_s2: float, v_min_m_s: float
) -> float:
    """The least distance a belt at ``speed`` covers in ``time_s`` (m), commanded to v_min.

    The drive ramps its demand down at ``decel`` (its profile deceleration, below the
    friction limit) and the belt follows the demand through its first-order lag tau, which
    adds ``(v - v_min) tau`` once the demand has settled.  Taken as if the ramp and the lag
    were over within ``time_s`` (a shorter time covers less: the figure is an upper bound
    of the least travel, the safe side for :func:`blind_speed_m_s`).
    """
    excess = max(0.0, speed_m_s - v_min_m_s)
    return v_min_m_s * time_s + excess * tau_s + excess**2 / (2.0 * decel_m_s2)


def max_travel_m(
    *, time_s: float, speed_m_s: float, tau_s: float, accel_m_s2: float, v_max_m_s: float
) -> float:
    """The most distance a belt at ``speed`` covers in ``time_s`` (m), commanded to v_max
    (the ramp at ``accel`` and the lag tau lose ``(v_max - v)(tau + (v_max - v) / 2a)``
    against running at v_max throughout; 0 at the least)."""
    short = max(0.0, v_max_m_s - speed_m_s)
    return max(0.0, v_max_m_s * time_s - short * tau_s - short**2 / (2.0 * accel_m_s2))


def blind_speed_m_s(
    *,
    elapsed_s: float,
    cycle_s: float,
    sighting_m: float,
    tau_s: float,
    decel_m_s2: float,
    v_min_m_s: float,
    v_max_m_s: float,
    sighting_delay_s: float = 0.0,
) -> float | None:
    """C1's speed while no next object is known: the fastest from which an object first
    seen now, ``sighting_m`` upstream of E_D (the LAV's distance to E_D), can still be
    slowed to reach E_D no earlier than the cycle's end (m/s, in [v_min, v_max]).
    ``sighting_delay_s``: from the object's front reaching the sighting point to the law
    acting on it (the LAV's latency, a poll of quantization, a poll of processing): the
    belt runs on at its speed meanwhile, which adds that time to the lag's.

    Running faster shortens the wait for an object farther upstream; running slower
    than this wastes the time an unseen object could have gained.  From speed v the
    belt covers at least :func:`min_travel_m` in the time left T; the bound is the v at
    which that equals ``sighting_m``: with x = v - v_min, ``x^2 / 2a + x tau = D - v_min T``.
    None when even a belt at v_max could no longer bring an object seen now to E_D by the
    cycle's end (the cycle is lost to an object not yet seen).
    """
    time_left_s = cycle_s - elapsed_s
    if time_left_s <= 0.0 or v_max_m_s * time_left_s < sighting_m:
        return None
    slack = sighting_m - v_min_m_s * time_left_s
    if slack <= 0.0:
        return v_min_m_s
    a_tau = decel_m_s2 * (tau_s + sighting_delay_s)
    excess = -a_tau + math.sqrt(a_tau * a_tau + 2.0 * decel_m_s2 * slack)
    return min(v_max_m_s, v_min_m_s + excess)


def arrival_cap_m_s(
    *,
    distance_m: float,
    arrival_speed_m_s: float,
    belt_speed_m_s: float,
    tau_s: float,
    decel_m_s2: float,
    v_min_m_s: float,
) -> float:
    """The fastest command now that leaves the belt, when it has covered ``distance_m``,
    no more able to run on than a belt at ``arrival_speed`` would be (m/s).

    Commanded to v_min, a belt at speed b whose drive demand is u still covers
    ``v_min T + (b - v_min) tau + (u - v_min)^2 / 2a`` (the lag's tail and the ramp's);
    the part above v_min shrinks by what the belt covers above v_min meanwhile.  So the
    demand may be as high as keeps ``(u - v_min)^2 / 2a + (b - v_min) tau`` within that
    share of ``distance_m`` plus the same part for a belt at the arrival speed.
    Re-evaluated every poll as C1's cap, it brings the belt down as the distance runs out.
    """
    excess_c = max(0.0, arrival_speed_m_s - v_min_m_s)
    # Of the distance, v_min's share (v_min times the time it takes at the belt's speed)
    # does not wear the run-on down.
    above = max(0.0, distance_m) * max(0.0, 1.0 - v_min_m_s / max(belt_speed_m_s, 1e-9))
    budget = (
        above
        + excess_c * tau_s
        + excess_c**2 / (2.0 * decel_m_s2)
        - max(0.0, belt_speed_m_s - v_min_m_s) * tau_s
    )
    if budget <= 0.0:
        return v_min_m_s
    return v_min_m_s + math.sqrt(2.0 * decel_m_s2 * budget)


@dataclass(frozen=True, kw_only=True)
class ObservableEnvelope:
    """The spacings this sensor geometry lets the controller hold t_c for.

    Attributes:
        d_min_m: the least front-to-front spacing (m): an object already seen at the
            cycle's start, with the belt at ``start_speed``, must be slowed to arrive no
            earlier than t_c.
        d_max_m: the largest (m): an object farther than the sighting distance is seen
            only when it reaches the LAV, and with the belt under :func:`blind_speed_m_s`
            it must get there while an object seen then can still make t_c.
        sighting_deadline_s: after the cycle's start, the last instant an object first
            seen at the LAV can still be presented at t_c (s).
    """

    d_min_m: float
    d_max_m: float
    sighting_deadline_s: float

    def admits(self, spacing_m: float) -> bool:
        """True when ``d_min <= spacing <= d_max``."""
        return self.d_min_m <= spacing_m <= self.d_max_m


def observable_envelope(
    *,
    cycle_s: float,
    sighting_m: float,
    tau_s: float,
    accel_m_s2: float,
    decel_m_s2: float,
    v_min_m_s: float,
    v_max_m_s: float,
    start_speed_m_s: float,
    sighting_delay_s: float = 0.0,
    step_s: float = 0.001,
) -> ObservableEnvelope:
    """The envelope of spacings the controller can hold t_c for with this geometry.

    Simulates the belt from the cycle's start at ``start_speed`` under
    :func:`blind_speed_m_s` (the demand ramped at ``accel``/``decel``, the belt through
    its lag tau) until the sighting deadline: d_max is the sighting distance plus the
    travel by then.  d_min is the least travel in t_c from ``start_speed`` (an object
    closer than that arrives early whatever the belt does).  For the worst case take
    ``start_speed`` = v_min for d_max and v_max for d_min (the speed the last cycle left).

    Raises:
        ControllerError: non-positive cycle, distance, lag or ramps, or v_max <= v_min.
    """
    if cycle_s <= 0.0 or sighting_m <= 0.0 or tau_s <= 0.0 or step_s <= 0.0:
        raise ControllerError("cycle, sighting distance, tau and step must be > 0")
    if accel_m_s2 <= 0.0 or decel_m_s2 <= 0.0 or v_max_m_s <= v_min_m_s:
        raise ControllerError("ramps must be > 0 and v_max must exceed v_min")
    demand = speed = start_speed_m_s
    travel = 0.0
    deadline = 0.0
    steps = int(cycle_s / step_s)
    for k in range(steps):
        t = k * step_s
        # still in time for an object seen now, from the belt's present speed?
        if (
            max_travel_m(
                time_s=cycle_s - t,
                speed_m_s=speed,
                tau_s=tau_s,
                accel_m_s2=accel_m_s2,
                v_max_m_s=v_max_m_s,
            )
            < sighting_m
        ):
            break
        deadline = t
        command = blind_speed_m_s(
            elapsed_s=t,
            cycle_s=cycle_s,
            sighting_m=sighting_m,
            tau_s=tau_s,
            decel_m_s2=decel_m_s2,
            v_min_m_s=v_min_m_s,
            v_max_m_s=v_max_m_s,
            sighting_delay_s=sighting_delay_s,
        )
        target = v_max_m_s if command is None else command
        ramp = accel_m_s2 if target > demand else decel_m_s2
        demand += max(-ramp * step_s, min(ramp * step_s, target - demand))
        speed += (demand - speed) * step_s / tau_s
        travel += speed * step_s
    d_min = min_travel_m(
        time_s=cycle_s,
        speed_m_s=start_speed_m_s,
        tau_s=tau_s,
        decel_m_s2=decel_m_s2,
        v_min_m_s=v_min_m_s,
    )
    return ObservableEnvelope(
        d_min_m=d_min, d_max_m=sighting_m + travel, sighting_deadline_s=deadline
    )


@dataclass(kw_only=True)
class FrontEdgeEstimator:
    """The front edge of one object as ``belt position + offset``.

    The LAH's leading edge is quantized to the beam pitch: a front anywhere in
    [beam, beam + pitch) reads that beam, so each sample is centred by half a pitch and
    the offset to the belt position (drive encoder, fine) is averaged over the last
    ``window`` samples.  Because the object moves several pitches per poll, the
    quantization error dithers and the mean converges.

    Attributes:
        pitch_m: LAH beam pitch (m).
        window: samples averaged.
        jump_m: a step of the raw offset larger than this restarts the average (the
            leading signal now belongs to another object).
    """

    pitch_m: float
    window: int = 8
    jump_m: float = 0.03
    _offsets: deque[float] = field(init=False, repr=False)
    _last_belt_m: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ControllerError("window must be >= 1")
        self._offsets = deque(maxlen=self.window)

    def reset(self) -> None:
        """Forget the samples (object gone)."""
        self._offsets.clear()
        self._last_belt_m = None

    @property
    def samples(self) -> int:
        """Number of samples in the average."""
        return len(self._offsets)

    def update(self, *, leading_m: float | None, belt_position_m: float) -> None:
        """Add one poll's leading-edge reading (m) at the belt position (m).

        A step of the offset larger than the belt's own step plus ``jump_m`` restarts
        the average (another object); an object held still moves its offset by the
        belt's step and is followed, with the window's lag.
        """
        if leading_m is None:
            return
        offset = leading_m + 0.5 * self.pitch_m - belt_position_m
        if self._offsets and self._last_belt_m is not None:
            allowed = abs(belt_position_m - self._last_belt_m) + self.jump_m
            if abs(offset - self._offsets[-1]) > allowed:
                self._offsets.clear()
        self._last_belt_m = belt_position_m
        self._offsets.append(offset)

    def front_m(self, *, belt_position_m: float) -> float | None:
        """Estimated front position (m) at a belt position, ``None`` without samples."""
        if not self._offsets:
            return None
        return belt_position_m + sum(self._offsets) / len(self._offsets)


def predict_crossing_at_s(
    *,
    now_s: float,
    front_m: float,
    target_m: float,
    speed_m_s: float,
    accel_m_s2: float = 0.0,
) -> float | None:
    """Instant (s) the front reaches ``target_m`` moving at ``speed`` (and ``accel``).

    Returns ``now_s`` if the front is already there, ``None`` if it never gets there
    (not moving towards the target).
    """
    gap_m = target_m - front_m
    if gap_m <= 0.0:
        return now_s
    if abs(accel_m_s2) < 1e-9:
        return None if speed_m_s <= 0.0 else now_s + gap_m / speed_m_s
    disc = speed_m_s**2 + 2.0 * accel_m_s2 * gap_m
    if disc < 0.0:
        return None
    root = (-speed_m_s + math.sqrt(disc)) / accel_m_s2
    return None if root < 0.0 else now_s + root


@dataclass(frozen=True, kw_only=True)
class TriggerPlan:
    """When to send the singulator's new set-point (s, runtime clock)."""

    fire_at_s: float
    predicted_crossing_at_s: float


def plan_trigger(
    *,
    now_s: float,
    next_poll_at_s: float,
    crossing_at_s: float | None,
    latency_s: float = 0.0,
) -> TriggerPlan | None:
    """Schedule the set-point for the crossing when it falls before the next poll.

    The command is sent ``latency_s`` early to cover the bus and drive reaction.  A
    crossing after the next poll is left to that poll (a fresher estimate).  A crossing
    already past fires now.
    """
    if crossing_at_s is None:
        return None
    fire_at_s = crossing_at_s - latency_s
    if fire_at_s >= next_poll_at_s:
        return None
    return TriggerPlan(fire_at_s=max(now_s, fire_at_s), predicted_crossing_at_s=crossing_at_s)


def baseline_trigger_due(*, measured_front_m: float | None, target_m: float) -> bool:
    """Act-at-next-poll baseline: fire at the first poll whose reading is at E_D."""
    return measured_front_m is not None and measured_front_m >= target_m
