"""controller/drives.py ``_tpdo_values_callback``: the values BaseNode402 keeps, less CPU.

Two canopen masters of the same drive, one keeping ``tpdo_values`` with BaseNode402's
own callback and one with ours, take the same frames: the values, and any error a frame
raises, must be the same.
"""

from __future__ import annotations

import time

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.drives import (
    DriveRole,
    _take_tpdo_values,
    _tpdo_values_callback,
    build_object_dictionary,
    write_pdo,
)
from tests.controller.test_drives import Bench, bench  # noqa: F401 - the fixture

ROLES = list(DriveRole)


def _master(role: DriveRole, *, ours: bool) -> BaseNode402:
    """A BaseNode402 on a network without a bus (frames are fed to its maps, RPDO
    values written into them)."""
    network = canopen.Network()
    od = build_object_dictionary(role=role, node_id=5, event_timer_ms=10, actuals_inhibit_100us=80)
    node = BaseNode402(5, od)  # type: ignore[no-untyped-call]
    network.add_node(node)
    node.tpdo.read(from_od=True)  # type: ignore[no-untyped-call]
    node.rpdo.read(from_od=True)  # type: ignore[no-untyped-call]
    node.setup_402_state_machine(read_pdos=False)  # type: ignore[no-untyped-call]
    if ours:
        assert _take_tpdo_values(node)
    return node


def _take(node: BaseNode402, tpdo: int, data: bytes) -> tuple[dict[int, object], object]:
    """Hand one frame to a TPDO map as canopen's receive does; the values and the error."""
    pdo_map = node.tpdo[tpdo]
    error: object = None
    try:
        pdo_map.on_message(pdo_map.cob_id, bytearray(data), time.monotonic())
    except Exception as exc:  # the very exception is compared
        error = (type(exc), str(exc))
    return dict(node.tpdo_values), error


@settings(max_examples=300, deadline=None)
@given(
    role=st.sampled_from(ROLES),
    frames=st.lists(
        st.tuples(st.sampled_from([1, 2]), st.binary(min_size=0, max_size=8)),
        min_size=1,
        max_size=20,
    ),
)
def test_the_same_values_and_errors_as_basenode402(
    role: DriveRole, frames: list[tuple[int, bytes]]
) -> None:
    theirs = _master(role, ours=False)
    ours = _master(role, ours=True)
    for tpdo, data in frames:
        if not theirs.tpdo[tpdo].enabled:
            continue  # the drum's TPDO2: not valid, nothing subscribed
        assert _take(ours, tpdo, data) == _take(theirs, tpdo, data)
        for name, value in ours.tpdo_values.items():
            assert type(value) is type(theirs.tpdo_values[name])


def test_full_frames_give_the_mapped_values() -> None:
    node = _master(DriveRole.C1, ours=True)
    # statusword 0x0627, velocity actual -1000 mm/s; then position actual 123456 um
    _take(node, 1, bytes.fromhex("2706") + (-1000).to_bytes(4, "little", signed=True))
    _take(node, 2, (123456).to_bytes(4, "little", signed=True))
    assert node.tpdo_values == {0x6041: 0x0627, 0x606C: -1000, 0x6064: 123456}


def test_a_short_frame_raises_canopens_error_after_the_values_before_it() -> None:
    theirs = _master(DriveRole.C1, ours=False)
    ours = _master(DriveRole.C1, ours=True)
    short = bytes.fromhex("2700E803")  # the statusword and half the velocity
    assert _take(ours, 1, short) == _take(theirs, 1, short)
    values, error = _take(ours, 1, short)
    assert values[0x6041] == 0x27
    assert values[0x606C] == 0  # not written
    assert error is not None
    assert "Mismatch between expected and actual data size" in str(error)


@pytest.mark.parametrize(
    "entries",
    [
        # bit-mapped entries (canopen shifts and masks them)
        ((0x6041, 16), (0x6060, 4), (0x6061, 4)),
        ((0x6041, 12), (0x606C, 20)),
        ((0x6061, 1), (0x6060, 7), (0x6061, 8), (0x6041, 16)),
        # whole bytes, but fewer than the type's: canopen reads the type's size
        ((0x6041, 16), (0x606C, 16), (0x6064, 32)),
    ],
)
def test_a_map_not_as_the_types_is_read_as_canopen_reads_it(
    entries: tuple[tuple[int, int], ...],
) -> None:
    nodes = [_master(DriveRole.C1, ours=flag) for flag in (False, True)]
    for node in nodes:
        pdo_map = node.tpdo[1]
        pdo_map.clear()
        for index, bits in entries:
            pdo_map.add_variable(index, 0, bits)
    for data in (bytes(range(1, 9)), b"\xff" * 8, b"\x80\x01\x7f\xfe\x00\x00\x00\x00"):
        assert _take(nodes[1], 1, data) == _take(nodes[0], 1, data)


