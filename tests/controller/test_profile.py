"""Profile reconstruction (4a, 4b) with DC-A, DC-B and DC-C spacing."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.errors import ControllerError
from controller.profile import (
    LavColumn,
    ProfileSource,
    column_speeds_m_s,
    lav_column,
    object_length_m,
    reconstruct_profile,
)

T = 0.04


def triangle_scans(
    *, length_m: float, height_m: float, object_speeds: list[float]
) -> list[LavColumn | None]:
    """LAV columns of a right triangle (tall at its front) passing an LAV at x = 0."""
    columns: list[LavColumn | None] = []
    travelled = 0.0
    for speed in object_speeds:
        # `travelled` is how far the front is past the LAV at this scan
        if 0.0 <= travelled <= length_m:
            columns.append(LavColumn(bottom_m=0.0, top_m=height_m * (1 - travelled / length_m)))
        else:
            columns.append(None)
        travelled += speed * T
    return columns


def test_slipping_object_dc_b_is_distorted_dc_c_is_not() -> None:
    belt = [0.3] * 5 + [0.6] * 55
    obj = [0.3] * 5 + [0.45] * 55  # the object slips: it only reaches 0.45 m/s
    columns = triangle_scans(length_m=0.3, height_m=0.1, object_speeds=obj)
    speeds = {
        src: column_speeds_m_s(
            source=src, commanded_m_s=[0.6] * 60, encoder_m_s=belt, object_m_s=list(obj)
        )
        for src in ProfileSource
    }
    lengths = {
        src: object_length_m(reconstruct_profile(columns=columns, speeds_m_s=s, period_s=T))
        for src, s in speeds.items()
    }
    true_length = object_length_m(reconstruct_profile(columns=columns, speeds_m_s=obj, period_s=T))
    assert lengths[ProfileSource.DC_C] == pytest.approx(true_length)
    assert abs(true_length - 0.3) <= 0.45 * T  # within one scan step of the truth
    assert lengths[ProfileSource.DC_B] > true_length + 0.05
    assert lengths[ProfileSource.DC_A] > lengths[ProfileSource.DC_B]


def test_dc_c_falls_back_to_encoder_without_lah_estimate() -> None:
    speeds = column_speeds_m_s(
        source=ProfileSource.DC_C,
        commanded_m_s=[1.0, 1.0],
        encoder_m_s=[0.3, 0.4],
        object_m_s=[None, 0.35],
    )
    assert speeds == [0.3, 0.35]
    with pytest.raises(ControllerError):
        column_speeds_m_s(
            source=ProfileSource.DC_A, commanded_m_s=[1.0], encoder_m_s=[], object_m_s=[]
        )


def test_lav_column_from_beams() -> None:
    col = lav_column(first_beam=1, last_beam=41, first_beam_m=0.01, pitch_m=0.0025)
    assert col == LavColumn(bottom_m=0.01, top_m=pytest.approx(0.11))
    assert lav_column(first_beam=None, last_beam=None, first_beam_m=0.0, pitch_m=0.0025) is None


@given(st.lists(st.floats(0.0, 2.0), min_size=1, max_size=50))
def test_columns_are_spaced_by_the_integrated_speed(speeds: list[float]) -> None:
    columns = [LavColumn(bottom_m=0.0, top_m=0.05)] * len(speeds)
    profile = reconstruct_profile(columns=columns, speeds_m_s=speeds, period_s=T)
    assert len(profile) == len(speeds)
    assert profile[0].x_m == 0.0
    for i in range(1, len(profile)):
        assert profile[i].x_m - profile[i - 1].x_m == pytest.approx(speeds[i - 1] * T)
