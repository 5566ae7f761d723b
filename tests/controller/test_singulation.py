"""(13), (14), (15), spacing and the predictive trigger, with the paper's numbers."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.errors import ControllerError
from controller.singulation import (
    FrontEdgeEstimator,
    arrival_cap_m_s,
    baseline_trigger_due,
    belt_travel_m,
    blind_speed_m_s,
    desired_speed_m_s,
    lag_aware_speed_m_s,
    max_sample_period_s,
    plan_trigger,
    predict_crossing_at_s,
    spacing_envelope,
    spacings_m,
    time_to_travel_s,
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


# ---------------------------------------------------------------- the blind phase

RAMP_M_S2 = 4.0  # the drives' profile deceleration (plant.yaml), below mu g


def _slow_down_travel_m(*, speed_m_s: float, target_m_s: float, time_s: float) -> float:
    """The test's own integrator: a drive demand ramped at RAMP_M_S2 from ``speed`` down
    to ``target``, the belt through its 0.25 s lag, for ``time_s`` (1 ms steps)."""
    demand = belt = speed_m_s
    travel = 0.0
    for _ in range(round(time_s / 0.001)):
        demand = max(target_m_s, demand - RAMP_M_S2 * 0.001)
        belt += (demand - belt) * 0.001 / 0.25
        travel += belt * 0.001
    return travel


@pytest.mark.parametrize(("cycle_s", "elapsed_s"), [(1.0, 0.0), (1.2, 0.3), (1.5, 0.7)])
def test_blind_speed_lets_an_object_seen_now_be_slowed_in_time(
    cycle_s: float, elapsed_s: float
) -> None:
    sighting = 0.4  # the LAV 0.4 m upstream of E_D
    speed = blind_speed_m_s(
        elapsed_s=elapsed_s,
        cycle_s=cycle_s,
        sighting_m=sighting,
        tau_s=0.25,
        decel_m_s2=RAMP_M_S2,
        v_min_m_s=0.05,
        v_max_m_s=2.0,
    )
    assert speed is not None
    assert 0.05 < speed <= 2.0
    # an object seen now, the belt at that speed and commanded to v_min, does not get to
    # E_D before the cycle's end ...
    assert _slow_down_travel_m(speed_m_s=speed, target_m_s=0.05, time_s=cycle_s - elapsed_s) <= (
        sighting + 1e-3
    )
    # ... and 20 % faster it would (the bound is not needlessly slow)
    assert (
        _slow_down_travel_m(speed_m_s=1.2 * speed, target_m_s=0.05, time_s=cycle_s - elapsed_s)
        > sighting
    )


def test_blind_speed_gives_up_when_no_speed_makes_the_cycle() -> None:
    kwargs = {"sighting_m": 0.4, "tau_s": 0.25, "decel_m_s2": RAMP_M_S2}
    speeds = {"v_min_m_s": 0.05, "v_max_m_s": 2.0}
    # 0.15 s left: even at 2 m/s an object 0.4 m away needs 0.2 s
    assert blind_speed_m_s(elapsed_s=0.85, cycle_s=1.0, **kwargs, **speeds) is None
    assert blind_speed_m_s(elapsed_s=1.1, cycle_s=1.0, **kwargs, **speeds) is None
    # so long a cycle that even at v_min an object seen now arrives too early
    assert blind_speed_m_s(elapsed_s=0.0, cycle_s=10.0, **kwargs, **speeds) == 0.05


@pytest.mark.parametrize(
    ("distance_m", "arrival_m_s", "start_m_s"), [(0.3, 0.5, 0.9), (0.5, 1.0, 1.4), (0.1, 0.2, 0.35)]
)
def test_arrival_cap_leaves_no_more_run_on_than_the_arrival_speed(
    distance_m: float, arrival_m_s: float, start_m_s: float
) -> None:
    def cap(belt_m_s: float, left_m: float) -> float:
        return arrival_cap_m_s(
            distance_m=left_m,
            arrival_speed_m_s=arrival_m_s,
            belt_speed_m_s=belt_m_s,
            tau_s=0.25,
            decel_m_s2=RAMP_M_S2,
            v_min_m_s=0.05,
        )

    # at the end of the distance, a belt at the arrival speed may run at it
    assert cap(arrival_m_s, 0.0) == pytest.approx(arrival_m_s)
    # the start is one the cap allows (a belt already faster than that cannot be helped)
    assert cap(start_m_s, distance_m) >= start_m_s
    # the test's own closed loop: the cap is the command, re-evaluated every 1 ms (the
    # controller: every poll); the demand ramps towards it, the belt follows its lag
    demand = belt = start_m_s
    travel = 0.0
    while travel < distance_m:
        command = min(start_m_s, cap(belt, distance_m - travel))
        step = RAMP_M_S2 * 0.001
        demand += max(-step, min(step, command - demand))
        belt += (demand - belt) * 0.001 / 0.25
        travel += belt * 0.001
    # what the belt can still cover, commanded to v_min over a cycle, is no more than
    # from the arrival speed itself: the next object's budget (blind_speed_m_s) holds
    after = 0.0
    for _ in range(1200):  # a 1.2 s cycle
        demand = max(0.05, demand - RAMP_M_S2 * 0.001)
        belt += (demand - belt) * 0.001 / 0.25
        after += belt * 0.001
    budget = _slow_down_travel_m(speed_m_s=arrival_m_s, target_m_s=0.05, time_s=1.2)
    assert after <= budget + 0.005  # a 1 ms step's travel and rounding of the model


@pytest.mark.parametrize(("speed", "command", "time_s"), [(0.3, 1.5, 0.8), (1.2, 0.05, 1.0)])
def test_belt_travel_is_the_first_order_lag_s_own_when_the_ramp_does_not_limit(
    speed: float, command: float, time_s: float
) -> None:
    # (9) with a step of the command: x = u T + (v - u) tau (1 - exp(-T / tau))
    tau = 0.25
    exact = command * time_s + (speed - command) * tau * (1.0 - math.exp(-time_s / tau))
    travel = belt_travel_m(
        time_s=time_s, speed_m_s=speed, command_m_s=command, tau_s=tau, ramp_m_s2=1e6
    )
    assert travel == pytest.approx(exact, abs=0.002)


def test_belt_travel_with_a_ramp_covers_less_when_speeding_up_and_more_when_slowing() -> None:
    common = {"time_s": 0.6, "tau_s": 0.25}
    up_free = belt_travel_m(speed_m_s=0.3, command_m_s=1.5, ramp_m_s2=1e6, **common)
    up_ramp = belt_travel_m(speed_m_s=0.3, command_m_s=1.5, ramp_m_s2=4.0, **common)
    down_free = belt_travel_m(speed_m_s=1.5, command_m_s=0.05, ramp_m_s2=1e6, **common)
    down_ramp = belt_travel_m(speed_m_s=1.5, command_m_s=0.05, ramp_m_s2=4.0, **common)
    # the ramp of 1.2 m/s at 4 m/s^2 takes 0.3 s: about half of it is lost (or kept)
    assert up_free - up_ramp == pytest.approx(0.5 * 1.2 * 0.3, rel=0.35)
    assert down_ramp - down_free == pytest.approx(0.5 * 1.45 * 0.3625, rel=0.35)
    # a demand already at the command ramps no more
    assert belt_travel_m(
        speed_m_s=0.3, command_m_s=1.5, ramp_m_s2=4.0, demand_m_s=1.5, **common
    ) == pytest.approx(up_free, abs=0.002)


def test_time_to_travel_inverts_belt_travel() -> None:
    kwargs = {"speed_m_s": 0.4, "command_m_s": 2.0, "tau_s": 0.25, "ramp_m_s2": 4.0}
    t = time_to_travel_s(distance_m=0.8, limit_s=5.0, **kwargs)
    assert belt_travel_m(time_s=t, **kwargs) == pytest.approx(0.8, abs=0.01)
    # never there when it slows to a stop first: the limit
    assert time_to_travel_s(
        distance_m=5.0, speed_m_s=0.5, command_m_s=0.0, tau_s=0.25, ramp_m_s2=4.0, limit_s=3.0
    ) == pytest.approx(3.0)


def _belt_travel_reference_m(
    *,
    time_s: float,
    speed_m_s: float,
    command_m_s: float,
    tau_s: float,
    ramp_m_s2: float,
    demand_m_s: float | None = None,
    step_s: float = 0.005,
) -> float:
    """belt_travel_m's plain loop as it was before it was written for speed."""
    speed = speed_m_s
    demand = speed_m_s if demand_m_s is None else demand_m_s
    travel = 0.0
    steps = max(0, math.ceil(time_s / step_s - 1e-9))
    for k in range(steps):
        dt = min(step_s, time_s - k * step_s)
        demand += max(-ramp_m_s2 * dt, min(ramp_m_s2 * dt, command_m_s - demand))
        decay = 1.0 - math.exp(-dt / tau_s)
        travel += demand * dt + (speed - demand) * tau_s * decay
        speed += (demand - speed) * decay
    return travel


