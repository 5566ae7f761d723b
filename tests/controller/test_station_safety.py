"""Input-image decoding, diagnostics, output word, and the safety supervisor."""

from __future__ import annotations

import pytest

from controller.safety import Mode, SafeCause, SafetySupervisor
from controller.scaling import ChannelStatus
from controller.station import decode_image, output_word
from tests.controller.helpers import image, plant_config, raw_mA


def test_decode_default_station() -> None:
    cfg = plant_config()
    reading = decode_image(
        image=image(lah1=(60, 11), lah2=(None, None), lav=(40, 1)),
        station=cfg.station,
        sensors=cfg.sensors,
    )
    assert reading.faults == ()
    assert reading.lah1 is not None
    assert reading.lah1.leading_m == pytest.approx(59 * 0.005)
    assert reading.lah1.trailing_m == pytest.approx(10 * 0.005)
    assert reading.lah2 is not None
    assert not reading.lah2.occupied
    assert (reading.lav_first_beam, reading.lav_last_beam) == (1, 40)


def test_wire_break_and_out_of_range_are_sensor_faults() -> None:
    cfg = plant_config()
    reading = decode_image(image=image(lah1_lead_mA=2.0), station=cfg.station, sensors=cfg.sensors)
    assert reading.channels["lah1_leading"].status is ChannelStatus.WIRE_BREAK
    assert reading.lah1 is None
    assert any("wire-break" in f for f in reading.faults)
    over = image()
    over[1] = raw_mA(3.5)  # under range: 4-20 mA below 3.8 mA reads a negative word
    reading = decode_image(image=over, station=cfg.station, sensors=cfg.sensors)
    assert reading.channels["lah1_trailing"].status is ChannelStatus.OUT_OF_RANGE
    # Above 20 mA the standard-format word saturates at 0x7FFF (= 20 mA): the module's
    # own diagnostic (group diagnostics) is what reports it, tested below.
    assert raw_mA(20.5) == 0x7FFF
    over = image()
    over[2] = raw_mA(20.5)
    reading = decode_image(image=over, station=cfg.station, sensors=cfg.sensors)
    assert reading.channels["lah2_leading"].status is ChannelStatus.OK  # the word alone
    assert reading.channels["lah2_leading"].signal == pytest.approx(20.0)


def test_status_word_and_group_diagnostics() -> None:
    cfg = plant_config()
    reading = decode_image(
        image=image(status=0x0001, group=0x0002), station=cfg.station, sensors=cfg.sensors
    )
    assert len(reading.faults) == 2
    # bit 3 (I/O configuration changed) is masked out by status_fault_mask 0xFFF7
    reading = decode_image(image=image(status=0x0008), station=cfg.station, sensors=cfg.sensors)
    assert reading.faults == ()


def test_beta_filters_tiny_extents() -> None:
    cfg = plant_config()
    sensors = cfg.sensors.model_copy(update={"beta": 3})
    reading = decode_image(image=image(lah1=(31, 30)), station=cfg.station, sensors=sensors)
    assert reading.lah1 is not None
    assert not reading.lah1.occupied


def test_output_word_bits() -> None:
    station = plant_config().station
    assert (
        output_word(
            station=station, slip_alarm=True, sensor_fault=False, running=True, safe_state=False
        )
        == 0b0101
    )
    assert (
        output_word(
            station=station, slip_alarm=False, sensor_fault=True, running=False, safe_state=True
        )
        == 0b1010
    )


def supervisor(auto: bool = True) -> SafetySupervisor:
    return SafetySupervisor(
        gateway_loss_polls=5,
        sensor_fault_polls=3,
        recovery_healthy_polls=4,
        max_consecutive_overruns=10,
        auto_recover=auto,
    )


def healthy(sup: SafetySupervisor, now: float, **kw: object) -> Mode:
    args: dict[str, object] = {
        "gateway_ok": True,
        "sensor_faults": [],
        "drive_faults": [],
        "heartbeat_losses": [],
        "consecutive_overruns": 0,
    }
    args.update(kw)
    return sup.update(now_s=now, **args).mode  # type: ignore[arg-type]


def test_gateway_loss_beyond_allowance_then_auto_recovery() -> None:
    sup = supervisor()
    modes = [healthy(sup, k * 0.04, gateway_ok=False) for k in range(6)]
    assert modes == [Mode.RUNNING] * 5 + [Mode.SAFE]  # 5 polls allowed, the 6th is loss
    modes = [healthy(sup, 1 + k * 0.04) for k in range(4)]
    assert modes == [Mode.SAFE] * 3 + [Mode.RUNNING]


def test_sensor_fault_debounce_and_manual_recovery() -> None:
    sup = supervisor(auto=False)
    assert healthy(sup, 0.0, sensor_faults=["x"]) is Mode.RUNNING
    assert healthy(sup, 0.04, sensor_faults=["x"]) is Mode.RUNNING
    status = sup.update(
        now_s=0.08,
        gateway_ok=True,
        sensor_faults=["x"],
        drive_faults=[],
        heartbeat_losses=[],
        consecutive_overruns=0,
    )
    assert status.mode is Mode.SAFE
    assert status.causes == {SafeCause.SENSOR_FAULT}
    assert status.sensor_fault
    assert status.events[0]["event"] == "safe_state_entered"
    for k in range(10):
        assert healthy(sup, 1 + k * 0.04) is Mode.SAFE  # waits for the operator
    sup.acknowledge()
    assert healthy(sup, 2.0) is Mode.RUNNING


def test_drive_fault_heartbeat_and_overruns_are_causes() -> None:
    for kw in (
        {"drive_faults": ["c1: FAULT"]},
        {"heartbeat_losses": ["c2"]},
        {"consecutive_overruns": 10},
    ):
        assert healthy(supervisor(), 0.0, **kw) is Mode.SAFE
