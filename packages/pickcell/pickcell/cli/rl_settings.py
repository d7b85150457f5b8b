"""From the options of `pickcell train dql|ursfo|bco` (``given``: their values by name, as
train_options.RL_OPTIONS names them) to a run: the checks, each refusal a ValueError that
names the options; the learner's options (its config's defaults, then the preset's, then
those given); the trainer node's parameters of a graph run; train_rl's arguments of an
in-process one. Pure: nothing here starts, reads or writes anything."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from pickcell.cli.choices import Mask, WeightsTransport
from pickcell_core.learning.bco import BCOConfig
from pickcell_core.learning.dql import DQLConfig
from pickcell_core.learning.presets import preset
from pickcell_core.sim.constants import DEFAULT_OBS_SIZE_PX

# the options only one kind of learner takes (any other refuses them), and those all take
BCO_ONLY = ("inverse_from", "relabel_every", "policy_batch_size")
DQL_ONLY = ("gamma", "tau", "critic", "exploration", "temperature", "loss", "cut_unchanged", "augment")
SHARED = (
    "obs_size",
    "width",
    "batch",
    "lr",
    "replay_size",
    "seed_steps",
    "update_every",
    "epsilon_start",
    "epsilon_end",
    "epsilon_decay_steps",
)
LEARNER_OPTIONS = SHARED + DQL_ONLY + BCO_ONLY  # those that set the learner's config (None: the preset's value, else the config's)
CONFIG_NAMES = {"batch": "batch_size"}  # an option whose config field has another name


def _flag(name: str) -> str:
    return f"--{name.replace('_', '-')}"


def check_learner(algorithm: str, given: Mapping[str, Any]) -> None:
    """ValueError for an option that ``algorithm``'s learner does not take, and for expert
    observations it lacks (ursfo, bco) or cannot use (dql)."""
    refused = [k for k in (DQL_ONLY if algorithm == "bco" else BCO_ONLY) if given[k] is not None]
    if refused:
        raise ValueError(f"{_flag(refused[0])} is not an option of {algorithm}")
    if given["expert_obs"] is None and algorithm in ("ursfo", "bco"):
        raise ValueError(f"{algorithm} needs expert observations: --expert-obs, a folder of expert episode bags")
    if given["expert_obs"] is not None and algorithm == "dql":
        raise ValueError("expert observations are for ursfo and bco; dql learns from the task reward only (drop --expert-obs)")
    if given["expert_episodes"] is not None and given["expert_obs"] is None:
        raise ValueError("--expert-episodes goes with --expert-obs")
    if algorithm != "ursfo" and given["lambda1"] != 1.0:
        raise ValueError(f"--lambda1 weighs the task reward against URSfO's style reward: it is not an option of {algorithm}")
    if algorithm != "ursfo" and _plain(given["style_on"]) != "all":
        raise ValueError(f"--style-on says which transitions earn URSfO's style reward: it is not an option of {algorithm}")


def learner_options(algorithm: str, given: Mapping[str, Any]) -> tuple[dict, int]:
    """The config options of ``algorithm``'s learner (make_rl_learner's ``options``) and the
    observation side: the config's defaults, then the preset's, then the options given; the
    seed and expert episodes, and for ursfo its lambdas."""
    config = BCOConfig if algorithm == "bco" else DQLConfig
    defaults = {"obs_size": DEFAULT_OBS_SIZE_PX} | {f.name: f.default for f in fields(config)}
    chosen = {CONFIG_NAMES.get(k, k): _plain(given[k]) for k in LEARNER_OPTIONS if given[k] is not None}
    options = defaults | preset(_plain(given["preset"])) | chosen
    size = options.pop("obs_size")
    options = {k: v for k, v in options.items() if k in defaults} | {
        "seed": given["seed"],
        "max_expert_episodes": given["expert_episodes"] or 0,
    }
    if algorithm == "ursfo":
        options |= {"lambda1": given["lambda1"], "lambda2_schedule": _plain(given["lambda2"]), "lambda2_peak": given["lambda2_peak"]}
        options["lambda2_horizon_steps"], options["style_on"] = given["lambda2_horizon"], _plain(given["style_on"])
    return options, size


def check_graph_run(given: Mapping[str, Any]) -> str:
    """How a graph run's policy nodes get the weights (--weights-transport; unset: data with
    --remote-cells, else path); ValueError for cells, mask, transport and key that do not go
    together."""
    if given["mask"] != Mask.none and given["remote_cells"]:
        raise ValueError("--mask workspace goes with --cells only: the trainer cannot set the mask of `pickcell cells`' policies")
    transport = _plain(given["weights_transport"] or (WeightsTransport.data if given["remote_cells"] else WeightsTransport.path))
    if given["cells"] + given["remote_cells"] == 0:
        raise ValueError("no cell to learn from: --cells 0 goes with --remote-cells N")
    if given["remote_cells"] and transport != WeightsTransport.data:
        raise ValueError("--remote-cells needs --weights-transport data: cells on other hosts cannot read this host's files")
    if given["weights_key"] is not None and transport != WeightsTransport.data:
        raise ValueError("--weights-key signs weights sent over DDS: it goes with --weights-transport data (or --remote-cells)")
    return transport


def graph_params(algorithm: str, given: Mapping[str, Any], options: dict, size: int, transport: str) -> dict:
    """The trainer node's parameters of a graph run: the learner's ``options``, the run's and
    the cells' settings (paths made absolute: the nodes run elsewhere)."""
    params = options | {"algorithm": algorithm, "steps": given["steps"], "out_dir": given["out"].resolve()}
    params |= {"checkpoint_every": given["checkpoint_every"], "keep_checkpoints": given["keep_checkpoints"]}
    params |= {"mode": _plain(given["mode"]), "failure": _plain(given["failure"]), "mask": _plain(given["mask"]), "obs_size": size}
    params |= {"first_seed": given["first_seed"], "device": given["device"], "cells": given["cells"], "remote_cells": given["remote_cells"]}
    params |= {"cells_wait_s": given["cells_wait"], "weights_transport": transport, "image_transport": _plain(given["image_transport"])}
    if given["weights_key"] is not None:
        params["weights_key"] = given["weights_key"]
    if given["expert_obs"] is not None:
        params["expert_obs"] = given["expert_obs"].resolve()
    return params


def in_process_args(given: Mapping[str, Any], size: int) -> dict:
    """train_rl's arguments of an --in-process run (and its ``device`` to resolve)."""
    names = (
        "steps",
        "checkpoint_every",
        "keep_checkpoints",
        "mode",
        "failure",
        "first_seed",
        "eval_every",
        "eval_scenes",
        "device",
        "mask",
    )
    return {"out_dir": given["out"], "obs_size": size} | {k: _plain(given[k]) for k in names}


def _plain(value: Any) -> Any:
    """A choice's value (its enum member's), any other value as it is."""
    return value.value if isinstance(value, enum.Enum) else value
