"""(13), (14), (15), spacing and the predictive trigger, with the paper's numbers."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from controller.errors import ControllerError
from controller.singulation import (
    FrontEdgeEstimator,
    baseline_trigger_due,
    desired_speed_m_s,
    lag_aware_speed_m_s,
    max_sample_period_s,
    plan_trigger,
    predict_crossing_at_s,
    spacing_envelope,
    spacings_m,
)

PAPER = {"tau_s": 0.25, "mu": 0.5, "v_min_m_s": 0.05, "v_max_m_s": 2.0}


def test_sampling_bound_13_gives_41_7_ms() -> None:
    # r_s = 25 mm, v_max = 0.3 m/s: 0.5 * 0.025 / 0.3 = 41.7 ms (paper, Sec. III-B)
    assert max_sample_period_s(feature_size_m=0.025, max_speed_m_s=0.3) == pytest.approx(
        0.0417, abs=5e-5
    )


def test_envelope_15_at_one_second() -> None:
    env = spacing_envelope(cycle_s=1.0, **PAPER)
    # PAPER.md: t_s = 0.116 s, d_min = 0.574 m, d_max = 1.476 m
    assert env.slip_time_s == pytest.approx(0.116, abs=5e-4)
    assert env.d_min_m == pytest.approx(0.574, abs=5e-4)
    assert env.d_max_m == pytest.approx(1.476, abs=5e-4)


def test_envelope_15_at_half_a_second() -> None:
    env = spacing_envelope(cycle_s=0.5, **PAPER)
    # PAPER.md: 0.492 and 0.533 m; below 0.5 s the band closes
    assert env.d_min_m == pytest.approx(0.492, abs=5e-4)
    assert env.d_max_m == pytest.approx(0.533, abs=5e-4)
    assert env.admits(0.5)
    assert not env.admits(0.254)


def test_envelope_without_slip_limit() -> None:
    # mu g tau >= v_max - v_min: (15c) gives t_s = 0
    env = spacing_envelope(cycle_s=1.0, tau_s=0.25, mu=0.5, v_min_m_s=0.05, v_max_m_s=1.0)
    assert env.slip_time_s == 0.0
    with pytest.raises(ControllerError):
        spacing_envelope(cycle_s=1.0, tau_s=0.25, mu=0.5, v_min_m_s=1.0, v_max_m_s=1.0)


def test_fig12_spacings_against_the_envelope() -> None:
    # Fig. 12 objects: spacings 0.254, 0.152, 0.305, 0.457, 0.203 m; all are below
    # d_min at t_c = 1 s, which is why the paper relies on C2 as extra freedom.
    fronts = [0.0]
    for d in (0.254, 0.152, 0.305, 0.457, 0.203):
        fronts.append(fronts[-1] - d)
    assert spacings_m(fronts) == pytest.approx([0.254, 0.152, 0.305, 0.457, 0.203])
    env = spacing_envelope(cycle_s=1.0, **PAPER)
    assert not any(env.admits(d) for d in spacings_m(fronts))


def test_law_14_and_its_limits() -> None:
    # 0.3 m to go with 0.5 s left: 0.6 m/s
    kw = {"cycle_s": 1.0, "v_min_m_s": 0.05, "v_max_m_s": 2.0}
    assert desired_speed_m_s(distance_to_go_m=0.3, elapsed_s=0.5, **kw) == pytest.approx(0.6)
    assert desired_speed_m_s(distance_to_go_m=0.01, elapsed_s=0.0, **kw) == 0.05
    assert desired_speed_m_s(distance_to_go_m=0.3, elapsed_s=0.9, **kw) == 2.0
    assert desired_speed_m_s(distance_to_go_m=0.3, elapsed_s=1.0, **kw) == 2.0
    assert desired_speed_m_s(distance_to_go_m=-0.1, elapsed_s=0.2, **kw) == 0.05


@given(st.floats(0.0, 2.0), st.floats(0.0, 0.999), st.floats(0.1, 2.0))
def test_law_14_always_within_limits_and_rises_as_time_runs_out(
    dist: float, frac: float, cycle: float
) -> None:
    kw = {"cycle_s": cycle, "v_min_m_s": 0.05, "v_max_m_s": 2.0}
    v = desired_speed_m_s(distance_to_go_m=dist, elapsed_s=frac * cycle, **kw)
    later = desired_speed_m_s(
        distance_to_go_m=dist, elapsed_s=min(cycle, frac * cycle + 0.01), **kw
    )
    assert 0.05 <= v <= 2.0
    assert later >= v


def test_predicted_crossing_constant_and_accelerating() -> None:
    # 9.2 mm to go at 0.46 m/s: 20 ms
    at = predict_crossing_at_s(now_s=1.0, front_m=0.4908, target_m=0.5, speed_m_s=0.46)
    assert at == pytest.approx(1.02)
    # from rest at 2 m/s^2, 4 mm: sqrt(2 * 0.004 / 2) = 63.2 ms
    at = predict_crossing_at_s(
        now_s=0.0, front_m=0.496, target_m=0.5, speed_m_s=0.0, accel_m_s2=2.0
    )
    assert at == pytest.approx(math.sqrt(0.004), rel=1e-9)
    assert predict_crossing_at_s(now_s=0.0, front_m=0.4, target_m=0.5, speed_m_s=0.0) is None
    assert predict_crossing_at_s(now_s=3.0, front_m=0.6, target_m=0.5, speed_m_s=0.3) == 3.0


def test_plan_trigger_only_schedules_crossings_before_the_next_poll() -> None:
    plan = plan_trigger(now_s=1.0, next_poll_at_s=1.04, crossing_at_s=1.025, latency_s=0.002)
    assert plan is not None
    assert plan.fire_at_s == pytest.approx(1.023)
    assert plan_trigger(now_s=1.0, next_poll_at_s=1.04, crossing_at_s=1.05) is None
    late = plan_trigger(now_s=1.0, next_poll_at_s=1.04, crossing_at_s=0.99)
    assert late is not None
    assert late.fire_at_s == 1.0
    assert baseline_trigger_due(measured_front_m=0.5, target_m=0.5)
    assert not baseline_trigger_due(measured_front_m=None, target_m=0.5)


@given(st.floats(0.1, 0.6), st.floats(0.0, 0.005), st.integers(0, 1000))
def test_front_estimator_beats_one_pitch(speed: float, phase: float, seed: int) -> None:
    # A front moving at `speed`, read through 5 mm quantization at 40 ms: the average of
    # 8 centred samples is within half a pitch (the quantization bound of one sample),
    # and on dithering speeds much better (checked in bench/trigger).
    pitch = 0.005
    est = FrontEdgeEstimator(pitch_m=pitch, window=8)
    offset = 0.1 + phase + seed * 1e-6
    for k in range(8):
        belt = speed * k * 0.04
        est.update(leading_m=math.floor((offset + belt) / pitch) * pitch, belt_position_m=belt)
    front = est.front_m(belt_position_m=1.0)
    assert front is not None
    assert abs(front - (offset + 1.0)) <= 0.5 * pitch + 1e-9


def simulate_first_order(
    *,
    command: Callable[[float, float, float], float],
    v0: float,
    distance: float,
    cycle: float,
    tau: float,
    dt: float = 0.001,
) -> float:
    """Position reached at t_c by a first-order belt (9) following a speed law."""
    v, x, t = v0, 0.0, 0.0
    u = command(distance - x, t, v)
    while t < cycle - 1e-12:
        if round(t / 0.04, 6) % 1 == 0:  # the law is re-evaluated every 40 ms poll
            u = command(distance - x, t, v)
        v += (u - v) / tau * dt
        x += v * dt
        t += dt
    return x


@given(st.floats(0.2, 1.2), st.floats(0.05, 1.5))
def test_lag_aware_law_lands_on_e_d_where_14_overshoots_or_undershoots(
    distance: float, v0: float
) -> None:
    tau, cycle = 0.25, 1.0
    # feasible only if coasting (command 0) does not already carry the belt past E_D:
    # a first-order belt coasts v0 tau (1 - exp(-t_c / tau)) < v0 tau
    assume(distance > 1.05 * v0 * tau)

    def lag(d: float, t: float, v: float) -> float:
        return lag_aware_speed_m_s(
            distance_to_go_m=d,
            elapsed_s=t,
            cycle_s=cycle,
            belt_speed_m_s=v,
            tau_s=tau,
            v_min_m_s=0.0,
            v_max_m_s=5.0,
        )

    def paper(d: float, t: float, v: float) -> float:
        del v
        return desired_speed_m_s(
            distance_to_go_m=d, elapsed_s=t, cycle_s=cycle, v_min_m_s=0.0, v_max_m_s=5.0
        )

    lag_error = abs(
        simulate_first_order(command=lag, v0=v0, distance=distance, cycle=cycle, tau=tau) - distance
    )
    paper_error = abs(
        simulate_first_order(command=paper, v0=v0, distance=distance, cycle=cycle, tau=tau)
        - distance
    )
    # within 1 cm of E_D at t_c (40 ms re-evaluation, clamps never reached here), and
    # never worse than the paper's law, which ignores the lag
    assert lag_error < 0.01
    assert lag_error <= paper_error + 1e-3


def test_lag_aware_law_is_14_without_lag() -> None:
    kw = {"cycle_s": 1.0, "v_min_m_s": 0.05, "v_max_m_s": 2.0}
    assert lag_aware_speed_m_s(
        distance_to_go_m=0.3, elapsed_s=0.5, belt_speed_m_s=1.0, tau_s=0.0, **kw
    ) == pytest.approx(0.6)
    # belt already fast: the command drops (here to the floor) to let the lag carry it
    assert (
        lag_aware_speed_m_s(
            distance_to_go_m=0.3, elapsed_s=0.5, belt_speed_m_s=1.5, tau_s=0.25, **kw
        )
        == 0.05
    )
