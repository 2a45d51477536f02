"""Event times of a mission checked when it is loaded (the hardening issue, item 3): a time
that is not finite, before the mission's start or after its end (a sloshing's rounded stop
included) is a ConfigError naming the event and the field."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from auvtrack.errors import ConfigError
from auvtrack.guidance import load_mission

# Starts at 10 s (not 0), ends at 10 + 5 + 60 + 20 + 60 = 155 s.
WAYPOINTS = """name = "t"
[[waypoints]]
x = 0.0
y = 0.0
z = 10.0
time = 10.0
hold = 5.0
[[waypoints]]
x = 10.0
y = 0.0
z = 10.0
duration = 60.0
hold = 20.0
[[waypoints]]
x = 10.0
y = 10.0
z = 10.0
duration = 60.0
"""
SAMPLE = 'kind = "sample"\nmass = 20.0\nposition = [1.0, 0.0, 0.5]\n'
SLOSH = 'kind = "slosh"\nmass = 5.0\namplitude = 0.1\n'


def _write(tmp_path: Path, event: str) -> Path:
    path = tmp_path / "mission.toml"
    path.write_text(WAYPOINTS + "[[events]]\n" + event)
    return path


def _load(tmp_path: Path, event: str) -> None:
    load_mission(_write(tmp_path, event))


def _key(key: str) -> str:
    return re.escape(f"key '{key}'")


def test_events_at_both_ends_of_the_mission_belong_to_it(tmp_path: Path) -> None:
    m = load_mission(_write(tmp_path, SAMPLE + "time = 10.0\n"))
    assert (m.t_start, m.t_end) == (10.0, 155.0)
    load_mission(_write(tmp_path, SAMPLE + "time = 155.0\n"))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["time", "delay"])
def test_a_time_that_is_not_finite_names_the_event_and_field(
    tmp_path: Path, field: str, value: float
) -> None:
    when = f"time = {value}\n" if field == "time" else f"waypoint = 1\ndelay = {value}\n"
    with pytest.raises(ConfigError, match=_key(f"events[0].{field}")) as exc:
        _load(tmp_path, SAMPLE + when)
    assert exc.value.key == f"events[0].{field}"
    assert re.search(r"finite|greater than or equal to 0", str(exc.value))


@pytest.mark.parametrize("field", ["duration", "until_delay"])
def test_a_sloshing_end_that_is_not_finite(tmp_path: Path, field: str) -> None:
    end = "duration = inf\n" if field == "duration" else "until_waypoint = 1\nuntil_delay = nan\n"
    with pytest.raises(ConfigError, match=_key(f"events[0].{field}") + ".*finite"):
        _load(tmp_path, SLOSH + "frequency_hz = 0.5\ntime = 20.0\n" + end)


def test_an_event_before_the_start_of_the_mission(tmp_path: Path) -> None:
    outside = r".*t = 5 s lies outside the mission \[10, 155\] s"
    with pytest.raises(ConfigError, match=_key("events[0].time") + outside):
        _load(tmp_path, SAMPLE + "time = 5.0\n")


def test_an_event_after_the_end_of_the_mission(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=_key("events[0].time") + ".*outside the mission"):
        _load(tmp_path, SAMPLE + "time = 155.5\n")
    with pytest.raises(ConfigError, match=_key("events[0].delay") + ".*t = 165 s lies outside"):
        _load(tmp_path, SAMPLE + "waypoint = 2\ndelay = 10.0\n")


def test_a_sloshing_whose_rounded_stop_falls_after_the_end(tmp_path: Path) -> None:
    """From 145 s for 9 s: the stop, 154 s, lies in the mission; the plant rounds it to one
    whole period, 155 s at 0.1 Hz (the end: fine) but 156.1 s at 0.09 Hz (after it)."""
    _load(tmp_path, SLOSH + "time = 145.0\nduration = 9.0\nfrequency_hz = 0.1\n")
    with pytest.raises(ConfigError, match=_key("events[0].duration")) as exc:
        _load(tmp_path, SLOSH + "time = 145.0\nduration = 9.0\nfrequency_hz = 0.09\n")
    msg = str(exc.value)
    assert "sloshing stops at 156.111 s (stop 154 s rounded to a whole number of periods" in msg
    assert "after the end of the mission (155 s)" in msg
    with pytest.raises(ConfigError, match=_key("events[0].until_waypoint") + ".*156.111 s"):
        _load(tmp_path, SLOSH + "time = 145.0\nuntil_waypoint = 2\nfrequency_hz = 0.09\n")
