"""ControllerCore on a manual clock: trigger timing, slip alarm, safe state, recovery."""

from __future__ import annotations

from typing import Any

import pytest

from controller.config import ControllerConfig, SlipEstimator, TriggerMode
from controller.core import Commands, ControllerCore, DriveActuals, PollInputs
from controller.velocity import PaperSlipDetector
from tests.controller.helpers import image, lah_beam_of, plant_config, watch_slipping

T = 0.04


def config(**singulation: Any) -> ControllerConfig:
    cfg = plant_config()
    sing = cfg.singulation.model_copy(update={"use_law_14": False, **singulation})
    # the hand-made drives below hold their speeds whatever is commanded: no tracking
    drives = cfg.drives.model_copy(update={"tracking_check": False})
    return cfg.model_copy(update={"singulation": sing, "drives": drives})


def drive(speed: float, position: float, **kw: Any) -> DriveActuals:
    return DriveActuals(velocity_m_s=speed, position_m=position, **kw)


def run_belt(
    core: ControllerCore,
    *,
    polls: int,
    speed: float,
    front0: float,
    slip: Any = None,
    start_s: float = 0.0,
    length: float = 0.2,
) -> list[tuple[float, Commands]]:
    """An object of `length` riding C1 at `speed` (minus `slip(t)` metres) under LAH1."""
    out = []
    # The sensor reading is as old as the configured latency (plant.yaml: 13 ms): the
    # edges shown are those of that instant, which the controller must compensate.
    latency = core.config.sensors.lah1.latency_s
    for k in range(polls):
        now = start_s + k * T
        belt = speed * now
        seen_at = now - latency
        front = front0 + speed * seen_at - (slip(seen_at) if slip else 0.0)
        lead = lah_beam_of(front)
        trail = lah_beam_of(front - length)
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(lah1=(lead, None if trail is None else trail + 1)),
                c1=drive(speed, belt),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        if cmd.trigger is not None:
            core.note_trigger_sent(at_s=cmd.trigger.fire_at_s)
        out.append((now, cmd))
    return out


def test_predictive_trigger_lands_between_polls_at_e_d() -> None:
    core = ControllerCore(config=config())
    speed, front0, e_d = 0.46, 0.2113, 0.5
    results = run_belt(core, polls=40, speed=speed, front0=front0)
    plans = [(now, c.trigger) for now, c in results if c.trigger is not None]
    assert len(plans) == 1
    now, plan = plans[0]
    assert plan is not None
    truth_crossing = (e_d - front0) / speed
    assert now <= plan.fire_at_s < now + T  # scheduled between polls
    # quantization 5 mm averaged over 8 samples: within 4 mm of E_D at 0.46 m/s
    assert abs(plan.fire_at_s - truth_crossing) * speed < 0.004


def test_next_poll_baseline_fires_at_the_first_poll_past_e_d() -> None:
    core = ControllerCore(config=config(trigger_mode=TriggerMode.NEXT_POLL))
    speed, front0 = 0.46, 0.2113
    results = run_belt(core, polls=40, speed=speed, front0=front0)
    fired = [now for now, c in results if c.trigger is not None]
    assert len(fired) == 1
    # the first poll whose quantized leading edge is at or beyond 0.5 m
    latency = core.config.sensors.lah1.latency_s
    expected = next(
        k * T
        for k in range(40)
        if ((lah_beam_of(front0 + speed * (k * T - latency)) or 0) - 1) * 0.005 >= 0.5
    )
    assert fired[0] == pytest.approx(expected)


