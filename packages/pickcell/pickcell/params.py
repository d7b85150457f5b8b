"""Declared parameters: one table per node, each with a description and a range.

A node declares every parameter it has through ``declare_all``; a value out of range
or of the wrong type, or a parameter the node does not have, stops the node with a
message that names it (``ParameterError``), as a misconfigured node on a cell should.
A parameter the node applies while it runs is declared ``runtime`` (the node's on-set
callback applies it); every other one is read-only, so ``ros2 param set`` refuses it
instead of answering "successful" and changing nothing. ``use_sim_time`` (declared by
rclpy on every node) is read-only too: set at run time it would switch a node's clock
between wall and simulated time under its stamps; under it, the node's clock follows its
cell's clock (``cell_clock.CellClock``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.time_source import USE_SIM_TIME_NAME

from pickcell.cell_clock import CLOCK_TICKS, CellClock

BUILTIN = {USE_SIM_TIME_NAME}
T = TypeVar("T")


class ParameterError(ValueError):
    """A node's parameters are not acceptable; the message names the parameter."""


@dataclass(frozen=True)
class Param:
    """One declared parameter."""

    name: str
    default: object
    description: str
    low: float | None = None  # inclusive range for numbers
    high: float | None = None
    choices: tuple[str, ...] = ()  # allowed values for strings
    runtime: bool = False  # the node applies a new value while it runs (else: read-only, fixed at start-up)

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor (description, range, constraints, read-only) of this parameter."""
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=not self.runtime)
        if isinstance(self.default, bool):
            return d
        if isinstance(self.default, int) and self.low is not None:
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)]
        elif isinstance(self.default, float) and self.low is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)]
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        return d


def declare_all(node: Node, params: tuple[Param, ...], clock_ticks: int = CLOCK_TICKS) -> dict[str, object]:
    """Declare ``params`` on ``node`` and return their values; ParameterError if any
    value is bad or if the node was given a parameter it does not declare. Its
    use_sim_time is fixed, and under it its clock is the cell's (before any subscription of
    the node's own, as rclpy's is; ``clock_ticks`` kept, see cell_clock)."""
    known = {p.name for p in params}
    unknown = sorted(set(node._parameter_overrides) - known - BUILTIN)
    if unknown:
        raise ParameterError(f"node '{node.get_name()}' has no parameter(s) {unknown}; its parameters are {sorted(known)}")
    fix_use_sim_time(node)
    if node.get_parameter(USE_SIM_TIME_NAME).value:
        CellClock(node, clock_ticks)  # (kept by its subscription)
    values = {}
    for p in params:
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, p.descriptor()).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
            raise ParameterError(f"parameter '{p.name}' of node '{node.get_name()}': {err}") from err
        if p.choices and values[p.name] not in p.choices:
            raise ParameterError(
                f"parameter '{p.name}' of node '{node.get_name()}' is {values[p.name]!r}; it must be one of {list(p.choices)}"
            )
    return values


def fix_use_sim_time(node: Node) -> None:
    """Make ``node``'s use_sim_time read-only: set at run time (rclpy's TimeSource would
    take it), the node's clock would jump between wall and simulated time while its cell's
    stamps stay in one of them (rclpy has checked at start-up that it is a bool)."""
    descriptor = ParameterDescriptor(
        description="Follow the cell's simulated clock (fixed at start-up)", type=ParameterType.PARAMETER_BOOL, read_only=True
    )
    node.set_descriptor(USE_SIM_TIME_NAME, descriptor)


def load_checkpoint_param(node: Node, path: str, load: Callable[[Path], T], source: str = "parameter 'checkpoint'") -> T:
    """``load(path)`` for a node's ``checkpoint`` parameter (or the path that came from
    ``source``); ParameterError naming the problem."""
    if not path:
        raise ParameterError(f"node '{node.get_name()}' needs parameter 'checkpoint' (-p checkpoint:=PATH.safetensors)")
    try:
        return load(Path(path))
    except (FileNotFoundError, IsADirectoryError, ValueError) as err:  # the checkpoint's read and mismatch errors are ValueErrors
        raise ParameterError(f"{source} of node '{node.get_name()}' ({path[:200]!r}): {err}") from err


WEIGHTS_DIR = Param(
    "weights_dir", "", "Only checkpoints under this folder are loaded from the weights topic (empty: the start-up checkpoint's folder)"
)
# Cells side by side on one /tf: each cell's frames are <prefix><frame> (the graph gives cell_i/),
# as robot_state_publisher's frame_prefix.
FRAME_PREFIX = Param("frame_prefix", "", "Prefix of every frame id this node sends (e.g. cell_0/; empty: none)")
MAX_PATH_CHARS = 4096  # PATH_MAX on Linux


def weights_folder(weights_dir: str, checkpoint: str) -> Path:
    """The folder that paths announced on a weights topic must lie in (resolved)."""
    return Path(weights_dir or Path(checkpoint).parent).resolve()


def check_weights_path(path: str, folder: Path) -> str:
    """Why a path announced on a weights topic is refused ('' if it is acceptable): too
    long, not a .safetensors file, or outside ``folder`` (after resolving links and '..')."""
    if not path or len(path) > MAX_PATH_CHARS or "\x00" in path:
        return f"not a usable path ({len(path)} characters)"
    resolved = Path(path).resolve()
    if resolved.suffix != ".safetensors":
        return f"{path[:200]!r} is not a .safetensors checkpoint"
    if not resolved.is_relative_to(folder):
        return f"{path[:200]!r} is outside the weights folder {folder}"
    return ""
