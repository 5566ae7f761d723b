"""Logarithmic decrement (11)-(12) recovers m_p and c from a free response: Table V's
platform, and three others read the way the controller reads them (5 mm beams, 40 ms)."""

from __future__ import annotations

import math

import pytest

from controller.errors import ControllerError
from controller.sysid import damping_ratio_from_decrement, find_extrema, identify_platform

# Table V
M_P_KG = 2.1945
C_N_S_M = 2.9317
K_N_M = 267.0  # one spring; the platform sits between two


LAH_PITCH_M = 0.005
POLL_S = 0.04


def free_response(
    *,
    period_s: float,
    duration_s: float,
    x0_m: float = 0.15,
    mass_kg: float = M_P_KG,
    damping_N_s_m: float = C_N_S_M,
    spring_N_m: float = K_N_M,
    first_sample_s: float = 0.0,
) -> tuple[list[float], list[float]]:
    """Closed form (10b) with m_b = 0 (m x'' + c x' + 2k x = 0 released from x0 at rest at
    t = 0), sampled every period_s from first_sample_s."""
    wn = math.sqrt(2 * spring_N_m / mass_kg)
    xi = damping_N_s_m / (2 * mass_kg * wn)
    wd = wn * math.sqrt(1 - xi * xi)
    times = [first_sample_s + i * period_s for i in range(int(duration_s / period_s) + 1)]
    xs = [
        x0_m * math.exp(-xi * wn * t) / math.sqrt(1 - xi * xi) * math.sin(wd * t + math.acos(xi))
        for t in times
    ]
    return times, xs


def test_closed_form_matches_paper_md_derived_numbers() -> None:
    wn = math.sqrt(2 * K_N_M / M_P_KG)
    xi = C_N_S_M / (2 * M_P_KG * wn)
    # PAPER.md: w_n = 15.60 rad/s, xi = 0.043, t_d = 0.403 s
    assert wn == pytest.approx(15.60, abs=0.005)
    assert xi == pytest.approx(0.043, abs=0.0005)
    assert 2 * math.pi / (wn * math.sqrt(1 - xi * xi)) == pytest.approx(0.403, abs=0.0005)


def test_log_decrement_recovers_table_v_from_finely_sampled_response() -> None:
    times, xs = free_response(period_s=0.001, duration_s=3.0)
    ident = identify_platform(times_s=times, positions_m=xs, spring_stiffness_N_m=K_N_M)
    assert ident.damped_period_s == pytest.approx(0.403, abs=0.0005)
    assert ident.mass_kg == pytest.approx(M_P_KG, rel=0.002)
    assert ident.damping_N_s_m == pytest.approx(C_N_S_M, rel=0.01)


def test_log_decrement_at_the_gateway_poll_rate() -> None:
    # At t_s = 40 ms there are only 10 samples per period; unquantized, the fit over the
    # samples between the extrema leaves nothing but rounding
    times, xs = free_response(period_s=0.04, duration_s=4.0)
    ident = identify_platform(times_s=times, positions_m=xs, spring_stiffness_N_m=K_N_M)
    assert ident.mass_kg == pytest.approx(M_P_KG, rel=0.002)
    assert ident.damping_N_s_m == pytest.approx(C_N_S_M, rel=0.01)


def test_damping_ratio_11a() -> None:
    # delta = 2 pi xi / sqrt(1 - xi^2) inverted by (11a)
    xi = 0.043
    delta = 2 * math.pi * xi / math.sqrt(1 - xi * xi)
    assert damping_ratio_from_decrement(delta) == pytest.approx(xi, rel=1e-12)


def test_too_few_peaks_raise() -> None:
    with pytest.raises(ControllerError):
        identify_platform(
            times_s=[0.0, 0.1, 0.2], positions_m=[0.1, 0.05, 0.0], spring_stiffness_N_m=K_N_M
        )


def lah_displacement(xs: list[float], *, rest_m: float) -> list[float]:
    """What the controller reads of a marker at rest_m + x on the LAH (beam i at
    (i - 1) pitch): its leading edge is the downstream-most blocked beam, floor(.) to the
    pitch (fmu/src/line_array.c); the displacement is that reading less the reading at
    rest, the platform held before release (so also floored)."""

    def read(x: float) -> float:
        return math.floor(x / LAH_PITCH_M) * LAH_PITCH_M

    return [read(rest_m + x) - read(rest_m) for x in xs]


