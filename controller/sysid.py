"""System identification of the platform by logarithmic decrement, the paper's (11)-(12).

From a free response x(t) of (10) with no broiler (m_b = 0):

- (11b) ``delta = (1/p) ln(x(t_1) / x(t_{1+p}))`` over p periods between peaks;
- (11a) ``xi = delta / sqrt(4 pi^2 + delta^2)``;
- (12a) ``m_p = 2k (t_d / 2 pi)^2 (1 - xi^2)``;
- (12b) ``c = 4 pi m_p xi / (t_d sqrt(1 - xi^2))``,

with k the stiffness of ONE of the two springs (the platform sits between two) and t_d
the damped period, measured here as the mean spacing of the peaks.  Peaks of sampled
data are refined with a parabola through the three samples around each maximum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from controller.errors import ControllerError


@dataclass(frozen=True, kw_only=True)
class Peak:
    """A refined local maximum of the response: instant (s) and value (m)."""

    at_s: float
    value_m: float


@dataclass(frozen=True, kw_only=True)
class PlatformIdentification:
    """Result of :func:`identify_platform`.

    Attributes:
        delta: logarithmic decrement (11b), per period.
        damping_ratio: xi (11a).
        damped_period_s: t_d (s).
        mass_kg: m_p (12a).
        damping_N_s_m: c (12b), N s/m.
        peaks: the peaks used.
    """

    delta: float
    damping_ratio: float
    damped_period_s: float
    mass_kg: float
    damping_N_s_m: float
    peaks: tuple[Peak, ...]


def find_peaks(*, times_s: Sequence[float], positions_m: Sequence[float]) -> tuple[Peak, ...]:
    """Positive local maxima, each refined by a parabola through its 3 samples.

    Raises:
        ControllerError: the sequences differ in length.
    """
    if len(times_s) != len(positions_m):
        raise ControllerError("times and positions must have the same length")
    peaks: list[Peak] = []
    for i in range(1, len(positions_m) - 1):
        left, mid, right = positions_m[i - 1], positions_m[i], positions_m[i + 1]
        if mid <= 0.0 or not (mid > left and mid >= right):
            continue
        curvature = left - 2.0 * mid + right
        step_s = (times_s[i + 1] - times_s[i - 1]) / 2.0
        shift = 0.0 if curvature == 0.0 else 0.5 * (left - right) / curvature
        value = mid - 0.25 * (left - right) * shift
        peaks.append(Peak(at_s=times_s[i] + shift * step_s, value_m=value))
    return tuple(peaks)


def damping_ratio_from_decrement(delta: float) -> float:
    """(11a): ``xi = delta / sqrt(4 pi^2 + delta^2)``."""
    return delta / math.sqrt(4.0 * math.pi**2 + delta**2)


def identify_platform(
    *,
    times_s: Sequence[float],
    positions_m: Sequence[float],
    spring_stiffness_N_m: float,
    periods: int | None = None,
) -> PlatformIdentification:
    """Identify m_p and c from a sampled free response by (11)-(12).

    Args:
        times_s: sample instants (s), increasing.
        positions_m: platform displacement from rest (m).
        spring_stiffness_N_m: k of one spring (Table V: 267 N/m); (12a) uses 2k.
        periods: p of (11b); default: from the first to the last peak found.

    Raises:
        ControllerError: fewer than two positive peaks, or p out of range.
    """
    peaks = find_peaks(times_s=times_s, positions_m=positions_m)
    if len(peaks) < 2:
        raise ControllerError(f"need at least 2 positive peaks, found {len(peaks)}")
    p = len(peaks) - 1 if periods is None else periods
    if not 1 <= p <= len(peaks) - 1:
        raise ControllerError(f"periods p = {p} out of 1..{len(peaks) - 1}")
    used = peaks[: p + 1]
    return identification_from_decrement(
        delta=math.log(used[0].value_m / used[-1].value_m) / p,
        damped_period_s=(used[-1].at_s - used[0].at_s) / p,
        spring_stiffness_N_m=spring_stiffness_N_m,
        peaks=used,
    )


def identification_from_decrement(
    *,
    delta: float,
    damped_period_s: float,
    spring_stiffness_N_m: float,
    peaks: tuple[Peak, ...],
) -> PlatformIdentification:
    """Mass (12a) and damping (12b) from the decrement delta, the damped period and the
    known spring stiffness."""
    xi = damping_ratio_from_decrement(delta)
    t_d = damped_period_s
    mass = 2.0 * spring_stiffness_N_m * (t_d / (2.0 * math.pi)) ** 2 * (1.0 - xi**2)
    damping = 4.0 * math.pi * mass * xi / (t_d * math.sqrt(1.0 - xi**2))
    return PlatformIdentification(
        delta=delta,
        damping_ratio=xi,
        damped_period_s=t_d,
        mass_kg=mass,
        damping_N_s_m=damping,
        peaks=peaks,
    )
