"""Issue 20: the bring-up's lifecycle manager over real DDS, against tiny managed nodes
(``pickcell.managed.ManagedNode``) in processes of their own on a domain of this file's:
brought to active in nav2's order and back, a failing configure a clear error, a transition
by id the node's state lacks refused without ending it, autostart without a manager, a node
that dies while the others are driven started again and driven with them."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import dataclass

import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pickcell import lifecycle_manager
from pickcell.graph import bringup, processes

from .conftest import free_domain_id, spin_until

NS = "/lc_test"
NODES = {"first": False, "second": False, "broken": False, "auto": True, "auto_broken": True}  # name: autostart
TINY_NODE = textwrap.dedent(
    '''
    """A managed node: each hook noted (label, monotonic ns) in the file argv[2]; one named
    *broken fails its configure, one named *slow takes 3 s to activate; ticks on a lifecycle
    publisher (sent only while active); serves ~/work while active."""
    import sys
    import time

    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from pickcell import runtime
    from pickcell.managed import ManagedNode


    class Tiny(ManagedNode):
        def __init__(self, name, notes, autostart):
            super().__init__(name, namespace="/lc_test")
            self.notes = notes
            self.ticks = self.create_lifecycle_publisher(String, "~/ticks", 10)
            self.create_timer(0.05, lambda: self.ticks.publish(String(data="tick")))
            self.start(autostart)

        def note(self, label):
            with open(self.notes, "a") as f:
                f.write(f"{label} {time.monotonic_ns()}\\n")

        def configure(self):
            if self.get_name().endswith("broken"):
                raise RuntimeError("no weights at /nowhere.safetensors")
            self.note("configure")

        def activate(self):
            self.note("activate")
            if self.get_name().endswith("slow"):
                time.sleep(3.0)
            self.create_service(Trigger, "~/work", lambda request, response: response)  # (gone with deactivate)

        def deactivate(self):
            self.note("deactivate")

        def cleanup(self):
            self.note("cleanup")


    runtime.run(lambda: Tiny(sys.argv[1], sys.argv[2], sys.argv[3] == "autostart"))
    '''
)


@pytest.fixture(scope="module")
def managed(tmp_path_factory):
    """The tiny managed nodes /lc_test/<NODES> (processes, by name), their notes' folder and
    a probe node, on a domain of their own."""
    folder = tmp_path_factory.mktemp("lifecycle")
    script = folder / "tiny_node.py"
    script.write_text(TINY_NODE)
    domain = free_domain_id() + 38
    env = processes.isolated_env(domain)
    procs = {name: start_tiny(folder, env, name, autostart) for name, autostart in NODES.items()}
    processes.init_ros(domain)
    probe = Node("lifecycle_probe")
    yield procs, folder, probe
    probe.destroy_node()
    rclpy.try_shutdown()
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def start_tiny(folder, env: dict, name: str, autostart: bool = False) -> subprocess.Popen:
    """The tiny node ``name`` (of the module's script in ``folder``) in a process of its own."""
    args = [name, str(folder / f"{name}.notes"), "autostart" if autostart else "managed"]
    with (folder / f"{name}.log").open("a") as log:
        return subprocess.Popen([sys.executable, str(folder / "tiny_node.py"), *args], env=env, stdout=log, stderr=subprocess.STDOUT)


def notes(folder, names: tuple[str, ...]) -> list[tuple[str, str]]:
    """(node, transition) of every transition the nodes noted, in the order they made them."""
    timed = []
    for name in names:
        path = folder / f"{name}.notes"
        lines = path.read_text().split() if path.exists() else []
        timed += [(int(ns), name, label) for label, ns in zip(lines[::2], lines[1::2], strict=True)]
    return [(name, label) for _, name, label in sorted(timed)]


def call(probe: Node, srv_type, service: str, request):
    """The answer of ``service`` to ``request``."""
    client = probe.create_client(srv_type, service)
    try:
        spin_until(probe, client.service_is_ready, timeout_s=10.0)
        future = client.call_async(request)
        spin_until(probe, future.done, timeout_s=10.0)
        return future.result()
    finally:
        probe.destroy_client(client)


def state(probe: Node, name: str) -> str:
    return call(probe, GetState, f"{NS}/{name}/get_state", GetState.Request()).current_state.label


def test_nodes_come_to_active_in_order_publish_only_then_and_go_back_in_reverse(managed):
    _, folder, probe = managed
    names = [f"{NS}/first", f"{NS}/second"]
    ticks: list[str] = []
    probe.create_subscription(String, f"{NS}/first/ticks", lambda m: ticks.append(m.data), 10)
    spin_until(probe, lambda: probe.count_publishers(f"{NS}/first/ticks") > 0, timeout_s=10.0)
    rclpy.spin_once(probe, timeout_sec=0.3)
    assert ticks == []  # unconfigured: its lifecycle publisher sends nothing
    lifecycle_manager.drive(probe, names, "active", service_wait_s=10.0, transition_timeout_s=5.0)
    assert [state(probe, n) for n in ("first", "second")] == ["active", "active"]
    assert notes(folder, ("first", "second")) == [
        ("first", "configure"),
        ("second", "configure"),
        ("first", "activate"),
        ("second", "activate"),
    ]
    spin_until(probe, lambda: len(ticks) >= 2, timeout_s=5.0)
    work = probe.create_client(Trigger, f"{NS}/first/work")
    spin_until(probe, work.service_is_ready, timeout_s=5.0)
    lifecycle_manager.drive(probe, names, "active", service_wait_s=10.0, transition_timeout_s=5.0)  # active already: nothing to do
    assert len(notes(folder, ("first", "second"))) == 4
    lifecycle_manager.drive(probe, names, "unconfigured", service_wait_s=10.0, transition_timeout_s=5.0)
    assert [state(probe, n) for n in ("first", "second")] == ["unconfigured", "unconfigured"]
    assert notes(folder, ("first", "second"))[4:] == [
        ("second", "deactivate"),
        ("first", "deactivate"),
        ("second", "cleanup"),
        ("first", "cleanup"),
    ]
    spin_until(probe, lambda: not work.service_is_ready(), timeout_s=5.0)  # what activate created went with deactivate
    rclpy.spin_once(probe, timeout_sec=0.2)  # what was on its way before the deactivation
    ticks.clear()
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rclpy.spin_once(probe, timeout_sec=0.05)
    assert ticks == []


def test_a_failing_configure_names_the_node_the_transition_and_its_state(managed):
    procs, folder, probe = managed
    names = [f"{NS}/first", f"{NS}/broken"]
    with pytest.raises(lifecycle_manager.LifecycleError) as raised:
        lifecycle_manager.drive(probe, names, "active", service_wait_s=10.0, transition_timeout_s=5.0)
    err = raised.value
    assert (err.node, err.transition, err.state) == (f"{NS}/broken", "configure", "unconfigured")
    assert str(err) == f"node {NS}/broken: transition 'configure' (from 'unconfigured') failed; it is 'unconfigured' now"
    assert state(probe, "first") == "inactive"  # configured before it, not activated: nav2's order
    assert procs["broken"].poll() is None  # the node stays up, and its log says why (and /diagnostics)
    spin_until(probe, lambda: "configure failed: no weights at /nowhere.safetensors" in (folder / "broken.log").read_text(), 5.0)
    lifecycle_manager.drive(probe, [f"{NS}/first"], "unconfigured", service_wait_s=10.0, transition_timeout_s=5.0)


def test_a_node_that_is_not_there_is_named(managed):
    _, _, probe = managed
    with pytest.raises(lifecycle_manager.LifecycleError, match=f"no lifecycle services of {NS}/nowhere within 1 s") as raised:
        lifecycle_manager.drive(probe, [f"{NS}/first", f"{NS}/nowhere"], "active", service_wait_s=1.0)
    assert raised.value.node == f"{NS}/nowhere"


def test_a_transition_id_its_state_lacks_is_refused_and_the_node_stays_up(managed):
    procs, _, probe = managed
    activate = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))  # by id, from unconfigured
    assert state(probe, "second") == "unconfigured"
    assert not call(probe, ChangeState, f"{NS}/second/change_state", activate).success
    assert procs["second"].poll() is None and state(probe, "second") == "unconfigured"


