"""RtLimits: validation (one-line errors naming the field), defaults, files (TOML/JSON round-trips)."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from aan._validate import ConfigError
from aan.rt.limits import RtLimits

EXAMPLE_TOML = """\
source = "risk file RF-12 rev C, table 4"
position_soft_lo = [-1.5, -0.2]
position_soft_hi = [1.5, 2.4]
position_hard_lo = [-1.7, -0.3]
position_hard_hi = [1.7, 2.6]
velocity_max = [3.0, 3.0]
torque_max = [20.0, 15.0]
torque_rate_max = [2000.0, 2000.0]
torque_trip = [40.0, 30.0]
torque_rate_trip = [inf, inf]
interaction_max = [30.0, 30.0]
stale_periods = 3
heartbeat_timeout = 0.02
overrun_budget = 10
overrun_window = 1000
stop_reaction = "damping"
damping = [2.0, 1.5]
"""


def base(**kw) -> dict:
    d = dict(position_soft_lo=(-1.0, -1.0), position_soft_hi=(1.0, 1.0), position_hard_lo=(-2.0, -2.0),
             position_hard_hi=(2.0, 2.0), velocity_max=(3.0, 3.0), torque_max=(10.0, 8.0),
             torque_rate_max=(1000.0, 1000.0), interaction_max=(50.0, 50.0))
    d.update(kw)
    return d


def test_defaults_of_a_minimal_limits():
    lim = RtLimits(**base())
    assert lim.n_dof == 2
    assert lim.torque_trip == (math.inf, math.inf) and lim.torque_rate_trip == (math.inf, math.inf)
    assert lim.damping == (0.0, 0.0)
    assert lim.stop_reaction == "zero" and lim.stale_periods == 3 and lim.heartbeat_timeout == 0.02
    assert (lim.overrun_budget, lim.overrun_window) == (10, 1000)
    assert all(isinstance(v, float) for v in lim.torque_max)


def test_for_robot_placeholders_are_declared_as_such():
    lim = RtLimits.for_robot(2)
    assert lim.n_dof == 2
    assert lim.position_soft_lo == (-math.pi, -math.pi) and lim.position_hard_hi == (3.5, 3.5)
    assert "placeholder" in lim.source and "risk file" in lim.source
    three = RtLimits.for_robot(3, torque_max=7.0, torque_trip=None, damping=(1.0, 2.0, 3.0))
    assert three.torque_max == (7.0, 7.0, 7.0) and three.torque_trip == (math.inf,) * 3
    assert three.damping == (1.0, 2.0, 3.0)
    with pytest.raises(ConfigError, match="unknown RtLimits field.*torque_limit"):
        RtLimits.for_robot(2, torque_limit=5.0)
    with pytest.raises(ConfigError, match="n_dof"):
        RtLimits.for_robot(0)


@pytest.mark.parametrize("kw, match", [
    (dict(position_soft_lo=(-2.0, -1.0)), r"position_soft_lo\[0\] = -2.0 must lie strictly above position_hard_lo"),
    (dict(position_soft_hi=(1.0, 2.5)), r"position_soft_hi\[1\] = 2.5 must lie strictly below position_hard_hi"),
    (dict(position_soft_lo=(1.0, -1.0)), r"position_soft_hi\[0\] = 1.0 must be > position_soft_lo\[0\]"),
    (dict(velocity_max=(3.0,)), "velocity_max has 1 entries but torque_max has 2"),
    (dict(damping=(1.0, 1.0, 1.0)), "damping has 3 entries"),
    (dict(torque_max=(10.0, math.inf)), r"torque_max\[1\] must be finite"),
    (dict(torque_max=(10.0, math.nan)), r"torque_max\[1\] must be finite"),
    (dict(torque_rate_max=(0.0, 1.0)), r"torque_rate_max\[0\] must be > 0"),
    (dict(velocity_max=(-3.0, 3.0)), r"velocity_max\[0\] must be > 0"),
    (dict(interaction_max=(50.0, math.inf)), r"interaction_max\[1\] must be finite"),
    (dict(torque_trip=(0.0, math.inf)), r"torque_trip\[0\] must be > 0"),
    (dict(torque_rate_trip=(math.nan, 1.0)), r"torque_rate_trip\[0\] must be finite"),
    (dict(torque_max=5.0), "torque_max must be a list of numbers"),
    (dict(torque_max="10, 8"), "torque_max must be a list of numbers"),
    (dict(torque_max=()), "torque_max must have one entry per joint"),
    (dict(velocity_max=(3.0, "fast")), r"velocity_max\[1\] must be a number"),
    (dict(velocity_max=(3.0, True)), r"velocity_max\[1\] must be a number"),
    (dict(damping=(-1.0, 0.0)), r"damping\[0\] must be >= 0"),
    (dict(stop_reaction="hold"), "stop_reaction must be one of"),
    (dict(stop_reaction="damping"), "damping must have an entry > 0 when stop_reaction is 'damping'"),
    (dict(stale_periods=0), "stale_periods must be >= 1"),
    (dict(stale_periods=2.5), "stale_periods must be an integer"),
    (dict(stale_periods=True), "stale_periods must be an integer"),
    (dict(heartbeat_timeout=0.0), "heartbeat_timeout must be a finite number > 0"),
    (dict(heartbeat_timeout=math.inf), "heartbeat_timeout must be a finite number > 0"),
    (dict(overrun_window=0), "overrun_window must be >= 1"),
    (dict(overrun_budget=-1), "overrun_budget must be >= 0"),
    (dict(overrun_budget=5, overrun_window=5), r"overrun_budget \(5\) must be < overrun_window \(5\)"),
    (dict(source=3), "source must be a string"),
])
def test_validation_errors_name_the_field(kw, match):
    with pytest.raises(ConfigError, match=match) as info:
        RtLimits(**base(**kw))
    assert "\n" not in str(info.value)


def test_soft_equal_to_hard_is_refused():
    with pytest.raises(ConfigError, match="strictly"):
        RtLimits(**base(position_soft_hi=(2.0, 1.0)))


def test_frozen_and_replace_revalidates():
    lim = RtLimits(**base())
    with pytest.raises(dataclasses.FrozenInstanceError):
        lim.torque_max = (1.0, 1.0)
    with pytest.raises(ConfigError, match="torque_max"):
        dataclasses.replace(lim, torque_max=(1.0, -1.0))


def test_as_dict_is_json_safe_with_inf_as_none():
    lim = RtLimits(**base(torque_trip=(20.0, math.inf)))
    d = lim.as_dict()
    assert d["torque_trip"] == [20.0, None] and d["torque_rate_trip"] == [None, None]
    assert d["torque_max"] == [10.0, 8.0] and d["stale_periods"] == 3
    json.dumps(d, allow_nan=False)  # raises on inf/nan


def test_toml_example_file(tmp_path):
    p = tmp_path / "limits.toml"
    p.write_text(EXAMPLE_TOML)
    lim = RtLimits.from_file(p)
    assert lim == RtLimits(position_soft_lo=(-1.5, -0.2), position_soft_hi=(1.5, 2.4), position_hard_lo=(-1.7, -0.3),
                           position_hard_hi=(1.7, 2.6), velocity_max=(3.0, 3.0), torque_max=(20.0, 15.0),
                           torque_rate_max=(2000.0, 2000.0), torque_trip=(40.0, 30.0),
                           torque_rate_trip=(math.inf, math.inf), interaction_max=(30.0, 30.0), stale_periods=3,
                           heartbeat_timeout=0.02, overrun_budget=10, overrun_window=1000, stop_reaction="damping",
                           damping=(2.0, 1.5), source="risk file RF-12 rev C, table 4")


def test_toml_and_json_round_trips(tmp_path):
    lim = RtLimits.for_robot(3, torque_trip=(40.0, math.inf, 12.5), damping=(0.1, 0.2, 0.3), stop_reaction="damping",
                             stale_periods=5, overrun_budget=3, overrun_window=50, heartbeat_timeout=0.05,
                             source='risk file "X" rev 2')
    pt = tmp_path / "l.toml"
    pt.write_text(lim.to_toml())
    assert RtLimits.from_file(pt) == lim
    pj = tmp_path / "l.JSON"
    pj.write_text(json.dumps(lim.as_dict()))
    back = RtLimits.from_file(pj)
    assert back == lim and back.torque_trip[1] == math.inf


def test_json_integers_are_accepted(tmp_path):
    d = base()
    d = {k: list(v) for k, v in d.items()}
    d["torque_max"] = [10, 8]
    p = tmp_path / "l.json"
    p.write_text(json.dumps(d))
    assert RtLimits.from_file(p).torque_max == (10.0, 8.0)


@pytest.mark.parametrize("name, text, match", [
    ("l.toml", EXAMPLE_TOML + "torque_limit = [1.0, 1.0]\n", "unknown key.*torque_limit"),
    ("l.toml", EXAMPLE_TOML.replace("velocity_max = [3.0, 3.0]\n", ""), "missing key.*velocity_max"),
    ("l.toml", EXAMPLE_TOML.replace("velocity_max = [3.0, 3.0]", "velocity_max = [3.0, 3.0, 3.0]"),
     "velocity_max has 3 entries but torque_max has 2"),
    ("l.toml", "torque_max = [1.0,\n", "is not valid TOML"),
    ("l.json", "{\"torque_max\": [1.0,", "is not valid JSON"),
    ("l.json", "[1, 2]", "must be a table/object"),
    ("l.yaml", "torque_max: [1]", "must end in .toml or .json"),
])
def test_file_errors(tmp_path, name, text, match):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        RtLimits.from_file(p)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="limits file not found"):
        RtLimits.from_file(tmp_path / "nope.toml")
