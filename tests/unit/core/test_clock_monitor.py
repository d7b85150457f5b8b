"""The cell's clock as its nodes follow it (pickcell_core.clock): a second publisher stuck at
0 or running backwards beside the cell's executor is reported and not followed; a restart
of the executor (its clock from 0 again after a silence) is."""

from __future__ import annotations

from pickcell_core.clock import MAX_JUMP_AHEAD_S, QUIET_S, REFUSE_AFTER, REPORT_EVERY_S, ClockMonitor


def test_a_stuck_publisher_beside_the_cells_clock_is_reported_not_followed():
    m = ClockMonitor()
    assert m.offer(0, 0, 0.0).follow  # the executor at start-up
    followed, reports = [], []
    for i in range(1, 400):  # the executor's clock moves on, a rogue repeats 0 between its ticks
        now_s = i * 0.05
        cell = m.offer(i // 10, (i % 10) * 100_000_000, now_s)
        rogue = m.offer(0, 0, now_s + 0.01)
        followed.append(cell.follow and not rogue.follow)
        reports += [r.report for r in (cell, rogue) if r.report]
    assert all(followed) and m.time_ns == 39_900_000_000
    assert m.refused == 399
    # the first, then one every REPORT_EVERY_S: 20 s of messages
    assert len(reports) == 1 + int(399 * 0.05 // REPORT_EVERY_S)
    assert reports[0].startswith("back to 0.000 s, the cell's clock is at 0.100 s")
    assert "stuck at 0.000 s" in reports[1] and "[101 not followed so far]" in reports[1]


def test_a_clock_running_backwards_is_not_followed():
    m = ClockMonitor()
    m.offer(100, 0, 0.0)
    verdicts = [m.offer(100 - k, 0, 0.1 * k) for k in range(1, 30)]
    assert not any(v.follow for v in verdicts) and m.time_ns == 100 * 10**9
    assert verdicts[0].report.startswith("back to 99.000 s") and sum(bool(v.report) for v in verdicts) == 1


def test_malformed_times_and_jumps_ahead():
    m = ClockMonitor()
    v = m.offer(-1, 0, 0.0)
    assert not v.follow and "sent a malformed time -1 s 0 ns" in v.report and "no time yet" in v.report
    assert not m.offer(5, 10**9, 10.0).follow and m.time_ns is None
    assert m.offer(5, 0, 10.0).follow
    jump = m.offer(5 + int(MAX_JUMP_AHEAD_S) + 1, 0, 10.1)
    assert jump.follow and jump.report.startswith("jumped ahead 61.0 s")
    assert m.offer(70, 0, 10.2).follow and not m.offer(70, 0, 10.2).report  # standing still: followed, nothing to say


def test_a_restarted_executor_is_followed_after_a_silence():
    m = ClockMonitor()
    m.offer(500, 0, 0.0)
    assert not m.offer(0, 0, QUIET_S - 0.1).follow  # the old clock may still come
    restart = m.offer(0, 1, QUIET_S + 0.1)
    assert restart.follow and restart.report.startswith("restarted at 0.000 s")
    assert m.offer(0, 2, QUIET_S + 0.2).follow and not m.offer(0, 1, QUIET_S + 0.3).follow


def test_a_heartbeat_keeps_the_clock_from_restarting():
    m = ClockMonitor()
    m.offer(35, 0, 0.0)
    for k in range(1, 60):  # the executor repeats its clock each second, a rogue sends 0 in between
        assert m.offer(35, 0, float(k)).follow
        assert not m.offer(0, 0, k + 0.5).follow
    assert m.time_ns == 35 * 10**9


def test_a_known_publisher_whose_times_are_not_followed_is_refused_but_never_the_cells_executor():
    m = ClockMonitor(executor="/cell_0/executor")
    m.offer(50, 0, 0.0, "/cell_0/executor")
    reports = [m.offer(0, 0, 0.1 * k, "/rogue").report for k in range(1, REFUSE_AFTER + 1)]
    assert reports[-1] == f"refusing /rogue from now on: {REFUSE_AFTER} of its times not followed"
    assert not m.offer(60, 0, 2.0, "/rogue").follow and m.time_ns == 50 * 10**9  # ahead, but refused
    assert m.offer(51, 0, 2.1, "/cell_0/executor").follow
    for k in range(2 * REFUSE_AFTER):  # the executor's own times behind the clock (a stale tick) never refuse it
        assert not m.offer(40, 0, 2.2 + 0.01 * k, "/cell_0/executor").follow
    assert m.offer(52, 0, 3.0, "/cell_0/executor").follow and m.refused_senders == {"/rogue"}
