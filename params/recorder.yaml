# Parameters of the recorder node (rosbag2, MCAP storage, one bag per episode).
/**/recorder:
  ros__parameters:
    output_dir: ""                          # required: where the episode bags go
    topics: [camera/color/image_raw, camera/color/camera_info, pick_result, episode]
    close_delay_s: 1.0                      # wait for an ended episode's last messages, s
