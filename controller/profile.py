"""Side-profile reconstruction from LAV columns, the paper's (4a) and (4b).

Each LAV scan is one column: the blocked span between the bottom (first beam blocked)
and the top (last beam blocked).  Column i is placed at ``x_i = T * sum_{j < i} v(j)``
behind the first column, i.e. at its distance behind the object's front.  Seen in scan
order the image is the mirror of the object (Fig. 1c); placing columns by distance
behind the front un-mirrors it.

Which speed spaces the columns is the design configuration of Example 1:

- DC-A: the commanded conveyor speed (no measurement, no slip assumed);
- DC-B: the measured conveyor speed (encoder), still no slip assumed;
- DC-C: the object's own speed from the LAH (object-based calibration).

Pure functions, no I/O.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

from controller.errors import ControllerError
from controller.scaling import beam_to_position_m


class ProfileSource(enum.StrEnum):
    """Which speed spaces the LAV columns (Example 1's design configurations)."""

    DC_A = "commanded"
    DC_B = "encoder"
    DC_C = "object"


@dataclass(frozen=True, kw_only=True)
class LavColumn:
    """One LAV scan: bottom and top of the blocked span (m above the belt)."""

    bottom_m: float
    top_m: float


@dataclass(frozen=True, kw_only=True)
class ProfilePoint:
    """One reconstructed column: distance behind the object's front and its span (m)."""

    x_m: float
    bottom_m: float
    top_m: float


def lav_column(
    *, first_beam: int | None, last_beam: int | None, first_beam_m: float, pitch_m: float
) -> LavColumn | None:
    """Column from the LAV's first/last blocked beams (beam 1 at the belt), or ``None``.

    Heights are beam positions ``first_beam_m + (i - 1) * pitch_m``.
    """
    if first_beam is None or last_beam is None:
        return None
    low, high = sorted((first_beam, last_beam))
    return LavColumn(
        bottom_m=beam_to_position_m(beam=low, first_beam_m=first_beam_m, pitch_m=pitch_m),
        top_m=beam_to_position_m(beam=high, first_beam_m=first_beam_m, pitch_m=pitch_m),
    )


def column_speeds_m_s(
    *,
    source: ProfileSource,
    commanded_m_s: Sequence[float],
    encoder_m_s: Sequence[float],
    object_m_s: Sequence[float | None],
) -> list[float]:
    """Speeds that space the columns for one design configuration.

    For DC-C a missing object-speed estimate falls back to the encoder speed at that
    scan (the paper's assumption 3 requires an LAH edge at every LAV scan; where it is
    violated this is the best remaining information).

    Raises:
        ControllerError: the sequences differ in length.
    """
    if not len(commanded_m_s) == len(encoder_m_s) == len(object_m_s):
        raise ControllerError("speed sequences must have one value per LAV scan")
    if source is ProfileSource.DC_A:
        return list(commanded_m_s)
    if source is ProfileSource.DC_B:
        return list(encoder_m_s)
    return [enc if obj is None else obj for enc, obj in zip(encoder_m_s, object_m_s, strict=True)]


def reconstruct_profile(
    *, columns: Sequence[LavColumn | None], speeds_m_s: Sequence[float], period_s: float
) -> tuple[ProfilePoint, ...]:
    """(4a)+(4b): place each non-empty column at ``T * sum_{j<i} v(j)`` behind the first.

    ``columns[i]`` and ``speeds_m_s[i]`` belong to scan i; scans before the first
    blocked column are skipped, gaps inside are kept out of the output.

    Raises:
        ControllerError: lengths differ or ``period_s`` <= 0.
    """
    if len(columns) != len(speeds_m_s):
        raise ControllerError("need one speed per LAV column")
    if period_s <= 0.0:
        raise ControllerError(f"scan period must be > 0 s, got {period_s}")
    points: list[ProfilePoint] = []
    x_m: float | None = None
    for column, speed in zip(columns, speeds_m_s, strict=True):
        if x_m is None and column is None:
            continue
        if x_m is None:
            x_m = 0.0
        if column is not None:
            points.append(ProfilePoint(x_m=x_m, bottom_m=column.bottom_m, top_m=column.top_m))
        x_m += speed * period_s
    return tuple(points)


def object_length_m(profile: Sequence[ProfilePoint]) -> float:
    """Length of a reconstructed profile: last column's distance behind the front (m)."""
    return profile[-1].x_m if profile else 0.0
