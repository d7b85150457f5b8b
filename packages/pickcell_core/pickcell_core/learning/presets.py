"""Named configurations of the RL learners (`pickcell train dql|ursfo --preset NAME`).

``paper``: the paper's Table 3 and, where its text is silent, its public code (clipped
double-Q critics, Boltzmann exploration): 160 px, width 1.0, gamma 0.99, lr 1e-4, an
update every 2 steps, replay 2x10^5. A GPU's work at 2x10^5 steps.

``cpu``: what learns within a few thousand steps on two CPU cores, each choice measured
against ``paper`` at the same scale (experiments/rl_curves.py, README "Learning"):
64 px observations and a quarter-width network (about 16x less compute per update);
gamma 0.5 (under ``discard`` a pick's value is mostly its own reward: a short horizon
gives a low-variance target the small net fits fast); an update every step at lr 5e-4
(more and larger steps per picked parcel); replay 2x10^4; van Hasselt's Double DQN with
epsilon-greedy exploration (1 -> 0.05 over 3000 steps after the seed steps): one critic
instead of two, 1.7x the updates per second of clipped double-Q on this CPU.

Every value stays overridable: a command-line option given explicitly wins.
"""

from __future__ import annotations

CRITICS = ("clipped_double_q", "double_dqn")
EXPLORATIONS = ("boltzmann", "epsilon")
LOSSES = ("mse", "huber")

PRESETS: dict[str, dict] = {
    "paper": {
        "obs_size": 160,
        "width": 1.0,
        "gamma": 0.99,
        "lr": 1e-4,
        "update_every": 2,
        "replay_size": 200_000,
        "critic": "clipped_double_q",
        "exploration": "boltzmann",
    },
    "cpu": {
        "obs_size": 64,
        "width": 0.25,
        "gamma": 0.5,
        "lr": 5e-4,
        "update_every": 1,
        "replay_size": 20_000,
        "critic": "double_dqn",
        "exploration": "epsilon",
        "epsilon_decay_steps": 3000,
    },
}


def preset(name: str) -> dict:
    """The options of a preset; ValueError naming the known ones."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
    return dict(PRESETS[name])
