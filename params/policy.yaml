# Parameters of the policy node (the learned Q-map actor).
/**/policy:
  ros__parameters:
    checkpoint: ""                          # path of a bc/dql/ursfo .safetensors checkpoint (required unless await_weights)
    await_weights: false                    # true, with no checkpoint: act once weights come on policy/weights_data (pickcell cells)
    weights_dir: ""                         # policy/weights paths must lie here (empty: the checkpoint's folder)
    epsilon: 0.0                            # 0: greedy; the trainer raises it while exploring
    temperature: 0.0                        # > 0: Boltzmann exploration, softmax(Q / temperature); the trainer sets it
    seed: 0                                 # seeds the exploration
    mask: ""                                # none | workspace (only pixels whose depth point lies in the workspace; empty: the checkpoint's)
    torch_threads: 1                        # torch intra-op threads (inference of one frame at a time beside the other nodes; 0: every core)
    device: cpu                             # auto | cpu | cuda
    frame_id: camera_color_optical_frame    # of the Q-map image
    weights_key: ""                         # file of the key shared with the trainer: only weights_data signed with it load (empty: any)
    weights_budget_mb: 256                  # MiB of weights_data contents whose chunks are still coming, all together
    weights_expiry_s: 30.0                  # a weights_data content with no new chunk for this long is dropped
    camera_node: camera                     # frames and camera_info only from this node (in the cell's namespace, or /absolute; empty: any)
    executor_node: executor                 # episode events only from this node (in the cell's namespace, or /absolute; empty: any)
    send_goals: true                        # false: only publish each pick on ~/pick (acting on a played bag: pickcell play)
    base_frame: base_link                   # frame of the pick poses on ~/pick_pose (the robot's base), after frame_prefix
    frame_prefix: ""                        # prefix of every frame id sent (pickcell up and the launch file give cell_i/)
    autostart: true                         # configure and activate at start-up (false: wait unconfigured for a lifecycle manager; pickcell up passes false)
