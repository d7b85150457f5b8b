"""episode_events: which end event of its episode an actor takes (no ROS)."""

from __future__ import annotations

import pytest

from pickcell_core.episode_events import end_refusal

EXECUTOR, TWIN = b"\x01" * 12, b"\x02" * 12


@pytest.mark.parametrize("attempts", [1, 17, 42])
def test_an_end_from_the_process_that_started_the_episode_is_taken(attempts):
    assert end_refusal(attempts, EXECUTOR, EXECUTOR) == ("", "")


@pytest.mark.parametrize("attempts", [0, 43, 65535, -1])
def test_an_end_with_attempts_no_episode_can_have_is_refused(attempts):
    assert end_refusal(attempts, EXECUTOR, EXECUTOR) == (f"an end with {attempts} attempts", "its executor")


def test_an_end_from_a_twin_of_the_executor_is_refused_naming_the_twin():
    why, sender = end_refusal(42, TWIN, EXECUTOR)
    assert why == "an end from another process than the one that started the episode" and sender == "a twin of its executor"
    assert end_refusal(0, TWIN, EXECUTOR)[1] == "its executor"  # (the attempts are checked first)
