"""QoS profiles of the cell's topics beyond sensor data (qos_profile_sensor_data)."""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from pickcell_core.sim import constants as C

# Episode start/end events: late joiners (a recorder, a restarted actor) get the last ones.
LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# The last message only, latched: camera_info (published at start-up and with every frame,
# so that a node that starts later learns the image size and intrinsics before the next
# frame; a sensor-data subscriber, best effort and volatile, is compatible and gets it with
# each frame), tf_static and robot_description (as tf2 and robot_state_publisher offer them).
LATCHED_LAST = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Pick results as the executor sends them: reliable, and latched for an episode's worth, so that
# a reader whose match the executor has not yet seen when the first results go out (discovery
# runs per participant: a recorder the driver already sees) gets them on matching.
RESULTS = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Pick results where they are watched live (a driver, a probe): no history of earlier episodes.
RESULTS_LIVE = QoSProfile(depth=100)
# The true parcel poses of every frame (parcel_poses): reliable and 100 deep (more than an
# episode's frames), so that a reader who falls behind (a recorder, an evaluator under load)
# loses none: a writer's shallower history drops what a lagging reader has not yet acknowledged.
GROUND_TRUTH = QoSProfile(depth=100)
# Pick results where a learner takes them (the trainer): twenty episodes deep, so that a flood of
# another publisher's results on the topic does not push the executor's out of the queue.
RESULTS_TAKEN = QoSProfile(depth=20 * C.ATTEMPTS_PER_EPISODE)
# Requests of a service (and of an action's goal/result services): a burst of 100 waits
# for its answers instead of the default queue of 10 dropping the rest unanswered.
REQUESTS = QoSProfile(depth=100)
# The simulated clock (/cell_i/clock): reliable, so that no tick is lost; rclpy's and
# rclcpp's best-effort clock subscriptions are compatible.
CLOCK = QoSProfile(depth=10)
# Weights sent as data (policy/weights_data): reliable and latched. A sender keeps the chunks
# of its newest content only (its depth is their number), for a late joiner; a receiver
# queues as many chunks as its weights budget holds (weights_data_reader), so that a flood
# cannot pile up more in its DDS queue than the budget.
WEIGHTS_DATA = QoSProfile(depth=256, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def weights_data_reader(depth: int) -> QoSProfile:
    """WEIGHTS_DATA for a receiver that queues ``depth`` chunks (those its weights budget holds)."""
    return QoSProfile(depth=depth, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def like_publishers(publishers: list, depth: int) -> tuple[QoSProfile, bool]:
    """A subscription that matches every one of ``publishers`` (``get_publishers_info_by_topic``)
    and gets what they latched: best effort if any is, transient-local if all are (a
    transient-local reader matches no volatile writer); and whether it is latched."""
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in publishers)
    latched = bool(publishers) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in publishers)
    qos = QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
    return qos, latched
