"""QoS profiles of the cell's topics beyond sensor data (qos_profile_sensor_data)."""

from rclpy.qos import DurabilityPolicy, QoSProfile

# Episode start/end events: late joiners (a recorder, a restarted actor) get the last ones.
LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# The last message only, latched: camera_info (published at start-up and with every frame,
# so that a node that starts later learns the image size and intrinsics before the next
# frame; a sensor-data subscriber, best effort and volatile, is compatible and gets it with
# each frame), tf_static and robot_description (as tf2 and robot_state_publisher offer them).
LATCHED_LAST = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Pick results: reliable, deep enough for a whole episode.
RESULTS = QoSProfile(depth=100)
# Requests of a service (and of an action's goal/result services): a burst of 100 waits
# for its answers instead of the default queue of 10 dropping the rest unanswered.
REQUESTS = QoSProfile(depth=100)
# The simulated clock (/cell_i/clock): reliable, so that no tick is lost; rclpy's and
# rclcpp's best-effort clock subscriptions are compatible.
CLOCK = QoSProfile(depth=10)
# Weights sent as data (policy/weights_data): reliable and latched. A receiver queues up to
# pickcell.weights.MAX_CHUNKS chunks; the sender keeps the chunks of its newest content only
# (its depth is their number), for a late joiner.
WEIGHTS_DATA = QoSProfile(depth=256, durability=DurabilityPolicy.TRANSIENT_LOCAL)
