# Parameters of the expert node (the scripted policy as an actor); it reads the image size
# and intrinsics from the camera's camera_info.
/**/expert:
  ros__parameters:
    camera_node: camera                     # frames and camera_info only from this node (in the cell's namespace, or /absolute; empty: any)
    executor_node: executor                 # episode events only from this node (in the cell's namespace, or /absolute; empty: any)
    send_goals: true                        # false: only publish each pick on ~/pick (acting on a played bag: pickcell play)
    base_frame: base_link                   # frame of the pick poses on ~/pick_pose (the robot's base), after frame_prefix
    frame_prefix: ""                        # prefix of every frame id sent (pickcell up and the launch file give cell_i/)
    autostart: true                         # configure and activate at start-up (false: wait unconfigured for a lifecycle manager; pickcell up passes false)
