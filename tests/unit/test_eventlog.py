"""One record shape for the companion's stderr log and the simhost's ``events.jsonl``
(:mod:`protocol.eventlog`): fields, non-finite floats and numpy values, level threshold, a
closed stream."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.logs import JsonLogger
from protocol.eventlog import JsonLines, clean
from simhost.events import EventLog

pytestmark = pytest.mark.unit


def test_clean_makes_strict_json_of_awkward_values() -> None:
    v = clean(
        {
            1: math.nan,
            "inf": (math.inf, -math.inf),
            "arr": np.arange(3, dtype=np.int64),
            "f32": np.float32(0.5),
            "i64": np.int64(7),
            "set": {4},
            "obj": object,
        }
    )
    assert v["1"] == "nan" and v["inf"] == ["inf", "-inf"]
    assert v["arr"] == [0, 1, 2] and all(type(x) is int for x in v["arr"])
    assert v["f32"] == 0.5 and type(v["f32"]) is float
    assert v["i64"] == 7 and type(v["i64"]) is int
    assert v["set"] == [4] and v["obj"] == repr(object)
    json.dumps(v, allow_nan=False)  # strict JSON


def test_companion_and_simhost_records_share_one_shape(tmp_path: Path) -> None:
    stream = io.StringIO()
    JsonLogger("info", stream, uav=3, run="r").info("target_sent", round=2, xy=np.zeros(2))
    events = EventLog(tmp_path / "events.jsonl", run="r")
    events.log("round_end", round=2, max_error_m=math.inf)
    events("probe_rejected", {"uav": 3, "reason": "wrong_round"})
    events.close()
    companion = json.loads(stream.getvalue())
    lines = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    head = ["t", "t_s", "level", "event"]
    assert list(companion)[:4] == head and all(list(e)[:4] == head for e in lines)
    assert companion["uav"] == 3 and companion["run"] == "r" and companion["xy"] == [0.0, 0.0]
    assert lines[0]["run"] == "r" and lines[0]["max_error_m"] == "inf"
    assert lines[1]["reason"] == "wrong_round"
    assert events.events == lines  # kept in memory as written
    assert events.count("probe_rejected") == 1
    assert 0 <= lines[0]["t_s"] <= lines[1]["t_s"] and lines[0]["t"] > 1e9


def test_level_threshold_event_fields_win_and_a_closed_stream_is_harmless() -> None:
    stream = io.StringIO()
    out = JsonLines(stream, level="warning", source={"uav": 1})
    assert out.write("noise", "info") is None
    rec = out.write("bad", "error", uav=2)
    assert rec is not None and rec["uav"] == 2 and rec["level"] == "error"
    assert len(stream.getvalue().splitlines()) == 1
    stream.close()
    out.write("after_close", "error")  # no exception
    with pytest.raises(ValueError, match="log level"):
        JsonLogger("loud")
