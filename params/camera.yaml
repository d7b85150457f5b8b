# Parameters of the camera node (`ros2 run pickcell camera --ros-args --params-file params/camera.yaml`).
# Every parameter the node declares, with the paper's values; `/**/` matches any namespace.
/**/camera:
  ros__parameters:
    obs_size: 160                           # observation side, pixels (paper: 160)
    render_path: fast                       # fast (crop only) | full (720x1280, crop, resize)
    depth_encoding: 32FC1                   # 32FC1 (metres) | 16UC1 (millimetres, 0: none, as depth-camera drivers send it)
    frame_id: camera_color_optical_frame    # REP 103 optical frame of the images
    compressed: false                       # also send the colour image as PNG on camera/color/image_raw/compressed (a trainer on another host)
    frame_prefix: ""                        # prefix of every frame id sent (pickcell up and the launch file give cell_i/)
