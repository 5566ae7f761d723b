"""System identification of the platform by logarithmic decrement, the paper's (11)-(12).

From a free response x(t) of (10) with no broiler (m_b = 0):

- (11b) ``delta = (1/p) ln(x(t_1) / x(t_{1+p}))`` over p periods between peaks;
- (11a) ``xi = delta / sqrt(4 pi^2 + delta^2)``;
- (12a) ``m_p = 2k (t_d / 2 pi)^2 (1 - xi^2)``;
- (12b) ``c = 4 pi m_p xi / (t_d sqrt(1 - xi^2))``,

with k the stiffness of ONE of the two springs (the platform sits between two) and t_d
the damped period.

(11b) takes two peaks only.  At the gateway's 40 ms polls and the LAH's 5 mm pitch each
peak is off by up to a beam and its instant by up to half a poll, so the two-peak ratio
lost c by some 20 % (as the rig first saw it; the tests show more than 5 %).
:func:`identify_platform` therefore fits the same decrement by least squares over every
peak AND trough above a minimum amplitude:
``e_i = r + s_i A exp(-sigma t_i)`` (s_i = +1 at a peak, -1 at a trough), with the rest
position r fitted too, so a constant offset (half a beam of an edge, a rest estimated
from quantized readings) drops out, and delta = sigma t_d.  The damped period t_d is the
least-squares slope of the extrema's instants against their half-period count.  This is
the one implementation: the rig's analysis of a run (rig/evaluate/analysis.py) calls it.
Pure Python (no numpy): the controller is a production process with few dependencies.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

from controller.errors import ControllerError

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_STEPS = 60
"""Golden-section steps: a bracket shrinks by 0.618^60, below 1e-12 of its width."""
_REFINE_ROUNDS = 4
"""Alternations of sigma and omega in the refinement over all samples."""
_OMEGA_BRACKET = 0.02
"""The refinement seeks omega within 2 % of the extrema's (their t_d errs well under 1 %)."""


@dataclass(frozen=True, kw_only=True)
class Peak:
    """A refined local extremum of the response: instant (s) and value (m)."""

    at_s: float
    value_m: float


@dataclass(frozen=True, kw_only=True)
class Extremum:
    """A refined local maximum (``upper``) or minimum of the response."""

    at_s: float
    value_m: float
    upper: bool


@dataclass(frozen=True, kw_only=True)
class PlatformIdentification:
    """Result of :func:`identify_platform`.

    Attributes:
        delta: logarithmic decrement (11b), per period.
        damping_ratio: xi (11a).
        damped_period_s: t_d (s).
        mass_kg: m_p (12a).
        damping_N_s_m: c (12b), N s/m.
        peaks: the extrema used, each as its displacement from the fitted rest (a trough
            negative).
        rest_m: the fitted rest position r in the caller's coordinates (m).
    """

    delta: float
    damping_ratio: float
    damped_period_s: float
    mass_kg: float
    damping_N_s_m: float
    peaks: tuple[Peak, ...]
    rest_m: float = 0.0


def find_extrema(*, times_s: Sequence[float], positions_m: Sequence[float]) -> tuple[Extremum, ...]:
    """Local maxima and minima, each refined by a parabola through its neighbours.

    A plateau (equal samples, common when a slow peak stays within one beam) counts once:
    the parabola runs through the sample before it, its centre and the sample after it.
    A plateau at either end of the record is not an extremum.

    Raises:
        ControllerError: the sequences differ in length.
    """
    if len(times_s) != len(positions_m):
        raise ControllerError("times and positions must have the same length")
    out: list[Extremum] = []
    n = len(positions_m)
    i = 1
    while i < n - 1:
        j = i
        while j + 1 < n and positions_m[j + 1] == positions_m[i]:
            j += 1
        if j + 1 >= n:
            break
        left, value, right = positions_m[i - 1], positions_m[i], positions_m[j + 1]
        if (value > left and value > right) or (value < left and value < right):
            centre_s = 0.5 * (times_s[i] + times_s[j])
            at_s, peak_m = _parabola_vertex(
                left=(times_s[i - 1] - centre_s, left),
                mid=value,
                right=(times_s[j + 1] - centre_s, right),
            )
            out.append(Extremum(at_s=centre_s + at_s, value_m=peak_m, upper=value > left))
        i = j + 1
    return tuple(out)


def _parabola_vertex(
    *, left: tuple[float, float], mid: float, right: tuple[float, float]
) -> tuple[float, float]:
    """Vertex (offset from the middle point, value) of the parabola through
    (t_l, y_l), (0, mid), (t_r, y_r), t_l < 0 < t_r; kept between t_l and t_r."""
    (t_l, y_l), (t_r, y_r) = left, right
    h_l, h_r = -t_l, t_r
    a = ((y_l - mid) * h_r + (y_r - mid) * h_l) / (h_l * h_r * (h_l + h_r))
    b = ((y_r - mid) - a * h_r * h_r) / h_r
    if a == 0.0:
        return 0.0, mid
    at = min(h_r, max(-h_l, -b / (2.0 * a)))
    return at, mid + b * at + a * at * at


