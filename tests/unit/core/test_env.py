"""PickingEnv passes Gymnasium's checker and rejects bad actions without side effects."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pickcell_core.env import PickingEnv


@pytest.fixture
def env():
    e = PickingEnv(obs_size=64)
    yield e
    e.close()


def test_passes_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_reset_modes_and_info(env):
    obs, info = env.reset(seed=3, options={"mode": "side_top"})
    assert obs["rgb"].shape == (64, 64, 3) and obs["rgb"].dtype == np.uint8
    assert info["mode"] == "side_top" and info["parcels_left"] == 42
    with pytest.raises(ValueError, match="mode must be one of"):
        env.reset(seed=3, options={"mode": "sideways"})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=3, options={"speed": 2})


def test_expert_step_rewards_task_reward(env):
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(env.expert_action())
    assert info["outcome"] == "success" and info["picked"] == 1 and info["attempts"] == 1
    assert reward == pytest.approx(1.0 - 2.0 * info["accuracy_error_m"])
    assert 0.9 < reward <= 1.0 and not terminated and not truncated


def test_bad_action_raises_and_world_is_unchanged(env):
    env.reset(seed=0)
    steps = env.cell.world.sim_steps
    for action in ([64, 0], [0, -1], [np.nan, 1], [1.5, 2], np.zeros(3, int)):
        with pytest.raises(ValueError, match=r"\[0, 63\]"):
            env.step(action)
    assert env.cell.world.sim_steps == steps and not env.cell.episode.attempts


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match=r"obs_size_px must be an integer in \[16, 1024\], got 8"):
        PickingEnv(obs_size=8)
    with pytest.raises(ValueError, match="render_path must be one of"):
        PickingEnv(render_path="gpu")
    with pytest.raises(ValueError, match="mode must be one of"):
        PickingEnv(mode="top")
