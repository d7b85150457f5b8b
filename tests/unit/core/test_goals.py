"""goals: what makes the executor refuse an ExecutePick goal (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pickcell_core.goals import NO_PIXEL, agreement_refusal, frame_refusal, goal_refusal, pose_pixel, stamp_text
from pickcell_core.sim.camera import Deprojector, observation_intrinsics

SIZE_PX = 64


def test_a_goal_on_a_pixel_of_a_running_episode_can_run():
    assert goal_refusal(0.0, 63.0, SIZE_PX, attempts=5, done=False) == ""


def test_no_episode_or_an_ended_one_refuses_before_the_pixel_is_looked_at():
    assert goal_refusal(math.nan, 0.0, SIZE_PX, attempts=None, done=False) == "no episode: call reset_scene first"
    assert goal_refusal(math.nan, 0.0, SIZE_PX, attempts=42, done=True) == "the episode is over (42 attempts): call reset_scene"


@pytest.mark.parametrize(
    ("row", "col", "name", "shown"),
    [
        (64.0, 0.0, "row", "64.0"),  # one past the last row
        (-1.0, 0.0, "row", "-1.0"),
        (0.0, 2.5, "col", "2.5"),  # not an integer
        (0.0, math.nan, "col", "nan"),
        (math.inf, math.nan, "row", "inf"),  # the row is checked first
    ],
)
def test_a_value_that_is_not_a_pixel_of_the_image_is_refused_naming_it(row, col, name, shown):
    assert (
        goal_refusal(row, col, SIZE_PX, attempts=0, done=False) == f"pick {name} = {shown} is not a pixel: expected an integer in [0, 63]"
    )


def test_only_the_latest_rendered_frame_is_one_to_pick_on():
    assert frame_refusal((12, 5), (12, 5)) == ""
    assert frame_refusal((12, 5), (12, 6)) == (
        "stale frame: the goal was chosen on frame 12.000000005, the world's latest frame is 12.000000006"
    )
    assert frame_refusal((12, 5), None).endswith("the world's latest frame is none")


def test_a_goal_that_runs_needs_its_frames_depth_image():
    assert frame_refusal((3, 0), (3, 0), depth_arrived=False) == "the depth image of frame 3.000000000 has not arrived"
    assert frame_refusal((3, 0), (4, 0), depth_arrived=False).startswith("stale frame")  # stale first


def test_stamps_read_as_seconds_with_nine_digits_of_nanoseconds():
    assert stamp_text((7, 42)) == "7.000000042" and stamp_text((0, 999_999_999)) == "0.999999999"


def test_a_pose_goal_needs_no_pixel_and_a_goal_with_neither_is_refused():
    assert goal_refusal(NO_PIXEL, NO_PIXEL, SIZE_PX, attempts=0, done=False, has_pose=True) == ""
    assert "a goal needs a pixel or a pose" in goal_refusal(NO_PIXEL, NO_PIXEL, SIZE_PX, attempts=0, done=False)
    assert "pick row = -1.0 is not a pixel" in goal_refusal(NO_PIXEL, 3.0, SIZE_PX, attempts=0, done=False, has_pose=True)


def test_a_pose_picks_the_pixel_it_projects_to_and_must_be_in_view_and_agree_with_a_given_pixel():
    deproject = Deprojector(observation_intrinsics(SIZE_PX))
    point = deproject.pixel_xyz(20, 41, 1.7)
    assert pose_pixel(deproject, point) == ((20, 41), "")
    behind = deproject.position_m - (point - deproject.position_m)
    assert pose_pixel(deproject, behind)[0] is None and "not in the camera's view" in pose_pixel(deproject, behind)[1]
    assert pose_pixel(deproject, point + np.array((0.0, -5.0, 0.0)))[0] is None  # far to the side
    assert agreement_refusal((20, 41), point + np.array((0.0, 0.0, 0.009)), point) == ""
    assert "disagree: its point is 0.020 m from the pose" in agreement_refusal((20, 41), point + np.array((0.0, 0.02, 0.0)), point)
    assert "disagree" in agreement_refusal((20, 41), point * math.nan, point)  # a pixel without depth