# Three platforms of our own within the ranges (mass 1.5-4 kg, damping 2-6 N s/m,
# each spring 200-400 N/m): light and lightly damped, the middle, heavy and most damped.
PLATFORMS = [(1.5, 2.0, 200.0), (2.8, 4.0, 300.0), (4.0, 6.0, 400.0)]


@pytest.mark.parametrize(("mass_kg", "damping_N_s_m", "spring_N_m"), PLATFORMS)
def test_identification_from_lah_beams_at_the_poll_rate(
    mass_kg: float, damping_N_s_m: float, spring_N_m: float
) -> None:
    # Every poll phase (first sample 0, 13, 27 ms after release) and every position of
    # the marker's rest between two beams (0.7, 2.6, 4.4 mm past one): each is a
    # different quantization of the same response, each within 3 %.
    for first_sample_s in (0.0, 0.013, 0.027):
        for rest_m in (0.4007, 0.4026, 0.4044):
            times, xs = free_response(
                period_s=POLL_S,
                duration_s=5.0,
                mass_kg=mass_kg,
                damping_N_s_m=damping_N_s_m,
                spring_N_m=spring_N_m,
                first_sample_s=first_sample_s,
            )
            read = lah_displacement(xs, rest_m=rest_m)
            ident = identify_platform(
                times_s=times, positions_m=read, spring_stiffness_N_m=spring_N_m
            )
            case = f"first sample {first_sample_s} s, rest {rest_m} m"
            assert ident.mass_kg == pytest.approx(mass_kg, rel=0.03), case
            assert ident.damping_N_s_m == pytest.approx(damping_N_s_m, rel=0.03), case
            # the reading's offset (up to a beam below the true displacement) is fitted
            assert -LAH_PITCH_M <= ident.rest_m <= LAH_PITCH_M, case


def test_two_peaks_of_the_same_readings_lose_the_damping() -> None:
    # Why the fit: (11b) over the first and last peak of Table V's response, read on
    # 5 mm beams at 40 ms, is off by far more than 3 % (the issue saw some 20 %).
    times, xs = free_response(period_s=POLL_S, duration_s=5.0, first_sample_s=0.013)
    read = lah_displacement(xs, rest_m=0.4026)
    peaks = [e for e in find_extrema(times_s=times, positions_m=read) if e.upper]
    peaks = [p for p in peaks if p.value_m >= 0.02]
    p = len(peaks) - 1
    delta = math.log(peaks[0].value_m / peaks[-1].value_m) / p
    xi = damping_ratio_from_decrement(delta)
    true_xi = C_N_S_M / (2 * M_P_KG * math.sqrt(2 * K_N_M / M_P_KG))
    assert abs(xi / true_xi - 1) > 0.05
    ident = identify_platform(times_s=times, positions_m=read, spring_stiffness_N_m=K_N_M)
    assert ident.damping_ratio == pytest.approx(true_xi, rel=0.03)


def test_a_plateau_of_equal_readings_is_one_extremum() -> None:
    # a slow peak that stays within one beam for three polls: one maximum, at its centre
    times = [0.0, 0.04, 0.08, 0.12, 0.16, 0.20]
    read = [0.0, 0.010, 0.015, 0.015, 0.015, 0.010]
    extrema = find_extrema(times_s=times, positions_m=read)
    assert len(extrema) == 1
    assert extrema[0].upper
    assert extrema[0].at_s == pytest.approx(0.12, abs=0.02)
    assert extrema[0].value_m >= 0.015


def test_a_constant_offset_is_fitted_as_the_rest() -> None:
    times, xs = free_response(period_s=POLL_S, duration_s=5.0)
    ident = identify_platform(
        times_s=times, positions_m=[x + 0.004 for x in xs], spring_stiffness_N_m=K_N_M
    )
    assert ident.rest_m == pytest.approx(0.004, abs=0.0005)
    assert ident.damping_N_s_m == pytest.approx(C_N_S_M, rel=0.03)
