"""A robot description's per-task gain overrides ([walk.gains], [ladder.gains]): merged over the
behaviour's defaults task by task, and a name the defaults do not have refused, naming it and the
known ones (nothing reads an unknown name, so a typo would leave the default on silently)."""

from __future__ import annotations

import pytest

import wbc
from sims.behaviours.common import merged_gains
from sims.behaviours.stepping import WALK_GAINS
from sims.behaviours.walk import Walk
from wbc.robots import BUILTIN_DIR

DEFAULTS = {"com": {"kp": 100.0, "weight": 100.0}, "foot_shear": {"weight": 1e-3}}


def test_overrides_change_only_the_named_gains():
    merged = merged_gains(DEFAULTS, {"com": {"weight": 1000.0}})
    assert merged == {"com": {"kp": 100.0, "weight": 1000.0}, "foot_shear": {"weight": 1e-3}}
    assert DEFAULTS["com"]["weight"] == 100.0  # the defaults are not changed
    assert merged_gains(DEFAULTS, None) == DEFAULTS


@pytest.mark.parametrize("overrides, names", [
    ({"comm": {"weight": 1.0}}, ["'comm'", "did you mean 'com'", "['com', 'foot_shear']"]),
    ({"xyz": {"weight": 1.0}}, ["'xyz'", "['com', 'foot_shear']"]),
    ({"com": {"wieght": 1.0}}, ["com", "'wieght'", "did you mean 'weight'", "['kp', 'weight']"]),
    ({"foot_shear": {"kp": 1.0}}, ["foot_shear", "'kp'", "['weight']"]),  # a force task has no stiffness
    ({"com": 1000.0}, ["com must be a table", "1000.0"]),
])
def test_an_unknown_task_or_gain_is_refused_by_name(overrides, names):
    with pytest.raises(wbc.WbcError) as exc:
        merged_gains(DEFAULTS, overrides, where="robot.toml [walk.gains]")
    msg = str(exc.value)
    assert msg.startswith("robot.toml [walk.gains]")
    for name in names:
        assert name in msg, msg


def test_a_misspelt_task_in_a_description_file_stops_the_walk(tmp_path):
    """g1.toml's own [walk.gains] with its task misspelt, in a copy of the file: the walk is
    refused when it is built (before any simulation), naming the task and WALK_GAINS' names."""
    text = (BUILTIN_DIR / "g1.toml").read_text()
    assert "com = { weight = 1000.0 }" in text
    path = tmp_path / "my_g1.toml"
    path.write_text(text.replace("com = { weight = 1000.0 }", "comm = { weight = 1000.0 }"))
    robot = wbc.load_robot(str(path))
    with pytest.raises(wbc.WbcError, match="'comm'") as exc:
        Walk(robot, steps=2)
    assert str(sorted(WALK_GAINS)) in str(exc.value)
    good = tmp_path / "g1_copy.toml"
    good.write_text(text)
    assert Walk(wbc.load_robot(str(good)), steps=2).gait.gains["com"]["weight"] == 1000.0
