"""The coordinator's event sink and liveness judgement: pure, no event loop."""

from __future__ import annotations

import io
import json
from typing import Any

import pytest
import structlog

from firmware_proto import messages as m
from firmware_proto.enums import Fault, TileMode
from firmware_proto.errors import ERROR_KINDS
from tilenet.coordinator import EVENTS, Event, EventKind, EventSink, Liveness, RunRecorder


def _report(up: tuple[bool, bool, bool, bool]) -> m.NeighbourReport:
    return m.NeighbourReport(yaw=0, link_up=up, neighbour=(0xFFFF,) * 4, neighbour_port=(255,) * 4)


def _collect(sink: EventSink) -> list[Event]:
    seen: list[Event] = []
    sink.subscribe(seen.append)
    return seen


def test_every_kind_is_declared_once_with_documented_fields() -> None:
    assert set(EVENTS) == set(EventKind)
    for kind, spec in EVENTS.items():
        assert spec.fields, kind
        assert all(isinstance(doc, str) and doc for doc in spec.fields.values()), kind
        assert "event" not in spec.fields  # structlog's own key
        assert "t" not in spec.fields
        assert "kind" not in spec.fields


def test_emit_rejects_missing_and_unexpected_fields() -> None:
    sink = EventSink(log=False)
    seen = _collect(sink)
    with pytest.raises(TypeError, match=r"missing fields \['reason'\], unexpected \[\]"):
        sink.emit(EventKind.TILE_DEAD, 1.0, tile=[0, 1])
    with pytest.raises(TypeError, match=r"unexpected \['colour'\]"):
        sink.emit(EventKind.TILE_ALIVE, 1.0, tile=[0, 1], colour="red")
    assert seen == []  # nothing half-emitted
    sink.emit(EventKind.TILE_ALIVE, 2, tile=[0, 1])
    assert seen == [Event(EventKind.TILE_ALIVE, 2.0, {"tile": [0, 1]})]
    assert isinstance(seen[0].t, float)


def test_subscribers_in_order_unsubscribe_and_bound_context() -> None:
    sink = EventSink(log=False)
    order: list[str] = []
    sink.subscribe(lambda e: order.append("a"))
    stop_b = sink.subscribe(lambda e: order.append("b"))
    sink.emit(EventKind.TILE_ALIVE, 0.0, tile=[0, 0])
    stop_b()
    stop_b()  # twice is harmless
    sink.emit(EventKind.TILE_ALIVE, 0.0, tile=[0, 0])
    assert order == ["a", "b", "a"]
    seen = _collect(sink)
    cube = sink.bind(object="cube")
    cube.emit(EventKind.TILE_ALIVE, 3.0, tile=[1, 1])
    sink.emit(EventKind.TILE_ALIVE, 4.0, tile=[1, 0])
    assert [e.context for e in seen] == [{"object": "cube"}, {}]
    assert seen[0].record() == ("event", {"event": "tile_alive", "object": "cube", "tile": [1, 1]})
    late = _collect(cube)  # a subscriber added through the bound sink sees every event
    sink.emit(EventKind.TILE_ALIVE, 5.0, tile=[0, 1])
    assert len(late) == 1


def test_recorder_gets_streams_under_their_kind_and_the_rest_as_events() -> None:
    buf = io.StringIO()
    sink = EventSink(log=False)
    sink.record_to(RunRecorder(buf))
    sink.emit(EventKind.TRACK, 1.5, x=1.0, y=2.0, z=25.0, valid=True)
    sink.emit(EventKind.LINK_DEAD, 2.0, tiles=[[0, 0], [0, 1]], reported_by=[[0, 0]])
    lines = [json.loads(line) for line in buf.getvalue().splitlines()]
    assert lines[0]["kind"] == "header"
    assert lines[1] == {"kind": "track", "t": 1.5, "x": 1.0, "y": 2.0, "z": 25.0, "valid": True}
    assert lines[2] == {
        "kind": "event",
        "t": 2.0,
        "event": "link_dead",
        "tiles": [[0, 0], [0, 1]],
        "reported_by": [[0, 0]],
    }


