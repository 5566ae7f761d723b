"""Edges and spans (2a)-(2c): the paper's Tables I and II, filters, properties."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from controller.edges import (
    EdgePair,
    StuckBeamFilter,
    decode_edge_pair,
    find_runs,
    hex_of_scan,
    scan_edges,
)
from controller.errors import ScalingError

# Table I (LAV), columns k = 1..8, rows p8 (top) .. p1 (bottom), copied from the paper.
TABLE_I_ROWS_P8_TO_P1 = [
    [0, 0, 0, 1, 1, 0, 0, 0],
    [0, 0, 1, 1, 1, 1, 0, 1],
    [0, 1, 1, 1, 1, 1, 1, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, 1, 1, 1, 1, 1, 1, 0],
    [0, 1, 1, 1, 1, 1, 0, 0],
    [0, 0, 1, 1, 1, 1, 0, 0],
    [0, 0, 0, 1, 1, 0, 0, 0],
]
TABLE_I_HEX = ["18", "3C", "7E", "FF", "FF", "7E", "38", "70"]
TABLE_I_EL = [5, 6, 7, None, None, 7, 6, 7]
TABLE_I_ET = [4, 3, 2, None, None, 2, 4, 5]
TABLE_I_SV = [2, 4, 6, None, None, 6, 3, 3]


def table_i_column(k: int) -> list[int]:
    """Beam states p1..p8 of column k (1-based)."""
    return [row[k - 1] for row in reversed(TABLE_I_ROWS_P8_TO_P1)]


@pytest.mark.parametrize("k", range(1, 9))
def test_table_i_lav_edges_and_span(k: int) -> None:
    states = table_i_column(k)
    edges = scan_edges(states, beta=1)
    assert hex_of_scan(states, msb_first_beam=8) == TABLE_I_HEX[k - 1]
    assert edges.leading == TABLE_I_EL[k - 1]
    assert edges.trailing == TABLE_I_ET[k - 1]
    assert edges.span == TABLE_I_SV[k - 1]


# Table II (LAH), rows k = 13 .. 1, beams p1..p8, E_L, E_T, S_h. "-" is None.
# The printed hex has two typos (PAPER.md): k = 6 reads F1 for 11111000 (F8) and
# k = 2 reads A0 for 10000000 (80); the beam states are trusted, the hex corrected.
# k = 1 prints "-" for an empty scan while k = 13 prints 0, 0, 0; we follow k = 13.
TABLE_II = [
    (13, "00000000", "00", 0, 0, 0),
    (12, "00000001", "01", None, 8, None),
    (11, "00000011", "03", None, 7, None),
    (10, "00000111", "07", None, 6, None),
    (9, "00001111", "0F", None, 5, None),
    (8, "00111110", "3E", 7, 3, 5),
    (7, "01111100", "7C", 6, 2, 5),
    (6, "11111000", "F8", 5, None, None),
    (5, "11110000", "F0", 4, None, None),
    (4, "11100000", "E0", 3, None, None),
    (3, "11000000", "C0", 2, None, None),
    (2, "10000000", "80", 1, None, None),
    (1, "00000000", "00", 0, 0, 0),
]


@pytest.mark.parametrize("row", TABLE_II, ids=[f"k={r[0]}" for r in TABLE_II])
def test_table_ii_lah_edges_and_span(
    row: tuple[int, str, str, int | None, int | None, int | None],
) -> None:
    k, bits, hex_, el, et, sh = row
    states = [int(b) for b in bits]
    edges = scan_edges(states, beta=1)
    assert hex_of_scan(states, msb_first_beam=1) == hex_
    assert (edges.leading, edges.trailing, edges.span) == (el, et, sh), f"k = {k}"


def test_table_ii_hex_typos_are_typos() -> None:
    # The printed values are not what the beam states give.
    assert hex_of_scan([1, 1, 1, 1, 1, 0, 0, 0], msb_first_beam=1) != "F1"
    assert hex_of_scan([1, 0, 0, 0, 0, 0, 0, 0], msb_first_beam=1) != "A0"


def test_entering_and_leaving_flags() -> None:
    (entering,) = find_runs([1, 1, 0, 0, 0, 0], beta=1)
    assert entering.entering
    assert not entering.leaving
    (leaving,) = find_runs([0, 0, 0, 0, 1, 1], beta=1)
    assert leaving.leaving
    assert not leaving.entering
    (inside,) = find_runs([0, 1, 1, 0, 0, 0], beta=1)
    assert not inside.entering
    assert not inside.leaving
    assert inside.span == 2


def test_two_objects_in_view_are_two_runs() -> None:
    runs = find_runs([0, 1, 1, 1, 0, 0, 1, 1, 0, 0], beta=1)
    assert [(r.trailing_edge, r.leading_edge, r.span) for r in runs] == [(2, 4, 3), (7, 8, 2)]
    edges = scan_edges([0, 1, 1, 1, 0, 0, 1, 1, 0, 0], beta=1)
    assert (edges.leading, edges.trailing, edges.span) == (8, 2, None)


def test_beta_drops_short_runs_and_bridges_short_gaps() -> None:
    # a single noisy blocked beam at 2 is dropped with beta = 2
    assert [(r.first_beam, r.last_beam) for r in find_runs([0, 1, 0, 0, 1, 1, 1, 0], beta=2)] == [
        (5, 7)
    ]
    # a one-beam gap inside an object is bridged with beta = 3 (gaps < beta - 1 = 2)
    runs = find_runs([0, 1, 1, 1, 0, 1, 1, 1, 0, 0], beta=3)
    assert [(r.first_beam, r.last_beam) for r in runs] == [(2, 8)]
    # a two-beam gap is a real gap with beta = 3
    runs = find_runs([1, 1, 1, 0, 0, 1, 1, 1, 0, 0], beta=3)
    assert [(r.first_beam, r.last_beam) for r in runs] == [(1, 3), (6, 8)]


def test_bad_inputs_raise() -> None:
    with pytest.raises(ScalingError):
        find_runs([0, 1], beta=0)
    with pytest.raises(ScalingError):
        find_runs([], beta=1)
    with pytest.raises(ScalingError):
        find_runs([0, 2], beta=1)


def test_decode_edge_pair_suppresses_edges_at_array_ends() -> None:
    pair = decode_edge_pair(
        leading_beam=120, trailing_beam=1, beams=120, first_beam_m=0.0, pitch_m=0.005
    )
    assert pair.occupied
    assert pair.leading_m is None
    assert pair.trailing_m is None
    pair = decode_edge_pair(
        leading_beam=60, trailing_beam=11, beams=120, first_beam_m=0.1, pitch_m=0.005
    )
    assert pair.leading_m == pytest.approx(0.1 + 59 * 0.005)
    assert pair.trailing_m == pytest.approx(0.1 + 10 * 0.005)
    empty = decode_edge_pair(
        leading_beam=None, trailing_beam=None, beams=120, first_beam_m=0.0, pitch_m=0.005
    )
    assert not empty.occupied


scans = st.lists(st.integers(0, 1), min_size=1, max_size=64)


@given(scans)
def test_beta_one_runs_cover_exactly_the_blocked_beams(states: list[int]) -> None:
    runs = find_runs(states, beta=1)
    covered = {i for r in runs for i in range(r.first_beam, r.last_beam + 1)}
    assert covered == {i for i, s in enumerate(states, start=1) if s}
    # runs are disjoint, ordered and separated by at least one made beam
    for a, b in itertools.pairwise(runs):
        assert b.first_beam > a.last_beam + 1


@given(scans, st.integers(1, 6))
def test_runs_are_ordered_long_enough_and_spans_consistent(states: list[int], beta: int) -> None:
    runs = find_runs(states, beta=beta)
    for run in runs:
        assert 1 <= run.first_beam <= run.last_beam <= len(states)
        assert states[run.first_beam - 1] == 1
        assert states[run.last_beam - 1] == 1
        if run.span is not None:
            assert run.span == run.last_beam - run.first_beam + 1 >= beta
            assert run.trailing_edge is not None
            assert run.leading_edge is not None
            assert run.trailing_edge <= run.leading_edge
    for a, b in itertools.pairwise(runs):
        assert b.first_beam - a.last_beam - 1 >= max(1, beta - 1)


@given(scans, st.integers(1, 6))
def test_mirroring_the_array_swaps_leading_and_trailing(states: list[int], beta: int) -> None:
    n = len(states)
    forward = find_runs(states, beta=beta)
    mirrored = find_runs(list(reversed(states)), beta=beta)
    assert len(forward) == len(mirrored)
    for run, image in zip(forward, reversed(mirrored), strict=True):
        assert image.first_beam == n + 1 - run.last_beam
        assert image.last_beam == n + 1 - run.first_beam
        assert image.span == run.span


@given(st.integers(2, 40), st.integers(1, 30), st.integers(0, 30))
def test_object_moving_through_array_edges_track_it(n: int, length: int, shift: int) -> None:
    # An object of `length` beams whose front is at beam `front` (may be outside).
    front = shift
    states = [1 if front - length < i <= front else 0 for i in range(1, n + 1)]
    edges = scan_edges(states, beta=1)
    if not any(states):
        assert (edges.leading, edges.trailing, edges.span) == (0, 0, 0)
        return
    assert edges.leading == (front if front < n else None)
    trail = front - length + 1
    assert edges.trailing == (trail if trail > 1 else None)
    if edges.leading is not None and edges.trailing is not None:
        assert edges.span == length


def test_stuck_beam_is_learned_alone_and_then_hidden_under_an_object() -> None:
    f = StuckBeamFilter(stuck_after_s=0.3, first_beam_m=0.0, pitch_m=0.005)
    beam40_m = 39 * 0.005

    def pair(lead: int | None, trail: int | None) -> EdgePair:
        return decode_edge_pair(
            leading_beam=lead, trailing_beam=trail, beams=120, first_beam_m=0.0, pitch_m=0.005
        )

    events = []
    for k in range(10):  # nothing but beam 40, motionless, for 0.36 s
        out, event = f.apply(now_s=k * 0.04, leading_beam=40, trailing_beam=40, pair=pair(40, 40))
        if event:
            events.append(event)
    assert events == [{"event": "stuck_beam", "at_s": pytest.approx(0.32), "beam": 40}]
    assert out is not None
    assert not out.occupied  # the lone stuck beam is nothing
    # an object upstream of it: the leading output shows beam 40, which is hidden
    out, _ = f.apply(now_s=1.0, leading_beam=40, trailing_beam=11, pair=pair(40, 11))
    assert out is not None
    assert out.leading_m is None
    assert out.trailing_m == pytest.approx(10 * 0.005)
    # an object over it: the trailing output sticks at beam 40, hidden
    out, _ = f.apply(now_s=2.0, leading_beam=90, trailing_beam=40, pair=pair(90, 40))
    assert out is not None
    assert out.trailing_m is None
    assert out.leading_m == pytest.approx(89 * 0.005)
    assert beam40_m == pytest.approx(0.195)
    # nothing blocked at all: the lens is clean again
    out, event = f.apply(now_s=3.0, leading_beam=None, trailing_beam=None, pair=pair(None, None))
    assert event == {"event": "stuck_beam_cleared", "at_s": 3.0, "beam": 40}
    assert f.stuck_beam is None


def test_a_moving_one_beam_reading_is_not_a_stuck_beam() -> None:
    f = StuckBeamFilter(stuck_after_s=0.3, first_beam_m=0.0, pitch_m=0.005)
    for k in range(20):
        beam = 10 + k
        f.apply(now_s=k * 0.04, leading_beam=beam, trailing_beam=beam, pair=None)
    assert f.stuck_beam is None
