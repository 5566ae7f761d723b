"""The BL20-PG-EN register map and behaviour, on the pure model (no sockets).

Expected words come from docs/hardware.md / docs/architecture.md and the test's own inputs:
STEADY_VALUES feeds 12, 20, 4, 8 mA and 5, 10 V, which the 16-bit standard format maps to
16384, 0x7FFF, 0, 8192 and 16384, 0x7FFF.
"""

from __future__ import annotations

import pytest
import yaml

from emulators.bl20.bl20_4do import DoChange
from emulators.bl20.gateway import (
    STATUS_UL_UNDERVOLTAGE,
    STATUS_USYS_LOW,
    Bl20Gateway,
    Bl20ModbusError,
    ExcCode,
    GatewayError,
)
from emulators.bl20.register_map import (
    CONNECTION_MODE,
    CONNECTION_TIMEOUT,
    GROUP_DIAGNOSTICS,
    IDENTIFIER,
    IMAGE_LENGTHS,
    MAPPING_REVISION,
    MODULE_DIAGNOSTICS,
    MODULE_INPUTS,
    MODULE_OUTPUTS,
    MODULE_PARAMETERS,
    OUTPUT_IMAGE,
    RESTORE_DEFAULTS,
    SAVE,
    STATUS,
    USYS,
    WATCHDOG_ACTUAL,
    WATCHDOG_PRESET,
    WATCHDOG_RESET,
)
from emulators.bl20.station import DEFAULT_STATION_PATH, parse_station
from tests.gateway.helpers import STEADY_VALUES, default_station, steady_gateway

PACKED_DEFAULT = [16384, 0x7FFF, 0, 8192, 16384, 0x7FFF, 0, 0, 0, 0]


def exc_code(fn: object) -> int:
    assert callable(fn)
    with pytest.raises(Bl20ModbusError) as info:
        fn()
    return int(info.value.code)


def test_packed_input_image_layout() -> None:
    gw = steady_gateway()
    # 0x0000-0x0003 slot 1, 0x0004-0x0007 slot 2, 0x0008 status copy, 0x0009 group diag
    assert gw.read_registers(address=0x0000, count=10) == PACKED_DEFAULT
    assert gw.read_registers(address=0x000A, count=100) == [0] * 100  # unused reads 0
    assert gw.read_registers(address=0x01FF, count=1) == [0]
    assert (
        exc_code(lambda: gw.read_registers(address=0x01FF, count=2)) == ExcCode.ILLEGAL_DATA_ADDRESS
    )
    assert exc_code(lambda: gw.read_registers(address=0x0200, count=1)) == 2


def test_gateway_registers() -> None:
    gw = steady_gateway()
    assert gw.read_registers(address=IDENTIFIER, count=7) == [
        0x424C, 0x3230, 0x2D50, 0x472D, 0x454E, 0, 0,
    ]  # fmt: skip
    assert gw.read_registers(address=STATUS, count=1) == [0]
    # image lengths in bits: intelligent out 0, intelligent in 8 words, digital out 4, in 0
    assert gw.read_registers(address=IMAGE_LENGTHS, count=4) == [0, 128, 4, 0]
    assert gw.read_registers(address=MAPPING_REVISION, count=1) == [1]
    assert gw.read_registers(address=GROUP_DIAGNOSTICS, count=8) == [0] * 8
    assert gw.read_registers(address=USYS, count=2) == [24000, 24000]
    for hole in (0x1007, 0x100D, 0x1014, 0x1021, 0x1122, 0x2402, 0x3000):
        assert exc_code(lambda a=hole: gw.read_registers(address=a, count=1)) == 2, hex(hole)
    assert exc_code(lambda: gw.read_registers(address=0x100B, count=2)) == 2  # spans a hole


def test_supply_voltages_raise_status_bits() -> None:
    gw = steady_gateway()
    gw.set_supply(usys_mV=17000, ul_mV=16000)
    status = STATUS_USYS_LOW | STATUS_UL_UNDERVOLTAGE
    assert gw.read_registers(address=STATUS, count=1) == [status]
    assert gw.read_registers(address=0x0008, count=1) == [status]  # the packed copy
    assert gw.read_registers(address=USYS, count=2) == [17000, 16000]