def damping_ratio_from_decrement(delta: float) -> float:
    """(11a): ``xi = delta / sqrt(4 pi^2 + delta^2)``."""
    return delta / math.sqrt(4.0 * math.pi**2 + delta**2)


def _least_squares_line(xs: Sequence[float], ys: Sequence[float]) -> tuple[float, float]:
    """(intercept, slope) of ``y = a + b x`` by least squares (at least 2 distinct x)."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx
    return my - slope * mx, slope


def _envelope_fit(
    used: Sequence[Extremum], sigma: float, t0_s: float
) -> tuple[float, float, float]:
    """For a decay rate sigma: (squared residual, r, A) of the linear least-squares fit
    ``e_i = r + s_i A exp(-sigma (t_i - t0))``."""
    g = [(1.0 if e.upper else -1.0) * math.exp(-sigma * (e.at_s - t0_s)) for e in used]
    y = [e.value_m for e in used]
    n = len(used)
    sg, sgg, sy = sum(g), sum(v * v for v in g), sum(y)
    sgy = sum(a * b for a, b in zip(g, y, strict=True))
    det = n * sgg - sg * sg
    rest = (sgg * sy - sg * sgy) / det
    amplitude = (n * sgy - sg * sy) / det
    residual = sum((v - rest - amplitude * w) ** 2 for v, w in zip(y, g, strict=True))
    return residual, rest, amplitude


def _golden_minimum(f: Callable[[float], float], lo: float, hi: float) -> float:
    """Minimum of a unimodal f on [lo, hi] by golden-section search (fixed step count)."""
    a, b = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    fa, fb = f(a), f(b)
    for _ in range(_GOLDEN_STEPS):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - _GOLDEN * (hi - lo)
            fa = f(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + _GOLDEN * (hi - lo)
            fb = f(b)
    return 0.5 * (lo + hi)


def _solve_3x3(a: list[list[float]], b: list[float]) -> list[float] | None:
    """x with a x = b by Cramer's rule; None when a is singular."""

    def det(m: list[list[float]]) -> float:
        return (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )

    d = det(a)
    if d == 0.0:
        return None
    out = []
    for col in range(3):
        m = [[b[r] if c == col else a[r][c] for c in range(3)] for r in range(3)]
        out.append(det(m) / d)
    return out


def _response_fit(
    times_s: Sequence[float], positions_m: Sequence[float], sigma: float, omega: float
) -> tuple[float, float]:
    """For a decay rate sigma and a damped angular frequency omega: (squared residual, r)
    of the linear least-squares fit ``x = r + exp(-sigma t) (a cos(omega t) + b sin(omega t))``
    over the samples (t from the first)."""
    t0 = times_s[0]
    rows = []
    for t in times_s:
        envelope = math.exp(-sigma * (t - t0))
        rows.append(
            (1.0, envelope * math.cos(omega * (t - t0)), envelope * math.sin(omega * (t - t0)))
        )
    normal = [[sum(r[i] * r[j] for r in rows) for j in range(3)] for i in range(3)]
    rhs = [sum(r[i] * y for r, y in zip(rows, positions_m, strict=True)) for i in range(3)]
    p = _solve_3x3(normal, rhs)
    if p is None:
        return math.inf, 0.0
    residual = sum(
        (y - p[0] - p[1] * r[1] - p[2] * r[2]) ** 2 for r, y in zip(rows, positions_m, strict=True)
    )
    return residual, p[0]


@dataclass(frozen=True, kw_only=True)
class _ExtremaFit:
    used: tuple[Extremum, ...]
    half_period_s: float
    damped_period_s: float
    sigma: float
    rest_m: float


