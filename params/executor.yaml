# Parameters of the executor node (owns the cell's physics world and runs the picks).
/**/executor:
  ros__parameters:
    camera_wait_s: 60.0                     # wait this long at start-up for the camera's camera_info (size, intrinsics), s
    state_rate_hz: 30.0                     # joint_states and tf per second of simulated time while the world moves (0: at waypoints)
    capture_timeout_s: 10.0                 # wait this long for the camera's frame, s
    failure: discard                        # what a failed attempt does: discard (the last-generated parcel goes; the paper's code) or keep
    frame_prefix: ""                        # prefix of every frame id sent (pickcell up and the launch file give cell_i/)
    autostart: true                         # configure and activate at start-up (false: wait unconfigured for a lifecycle manager; pickcell up passes false)