def test_outputs_reach_the_module_with_change_times() -> None:
    changes: list[DoChange] = []
    gw = Bl20Gateway(station=default_station(), start_at_s=5.0, on_output_change=changes.append)
    gw.begin_request(now_s=5.5)
    gw.write_registers(address=OUTPUT_IMAGE, values=[0b0101], connection_id=1)
    assert gw.outputs(3) == (True, False, True, False)
    assert gw.read_registers(address=OUTPUT_IMAGE, count=2) == [0b0101, 0]
    assert [(c.channel, c.value, c.at_s) for c in changes] == [(0, True, 5.5), (2, True, 5.5)]
    # unused output registers ignore writes and read 0; bits above do3 are not stored
    gw.write_registers(address=OUTPUT_IMAGE + 1, values=[0xFFFF], connection_id=1)
    gw.write_registers(address=OUTPUT_IMAGE, values=[0xFFF1], connection_id=1)
    assert gw.read_registers(address=OUTPUT_IMAGE, count=2) == [0b0001, 0]
    # coils are the output image bits
    gw.write_coils(address=3, values=[True], connection_id=1)
    assert gw.read_coils(address=0, count=4) == [True, False, False, True]
    assert gw.outputs(3) == (True, False, False, True)
    assert gw.output_changes == changes
    assert exc_code(lambda: gw.read_coils(address=0x1FFF, count=2)) == 2
    with pytest.raises(GatewayError):
        gw.outputs(1)


def test_discrete_inputs_are_the_input_image_bits() -> None:
    gw = steady_gateway()
    bits = gw.read_discrete_inputs(address=16, count=16)  # word 1: 0x7FFF
    assert bits == [True] * 15 + [False]


def test_watchdog_drops_outputs_at_expiry_and_rearms() -> None:
    changes: list[DoChange] = []
    gw = Bl20Gateway(station=default_station(), start_at_s=0.0, on_output_change=changes.append)
    gw.begin_request(now_s=0.0)
    gw.write_registers(address=WATCHDOG_PRESET, values=[100], connection_id=1)
    gw.begin_request(now_s=0.010)
    gw.write_registers(address=OUTPUT_IMAGE, values=[0b0100], connection_id=1)
    gw.advance_to(0.109)
    assert gw.outputs(3) == (False, False, True, False)
    gw.advance_to(0.2)  # expired at 0.010 + 0.100
    assert gw.outputs(3) == (False, False, False, False)
    assert changes[-1] == DoChange(slot=3, channel=2, value=False, at_s=pytest.approx(0.110))
    gw.begin_request(now_s=0.250)
    # 0x1020: ms since the previous request
    assert gw.read_registers(address=WATCHDOG_ACTUAL, count=1) == [240]
    gw.write_registers(address=OUTPUT_IMAGE, values=[0b0100], connection_id=1)
    assert gw.outputs(3)[2] is True
    gw.begin_request(now_s=0.300)
    gw.write_registers(address=WATCHDOG_RESET, values=[1], connection_id=1)
    gw.advance_to(0.399)
    assert gw.outputs(3)[2] is True
    # preset 0: outputs hold for ever
    gw.begin_request(now_s=0.399)
    gw.write_registers(address=WATCHDOG_PRESET, values=[0], connection_id=1)
    gw.advance_to(100.0)
    assert gw.outputs(3)[2] is True


def test_connection_mode_single_writer() -> None:
    gw = steady_gateway()
    gw.connect(connection_id=1)
    gw.connect(connection_id=2)
    gw.write_registers(address=CONNECTION_MODE, values=[0x0001], connection_id=1)
    gw.write_registers(address=OUTPUT_IMAGE, values=[1], connection_id=1)
    code = exc_code(lambda: gw.write_registers(address=OUTPUT_IMAGE, values=[2], connection_id=2))
    assert code == ExcCode.ILLEGAL_FUNCTION  # a refused write answers exception 01
    assert exc_code(lambda: gw.write_coils(address=0, values=[False], connection_id=2)) == 1
    assert gw.read_registers(address=OUTPUT_IMAGE, count=1) == [1]  # reads stay allowed
    gw.disconnect(connection_id=1)
    gw.write_registers(address=OUTPUT_IMAGE, values=[2], connection_id=2)
    assert gw.outputs(3) == (False, True, False, False)


