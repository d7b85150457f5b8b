"""A node's health: counters, refusals by kind, the level from what happened lately."""

from pickcell_core.health import ERROR, OK, RECENT_S, WARN, Health


def test_a_quiet_node_is_ok_and_reports_what_it_handled_with_rates() -> None:
    health = Health()
    health.count("frames", 3)
    level, message, values = health.report(100.0)
    assert (level, message) == (OK, "OK")
    assert values["frames"] == "3" and "frames_per_s" not in values and values["refused"] == "0"
    health.count("frames", 4)
    _, _, values = health.report(102.0)
    assert values["frames"] == "7" and values["frames_per_s"] == "2.00"


def test_a_refusal_warns_for_a_while_and_stays_counted_by_kind() -> None:
    health = Health()
    health.refuse("goal", "pixel (99, 3) is outside the 64x64 image", 10.0)
    health.refuse("goal", "a goal after the episode's end", 11.0)
    health.refuse("image", "encoding bgr8, expected rgb8", 12.0)
    level, message, values = health.report(12.5)
    assert level == WARN and message == "refused image: encoding bgr8, expected rgb8"
    assert values["refused_goal"] == "2" and values["refused_image"] == "1" and values["refused"] == "3"
    level, _, values = health.report(12.0 + RECENT_S + 0.1)
    assert level == OK and values["refused"] == "3" and values["last_refusal"].startswith("image:")


def test_an_error_outranks_refusals_and_each_passes_in_its_time() -> None:
    health = Health()
    health.fail("the camera did not render: no world", 5.0)
    health.refuse("goal", "stale frame", 9.0)
    assert health.report(9.0)[:2] == (ERROR, "the camera did not render: no world")
    assert health.report(5.0 + RECENT_S + 0.5)[:2] == (WARN, "refused goal: stale frame")
    assert health.report(9.0 + RECENT_S + 0.5)[:2] == (OK, "OK")


def test_long_reasons_are_cut_and_own_values_are_reported() -> None:
    health = Health()
    health.refuse("weights", "x" * 10_000, 1.0)
    health.values["weights_step"] = "400"
    _, message, values = health.report(1.0)
    assert len(values["last_refusal"]) <= 200 and len(message) <= 220
    assert values["weights_step"] == "400"


def test_a_standing_problem_is_an_error_until_it_is_cleared() -> None:
    health = Health()
    health.problem = "not acting on this camera: its images are 160 px, the checkpoint's 64 px"
    assert health.report(1000.0)[:2] == (ERROR, health.problem)
    health.problem = ""
    assert health.report(1000.0)[0] == OK
