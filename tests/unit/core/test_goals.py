"""goals: what makes the executor refuse an ExecutePick goal (no ROS)."""

from __future__ import annotations

import math

import pytest

from pickcell_core.goals import frame_refusal, goal_refusal, stamp_text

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
