# pickcell on a stock ROS 2 Jazzy install: colcon-built workspace, ros2 run / launch / bag work.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV PIP_BREAK_SYSTEM_PACKAGES=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

WORKDIR /ws
COPY requirements.txt /ws/requirements.txt
# ROS dependencies from package.xml (rosdep); Python-only ones (PyBullet, rosbags, ...) from pip,
# skipping the ROS wheels and colcon of the venv set-up, which the base image provides, and torch (the
# learning issue brings its CPU/GPU choice). apt versions follow the base image's.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip \
    && grep -v -E '^(ros-|colcon-|catkin-pkg|setuptools|torch)' requirements.txt > /tmp/requirements-docker.txt \
    && pip3 install --no-cache-dir -r /tmp/requirements-docker.txt \
    && rm -rf /var/lib/apt/lists/*

COPY msgs_schema /ws/src/msgs_schema
COPY packages /ws/src/packages
COPY params /ws/src/params
RUN apt-get update \
    && rosdep install --from-paths src --ignore-src -y \
    && rm -rf /var/lib/apt/lists/* \
    && . /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths src --event-handlers console_cohesion+

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "pickcell", "cell.launch.py"]
