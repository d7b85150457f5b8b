"""executor: owns the cell's physics world and runs pick attempts.

Serves ``reset_scene`` (seed, mode; the failure rule is the ``failure`` parameter) and the ``execute_pick`` action (goal: a pixel and
the stamp of the frame it was chosen on). The pixel becomes a point through the depth
image of that frame, which must be the frame the executor last had the camera render (a
frame it did not ask for, from ``camera/capture`` or any other publisher, is not one to pick
on); a goal for another frame, a pixel outside the image or NaN, or a goal after the
episode's end is refused in the goal callback (logged, with a count) and nothing moves; one
accepted for a frame that a pick has replaced since is aborted with outcome REJECTED.
``capture_frame`` has the camera render the world again (an actor started mid-episode asks
for it). The image size and intrinsics are the camera's: read from its camera_info at
start-up (waiting up to ``camera_wait_s``). Publishes ``joint_states`` (positions and
velocities) and the arm's links on ``tf`` at ``state_rate_hz`` of simulated time while the
world moves (30 Hz: every 8 physics steps; 0: at each waypoint), ``tf_static`` (the fixed joints, base_link -> the camera's optical
frame) and ``robot_description`` (the URDF) latched, every ``pick_result``, and ``episode``
start/end events, and has the camera render the world (sent in the request) whenever the
arm is out of its view.

The world's simulated clock goes out on ``clock`` (the cell's own: /cell_i/clock; the graph
remaps each cell node's /clock to it) at the state rate while the world moves (at least once
a simulated second) and at every change: physics steps of C.TIME_STEP_S, plus one step for
each reset and attempt (a change that takes no physics step, such as a discarded parcel,
must not share a stamp with the frame before it), and again every CLOCK_HEARTBEAT_S of
wall time while the world stands still (so that the cell's nodes tell a live clock that
stands from a dead one: pickcell_core.clock). With ``use_sim_time:=true`` every stamp
the executor sends (frames included, through the render request) is that clock's; else the
wall clock's.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rclpy.action import ActionServer, GoalResponse
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time as RosTime
from rclpy.wait_for_message import wait_for_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import ColorRGBA, Header, String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

from pickcell import runtime
from pickcell.conversions import OUTCOME_CODES, camera_intrinsics, pose_msg, received_image, tf_message
from pickcell.diagnostics import Diagnostics
from pickcell.params import FRAME_PREFIX, Param, ParameterError, declare_all, fix_use_sim_time
from pickcell.qos import CLOCK, LATCHED, LATCHED_LAST, REQUESTS, RESULTS
from pickcell_core.sim import constants as C
from pickcell_core.sim.camera import Deprojector, Intrinsics
from pickcell_core.sim.cell import PickingCell
from pickcell_core.sim.frames import BASE_FRAME, ArmTree, camera_transform
from pickcell_core.sim.kinematics import ARM_JOINTS, urdf_path
from pickcell_core.task import DEFAULT_FAILURE, FAILURE_RULES, may_be_last_attempt, validate_mode
from pickcell_interfaces.action import ExecutePick
from pickcell_interfaces.msg import EpisodeEvent, PickResult
from pickcell_interfaces.srv import RenderScene, ResetScene

PARAMS = (
    Param("camera_wait_s", 60.0, "How long to wait at start-up for the camera's camera_info (image size, intrinsics), s", 1.0, 3600.0),
    Param(
        "state_rate_hz",
        30.0,
        "joint_states and tf per second of simulated time while the world moves (0: at each waypoint only)",
        0.0,
        1.0 / C.TIME_STEP_S,
    ),
    Param("capture_timeout_s", 10.0, "How long to wait for the camera's frame after a capture request, s", 0.1, 600.0),
    Param(
        "failure", DEFAULT_FAILURE, "What a failed attempt does: discard (the last-generated parcel goes) or keep", choices=FAILURE_RULES
    ),
    FRAME_PREFIX,
)
RESULT_TIMEOUT_S = 30  # a finished goal's result stays this long for a client to fetch
# joint_states and tf messages a publisher keeps for a slow reader: more than an episode sends
# at 30 Hz (≈ 42 x 900 / 8 ≈ 4700), so that a recorder starved of CPU loses none (at 1000 one
# lost a message under load)
STATE_DEPTH = 10_000
DEPTH_FRAMES_KEPT = 4  # the newest depth frames received, by stamp: the rendered one is among them
CLOCK_HEARTBEAT_S = 1.0  # the clock goes out at least this often (wall time), moving or not


IO_NODE = "_executor_camera_io"  # the executor's helper node (hidden: a leading underscore)


class ExecutorNode(Node):
    """The cell's world, its pick primitive and its episode bookkeeping."""

    def __init__(self) -> None:
        super().__init__("executor")
        p = declare_all(self, PARAMS)
        self.diagnostics = Diagnostics(self)
        self.capture_timeout_s, self.failure, self.prefix = p["capture_timeout_s"], p["failure"], p["frame_prefix"]
        intrinsics = self.camera_intrinsics(p["camera_wait_s"])
        self.obs_size = intrinsics.width_px
        self.cell = PickingCell(self.obs_size, "fast")
        self.deprojector = Deprojector(intrinsics)
        self.episode_counter = 0
        self.lock = threading.Lock()  # one reset or pick at a time
        self.frame_arrived = threading.Condition()
        self.depth_frames: dict[tuple[int, int], np.ndarray] = {}  # stamp -> robot-frame points
        self.use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self.steps_before = 0  # physics steps of the episodes before this one
        self.changes = 0  # resets and attempts: one clock step each
        self.clock_pub = self.create_publisher(Clock, "clock", CLOCK)
        self.publish_clock()
        runtime.steady_timer(self, CLOCK_HEARTBEAT_S, self.publish_clock)
        self.rendered = threading.Event()  # the camera has answered the last render request (none yet)
        self.rendered.set()
        self.render_requests = 0  # render requests sent
        self.first_valid_stamp: Time | None = None  # the frame rendered after the last change: the one to pick on
        self.start_robot_state(p["state_rate_hz"])
        self.result_pub = self.create_publisher(PickResult, "pick_result", RESULTS)
        self.episode_pub = self.create_publisher(EpisodeEvent, "episode", LATCHED)
        self.reset_srv = self.create_service(ResetScene, "reset_scene", self.on_reset, qos_profile=REQUESTS)
        self.capture_srv = self.create_service(Trigger, "capture_frame", self.on_capture_frame, qos_profile=REQUESTS)
        # Finished goals are forgotten after RESULT_TIMEOUT_S (rclpy keeps them 15 min and
        # sends every one in each status message, which slows every later goal); goals that
        # cannot run are refused in the goal callback, so that they hold nothing.
        self.refused_goals = 0
        self.action_server = ActionServer(
            self,
            ExecutePick,
            "execute_pick",
            execute_callback=self.on_execute,
            goal_callback=self.on_goal,
            goal_service_qos_profile=REQUESTS,
            result_service_qos_profile=REQUESTS,
            result_timeout=RESULT_TIMEOUT_S,
        )
        self.start_camera_io()
        self.get_logger().info("executor up: waiting for reset_scene")

    def start_robot_state(self, state_rate_hz: float) -> None:
        """Publishers of the arm's joint states, tf, tf_static and robot_description; the
        world's observer sends the moving ones as physics runs."""
        # joint_states and tf come in bursts while physics outruns real time (an attempt: up to
        # ~400 at 30 Hz of simulated time within a fraction of a second): kept deep for the recorder
        self.joint_pub = self.create_publisher(JointState, "joint_states", STATE_DEPTH)
        self.tf_pub = self.create_publisher(TFMessage, "tf", STATE_DEPTH)
        self.tf_static_pub = self.create_publisher(TFMessage, "tf_static", LATCHED_LAST)
        self.description_pub = self.create_publisher(String, "robot_description", LATCHED_LAST)
        self.description_pub.publish(String(data=Path(urdf_path()).read_text()))
        self.arm_tree = ArmTree.of(self.cell.world.robot_id, self.cell.world.client_id)
        _, fixed = self.arm_tree.transforms(self.cell.world.robot_id, self.cell.world.client_id)
        self.tf_static_pub.publish(tf_message([*fixed, camera_transform()], self.now(), self.prefix))
        self.state_rate_hz = state_rate_hz
        self.cell.world.observer = self.on_physics
        rate_hz = self.state_rate_hz if self.state_rate_hz > 0 else 1.0  # the clock goes out at least once a simulated second
        self.cell.world.observe_every = max(1, round(1.0 / (rate_hz * C.TIME_STEP_S)))

    def start_camera_io(self) -> None:
        """The node that takes depth frames and asks for renders, spun by a thread of its own."""
        # The camera side runs on a node of its own, spun by its own thread: a pick blocks
        # this node's (single-threaded) executor, while frames and render answers keep
        # arriving. (rclpy's multi-threaded executor would poll the running pick and
        # take the GIL from the physics.)
        # (Named by a remap of its own: a launch file's ``__node:=`` remap names every node of
        # the process, and two nodes of one name answer each other's parameter services. Its
        # name starts with "_": a hidden node, which `ros2 node list` leaves out unless -a.)
        self.io_node = Node(IO_NODE, context=self.context, cli_args=["--ros-args", "-r", f"__node:={IO_NODE}"])
        fix_use_sim_time(self.io_node)
        self.render_client = self.io_node.create_client(RenderScene, "camera/render_scene")
        self.depth_sub = self.io_node.create_subscription(Image, "camera/depth/image_raw", self.on_depth, qos_profile_sensor_data)
        self.io_executor = SingleThreadedExecutor(context=self.context)
        self.io_executor.add_node(self.io_node)
        self.io_thread = threading.Thread(target=self.spin_io, name="camera_io", daemon=True)
        self.io_thread.start()

    def camera_intrinsics(self, wait_s: float) -> Intrinsics:
        """The image size and intrinsics of the cell's camera, from its latched camera_info;
        ParameterError if none that makes sense comes within ``wait_s``."""
        topic = self.resolve_topic_name("camera/depth/camera_info")
        got, msg = wait_for_message(CameraInfo, self, topic, qos_profile=LATCHED_LAST, time_to_wait=wait_s)
        if not got:
            raise ParameterError(f"node 'executor': no camera_info on {topic} within {wait_s:.0f} s (is the camera of this cell running?)")
        try:
            return camera_intrinsics(msg)
        except ValueError as err:
            raise ParameterError(f"node 'executor': {topic}: {err}") from err

    # --- inputs --------------------------------------------------------------------
    def on_depth(self, msg: Image) -> None:
        """Keep the newest depth frames as robot-frame points, by stamp (the first one of a stamp)."""
        try:
            depth = received_image(msg, "32FC1", self.obs_size, RosTime.from_msg(self.now()).nanoseconds)
        except ValueError as err:
            self.get_logger().error(f"dropped a depth image: {err}")
            self.diagnostics.refuse("depth", str(err))
            return
        with self.frame_arrived:
            self.depth_frames.setdefault(stamp_key(msg.header.stamp), self.deprojector.xyz(depth))
            for old in list(self.depth_frames)[:-DEPTH_FRAMES_KEPT]:
                del self.depth_frames[old]
            self.frame_arrived.notify_all()

    def on_reset(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        """New seeded wall; the first frame is captured before the answer."""
        try:
            mode = validate_mode(request.mode)
        except ValueError as err:
            response.success, response.message = False, str(err)
            self.get_logger().warning(f"refused reset (seed {request.seed}): {str(err)[:200]}")
            self.diagnostics.refuse("reset", str(err))
            return response
        with self.lock:
            self.rendered.wait(timeout=self.capture_timeout_s)  # the last episode's last frame goes out before this one starts
            self.steps_before += self.cell.world.sim_steps
            self.changes += 1
            self.cell.reset(request.seed, mode, capture=False, failure=self.failure)
            self.episode_counter += 1
            self.diagnostics.set("episode", self.episode_counter)
            self.publish_episode(EpisodeEvent.STARTED)  # before the first frame, so recorders catch it
            self.capture()
            self.publish_joints()
        response.success, response.episode = True, self.episode_counter
        response.message = f"episode {self.episode_counter}: seed {request.seed}, mode {mode}, failure rule {self.failure}"
        return response

    def on_goal(self, goal: ExecutePick.Goal) -> GoalResponse:
        """Refuse a goal that cannot run now (bad pixel, not on the latest frame, no episode),
        logged with the count so far; accept the others."""
        reason = self.refusal(goal, depth_needed=False)
        if not reason:
            self.diagnostics.count("goals")
            return GoalResponse.ACCEPT
        self.refused_goals += 1
        self.diagnostics.refuse("goal", f"({goal.row}, {goal.col}): {reason}")
        self.get_logger().warning(f"refused goal ({goal.row}, {goal.col}) [{self.refused_goals} refused]: {reason}")
        return GoalResponse.REJECT

    def on_execute(self, goal_handle) -> ExecutePick.Result:
        """Check the goal, pick, capture the next frame, report; the action's result."""
        goal = goal_handle.request
        with self.lock:
            self.rendered.wait(timeout=self.capture_timeout_s)  # the frame of the world as it is now
            if self.first_valid_stamp == goal.frame_stamp:
                with self.frame_arrived:  # its depth image may still be on its way to us
                    self.frame_arrived.wait_for(lambda: stamp_key(goal.frame_stamp) in self.depth_frames, timeout=0.5)
            reason = self.refusal(goal)
            if reason:
                goal_handle.abort()
                self.get_logger().warning(f"rejected goal ({goal.row}, {goal.col}): {reason}")
                self.diagnostics.refuse("goal", f"({goal.row}, {goal.col}): {reason}")
                return ExecutePick.Result(
                    outcome=PickResult.REJECTED,
                    accuracy_error_m=math.nan,
                    parcel_id=-1,
                    parcels_left=len(self.cell.world.parcels),
                    message=reason,
                )

            def feedback(waypoint: str) -> None:
                goal_handle.publish_feedback(ExecutePick.Feedback(waypoint=waypoint))
                if self.state_rate_hz == 0:
                    self.publish_joints()

            # The next frame is rendered while the arm finishes its motion out of view; after
            # an attempt that can end the episode, after the end is announced (so that no
            # actor acts on the last frame: the trainer still takes it as the last s').
            last = may_be_last_attempt(len(self.cell.episode.attempts), len(self.cell.world.parcels))
            xyz = self.depth_frames[stamp_key(goal.frame_stamp)]
            self.changes += 1
            attempt = self.cell.pick((int(goal.row), int(goal.col)), feedback, xyz, None if last else self.capture)
            self.publish_joints()
            self.result_pub.publish(self.result_msg(attempt, goal.frame_stamp))
            if self.cell.done:
                self.publish_episode(EpisodeEvent.ENDED)
            if last:
                self.capture()
        goal_handle.succeed()
        r = attempt.result
        return ExecutePick.Result(
            outcome=OUTCOME_CODES[r.outcome.value],
            accuracy_error_m=r.accuracy_error_m,
            parcel_id=r.parcel_id,
            parcels_left=len(self.cell.world.parcels),
            message=r.outcome.value,
        )

    def refusal(self, goal: ExecutePick.Goal, depth_needed: bool = True) -> str:
        """Why this goal cannot run now ('' if it can); ``depth_needed``: its depth image
        must be in (when it runs; when it comes in, the image may still be on its way)."""
        if self.cell.episode is None:
            return "no episode: call reset_scene first"
        if self.cell.done:
            return f"the episode is over ({len(self.cell.episode.attempts)} attempts): call reset_scene"
        for name in ("row", "col"):
            v = float(getattr(goal, name))
            if not math.isfinite(v) or not v.is_integer() or not 0 <= v < self.obs_size:
                return f"pick {name} = {v} is not a pixel: expected an integer in [0, {self.obs_size - 1}]"
        self.rendered.wait(timeout=self.capture_timeout_s)  # the latest frame's stamp may be on its way
        latest = "none" if self.first_valid_stamp is None else stamp_text(self.first_valid_stamp)
        chosen_on = stamp_text(goal.frame_stamp)
        if chosen_on != latest:
            return f"stale frame: the goal was chosen on frame {chosen_on}, the world's latest frame is {latest}"
        if depth_needed and stamp_key(goal.frame_stamp) not in self.depth_frames:
            return f"the depth image of frame {chosen_on} has not arrived"
        return ""

    def on_capture_frame(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Have the camera render the world again: a frame to choose the next pick on."""
        with self.lock:
            if self.cell.episode is None or self.cell.done:
                response.success, response.message = False, "no episode is running: call reset_scene first"
                return response
            self.capture()
        response.success, response.message = True, f"render request {self.render_requests} sent"
        return response

    # --- outputs -------------------------------------------------------------------
    def capture(self) -> None:
        """Have the camera render the world as it is now (the arm is out of view), without
        waiting: its depth frame arrives through the subscription before the next goal,
        chosen on that frame, is checked."""
        if not self.render_client.wait_for_service(timeout_sec=self.capture_timeout_s):
            self.get_logger().error("camera/render_scene is not available: no new frame")
            self.diagnostics.fail("camera/render_scene is not available: no new frame")
            return
        world = self.cell.world
        self.publish_clock()  # before the frame of this moment
        request = RenderScene.Request(episode=self.episode_counter, joint_positions=[float(q) for q in world.joint_positions()])
        request.stamp = self.now()
        for body in world.parcels:
            request.ids.append(body)
            request.poses.append(pose_msg(*world.parcel_quat(body)))
            r, g, b, a = world.parcel_rgba[body]
            request.colors.append(ColorRGBA(r=r, g=g, b=b, a=a))
        self.rendered.clear()
        self.render_requests += 1
        number = self.render_requests
        self.render_client.call_async(request).add_done_callback(lambda future: self.on_rendered(future, number))

    def on_rendered(self, future, number: int) -> None:
        """The camera's answer to render request ``number`` (its frame comes by topic):
        frames older than the newest request's show the world as it was before the last
        change (a failure under ``discard`` can change it again after a first render)."""
        answer = future.result()
        if not answer.success:
            self.get_logger().error(f"the camera did not render: {answer.message}")
            self.diagnostics.fail(f"the camera did not render: {answer.message}")
        if number != self.render_requests:
            return  # a newer render is on its way: its frame is the first valid one
        self.first_valid_stamp = answer.stamp
        self.rendered.set()

    def sim_time(self) -> Time:
        """The world's simulated clock now (see the module's docstring)."""
        steps = self.steps_before + self.cell.world.sim_steps + self.changes
        return RosTime(nanoseconds=round(steps * C.TIME_STEP_S * 1e9)).to_msg()

    def now(self) -> Time:
        """The stamp of what the executor sends: simulated time under use_sim_time, else wall time."""
        return self.sim_time() if self.use_sim_time else self.get_clock().now().to_msg()

    def publish_clock(self) -> None:
        self.clock_pub.publish(Clock(clock=self.sim_time()))

    def on_physics(self) -> None:
        """Every observe_every physics steps: the clock, and the arm's state at state_rate_hz."""
        self.publish_clock()
        if self.state_rate_hz > 0:
            self.publish_joints()

    def publish_joints(self) -> None:
        """The arm now: sensor_msgs/JointState (positions, velocities) and its links on tf,
        with one stamp."""
        world = self.cell.world
        stamp = self.now()
        msg = JointState(header=Header(stamp=stamp), name=list(ARM_JOINTS))
        msg.position = [float(q) for q in world.joint_positions()]
        msg.velocity = [float(v) for v in world.joint_velocities()]
        self.joint_pub.publish(msg)
        moving, _ = self.arm_tree.transforms(world.robot_id, world.client_id)
        self.tf_pub.publish(tf_message(moving, stamp, self.prefix))

    def publish_episode(self, event: int) -> None:
        """Latched episode start/end event."""
        ep = self.cell.episode
        header = Header(stamp=self.now(), frame_id=self.prefix + BASE_FRAME)
        msg = EpisodeEvent(header=header, event=event, episode=self.episode_counter, seed=ep.seed, mode=ep.mode)
        msg.attempts, msg.picked = len(ep.attempts), ep.picked
        self.episode_pub.publish(msg)

    def result_msg(self, attempt, frame_stamp: Time) -> PickResult:
        """The PickResult message of an attempt chosen on the frame of ``frame_stamp``."""
        r, ep = attempt.result, self.cell.episode
        return PickResult(
            header=Header(stamp=self.now(), frame_id=self.prefix + BASE_FRAME),
            episode=self.episode_counter,
            step=len(ep.attempts) - 1,
            seed=ep.seed,
            row=attempt.pixel[0],
            col=attempt.pixel[1],
            frame_stamp=frame_stamp,
            point=Point(x=attempt.point_m[0], y=attempt.point_m[1], z=attempt.point_m[2]),
            outcome=OUTCOME_CODES[r.outcome.value],
            pick_type=PickResult.SIDE if r.pick_type == "side" else PickResult.TOP,
            accuracy_error_m=r.accuracy_error_m,
            parcel_id=r.parcel_id,
            picked=ep.picked,
            parcels_left=len(self.cell.world.parcels),
            task_reward=attempt.reward,
            sim_steps=r.sim_steps,
            done=self.cell.done,
        )

    def spin_io(self) -> None:
        """The camera-side thread: spin until the node or the process shuts down."""
        try:
            self.io_executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass  # Ctrl-C or shutdown: destroy_node ends the thread

    def destroy_node(self) -> None:
        """Stop the camera-side thread, then this node."""
        self.io_executor.shutdown(timeout_sec=1.0)
        self.io_thread.join(timeout=1.0)
        self.io_node.destroy_node()
        super().destroy_node()


def stamp_key(stamp: Time) -> tuple[int, int]:
    """A stamp, ordered."""
    return stamp.sec, stamp.nanosec


def stamp_text(stamp: Time) -> str:
    """A stamp as 'sec.nanosec'."""
    return f"{stamp.sec}.{stamp.nanosec:09d}"


def main() -> None:
    """ros2 run pickcell executor"""
    runtime.run(ExecutorNode)
