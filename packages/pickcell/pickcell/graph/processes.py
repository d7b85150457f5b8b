"""The processes of a node graph: one per node, in namespace /cell_i (/<host>/cell_i for cells
that serve a trainer on another host), with its parameter file from params/, on a ROS domain
of its own with localhost-only discovery unless another is asked for; started, watched (a
dead node is a GraphError naming it, with the last WARN/ERROR line of its log and its last
log lines) and stopped. Each node's output goes to its log file (a console node's stderr to
ours as well). A node whose supervisor dies gets SIGTERM (no orphan keeps the domain).

The venv's stand-in for what `ros2 launch pickcell cell.launch.py` does on a ROS install
(ros2 launch does not install from the Python package index).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import rclpy

from pickcell.cell_nodes import ACTORS, CELL_NODES, FRAMED_NODES, MANAGED_NODES, RECORDER, cell_namespace
from pickcell.runtime import SUPERVISOR_PID

STOP_GRACE_S = 5.0
# Discovery on localhost answers within this: a participant announces itself every 3 s, and
# one that joins a domain where others came and went can wait for that (measured: 3.0 s).
DOMAIN_LISTEN_S = 3.5
DISCOVERY_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER")
COMPLAINT = re.compile(r"\[(WARN|WARNING|ERROR|FATAL)\]")  # a log line of rclpy's (or runtime's) at those levels


class GraphError(RuntimeError):
    """A node of the graph died or the graph did not come up."""


def params_dir() -> Path:
    """The parameter files: params/ of the source tree, or share/pickcell/params installed."""
    source = Path(__file__).resolve().parents[3] / "params"
    if source.is_dir():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("pickcell")) / "params"


def discovery_variables(spec: str) -> dict[str, str]:
    """The ROS 2 Jazzy / Fast DDS environment of a discovery spec (cli.support.DISCOVERY_HELP): localhost
    and subnet set ROS_AUTOMATIC_DISCOVERY_RANGE; peers:H1,H2 adds ROS_STATIC_PEERS to
    localhost; server:HOST:PORT sets ROS_DISCOVERY_SERVER. ValueError for anything else."""
    kind, _, rest = spec.partition(":")
    if kind in ("localhost", "subnet") and not rest:
        return {"ROS_AUTOMATIC_DISCOVERY_RANGE": kind.upper()}
    if kind == "peers" and rest:
        peers = rest.split(",")
        if all(re.fullmatch(r"[A-Za-z0-9.:-]+", host) for host in peers):  # host names, IPv4 or IPv6 addresses
            return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": ";".join(peers)}
    if kind == "server":
        host, _, port = rest.rpartition(":")
        if host and port.isdigit() and 0 < int(port) < 65536:
            return {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DISCOVERY_SERVER": f"{host}:{port}"}
    raise ValueError(f"discovery must be one of localhost, subnet, peers:HOST[,HOST...], server:HOST:PORT; got {spec!r}")


def isolated_env(domain_id: int, discovery: str = "localhost") -> dict[str, str]:
    """Environment of a graph on ``domain_id`` that discovers only what ``discovery`` says
    (localhost: no other host and no network)."""
    env = {k: v for k, v in os.environ.items() if k not in DISCOVERY_VARIABLES}
    return env | {"ROS_DOMAIN_ID": str(domain_id)} | discovery_variables(discovery)


def init_ros(domain_id: int, context: rclpy.Context | None = None, discovery: str = "localhost") -> None:
    """rclpy for this process (the command's own driver node, or a probe's ``context``),
    discovering as its graph does."""
    for name in DISCOVERY_VARIABLES:
        os.environ.pop(name, None)
    os.environ.update(discovery_variables(discovery))
    rclpy.init(args=None, context=context, domain_id=domain_id)


def nodes_seen(domain_id: int, listen_s: float = DOMAIN_LISTEN_S) -> list[str]:
    """The ROS nodes (other than a probe of ours) that answer discovery on ``domain_id``
    on this host within ``listen_s``."""
    context = rclpy.Context()
    init_ros(domain_id, context)
    try:
        probe = rclpy.create_node("pickcell_domain_probe", context=context, enable_rosout=False, start_parameter_services=False)
        deadline = time.monotonic() + listen_s
        others: list[str] = []
        while not others and time.monotonic() < deadline:
            time.sleep(0.1)
            others = [f"{ns.rstrip('/')}/{name}" for name, ns in probe.get_node_names_and_namespaces() if name != probe.get_name()]
        probe.destroy_node()
        return others
    finally:
        context.try_shutdown()


def _tee(source: IO[bytes], log: IO) -> None:
    """Copy a node's stderr, as it comes, to ours and to its log file, until it closes."""
    ours = getattr(sys.stderr, "buffer", None)
    with source:
        while chunk := os.read(source.fileno(), 65536):
            os.write(log.fileno(), chunk)
            if ours is not None:
                ours.write(chunk)
                ours.flush()
            else:
                sys.stderr.write(chunk.decode(errors="replace"))


