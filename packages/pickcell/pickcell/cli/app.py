"""The pickcell command line: the cell in-process, the node graph, training and evaluation."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from pickcell.cli.choices import Actor, Failure, Mode, Pace, Policy, RenderPath
from pickcell.cli.learning import evaluate, train_app
from pickcell.cli.support import OBS_SIZES, Discovery, DomainId, Restarts, WeightsKey
from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX

SimTime = Annotated[
    bool, typer.Option("--sim-time", help="Every cell node on its cell's simulated clock (use_sim_time; stamps in simulated time).")
]
FAILURE_HELP = "What a failed attempt does: discard (takes the last-generated parcel away, as the paper's code) or keep."
app = typer.Typer(
    add_completion=False, no_args_is_help=True, rich_markup_mode=None, help="pickcell: learning sequential picking from pixels."
)
app.add_typer(train_app, name="train")
app.command("eval")(evaluate)


@app.callback()
def _root() -> None:
    """pickcell: learning sequential picking from pixels."""


@app.command()
def episode(
    policy: Annotated[Policy, typer.Option(help="Who chooses the picks.")] = Policy.expert,
    seed: Annotated[int, typer.Option(min=0, help="Episode seed: fixes the wall (colours, offsets) and so the episode.")] = 0,
    mode: Annotated[Mode, typer.Option(help="side: side picks only; side_top: top picks below z = 0.5 m.")] = Mode.side,
    obs_size: Annotated[int, typer.Option("--obs-size", **OBS_SIZES, help="Observation side in pixels.")] = DEFAULT_OBS_SIZE_PX,
    render_path: Annotated[RenderPath, typer.Option(help="Camera render path.")] = RenderPath.fast,
    failure: Annotated[Failure, typer.Option(help=FAILURE_HELP)] = Failure.discard,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a summary line.")] = False,
    save_frames: Annotated[Path | None, typer.Option(help="Write the first and last camera frame as PNG files here.")] = None,
) -> None:
    """Run one episode (up to 42 attempts) in-process and print its summary."""
    import cv2

    from pickcell_core.episode import run_episode
    from pickcell_core.sim.cell import PickingCell

    frames = {}  # first and last

    def keep(frame) -> None:
        frames.setdefault("first", frame)
        frames["last"] = frame

    cell = PickingCell(obs_size, render_path.value)
    try:
        summary = run_episode(cell, policy.value, seed, mode.value, on_frame=keep if save_frames else None, failure=failure.value)
    finally:
        cell.close()
    if save_frames:
        save_frames.mkdir(parents=True, exist_ok=True)
        for name, frame in frames.items():
            path = save_frames / f"{name}.png"
            cv2.imwrite(str(path), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
            summary.setdefault("frames", []).append(str(path))
    if as_json:
        typer.echo(json.dumps(summary))
        return
    outcomes = ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v)
    typer.echo(
        f"{policy.value} policy, seed {seed}, mode {mode.value}: picked {summary['picked']} of 42 parcels "
        f"in {summary['attempts']} attempts ({outcomes}); return {summary['return']:.3f}; "
        f"{summary['wall_s']:.2f} s wall, {summary['sim_steps_per_pick']:.0f} sim steps per pick"
    )
    for path in summary.get("frames", []):
        typer.echo(f"wrote {path}")


def _graph_args(cells: int, domain_id: int | None, log_dir: Path, restarts: int) -> dict:
    from pickcell.cli.support import graph_domain

    return {"cells": cells, "domain_id": graph_domain(domain_id), "log_dir": log_dir, "restarts": restarts}


@app.command()
def up(
    cells: Annotated[int, typer.Option(min=1, max=16, help="Cells side by side, each with its own world (/cell_0 ...).")] = 1,
    policy: Annotated[Actor, typer.Option(help="The actor node of each cell: the scripted expert or the learned policy.")] = Actor.expert,
    checkpoint: Annotated[Path | None, typer.Option(help="learned: the bc/dql/ursfo/bco checkpoint the policy node acts with.")] = None,
    episodes: Annotated[int, typer.Option(min=1, help="Episodes per cell.")] = 1,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the first episode; cell c of episode e gets seed + e * cells + c.")] = 0,
    mode: Annotated[Mode, typer.Option(help="side: side picks only; side_top: top picks below z = 0.5 m.")] = Mode.side,
    failure: Annotated[Failure, typer.Option(help=FAILURE_HELP)] = Failure.discard,
    record: Annotated[Path | None, typer.Option(help="Record each cell's episodes as rosbag2 (MCAP) folders here.")] = None,
    sim_time: SimTime = False,
    domain_id: DomainId = None,
    restarts: Restarts = 3,
    log_dir: Annotated[Path, typer.Option(help="Where each node's output goes.")] = Path("runs/up"),
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object per episode and cell.")] = False,
) -> None:
    """Start every node of the cell(s) as its own process, run episodes, stop cleanly."""
    from pickcell.cli.support import graph_errors, usable_checkpoint
    from pickcell.graph import bringup, processes

    if (policy is Actor.learned) != (checkpoint is not None):
        typer.echo("error: --checkpoint goes with --policy learned, and --policy learned needs it", err=True)
        raise typer.Exit(2)
    if checkpoint is not None:
        usable_checkpoint(checkpoint, DEFAULT_OBS_SIZE_PX)
    node_args = {"executor": ["-p", f"failure:={failure.value}"]}
    if checkpoint is not None:
        node_args["policy"] = ["-p", f"checkpoint:={checkpoint.resolve()}"]
    graph = processes.Graph(
        actor=policy.node, node_args=node_args, record_dir=record, sim_time=sim_time, **_graph_args(cells, domain_id, log_dir, restarts)
    )

    def report(s: dict) -> None:
        if as_json:
            typer.echo(json.dumps(s))
        else:
            typer.echo(f"cell {s['cell']} seed {s['seed']}: picked {s['picked']} of 42 in {s['attempts']} attempts, {s['wall_s']:.2f} s")

    with graph_errors():
        bringup.run(graph, episodes, seed, mode.value, DEFAULT_OBS_SIZE_PX, report)


@app.command("record-expert")
def record_expert(
    episodes: Annotated[int, typer.Option(min=1, help="Expert episodes to record.")] = 1,
    out: Annotated[Path, typer.Option(help="Folder for the episode bags (rosbag2, MCAP).")] = Path("bags/expert"),
    seed: Annotated[int, typer.Option(min=0, help="Seed of the first episode.")] = 0,
    mode: Annotated[Mode, typer.Option(help="Pick mode.")] = Mode.side,
    failure: Annotated[Failure, typer.Option(help=FAILURE_HELP)] = Failure.discard,
    obs_size: Annotated[int, typer.Option(**OBS_SIZES, help="Observation side, px (a multiple of 8).")] = DEFAULT_OBS_SIZE_PX,
    record_all: Annotated[
        bool,
        typer.Option("--record-all", help="Also record joint_states, tf, tf_static, robot_description, clock (for Foxglove, RViz)."),
    ] = False,
    sim_time: SimTime = False,
    domain_id: DomainId = None,
    restarts: Restarts = 3,
    log_dir: Annotated[Path, typer.Option(help="Where each node's output goes.")] = Path("runs/record-expert"),
) -> None:
    """Record expert episodes (observations, pick points, results) as bags, with a progress bar."""
    from tqdm import tqdm

    from pickcell.cli.support import graph_errors, writable_folder
    from pickcell.graph import bringup, processes

    writable_folder(out, "--out")
    size = ["-p", f"obs_size:={obs_size}"]
    from pickcell.recorder_node import RECORDED_TOPICS, VIEWER_TOPICS

    graph = processes.Graph(
        actor="expert",
        record_dir=out,
        record_topics=[*RECORDED_TOPICS, *VIEWER_TOPICS] if record_all else None,
        sim_time=sim_time,
        node_args={"camera": size, "executor": ["-p", f"failure:={failure.value}"]},
        **_graph_args(1, domain_id, log_dir, restarts),
    )
    picked = []
    with tqdm(total=episodes * 42, unit="pick", desc="recording expert") as bar, graph_errors():
        on_summary = lambda s: picked.append(s["picked"])  # noqa: E731
        bringup.run(graph, episodes, seed, mode.value, obs_size, on_summary, on_result=lambda c, r: bar.update())
    typer.echo(f"recorded {episodes} episodes ({sum(picked)} parcels picked) under {out / 'cell_0'}")


@app.command("cells")
def serve_cells(
    count: Annotated[int, typer.Option(min=1, max=16, help="Cells to start on this host, each with its own world.")] = 1,
    host: Annotated[
        str | None, typer.Option(help="Their name: namespaces /<host>/cell_i, frames <host>/cell_i/... (default: this machine's name).")
    ] = None,
    obs_size: Annotated[int, typer.Option(**OBS_SIZES, help="Observation side, px: the trainer's.")] = DEFAULT_OBS_SIZE_PX,
    failure: Annotated[Failure, typer.Option(help=FAILURE_HELP)] = Failure.discard,
    style_reward: Annotated[bool, typer.Option(help="ursfo: the reward nodes ask the trainer's discriminator for the style term.")] = False,
    compressed: Annotated[
        bool, typer.Option(help="The cameras also send PNG frames (pickcell train --image-transport compressed).")
    ] = False,
    domain_id: DomainId = None,
    discovery: Discovery = "localhost",
    restarts: Restarts = 3,
    weights_key: WeightsKey = None,
    log_dir: Annotated[Path, typer.Option(help="Where each node's output goes.")] = Path("runs/cells"),
) -> None:
    """Start cells (executor, camera, reward, policy) that serve a trainer elsewhere
    (`pickcell train ... --remote-cells N`): the policies act once its weights come over DDS.
    Runs until Ctrl-C."""
    import socket

    from pickcell.cell_nodes import host_name
    from pickcell.cli.support import graph_domain, graph_errors
    from pickcell.graph import bringup, processes

    name = host if host is not None else host_name(socket.gethostname())
    domain = graph_domain(domain_id, discovery)
    try:
        graph = processes.Graph(
            cells=count, actor="policy", domain_id=domain, log_dir=log_dir, restarts=restarts, discovery=discovery, host=name
        )
    except ValueError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(2) from err
    graph.node_args = bringup.training_cell_args(obs_size, failure.value, style_reward, compressed)
    graph.node_args["policy"] = ["-p", "await_weights:=true", *(["-p", f"weights_key:={weights_key}"] if weights_key else [])]
    names = ", ".join(graph.namespace(c) for c in range(count))

    def ready() -> None:
        typer.echo(f"serving {names} on ROS domain {domain} (discovery {discovery}); Ctrl-C stops them", err=True)

    with graph_errors("stopped"):
        bringup.serve(graph, ready)


@app.command("discovery-server")
def discovery_server(
    address: Annotated[str, typer.Option(help="Address to listen on (0.0.0.0: every interface).")] = "0.0.0.0",
    port: Annotated[int, typer.Option(min=1, max=65535, help="UDP port (Fast DDS default 11811).")] = 11811,
    server_id: Annotated[int, typer.Option(min=0, max=255, help="Its index in ROS_DISCOVERY_SERVER.")] = 0,
) -> None:
    """Run a Fast DDS discovery server (what `fastdds discovery` runs on a ROS install), for
    --discovery server:HOST:PORT on every host of a graph. Runs until Ctrl-C."""
    import os
    import sys

    exe = Path(sys.executable).with_name("fast-discovery-server")
    prefix = Path(sys.prefix)
    libs = [prefix / "lib", *sorted(prefix.glob("lib/python3*/site-packages/ros_fastrtps.libs"))]
    env = os.environ | {"LD_LIBRARY_PATH": os.pathsep.join([*map(str, libs), os.environ.get("LD_LIBRARY_PATH", "")])}
    if not exe.exists():
        typer.echo(f"error: {exe} is not installed (on a ROS install: fastdds discovery -i {server_id} -l {address} -p {port})", err=True)
        raise typer.Exit(1)
    os.execve(exe, [str(exe), "-i", str(server_id), "-l", address, "-p", str(port)], env)


@app.command()
def status(
    domain_id: DomainId = None,
    discovery: Discovery = "localhost",
    listen_s: Annotated[
        float, typer.Option(min=1.0, max=60.0, help="How long to listen, s (each node reports once a second; DDS matches in a few).")
    ] = 6.0,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per node instead of the table.")] = False,
) -> None:
    """The health of a running graph, node by node, from /diagnostics: level (OK, WARN: a
    refusal in the last 10 s, ERROR), message, rates, refusals. Exit 1 unless some node
    reports and every one that does is OK."""

    from pickcell.graph.status import healthy, read_health

    domain = _running_graph(domain_id, "the domain its command printed")
    nodes = read_health(domain, discovery, listen_s)
    for n in nodes:
        if as_json:
            typer.echo(json.dumps({"node": n.name, "level": n.level_name, "message": n.message, "values": n.values}))
        else:
            typer.echo(f"{n.name:<28} {n.level_name:<14} {n.message[:70]:<70} {n.summary()}")
    if not nodes:
        typer.echo(f"no node on ROS domain {domain} (discovery {discovery})", err=True)
    raise typer.Exit(0 if healthy(nodes) else 1)


@app.command()
def play(
    bag: Annotated[Path, typer.Argument(help="An episode bag (rosbag2 folder) recorded by pickcell (up --record, record-expert).")],
    domain_id: Annotated[
        int | None, typer.Option(min=0, max=232, help="ROS_DOMAIN_ID of the graph to play into (default: $ROS_DOMAIN_ID; one is needed).")
    ] = None,
    discovery: Discovery = "localhost",
    namespace: Annotated[str, typer.Option(help="The cell namespace to publish in (the policy's).")] = "/cell_0",
    pace: Annotated[
        Pace, typer.Option(help="recorded: the recorded gaps / --rate; consumer: each frame once the policy answered the last.")
    ] = Pace.recorded,
    rate: Annotated[float, typer.Option(min=0.01, max=1000.0, help="recorded pace: speed factor.")] = 1.0,
) -> None:
    """Publish a recorded episode's camera topics, camera_info, tf_static and episode events
    as its cell did (the play node), for a policy acting with no simulator:
    `ros2 run pickcell policy --ros-args -r __ns:=/cell_0 -p checkpoint:=CKPT -p camera_node:=play
    -p executor_node:=play -p send_goals:=false`."""

    domain = _running_graph(domain_id, "the domain of the policy that is to see the frames")
    if not (bag / "metadata.yaml").is_file():
        typer.echo(f"error: {bag} is not a bag folder (no metadata.yaml)", err=True)
        raise typer.Exit(2)
    args = ["-r", f"__ns:={namespace}", "-p", f"bag:={bag.resolve()}", "-p", f"pace:={pace.value}", "-p", f"rate:={rate}"]
    _exec_node("play", args, domain, discovery)


@app.command()
def view(
    domain_id: Annotated[
        int | None, typer.Option(min=0, max=232, help="ROS_DOMAIN_ID of the graph to show (default: $ROS_DOMAIN_ID; one is needed).")
    ] = None,
    discovery: Discovery = "localhost",
    host: Annotated[str, typer.Option(help="Address to serve on (127.0.0.1: this host only; 0.0.0.0: every interface).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port (Foxglove's default 8765; 0: any free one).")] = 8765,
) -> None:
    """Serve a running graph over the Foxglove WebSocket protocol (the view node; foxglove_bridge's
    role): open Foxglove, connect to ws://HOST:PORT, and import docs/foxglove_layout.json."""
    domain = _running_graph(domain_id, "the domain its command printed")
    _exec_node("view", ["-p", f"host:={host}", "-p", f"port:={port}"], domain, discovery)


