"""The ladder's design is data: each robot's ``[ladder]`` table in its description
(wbc/robots/*.toml), checked before any inverse kinematics or simulation."""

from __future__ import annotations

import dataclasses

import pytest

import wbc
from sims.behaviours import Ladder
from sims.behaviours.ladder import LADDER_KEYS, ladder_table
from sims.cli import main


def _talos_with_ladder(change):
    """Talos whose description's [ladder] table is ``change(table)`` (a copy)."""
    robot = wbc.load_robot("talos")
    table = dict(robot.description.params("ladder"))
    change(table)
    robot.description = dataclasses.replace(robot.description, behaviours={**robot.description.behaviours,
                                                                            "ladder": table})
    return robot


def test_a_robot_without_a_ladder_table_is_refused_naming_the_table(capsys):
    with pytest.raises(wbc.WbcError, match=r"no ladder design for robot 'romeo'.*romeo\.toml\) has no \[ladder\] table"):
        Ladder(wbc.load_robot("romeo"), rungs=1)
    assert main(["ladder", "--robot", "romeo", "--rungs", "1", "--quiet"]) == 2
    assert "error: no ladder design for robot 'romeo'" in capsys.readouterr().err


def test_talos_description_has_every_ladder_key_and_its_trunk_frames():
    robot = wbc.load_robot("talos")
    p = ladder_table(robot)
    assert set(LADDER_KEYS) <= set(p)
    # the trunk frames come from the description's [frames] (the frames of the other behaviours)
    assert (p["pelvis_frame"], p["torso_frame"]) == (robot.description.pelvis, robot.description.torso)
    for side in ("left", "right"):  # the templated names exist in the model
        for key in ("knee_frame", "elbow_frame"):
            robot.frame_id(p[key].replace("{side}", side))
        robot.frame_id(p["grasp_frame"]["parent"].replace("{side}", side))


def test_a_missing_ladder_key_is_named():
    robot = _talos_with_ladder(lambda t: t.pop("grip_force"))
    with pytest.raises(wbc.WbcError, match=r"ladder needs \[ladder\] grip_force in the description of robot 'talos'"):
        Ladder(robot, rungs=1)


def test_a_misspelt_ladder_key_is_refused_with_the_near_match():
    robot = _talos_with_ladder(lambda t: t.update(knee_clearence=0.03))
    with pytest.raises(wbc.WbcError, match=r"unknown key 'ladder.knee_clearence' \(did you mean 'knee_clearance'\?\)"):
        Ladder(robot, rungs=1)


def test_an_incomplete_nested_ladder_table_is_named():
    robot = _talos_with_ladder(lambda t: t.update(grasp_frame={"parent": "gripper_{side}_base_link"}))
    with pytest.raises(wbc.WbcError, match=r"\[ladder.grasp_frame\] needs translation"):
        Ladder(robot, rungs=1)


def test_the_descriptions_spacing_is_the_ladders_default():
    """A description whose rungs are 0.5 m apart: the climb refuses it as it refuses
    ``spacing=0.5`` given to the behaviour (the same check, before any IK)."""
    robot = _talos_with_ladder(lambda t: t.update(spacing=0.5))
    with pytest.raises(wbc.WbcError, match=r"talos cannot climb a ladder of 0.5 m rung spacing"):
        Ladder(robot, rungs=1)
