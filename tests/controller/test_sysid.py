"""Logarithmic decrement (11)-(12) recovers Table V's m_p and c from a free response."""

from __future__ import annotations

import math

import pytest

from controller.errors import ControllerError
from controller.sysid import damping_ratio_from_decrement, identify_platform

# Table V
M_P_KG = 2.1945
C_N_S_M = 2.9317
K_N_M = 267.0  # one spring; the platform sits between two


def free_response(
    *, period_s: float, duration_s: float, x0_m: float = 0.15
) -> tuple[list[float], list[float]]:
    """Closed form (10b) with m_b = 0, sampled every period_s."""
    wn = math.sqrt(2 * K_N_M / M_P_KG)
    xi = C_N_S_M / (2 * M_P_KG * wn)
    wd = wn * math.sqrt(1 - xi * xi)
    times = [i * period_s for i in range(int(duration_s / period_s) + 1)]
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
    # At t_s = 40 ms there are only 10 samples per period: the parabolic peak refinement
    # keeps m_p within 2 % and c within 10 % (peak values are biased low by the parabola
    # fit, less so the further the fit is from the peak's curvature - hence the band).
    times, xs = free_response(period_s=0.04, duration_s=4.0)
    ident = identify_platform(times_s=times, positions_m=xs, spring_stiffness_N_m=K_N_M)
    assert ident.mass_kg == pytest.approx(M_P_KG, rel=0.02)
    assert ident.damping_N_s_m == pytest.approx(C_N_S_M, rel=0.10)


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