def _fit_extrema(
    extrema: Sequence[Extremum], *, rest_m: float, min_amplitude_m: float
) -> _ExtremaFit:
    """The least-squares decrement over the extrema at least ``min_amplitude_m`` from
    ``rest_m``: t_d from their instants, sigma and the rest from their values."""
    used = tuple(
        e for e in extrema if (e.value_m - rest_m) * (1 if e.upper else -1) >= min_amplitude_m
    )
    if len(used) < 3 or all(e.upper for e in used) or not any(e.upper for e in used):
        raise ControllerError(
            f"need at least 3 extrema, peaks and troughs, above {min_amplitude_m} m "
            f"from the rest; found {len(used)}"
        )
    spacing = sorted(b.at_s - a.at_s for a, b in itertools.pairwise(used))
    half_period_s = spacing[len(spacing) // 2]
    t0 = used[0].at_s
    counts = [round((e.at_s - t0) / half_period_s) for e in used]
    if any(b <= a for a, b in itertools.pairwise(counts)):
        raise ControllerError("two extrema within one half period: not a free response")
    t_d = 2.0 * _least_squares_line([float(c) for c in counts], [e.at_s for e in used])[1]
    span_s = used[-1].at_s - t0
    sigma = _golden_minimum(partial(_envelope_residual, used, t0_s=t0), 0.0, 10.0 / span_s)
    return _ExtremaFit(
        used=used,
        half_period_s=half_period_s,
        damped_period_s=t_d,
        sigma=sigma,
        rest_m=_envelope_fit(used, sigma, t0)[1],
    )


def _envelope_residual(used: Sequence[Extremum], sigma: float, *, t0_s: float) -> float:
    return _envelope_fit(used, sigma, t0_s)[0]


def _response_residual(
    times_s: Sequence[float], positions_m: Sequence[float], sigma: float, *, omega: float
) -> float:
    return _response_fit(times_s, positions_m, sigma, omega)[0]


def _response_residual_by_omega(
    times_s: Sequence[float], positions_m: Sequence[float], omega: float, *, sigma: float
) -> float:
    return _response_fit(times_s, positions_m, sigma, omega)[0]


def identify_platform(
    *,
    times_s: Sequence[float],
    positions_m: Sequence[float],
    spring_stiffness_N_m: float,
    min_amplitude_m: float = 0.02,
) -> PlatformIdentification:
    """Identify m_p and c from a sampled free response by (11)-(12), the decrement fitted
    by least squares over every extremum (see the module docstring).

    Args:
        times_s: sample instants (s), increasing.
        positions_m: platform displacement from rest (m) as well as it is known: a
            constant offset of a few millimetres (an edge's half beam) is fitted.
        spring_stiffness_N_m: k of one spring (Table V: 267 N/m); (12a) uses 2k.
        min_amplitude_m: extrema closer to the rest are left out: within a few beam
            pitches of the rest the quantization rules them (default 20 mm, 4 pitches
            of the LAH's 5 mm).

    Raises:
        ControllerError: fewer than 3 extrema above the minimum amplitude, no peak or no
            trough among them, or two in the same half period.
    """
    if spring_stiffness_N_m <= 0.0 or min_amplitude_m <= 0.0:
        raise ControllerError("spring stiffness and minimum amplitude must be positive")
    extrema = find_extrema(times_s=times_s, positions_m=positions_m)
    fit = _ExtremaFit(used=(), half_period_s=0.0, damped_period_s=0.0, sigma=0.0, rest_m=0.0)
    for _ in range(3):  # the selection by amplitude depends on the rest: refit twice
        fit = _fit_extrema(extrema, rest_m=fit.rest_m, min_amplitude_m=min_amplitude_m)
    used = fit.used
    # Refinement over every sample between the first and the last extremum used: each
    # extremum carries the quantization of the three samples around it, the fit of the
    # response itself averages that of every sample (some 10 a period at 40 ms).
    margin_s = fit.half_period_s / 2.0
    window = [
        (t, x)
        for t, x in zip(times_s, positions_m, strict=True)
        if used[0].at_s - margin_s <= t <= used[-1].at_s + margin_s
    ]
    w_times, w_positions = [t for t, _ in window], [x for _, x in window]
    span_s = used[-1].at_s - used[0].at_s
    sigma, omega = fit.sigma, 2.0 * math.pi / fit.damped_period_s
    for _ in range(_REFINE_ROUNDS):
        sigma = _golden_minimum(
            partial(_response_residual, w_times, w_positions, omega=omega),
            0.0,
            2.0 * sigma + 1.0 / span_s,
        )
        omega = _golden_minimum(
            partial(_response_residual_by_omega, w_times, w_positions, sigma=sigma),
            omega * (1.0 - _OMEGA_BRACKET),
            omega * (1.0 + _OMEGA_BRACKET),
        )
    t_d = 2.0 * math.pi / omega
    rest = _response_fit(w_times, w_positions, sigma, omega)[1]
    peaks = tuple(Peak(at_s=e.at_s, value_m=e.value_m - rest) for e in used)
    return identification_from_decrement(
        delta=sigma * t_d,
        damped_period_s=t_d,
        spring_stiffness_N_m=spring_stiffness_N_m,
        peaks=peaks,
        rest_m=rest,
    )


def identification_from_decrement(
    *,
    delta: float,
    damped_period_s: float,
    spring_stiffness_N_m: float,
    peaks: tuple[Peak, ...],
    rest_m: float = 0.0,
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
        rest_m=rest_m,
    )
