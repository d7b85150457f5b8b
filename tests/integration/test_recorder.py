"""The recorder alone, fed episode events and pick results by a probe over DDS: an episode
whose end event is lost ends on its last pick result, and an episode whose bag folder
exists already goes into a new one, the node alive throughout."""

from __future__ import annotations

import rclpy
from rclpy.node import Node

from pickcell import processes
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