def test_slip_raises_do0_and_clears_after_the_hold() -> None:
    core = ControllerCore(config=config(e_d_m=5.0))  # no trigger in this test

    def slip(now: float) -> float:  # the object falls behind at 0.1 m/s from t = 0.4 s
        return 0.0 if now < 0.4 else min(0.1 * (now - 0.4), 0.02)

    results = run_belt(core, polls=30, speed=0.3, front0=0.15, slip=slip)
    alarm = [now for now, c in results if c.output_word & 0b1]
    assert alarm, "slip not detected"
    assert all(now >= 0.4 for now in alarm)
    # The drift must pass the threshold (3 mm + 3 ms x 0.3 m/s) beyond the reading's
    # quantization interval (5 mm + 0.3 m/s x 5 ms), at 0.1 m/s: at most 0.104 s + a poll,
    # and the next poll confirms it (a first sample beyond the threshold may be a stale
    # image's)
    slip_cfg, lah1 = core.config.slip, core.config.sensors.lah1
    worst_m = (
        slip_cfg.drift_threshold_m
        + slip_cfg.drift_per_speed_s * 0.3
        + lah1.pitch_m
        + lah1.latency_spread_s * 0.3
    )
    assert worst_m == pytest.approx(0.0104)
    assert alarm[0] - 0.4 <= worst_m / 0.1 + 2 * T
    assert any(e["event"] == "slip_alarm_set" for _, c in results for e in c.events)


def test_paper_estimator_is_selectable() -> None:
    cfg = plant_config()
    cfg = cfg.model_copy(
        update={"slip": cfg.slip.model_copy(update={"estimator": SlipEstimator.PAPER})}
    )
    core = ControllerCore(config=cfg)
    assert all(
        isinstance(channel.detector, PaperSlipDetector)
        for channel in core._slip.values()  # (no public accessor: the unit under test)
    )
    results = run_belt(core, polls=20, speed=0.3, front0=0.15)
    assert not any(c.output_word & 0b1 for _, c in results)


