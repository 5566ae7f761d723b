"""The position of a surface measured by markers on it (Example 2: the spring platform
and the two rods under its ends, seen by LAH2).

Pure logic.  The LAH's two analog outputs show the downstream-most marker's leading
edge and the upstream-most marker's trailing edge.  Each visible edge is tied to the
surface by an offset fixed when it first appears (against the position the other edge
gives); the position is the mean over the tied edges, "the mean of the two rods, or one
when the other is out of range" (paper, Sec. III-B).  An edge that steps by more than
``jump_m`` between polls switched to another marker and is tied anew.  When no edge
stays tied across a poll the position restarts from zero: :attr:`epoch` counts these
restarts so that a user of the position can re-reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(kw_only=True)
class SurfaceTracker:
    """Surface position (m, relative) from marker edges (m).

    Attributes:
        jump_m: an edge step larger than this between two polls is another marker (m).
        position_m: the latest position, ``None`` before any edge was seen.
        epoch: incremented whenever continuity is lost (position restarted).
    """

    jump_m: float
    position_m: float | None = None
    epoch: int = 0
    _ties: dict[str, float] = field(default_factory=dict, repr=False)
    _last: dict[str, float] = field(default_factory=dict, repr=False)

    def update(self, *, leading_m: float | None, trailing_m: float | None) -> float | None:
        """One poll's marker edges; returns the surface position (m) or ``None``."""
        edges = {"leading": leading_m, "trailing": trailing_m}
        for name, edge in edges.items():
            last = self._last.get(name)
            if edge is None or (last is not None and abs(edge - last) > self.jump_m):
                self._ties.pop(name, None)
                self._last.pop(name, None)
        tied = [
            edge - self._ties[name]
            for name, edge in edges.items()
            if edge is not None and name in self._ties
        ]
        if tied:
            position = sum(tied) / len(tied)
        elif any(edge is not None for edge in edges.values()):
            position = 0.0
            self.epoch += 1
        else:
            self.position_m = None
            return None
        for name, edge in edges.items():
            if edge is not None:
                if name not in self._ties:
                    self._ties[name] = edge - position
                self._last[name] = edge
        self.position_m = position
        return position