def test_a_node_with_autostart_is_active_without_a_manager_and_one_that_cannot_configure_exits_2(managed):
    procs, folder, probe = managed
    assert state(probe, "auto") == "active"
    assert notes(folder, ("auto",)) == [("auto", "configure"), ("auto", "activate")]
    assert procs["auto_broken"].wait(timeout=10) == 2  # as a node that refuses its parameters
    assert "[ERROR] node 'auto_broken': configure failed: no weights at /nowhere.safetensors" in (folder / "auto_broken.log").read_text()


def test_a_node_shut_down_stops_and_undoes_its_hooks_and_bringing_it_down_skips_it(managed):
    _, folder, probe = managed
    work = probe.create_client(Trigger, f"{NS}/auto/work")
    spin_until(probe, work.service_is_ready, timeout_s=5.0)
    shutdown = ChangeState.Request(transition=Transition(label="shutdown"))  # as `ros2 lifecycle set /lc_test/auto shutdown`
    assert call(probe, ChangeState, f"{NS}/auto/change_state", shutdown).success
    assert state(probe, "auto") == "finalized"
    assert notes(folder, ("auto",))[2:] == [("auto", "deactivate"), ("auto", "cleanup")]
    spin_until(probe, lambda: not work.service_is_ready(), timeout_s=5.0)  # it serves nothing more
    lifecycle_manager.drive(probe, [f"{NS}/auto"], "unconfigured", service_wait_s=10.0, transition_timeout_s=5.0)  # down already: no error


