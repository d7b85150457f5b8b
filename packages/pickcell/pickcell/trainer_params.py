"""The trainer node's parameters (``params/trainer.yaml`` is checked against this table)."""

from __future__ import annotations

from pickcell.cell_nodes import IMAGE_TRANSPORTS
from pickcell.params import Param
from pickcell.weights import TRANSPORTS, WEIGHTS_KEY
from pickcell_core.learning.bco import INVERSE_FROM
from pickcell_core.learning.device import DEVICES
from pickcell_core.learning.evaluate import EVAL_FIRST_SEED
from pickcell_core.learning.mask import MASKS
from pickcell_core.learning.presets import CRITICS, EXPLORATIONS, LOSSES
from pickcell_core.learning.schedules import LAMBDA2_SCHEDULES
from pickcell_core.learning.style import STYLE_ON
from pickcell_core.sim import constants as C
from pickcell_core.task import FAILURE_RULES

ALGORITHMS = ("bc", "dql", "ursfo", "bco")


def own_batch(p: dict) -> dict:
    """The parameters as a learner's options: batch_size 0 leaves the algorithm's config default."""
    return {k: v for k, v in p.items() if not (k == "batch_size" and v == 0)}


PARAMS = (
    Param("algorithm", "dql", "What to learn", choices=ALGORITHMS),
    Param("out_dir", "runs/trainer", "Checkpoints, metrics.jsonl, TensorBoard events; a run resumes from here"),
    Param("steps", 200_000, "Environment steps (dql, ursfo, bco) or updates (bc)", 1, 10**9),
    Param("cells", 1, "Cells of this graph to learn from: /cell_0 ... /cell_<cells-1>", 0, 16),
    Param("remote_cells", 0, "Cells of other commands or hosts (pickcell cells) to wait for; later ones join too", 0, 256),
    Param("mode", "side", "Pick mode of the training episodes", choices=C.MODES),
    Param("obs_size", C.DEFAULT_OBS_SIZE_PX, "Side of the observations, px (the camera's)", C.MIN_OBS_SIZE_PX, C.MAX_OBS_SIZE_PX),
    Param("first_seed", 0, "Seed of the first training episode", 0, EVAL_FIRST_SEED - 1),
    Param("seed", 0, "Seeds sampling, exploration and the initial weights", 0, 2**31 - 1),
    Param("width", 1.0, "Q-map network width multiplier (1.0 = the paper's ResNet43-8s; >= 0.15: narrower crashes oneDNN)", 0.15, 4.0),
    Param(
        "batch_size", 0, "Transitions (bc: demonstrations) per update; 0: the algorithm's own [dql: 16; ursfo: 16; bco: 8; bc: 1]", 0, 4096
    ),
    Param("lr", 1e-4, "Adam learning rate of the Q network", 1e-8, 1.0),
    Param("gamma", 0.99, "Discount", 0.0, 1.0),
    Param("tau", 0.02, "Soft update of the target network", 1e-6, 1.0),
    Param("replay_size", 200_000, "Transitions kept in replay", 1, 10**8),
    Param("seed_steps", 100, "Uniformly random picks before the first update", 0, 10**9),
    Param("update_every", 2, "Environment steps per update", 1, 10**6),
    Param("failure", "discard", "Failure rule of the cells (their executors' parameter), kept in the checkpoints", choices=FAILURE_RULES),
    Param("mask", "none", "Pixels the cells' policies may pick (their policy nodes' parameter), kept in the checkpoints", choices=MASKS),
    Param("critic", "clipped_double_q", "clipped_double_q (public code) or double_dqn (van Hasselt)", choices=CRITICS),
    Param("exploration", "boltzmann", "boltzmann (softmax of Q / temperature) or epsilon (-greedy)", choices=EXPLORATIONS),
    Param("temperature", 1.0, "boltzmann: temperature", 1e-6, 1e6),
    Param("loss", "mse", "TD loss", choices=LOSSES),
    Param("cut_unchanged", False, "No bootstrap through a step that left the image unchanged"),
    Param("epsilon_start", 1.0, "Epsilon-greedy after the seed steps ...", 0.0, 1.0),
    Param("epsilon_end", 0.05, "... falling linearly to this", 0.0, 1.0),
    Param("epsilon_decay_steps", 20_000, "over this many environment steps", 0, 10**9),
    Param("augment", False, "Random rigid rotation + shift of s, a, s' (or image and pixel, bc)"),
    Param("expert_obs", "", "ursfo, bco: folder of expert episode bags (only the colour frames are read)"),
    Param("max_expert_episodes", 0, "ursfo, bco: use only the first N expert bags (0: all)", 0, 10**6),
    Param("inverse_from", "success", "bco: own transitions the inverse model learns from: success (f > 0) or all", choices=INVERSE_FROM),
    Param("relabel_every", 50, "bco: updates between labellings of the expert pairs", 1, 10**9),
    Param("policy_batch_size", 4, "bco: expert pairs per policy update (batch_size: own transitions per inverse-model update)", 1, 4096),
    Param("demos", "", "bc: folder of expert episode bags"),
    Param("max_demos", 0, "bc: use only the first N episode bags (0: all)", 0, 10**6),
    Param("lambda1", 1.0, "ursfo: weight of the task reward f", 0.0, 100.0),
    Param("lambda2_schedule", "v1", "ursfo: v1 (0 -> 2) or v2 (2 -> 0)", choices=LAMBDA2_SCHEDULES),
    Param("lambda2_peak", 2.0, "ursfo: the schedule's largest lambda2", 0.0, 100.0),
    Param("lambda2_horizon_steps", 180_000, "ursfo: steps over which lambda2 changes", 0, 10**9),
    Param("style_on", "all", "ursfo: transitions that earn the style term: all (the paper) or success (f > 0)", choices=STYLE_ON),
    Param("d_lr", 4e-4, "ursfo: Adam learning rate of the discriminator", 1e-8, 1.0),
    Param("gp_weight", 10.0, "ursfo: gradient penalty weight on expert pairs", 0.0, 1000.0),
    Param("checkpoint_every", 10_000, "Steps between checkpoints", 1, 10**9),
    Param("keep_checkpoints", 0, "Checkpoints kept in out_dir, the newest (0: every one)", 0, 10**6),
    Param("stall_timeout_s", 30.0, "A playing cell that shows nothing for this long starts its episode over, s", 1.0, 3600.0),
    Param("cells_wait_s", 600.0, "How long the run waits for the cells asked for (later: any cell) before it gives up, s", 1.0, 86400.0),
    Param(
        "image_transport",
        "raw",
        "Colour frames from the cells: raw or compressed (PNG; their cameras' compressed)",
        choices=IMAGE_TRANSPORTS,
    ),
    Param("weights_transport", "path", "How weights reach the policy nodes: path (a file here) or data (over DDS)", choices=TRANSPORTS),
    WEIGHTS_KEY,
    Param("sync_every", 50, "Steps between weight announcements to the policy (and discriminator) nodes", 1, 10**9),
    Param("torch_threads", 0, "Torch intra-op threads of the learner (0: every core)", 0, 256),
    Param("share_cores", True, "dql/ursfo: the learner takes one torch thread fewer for each cell that is playing"),
    Param("device", "auto", "Where the learner runs (auto: CUDA when present)", choices=DEVICES),
)