def test_connection_mode_grant_at_connect() -> None:
    gw = Bl20Gateway(station=default_station(), start_at_s=0.0)
    gw.write_registers(address=CONNECTION_MODE, values=[0x0003], connection_id=0)
    gw.disconnect(connection_id=0)
    gw.connect(connection_id=7)  # first to connect gets write permission
    gw.connect(connection_id=8)
    assert (
        exc_code(lambda: gw.write_registers(address=OUTPUT_IMAGE, values=[1], connection_id=8)) == 1
    )
    gw.write_registers(address=OUTPUT_IMAGE, values=[1], connection_id=7)
    assert (
        exc_code(lambda: gw.write_registers(address=CONNECTION_MODE, values=[4], connection_id=7))
        == 3
    )


def test_connection_timeout_register() -> None:
    gw = steady_gateway()
    assert gw.connection_timeout_s == 5  # the default station's power-on value
    gw.write_registers(address=CONNECTION_TIMEOUT, values=[9], connection_id=1)
    assert gw.read_registers(address=CONNECTION_TIMEOUT, count=1) == [9]
    assert gw.connection_timeout_s == 9


def test_save_restore_and_reboot() -> None:
    gw = steady_gateway(at_s=0.0)
    gw.write_registers(address=WATCHDOG_PRESET, values=[500], connection_id=1)
    gw.reboot(at_s=1.0)  # not saved: lost
    assert gw.read_registers(address=WATCHDOG_PRESET, count=1) == [0]
    gw.write_registers(address=WATCHDOG_PRESET, values=[500], connection_id=1)
    gw.write_registers(address=SAVE, values=[0x7361, 0x7665], connection_id=1)
    gw.write_registers(address=WATCHDOG_PRESET, values=[700], connection_id=1)
    gw.reboot(at_s=2.0)
    assert gw.read_registers(address=WATCHDOG_PRESET, count=1) == [500]
    # the key may also come as two single writes
    gw.write_registers(address=RESTORE_DEFAULTS, values=[0x6C6F], connection_id=1)
    gw.write_registers(address=RESTORE_DEFAULTS + 1, values=[0x6164], connection_id=1)
    assert gw.read_registers(address=WATCHDOG_PRESET, count=1) == [0]
    gw.reboot(at_s=3.0)
    assert gw.read_registers(address=WATCHDOG_PRESET, count=1) == [0]
    assert exc_code(lambda: gw.write_registers(address=SAVE, values=[0x1234], connection_id=1)) == 3
    assert (
        exc_code(lambda: gw.write_registers(address=SAVE + 1, values=[0x7665], connection_id=1))
        == 3
    )


def test_reboot_drops_outputs() -> None:
    gw = steady_gateway(at_s=0.0)
    gw.write_registers(address=OUTPUT_IMAGE, values=[0b1111], connection_id=1)
    gw.reboot(at_s=4.0)
    assert gw.outputs(3) == (False,) * 4
    assert {c.at_s for c in gw.output_changes[-4:]} == {4.0}


def test_per_module_areas() -> None:
    gw = steady_gateway()
    assert gw.read_registers(address=MODULE_INPUTS, count=4) == PACKED_DEFAULT[0:4]
    assert gw.read_registers(address=MODULE_INPUTS + 32, count=4) == PACKED_DEFAULT[4:8]
    assert gw.read_registers(address=MODULE_INPUTS + 4, count=28) == [0] * 28
    assert gw.read_registers(address=MODULE_INPUTS + 64, count=1) == [0]  # slot 3: no inputs
    assert (
        exc_code(lambda: gw.read_registers(address=MODULE_INPUTS + 96, count=1)) == 2
    )  # no slot 4
    gw.write_registers(address=MODULE_OUTPUTS + 64, values=[0b1000], connection_id=1)
    assert gw.outputs(3) == (False, False, False, True)
    assert gw.read_registers(address=OUTPUT_IMAGE, count=1) == [0b1000]
    assert gw.read_registers(address=MODULE_DIAGNOSTICS, count=4) == [0, 0, 0, 0]
    # parameters: 4-20 mA standard reads 0x0003; rewrite ch0 to 0-20 mA
    assert gw.read_registers(address=MODULE_PARAMETERS, count=4) == [3, 3, 3, 3]
    gw.write_registers(address=MODULE_PARAMETERS, values=[0x0002], connection_id=1)
    gw.advance_to(gw.now_s + 0.01)  # one conversion later
    assert gw.read_registers(address=0x0000, count=1) == [19660]  # round(12 / 20 * 32767)
    assert (
        exc_code(
            lambda: gw.write_registers(address=MODULE_PARAMETERS, values=[0x00F0], connection_id=1)
        )
        == 3
    )
    # read-only areas refuse writes with 02
    assert (
        exc_code(lambda: gw.write_registers(address=MODULE_INPUTS, values=[1], connection_id=1))
        == 2
    )
    assert exc_code(lambda: gw.write_registers(address=0x0000, values=[1], connection_id=1)) == 2
    assert exc_code(lambda: gw.write_registers(address=STATUS, values=[1], connection_id=1)) == 2