_SPEEDS = st.one_of(st.floats(-3.0, 3.0), st.sampled_from([0.0, -0.0, 0.3, 1.5]))


@settings(max_examples=500, deadline=None)
@given(
    time_s=st.one_of(st.floats(-0.1, 1.5), st.sampled_from([0.0, 0.005, 0.0125, 0.4, 1.0])),
    speed_m_s=_SPEEDS,
    command_m_s=_SPEEDS,
    demand_m_s=st.one_of(st.none(), _SPEEDS),
    tau_s=st.floats(1e-3, 1.0),
    ramp_m_s2=st.one_of(st.floats(1e-3, 1e6), st.sampled_from([4.0, 9.81 * 0.5])),
    step_s=st.sampled_from([0.005, 0.001, 0.003, 0.01]),
)
def test_belt_travel_is_the_plain_loops_float_for_float(  # noqa: PLR0917 - hypothesis
    time_s: float,
    speed_m_s: float,
    command_m_s: float,
    demand_m_s: float | None,
    tau_s: float,
    ramp_m_s2: float,
    step_s: float,
) -> None:
    belt = {
        "time_s": time_s,
        "speed_m_s": speed_m_s,
        "command_m_s": command_m_s,
        "demand_m_s": demand_m_s,
        "tau_s": tau_s,
        "ramp_m_s2": ramp_m_s2,
        "step_s": step_s,
    }
    got = belt_travel_m(**belt)
    expected = _belt_travel_reference_m(**belt)
    assert struct.pack("<d", got) == struct.pack("<d", expected)  # the same bits
