# One picking cell, one container per node (ros2 run pickcell <node>), sharing the host's
# IPC namespace so Fast DDS can use shared memory for the images between containers.
x-node: &node
  image: pickcell:jazzy
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  ipc: host
  environment:
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
    ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST

services:
  executor:
    <<: *node
    command: ["ros2", "run", "pickcell", "executor", "--ros-args", "-r", "__ns:=/cell_0", "-r", "/clock:=clock", "--params-file", "/ws/src/params/executor.yaml", "-p", "frame_prefix:=cell_0/"]
  camera:
    <<: *node
    command: ["ros2", "run", "pickcell", "camera", "--ros-args", "-r", "__ns:=/cell_0", "-r", "/clock:=clock", "--params-file", "/ws/src/params/camera.yaml", "-p", "frame_prefix:=cell_0/"]
  reward:
    <<: *node
    command: ["ros2", "run", "pickcell", "reward", "--ros-args", "-r", "__ns:=/cell_0", "-r", "/clock:=clock", "--params-file", "/ws/src/params/reward.yaml"]
  expert:
    <<: *node
    command: ["ros2", "run", "pickcell", "expert", "--ros-args", "-r", "__ns:=/cell_0", "-r", "/clock:=clock", "--params-file", "/ws/src/params/expert.yaml", "-p", "frame_prefix:=cell_0/"]
  policy:  # the learned actor instead of the expert: docker-compose --profile learned up (and stop expert)
    <<: *node
    profiles: ["learned"]
    volumes: ["${PICKCELL_CHECKPOINTS:-../runs}:/ws/runs:ro"]
    command: ["ros2", "run", "pickcell", "policy", "--ros-args", "-r", "__ns:=/cell_0", "-r", "/clock:=clock", "--params-file", "/ws/src/params/policy.yaml", "-p", "frame_prefix:=cell_0/",
              "-p", "checkpoint:=/ws/runs/${PICKCELL_CHECKPOINT:-bc/step_00001000.safetensors}"]