def test_write_is_checked_whole_before_anything_changes() -> None:
    gw = steady_gateway()
    # 0x09FF is the last output register, 0x0A00 is outside the map
    code = exc_code(lambda: gw.write_registers(address=0x09FF, values=[1, 1], connection_id=1))
    assert code == 2
    code = exc_code(lambda: gw.write_registers(address=0x1020, values=[1], connection_id=1))
    assert code == 2
    # a writable register followed by a hole (0x1132): refused whole, the first unchanged
    code = exc_code(
        lambda: gw.write_registers(address=CONNECTION_TIMEOUT, values=[9, 1], connection_id=1)
    )
    assert code == 2
    assert gw.connection_timeout_s == 5  # the power-on value, unchanged


def test_freeze_inputs_keeps_the_old_image() -> None:
    gw = steady_gateway(at_s=0.0)
    gw.freeze_inputs(frozen=True)
    gw.feed(values={**STEADY_VALUES, "lah1_leading_mA": 4.0}, at_s=1.0)
    gw.advance_to(1.2)  # 25 filter time constants later
    assert gw.read_registers(address=0x0000, count=1) == [16384]
    assert gw.read_registers(address=MODULE_INPUTS, count=1) == [16384]
    assert gw.measured_values(1)[0] == pytest.approx(4.0)  # the module itself moved on
    gw.freeze_inputs(frozen=False)
    assert gw.read_registers(address=0x0000, count=1) == [0]


def test_unknown_signal_is_refused_and_unwired_contract_signals_ignored() -> None:
    gw = steady_gateway()
    with pytest.raises(GatewayError, match="unknown plant signal"):
        gw.feed(values={"lah9_leading_mA": 1.0}, at_s=200.0)
    # a station that leaves LAV trailing unwired takes the plant's full set of signals
    data = yaml.safe_load(DEFAULT_STATION_PATH.read_text(encoding="utf-8"))
    lav_slot = next(
        s
        for s in data["slots"]
        if any(c.get("signal") == "lav_trailing_V" for c in s.get("channels", []))
    )
    for c in lav_slot["channels"]:
        if c.get("signal") == "lav_trailing_V":
            c["signal"] = "off"
    unwired = steady_gateway(station=parse_station(data, source="test-station"))
    assert "lav_trailing_V" not in unwired.signals
    unwired.feed(values=STEADY_VALUES, at_s=200.0)  # no error for the unwired signal
    assert "lav_leading_V" in unwired.signals


# (signal, value, raw word, channel diagnostic bits); raw per docs/hardware.md's formulas
DIAGNOSTIC_POINTS = [
    ("lah1_leading_mA", 4.0, 0x0000, 0),
    ("lah1_leading_mA", 12.0, 16384, 0),
    ("lah1_leading_mA", 20.0, 0x7FFF, 0),
    ("lah1_leading_mA", 20.2, 0x7FFF, 0),
    ("lah1_leading_mA", 20.5, 0x7FFF, 0x01),  # out of range
    ("lah1_leading_mA", 3.8, 0xFE66, 0),
    ("lah1_leading_mA", 3.5, 0xFC00, 0x01),  # round(-0.5 / 16 * 32767) = -1024
    ("lah1_leading_mA", 3.0, 0xF800, 0x01),  # -2048; 3 mA is not below 3 mA
    ("lah1_leading_mA", 2.0, 0x8000, 0x02),  # wire break: wire_break_raw
    ("lav_leading_V", 0.0, 0x0000, 0),
    ("lav_leading_V", 10.0, 0x7FFF, 0),
    ("lav_leading_V", 10.1, 0x7FFF, 0),
    ("lav_leading_V", 10.5, 0x7FFF, 0x01),
]


