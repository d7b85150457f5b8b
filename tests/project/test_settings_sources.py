"""Settings have one source: no observation size is written out as a literal default outside
``sim/constants.py`` (DEFAULT_OBS_SIZE_PX) and ``learning/presets.py`` (the presets' sizes).

The sources are read, not run: every default and bound (``typer.Option(min=...)``) of a parameter or option named like an
observation size, every ``Param("obs_size", ...)``, ``{"obs_size": ...}``,
``.get("obs_size", ...)`` and every module-level ``*OBS_SIZE*`` assignment must take its
value from those two modules, never from an integer literal.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("packages", "experiments", "bench")
SOURCES_OF_SIZES = {"constants.py", "presets.py"}
SIZE_NAME = re.compile(r"obs_size|size_px", re.IGNORECASE)


def _int(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _named_size(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, str) and bool(SIZE_NAME.search(node.value))


def literal_sizes(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every observation size given as an integer literal in ``tree``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            args = node.args
            positional = [*args.posonlyargs, *args.args]
            pairs = list(zip(positional[len(positional) - len(args.defaults) :], args.defaults, strict=True))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None]
            found += [(d.lineno, f"default of {a.arg} in {node.name}()") for a, d in pairs if SIZE_NAME.search(a.arg) and _int(d)]
            for a in [*positional, *args.kwonlyargs]:
                calls = [n for n in ast.walk(a.annotation) if isinstance(n, ast.Call)] if a.annotation else []
                bounds = [k for call in calls for k in call.keywords]
                found += [
                    (k.value.lineno, f"{k.arg} of {a.arg} in {node.name}()") for k in bounds if SIZE_NAME.search(a.arg) and _int(k.value)
                ]
        elif isinstance(node, ast.Call) and len(node.args) >= 2 and _named_size(node.args[0]) and _int(node.args[1]):
            found.append((node.lineno, f"{ast.unparse(node.func)}({node.args[0].value!r}, {node.args[1].value})"))
        elif isinstance(node, ast.Dict):
            found += [
                (k.lineno, f"{{{k.value!r}: {v.value}}}")
                for k, v in zip(node.keys, node.values, strict=True)
                if k is not None and _named_size(k) and _int(v)
            ]
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                names, values = (
                    (target.elts, node.value.elts)
                    if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple)
                    else ([target], [node.value])
                )
                for name, value in zip(names, values, strict=False):
                    if isinstance(name, ast.Name) and SIZE_NAME.search(name.id) and "OBS" in name.id.upper() and _int(value):
                        found.append((node.lineno, f"{name.id} = {value.value}"))
    return found


def test_no_observation_size_is_a_literal_default_outside_its_sources():
    where = []
    for folder in SOURCES:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name not in SOURCES_OF_SIZES:
                where += [f"{path.relative_to(ROOT)}:{line}: {what}" for line, what in literal_sizes(ast.parse(path.read_text()))]
    assert not where, "observation sizes written out (use constants.DEFAULT_OBS_SIZE_PX or a preset):\n" + "\n".join(where)


def test_the_check_finds_each_form_of_a_literal_size():
    """The check itself: each form it looks for, written with a literal, is found."""
    source = """
def run(obs_size=160, *, size_px: int = 64, obs_size_px: Annotated[int, typer.Option(min=16)] = C.SIZE): ...
Param("obs_size", 160, "help")
defaults = {"obs_size": 160}
meta.get("obs_size", 160)
STEPS, OBS_SIZE_PX = 3000, 64
"""
    assert sorted(line for line, _ in literal_sizes(ast.parse(source))) == [2, 2, 2, 3, 4, 5, 6]
    assert literal_sizes(ast.parse("def run(obs_size=C.DEFAULT_OBS_SIZE_PX): ...\nOBS_SIZE_PX = CPU['obs_size']")) == []


# --- defaults: the learners' configs and the presets are the sources ----------------------
# CLI option -> the trainer node's / config's name for it
CLI_TO_PARAM = {
    "batch": "batch_size",
    "lambda2": "lambda2_schedule",
    "lambda2_horizon": "lambda2_horizon_steps",
    "expert_episodes": "max_expert_episodes",
    "cells_wait": "cells_wait_s",
}
NOT_IN_HELP = {"preset", "all"}  # help defaults that name no value: set by the preset / every bag


def _configs() -> dict:
    from pickcell_core.learning.bc import BCConfig
    from pickcell_core.learning.bco import BCOConfig
    from pickcell_core.learning.dql import DQLConfig
    from pickcell_core.learning.ursfo import URSfOConfig

    return {"bc": BCConfig(), "dql": DQLConfig(), "ursfo": URSfOConfig(), "bco": BCOConfig()}


def _same(a: object, b: object) -> bool:
    return a == b if isinstance(a, str | bool) or isinstance(b, str | bool) else math.isclose(float(a), float(b))


def _help_defaults(text: str) -> dict[str, str]:
    """'[16; bco: 8]' -> {'': '16', 'bco': '8'}: the defaults a help text states."""
    found = re.search(r"\[([^\]]*)\]\.?$", text or "")
    if not found:
        return {}
    parts = [part.strip() for part in found.group(1).split(";")]
    return {(p.split(":", 1)[0] if ":" in p else ""): (p.split(":", 1)[1].strip() if ":" in p else p) for p in parts}


def _value(text: str) -> object:
    """A help text's default as a value: no/yes as booleans, numbers as numbers."""
    if text in ("no", "yes"):
        return text == "yes"
    try:
        return float(text)
    except ValueError:
        return text


