"""The object queue: LAV registrations, the LAH1 outermost front, confirmed steps."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from controller.tracking import ObjectQueue

T = 0.04
PITCH = 0.005


def queue() -> ObjectQueue:
    return ObjectQueue(pitch_m=PITCH, window=8, jump_m=0.03, match_m=0.08, target_m=0.5)


def lah(q: ObjectQueue, *, lead: float | None, belt: float, at: float, occupied: bool = True):
    return q.update_lah(leading_m=lead, occupied=occupied, belt_m=belt, at_s=at)


def test_a_new_object_needs_two_consistent_polls() -> None:
    q = queue()
    assert lah(q, lead=0.10, belt=0.0, at=0.0) == []  # a candidate only
    assert q.objects == []
    events = lah(q, lead=0.112, belt=0.012, at=T)  # moved with the belt: confirmed
    assert [e["event"] for e in events] == ["object_seen"]
    assert len(q.objects) == 1
    assert q.lbb_object is q.objects[0]


def test_a_filter_transient_on_a_switch_is_not_an_object() -> None:
    q = queue()
    belt = 0.0
    lah(q, lead=0.30, belt=belt, at=0.0)
    lah(q, lead=0.30 + 0.012, belt=belt + 0.012, at=T)
    first = q.lbb_object
    assert first is not None
    first.triggered = True
    # the front object leaves: the analog value passes 0.45 .. on its way to 0.15
    lah(q, lead=0.21, belt=0.024, at=2 * T)  # transient: candidate only
    assert q.lbb_object is first
    lah(q, lead=0.15, belt=0.036, at=3 * T)  # inconsistent with the candidate: new candidate
    assert q.lbb_object is first
    events = lah(q, lead=0.162, belt=0.048, at=4 * T)  # confirmed
    assert [e["event"] for e in events] == ["object_left", "object_seen"]
    assert q.lbb_object is not first
    assert q.target() is q.lbb_object


def test_a_held_object_is_not_a_switch() -> None:
    # The singulated object is pressed against the drum: its front stays, the belt runs.
    q = queue()
    lah(q, lead=0.50, belt=0.0, at=0.0)
    lah(q, lead=0.50, belt=0.02, at=T)
    held = q.lbb_object
    assert held is not None
    for k in range(2, 10):
        assert lah(q, lead=0.55, belt=0.02 * k, at=k * T) == []
    assert q.lbb_object is held


def test_lav_registers_the_next_object_behind_the_outermost_one() -> None:
    q = queue()
    lah(q, lead=0.40, belt=0.0, at=0.0)
    lah(q, lead=0.412, belt=0.012, at=T)
    first = q.lbb_object
    assert first is not None
    seen = q.lav_onset(front_m=0.10, belt_m=0.012, at_s=T)
    assert seen is not None
    assert seen["by"] == "lav"
    assert len(q.objects) == 2
    first.triggered = True
    nxt = q.target()
    assert nxt is not None
    assert nxt is not first
    assert nxt.source == "lav"
    # its front rides the belt: 0.10 m + belt travel
    assert nxt.offset_m + 0.112 == 0.10 + 0.1
    # when the first leaves, the LAH edge is matched to it (no new object)
    lah(q, lead=0.195, belt=0.1, at=5 * T)
    events = lah(q, lead=0.207, belt=0.112, at=6 * T)
    assert [e["event"] for e in events] == ["object_left", "next_object"]
    assert q.lbb_object is nxt
    assert nxt.source == "lah"


def test_an_object_already_known_is_not_registered_twice_by_the_lav() -> None:
    q = queue()
    lah(q, lead=0.05, belt=0.0, at=0.0)
    lah(q, lead=0.062, belt=0.012, at=T)
    assert q.lav_onset(front_m=0.1, belt_m=0.05, at_s=0.2) is None  # the LAH one
    assert len(q.objects) == 1


def test_empty_array_clears_after_two_polls() -> None:
    q = queue()
    lah(q, lead=0.2, belt=0.0, at=0.0)
    lah(q, lead=0.212, belt=0.012, at=T)
    assert lah(q, lead=None, belt=0.024, at=2 * T, occupied=False) == []
    assert len(q.objects) == 1
    events = lah(q, lead=None, belt=0.036, at=3 * T, occupied=False)
    assert [e["event"] for e in events] == ["array_empty"]
    assert q.objects == []


@given(
    st.lists(st.floats(0.15, 0.6), min_size=1, max_size=5, unique=True),
    st.floats(0.1, 1.0),
)
def test_every_object_is_targeted_once_in_order(spacings: list[float], speed: float) -> None:
    # Objects pass the LAV one after another; each is targeted in arrival order, and
    # marking one triggered moves the target to the next.
    q = queue()
    belt = 0.0
    for spacing in spacings:
        belt += spacing
        q.lav_onset(front_m=0.1, belt_m=belt, at_s=belt / speed)
    order = []
    for _ in spacings:
        target = q.target()
        assert target is not None
        order.append(target.ident)
        target.triggered = True
    assert order == sorted(order)
    assert q.target() is None