def test_a_map_read_again_is_decoded_by_its_new_entries() -> None:
    theirs = _master(DriveRole.C1, ours=False)
    ours = _master(DriveRole.C1, ours=True)
    data = bytes.fromhex("2706E8030000")
    assert _take(ours, 1, data) == _take(theirs, 1, data)
    for node in (theirs, ours):
        pdo_map = node.tpdo[1]
        pdo_map.clear()
        pdo_map.add_variable(0x606C, 0, 32)
        pdo_map.add_variable(0x6041, 0, 16)
    assert _take(ours, 1, data) == _take(theirs, 1, data)
    assert ours.tpdo_values[0x606C] == 0x03E80627


def test_the_drive_bus_keeps_the_values_with_ours(bench: Bench) -> None:  # noqa: F811
    bench.bus.start()
    for role in DriveRole:
        node = bench.bus._drives[role].node
        for pdo_map in node.tpdo.values():
            assert node.on_TPDOs_update_callback not in pdo_map.callbacks
        assert any(
            getattr(cb, "__qualname__", "") == _tpdo_values_callback(node).__qualname__
            for cb in node.tpdo[1].callbacks
        )
    # and they are the drives' values: the fakes' statuswords show OPERATION ENABLED
    assert bench.bus.statusword(DriveRole.C1) & 0x6F == 0x27


@settings(max_examples=300, deadline=None)
@given(
    role=st.sampled_from(ROLES),
    writes=st.lists(
        st.tuples(
            st.sampled_from(["Controlword", "Target velocity", "Target position", "Statusword"]),
            st.integers(-(2**33), 2**33),
        ),
        min_size=1,
        max_size=12,
    ),
)
def test_write_pdo_leaves_the_bytes_and_errors_of_canopens_raw(
    role: DriveRole, writes: list[tuple[str, int]]
) -> None:
    # out-of-range values too: canopen's encode_raw raises (or warns) the same way
    theirs = _master(role, ours=False)
    ours = _master(role, ours=False)
    for name, value in writes:
        outcomes: list[tuple[object, bytes]] = []
        for node, ours_too in ((theirs, False), (ours, True)):
            rpdo = node.rpdo[1]
            try:
                if ours_too:
                    write_pdo(rpdo, name, value)
                else:
                    rpdo[name].raw = value
                outcomes.append((None, bytes(rpdo.data)))
            except Exception as exc:  # the very exception is compared
                outcomes.append(((type(exc), str(exc)), bytes(rpdo.data)))
        assert outcomes[0] == outcomes[1], (name, value)


def test_write_pdo_of_a_map_not_on_whole_bytes_is_canopens_raw() -> None:
    nodes = [_master(DriveRole.C1, ours=False) for _ in range(2)]
    for node in nodes:
        rpdo = node.rpdo[1]
        rpdo.clear()
        rpdo.add_variable(0x6040, 0, 12)
        rpdo.add_variable(0x6060, 0, 4)
        rpdo.add_variable(0x6041, 0, 16)
    # Controlword after Modes: its 12 bits must leave the 4 above them as they are
    for name, value in (("Modes of operation", 5), ("Controlword", 0x0ABC), ("Statusword", 7)):
        nodes[0].rpdo[1][name].raw = value
        write_pdo(nodes[1].rpdo[1], name, value)
    assert bytes(nodes[1].rpdo[1].data) == bytes(nodes[0].rpdo[1].data)
    assert bytes(nodes[1].rpdo[1].data) != bytes(len(nodes[1].rpdo[1].data))


def test_write_pdo_follows_a_map_read_again() -> None:
    nodes = [_master(DriveRole.C1, ours=False) for _ in range(2)]
    write_pdo(nodes[1].rpdo[1], "Target velocity", 1234)  # looked up in the first mapping
    for node in nodes:
        rpdo = node.rpdo[1]
        rpdo.clear()
        rpdo.add_variable(0x60FF, 0, 32)  # now at bytes 0..3
        rpdo.add_variable(0x6040, 0, 16)
    nodes[0].rpdo[1]["Target velocity"].raw = -5
    write_pdo(nodes[1].rpdo[1], "Target velocity", -5)
    assert bytes(nodes[1].rpdo[1].data) == bytes(nodes[0].rpdo[1].data)
    assert bytes(nodes[1].rpdo[1].data)[:4] == (-5).to_bytes(4, "little", signed=True)
