"""The learned pick policy: Q-map network(s) and how they choose a pixel.

Shared by every algorithm (BC's logits and DQL's Q values are both one value per
pixel) and by the `policy` node. A policy holds one network (BC, Double DQN) or two (the
clipped double-Q critics: the value of a pixel is the smaller of the two). Greedy = the
arg-max pixel; exploring = with probability epsilon a uniformly random pixel, else, at a
temperature T > 0, a pixel drawn from softmax(Q / T) (Boltzmann, as the paper's public
code explores), else the arg-max (epsilon-greedy). Each choice takes an optional (H, W)
bool mask (learning/mask.py: the pixels whose point is inside the workspace) and then
chooses among its True pixels only.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import torch

from pickcell_core.learning import checkpoint
from pickcell_core.learning.qmap import MAX_WIDTH, MIN_WIDTH, QMapNet, tensor_shapes, to_input

ALGORITHMS = ("bc", "dql", "ursfo", "bco")
NETWORK = "resnet43_8s"
IN_CHANNELS = 3  # the policy acts on RGB frames
FLOAT32_BYTES = 4


class QMapPolicy:
    """Q-map network(s) on a device, acting on uint8 RGB observations."""

    def __init__(self, net: QMapNet, device: torch.device, second: QMapNet | None = None) -> None:
        self.nets = [net.to(device)] + ([] if second is None else [second.to(device)])
        self.device = device

    @property
    def net(self) -> QMapNet:
        """The first (or only) network."""
        return self.nets[0]

    @classmethod
    def from_checkpoint(cls, path: Path, device: torch.device, width: float | None = None) -> QMapPolicy:
        """The policy of a bc/dql/ursfo/bco checkpoint (its ``qnet.`` tensors)."""
        return cls.from_state(*checkpoint.load(path, device), device, path, width)

    @classmethod
    def from_state(cls, tensors: dict, meta: dict, device: torch.device, source: Path | str, width: float | None = None) -> QMapPolicy:
        """The policy of a checkpoint's tensors and metadata, read from ``source``."""
        nets = []
        with checkpoint.restoring(source):
            shape = meta.get("network", {})
            for prefix in ("qnet.", "qnet2."):
                state = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
                if state:
                    net = QMapNet(shape.get("width", 1.0) if width is None else width, shape.get("in_channels", 3))
                    checkpoint.check_compatible(meta, ALGORITHMS, net.shape())
                    net.load_state_dict(state)
                    nets.append(net)
        if not nets:
            raise checkpoint.CheckpointMismatchError(f"{source} holds no Q network (no qnet. tensors)")
        policy = cls(*nets[:1], device, *nets[1:])
        policy.meta = meta
        return policy

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(H, W) values of one (H, W, 3) uint8 observation (the smaller of two critics')."""
        x = to_input(torch.as_tensor(np.array(obs, dtype=np.uint8), device=self.device).unsqueeze(0))  # a copy: obs may be read-only
        with torch.no_grad():
            q = torch.stack([net(x)[0] for net in self.nets]).amin(0)
        return q.float().cpu().numpy()

    def act(
        self,
        obs: np.ndarray,
        epsilon: float = 0.0,
        rng: np.random.Generator | None = None,
        temperature: float = 0.0,
        mask: np.ndarray | None = None,
    ) -> tuple[int, int]:
        """The pick pixel (row, col): see ``choose_pixel``; greedy by default."""
        if (epsilon > 0.0 or temperature > 0.0) and rng is None:
            raise ValueError("an exploring act needs a random generator")
        mask = usable_mask(mask, obs.shape[:2])
        if epsilon > 0.0 and rng.random() < epsilon:
            return random_pixel(obs.shape[:2], rng, mask)
        return choose_pixel(self.q_values(obs), 0.0, temperature, rng, mask)


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_meta(meta: dict) -> None:
    """CheckpointReadError naming the first field of a policy checkpoint's metadata (a JSON
    object from a peer) that is missing, of the wrong type or out of range: a bc/dql/ursfo/bco
    algorithm, a step >= 0, a resnet43_8s network of a trainer's width on RGB input, an
    integer obs_size if any. Nothing is built or allocated."""
    problem = ""
    network = meta.get("network")
    if meta.get("algorithm") not in ALGORITHMS:
        problem = f"algorithm {str(meta.get('algorithm'))[:40]!r} is none of {', '.join(ALGORITHMS)}"
    elif not _is_int(meta.get("step")) or meta["step"] < 0:
        problem = f"step {str(meta.get('step'))[:40]} is not an integer >= 0"
    elif not isinstance(network, dict) or network.get("network") != NETWORK:
        problem = f"network is not a {NETWORK} (an object with network, width, in_channels)"
    elif not isinstance(network.get("width"), int | float) or isinstance(network["width"], bool):
        problem = f"network width {str(network.get('width'))[:40]} is not a number"
    elif not (math.isfinite(network["width"]) and MIN_WIDTH <= network["width"] <= MAX_WIDTH):
        problem = f"network width {network['width']} is outside the trainers' {MIN_WIDTH}..{MAX_WIDTH}"
    elif network.get("in_channels") != IN_CHANNELS or not _is_int(network["in_channels"]):
        problem = f"network in_channels {str(network.get('in_channels'))[:40]} is not {IN_CHANNELS} (RGB)"
    elif "obs_size" in meta and not _is_int(meta["obs_size"]):
        problem = f"obs_size {str(meta['obs_size'])[:40]} is not an integer"
    if problem:
        raise checkpoint.CheckpointReadError(f"metadata: {problem}")


def network_bytes(width: float) -> int:
    """The bytes of one float32 Q network of ``width`` on RGB input."""
    return FLOAT32_BYTES * sum(math.prod(shape) for shape in tensor_shapes(float(width), IN_CHANNELS).values())


def check_header(width: float, header: dict[str, dict]) -> None:
    """CheckpointReadError unless a safetensors header (checkpoint.read_header) lists the Q
    network(s) of ``width`` on RGB input: every ``qnet.`` (and, if any, ``qnet2.``) tensor,
    float32, of its shape. Read before any tensor is."""
    shapes = tensor_shapes(float(width), IN_CHANNELS)
    for prefix in ("qnet.", "qnet2."):
        entries = {name[len(prefix) :]: entry for name, entry in header.items() if name.startswith(prefix)}
        if not entries and prefix == "qnet2.":
            continue
        if set(entries) != set(shapes):
            odd = sorted(set(entries) ^ set(shapes))[:3]
            raise checkpoint.CheckpointReadError(f"its {prefix} tensors are not those of a width-{width} network: {odd}")
        for name, entry in entries.items():
            if entry.get("dtype") != "F32" or entry.get("shape") != list(shapes[name]):
                raise checkpoint.CheckpointReadError(
                    f"tensor {prefix}{name} is {str(entry.get('dtype'))[:8]} {str(entry.get('shape'))[:60]}, "
                    f"the network's is F32 {list(shapes[name])}"
                )


def usable_mask(mask: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray | None:
    """``mask`` if it has a True pixel, None (no mask) if it is None or has none; ValueError
    unless it is a bool array of ``shape``.

    A mask with no True pixel (a real camera that sees nothing valid: all depth missing, the
    wall out of range) leaves the choice unmasked rather than failing: the policy node must
    still answer, and the cell then refuses the pick as out_of_workspace, which is the honest
    outcome, counted like any other. The authors' public code does the same (its exploration
    falls back to every pixel, its +200 on valid logits adds nothing)."""
    if mask is None:
        return None
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != tuple(shape):
        kind = f"{mask.dtype} {mask.shape}" if isinstance(mask, np.ndarray) else type(mask).__name__
        raise ValueError(f"mask must be a bool array of shape {tuple(shape)}, got {kind}")
    return mask if mask.any() else None


def choose_pixel(
    q: np.ndarray, epsilon: float, temperature: float, rng: np.random.Generator | None, mask: np.ndarray | None = None
) -> tuple[int, int]:
    """A pixel of the (H, W) map ``q``: with probability ``epsilon`` uniformly random, else
    drawn from softmax(q / temperature) if ``temperature`` > 0, else the arg-max. With a
    ``mask`` (bool, H x W), each of the three chooses among the mask's True pixels only (a
    hard mask: the others have probability 0); a mask without a True pixel is ignored
    (``usable_mask``). Without a mask the choice is the unmasked one, draw for draw; a mask
    True everywhere gives the same Boltzmann and greedy pixels too (its random pixel is drawn
    differently: one flat index)."""
    mask = usable_mask(mask, q.shape)
    if epsilon > 0.0 and rng.random() < epsilon:
        return random_pixel(q.shape, rng, mask)
    if temperature > 0.0:
        allowed = np.arange(q.size) if mask is None else np.flatnonzero(mask)
        logits = q.astype(np.float64).ravel()[allowed] / temperature
        p = np.exp(logits - logits.max())
        index = int(allowed[rng.choice(p.size, p=p / p.sum())])
        row, col = np.unravel_index(index, q.shape)
        return int(row), int(col)
    return greedy_pixel(q, mask)


def random_pixel(shape: tuple[int, int], rng: np.random.Generator, mask: np.ndarray | None = None) -> tuple[int, int]:
    """A uniformly random (row, col) of an image of ``shape`` (of the True pixels of ``mask``, if it has any)."""
    mask = usable_mask(mask, shape)
    if mask is None:
        return int(rng.integers(shape[0])), int(rng.integers(shape[1]))
    allowed = np.flatnonzero(mask)
    row, col = np.unravel_index(int(allowed[rng.integers(allowed.size)]), mask.shape)
    return int(row), int(col)


def greedy_pixel(q: np.ndarray, mask: np.ndarray | None = None) -> tuple[int, int]:
    """(row, col) of the largest value of an (H, W) map (among the True pixels of ``mask``, if it has any)."""
    mask = usable_mask(mask, q.shape)
    index = int(np.argmax(q)) if mask is None else int(np.flatnonzero(mask)[np.argmax(q[mask])])
    row, col = np.unravel_index(index, q.shape)
    return int(row), int(col)


def heat_image(q: np.ndarray) -> np.ndarray:
    """An (H, W) value map as an (H, W, 3) uint8 RGB image (jet colour map, min..max)."""
    span = float(q.max() - q.min())
    scaled = np.zeros(q.shape, np.uint8) if span == 0.0 else ((q - q.min()) / span * 255.0).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_JET), cv2.COLOR_BGR2RGB)