def _running_graph(domain_id: int | None, which: str) -> int:
    """The ROS domain of a running graph: --domain-id, else $ROS_DOMAIN_ID; exit 2 without either."""
    import os

    if domain_id is not None:
        return domain_id
    if not os.environ.get("ROS_DOMAIN_ID", "").isdigit():
        typer.echo(f"error: which graph? give --domain-id (or ROS_DOMAIN_ID): {which}", err=True)
        raise typer.Exit(2)
    return int(os.environ["ROS_DOMAIN_ID"])


def _exec_node(name: str, ros_args: list[str], domain: int, discovery: str) -> None:
    """Become node ``name`` (its executable beside this one) on ``domain``."""
    import os
    import sys

    from pickcell.graph.processes import isolated_env

    exe = Path(sys.executable).with_name(name)
    os.execve(exe, [str(exe), "--ros-args", *ros_args], isolated_env(domain, discovery))


bag_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None, help="Episode bags: repair what a killed recorder left.")
app.add_typer(bag_app, name="bag")


@bag_app.command("repair")
def bag_repair(
    path: Annotated[Path, typer.Argument(help="A bag directory without metadata.yaml, or a folder of episode bags.")],
) -> None:
    """Rebuild metadata.yaml of bags whose recorder was killed (as `ros2 bag reindex`), from
    the whole messages of their MCAP files; a bag without its episode's end is marked incomplete.
    Only a killed recorder's bag (one MCAP file, nothing else) is touched, and its original is
    kept beside the repaired one as <name>.orig; anything else is refused, nothing changed."""
    from pickcell.graph.processes import repair_bags

    if path.is_symlink() or not path.is_dir():
        typer.echo(f"error: {path} is not a directory (or is a symbolic link)", err=True)
        raise typer.Exit(2)
    try:
        repaired = repair_bags(path)
    except ValueError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(1) from err
    if not repaired:
        typer.echo(f"nothing to repair under {path}: every bag has its metadata.yaml")
    for bag in repaired:
        typer.echo(f"repaired {bag} (the original is kept beside it, as a <name>.orig folder)")


def main() -> None:
    """Console-script entry point."""
    app()