def test_the_trainer_nodes_defaults_are_its_learners_config_defaults():
    """Every trainer parameter that is a learner's setting defaults to that learner's config
    (dql's for the shared ones; batch_size 0: each algorithm's own)."""
    from pickcell.trainer_node import PARAMS

    configs = _configs()
    wrong = []
    for p in PARAMS:
        owner = next((name for name in ("dql", "ursfo", "bco") if hasattr(configs[name], p.name)), None)
        if owner is not None and p.name != "batch_size" and not _same(p.default, getattr(configs[owner], p.name)):
            wrong.append(f"{p.name}: trainer {p.default!r}, {type(configs[owner]).__name__} {getattr(configs[owner], p.name)!r}")
        if p.name == "batch_size":
            stated = _help_defaults(p.description)
            if p.default != 0 or any(not _same(_value(stated.get(a, "")), c.batch_size) for a, c in configs.items()):
                wrong.append(
                    f"batch_size: trainer {p.default!r} ({p.description}), the configs' {[c.batch_size for c in configs.values()]}"
                )
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("algorithm", ["bc", "dql", "ursfo", "bco"])
def test_train_options_state_and_take_their_sources_defaults(algorithm):
    """`pickcell train ALGORITHM`: a default in brackets in an option's help is its config's
    (per algorithm where it names one), [preset] one that a preset sets; an option's own
    default is the trainer node's (bc's: BCConfig's)."""
    import typer.main

    from pickcell.cli.learning import train_app
    from pickcell.trainer_node import PARAMS
    from pickcell_core.learning.presets import PRESETS

    configs, trainer = _configs(), {p.name: p.default for p in PARAMS}
    cfg = configs[algorithm]
    wrong = []
    for option in typer.main.get_command(train_app).commands[algorithm].params:
        name = CLI_TO_PARAM.get(option.name, option.name)
        stated = _help_defaults(option.help)
        text = stated.get(algorithm, stated.get(""))
        if text == "preset":
            if not any(name in p for p in PRESETS.values()):  # (a preset that does not set it leaves the config's)
                wrong.append(f"--{option.name}: [preset], but no preset sets {name}")
        elif text is not None and text not in NOT_IN_HELP and hasattr(cfg, name) and not _same(_value(text), getattr(cfg, name)):
            wrong.append(f"--{option.name}: help says [{text}], {type(cfg).__name__}.{name} is {getattr(cfg, name)!r}")
        if option.default is not None and not isinstance(option.default, Path) and name in trainer:
            source = getattr(cfg, name) if algorithm == "bc" and hasattr(cfg, name) else trainer[name]
            default = getattr(option.default, "value", option.default)
            if name != "batch_size" and not _same(default, source) and name not in BC_OWN:
                wrong.append(f"--{option.name}: default {default!r}, its source {source!r}")
            if name == "batch_size" and not _same(default, cfg.batch_size):
                wrong.append(f"--{option.name}: default {default!r}, {type(cfg).__name__}.batch_size {cfg.batch_size!r}")
    assert not wrong, "\n".join(wrong)


BC_OWN = {"steps", "checkpoint_every"}  # bc counts updates: its own defaults (1000), not the RL runs'


# options of the cell commands that set a cell node's parameter: (node, parameter)
CELL_SETTINGS = {"obs_size": ("camera", "obs_size"), "render_path": ("camera", "render_path"), "compressed": ("camera", "compressed")}
CELL_SETTINGS["failure"] = ("executor", "failure")


@pytest.mark.parametrize("command", ["episode", "up", "record-expert", "cells"])
def test_cell_commands_default_to_their_nodes_parameters(command):
    """`pickcell episode|up|record-expert|cells`: an option that sets a cell node's parameter
    defaults to that node's Param default (where the option has a default of its own)."""
    import importlib

    import typer.main

    from pickcell.cli.app import app

    wrong = []
    for option in typer.main.get_command(app).commands[command].params:
        if option.name in CELL_SETTINGS and option.default is not None:
            node, name = CELL_SETTINGS[option.name]
            source = {p.name: p.default for p in importlib.import_module(f"pickcell.{node}_node").PARAMS}[name]
            default = getattr(option.default, "value", option.default)
            if default != source:
                wrong.append(f"--{option.name}: default {default!r}, the {node} node's {name} {source!r}")
    assert not wrong, "\n".join(wrong)