@pytest.mark.parametrize(("signal", "value", "raw", "diag"), DIAGNOSTIC_POINTS)
def test_diagnostic_bits_through_the_register_map(
    signal: str, value: float, raw: int, diag: int
) -> None:
    gw = steady_gateway(at_s=0.0, values={**STEADY_VALUES, signal: value})
    slot = 1 if signal.endswith("_mA") else 2
    packed_at = 0 if slot == 1 else 4
    assert gw.read_registers(address=packed_at, count=1) == [raw]
    assert gw.read_registers(address=MODULE_INPUTS + 32 * (slot - 1), count=1) == [raw]
    assert gw.read_registers(address=MODULE_DIAGNOSTICS + 32 * (slot - 1), count=1) == [diag]
    group = (1 << (slot - 1)) if diag else 0
    status = 0x0001 if diag else 0
    assert gw.read_registers(address=GROUP_DIAGNOSTICS, count=1) == [group]
    assert gw.read_registers(address=STATUS, count=1) == [status]
    assert gw.read_registers(address=0x0008, count=2) == [status, group]  # packed copies


def test_a_fault_acts_at_every_feed_while_the_plant_value_holds_still() -> None:
    # feed skips a channel whose value holds still; it must not skip one a fault acts on
    from emulators.bl20.wiring import Drift, Noise, Stuck

    gw = steady_gateway(at_s=0.0)
    gw.set_wiring_faults(faults=[Noise(rms=1.0, seed=3)], signal="lah1_leading_mA", at_s=0.0)
    seen = []
    for k in range(1, 40):
        gw.feed(values=STEADY_VALUES, at_s=k * 0.002)
        seen.append(gw.measured_values(1)[0])
    assert len(set(seen)) > 5  # a fresh noise sample converted again and again
    # a drift is 0 at its start, so its first feed puts the plant's own value on the
    # wire: the feeds after it must still apply it (2 mA/s over 1 s)
    drifting = steady_gateway(at_s=0.0)
    drifting.set_wiring_faults(faults=[Drift(rate_per_s=2.0)], signal="lah1_leading_mA", at_s=0.0)
    for k in range(1, 501):
        drifting.feed(values=STEADY_VALUES, at_s=k * 0.002)
    drifting.advance_to(1.5)
    assert drifting.measured_values(1)[0] == pytest.approx(12.0 + 2.0, abs=0.01)
    # cleared: the channel measures the plant's 12 mA again (filter settling towards it)
    gw.set_wiring_faults(faults=[], signal="lah1_leading_mA", at_s=0.08)
    gw.feed(values=STEADY_VALUES, at_s=0.082)
    gw.advance_to(1.0)
    assert gw.measured_values(1)[0] == pytest.approx(STEADY_VALUES["lah1_leading_mA"])
    # a stuck value holds while the plant moves; released, the plant's value shows
    gw.set_wiring_faults(faults=[Stuck(value=20.0)], signal="lah1_leading_mA", at_s=1.0)
    gw.feed(values={**STEADY_VALUES, "lah1_leading_mA": 4.0}, at_s=1.002)
    gw.advance_to(2.0)
    assert gw.measured_values(1)[0] == pytest.approx(20.0)
    gw.set_wiring_faults(faults=[], signal="lah1_leading_mA", at_s=2.0)
    gw.feed(values={**STEADY_VALUES, "lah1_leading_mA": 4.0}, at_s=2.002)
    gw.advance_to(3.0)
    assert gw.measured_values(1)[0] == pytest.approx(4.0)


def test_feeding_a_held_value_again_changes_nothing() -> None:
    gw = steady_gateway(at_s=0.0)
    other = steady_gateway(at_s=0.0)
    changed = {**STEADY_VALUES, "lah1_leading_mA": 16.0}
    for k in range(1, 200):
        at_s = k * 0.002
        values = changed if 50 <= k < 120 else STEADY_VALUES
        gw.feed(values=values, at_s=at_s)  # every 2 ms, most of them the same values
        if k in (50, 120):
            other.feed(values=values, at_s=at_s)  # only at the changes
        other.advance_to(at_s)
        assert gw.measured_values(1) == other.measured_values(1)
        assert gw.read_registers(address=0x0000, count=8) == other.read_registers(
            address=0x0000, count=8
        )