def test_running_lamp_toggles_and_safe_state_on_sensor_fault_then_recovery() -> None:
    core = ControllerCore(config=config())
    lamps = []
    for k in range(30):
        cmd = core.step(
            PollInputs(
                now_s=k * T,
                next_poll_at_s=(k + 1) * T,
                image=image(),
                c1=drive(0.3, 0.0),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        lamps.append(bool(cmd.output_word & 0b100))
    assert True in lamps
    assert False in lamps  # do2 toggles every 0.5 s
    broken = image(lah1_lead_mA=1.0)  # wire break on LAH1 leading
    cmds = [
        core.step(
            PollInputs(
                now_s=2 + k * T,
                next_poll_at_s=2 + (k + 1) * T,
                image=broken,
                c1=drive(0.3, 0.0),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        for k in range(3)
    ]
    # plant.yaml debounces a sensor fault over two polls: the second faulty poll is safe
    assert [c.safe_state for c in cmds] == [False, True, True]
    safe = cmds[-1]
    assert (safe.c1_speed_m_s, safe.c2_speed_m_s) == (0.0, 0.0)
    assert safe.output_word == 0b1010  # do1 sensor fault + do3 safe state, lamp off
    cmds = [
        core.step(
            PollInputs(
                now_s=3 + k * T,
                next_poll_at_s=3 + (k + 1) * T,
                image=image(),
                c1=drive(0.0, 0.0),
                c2=drive(0.0, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        for k in range(25)
    ]
    assert all(c.safe_state for c in cmds[:-1])
    assert not cmds[-1].safe_state
    assert cmds[-1].reset_drive_faults


def test_gateway_loss_goes_safe_after_the_allowance() -> None:
    core = ControllerCore(config=config())
    cmds = [
        core.step(
            PollInputs(
                now_s=k * T,
                next_poll_at_s=(k + 1) * T,
                image=None,
                gateway_error="timeout",
                c1=drive(0.3, 0.0),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        for k in range(6)
    ]
    assert [c.safe_state for c in cmds] == [False] * 5 + [True]
    assert cmds[0].c1_speed_m_s == 0.3  # inside the allowance: nominal speed held


def test_law_14_speeds_up_towards_e_d() -> None:
    core = ControllerCore(config=config(use_law_14=True, e_d_m=0.5))
    results = run_belt(core, polls=10, speed=0.3, front0=0.05)
    speeds = [c.c1_speed_m_s for _, c in results[3:]]
    assert all(0.05 <= s <= 2.0 for s in speeds)
    assert speeds[-1] > speeds[0]


def test_an_object_first_seen_past_e_d_is_not_triggered() -> None:
    # e.g. after a recovery: the object under LAH1 is already beyond E_D = 0.5 m
    core = ControllerCore(config=config())
    results = run_belt(core, polls=10, speed=0.3, front0=0.52)
    assert not any(c.trigger for _, c in results)
    assert any(e["event"] == "object_past_e_d" for _, c in results for e in c.events)


def _blind_speed_by_hand(*, sighting_m: float, time_left_s: float, cfg: ControllerConfig) -> float:
    """docs/controller.md "Holding the cycle": x = -a(tau + delta) + sqrt(a^2 (tau +
    delta)^2 + 2a (D - v_min T)), written out here rather than taken from the code."""
    sing = cfg.singulation
    a = min(cfg.can.safe_stop_decel_m_s2, sing.mu * 9.80665)
    delta = cfg.sensors.lav.latency_s + 2 * cfg.gateway.poll_period_s
    a_tau = a * (sing.tau_s + delta)
    slack = sighting_m - sing.v_min_m_s * time_left_s
    return sing.v_min_m_s + (-a_tau + (a_tau**2 + 2 * a * slack) ** 0.5)


@pytest.mark.parametrize("lah_sighting", [True, False])
def test_with_lah1_empty_the_next_object_is_looked_for_at_its_first_beam(
    lah_sighting: bool,
) -> None:
    """After a trigger, while LAH1 still shows the singulated object a new one can appear
    only at the LAV (0.4 m from E_D); once LAH1 sees nothing, at its first beam (0.5 m),
    so C1 may run faster while it waits."""
    cfg = config(use_law_14=True, blind_speed=True, lah_sighting=lah_sighting)
    core = ControllerCore(config=cfg)
    speed = 0.46
    results = run_belt(core, polls=18, speed=speed, front0=0.2113)
    fired = [c.trigger.fire_at_s for _, c in results if c.trigger is not None]
    assert len(fired) == 1
    start = results[-1][0] + T
    # the singulated object still in view, where the belt has carried it
    front = 0.2113 + speed * (start - cfg.sensors.lah1.latency_s)
    lead, trail = lah_beam_of(front), lah_beam_of(front - 0.2)
    assert lead is not None
    assert trail is not None
    shown = core.step(
        PollInputs(
            now_s=start,
            next_poll_at_s=start + T,
            image=image(lah1=(lead, trail + 1)),
            c1=drive(speed, speed * start),
            c2=drive(0.46, 0.0),
            singulator=drive(0.0, 0.0),
        )
    )
    elapsed = start - fired[0]
    lav_m = cfg.singulation.e_d_m - cfg.sensors.lav.x_m
    expected_lav = _blind_speed_by_hand(
        sighting_m=lav_m, time_left_s=cfg.singulation.cycle_s - elapsed, cfg=cfg
    )
    assert shown.c1_speed_m_s == pytest.approx(expected_lav, abs=1e-6)
    empties = []
    for k in (1, 2, 3):
        now = start + k * T
        empties.append(
            (
                now,
                core.step(
                    PollInputs(
                        now_s=now,
                        next_poll_at_s=now + T,
                        image=image(),
                        c1=drive(speed, speed * now),
                        c2=drive(0.46, 0.0),
                        singulator=drive(0.0, 0.0),
                    )
                ),
            )
        )
    now, last = empties[-1]
    sighting = 0.5 if lah_sighting else lav_m  # E_D 0.5 m, LAH1's first beam at 0
    expected = _blind_speed_by_hand(
        sighting_m=sighting, time_left_s=cfg.singulation.cycle_s - (now - fired[0]), cfg=cfg
    )
    assert last.c1_speed_m_s == pytest.approx(expected, abs=1e-6)
    if lah_sighting:
        assert last.c1_speed_m_s > shown.c1_speed_m_s + 0.1


def test_spacing_to_a_bird_held_at_the_drum_is_where_it_rode_the_belt() -> None:
    """Bird A rides to E_D, is triggered and then held at the drum (0.55 m) while the belt
    slides under it; bird B, 0.70 m behind A front to front on the belt, reaches the LAV
    meanwhile.  The spacing record must read 0.70 m, not 0.70 m less the slide (what the
    held bird's LAH offset would give), and the gap must use A's length from LAH1's span."""
    cfg = config()
    core = ControllerCore(config=cfg)
    # A starts wholly past the LAV (its rear at 0.11 m), so the LAV sees only B
    speed, a0, length, d_true, held_at = 0.3, 0.36, 0.25, 0.70, 0.55
    latency = cfg.sensors.lah1.latency_s
    spacings: list[dict[str, Any]] = []
    for k in range(52):
        now = k * T
        seen_at = now - latency
        ridden = a0 + speed * seen_at  # A's front had it stayed on the belt
        a_front = min(ridden, held_at)
        b_front = ridden - d_true
        b_rear = b_front - length
        lead = lah_beam_of(a_front)
        rear = b_rear if b_front > 0.0 else a_front - length
        trail = lah_beam_of(max(rear, 0.0)) if rear > -length else None
        lav_x = cfg.sensors.lav.x_m
        on_lav = b_front >= lav_x >= b_rear or a_front >= lav_x >= a_front - length
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(
                    lah1=(lead, None if trail is None else trail + 1),
                    lav=(1, 60) if on_lav else (None, None),
                ),
                c1=drive(speed, speed * now),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        if cmd.trigger is not None:
            core.note_trigger_sent(at_s=cmd.trigger.fire_at_s)
        spacings += [e for e in cmd.events if e["event"] == "spacing"]
    assert core.triggers == 1
    assert len(spacings) == 1
    record = spacings[0]
    slide = speed * record["at_s"] - (held_at - a0)  # belt under A since it was held
    assert slide > 0.1  # the held bird's own offset would be this far off
    # LAV onset: within half a poll's travel (10 mm) plus the LAH's quantization
    assert record["spacing_m"] == pytest.approx(d_true, abs=0.015)
    assert record["ahead_length_source"] == "lah"
    assert record["ahead_length_m"] == pytest.approx(length, abs=0.006)
    assert record["gap_m"] == pytest.approx(d_true - length, abs=0.02)


@pytest.mark.parametrize("c2_pitch", [True, False])
def test_c2_waits_at_the_pitch_for_a_bird_that_is_late(c2_pitch: bool) -> None:
    """After a trigger no next bird comes: with ``c2_pitch`` C2 runs on to the pitch
    (c2_speed x t_c from the landing) and then stands waiting for the next landing; without
    it C2 runs on at its nominal speed.  C2 here follows its command at once."""
    cfg = config(use_law_14=True, blind_speed=True, c2_pitch=c2_pitch)
    sing = cfg.singulation
    core = ControllerCore(config=cfg)
    speed = 0.46
    results = run_belt(core, polls=18, speed=speed, front0=0.2113)
    fired = [c.trigger.fire_at_s for _, c in results if c.trigger is not None]
    assert len(fired) == 1
    c2_position, c2_speed = 0.0, sing.c2_speed_m_s
    landing = fired[0] + sing.transfer_delay_s
    at_landing = None
    commands = []
    for k in range(1, 80):
        now = results[-1][0] + k * T
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(),
                c1=drive(speed, speed * now),
                c2=drive(c2_speed, c2_position),
                singulator=drive(0.0, 0.0),
            )
        )
        if at_landing is None and now >= landing:
            at_landing = c2_position - c2_speed * (now - landing)
        c2_speed = cmd.c2_speed_m_s
        commands.append(c2_speed)
        c2_position += c2_speed * T
    assert at_landing is not None
    travelled = c2_position - at_landing
    pitch = sing.c2_speed_m_s * sing.cycle_s
    if c2_pitch:
        assert travelled == pytest.approx(pitch, abs=0.01)
        assert commands[-10:] == [0.0] * 10  # standing, waiting for the next landing
    else:
        assert travelled > 2 * pitch
        assert set(commands) == {sing.c2_speed_m_s}


@pytest.mark.parametrize(("seen_after_s", "lost"), [(0.2, False), (0.68, True)])
def test_a_bird_seen_too_late_for_its_cycle_is_logged_as_lost(
    seen_after_s: float, lost: bool
) -> None:
    """After A's trigger LAH1 is empty; B enters it (front at its first beam, 0.5 m from
    E_D) ``seen_after_s`` into the cycle, C1 following its commands through a lag of
    0.25 s and a ramp of 4 m/s^2.  At 0.2 s the belt can still bring B by t_c (1 s):
    nothing is logged for the cycle; at 0.68 s (still in time for the blind policy) even
    2 m/s cannot bring it within 10 % of t_c, and ``cycle_lost`` (kind ``late``) is
    logged once."""
    cfg = config(use_law_14=True, blind_speed=True)
    assert cfg.singulation.cycle_s == 1.0
    core = ControllerCore(config=cfg)
    speed = 0.46
    results = run_belt(core, polls=18, speed=speed, front0=0.2113)
    fired = [c.trigger.fire_at_s for _, c in results if c.trigger is not None]
    assert len(fired) == 1
    start = fired[0] + seen_after_s
    events: list[dict[str, Any]] = []
    now = results[-1][0]
    belt, position, demand, command = speed, speed * now, speed, speed
    b_at = None  # B's front on the belt: position offset
    while now < fired[0] + 1.3:
        for _ in range(40):  # the belt over one poll, 1 ms steps
            demand += max(-0.004, min(0.004, command - demand))
            belt += (demand - belt) * 0.001 / 0.25
            position += belt * 0.001
        now += T
        if b_at is None and now >= start:
            b_at = -position  # B's front at 0 m now
        shown = None
        if b_at is not None:
            front = b_at + position - belt * cfg.sensors.lah1.latency_s
            shown = (lah_beam_of(front), 1) if front < 0.5 else None
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(lah1=shown or (None, None)),
                c1=drive(belt, position),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        command = cmd.c1_speed_m_s
        if cmd.trigger is not None:
            core.note_trigger_sent(at_s=cmd.trigger.fire_at_s)
        events += [e for e in cmd.events if e["event"] == "cycle_lost"]
    seen_lost = [e for e in events if e["cycle_started_at_s"] == pytest.approx(fired[0])]
    if lost:
        assert [e["kind"] for e in seen_lost] == ["late"]
    else:
        assert seen_lost == []


def test_an_image_frozen_since_the_previous_poll_raises_no_slip_alarm() -> None:
    """The gateway freezes 12 ms after a poll: the next poll reads the image of then, 28 ms
    old but different from the previous one, whose edges lag the belt by 14 mm at
    0.5 m/s: beyond the threshold (4.5 mm) past the quantization interval, and under the
    15 mm step the drift detector holds back anyway.  The poll after repeats it word for
    word: the first sample was stale, not slip, and no alarm may be raised."""
    core = ControllerCore(config=config(e_d_m=5.0))  # no trigger in this test
    speed, front0, length, freeze_poll = 0.5, 0.25, 0.2, 12
    latency = core.config.sensors.lah1.latency_s
    alarms: list[float] = []
    lags_m: list[float] = []
    for k in range(freeze_poll + 8):
        now = k * T
        taken_at = min(now, (freeze_poll - 1) * T + 0.012) - latency
        front = front0 + speed * taken_at
        lags_m.append(front0 + speed * (now - latency) - front)
        lead, trail = lah_beam_of(front), lah_beam_of(front - length)
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(lah1=(lead, None if trail is None else trail + 1)),
                c1=drive(speed, speed * now),
                c2=drive(0.46, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        if cmd.output_word & 0b1:
            alarms.append(now)
    assert lags_m[freeze_poll] == pytest.approx(0.014)
    assert alarms == []


def test_a_slip_alarm_is_confirmed_by_the_next_fresh_poll() -> None:
    """A real slip: the first sample beyond the threshold is held one poll, and the next
    (a fresh image that still shows the slip) raises the alarm."""
    core = ControllerCore(config=config(e_d_m=5.0))
    over_s = watch_slipping(core._slip["lah1"].detector)

    def slip(now: float) -> float:  # the object falls behind at 0.1 m/s from t = 0.4 s
        return 0.0 if now < 0.4 else 0.1 * (now - 0.4)

    results = run_belt(core, polls=30, speed=0.3, front0=0.15, slip=slip)
    events = [e for _, c in results for e in c.events if e["event"] == "slip_alarm_set"]
    assert len(events) == 1
    assert over_s, "slip not seen"
    assert events[0]["at_s"] == pytest.approx(over_s[0] + T)
    words = {round(now, 3): c.output_word & 0b1 for now, c in results}
    assert words[round(over_s[0], 3)] == 0
    assert words[round(over_s[0] + T, 3)] == 1


def test_an_entry_edge_that_stands_while_the_belt_runs_is_implausible_until_lah1_empties() -> None:
    """drift.yaml: LAH1's leading loop drifts, so the empty array reads an edge at its
    first beams (no trailing edge) that stays put while C1 runs.  An entering object
    rides the belt; one that lags it by more than a pitch plus the edge band for three
    judged polls is implausible (safe state, do1), and stays so while the edge is read,
    the belt stopped, until LAH1 reads nothing blocked at all."""
    core = ControllerCore(config=config(e_d_m=5.0))
    speed = 0.5
    results: list[tuple[float, Commands]] = []
    belt = 0.0
    for k in range(120):
        now = k * T
        safe = bool(results) and results[-1][1].safe_state
        v = 0.0 if safe else speed
        belt += v * T
        # 4.75 mA and creeping: beam 5.6 of 120, about 28 mm into the array; then (from
        # poll 80) the loop is mended and reads nothing blocked
        lead_mA = 4.0 if k >= 80 else 4.75 + 0.02 * k / 40
        cmd = core.step(
            PollInputs(
                now_s=now,
                next_poll_at_s=now + T,
                image=image(lah1=(None, None), lah1_lead_mA=lead_mA),
                c1=drive(v, belt),
                c2=drive(0.46 if not safe else 0.0, 0.0),
                singulator=drive(0.0, 0.0),
            )
        )
        results.append((now, cmd))
    entered = [
        (now, e) for now, c in results for e in c.events if e["event"] == "safe_state_entered"
    ]
    assert entered, "the standing entry edge was not judged"
    first_s, event = entered[0]
    assert "sensor-implausible" in event["causes"]
    # first sighting at poll 0, taken at poll 1, then 20 mm of belt travel a poll: the
    # lag exceeds 15 mm from poll 2, three in a row at poll 4
    assert first_s == pytest.approx(4 * T)
    assert all(c.output_word & 0b10 for now, c in results if 4 * T <= now < 80 * T)
    assert all(c.safe_state for now, c in results if 4 * T <= now < 80 * T)
    assert not results[-1][1].safe_state  # recovered 25 healthy polls after LAH1 emptied
    assert not any(c.output_word & 0b1 for _, c in results)  # never a slip alarm


def test_a_slip_that_ended_clears_its_alarm_after_the_hold() -> None:
    # The object falls 20 mm behind between 0.4 and 0.6 s and then rides on, displaced:
    # its drift stays over the threshold, but it no longer grows, so the alarm must
    # clear one hold after the slip (it stayed lit for good before December 2026).
    core = ControllerCore(config=config(e_d_m=5.0))

    def slip(now: float) -> float:
        return 0.0 if now < 0.4 else min(0.1 * (now - 0.4), 0.02)

    results = run_belt(core, polls=70, speed=0.3, front0=0.15, slip=slip)
    alarm = [now for now, c in results if c.output_word & 0b1]
    assert alarm, "slip not detected"
    hold_s = core.config.slip.alarm_hold_s
    # renewed at most until the slip ended (0.6 s) and a couple of polls of smoothing
    assert max(alarm) <= 0.6 + hold_s + 3 * T
    assert not results[-1][1].output_word & 0b1
    assert any(e["event"] == "slip_alarm_cleared" for _, c in results for e in c.events)


def test_a_slip_that_goes_on_keeps_its_alarm_lit() -> None:
    # The object falls behind at 0.1 m/s for 1.6 s, longer than the hold: its drift
    # grows every poll, so the alarm stays lit from when it is set to the slip's end.
    core = ControllerCore(config=config(e_d_m=5.0))

    def slip(now: float) -> float:
        return 0.0 if now < 0.4 else 0.1 * (min(now, 2.0) - 0.4)

    results = run_belt(core, polls=55, speed=0.3, front0=0.15, slip=slip)
    lit = [(now, bool(c.output_word & 0b1)) for now, c in results]
    first = next(now for now, on in lit if on)
    assert first < 0.7
    assert all(on for now, on in lit if first <= now <= 2.0)
