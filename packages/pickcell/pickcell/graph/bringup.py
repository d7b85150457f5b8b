"""The episode driver of `pickcell up`, `record-expert` and `train`: over a graph of
processes (``pickcell.graph.processes``), a driver node resets each cell, collects its pick
results until the episode ends and summarises it like `pickcell episode`; ``train`` runs
the trainer node over the cells instead, and ``serve`` (`pickcell cells`) keeps cells up for
a trainer elsewhere.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import rclpy
from rclpy.node import Node

from pickcell.cell_nodes import MANAGED_NODES
from pickcell.conversions import OUTCOME_NAMES
from pickcell.graph.processes import Graph, GraphError, NodeProcess, init_ros
from pickcell.lifecycle_manager import LifecycleError, drive
from pickcell.qos import LATCHED, RESULTS_LIVE
from pickcell.qos_watch import GraphWarnings
from pickcell.recorder_node import RECORDED_TOPICS
from pickcell_core.data.bags import closed_tries
from pickcell_core.episode import summary
from pickcell_core.sim import constants as C
from pickcell_core.topics import COLOR_TOPIC
from pickcell_interfaces.msg import EpisodeEvent, PickResult
from pickcell_interfaces.srv import ResetScene

READY_TIMEOUT_S = 60.0
RESET_RETRY_S = 10.0  # after an executor's restart, a reset not answered by then is sent again
EPISODE_WATCHDOG_S = 900.0  # a hung graph, not physics: physics is bounded by step counts


@dataclass
class CellEpisode:
    """What the driver has seen of one cell's episode."""

    seed: int
    mode: str
    started_s: float
    results: list[PickResult] = field(default_factory=list)
    ended: bool = False
    wall_s: float = 0.0


