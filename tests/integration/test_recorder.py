"""The recorder alone, fed episode events and pick results by a probe over DDS: an episode
whose end event is lost ends on its last pick result, and an episode whose bag folder
exists already goes into a new one, the node alive throughout."""

from __future__ import annotations

from pathlib import Path

import rclpy
from rclpy.node import Node

from pickcell.graph import processes
from pickcell.qos import LATCHED, RESULTS
from pickcell_core.data.bags import is_complete, pickcell_typestore, read_messages
from pickcell_interfaces.msg import EpisodeEvent, PickResult

from .conftest import free_domain_id, spin_until
from .test_graph import ROOT


def test_recorder_ends_on_the_last_result_and_never_overwrites_a_bag(tmp_path):
    domain = free_domain_id() + 15
    graph = processes.Graph(cells=0, actor="expert", domain_id=domain, log_dir=tmp_path / "logs")
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    events = probe.create_publisher(EpisodeEvent, "/cell_0/episode", LATCHED)
    results = probe.create_publisher(PickResult, "/cell_0/pick_result", RESULTS)
    bags = tmp_path / "bags"
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])
    try:
        graph.spawn(0, "recorder", ["-p", f"output_dir:={bags}", "-p", "close_delay_s:=0.2"])
        spin_until(probe, lambda: events.get_subscription_count() >= 2 and results.get_subscription_count() >= 2, graph=graph)
        for name, ends_by_event in (("episode_0001_seed_7", False), ("episode_0001_seed_7_2", True)):
            events.publish(EpisodeEvent(event=EpisodeEvent.STARTED, episode=1, seed=7, mode="side"))
            spin_until(probe, (bags / name).is_dir, graph=graph)
            results.publish(PickResult(episode=2, step=0, seed=7, done=True))  # another episode's end: not this bag's
            results.publish(PickResult(episode=1, step=0, seed=7, done=not ends_by_event))
            if ends_by_event:
                events.publish(EpisodeEvent(event=EpisodeEvent.ENDED, episode=1, seed=7, mode="side", attempts=1))
            spin_until(probe, (bags / name / "metadata.yaml").exists, graph=graph)
            assert is_complete(bags / name)
            picks = [(m.episode, m.done) for t, _, m in read_messages(bags / name, store) if t == "/cell_0/pick_result"]
            assert picks == [(2, True), (1, not ends_by_event)]
        graph.check()  # alive
        log = graph.find(0, "recorder").log_path.read_text()
        assert f"{bags / 'episode_0001_seed_7'} exists: recording episode 1 into episode_0001_seed_7_2" in log
    finally:
        graph.stop()
        probe.destroy_node()
        rclpy.try_shutdown()


def test_results_sent_before_the_recorder_subscribed_are_recorded_and_older_history_is_not(tmp_path):
    """The recorder subscribes to pick_result only once the topic shows up: results sent right
    after the episode's start, before its reader existed (as before the executor's participant
    matched it), still reach the bag through the topic's history. A recorder started after
    those results were sent gets them as history too, and keeps them out of its next bag."""
    domain = free_domain_id() + 16
    graph = processes.Graph(cells=0, actor="expert", domain_id=domain, log_dir=tmp_path / "logs")
    rclpy.init(args=None, domain_id=domain)
    probe = Node("probe")
    events = probe.create_publisher(EpisodeEvent, "/cell_0/episode", LATCHED)
    store = pickcell_typestore([ROOT / "msgs_schema" / "pickcell_interfaces" / "msg"])

    def episode(bags: Path, number: int, results=None):
        """Episode ``number`` of 3 results on a recorder writing to ``bags``; its bag's (episode, step)s."""
        events.publish(EpisodeEvent(event=EpisodeEvent.STARTED, episode=number, seed=7, mode="side"))
        bag = bags / f"episode_{number:04d}_seed_7"
        spin_until(probe, bag.is_dir, graph=graph)
        results = results or probe.create_publisher(PickResult, "/cell_0/pick_result", RESULTS)  # no reader of it yet
        for step in range(3):
            results.publish(PickResult(episode=number, step=step, seed=7))
        events.publish(EpisodeEvent(event=EpisodeEvent.ENDED, episode=number, seed=7, mode="side", attempts=3))
        spin_until(probe, (bag / "metadata.yaml").exists, graph=graph)
        return results, [(m.episode, m.step) for t, _, m in read_messages(bag, store) if t == "/cell_0/pick_result"]

    try:
        first = graph.spawn(0, "recorder", ["-p", f"output_dir:={tmp_path / 'bags_1'}", "-p", "close_delay_s:=0.2"])
        spin_until(probe, lambda: events.get_subscription_count() >= 1, graph=graph)
        results, picks = episode(tmp_path / "bags_1", 1)
        assert picks == [(1, 0), (1, 1), (1, 2)]
        first.popen.terminate()
        first.popen.wait(timeout=30)
        graph.processes.remove(first)
        graph.spawn(0, "recorder", ["-p", f"output_dir:={tmp_path / 'bags_2'}", "-p", "close_delay_s:=0.2"])
        spin_until(probe, lambda: results.get_subscription_count() >= 2, graph=graph)  # both its readers: episode 1's are history
        _, picks = episode(tmp_path / "bags_2", 2, results)
        assert picks == [(2, 0), (2, 1), (2, 2)]
        graph.check()
    finally:
        graph.stop()
        probe.destroy_node()
        rclpy.try_shutdown()
