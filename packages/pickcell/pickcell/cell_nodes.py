"""The nodes of a cell, named once: ``pickcell up`` (bringup), the launch file and
docker/compose.yaml (checked against this by a test) start these, and the launch file's
refusal and respawn budget."""

from pathlib import Path

import yaml

CELL_NODES = ("executor", "camera", "reward")  # in every cell's namespace
ACTORS = ("expert", "policy")  # one of them per cell: the scripted expert or the learned policy
RECORDER = "recorder"  # per cell, when its episodes are recorded
VIEWER = "view"  # the graph over the Foxglove WebSocket protocol (pickcell view), once per graph
PLAYER = "play"  # a recorded episode bag published as its cell did (pickcell play), in place of camera and executor
GRAPH_NODES = ("trainer", "discriminator")  # once per graph (root namespace), while training
IMAGE_TRANSPORTS = ("raw", "compressed")  # how the trainer takes colour frames: Image, or the camera's PNG CompressedImage
FRAMED_NODES = ("executor", "camera", "expert", "policy")  # they send frame ids: a cell's are prefixed cell_i/ (parameter frame_prefix)
MANAGED_NODES = ("executor", *ACTORS)  # lifecycle nodes: the commands that start a graph bring them to active
RESPAWNS = 3  # the launch file starts a dead node again this many times, as `pickcell up --restarts` does by default


def cell_namespace(cell: int, host: str = "") -> str:
    """A cell's namespace: /cell_<cell>, or /<host>/cell_<cell> for cells serving a trainer
    on another host (unique across hosts; its frames are <host>/cell_<cell>/...). ValueError
    if ``host`` is not a ROS name token (letters, digits, _; not starting with a digit)."""
    if host and not (host[0].isalpha() and host.isascii() and host.replace("_", "a").isalnum()):
        raise ValueError(f"a cell host name is letters, digits and _, starting with a letter; got {host!r}")
    return f"/{host}/cell_{cell}" if host else f"/cell_{cell}"


def host_name(name: str) -> str:
    """``name`` (e.g. this machine's host name) as a ROS name token: lower case, every
    other character than a letter or digit as _, a leading digit behind h."""
    token = "".join(ch if ch.isascii() and ch.isalnum() else "_" for ch in name.lower()).strip("_") or "host"
    return token if token[0].isalpha() else f"h{token}"


def launch_refusal(actor: str, checkpoint: str, await_weights: str) -> str:
    """Why the launch file refuses its arguments before any node starts ('' if it does not):
    actor:=policy needs the path of an existing checkpoint or await_weights:=true (weights over
    DDS); else its policy node would exit 2 at every start, and be respawned to no end."""
    if actor != "policy":
        return ""
    if checkpoint:
        path = Path(checkpoint).expanduser()
        found = path.is_file() or path.with_suffix(".safetensors").is_file()
        return "" if found else f"actor:=policy checkpoint:={checkpoint}: no such checkpoint file"
    try:
        awaits = yaml.safe_load(await_weights) is True
    except yaml.YAMLError:
        awaits = False
    if awaits:
        return ""
    return (
        "actor:=policy needs checkpoint:=PATH (a bc/dql/ursfo/bco .safetensors checkpoint) or await_weights:=true "
        "(a cell serving `pickcell train --remote-cells`: its weights come over DDS)"
    )