def test_structlog_gets_the_logged_kinds_only() -> None:
    sink = EventSink()
    with structlog.testing.capture_logs() as logs:
        sink.emit(EventKind.TILE_DEAD, 1.0, tile=[0, 1], reason="3 requests unanswered")
        sink.emit(EventKind.STATE, 1.0, **dict.fromkeys(EVENTS[EventKind.STATE].fields, None))
    assert logs == [
        {
            "event": "tile_dead",
            "log_level": "error",
            "t": 1.0,
            "tile": [0, 1],
            "reason": "3 requests unanswered",
        }
    ]


# --------------------------------------------------------------------------- liveness


def _liveness(dead_after: int = 2) -> tuple[Liveness, list[Event]]:
    sink = EventSink(log=False)
    return Liveness((2, 2), dead_after=dead_after, events=sink), _collect(sink)


def _kinds(events: list[Event]) -> list[str]:
    return [e.kind.value for e in events]


def test_misses_in_a_row_kill_a_tile_and_an_answer_revives_it() -> None:
    live, seen = _liveness(dead_after=2)
    live.missed((0, 1), 1.0)
    assert live.answered((0, 1), 1.5) is False  # the count restarts
    live.missed((0, 1), 2.0)
    assert (0, 1) not in live.dead
    live.missed((0, 1), 3.0)
    assert live.dead == {(0, 1)}
    assert live.take_changed() is True
    assert live.take_changed() is False
    assert live.live_tiles == [(0, 0), (1, 0), (1, 1)]
    assert live.answered((0, 1), 4.0) is True
    assert live.dead == set()
    assert live.take_changed() is True
    assert _kinds(seen) == ["no_reply", "no_reply", "no_reply", "tile_dead", "tile_alive"]
    assert seen[3].fields == {"tile": [0, 1], "reason": "2 requests unanswered"}


def test_absent_tiles_stay_dead_and_latched_ones_die() -> None:
    live, seen = _liveness()
    live.absent([(1, 1)], 0.0)
    assert live.answered((1, 1), 1.0) is False
    assert live.dead == {(1, 1)}
    assert live.addressable == [(0, 0), (0, 1), (1, 0)]
    latched = m.StateReport(
        delta=0.0,
        phi=0.0,
        r=90.0,
        joint_target=(0.0, 0.0, 0.0),
        joint_measured=(0.0, 0.0, 0.0),
        moving=False,
        mode=TileMode.SAFE_HOLD,
        faults=int(Fault.WATCHDOG_LATCHED),
        decode_errors=(0,) * len(ERROR_KINDS),
        route_drops=0,
        executed=0,
    )
    assert live.reported((0, 0), latched, 2.0) is False
    assert live.dead == {(0, 0), (1, 1)}
    assert seen[-1].fields["reason"].startswith("latched fault 0x")
    assert "SAFE_HOLD" in seen[-1].fields["reason"]


def test_links_die_on_one_report_and_revive_on_both() -> None:
    live, seen = _liveness()
    link = ((0, 0), (0, 1))
    both_up: dict[tuple[int, int], Any] = {
        (0, 0): _report((False, True, True, False)),
        (0, 1): _report((False, False, True, True)),
    }
    assert live.judge_links(both_up, 1.0)[link] is True
    assert live.dead_links == set()
    east_down = {**both_up, (0, 0): _report((False, False, True, False))}
    assert live.judge_links(east_down, 2.0)[link] is False
    assert live.dead_links == {link}
    assert seen[-1].fields == {"tiles": [[0, 0], [0, 1]], "reported_by": [[0, 0], [0, 1]]}
    # One end alone saying "up" is not enough to bring it back.
    assert live.judge_links({(0, 1): both_up[(0, 1)]}, 3.0)[link] is True
    assert live.dead_links == {link}
    live.judge_links(both_up, 4.0)
    assert live.dead_links == set()
    assert _kinds(seen) == ["link_dead", "link_alive"]
