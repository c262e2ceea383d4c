"""When the companion asks for LOCAL_POSITION_NED again (:class:`companion.autopilot.StreamWatch`):
synthetic arrival times of a 10 Hz stream that a ground station stops or slows."""

from __future__ import annotations

import pytest

from companion.autopilot import StreamWatch

pytestmark = pytest.mark.unit


def run(w: StreamWatch, t0: float, t1: float, period_s: float, check_s: float = 0.05) -> list:
    """Messages every ``period_s`` (None: none) from t0 to t1, ``due`` asked every ``check_s``;
    the times and reasons of the re-requests made (each one resets the stream to 10 Hz)."""
    out = []
    t, next_msg = t0, t0
    while t < t1:
        if period_s and t >= next_msg - 1e-9:
            w.on_message(t)
            next_msg = round(t + period_s, 6)
        why = w.due(t)
        if why is not None:
            w.on_request(t)
            out.append((round(t, 2), why))
        t = round(t + check_s, 6)
    return out


def test_a_healthy_stream_is_left_alone() -> None:
    w = StreamWatch()
    assert w.due(0.0) is None  # the first call starts the clock (the link asked on connect)
    assert run(w, 0.0, 5.0, 0.1) == []
    assert w.rate_hz(5.0) == pytest.approx(10.0, abs=1.0)


def test_a_stopped_stream_is_asked_for_within_half_a_second() -> None:
    w = StreamWatch()
    w.due(0.0)
    run(w, 0.0, 2.0, 0.1)
    got = run(w, 2.0, 2.6, 0.0)  # the ground station stopped it at 2.0 s
    assert got and got[0][0] <= 2.4  # either rule may notice first: no message, or too few
    assert "no LOCAL_POSITION_NED" in got[0][1] or "asked for 10 Hz" in got[0][1]
    assert len(run(w, 2.6, 3.6, 0.0)) <= 2  # still stopped: asked again at most every 0.5 s


def test_a_slowed_stream_is_asked_for_within_a_second() -> None:
    w = StreamWatch()
    w.due(0.0)
    run(w, 0.0, 3.0, 0.1)
    got = run(w, 3.0, 4.5, 0.25)  # slowed to 4 Hz at 3.0 s: no gap over 0.3 s, but 40 %
    assert got and got[0][0] <= 4.0 and "asked for 10 Hz" in got[0][1]
    assert w.requests == len(got)
