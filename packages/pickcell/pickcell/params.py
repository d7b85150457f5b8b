"""Declared parameters: one table per node, each with a description and a range.

A node declares every parameter it has through ``declare_all``; a value out of range
or of the wrong type, or a parameter the node does not have, stops the node with a
message that names it (``ParameterError``), as a misconfigured node on a cell should.
A parameter the node applies while it runs is declared ``runtime`` (the node's on-set
callback applies it); every other one is read-only, so ``ros2 param set`` refuses it
instead of answering "successful" and changing nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

BUILTIN = {"use_sim_time"}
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


def declare_all(node: Node, params: tuple[Param, ...]) -> dict[str, object]:
    """Declare ``params`` on ``node`` and return their values; ParameterError if any
    value is bad or if the node was given a parameter it does not declare."""
    known = {p.name for p in params}
    unknown = sorted(set(node._parameter_overrides) - known - BUILTIN)
    if unknown:
        raise ParameterError(f"node '{node.get_name()}' has no parameter(s) {unknown}; its parameters are {sorted(known)}")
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


def load_checkpoint_param(node: Node, path: str, load: Callable[[Path], T]) -> T:
    """``load(path)`` for a node's ``checkpoint`` parameter; ParameterError naming the problem."""
    if not path:
        raise ParameterError(f"node '{node.get_name()}' needs parameter 'checkpoint' (-p checkpoint:=PATH.safetensors)")
    try:
        return load(Path(path))
    except (FileNotFoundError, IsADirectoryError, ValueError) as err:  # CheckpointMismatchError is a ValueError
        raise ParameterError(f"parameter 'checkpoint' of node '{node.get_name()}' ({path!r}): {err}") from err
