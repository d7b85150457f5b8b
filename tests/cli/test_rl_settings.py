"""`pickcell train dql|ursfo|bco` from its options' values to a run, without running it
(pickcell.cli.rl_settings): the learner's options from config, preset and those given, each
refusal, the trainer node's parameters and train_rl's arguments."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from pickcell.cli import rl_settings
from pickcell.cli.choices import Critic, InverseFrom, Lambda2Schedule, Mask, Preset, StyleOn, WeightsTransport
from pickcell.cli.train_options import rl_parameters
from pickcell_core.learning.bco import BCOConfig
from pickcell_core.learning.dql import DQLConfig
from pickcell_core.learning.presets import PRESETS
from pickcell_core.learning.train import train_rl


def _given(algorithm: str = "dql", **changes: object) -> dict:
    """The values `pickcell train ALGORITHM` passes when given only ``changes``."""
    return {p.name: p.default for p in rl_parameters(algorithm)} | changes


def test_every_option_is_in_the_table_and_out_defaults_to_the_algorithms_folder():
    names = [p.name for p in rl_parameters("bco")]
    assert len(names) == len(set(names)) and set(rl_settings.LEARNER_OPTIONS) < set(names)
    assert _given("bco")["out"] == Path("runs/bco") and _given("dql")["out"] == Path("runs/dql")


def test_the_preset_sets_the_learner_and_an_option_given_wins():
    options, size = rl_settings.learner_options("dql", _given())
    assert size == PRESETS["paper"]["obs_size"] and options["gamma"] == PRESETS["paper"]["gamma"]
    assert options["tau"] == DQLConfig().tau and options["seed"] == 0 and options["max_expert_episodes"] == 0
    given = _given(preset=Preset.cpu, gamma=0.7, batch=2, critic=Critic.clipped_double_q, seed=3)
    options, size = rl_settings.learner_options("dql", given)
    assert size == PRESETS["cpu"]["obs_size"] and options["lr"] == PRESETS["cpu"]["lr"] and options["gamma"] == 0.7
    assert options["batch_size"] == 2 and options["critic"] == "clipped_double_q" and options["seed"] == 3
    assert "obs_size" not in options and "lambda1" not in options


def test_bco_takes_its_configs_defaults_and_ursfo_its_lambdas():
    options, _ = rl_settings.learner_options("bco", _given("bco", inverse_from=InverseFrom.all, expert_episodes=2))
    assert options["batch_size"] == BCOConfig().batch_size and options["inverse_from"] == "all" and options["max_expert_episodes"] == 2
    options, _ = rl_settings.learner_options("ursfo", _given("ursfo", lambda1=0.5, lambda2=Lambda2Schedule.v2, lambda2_horizon=9))
    assert options["lambda1"] == 0.5 and options["lambda2_schedule"] == "v2" and options["lambda2_horizon_steps"] == 9
    assert options["lambda2_peak"] == _given("ursfo")["lambda2_peak"] and options["style_on"] == "all"
    options, _ = rl_settings.learner_options("ursfo", _given("ursfo", style_on=StyleOn.success))
    assert options["style_on"] == "success"


@pytest.mark.parametrize(
    ("algorithm", "changes", "reason"),
    [
        ("bco", {"expert_obs": Path("e"), "gamma": 0.9}, "--gamma is not an option of bco"),
        ("dql", {"inverse_from": InverseFrom.all}, "--inverse-from is not an option of dql"),
        ("dql", {"policy_batch_size": 2}, "--policy-batch-size is not an option of dql"),
        ("ursfo", {}, "ursfo needs expert observations: --expert-obs"),
        ("bco", {}, "bco needs expert observations"),
        ("dql", {"expert_obs": Path("e")}, "expert observations are for ursfo and bco"),
        ("dql", {"expert_episodes": 2}, "--expert-episodes goes with --expert-obs"),
        ("bco", {"expert_obs": Path("e"), "lambda1": 0.5}, "--lambda1 weighs the task reward .* not an option of bco"),
        ("dql", {"style_on": StyleOn.success}, "--style-on says which transitions .* not an option of dql"),
    ],
)
def test_options_a_learner_cannot_use_are_refused(algorithm, changes, reason):
    with pytest.raises(ValueError, match=reason):
        rl_settings.check_learner(algorithm, _given(algorithm, **changes))


def test_what_each_learner_takes_passes():
    rl_settings.check_learner("dql", _given(gamma=0.9))
    rl_settings.check_learner("ursfo", _given("ursfo", expert_obs=Path("e"), expert_episodes=2, lambda1=0.5))
    rl_settings.check_learner("bco", _given("bco", expert_obs=Path("e"), relabel_every=5))


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        ({"mask": Mask.workspace, "remote_cells": 1}, "--mask workspace goes with --cells only"),
        ({"cells": 0}, "no cell to learn from"),
        ({"remote_cells": 1, "weights_transport": WeightsTransport.path}, "--remote-cells needs --weights-transport data"),
        ({"weights_key": Path("k")}, "--weights-key signs weights sent over DDS"),
    ],
)
def test_cells_and_transports_that_do_not_go_together_are_refused(changes, reason):
    with pytest.raises(ValueError, match=reason):
        rl_settings.check_graph_run(_given(**changes))


def test_the_weights_transport_is_path_unless_cells_of_other_hosts_join():
    assert rl_settings.check_graph_run(_given()) == "path"
    assert rl_settings.check_graph_run(_given(cells=0, remote_cells=2)) == "data"
    assert rl_settings.check_graph_run(_given(weights_transport=WeightsTransport.data, weights_key=Path("k"))) == "data"


def test_the_trainer_nodes_parameters_hold_the_learners_and_the_runs_with_absolute_paths():
    given = _given("ursfo", expert_obs=Path("expert"), out=Path("run"), cells_wait=5.0)
    options, size = rl_settings.learner_options("ursfo", given)
    params = rl_settings.graph_params("ursfo", given, options, size, "path")
    assert params.items() >= options.items() and params["algorithm"] == "ursfo" and params["obs_size"] == size
    assert params["out_dir"] == Path("run").resolve() and params["expert_obs"] == Path("expert").resolve()
    assert params["cells_wait_s"] == 5.0 and params["weights_transport"] == "path" and params["mask"] == "none"
    assert "weights_key" not in params and rl_settings.graph_params("dql", _given(weights_key=Path("/k")), {}, 64, "data")["weights_key"]
    assert all(isinstance(v, str | int | float | bool | Path) for v in params.values())  # -p NAME:=VALUE each


def test_in_process_arguments_are_train_rls():
    args = rl_settings.in_process_args(_given(out=Path("run")), 64)
    assert args.pop("device") == "auto" and args["out_dir"] == Path("run") and args["obs_size"] == 64 and args["mode"] == "side"
    assert set(args) <= set(inspect.signature(train_rl).parameters)