def repair_bags(folder: Path) -> list[Path]:
    """The bags a killed recorder left under ``folder``, repaired with the interface package's
    message types (pickcell_core.data.bags.repair_bags: originals kept beside them;
    ValueError, nothing changed, if one is not a killed recorder's bag)."""
    from ament_index_python.packages import get_package_share_directory

    from pickcell_core.data.bags import pickcell_typestore
    from pickcell_core.data.bags import repair_bags as repair

    return repair(folder, pickcell_typestore([Path(get_package_share_directory("pickcell_interfaces")) / "msg"]))


def choose_domain(requested: int | None) -> tuple[int, str]:
    """The ROS domain for a new graph and how it was chosen: ``requested`` (or the
    environment's ROS_DOMAIN_ID) as given; otherwise the first of 1 + pid % 100, 2 + ...
    (the ids 1-100: their ports stay below Linux's ephemeral range) on which no other node
    is seen. GraphError if every one is taken."""
    if requested is None and os.environ.get("ROS_DOMAIN_ID", "").isdigit():
        requested = int(os.environ["ROS_DOMAIN_ID"])
    if requested is not None:
        return requested, "as given"
    start = os.getpid() % 100
    for k in range(100):
        domain = 1 + (start + k) % 100
        if not nodes_seen(domain):
            return domain, f"free: no other node seen on it in {DOMAIN_LISTEN_S:.1f} s"
    raise GraphError("no free ROS domain among 1-100: every one has nodes on this host; pass --domain-id")


@dataclass
class NodeProcess:
    """One node running as its own process."""

    cell: int | None  # None: a node of the whole graph (trainer, discriminator)
    name: str
    namespace: str
    popen: subprocess.Popen
    log_path: Path
    args: list[str] = field(default_factory=list)  # what it was started with (beyond namespace and parameter file)
    console: bool = False
    restarts: int = 0  # times this node was started again after it died
    tee: threading.Thread | None = None  # console: copies its stderr to ours and to its log

    def describe(self) -> str:
        """'node of /cell_i'."""
        return self.name if self.cell is None else f"{self.name} of {self.namespace}"

    def log_tail(self, lines: int = 8) -> str:
        """The last lines the node wrote."""
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])

    def last_complaint(self) -> str:
        """The last WARN or ERROR line of the node's log (what it last refused: "kept the
        current weights: ...", a refused parameter ...), '' if none; at most 500 characters."""
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        found = [line.strip() for line in text.splitlines() if COMPLAINT.search(line)]
        return found[-1][:500] if found else ""


