"""learning.seed_queue: training seeds in start order, handed-back seeds first."""

from __future__ import annotations


def test_seeds_go_out_in_order_from_the_first_and_are_recorded_as_used():
    from pickcell_core.learning.seed_queue import SeedQueue

    seeds = SeedQueue(5)
    assert seeds.used() == [] and seeds.last == -1
    assert [seeds.next(), seeds.next(), seeds.next()] == [5, 6, 7]
    assert seeds.used() == [5, 6, 7] and seeds.last == 7 and seeds.started == 3


def test_a_handed_back_seed_goes_to_the_next_episode_oldest_first():
    from pickcell_core.learning.seed_queue import SeedQueue

    seeds = SeedQueue(0)
    seeds.next(), seeds.next(), seeds.next()
    seeds.hand_back(2)
    seeds.hand_back(0)
    assert seeds.next() == 2 and seeds.last == 2
    assert seeds.next() == 0
    assert seeds.next() == 3  # then new ones again
    assert seeds.used() == [0, 1, 2, 3]  # a seed played twice is one seed used


def test_a_resumed_run_goes_on_after_the_episodes_it_started():
    from pickcell_core.learning.seed_queue import SeedQueue

    seeds = SeedQueue(100, started=4)
    assert seeds.used() == [100, 101, 102, 103]
    assert seeds.next() == 104 and seeds.used()[-1] == 104
