"""Edges and spans of a line array scan, the paper's (2a)-(2c), and analog edge pairs.

Beam numbering: beam 1 is the first beam of the array.  On an LAH beam 1 is the
upstream end, so an object travels towards beam N; the leading edge E_L is the
downstream-most blocked beam of an object and the trailing edge E_T its upstream-most
blocked beam.  On the LAV beam 1 is at the belt; E_L is then the top and E_T the bottom
of a blocked run (Table I).

Run-length filter beta (2a, 2b), as implemented here (the paper's formula is
degenerate for beta = 1 and loses edges next to a single noisy beam):

1. blocked runs shorter than beta beams are noise and are dropped;
2. gaps of made beams shorter than beta - 1 between two remaining runs are bridged
   (a beam seen through feathers does not split an object);
3. each remaining run is one object.  Its leading edge is its downstream end unless the
   run touches beam N (the object may continue beyond the array: it is leaving), its
   trailing edge is its upstream end unless the run touches beam 1 (entering).  This
   reproduces Tables I and II: an edge at the array's end is reported as "-".

The span (2c) is S = E_L - E_T + 1 when both edges exist.  Nothing blocked reads
E_L = E_T = S = 0 as in Table II, k = 13.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from controller.errors import ScalingError
from controller.scaling import beam_to_position_m


@dataclass(frozen=True, kw_only=True)
class Run:
    """One object seen by a line array scan, in beam numbers (1-based).

    Attributes:
        first_beam: lowest blocked beam of the run.
        last_beam: highest blocked beam of the run.
        beams: N of the array (to know whether the run touches an end).
    """

    first_beam: int
    last_beam: int
    beams: int

    @property
    def leading_edge(self) -> int | None:
        """E_L (2a): downstream end, ``None`` when the run reaches beam N."""
        return None if self.last_beam >= self.beams else self.last_beam

    @property
    def trailing_edge(self) -> int | None:
        """E_T (2b): upstream end, ``None`` when the run reaches beam 1."""
        return None if self.first_beam <= 1 else self.first_beam

    @property
    def span(self) -> int | None:
        """S (2c) in beams, ``None`` unless both edges are inside the array."""
        lead, trail = self.leading_edge, self.trailing_edge
        if lead is None or trail is None:
            return None
        return lead - trail + 1

    @property
    def entering(self) -> bool:
        """True when only the leading edge is visible (run touches beam 1 only)."""
        return self.first_beam <= 1 < self.beams and self.last_beam < self.beams

    @property
    def leaving(self) -> bool:
        """True when only the trailing edge is visible (run touches beam N only)."""
        return self.last_beam >= self.beams and self.first_beam > 1


def _raw_runs(states: Sequence[int | bool]) -> list[tuple[int, int]]:
    runs: list[tuple[int, int]] = []
    start: int | None = None
    for index, state in enumerate(states, start=1):
        if state and start is None:
            start = index
        elif not state and start is not None:
            runs.append((start, index - 1))
            start = None
    if start is not None:
        runs.append((start, len(states)))
    return runs


def find_runs(states: Sequence[int | bool], *, beta: int = 1) -> tuple[Run, ...]:
    """Objects in one scan, ordered from beam 1 upwards.

    Args:
        states: s(p_i, k) for i = 1..N (1 = blocked, 0 = made), paper's (1) with g = 1.
        beta: run-length filter (integer >= 1), see the module docstring.

    Raises:
        ScalingError: beta < 1, an empty scan or a state other than 0/1.
    """
    if beta < 1:
        raise ScalingError(f"beta must be >= 1, got {beta}")
    if not states:
        raise ScalingError("a scan needs at least one beam")
    if any(s not in (0, 1) for s in states):
        raise ScalingError("beam states must be 0 (made) or 1 (blocked)")
    kept = [r for r in _raw_runs(states) if r[1] - r[0] + 1 >= beta]
    merged: list[tuple[int, int]] = []
    for first, last in kept:
        if merged and first - merged[-1][1] - 1 < beta - 1:
            merged[-1] = (merged[-1][0], last)
        else:
            merged.append((first, last))
    n = len(states)
    return tuple(Run(first_beam=f, last_beam=la, beams=n) for f, la in merged)


@dataclass(frozen=True, kw_only=True)
class ScanEdges:
    """Table I/II row: E_L, E_T and S of a scan holding at most one object.

    ``None`` plays the tables' "-"; nothing blocked gives 0, 0, 0.
    """

    leading: int | None
    trailing: int | None
    span: int | None


def scan_edges(states: Sequence[int | bool], *, beta: int = 1) -> ScanEdges:
    """Edges of a single-object scan as tabulated in the paper.

    With several runs, E_L is the downstream-most leading edge and E_T the upstream-most
    trailing edge (what a last-beam-blocked / first-beam-blocked output reports) and the
    span is ``None``.

    Raises:
        ScalingError: as :func:`find_runs`.
    """
    runs = find_runs(states, beta=beta)
    if not runs:
        return ScanEdges(leading=0, trailing=0, span=0)
    if len(runs) == 1:
        run = runs[0]
        return ScanEdges(leading=run.leading_edge, trailing=run.trailing_edge, span=run.span)
    return ScanEdges(leading=runs[-1].leading_edge, trailing=runs[0].trailing_edge, span=None)


def hex_of_scan(states: Sequence[int | bool], *, msb_first_beam: int) -> str:
    """The tables' hex column: beams as bits, ``msb_first_beam`` (1 or N) is the MSB.

    Table I writes p8..p1 (MSB = beam N), Table II writes p1..p8 (MSB = beam 1).
    """
    ordered = list(states) if msb_first_beam == 1 else list(reversed(states))
    value = 0
    for state in ordered:
        value = (value << 1) | int(bool(state))
    width = (len(states) + 3) // 4
    return f"{value:0{width}X}"


@dataclass(frozen=True, kw_only=True)
class EdgePair:
    """The two analog edge signals of one line array, decoded to positions.

    Attributes:
        leading_m: leading-edge position (m) or ``None`` (nothing blocked, or the
            object reaches the downstream end of the array).
        trailing_m: trailing-edge position (m) or ``None`` (nothing blocked, or the
            object reaches the upstream end).
        occupied: at least one beam is blocked.
    """

    leading_m: float | None
    trailing_m: float | None
    occupied: bool


def decode_edge_pair(
    *,
    leading_beam: int | None,
    trailing_beam: int | None,
    beams: int,
    first_beam_m: float,
    pitch_m: float,
) -> EdgePair:
    """Turn the two beam numbers of an LBB/FBB output pair into edge positions.

    The leading output reports the last beam blocked (the downstream-most object's
    front) and the trailing output the first beam blocked (the upstream-most object's
    rear).  A leading edge at beam N or a trailing edge at beam 1 is not an edge
    (Table II): the object continues beyond the array.
    """
    occupied = leading_beam is not None or trailing_beam is not None
    lead_m = (
        None
        if leading_beam is None or leading_beam >= beams
        else beam_to_position_m(beam=leading_beam, first_beam_m=first_beam_m, pitch_m=pitch_m)
    )
    trail_m = (
        None
        if trailing_beam is None or trailing_beam <= 1
        else beam_to_position_m(beam=trailing_beam, first_beam_m=first_beam_m, pitch_m=pitch_m)
    )
    return EdgePair(leading_m=lead_m, trailing_m=trail_m, occupied=occupied)


@dataclass(kw_only=True)
class StuckBeamFilter:
    """Learns a beam stuck blocked (a dirty lens) and hides its false edges.

    A beam stuck blocked reads, with nothing else in view, as a one-beam object that
    never moves (leading = trailing = that beam); with an object over it, the
    first-beam-blocked output stays on it.  After ``stuck_after_s`` of the same one-beam
    reading the beam is taken as stuck: an edge reported exactly at it is unknown
    (``None``) from then on, until the array reads nothing blocked at all.

    Attributes:
        stuck_after_s: how long a motionless one-beam reading must last (s).
        first_beam_m, pitch_m: the array's geometry, to compare edge positions (m).
    """

    stuck_after_s: float
    first_beam_m: float
    pitch_m: float
    stuck_beam: int | None = None
    _candidate: int | None = None
    _since_s: float | None = None

    def apply(
        self,
        *,
        now_s: float,
        leading_beam: int | None,
        trailing_beam: int | None,
        pair: EdgePair | None,
    ) -> tuple[EdgePair | None, dict[str, object] | None]:
        """Filter one poll's pair; returns it and an event when the stuck state changes.

        ``leading_beam`` / ``trailing_beam`` are the decoded beams before the run-length
        filter beta (a one-beam extent is exactly what beta removes).
        """
        event: dict[str, object] | None = None
        if leading_beam is None and trailing_beam is None:
            if self.stuck_beam is not None:
                event = {"event": "stuck_beam_cleared", "at_s": now_s, "beam": self.stuck_beam}
            self.stuck_beam = None
            self._candidate = None
            self._since_s = None
            return pair, event
        if leading_beam is not None and leading_beam == trailing_beam:
            if self._candidate != leading_beam:
                self._candidate, self._since_s = leading_beam, now_s
            elif (
                self.stuck_beam is None
                and self._since_s is not None
                and now_s - self._since_s >= self.stuck_after_s
            ):
                self.stuck_beam = leading_beam
                event = {"event": "stuck_beam", "at_s": now_s, "beam": leading_beam}
        else:
            self._candidate, self._since_s = None, None
        if self.stuck_beam is None or pair is None:
            return pair, event
        stuck_m = beam_to_position_m(
            beam=self.stuck_beam, first_beam_m=self.first_beam_m, pitch_m=self.pitch_m
        )
        half = 0.5 * self.pitch_m

        def hide(position_m: float | None) -> float | None:
            return (
                None if position_m is not None and abs(position_m - stuck_m) < half else position_m
            )

        lead_m, trail_m = hide(pair.leading_m), hide(pair.trailing_m)
        occupied = pair.occupied and not (leading_beam == trailing_beam == self.stuck_beam)
        return EdgePair(leading_m=lead_m, trailing_m=trail_m, occupied=occupied), event