@dataclass
class Graph:
    """The processes of N cells."""

    cells: int
    actor: str  # the actor node's executable: expert or policy
    domain_id: int
    log_dir: Path
    node_args: dict[str, list[str]] = field(default_factory=dict)  # extra arguments by node, e.g. policy: -p checkpoint:=...
    record_dir: Path | None = None
    record_topics: list[str] | None = None
    processes: list[NodeProcess] = field(default_factory=list)
    restarts: int = 0  # a cell node that dies is started again up to this many times (0: a death ends the run)
    restarted: list[NodeProcess] = field(default_factory=list)  # started again since the driver last took them
    sim_time: bool = False  # every cell node runs on its cell's simulated clock (use_sim_time)
    discovery: str = "localhost"  # how its nodes find others (cli.support.DISCOVERY_HELP)
    host: str = ""  # cells in /<host>/cell_i, frames <host>/cell_i/... (unique across hosts); '': /cell_i
    managed: bool = False  # its MANAGED_NODES wait unconfigured (autostart false) for the command's lifecycle manager

    def __post_init__(self) -> None:
        if self.actor not in ACTORS:
            raise ValueError(f"a cell's actor is one of {ACTORS}, not {self.actor!r}")
        discovery_variables(self.discovery)  # ValueError if it is not a discovery spec
        cell_namespace(0, self.host)  # ValueError if it is no host name

    def namespace(self, cell: int) -> str:
        """The namespace of cell ``cell``: /cell_<cell> or /<host>/cell_<cell>."""
        return cell_namespace(cell, self.host)

    def start(self) -> None:
        """Start every node of every cell."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for cell in range(self.cells):
            for name in CELL_NODES:
                self.spawn(cell, name, [])
            if self.record_dir is not None:
                extra = ["-p", f"output_dir:={self.record_dir / f'cell_{cell}'}"]
                if self.record_topics:
                    extra += ["-p", "topics:=[" + ",".join(self.record_topics) + "]"]
                self.spawn(cell, RECORDER, extra)
            self.spawn(cell, self.actor, [])

    def spawn(self, cell: int | None, name: str, args: list[str], console: bool = False, restarts: int = 0) -> NodeProcess:
        """Start one node process in /cell_<cell> (None: the root namespace) with its
        parameter file, /clock remapped to the cell's clock (its executor's), a cell's frames
        prefixed cell_<cell>/ (FRAMED_NODES); its output goes
        to a log file (appended to after a restart), its stderr also to ours if ``console``."""
        exe = Path(sys.executable).with_name(name)
        params = params_dir() / f"{name}.yaml"
        namespace = "/" if cell is None else self.namespace(cell)
        cmd = [str(exe), "--ros-args", "-r", f"__ns:={namespace}", "-r", "/clock:=clock", "--params-file", str(params)]
        if cell is not None:  # the cell's frames are its own on a shared /tf; its nodes on its clock, if asked
            cmd += ["-p", f"frame_prefix:={namespace[1:]}/"] if name in FRAMED_NODES else []
            cmd += ["-p", "use_sim_time:=true"] if self.sim_time else []
            cmd += ["-p", "autostart:=false"] if self.managed and name in MANAGED_NODES else []
        cmd += [*args, *self.node_args.get(name, [])]
        log_path = self.log_dir / (f"{name}.log" if cell is None else f"{namespace[1:].replace('/', '_')}_{name}.log")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = log_path.open("a" if restarts else "w")
        stderr = subprocess.PIPE if console else subprocess.STDOUT
        env = isolated_env(self.domain_id, self.discovery) | {SUPERVISOR_PID: str(os.getpid())}  # (runtime.die_with_supervisor)
        popen = subprocess.Popen(cmd, env=env, stdout=log, stderr=stderr, start_new_session=True)
        tee = threading.Thread(target=_tee, args=(popen.stderr, log), daemon=True) if console else None
        if tee is not None:
            tee.start()
        proc = NodeProcess(cell, name, namespace, popen, log_path, args, console, restarts, tee)
        self.processes.append(proc)
        return proc

    def check(self, but: NodeProcess | None = None) -> None:
        """Start a dead cell node again (after 2^k s, k = its restarts so far) while it has
        restarts left, noting it in ``restarted`` (a recorder's open bag is repaired first);
        otherwise GraphError naming the first node (other than ``but``) that has exited."""
        for proc in list(self.processes):
            code = None if proc is but else proc.popen.poll()
            if code is None:
                continue
            if proc.cell is None or proc.restarts >= self.restarts:
                tried = f" (started again {proc.restarts} times)" if proc.restarts else ""
                refused = proc.last_complaint()
                last = f"; the last it refused or warned of: {refused}" if refused else ""
                raise GraphError(f"node {proc.describe()} exited with code {code}{tried}{last}\n{proc.log_tail()}")
            time.sleep(2.0**proc.restarts)
            self.processes.remove(proc)
            if proc.name == RECORDER and self.record_dir is not None:  # the bag it had open, marked incomplete
                self.repair_recorded(self.record_dir / f"cell_{proc.cell}")
            again = self.spawn(proc.cell, proc.name, proc.args, proc.console, proc.restarts + 1)
            self.restarted.append(again)
            note = f"restarted {proc.describe()} (exit code {code}; restart {again.restarts} of {self.restarts})"
            print(note, file=sys.stderr, flush=True)

    @staticmethod
    def repair_recorded(folder: Path) -> None:
        """Repair the bags a killed recorder left in ``folder``, saying so (stderr); what is
        not a killed recorder's bag is left alone, with a warning."""
        if not folder.is_dir():
            return
        try:
            repaired = repair_bags(folder)
        except ValueError as err:
            print(f"warning: bags under {folder} not repaired: {err}", file=sys.stderr, flush=True)
            return
        for bag in repaired:
            print(f"repaired {bag} (its recorder was killed); the original is kept beside it", file=sys.stderr, flush=True)

    def take_restarted(self, name: str, cell: int | None = None) -> list[NodeProcess]:
        """The nodes ``name`` (of ``cell``, or of any) started again since they were last taken."""
        taken = [p for p in self.restarted if p.name == name and cell in (None, p.cell)]
        self.restarted = [p for p in self.restarted if p not in taken]
        return taken

    def managed_names(self, procs: list[NodeProcess] | None = None) -> list[str]:
        """The full names of the managed nodes among ``procs`` (default: every node), in start order."""
        return [f"{p.namespace.rstrip('/')}/{p.name}" for p in (self.processes if procs is None else procs) if p.name in MANAGED_NODES]

    def find(self, cell: int, name: str) -> NodeProcess:
        """The process of a node."""
        return next(p for p in self.processes if p.cell == cell and p.name == name)

    def stop(self) -> None:
        """SIGINT every node, then SIGTERM, then SIGKILL what is left."""
        for sig, grace in ((signal.SIGINT, STOP_GRACE_S), (signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, STOP_GRACE_S)):
            alive = [p for p in self.processes if p.popen.poll() is None]
            for p in alive:
                p.popen.send_signal(sig)
            deadline = time.monotonic() + grace
            for p in alive:
                try:
                    p.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for p in self.processes:  # what a console node wrote last reaches its log and our stderr
            if p.tee is not None:
                p.tee.join(timeout=STOP_GRACE_S)
