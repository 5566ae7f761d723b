"""The one CANopen decoder of a recorded run: it owns the COB-IDs (CiA 301 predefined
connection set) and the PDO layouts, and turns the bus record into typed series.

Two PDO layouts are possible, told apart by the controller's ``can.configure_pdos``:

- the controller's own mapping, written into the drives at start-up (its table in
  controller/drives.py): RPDO1 = controlword (u16) + target (i32: target velocity
  mm/s for a conveyor, target position for the drum); TPDO1 = statusword (u16) +
  velocity actual (conveyor, mm/s) or position actual (drum), i32; TPDO2 (conveyors) =
  position actual (i32, um);
- the EDS defaults (emulators/canbus/eds/): RPDO1 = controlword; RPDO2 = target (i32);
  TPDO1 = statusword + modes display; TPDO2 = velocity actual (i32) + position actual
  (i32).

A controlword can also arrive by SDO download to 0x6040 (expedited, 1 or 2 bytes).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from rig.records.schema import CanRecord

TPDO1 = 0x180
RPDO1 = 0x200
TPDO2 = 0x280
RPDO2 = 0x300
SDO_RX = 0x600
CONTROLWORD_INDEX = 0x6040
# SDO initiate download, expedited, size indicated: 2 bytes (0x2B) or 4 bytes (0x23)
SDO_EXPEDITED_WRITE = frozenset({0x2B, 0x23})


@dataclass(frozen=True)
class PdoField:
    """A signed 32-bit value at ``offset`` in the PDO with COB-ID ``base + node``."""

    base: int
    offset: int


@dataclass(frozen=True, kw_only=True)
class PdoLayout:
    target: PdoField  # target velocity (conveyor) or target position (drum)
    velocity_actual: PdoField | None  # 0x606C, mm/s (conveyors)
    target_beside_controlword: bool  # the target rides in RPDO1 after the controlword


def layout(*, controller_maps_pdos: bool, drum: bool) -> PdoLayout:
    """The PDO layout of one drive (module docstring)."""
    if controller_maps_pdos:
        return PdoLayout(
            target=PdoField(RPDO1, 2),
            velocity_actual=None if drum else PdoField(TPDO1, 2),
            target_beside_controlword=True,
        )
    return PdoLayout(
        target=PdoField(RPDO2, 0),
        velocity_actual=None if drum else PdoField(TPDO2, 0),
        target_beside_controlword=False,
    )


def controlword_cob_ids(node_id: int) -> frozenset[int]:
    """The frames that can carry a node's controlword: RPDO1 and SDO requests."""
    return frozenset({RPDO1 + node_id, SDO_RX + node_id})


@dataclass(frozen=True, kw_only=True)
class Controlword:
    """A controlword sent to a drive, with the target in force when it was sent (None
    while no target has been seen)."""

    clock_s: float
    word: int
    target: int | None


class CanopenDecoder:
    """Typed series of one run's bus record (times on the rig clock)."""

    def __init__(self, frames: Sequence[CanRecord], *, controller_maps_pdos: bool) -> None:
        self.frames = frames
        self.controller_maps_pdos = controller_maps_pdos

    def int32(self, node_id: int, field: PdoField) -> list[tuple[float, int]]:
        """(clock_s, value) of an INT32 PDO field of ``node_id``."""
        cob_id = field.base + node_id
        end = field.offset + 4
        return [
            (f.clock_s, struct.unpack_from("<i", f.data, field.offset)[0])
            for f in self.frames
            if f.can_id == cob_id and len(f.data) >= end
        ]

    def target_velocities(self, node_id: int) -> list[tuple[float, int]]:
        """(clock_s, mm/s) commanded to a conveyor drive."""
        pdos = layout(controller_maps_pdos=self.controller_maps_pdos, drum=False)
        return self.int32(node_id, pdos.target)

    def velocity_actuals(self, node_id: int) -> list[tuple[float, int]]:
        """(clock_s, mm/s) of a conveyor drive's velocity actual (0x606C) from its TPDO."""
        field = layout(controller_maps_pdos=self.controller_maps_pdos, drum=False).velocity_actual
        assert field is not None  # a conveyor's layout always carries it
        return self.int32(node_id, field)

    def statuswords(self, node_id: int) -> list[tuple[float, int]]:
        """(clock_s, 0x6041) from a drive's TPDO1, which starts with it in both layouts."""
        cob_id = TPDO1 + node_id
        return [
            (f.clock_s, struct.unpack_from("<H", f.data)[0])
            for f in self.frames
            if f.can_id == cob_id and len(f.data) >= 2
        ]

    def controlwords(self, node_id: int, *, drum: bool) -> list[Controlword]:
        """Every controlword sent to ``node_id`` (RPDO1 or SDO download to 0x6040), with
        the target in force: from RPDO1 itself, or the last RPDO2 (the EDS default)."""
        pdos = layout(controller_maps_pdos=self.controller_maps_pdos, drum=drum)
        rpdo1, rpdo2, sdo = RPDO1 + node_id, RPDO2 + node_id, SDO_RX + node_id
        target: int | None = None
        out: list[Controlword] = []
        for f in self.frames:
            raw = f.data
            if f.can_id == rpdo1 and len(raw) >= 2:
                if pdos.target_beside_controlword and len(raw) >= 6:
                    target = struct.unpack_from("<i", raw, 2)[0]
                word = struct.unpack_from("<H", raw)[0]
            elif f.can_id == rpdo2 and not pdos.target_beside_controlword and len(raw) >= 4:
                target = struct.unpack_from("<i", raw)[0]
                continue
            elif f.can_id == sdo and _is_controlword_download(raw):
                word = struct.unpack_from("<H", raw, 4)[0]
            else:
                continue
            out.append(Controlword(clock_s=f.clock_s, word=word, target=target))
        return out


def _is_controlword_download(raw: bytes) -> bool:
    return (
        len(raw) == 8
        and raw[0] in SDO_EXPEDITED_WRITE
        and struct.unpack_from("<HB", raw, 1) == (CONTROLWORD_INDEX, 0)
    )
