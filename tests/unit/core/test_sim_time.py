"""sim_time: the cell's simulated clock from physics step counts (no ROS)."""

from __future__ import annotations

from pickcell_core.sim_time import SimClock, steps_between_states


def test_the_clock_counts_steps_of_past_episodes_this_one_and_one_per_change():
    clock = SimClock()
    assert clock.time_ns(0) == 0
    clock.reset(0)  # the first episode: its reset is one step (1/240 s)
    assert clock.time_ns(0) == 4_166_667  # round(1e9 / 240)
    assert clock.time_ns(239) == 1_000_000_000  # 239 physics steps + the reset: one second
    clock.change()  # an attempt: one step before its physics
    assert clock.time_ns(239) == 1_004_166_667
    clock.reset(480)  # the next episode: the last one's 480 steps stay counted, its world starts from 0
    assert (clock.steps_before, clock.changes) == (480, 3)
    assert clock.time_ns(0) == 2_012_500_000  # (480 + 3) / 240 s


def test_a_change_without_physics_steps_still_moves_the_clock():
    clock = SimClock(steps_before=100, changes=4)
    before = clock.time_ns(50)
    clock.change()  # a discarded parcel: no physics step
    assert clock.time_ns(50) > before


def test_the_state_goes_out_every_so_many_physics_steps():
    assert steps_between_states(30.0) == 8  # 240 / 30
    assert steps_between_states(240.0) == 1
    assert steps_between_states(1000.0) == 1  # never less than every step
    assert steps_between_states(7.0) == 34  # round(240 / 7 = 34.3)
    assert steps_between_states(0.0) == 240  # at waypoints only: the clock still once a simulated second