class Driver(GraphWarnings):
    """Resets cells and collects their pick results.

    Results and episode events are kept by (cell, episode id) as they arrive: an actor
    may pick before the reset's answer (which names the episode id) reaches the driver.
    """

    def __init__(self, cells: int) -> None:
        super().__init__("pickcell_up")
        self.reset_clients = [self.create_client(ResetScene, f"/cell_{c}/reset_scene") for c in range(cells)]
        self.episodes: dict[int, CellEpisode] = {}
        self.episode_ids: dict[int, int] = {}
        self.results: dict[tuple[int, int], list[PickResult]] = {}  # (cell, episode id) -> results so far
        self.ended_s: dict[tuple[int, int], float] = {}  # (cell, episode id) -> when its end was seen
        self.attempts: dict[tuple[int, int], int] = {}  # (cell, episode id) -> attempts, from its end event
        for c in range(cells):
            self.create_subscription(PickResult, f"/cell_{c}/pick_result", lambda m, c=c: self.on_result(c, m), RESULTS_LIVE)
            self.create_subscription(EpisodeEvent, f"/cell_{c}/episode", lambda m, c=c: self.on_event(c, m), LATCHED)

    def on_result(self, cell: int, msg: PickResult) -> None:
        self.results.setdefault((cell, msg.episode), []).append(msg)

    def on_event(self, cell: int, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.ENDED:
            self.ended_s.setdefault((cell, msg.episode), time.perf_counter())
            self.attempts[(cell, msg.episode)] = msg.attempts

    def assign(self, cell: int, episode_id: int) -> None:
        """The reset of ``cell`` answered: its episode is ``episode_id``."""
        self.episode_ids[cell] = episode_id
        self.episodes[cell].results = self.results.setdefault((cell, episode_id), [])

    def forget(self, cell: int) -> None:
        """A restarted executor counts its episodes from 1 again: what was seen of this
        cell's episodes is dropped."""
        for table in (self.results, self.ended_s, self.attempts):
            for key in [k for k in table if k[0] == cell]:
                del table[key]

    def complete(self, cell: int) -> bool:
        """The episode has ended and all its results are in (its end event says how many:
        results travel on another topic and can come after the event)."""
        key, ep = (cell, self.episode_ids.get(cell)), self.episodes[cell]
        if key not in self.ended_s:
            return False
        ep.ended, ep.wall_s = True, self.ended_s[key] - ep.started_s
        return len(ep.results) >= self.attempts[key]


class WaitTimeoutError(GraphError):
    """What the driver waited for did not happen in time."""


def wait_until(driver: Driver, graph: Graph, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Spin until ``condition()`` holds; GraphError if a node dies (with no restart left),
    WaitTimeoutError if it takes too long."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        graph.check()
        if time.monotonic() > deadline:
            raise WaitTimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        rclpy.spin_once(driver, timeout_sec=0.05)


class _RestartedError(Exception):
    """A node being driven was started again: the drive begins anew from the states the nodes are in."""


def drive_nodes(
    driver: Node, graph: Graph, procs: list[NodeProcess] | None = None, up: bool = True, check: Callable[[], None] | None = None
) -> None:
    """Bring the graph's managed nodes (those of ``procs``: started again) to active (not ``up``:
    back to unconfigured), ``check`` (default ``graph.check``) while waiting; a node of them that
    dies and is started again meanwhile is driven with the rest from the state it is in (a new
    one: unconfigured). GraphError naming the node, its state and the last it complained of."""
    names, check = graph.managed_names(procs), check or graph.check
    while True:
        seen = list(graph.restarted)

        def check_and_watch(seen=seen) -> None:
            check()
            if set(graph.managed_names([p for p in graph.restarted if p not in seen])) & set(names):
                raise _RestartedError

        try:
            drive(driver, names, "active" if up else "unconfigured", check=check_and_watch)
            return
        except _RestartedError:
            continue
        except LifecycleError as err:
            said = next((p.last_complaint() for p in graph.processes if graph.managed_names([p]) == [err.node]), "")
            raise GraphError(f"{err}" + (f"; the last it refused or warned of: {said}" if said else "")) from err


def restarted_up(driver: Node, graph: Graph, names: tuple[str, ...] = MANAGED_NODES, check: Callable[[], None] | None = None) -> None:
    """Bring the managed nodes ``names`` started again since last taken to active (a new one waits unconfigured)."""
    if procs := [p for name in names for p in graph.take_restarted(name)]:
        drive_nodes(driver, graph, procs, check=check)


@contextmanager
def managing(graph: Graph, name: str) -> Iterator[Node]:
    """A node of this process's own on ``graph``'s domain, to drive its managed nodes (which wait for it, unconfigured)."""
    graph.managed = True
    init_ros(graph.domain_id, discovery=graph.discovery)
    node = rclpy.create_node(name, start_parameter_services=False)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def episode_summary(ep: CellEpisode, cell: int, obs_size: int) -> dict:
    """The summary of one graph episode, in the fields of `pickcell episode --json`."""
    records = [
        {
            "pixel": [r.row, r.col],
            "outcome": OUTCOME_NAMES[r.outcome],
            "pick_type": "side" if r.pick_type == PickResult.SIDE else "top",
            "accuracy_error_m": None if math.isnan(r.accuracy_error_m) else round(r.accuracy_error_m, 5),
            "parcel_id": r.parcel_id,
            "reward": round(r.task_reward, 6),
            "sim_steps": r.sim_steps,
        }
        for r in sorted(ep.results, key=lambda r: r.step)
    ]
    info = {"cell": cell, "seed": ep.seed, "mode": ep.mode, "obs_size": obs_size, "render_path": "fast"}
    parcels_left = ep.results[-1].parcels_left if ep.results else C.N_PARCELS
    return summary(info, records, parcels_left, ep.wall_s, sum(r.sim_steps for r in ep.results))


def start_episode(driver: Driver, graph: Graph, cell: int, seed: int, mode: str) -> None:
    """Reset ``cell`` to a new episode of ``seed`` and wait for its answer. A new executor
    (started again since the last reset) counts its episodes from 1 again: what was seen of
    the cell is dropped first. Once the cell's executor has been started again, a request it
    has not answered after RESET_RETRY_S is sent again (the new service can look ready
    before it is matched: the dead one's lingers in discovery); one the executor did not
    live to answer is sent to the next."""
    client = driver.reset_clients[cell]
    driver.episodes[cell] = CellEpisode(seed, mode, time.perf_counter())
    deadline = time.monotonic() + READY_TIMEOUT_S
    while True:
        restarted = graph.take_restarted("executor", cell)
        if restarted:
            driver.forget(cell)
            drive_nodes(driver, graph, restarted)  # (a new executor waits unconfigured)
        wait_until(driver, graph, client.service_is_ready, READY_TIMEOUT_S, f"/cell_{cell}/reset_scene")
        executor, sent_s = graph.find(cell, "executor"), time.monotonic()
        future = client.call_async(ResetScene.Request(seed=seed, mode=mode))

        def answered_or_lost(future=future, executor=executor, sent_s=sent_s) -> bool:
            if future.done() or graph.find(cell, "executor") is not executor:
                return True
            return executor.restarts > 0 and time.monotonic() - sent_s > RESET_RETRY_S

        wait_until(driver, graph, answered_or_lost, READY_TIMEOUT_S, f"/cell_{cell}/reset_scene to answer")
        if future.done() and graph.find(cell, "executor") is executor:
            break
        client.remove_pending_request(future)
        if time.monotonic() > deadline:
            raise WaitTimeoutError(f"timed out after {READY_TIMEOUT_S:.0f} s waiting for /cell_{cell}/reset_scene to answer")
    answer = future.result()
    if not answer.success:
        raise GraphError(f"/cell_{cell} refused the reset: {answer.message}")
    driver.assign(cell, answer.episode)


def wait_for_cells(driver: Driver, graph: Graph) -> None:
    """Until every cell's reset service answers and its actor (and recorder) subscribe."""
    for c, client in enumerate(driver.reset_clients):
        wait_until(driver, graph, client.service_is_ready, READY_TIMEOUT_S, f"/cell_{c}/reset_scene")
        wanted = {COLOR_TOPIC: {graph.actor}}
        if graph.record_dir is not None:
            for topic in graph.record_topics or RECORDED_TOPICS:
                wanted.setdefault(topic, set()).add("recorder")
        for topic, listeners in wanted.items():
            name = f"/cell_{c}/{topic}"
            wait_until(
                driver,
                graph,
                lambda n=name, w=listeners: w <= {i.node_name for i in driver.get_subscriptions_info_by_topic(n)},
                READY_TIMEOUT_S,
                f"{sorted(listeners)} to subscribe to {name}",
            )


def run(
    graph: Graph,
    episodes: int,
    seed: int,
    mode: str,
    obs_size: int,
    on_summary: Callable[[dict], None],
    on_result: Callable[[int, PickResult], None] | None = None,
) -> None:
    """Start the graph, run ``episodes`` episodes on every cell, report each summary, stop."""
    init_ros(graph.domain_id, discovery=graph.discovery)
    driver = Driver(graph.cells)
    graph.managed = True  # executors and actors wait unconfigured: configured, then activated, here
    try:
        graph.start()
        drive_nodes(driver, graph)
        wait_for_cells(driver, graph)
        for episode in range(episodes):
            seeds = {c: seed + episode * graph.cells + c for c in range(graph.cells)}
            for c in seeds:
                start_episode(driver, graph, c, seeds[c], mode)
            seen = dict.fromkeys(seeds, 0)

            def all_done(cells=tuple(seeds), seen=seen, seeds=seeds) -> bool:
                restarted_up(driver, graph, (graph.actor,))  # (its executor's: start_episode)
                for c in sorted({p.cell for p in graph.restarted if p.name == "executor"}):  # a new world: the episode starts again
                    start_episode(driver, graph, c, seeds[c], mode)
                    seen[c] = 0
                for c in cells:
                    new = driver.episodes[c].results[seen[c] :]
                    for r in new:
                        if on_result:
                            on_result(c, r)
                    seen[c] += len(new)
                return all(driver.complete(c) for c in cells)

            wait_until(driver, graph, all_done, EPISODE_WATCHDOG_S, f"episode {episode} to end")
            for c in seeds:
                on_summary(episode_summary(driver.episodes[c], c, obs_size))
                if graph.record_dir is not None:  # the recorder finishes the bag after close_delay_s (a killed one's is repaired)
                    folder, bag = graph.record_dir / f"cell_{c}", f"episode_{driver.episode_ids[c]:04d}_seed_{driver.episodes[c].seed}"
                    try:
                        closed = lambda f=folder, b=bag: closed_tries(f, b)  # noqa: E731
                        wait_until(driver, graph, closed, READY_TIMEOUT_S, f"the recorder to close {folder / bag}")
                    except WaitTimeoutError as err:  # it missed the end: the next episode's start closes it, marked incomplete
                        print(f"warning: {err}; going on", file=sys.stderr, flush=True)
        drive_nodes(driver, graph, up=False)  # actors deactivated, then executors; then cleaned up: the worlds closed
    finally:
        graph.stop()
        driver.destroy_node()
        rclpy.try_shutdown()


def training_cell_args(
    obs_size: int, failure: str, style_reward: bool, compressed: bool = False, mask: str = "none"
) -> dict[str, list[str]]:
    """The node arguments of cells that a trainer learns from: the camera's image size (and
    PNG frames besides, ``compressed``), the executor's failure rule, the pixels the policy
    may pick (``mask``), the style term from the discriminator (ursfo)."""
    # A training cell sends its arm's state at each waypoint only: no one views it, and 30 Hz of
    # joint_states and tf makes an episode's physics ≈ 30 % slower (4.5 -> 5.9 s, measured).
    camera = ["-p", f"obs_size:={obs_size}", *(["-p", "compressed:=true"] if compressed else [])]
    executor = ["-p", f"failure:={failure}", "-p", "state_rate_hz:=0.0"]
    args = {"camera": camera, "executor": executor, "policy": ["-p", f"mask:={mask}"]}
    if style_reward:
        args["reward"] = ["-p", "use_discriminator:=true"]
    return args


def serve(graph: Graph, on_ready: Callable[[], None]) -> None:
    """Start the cells of ``graph`` and keep them up (a dead node is started again while it
    has restarts left) until Ctrl-C or SIGTERM; then stop them."""

    def interrupt(signum, frame) -> None:
        raise KeyboardInterrupt

    with managing(graph, "pickcell_cells") as node:
        previous = signal.signal(signal.SIGTERM, interrupt)
        try:
            graph.start()
            drive_nodes(node, graph)
            on_ready()
            while True:
                graph.check()
                restarted_up(node, graph)
                time.sleep(0.2)
        finally:
            signal.signal(signal.SIGTERM, previous)
            graph.stop()


def train(graph: Graph, trainer_args: list[str], out_dir: Path, discriminator: bool) -> int:
    """Run the trainer node over ``graph``'s cells: start the trainer, and once it has
    written its first weights (out_dir/actor.safetensors) the discriminator (ursfo) and
    the cells with policy nodes acting on them; wait until the trainer exits; stop all.
    With no cells (bc, or cells elsewhere only), the trainer (and discriminator) alone.
    The trainer's exit code (its progress bar and errors go to our stderr and its log)."""
    actor = Path(out_dir) / "actor.json"  # written after the weights
    actor.unlink(missing_ok=True)
    with managing(graph, "pickcell_train") as node:
        return _train(graph, node, trainer_args, actor, discriminator)


def _train(graph: Graph, node: Node, trainer_args: list[str], actor: Path, discriminator: bool) -> int:
    """``train``'s run, its cells' managed nodes driven by ``node``."""
    try:
        trainer = graph.spawn(None, "trainer", trainer_args, console=True)
        check = partial(graph.check, but=trainer)
        while (graph.cells or discriminator) and not actor.exists():
            if trainer.popen.poll() is not None:
                return trainer.popen.returncode
            time.sleep(0.1)
        weights = ["-p", f"checkpoint:={actor.with_suffix('.safetensors').resolve()}"]
        if discriminator:
            graph.spawn(None, "discriminator", weights)
        graph.node_args.setdefault("policy", []).extend(weights)
        if graph.cells:
            graph.start()
            drive_nodes(node, graph, check=check)
        while trainer.popen.poll() is None:
            check()
            restarted_up(node, graph, check=check)
            time.sleep(0.2)
        return trainer.popen.returncode
    finally:
        graph.stop()