@dataclass
class TinyProcess:
    name: str
    popen: subprocess.Popen

    def last_complaint(self) -> str:
        return ""


class TinyGraph:
    """What ``bringup.drive_nodes`` uses of a ``Graph``, over tiny nodes: their processes, and a
    ``check`` that starts a dead one again (as ``Graph.check`` does a cell node), noted in ``restarted``."""

    def __init__(self, folder, env: dict, names: tuple[str, ...]) -> None:
        self.folder, self.env = folder, env
        self.processes = [TinyProcess(name, start_tiny(folder, env, name)) for name in names]
        self.restarted: list[TinyProcess] = []

    def managed_names(self, procs: list[TinyProcess] | None = None) -> list[str]:
        return [f"{NS}/{p.name}" for p in (self.processes if procs is None else procs)]

    def check(self) -> None:
        for i, proc in enumerate(self.processes):
            if proc.popen.poll() is not None:
                self.processes[i] = TinyProcess(proc.name, start_tiny(self.folder, self.env, proc.name))
                self.restarted.append(self.processes[i])


def test_a_node_that_dies_while_the_others_are_driven_is_started_again_and_driven_with_them(managed):
    _, folder, probe = managed
    graph = TinyGraph(folder, processes.isolated_env(probe.context.get_domain_id()), ("victim", "slow"))
    victim = graph.processes[0].popen

    def kill_once_slow_activates() -> None:  # the victim is active by then: nav2's order activates it first
        deadline = time.monotonic() + 60.0
        while ("slow", "activate") not in notes(folder, ("slow",)) and time.monotonic() < deadline:
            time.sleep(0.02)
        victim.kill()

    killer = threading.Thread(target=kill_once_slow_activates, daemon=True)
    killer.start()
    try:
        bringup.drive_nodes(probe, graph)
        killer.join(timeout=5.0)
        assert victim.poll() is not None and len(graph.restarted) == 1
        assert [state(probe, n) for n in ("victim", "slow")] == ["active", "active"]
        assert notes(folder, ("victim",)) == [("victim", "configure"), ("victim", "activate")] * 2  # the new one: from unconfigured
    finally:
        for proc in graph.processes:
            proc.popen.send_signal(signal.SIGINT)
        for proc in graph.processes:
            proc.popen.wait(timeout=10)
