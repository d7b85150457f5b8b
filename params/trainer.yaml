# Parameters of the trainer node; defaults are the paper's (Table 3; its public code where the text is silent).
# `pickcell train` sets them per run (`--preset cpu` for the CPU configuration).
/**/trainer:
  ros__parameters:
    algorithm: dql                          # What to learn
    out_dir: runs/trainer                   # Checkpoints, metrics.jsonl, TensorBoard events; a run resumes from here
    steps: 200000                           # Environment steps (dql, ursfo) or updates (bc)
    cells: 1                                # cells of this graph to learn from: /cell_0 ... /cell_<cells-1>
    remote_cells: 0                         # cells of other commands or hosts (pickcell cells, /<host>/cell_k) to wait for; later ones join too
    mode: side                              # Pick mode of the training episodes
    obs_size: 160                           # Side of the observations, px (the camera's)
    first_seed: 0                           # Seed of the first training episode
    seed: 0                                 # Seeds sampling, exploration and the initial weights
    width: 1.0                              # Q-map network width multiplier (1.0 = the paper's ResNet43-8s)
    batch_size: 0                           # Transitions (bc: demonstrations) per update; 0: the algorithm's own [dql: 16; ursfo: 16; bco: 8; bc: 1]
    lr: 0.0001                              # Adam learning rate of the Q network
    gamma: 0.99                             # Discount
    tau: 0.02                               # Soft update of the target networks
    replay_size: 200000                     # Transitions kept in replay
    seed_steps: 100                         # Uniformly random picks before the first update
    update_every: 2                         # Environment steps per update
    failure: discard                        # Failure rule of the cells (their executors' parameter), kept in the checkpoints
    mask: none                              # Pixels the cells' policies may pick (their policy nodes' parameter), kept in the checkpoints
    critic: clipped_double_q                # clipped_double_q (public code) or double_dqn (van Hasselt)
    exploration: boltzmann                  # boltzmann (softmax of Q / temperature) or epsilon (-greedy)
    temperature: 1.0                        # boltzmann: temperature
    loss: mse                               # TD loss: mse or huber
    cut_unchanged: false                    # No bootstrap through a step that left the image unchanged
    epsilon_start: 1.0                      # Epsilon-greedy after the seed steps ...
    epsilon_end: 0.05                       # ... falling linearly to this
    epsilon_decay_steps: 20000              # over this many environment steps
    augment: false                          # Random rigid rotation + shift of s, a, s' (or image and pixel, bc)
    expert_obs: ""                          # ursfo: folder of expert episode bags (only the colour frames are read)
    max_expert_episodes: 0                  # ursfo, bco: use only the first N expert bags (0: all)
    inverse_from: success                   # bco: own transitions the inverse model learns from: success (f > 0) or all
    relabel_every: 50                       # bco: updates between labellings of the expert pairs
    policy_batch_size: 4                    # bco: expert pairs per policy update (batch_size: own transitions per inverse-model update)
    demos: ""                               # bc: folder of expert episode bags
    max_demos: 0                            # bc: use only the first N episode bags (0: all)
    lambda1: 1.0                            # ursfo: weight of the task reward f
    lambda2_schedule: v1                    # ursfo: v1 (0 -> 2) or v2 (2 -> 0)
    lambda2_peak: 2.0                       # ursfo: the schedule's largest lambda2
    lambda2_horizon_steps: 180000           # ursfo: steps over which lambda2 changes
    style_on: all                           # ursfo: transitions that earn the style term: all (the paper) or success (f > 0)
    d_lr: 0.0004                            # ursfo: Adam learning rate of the discriminator
    gp_weight: 10.0                         # ursfo: gradient penalty weight on expert pairs
    checkpoint_every: 10000                 # Steps between checkpoints
    keep_checkpoints: 0                     # Checkpoints kept in out_dir, the newest (0: every one)
    stall_timeout_s: 30.0                   # A playing cell that shows nothing for this long starts its episode over, s
    cells_wait_s: 600.0                     # How long the run waits for the cells asked for (later: any cell) before it gives up, s
    image_transport: raw                    # colour frames from the cells: raw (sensor_msgs/Image) or compressed (PNG, their .../compressed topic)
    weights_transport: path                 # how weights reach the policy nodes: path (a file on this host) or data (over DDS)
    weights_key: ""                         # data: file of the key shared with the policy nodes, to sign the weights with (empty: unsigned)
    sync_every: 50                          # Steps between weight announcements to the policy (and discriminator) nodes
    torch_threads: 0                        # torch intra-op threads of the learner (0: every core; cells overlap its updates)
    share_cores: true                       # dql/ursfo: the learner takes one torch thread fewer for each cell that is playing
    device: auto                            # Where the learner runs (auto: CUDA when present)
